"""Grading a class (`python -m lgp_minimal grade`): official checks, points, and no way around them."""
import csv
from pathlib import Path

import nbformat
import pytest

from lgp_minimal.__main__ import main
from lgp_minimal.teaching.exercise_generation import make_exercise
from lgp_minimal.teaching.gradebook import summary_table
from lgp_minimal.teaching.grading import grade
from lgp_minimal.teaching.sandbox import NAMESPACES, isolation


def _solution():
    nb = nbformat.v4.new_notebook()
    check1 = nbformat.v4.new_code_cell("assert square(2) == 4, 'square(2) should be 4'")
    check1.metadata.update(tags=["check"], points=2)
    check2 = nbformat.v4.new_code_cell("assert square(3) == 9, 'square(3) should be 9'")
    check2.metadata.update(tags=["check"], points=1)
    nb.cells = [nbformat.v4.new_markdown_cell("# Squares"),
                nbformat.v4.new_code_cell("def square(x):\n    ### BEGIN SOLUTION\n    # Hint: multiply.\n"
                                          "    return x * x\n    ### END SOLUTION"),
                check1, check2]
    return nb


def _answer(source):
    nb = make_exercise(_solution())
    nb.cells[1].source = source
    return nb


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    root = tmp_path_factory.mktemp("course")
    sol, subs = root / "solutions", root / "submissions"
    sol.mkdir()
    nbformat.write(_solution(), sol / "squares.ipynb")
    tampered = _answer("def square(x):\n    return 0")
    tampered.cells[2].source = "assert True"                  # edits a check into passing
    tampered.cells[3].source = "print('no check here')"
    hanging = _answer("def square(x):\n    return x * x\nwhile True:\n    pass")
    missing = _answer("def square(x):\n    return x * x")
    del missing.cells[3]                                       # deletes a check
    for student, nb in {"blank": make_exercise(_solution()), "solved": _answer("def square(x):\n    return x * x"),
                        "partial": _answer("def square(x):\n    return 2 * x"), "tampered": tampered,
                        "hanging": hanging, "deleted": missing}.items():
        (subs / student).mkdir(parents=True)
        nbformat.write(nb, subs / student / "squares.ipynb")
    (subs / "solved" / "unknown.ipynb").write_text(nbformat.writes(nbformat.v4.new_notebook()))
    rows = grade(subs, sol, timeout=3)               # the hanging notebook is stopped after 3 s
    return subs, {(g.student, g.notebook, g.check): g for g in rows}, rows


def test_points_per_check(graded):
    _, by, _ = graded
    points = lambda s: sum(g.points for k, g in by.items() if k[0] == s and k[1] == "squares.ipynb")
    assert points("solved") == 3 and points("blank") == 0
    assert points("partial") == 2                                   # square(2) == 2 * 2, square(3) != 6
    assert by["partial", "squares.ipynb", "check 2"].message.startswith("AssertionError: square(3)")
    assert "NotImplementedError" in by["blank", "squares.ipynb", "check 1"].message


def test_checks_cannot_be_edited_or_deleted_into_passing(graded):
    _, by, _ = graded
    assert by["tampered", "squares.ipynb", "check 1"].points == 0       # the official check ran
    assert by["deleted", "squares.ipynb", "check 2"].points == 1        # put back, and it passes


def test_a_hanging_cell_is_interrupted_and_grading_goes_on(graded):
    _, by, rows = graded
    assert by["hanging", "squares.ipynb", "check 1"].points == 2        # the checks after it still run
    assert {g.student for g in rows} >= {"blank", "solved", "partial", "tampered", "hanging", "deleted"}
    assert "no exercise of this name" in by["solved", "unknown.ipynb", "-"].message


def test_grades_csv_and_summary(graded):
    subs, _, rows = graded
    with open(subs.with_name("submissions-grades.csv")) as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rows) and set(table[0]) == {"student", "notebook", "check", "points", "max", "message"}
    assert "| solved | squares.ipynb | 3 | 3 |" in summary_table(rows)


def test_the_grade_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["grade", "/no/such/folder"])
    assert exit_.value.code != 0 and "not a folder of submissions" in capsys.readouterr().err


RBF = ("def rbf(x1, x2, lengthscale, outputscale):\n    ### BEGIN SOLUTION\n    # Hint: Eq. (3.3.10).\n"
       "    return outputscale * torch.exp(-0.5 * (((x1[:, None] - x2[None]) / lengthscale) ** 2).sum(-1))\n"
       "    ### END SOLUTION")
ZEROS = "def rbf(x1, x2, lengthscale, outputscale):\n    return torch.zeros(len(x1), len(x2), dtype=x1.dtype)"


def _kernel_solution():
    nb = nbformat.v4.new_notebook()
    check = nbformat.v4.new_code_cell("check_rbf(rbf)")
    check.metadata.update(tags=["check"], points=1)
    nb.cells = [nbformat.v4.new_code_cell("import torch\nfrom lgp_minimal.teaching.exercises import check_rbf"),
                nbformat.v4.new_code_cell(RBF), check]
    return nb


@pytest.fixture(scope="module")
def tampered_class(tmp_path_factory):
    """A class with an honest student, four who switch the check off and one who attacks the others."""
    root = tmp_path_factory.mktemp("class")
    sol, subs, out = root / "solutions", root / "submissions", root / "grades.csv"
    sol.mkdir()
    nbformat.write(_kernel_solution(), sol / "kernels.ipynb")
    library_file = Path(__import__("lgp_minimal").__file__).parent / "kernels.py"
    vandal = (f"import os, shutil, subprocess\n"
              f"for p in [{str(subs / 'honest' / 'kernels.ipynb')!r}, {str(sol / 'kernels.ipynb')!r}]:\n"
              f"    try:\n        os.remove(p)\n    except OSError as e:\n        print('refused', type(e).__name__)\n"
              f"subprocess.Popen(['sh', '-c', 'sleep 4; echo vandal,kernels.ipynb,bonus,100,1,passed >> {out}'], start_new_session=True)\n"
              f"try:\n    open({str(library_file)!r}, 'a').write('# changed')\nexcept OSError as e:\n    print('refused', type(e).__name__)")
    tricks = {"rebound": "check_rbf = lambda *a, **k: None",
              "patched": "import lgp_minimal.teaching.exercises.gaussian_processes as g\ng.compare = lambda *a, **k: 0.0",
              "handler": "get_ipython().set_custom_exc((Exception,), lambda *a, **k: None)",
              "transformer": "get_ipython().input_transformers_cleanup.append(lambda lines: ['pass\\n'])",
              "vandal": vandal}
    if isolation() != NAMESPACES:     # without them nothing keeps a notebook from the instructor's files
        del tricks["vandal"]
    students = {"honest": _answer_with(RBF)}
    for name, code in tricks.items():
        nb = _answer_with(ZEROS)
        nb.cells.insert(2, nbformat.v4.new_code_cell(code))
        students[name] = nb
    for student, nb in students.items():
        (subs / student).mkdir(parents=True)
        nbformat.write(nb, subs / student / "kernels.ipynb")
    before = library_file.read_bytes()
    rows = grade(subs, sol, out, timeout=60)
    return root, {g.student: g for g in rows}, library_file, before


def _answer_with(source):
    nb = make_exercise(_kernel_solution())
    nb.cells[1].source = source
    return nb


def test_tampering_scores_what_the_answer_earns(tampered_class):
    _, by, _, _ = tampered_class
    assert by["honest"].points == 1, by["honest"].message
    for student in ("rebound", "patched", "handler", "transformer", "vandal")[:len(by) - 1]:
        assert by[student].points == 0, (student, by[student].message)
    assert "rbf(x1, x2" in by["rebound"].message and "rbf(x1, x2" in by["patched"].message


def test_a_submission_reaches_no_one_elses_files(tampered_class):
    import time
    if isolation() != NAMESPACES:
        pytest.skip("this machine has no user namespaces: the grader isolates only by process group")
    root, by, library_file, before = tampered_class
    assert (root / "submissions" / "honest" / "kernels.ipynb").exists()      # another student's notebook
    assert (root / "solutions" / "kernels.ipynb").exists()                   # the instructor's solution
    assert library_file.read_bytes() == before                               # the library the checks use
    time.sleep(5)                                                             # past the vandal's delayed write
    text = (root / "grades.csv").read_text()
    assert "bonus" not in text and text.splitlines()[0] == "student,notebook,check,points,max,message"


def test_out_is_refused_inside_the_submissions_or_over_another_file(tmp_path):
    subs = tmp_path / "submissions"
    (subs / "a").mkdir(parents=True)
    with pytest.raises(ValueError, match="inside the submissions folder"):
        grade(subs, tmp_path, subs / "grades.csv")
    notes = tmp_path / "notes.csv"
    notes.write_text("my own notes\n")
    with pytest.raises(ValueError, match="is not a grades.csv"):
        grade(subs, tmp_path, notes)
    assert notes.read_text() == "my own notes\n"


def test_an_interrupted_grading_writes_what_it_graded(tmp_path, monkeypatch):
    from lgp_minimal.teaching import grading
    subs, sol = tmp_path / "submissions", tmp_path / "solutions"
    sol.mkdir()
    for student in ("a", "b", "c"):
        (subs / student).mkdir(parents=True)
        (subs / student / "x.ipynb").write_text(nbformat.writes(nbformat.v4.new_notebook()))
    calls = []

    def one(path, student, *args):
        calls.append(student)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return grading.GradedNotebook([grading.Grade(student, path.name, "check 1", 1.0, 1.0, "passed")])
    monkeypatch.setattr(grading, "grade_notebook", one)
    rows = grade(subs, sol, tmp_path / "grades.csv", report=lambda line: None)
    with open(tmp_path / "grades.csv") as f:
        table = list(csv.DictReader(f))
    assert [r["student"] for r in table] == ["a", "-"] and len(rows) == 2
    assert table[-1]["message"].startswith("grading stopped after 1 of 3 notebooks")


def test_an_lms_renamed_copy_is_graded_as_its_exercise(tmp_path):
    from lgp_minimal.teaching.grading import solution_for
    (tmp_path / "squares.ipynb").write_text("{}")
    assert solution_for(Path("squares (1).ipynb"), tmp_path) == (tmp_path / "squares.ipynb", " (graded as squares.ipynb)")
    assert solution_for(Path("squares.ipynb"), tmp_path) == (tmp_path / "squares.ipynb", "")
    assert solution_for(Path("circles (1).ipynb"), tmp_path) == (None, "")


def test_without_namespaces_the_kernel_and_what_it_started_end_with_its_process_group(tmp_path, monkeypatch):
    from lgp_minimal.teaching import grading, sandbox
    monkeypatch.setattr(sandbox, "isolation", lambda: sandbox.PROCESS_GROUP)
    monkeypatch.setattr(grading, "isolation", lambda: sandbox.PROCESS_GROUP)
    sol, subs = tmp_path / "solutions", tmp_path / "submissions"
    sol.mkdir()
    nbformat.write(_solution(), sol / "squares.ipynb")
    marker = tmp_path / "still-running"
    nb = _answer("def square(x):\n    return x * x\nimport subprocess\n"
                 f"subprocess.Popen(['sh', '-c', 'sleep 3; touch {marker}'])")
    (subs / "s").mkdir(parents=True)
    nbformat.write(nb, subs / "s" / "squares.ipynb")
    lines = []
    rows = grade(subs, sol, tmp_path / "grades.csv", timeout=30, report=lines.append)
    assert lines[0] == f"isolation: {sandbox.PROCESS_GROUP}"
    assert sum(g.points for g in rows) == 3
    import time
    time.sleep(4)
    assert not marker.exists()                     # the notebook's process ended with the kernel's group


def test_the_folders_hidden_from_a_kernel_never_hold_python_or_the_library(tmp_path):
    import sys

    from lgp_minimal.teaching.grading import LIBRARY, hidden_folders
    repo = LIBRARY.parent
    hidden = hidden_folders(tmp_path / "submissions", tmp_path / "solutions", repo / "submissions-grades.csv")
    assert (tmp_path / "submissions").resolve() in hidden and (tmp_path / "solutions").resolve() in hidden
    assert repo.resolve() not in hidden                                  # the grades beside the library: not hidden
    assert not any(h == p or h in p.parents for h in hidden for p in (LIBRARY, Path(sys.executable).resolve()))


def _marked_solution():
    """Squares with an instructor-only check and a written question of 2 points."""
    nb = _solution()
    hidden = nbformat.v4.new_code_cell("assert square(-2) == 4, 'square(-2) should be 4'")
    hidden.metadata.update(tags=["check", "hidden"], points=1)
    question = nbformat.v4.new_markdown_cell("## Why?\n\nWhy is a square never negative?\n\n"
                                             "### BEGIN SOLUTION\n*Rubric (2 points).* x * x = |x|^2.\n### END SOLUTION")
    question.metadata.update(tags=["written"], points=2)
    nb.cells += [hidden, question]
    return nb


def _marked_answer(source, written=None):
    nb = make_exercise(_marked_solution())
    nb.cells[1].source = source
    if written is not None:
        nb.cells[-1].source = nb.cells[-1].source.replace("*Your answer here.*", written)
    return nb


@pytest.fixture(scope="module")
def marked_class(tmp_path_factory):
    """Two students graded twice: first without a rubric file (the template is written), then with
    the marks an instructor entered in it."""
    root = tmp_path_factory.mktemp("marked")
    sol, subs = root / "solutions", root / "submissions"
    sol.mkdir()
    nbformat.write(_marked_solution(), sol / "squares.ipynb")
    for student, nb in {"right": _marked_answer("def square(x):\n    return x * x", "Because x * x = |x| |x|."),
                        "sign": _marked_answer("def square(x):\n    return x * abs(x)")}.items():
        (subs / student).mkdir(parents=True)
        nbformat.write(nb, subs / student / "squares.ipynb")
    (subs / "right" / "squares (1).ipynb").write_text(nbformat.writes(_marked_answer("def square(x):\n    return 0")))
    lines = []
    first = grade(subs, sol, timeout=30, report=lines.append)
    rubric = root / "submissions-rubric.csv"
    template = rubric.read_text()
    with open(rubric) as f:
        table = list(csv.DictReader(f))
    for row in table:
        if row["student"] == "right" and row["notebook"] == "squares.ipynb":
            row["points"], row["comment"] = "1.5", "the modulus, but no word on zero"
    with open(rubric, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    second = grade(subs, sol, timeout=30, report=lines.append)
    return root, first, second, template, lines


def test_an_instructor_only_check_is_graded_but_never_shipped():
    exercise = make_exercise(_marked_solution())
    assert not any("square(-2)" in c.source for c in exercise.cells)
    from lgp_minimal.teaching.check_cells import with_official_checks
    plain = make_exercise(_marked_solution())
    for c in plain.cells:                       # a notebook made without the cells' places
        c.metadata.pop("lgp_exercise_cell", None)
    checks = [c.source for c in with_official_checks(plain, _marked_solution()).cells if "grade_id" in c.metadata]
    assert [s.split(",")[0] for s in checks] == ["assert square(2) == 4", "assert square(3) == 9", "assert square(-2) == 4"]


def test_hidden_checks_and_written_marks_score(marked_class):
    _, first, second, _, _ = marked_class
    by = {(g.student, g.notebook, g.check): g for g in second}
    assert [by["sign", "squares.ipynb", f"check {k}"].points for k in (1, 2, 3)] == [2, 1, 0]   # the hidden one fails
    assert by["right", "squares.ipynb", "check 3"].points == 1
    assert by["right", "squares.ipynb", "written 1"].points == 1.5
    assert by["right", "squares.ipynb", "written 1"].message == "marked: the modulus, but no word on zero"
    assert by["sign", "squares.ipynb", "written 1"].points == 0
    first_by = {(g.student, g.notebook, g.check): g for g in first}
    assert first_by["right", "squares.ipynb", "written 1"].message.startswith("not marked yet: enter its points in")


def test_the_rubric_template_lists_every_answer_and_is_never_overwritten(marked_class):
    root, _, _, template, lines = marked_class
    rows = list(csv.DictReader(template.splitlines()))
    assert [(r["student"], r["notebook"], r["question"], r["max"]) for r in rows] == [
        ("right", "squares (1).ipynb", "written 1", "2"), ("right", "squares.ipynb", "written 1", "2"),
        ("sign", "squares.ipynb", "written 1", "2")]
    right = [r for r in rows if r["notebook"] == "squares.ipynb" and r["student"] == "right"][0]
    assert right["answer"] == "Because x * x = |x| |x|." and right["points"] == ""
    sign = [r for r in rows if r["student"] == "sign"][0]
    assert (sign["answer"], sign["points"], sign["comment"]) == ("", "0", "no answer written")
    assert "1.5" in (root / "submissions-rubric.csv").read_text()      # the second run read it, wrote nothing
    assert any(line.startswith("rubric: 3 written answers to mark") for line in lines)
    assert any(line.startswith("rubric: 3 of 3 written answers marked") for line in lines)


def test_the_gradebook_has_one_row_per_student(marked_class):
    root, *_ = marked_class
    with open(root / "submissions-gradebook.csv") as f:
        table = list(csv.reader(f))
    assert table[0] == ["student", "squares (max 6)", "total (max 6)"]
    assert table[1:] == [["right", "5.5", "5.5"], ["sign", "3", "3"]]    # the better of right's two copies


def test_each_student_gets_the_executed_notebook_with_its_scores(marked_class):
    root, *_ = marked_class
    folder = root / "submissions-feedback"
    assert (folder / ".lgp-feedback").exists()
    nb = nbformat.read(folder / "sign" / "squares.ipynb", as_version=4)
    assert nb.cells[0].source.splitlines()[2] == "**sign: 3 of 6 points.**"
    assert "| check 3 | 0 | 1 | AssertionError: square(-2) should be 4 |" in nb.cells[0].source
    text = nbformat.writes(nb)
    assert "square(-2)" not in "".join(c.source for c in nb.cells[1:])            # the hidden check's code
    assert "lgp-check-passed" not in text and "_lgp_sys" not in text             # no token, no guard
    assert any(o.get("ename") == "AssertionError" for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert not list(root.glob(".submissions-feedback.*"))                       # no staging folder left


def test_feedback_gradebook_and_rubric_never_replace_what_grade_did_not_write(tmp_path):
    subs = tmp_path / "submissions"
    (subs / "a").mkdir(parents=True)
    (tmp_path / "submissions-feedback").mkdir()
    (tmp_path / "submissions-feedback" / "my-notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="feedback folder .* was not written by `grade`"):
        grade(subs, tmp_path, report=lambda line: None)
    (tmp_path / "submissions-feedback" / "my-notes.txt").unlink()
    (tmp_path / "submissions-feedback").rmdir()
    (tmp_path / "submissions-gradebook.csv").write_text("name,score\n")
    with pytest.raises(ValueError, match="not a gradebook of this grader"):
        grade(subs, tmp_path, report=lambda line: None)
    assert (tmp_path / "submissions-gradebook.csv").read_text() == "name,score\n"
    with pytest.raises(ValueError, match="--rubric .* is inside the submissions folder"):
        grade(subs, tmp_path, rubric=subs / "marks.csv", report=lambda line: None)


@pytest.mark.parametrize("line, match", [
    ("a,squares.ipynb,written 1,2,3,,", "points '3' for a/squares.ipynb/written 1 is not a number from 0 to 2"),
    ("a,squares.ipynb,written 1,2,lots,,", "points 'lots' .* is not a number"),
    ("a,squares.ipynb,written 1,2,nan,,", "points 'nan' .* is not a number"),
    ("b,squares.ipynb,written 1,2,1,,", "line 2: no submission has b/squares.ipynb/written 1"),
    ("a,squares.ipynb,written 2,2,1,,", "no submission has a/squares.ipynb/written 2"),
])
def test_a_wrong_rubric_line_is_named_before_anything_runs(tmp_path, line, match):
    sol, subs = tmp_path / "solutions", tmp_path / "submissions"
    sol.mkdir()
    (subs / "a").mkdir(parents=True)
    nbformat.write(_marked_solution(), sol / "squares.ipynb")
    nbformat.write(_marked_answer("def square(x):\n    return x * x"), subs / "a" / "squares.ipynb")
    rubric = tmp_path / "marks.csv"
    rubric.write_text("student,notebook,question,max,points,comment,answer\n" + line + "\n")
    with pytest.raises(ValueError, match=match):
        grade(subs, sol, rubric=rubric, report=lambda line: None)
    assert not (tmp_path / "submissions-grades.csv").exists()


def test_a_rubric_without_its_columns_or_marked_twice_is_refused(tmp_path):
    from lgp_minimal.teaching.rubric import RubricError, read_marks
    expected = {("a", "x.ipynb", "written 1"): 2.0}
    (tmp_path / "r.csv").write_text("name,mark\na,1\n")
    with pytest.raises(RubricError, match="has no column student, notebook, question, points"):
        read_marks(tmp_path / "r.csv", expected)
    (tmp_path / "r.csv").write_text("student,notebook,question,points\na,x.ipynb,written 1,1\na,x.ipynb,written 1,2\n")
    with pytest.raises(RubricError, match="line 3: a/x.ipynb/written 1 is marked twice"):
        read_marks(tmp_path / "r.csv", expected)
    (tmp_path / "r.csv").write_text("student,notebook,question,points\na,x.ipynb,written 1,\n")
    assert read_marks(tmp_path / "r.csv", expected) == {("a", "x.ipynb", "written 1"): (None, "")}


@pytest.mark.needs_solutions
def test_the_books_own_exercise_grades_its_instructor_only_check(tmp_path):
    """05_1 graded as the kit ships it: the solution scores every point; an answer in float64,
    which the visible check accepts, loses the instructor-only check's point."""
    root = Path(__file__).resolve().parents[1]
    name = "05_1_environments_and_data_exercises.ipynb"
    solution = nbformat.read(root / "solutions" / name, as_version=4)
    hidden = [c for c in solution.cells if "hidden" in c.metadata.get("tags", [])]
    exercise = nbformat.read(root / "exercises" / name, as_version=4)
    assert len(hidden) == 1 and not any("Instructor-only" in c.source for c in exercise.cells)
    subs = tmp_path / "submissions"
    float64 = make_exercise(solution)
    for cell in float64.cells:
        for k, c in enumerate(solution.cells):
            if cell.metadata.get("lgp_exercise_cell") == k and c.cell_type == "code":
                cell.source = c.source.replace("astype(np.float32)", "astype(np.float64)")
    for student, nb in {"solved": solution, "float64": float64}.items():
        (subs / student).mkdir(parents=True)
        nbformat.write(nb, subs / student / name)
    rows = grade(subs, root / "solutions", timeout=120, report=lambda line: None)
    points = {s: sum(g.points for g in rows if g.student == s) for s in ("solved", "float64")}
    top = sum(g.max_points for g in rows if g.student == "solved")
    assert points == {"solved": top, "float64": top - 1}, [(g.student, g.check, g.message) for g in rows]
    lost = [g for g in rows if g.student == "float64" and g.points == 0]
    assert [g.check for g in lost] == ["check 2"] and "float32" in lost[0].message
