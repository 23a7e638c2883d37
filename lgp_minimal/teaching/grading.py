"""Grading a class: every submitted exercise notebook run against the official checks.

``python -m lgp_minimal grade SUBMISSIONS/`` (:func:`grade`) takes every ``*.ipynb`` under
``SUBMISSIONS`` (one folder per student: ``SUBMISSIONS/<student>/<exercise>.ipynb``), and for each

1. finds its solution notebook in ``solutions/`` by file name;
2. replaces its check cells (tagged ``check``) with the official ones from the solution, at the
   places the exercise had them (each generated cell remembers its place in
   ``metadata.lgp_exercise_cell``), so that no edited, deleted or added check counts;
3. runs it in a fresh kernel (at the ``ci`` budget unless ``LGP_BUDGET`` says otherwise) with a
   time limit per cell, past errors, crashes and endless loops
   (an interrupted cell fails, the next ones still run);
4. scores each official check: its ``points`` (cell metadata, default 1) if the cell ran without an
   error, else 0 with the error's message.

It writes ``grades.csv`` (student, notebook, check, points, max, message) and returns the rows;
``summary_table`` gives the points per student and notebook.
"""
from __future__ import annotations

import csv
import copy
from dataclasses import dataclass
from pathlib import Path

import nbformat

from .exercise_generation import CELL_KEY

CHECK_TAG = "check"


@dataclass
class Grade:
    student: str
    notebook: str
    check: str
    points: float
    max_points: float
    message: str


def _is_check(cell) -> bool:
    return CHECK_TAG in cell.get("metadata", {}).get("tags", [])


def official_checks(solution: nbformat.NotebookNode) -> list[tuple[int, nbformat.NotebookNode]]:
    """(index in the solution, cell) of every check cell of a solution notebook."""
    return [(i, c) for i, c in enumerate(solution.cells) if c.cell_type == "code" and _is_check(c)]


def with_official_checks(submission: nbformat.NotebookNode,
                         solution: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The submission with its check cells replaced by the solution's: every cell tagged ``check``
    or standing where a check stood is dropped, and each official check goes back before the first
    kept cell that came after it in the exercise (or, for a notebook without the cells' places,
    where its k-th check cell was)."""
    checks = official_checks(solution)
    nb = copy.deepcopy(submission)
    pending = [(k, i, _graded(official, k)) for k, (i, official) in enumerate(checks)]
    cells = []
    if any(CELL_KEY in c.metadata for c in nb.cells):
        places = {i for i, _ in checks}
        for c in nb.cells:
            place = c.metadata.get(CELL_KEY)
            if _is_check(c) or place in places:
                continue
            while pending and place is not None and pending[0][1] < place:
                cells.append(pending.pop(0)[2])
            cells.append(c)
    else:
        for c in nb.cells:
            if not _is_check(c):
                cells.append(c)
            elif pending:
                cells.append(pending.pop(0)[2])
    nb.cells = cells + [cell for _, _, cell in pending]
    return nb


def _graded(official, k: int):
    cell = copy.deepcopy(official)
    cell.outputs, cell.execution_count = [], None
    cell.metadata["grade_id"] = f"check {k + 1}"
    return cell


def _run(nb: nbformat.NotebookNode, cwd: Path, timeout: int) -> nbformat.NotebookNode:
    import os

    from nbclient import NotebookClient

    from ..budget import BUDGET_ENV_VAR

    env = dict(os.environ)
    env.setdefault(BUDGET_ENV_VAR, "ci")              # the checks need no more than the ci sizes
    env.setdefault("MPLBACKEND", "Agg")
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", allow_errors=True,
                            interrupt_on_timeout=True, resources={"metadata": {"path": str(cwd)}})
    try:
        client.execute(env=env)
    except Exception as exc:                          # the kernel died: the remaining checks score 0
        nb.metadata["grading_error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
    return nb


def _score(cell, ran_all: str | None) -> tuple[bool, str]:
    errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
    if errors:
        e = errors[0]
        if e.get("ename") == "KeyboardInterrupt":
            return False, "interrupted: ran past the time limit"
        first = str(e.get("evalue") or "").strip().splitlines()
        return False, f"{e.get('ename')}: {first[0][:300] if first else ''}"
    if cell.get("execution_count") is None:
        return False, f"did not run ({ran_all})" if ran_all else "did not run"
    return True, "passed"


def grade_notebook(path: Path, student: str, solutions_dir: Path, timeout: int = 120) -> list[Grade]:
    """Grade one submitted notebook; one row per official check."""
    solution_path = Path(solutions_dir) / path.name
    if not solution_path.exists():
        return [Grade(student, path.name, "-", 0, 0, f"no exercise of this name in {solutions_dir}")]
    solution = nbformat.read(solution_path, as_version=4)
    checks = official_checks(solution)
    try:
        submission = nbformat.read(path, as_version=4)
    except Exception as exc:
        return [Grade(student, path.name, f"check {k + 1}", 0, float(c.metadata.get("points", 1)),
                      f"the notebook cannot be read: {type(exc).__name__}") for k, (_, c) in enumerate(checks)]
    graded = _run(with_official_checks(submission, solution), path.parent, timeout)
    problem = graded.metadata.get("grading_error")
    rows = []
    for cell in graded.cells:
        if "grade_id" in cell.get("metadata", {}):
            ok, message = _score(cell, problem)
            top = float(cell.metadata.get("points", 1))
            rows.append(Grade(student, path.name, cell.metadata["grade_id"], top if ok else 0.0, top, message))
    return rows


def grade(submissions_dir: Path, solutions_dir: Path, out_csv: Path | None = None,
          timeout: int = 120) -> list[Grade]:
    """Grade every ``*.ipynb`` under ``submissions_dir``; writes ``out_csv`` (default
    ``submissions_dir/grades.csv``) and returns the rows."""
    submissions_dir = Path(submissions_dir)
    if not submissions_dir.is_dir():
        raise ValueError(f"{submissions_dir} is not a folder of submissions")
    rows = []
    for path in sorted(submissions_dir.rglob("*.ipynb")):
        if ".ipynb_checkpoints" in path.parts:
            continue
        relative = path.relative_to(submissions_dir)
        student = relative.parts[0] if len(relative.parts) > 1 else "-"
        rows += grade_notebook(path, student, solutions_dir, timeout)
    out_csv = Path(out_csv) if out_csv else submissions_dir / "grades.csv"
    with open(out_csv, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["student", "notebook", "check", "points", "max", "message"])
        writer.writerows([[g.student, g.notebook, g.check, g.points, g.max_points, g.message] for g in rows])
    return rows


def summary_table(rows: list[Grade]) -> str:
    """Points per student and notebook, as Markdown."""
    totals: dict[tuple[str, str], list[float]] = {}
    for g in rows:
        got, top = totals.setdefault((g.student, g.notebook), [0.0, 0.0])
        totals[g.student, g.notebook] = [got + g.points, top + g.max_points]
    lines = ["| student | notebook | points | of |", "|---|---|---|---|"]
    lines += [f"| {s} | {n} | {p:g} | {m:g} |" for (s, n), (p, m) in sorted(totals.items())]
    return "\n".join(lines)
