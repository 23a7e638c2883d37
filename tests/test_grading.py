"""Grading a class (`python -m lgp_minimal grade`): official checks, points, and no way around them."""
import csv
from pathlib import Path

import nbformat
import pytest

from lgp_minimal.__main__ import main
from lgp_minimal.teaching.exercise_generation import make_exercise
from lgp_minimal.teaching.grading import grade, summary_table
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
        return [grading.Grade(student, path.name, "check 1", 1.0, 1.0, "passed")]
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
