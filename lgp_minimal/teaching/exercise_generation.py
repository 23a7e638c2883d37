"""Generating the student exercises from the solution notebooks (the single source).

A solution notebook marks what the student writes with ``### BEGIN SOLUTION`` / ``### END SOLUTION``
lines. :func:`make_exercise` replaces each region by its ``# Hint:`` lines (kept from inside the
region: what to think about), ``# YOUR CODE HERE`` and ``raise NotImplementedError`` (markdown
regions by "*Your answer here.*"), and clears all outputs. A region's ``# Hint 2:`` lines (which
equation or function) go into a folded "A second hint" below the cell, for a student who needs it. ``python -m lgp_minimal exercises [--check] [--force]`` runs
:func:`generate_exercises`.

A student's work is never lost to a regeneration. Every generated notebook records the fingerprint
of the sources it was generated with (``metadata.lgp_exercise``); :func:`exercise_status` tells a
blank that is merely *out of date* with ``solutions/`` (rewritten) from one that was *edited*
(left alone unless ``force``, and then backed up to ``exercises/.backup/`` first). Students work in
their own copies: :func:`start_exercise` (``python -m lgp_minimal exercises start 03_3``) copies a
blank into ``work/``, which git ignores, and never overwrites a copy that exists.

Two cell tags matter to grading (:mod:`.grading`): ``check`` marks an official check (its
``points`` in the cell's metadata), and a check also tagged ``hidden`` is the instructor's alone:
:func:`make_exercise` leaves it out of the exercise, and ``grade`` runs it. A markdown cell tagged
``written`` is a written question, marked by hand against its rubric (:mod:`.rubric`).
"""
from __future__ import annotations

import hashlib
import json
import re
import shutil
import time
from pathlib import Path

import nbformat

BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
CELL_KEY = "lgp_exercise_cell"     # each generated cell's place in its solution notebook (for grading)
HIDDEN_TAG = "hidden"              # an instructor-only check: in solutions/, never in the exercise


HINT, SECOND_HINT = "# Hint:", "# Hint 2:"


def second_hints(source: str) -> list[str]:
    """The text of a cell's ``# Hint 2:`` lines inside its solution regions."""
    inside, hints = False, []
    for line in source.splitlines():
        stripped = line.strip()
        if stripped.startswith(BEGIN):
            inside = True
        elif stripped.startswith(END):
            inside = False
        elif inside and stripped.startswith(SECOND_HINT):
            hints.append(stripped[len(SECOND_HINT):].strip())
    return hints


def strip_solutions(source: str, markdown: bool = False) -> str:
    """Replace every BEGIN/END SOLUTION region of a cell's source (keeping ``# Hint:`` lines)."""
    out, region, indent = [], None, ""
    for line in source.splitlines():
        stripped = line.strip()
        near = re.match(r"#+\s*(BEGIN|END)\s+SOLUTION\b", stripped, flags=re.I)
        if near and not stripped.startswith((BEGIN, END)):
            marker = BEGIN if near.group(1).upper() == "BEGIN" else END
            raise ValueError(f"the marker {stripped!r} is not {marker!r} (three '#', upper case); as "
                             f"written it would publish the solution in the exercise. Cell:\n{source}")
        if stripped.startswith(BEGIN):
            if region is not None:
                raise ValueError(f"nested {BEGIN!r} in cell:\n{source}")
            region, indent = [], line[: len(line) - len(line.lstrip())]
        elif stripped.startswith(END):
            if region is None:
                raise ValueError(f"{END!r} without {BEGIN!r} in cell:\n{source}")
            if markdown:
                out.append("*Your answer here.*")
            else:
                out.extend(region)
                out.append(f"{indent}# YOUR CODE HERE")
                out.append(f'{indent}raise NotImplementedError("complete this exercise")')
            region = None
        elif region is not None:
            if stripped.startswith(HINT):
                region.append(line)
        else:
            out.append(line)
    if region is not None:
        raise ValueError(f"{BEGIN!r} without {END!r} in cell:\n{source}")
    return "\n".join(out)


def sources_fingerprint(nb: nbformat.NotebookNode) -> str:
    """sha256 of a notebook's cell types and sources (not its outputs: running a blank is not
    editing it)."""
    text = json.dumps([[c.cell_type, c.source] for c in nb.cells])
    return hashlib.sha256(text.encode()).hexdigest()


def is_hidden(cell) -> bool:
    """An instructor-only check (tagged ``hidden``): run by ``grade``, never shipped."""
    return HIDDEN_TAG in cell.get("metadata", {}).get("tags", [])


def make_exercise(solution: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The student version of a solution notebook: regions replaced, instructor-only checks left
    out, outputs cleared, and the fingerprint of its sources recorded."""
    nb = nbformat.from_dict(solution)
    cells = []
    for i, cell in enumerate(nb.cells):
        if is_hidden(cell):
            continue
        cell.metadata[CELL_KEY] = i
        hints = second_hints(cell.source) if cell.cell_type == "code" else []
        if cell.cell_type in ("code", "markdown"):
            cell.source = strip_solutions(cell.source, markdown=cell.cell_type == "markdown")
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
        cells.append(cell)
        if hints:
            hint = nbformat.v4.new_markdown_cell(
                "<details><summary>A second hint</summary>\n\n" + " ".join(hints) + "\n\n</details>")
            if nb.nbformat_minor >= 5:                   # a fixed id, so that the blank is reproducible
                hint["id"] = f"second-hint-{i}"
            else:
                hint.pop("id", None)
            cells.append(hint)
    nb.cells = cells
    nb.metadata.pop("widgets", None)
    nb.metadata["lgp_exercise"] = {"generated_sources": sources_fingerprint(nb)}
    return nb


STATUS_TEXT = {
    "up to date": "up to date",
    "missing": "missing (regenerate with `python -m lgp_minimal exercises`)",
    "out of date": "out of date with solutions/ (regenerate with `python -m lgp_minimal exercises`)",
    "edited": "edited since it was generated: someone's answers may be in it. Regenerating leaves it "
              "alone; `python -m lgp_minimal exercises --force` backs it up to exercises/.backup/ first",
    "orphaned": "has no solution notebook in solutions/",
    "solution unreadable": "its solution notebook in solutions/ cannot be read (truncated, or not a notebook); "
                           "restore it (`git checkout -- solutions/`): the other exercises are regenerated",
    "unreadable": "cannot be read (truncated, or not a notebook) and is left as it is; restore it "
                  "(`git checkout -- exercises/`) or move it away, then regenerate",
}
UNREADABLE = ("solution unreadable", "unreadable")


def _generated(src: Path) -> tuple[nbformat.NotebookNode, str]:
    nb = make_exercise(nbformat.read(src, as_version=4))
    return nb, nbformat.writes(nb) + "\n"


def _survey(solutions_dir: Path, exercises_dir: Path) -> dict[Path, tuple[str, str | None]]:
    """Each exercise notebook's status (a key of ``STATUS_TEXT``) and the text of its blank as
    generated now (None for an orphan)."""
    solutions_dir, exercises_dir = Path(solutions_dir), Path(exercises_dir)
    if not solutions_dir.is_dir():
        raise ValueError(f"solutions_dir {solutions_dir} is not a folder")
    survey = {}
    for src in sorted(solutions_dir.glob("*.ipynb")):
        target = exercises_dir / src.name
        try:
            blank, text = _generated(src)
        except (ValueError, KeyError, AttributeError, UnicodeDecodeError, nbformat.reader.NotJSONError) as err:
            if "would publish the solution" in str(err):   # a marker written wrongly: a real error
                raise ValueError(f"{src}: {err}") from None
            survey[target] = ("solution unreadable", None)
            continue
        if not target.exists():
            state = "missing"
        elif target.read_text() == text:
            state = "up to date"
        else:
            try:
                current = nbformat.read(target, as_version=4)
            except (ValueError, KeyError, AttributeError, UnicodeDecodeError, nbformat.reader.NotJSONError):
                survey[target] = ("unreadable", text)
                continue
            recorded = current.metadata.get("lgp_exercise", {}).get("generated_sources")
            untouched = sources_fingerprint(current) in (recorded, blank.metadata["lgp_exercise"]["generated_sources"])
            state = "out of date" if untouched else "edited"
        survey[target] = (state, text)
    if exercises_dir.is_dir():
        wanted = {src.name for src in solutions_dir.glob("*.ipynb")}
        survey.update({p: ("orphaned", None) for p in sorted(exercises_dir.glob("*.ipynb")) if p.name not in wanted})
    return survey


def exercise_status(solutions_dir: Path, exercises_dir: Path) -> dict[Path, str]:
    """Each exercise notebook's status (a key of ``STATUS_TEXT``)."""
    return {path: state for path, (state, _) in _survey(solutions_dir, exercises_dir).items()}


def generate_exercises(solutions_dir: Path, exercises_dir: Path, check: bool = False,
                       force: bool = False) -> list[Path]:
    """Write exercises/ from solutions/; with ``check``, write nothing and return the stale files.

    A notebook edited since it was generated is left as it is (and returned among the stale ones)
    unless ``force``; then it is first copied to ``exercises/.backup/NAME.<time>.ipynb``. Returns the
    files written (with ``check``: those missing, out of date, edited or orphaned).
    """
    exercises_dir = Path(exercises_dir)
    survey = _survey(solutions_dir, exercises_dir)
    if check:
        return [p for p, (state, _) in survey.items() if state != "up to date"]
    written = []
    for target, (state, text) in survey.items():
        if state in ("missing", "out of date") or (state == "edited" and force):
            if state == "edited":
                backup = exercises_dir / ".backup" / f"{target.stem}.{time.strftime('%Y%m%d-%H%M%S')}.ipynb"
                backup.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(target, backup)
            exercises_dir.mkdir(parents=True, exist_ok=True)
            target.write_text(text)
            written.append(target)
    return written


def start_exercise(name: str, exercises_dir: Path, work_dir: Path) -> Path:
    """Copy the blank exercise whose file name contains ``name`` into ``work_dir`` for a student to
    fill in; refuses to overwrite a copy that exists. Returns the copy's path."""
    exercises_dir, work_dir = Path(exercises_dir), Path(work_dir)
    matches = [p for p in sorted(exercises_dir.glob("*.ipynb")) if name in p.stem]
    if len(matches) != 1:
        names = ", ".join(p.stem for p in sorted(exercises_dir.glob("*.ipynb")))
        raise ValueError(f"{'no' if not matches else 'more than one'} exercise matches {name!r}; "
                         f"the exercises are: {names}")
    target = work_dir / matches[0].name
    if target.exists():
        raise FileExistsError(f"{target} exists (your work so far); open it, or move it away to start again")
    work_dir.mkdir(parents=True, exist_ok=True)
    shutil.copy2(matches[0], target)
    return target
