"""The class's points per student: the table ``grade`` prints and the CSV an LMS gradebook imports.

``grades.csv`` has one row per check; a gradebook wants one row per student and one column per
assignment. :func:`gradebook_csv` writes that (``SUBMISSIONS-gradebook.csv`` beside the grades):
``student``, one column per exercise notebook named with its maximum (``03_3_..._exercises (max 4)``),
and ``total (max T)``; a notebook a student did not hand in is an empty cell. Canvas, Moodle and
most LMS import such a file after mapping the student column to their login names.
"""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

from ..files import atomic_write

STUDENT = "student"


def _totals(rows) -> dict[tuple[str, str], list[float]]:
    totals: dict[tuple[str, str], list[float]] = {}
    for g in rows:
        if g.student == "-":                         # the "grading stopped" row
            continue
        got, top = totals.setdefault((g.student, g.notebook), [0.0, 0.0])
        totals[g.student, g.notebook] = [got + g.points, top + g.max_points]
    return totals


def summary_table(rows) -> str:
    """Points per student and notebook, as Markdown."""
    lines = ["| student | notebook | points | of |", "|---|---|---|---|"]
    lines += [f"| {s} | {n} | {p:g} | {m:g} |" for (s, n), (p, m) in sorted(_totals(rows).items())]
    return "\n".join(lines)


def exercise_name(notebook: str) -> str:
    """The exercise a submitted file is (an LMS's second copy ``x (1).ipynb`` is ``x``)."""
    stem = notebook[:-len(".ipynb")] if notebook.endswith(".ipynb") else notebook
    return re.sub(r"(?:\s*\(\d+\)|[-_ ]\d+|[-_ ]copy)+$", "", stem, flags=re.I)


def gradebook_text(rows) -> str:
    """One row per student, one column per exercise (its points; a second copy of the same
    exercise counts once, with the better score), and the total."""
    best: dict[tuple[str, str], list[float]] = {}
    tops: dict[str, float] = {}
    for (student, notebook), (got, top) in _totals(rows).items():
        name = exercise_name(notebook)
        if (student, name) not in best or got > best[student, name][0]:
            best[student, name] = [got, top]
        tops[name] = max(tops.get(name, 0.0), top)
    exercises = sorted(tops)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([STUDENT] + [f"{e} (max {tops[e]:g})" for e in exercises] + [f"total (max {sum(tops.values()):g})"])
    for student in sorted({s for s, _ in best}):
        cells = [best.get((student, e), [None])[0] for e in exercises]
        writer.writerow([student] + ["" if c is None else f"{c:g}" for c in cells]
                        + [f"{sum(c for c in cells if c is not None):g}"])
    return out.getvalue()


def check_gradebook_path(path: Path) -> None:
    """Refuse to write over a file that is not an earlier gradebook of this grader."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"the gradebook {path} is a folder; give --out another name (the gradebook is named after it)")
    if path.exists():
        try:
            first = path.read_text().split(",", 1)[0]
        except (OSError, UnicodeDecodeError):
            first = None
        if first != STUDENT:
            raise ValueError(f"{path} exists and is not a gradebook of this grader; it is left as it is: move it "
                             "away, or give --out another name (the gradebook is named after it)")


def gradebook_csv(path: Path, rows) -> Path:
    return atomic_write(path, gradebook_text(rows).encode())
