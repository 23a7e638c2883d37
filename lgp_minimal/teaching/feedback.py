"""Per-student feedback: each graded notebook kept, executed, with its scores at the top.

``grade`` writes ``SUBMISSIONS-feedback/<student>/<notebook>.ipynb`` beside the grades: the notebook
as the grader ran it (the student's cells and outputs, the official checks and their messages),
opening with a table of the points per check and written question. The grader's own cells (the
guard before each check) and the token each check prints are taken out, and an instructor-only
check shows its result but not its code, so the feedback can be handed back as it is.

The folder is built beside its final place and moved there when grading ends (also when it is
interrupted: then it holds the notebooks graded so far). A folder of that name that the grader did
not write (no :data:`MARKER` file in it) is never replaced.
"""
from __future__ import annotations

import copy
import shutil
import tempfile
from pathlib import Path

import nbformat

from .exercise_generation import is_hidden

MARKER = ".lgp-feedback"           # in every feedback folder the grader wrote, and only there
GUARD_KEY = "lgp_grader_guard"     # metadata of the grader's guard cells
HIDDEN_SOURCE = "# an instructor-only check: its code stays with the instructor; its result is below"


def check_folder(folder: Path) -> None:
    """Refuse a feedback folder the grader would have to write over without having made it."""
    folder = Path(folder)
    if folder.exists() and not (folder.is_dir() and (folder / MARKER).exists()):
        raise ValueError(f"the feedback folder {folder} exists and was not written by `grade`; it is left as it "
                         "is: move it away, or give --out another name (the feedback folder is named after it)")


def feedback_notebook(graded: nbformat.NotebookNode | None, student: str, notebook: str, rows, token: str) -> nbformat.NotebookNode:
    """The notebook handed back: a score table, then ``graded`` (the executed notebook, or nothing
    when it could not be read) without the grader's cells, tokens and hidden code."""
    got, top = sum(g.points for g in rows), sum(g.max_points for g in rows)
    lines = [f"# Feedback: {notebook}", "", f"**{student}: {got:g} of {top:g} points.**", "",
             "| check | points | of | message |", "|---|---|---|---|"]
    lines += [f"| {g.check} | {g.points:g} | {g.max_points:g} | {g.message.replace('|', '/')} |" for g in rows]
    nb = nbformat.v4.new_notebook() if graded is None else copy.deepcopy(graded)
    scores = nbformat.v4.new_markdown_cell("\n".join(lines))
    if nb.nbformat_minor < 5:                         # cell ids exist from nbformat 4.5 on
        scores.pop("id", None)
    cells = [scores]
    for cell in nb.cells:
        if cell.get("metadata", {}).get(GUARD_KEY):
            continue
        if cell.cell_type == "code":
            cell.source = "\n".join(l for l in cell.source.split("\n") if token not in l)
            for out in cell.get("outputs", []):
                if out.get("output_type") == "stream" and token in out.get("text", ""):
                    out["text"] = "".join(l for l in out["text"].splitlines(True) if token not in l)
                if out.get("output_type") == "error":      # the traceback quotes the check's last line
                    out["traceback"] = ["\n".join(l for l in frame.split("\n") if token not in l)
                                        for frame in out.get("traceback", [])]
            cell.outputs = [o for o in cell.get("outputs", []) if o.get("output_type") != "stream" or o["text"]]
            if is_hidden(cell):
                cell.source = HIDDEN_SOURCE
        cells.append(cell)
    nb.cells = cells
    nb.metadata.pop("grading_error", None)
    return nb


class FeedbackFolder:
    """Feedback notebooks written into a staging folder beside ``folder``; :meth:`publish` moves it
    into place (replacing only a feedback folder the grader wrote before)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        check_folder(self.folder)
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(prefix=f".{self.folder.name}.", dir=self.folder.parent))
        (self.staging / MARKER).write_text("written by python -m lgp_minimal grade; replaced by its next run\n")

    def write(self, student: str, notebook: str, nb: nbformat.NotebookNode) -> None:
        target = self.staging / student / notebook
        target.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, target)

    def discard(self) -> None:
        """Remove the staging folder (grading failed before there was anything to publish)."""
        shutil.rmtree(self.staging, ignore_errors=True)

    def publish(self) -> Path:
        check_folder(self.folder)
        if self.folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.folder.name}.old.", dir=self.folder.parent))
            self.folder.rename(old / "previous")
            self.staging.rename(self.folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            self.staging.rename(self.folder)
        return self.folder
