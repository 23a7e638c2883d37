"""Generating the student exercises from the solution notebooks (the single source).

A solution notebook marks what the student writes with ``### BEGIN SOLUTION`` / ``### END SOLUTION``
lines. :func:`make_exercise` replaces each region by its ``# Hint:`` lines (kept from inside the
region), ``# YOUR CODE HERE`` and ``raise NotImplementedError`` (markdown regions by "*Your answer
here.*"), and clears all outputs. ``python -m lgp_minimal exercises [--check]`` runs
:func:`generate_exercises`.
"""
from __future__ import annotations

from pathlib import Path

import nbformat

BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"


def strip_solutions(source: str, markdown: bool = False) -> str:
    """Replace every BEGIN/END SOLUTION region of a cell's source (keeping ``# Hint:`` lines)."""
    out, region, indent = [], None, ""
    for line in source.splitlines():
        stripped = line.strip()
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
            if stripped.startswith("# Hint:"):
                region.append(line)
        else:
            out.append(line)
    if region is not None:
        raise ValueError(f"{BEGIN!r} without {END!r} in cell:\n{source}")
    return "\n".join(out)


def make_exercise(solution: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The student version of a solution notebook: regions replaced, outputs cleared."""
    nb = nbformat.from_dict(solution)
    for cell in nb.cells:
        if cell.cell_type in ("code", "markdown"):
            cell.source = strip_solutions(cell.source, markdown=cell.cell_type == "markdown")
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    nb.metadata.pop("widgets", None)
    return nb


def generate_exercises(solutions_dir: Path, exercises_dir: Path, check: bool = False) -> list[Path]:
    """Write exercises/ from solutions/; with ``check``, write nothing and return the stale files.

    Returns the files written (or, with ``check``, those missing, different or orphaned).
    """
    solutions_dir, exercises_dir = Path(solutions_dir), Path(exercises_dir)
    if not solutions_dir.is_dir():
        raise ValueError(f"solutions_dir {solutions_dir} is not a folder")
    changed = []
    wanted = set()
    for src in sorted(solutions_dir.glob("*.ipynb")):
        target = exercises_dir / src.name
        wanted.add(target.name)
        text = nbformat.writes(make_exercise(nbformat.read(src, as_version=4))) + "\n"
        if not target.exists() or target.read_text() != text:
            changed.append(target)
            if not check:
                exercises_dir.mkdir(parents=True, exist_ok=True)
                target.write_text(text)
    if exercises_dir.is_dir():
        changed += [p for p in sorted(exercises_dir.glob("*.ipynb")) if p.name not in wanted]
    return changed
