"""Grading a class (`python -m lgp_minimal grade`): official checks, points, and no way around them."""
import csv

import nbformat
import pytest

from lgp_minimal.__main__ import main
from lgp_minimal.teaching.exercise_generation import make_exercise
from lgp_minimal.teaching.grading import grade, summary_table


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
    with open(subs / "grades.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rows) and set(table[0]) == {"student", "notebook", "check", "points", "max", "message"}
    assert "| solved | squares.ipynb | 3 | 3 |" in summary_table(rows)


def test_the_grade_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["grade", "/no/such/folder"])
    assert exit_.value.code != 0 and "not a folder of submissions" in capsys.readouterr().err
