"""Written questions, marked by hand: the rubric file that ``grade`` reads.

A solution notebook's written question is a markdown cell tagged ``written``, with its rubric inside
the solution region and its ``points`` in the cell's metadata. No check can mark prose, so the
instructor enters the points in a CSV, the *rubric file* (default ``SUBMISSIONS-rubric.csv``
beside the grades), one row per student, notebook and question::

    student,notebook,question,max,points,comment,answer
    alice,06_1_sparse_gps_exercises.ipynb,written 1,2,1.5,"no word on minibatches",...

:func:`template` writes that file the first time ``grade`` runs, with each student's answer in the
last column for marking in a spreadsheet (a question left as "*Your answer here.*" is entered as 0,
"no answer written"); later runs read it (:func:`read_marks`) and never write over it. A row
whose ``points`` is empty is "not marked yet". Everything wrong with the file (points that are not
a number in [0, max], a row naming no submission or no question, a row twice) is one error naming
its line, before any notebook runs.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import nbformat

from ..files import atomic_write
from .exercise_generation import CELL_KEY, strip_solutions

WRITTEN_TAG = "written"
COLUMNS = ["student", "notebook", "question", "max", "points", "comment", "answer"]
BLANK_ANSWER = "*Your answer here.*"


@dataclass(frozen=True)
class Question:
    name: str            # "written 1", "written 2", ...
    place: int           # the cell's index in the solution notebook
    points: float
    prompt: str          # the cell as the exercise shows it (the question, before the answer)


def written_questions(solution: nbformat.NotebookNode) -> list[Question]:
    """The written questions of a solution notebook, in order."""
    found = []
    for i, cell in enumerate(solution.cells):
        if cell.cell_type == "markdown" and WRITTEN_TAG in cell.get("metadata", {}).get("tags", []):
            prompt = strip_solutions(cell.source, markdown=True).split(BLANK_ANSWER)[0]
            found.append(Question(f"written {len(found) + 1}", i, float(cell.metadata.get("points", 1)), prompt))
    return found


def answer(submission: nbformat.NotebookNode, question: Question) -> str:
    """The student's answer to ``question``: the text of the cell standing at its place, without
    the question's own text; "" when it still reads "*Your answer here.*" or the cell is gone."""
    for cell in submission.cells:
        if cell.cell_type == "markdown" and cell.get("metadata", {}).get(CELL_KEY) == question.place:
            text = cell.source
            if text.startswith(question.prompt):
                text = text[len(question.prompt):]
            text = text.strip()
            return "" if text == BLANK_ANSWER else text
    return ""


class RubricError(ValueError):
    """The rubric file cannot be read as marks: named with its line and the fix."""


def read_marks(path: Path, expected: dict[tuple[str, str, str], float]) -> dict[tuple[str, str, str], tuple[float | None, str]]:
    """(points or None for "not marked yet", comment) per (student, notebook, question) of the
    rubric file at ``path``. ``expected``: the maximum of every question a submission has."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise RubricError(f"--rubric {path} cannot be read ({type(err).__name__}); give a CSV with the "
                          f"columns {', '.join(COLUMNS[:5])}") from None
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in ("student", "notebook", "question", "points") if c not in (reader.fieldnames or [])]
    if missing:
        raise RubricError(f"--rubric {path} has no column {', '.join(missing)}; its first line must name the "
                          f"columns {', '.join(COLUMNS)} (move it away and `grade` writes a template there)")
    marks = {}
    for line, row in enumerate(reader, start=2):
        key = (row["student"] or "", row["notebook"] or "", row["question"] or "")
        where = f"--rubric {path}, line {line}"
        if key not in expected:
            raise RubricError(f"{where}: no submission has {'/'.join(key)}; correct the student, notebook "
                              "or question (the submissions' and questions' names are in the grades CSV) "
                              "or delete the line")
        if key in marks:
            raise RubricError(f"{where}: {'/'.join(key)} is marked twice; keep one line")
        raw = (row["points"] or "").strip()
        points = None
        if raw:
            try:
                points = float(raw)
            except ValueError:
                points = float("nan")
            if not 0 <= points <= expected[key]:
                raise RubricError(f"{where}: points {raw!r} for {'/'.join(key)} is not a number from 0 to "
                                  f"{expected[key]:g}; enter the points, or leave the cell empty for "
                                  "\"not marked yet\"")
        marks[key] = (points, (row.get("comment") or "").strip())
    return marks


def template(path: Path, rows: list[tuple[str, str, Question, str]]) -> Path:
    """Write a new rubric file at ``path``: one row per (student, notebook, question, answer), points
    empty except a 0 for an answer never written."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(COLUMNS)
    for student, notebook, question, written in rows:
        points, comment = ("", "") if written else (0, "no answer written")
        writer.writerow([student, notebook, question.name, f"{question.points:g}", points, comment, written])
    return atomic_write(path, text.getvalue().encode())
