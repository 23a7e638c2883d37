"""Notebooks: output-free in git, exercises up to date, every exercise check fails until solved.

The chapters and solutions themselves are executed by nbval (`pytest --nbval-lax book solutions`,
see the README's test command).
"""
import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from lgp_minimal.teaching.exercise_generation import generate_exercises

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted(p for d in ("book", "solutions", "exercises") for p in (ROOT / d).glob("*.ipynb"))
EXERCISES = sorted((ROOT / "exercises").glob("*.ipynb"))


def test_there_are_notebooks():
    assert any(p.parent.name == "book" for p in NOTEBOOKS)
    assert EXERCISES, "exercises/ is empty: run python -m lgp_minimal exercises"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_committed_notebooks_are_output_free(path):
    nb = nbformat.read(path, as_version=4)
    dirty = [i for i, c in enumerate(nb.cells)
             if c.cell_type == "code" and (c.outputs or c.execution_count is not None)]
    assert not dirty, f"{path.name}: cells {dirty} carry outputs; clear them before committing"


@pytest.mark.needs_solutions
def test_exercises_are_generated_from_solutions():
    stale = generate_exercises(ROOT / "solutions", ROOT / "exercises", check=True)
    assert not stale, f"stale: {stale}; run python -m lgp_minimal exercises"


@pytest.fixture(scope="module")
def kernel():
    """One kernel for all blank exercises (each starts with `%reset -f`): a kernel start and the
    imports of torch and the library cost more than running a blank."""
    from jupyter_client.manager import KernelManager
    km = KernelManager(kernel_name="python3")
    km.start_kernel(env=dict(os.environ, LGP_BUDGET="ci", MPLBACKEND="Agg"), cwd=str(ROOT / "exercises"))
    yield km
    km.shutdown_kernel(now=True)


@pytest.mark.parametrize("path", EXERCISES, ids=lambda p: p.name)
def test_every_exercise_check_fails_before_it_is_solved(path, kernel):
    nb = nbformat.read(path, as_version=4)
    nb.cells.insert(0, nbformat.v4.new_code_cell("%reset -f"))        # nothing left from another blank
    checks = [i for i, c in enumerate(nb.cells) if "check" in c.metadata.get("tags", [])]
    assert checks, f"{path.name} has no cell tagged 'check'"
    NotebookClient(nb, km=kernel, timeout=600, allow_errors=True,
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    for i, cell in enumerate(nb.cells):
        errors = [o for o in cell.get("outputs", []) if o.output_type == "error"]
        if i in checks:
            assert errors, f"check cell {i - 1} of {path.name} passes without a solution (vacuous check)"
            assert errors[0].ename in ("NotImplementedError", "AssertionError", "CheckFailed"), \
                f"check cell {i - 1} of {path.name} fails with {errors[0].ename}, not the exercise's error"
        else:
            assert not errors, f"cell {i - 1} of {path.name} (not a check) fails: {errors[0].ename}"


@pytest.mark.parametrize("path", EXERCISES, ids=lambda p: p.name)
def test_every_exercise_is_in_the_course_guide_and_its_chapter(path):
    stem = path.stem                                   # e.g. 05_8_control_exercises
    assert f"`{stem}`" in (ROOT / "docs" / "teaching.md").read_text(), f"docs/teaching.md gives {stem} no week"
    assert f"`exercises/{path.name}`" in (ROOT / "docs" / "chapters.md").read_text(), f"docs/chapters.md lacks {path.name}"
    chapter = ROOT / "book" / f"{stem[:-len('_exercises')]}.ipynb"
    text = "".join(c.source for c in nbformat.read(chapter, as_version=4).cells if c.cell_type == "markdown")
    assert f"exercises/{path.name}" in text, f"{chapter.name} does not point to its exercises"


@pytest.mark.needs_solutions
def test_every_written_question_and_instructor_check_is_tagged_for_the_grader():
    """A rubric in a solution region makes a written question (tag `written`, its points); a check
    tagged `hidden` is a check (tag `check`), and no exercise holds one."""
    import re
    for path in sorted((ROOT / "solutions").glob("*.ipynb")):
        for k, cell in enumerate(nbformat.read(path, as_version=4).cells):
            tags = cell.metadata.get("tags", [])
            found = re.search(r"\*Rubric \((\d+(?:\.\d+)?) points?\b", cell.source)
            if cell.cell_type == "markdown" and found:
                assert "written" in tags and cell.metadata.get("points") == float(found.group(1)), (path.name, k)
            if "written" in tags:
                assert found, (path.name, k, "a written question without its rubric")
            if "hidden" in tags:
                assert "check" in tags, (path.name, k)
    for path in EXERCISES:
        assert not any("hidden" in c.metadata.get("tags", []) for c in nbformat.read(path, as_version=4).cells)
