"""The chapters of the book as notebooks: which ones a build takes, and what each says of itself.

Used by the book build (``book.py``: the chapters to execute, the introduction's reading order)
and by the site (``site.py``: the page titles).
"""
from __future__ import annotations

from pathlib import Path

import nbformat


def chapter_title(nb: nbformat.NotebookNode, fallback: str) -> str:
    """The chapter's title: its first Markdown heading, or ``fallback`` if it has none."""
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.splitlines():
                if line.startswith("#"):
                    return line.lstrip("#").strip()
    return fallback


def read_first(nb: nbformat.NotebookNode) -> str:
    """The chapter's own ``**Read first**:`` line (what to read before it), or ""."""
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for paragraph in cell.source.split("\n\n"):
                if paragraph.startswith("**Read first**"):
                    return " ".join(paragraph.split(":", 1)[1].split())
    return ""


def select_chapters(book_dir: Path, only: list[str] | None) -> list[Path]:
    """Notebooks of ``book_dir`` in order; ``only`` keeps those whose name contains a given string."""
    chapters = sorted(p for p in Path(book_dir).glob("*.ipynb"))
    if not chapters:
        raise SystemExit(f"no chapter notebooks in {book_dir}")
    if not only:
        return chapters
    chosen = [p for p in chapters if any(o == p.stem or o in p.stem for o in only)]
    if not chosen:
        raise SystemExit(f"no chapter matches {only}; chapters are: "
                         + ", ".join(p.stem for p in chapters))
    return chosen
