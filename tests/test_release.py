"""The student release (`python -m lgp_minimal release`): the tracked files without solutions/."""
import stat
import subprocess
import zipfile
from pathlib import Path

import nbformat
import pytest

from lgp_minimal.teaching.exercise_generation import generate_exercises
from lgp_minimal.teaching.release import instructor_content, make_release, tracked_files

ROOT = Path(__file__).resolve().parents[1]


def _solution():
    nb = nbformat.v4.new_notebook()
    hidden = nbformat.v4.new_code_cell("assert square(-1) == 1")
    hidden.metadata.update(tags=["check", "hidden"])
    nb.cells = [nbformat.v4.new_code_cell("def square(x):\n    ### BEGIN SOLUTION\n    return x * x\n    ### END SOLUTION"),
                hidden]
    return nb


@pytest.fixture
def kit(tmp_path):
    """A small repository laid out like the kit: a chapter, a solution, its exercise, a script."""
    repo = tmp_path / "kit"
    for folder in ("book", "solutions", "exercises", ".ci"):
        (repo / folder).mkdir(parents=True)
    nbformat.write(nbformat.v4.new_notebook(), repo / "book" / "01_a.ipynb")
    nbformat.write(_solution(), repo / "solutions" / "01_a_exercises.ipynb")
    generate_exercises(repo / "solutions", repo / "exercises")
    (repo / ".ci" / "run").write_text("#!/bin/sh\nmake test\n")
    (repo / ".ci" / "run").chmod(0o755)
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)
    return repo


def test_the_release_holds_everything_but_the_solutions(kit, tmp_path):
    out = make_release(tmp_path / "course.zip", kit, report=lambda line: None)
    with zipfile.ZipFile(out) as zf:
        names = sorted(zf.namelist())
        mode = zf.getinfo("lgp/.ci/run").external_attr >> 16
        exercise = zf.read("lgp/exercises/01_a_exercises.ipynb")
    assert names == ["lgp/.ci/run", "lgp/book/01_a.ipynb", "lgp/exercises/01_a_exercises.ipynb"]
    assert mode & stat.S_IXUSR                                    # scripts stay executable
    assert b"BEGIN SOLUTION" not in exercise and b"square(-1)" not in exercise


def test_the_release_refuses_a_stale_exercise_an_existing_file_and_instructor_content(kit, tmp_path):
    mine = tmp_path / "mine.zip"
    mine.write_text("my own zip")
    with pytest.raises(ValueError, match="exists and is left as it is"):
        make_release(mine, kit, report=lambda line: None)
    assert mine.read_text() == "my own zip"
    nb = _solution()
    nb.cells[0].source = nb.cells[0].source.replace("x * x", "x ** 2")
    nbformat.write(nb, kit / "solutions" / "01_a_exercises.ipynb")
    with pytest.raises(ValueError, match="01_a_exercises.ipynb: out of date.*run `python -m lgp_minimal exercises`"):
        make_release(tmp_path / "a.zip", kit, report=lambda line: None)
    generate_exercises(kit / "solutions", kit / "exercises")
    nbformat.write(_solution(), kit / "book" / "01_a.ipynb")           # a solution pasted into a chapter
    with pytest.raises(ValueError, match="book/01_a.ipynb: cell 0 holds a solution region"):
        make_release(tmp_path / "b.zip", kit, report=lambda line: None)
    assert not (tmp_path / "a.zip").exists() and not (tmp_path / "b.zip").exists()
    assert not list(tmp_path.glob(".*.partial"))


def test_a_folder_without_git_is_named():
    with pytest.raises(ValueError, match="is not a git checkout"):
        tracked_files(Path("/"))


def test_the_books_own_release_hands_out_nothing_of_the_instructors():
    try:
        names = tracked_files(ROOT)
    except ValueError:
        pytest.skip("not a git checkout: the release is made from one")
    assert names and not any(n.startswith("solutions/") for n in names)
    assert any(n.startswith("exercises/") for n in names) and "Makefile" in names
    found = [(n, why) for n in names if n.endswith(".ipynb") and (ROOT / n).is_file()
             for why in [instructor_content(n, (ROOT / n).read_bytes())] if why]
    assert not found, found
