"""The whole book as one PDF, for reading offline and printing.

The site's sources (``build/site-src``, which ``make book`` writes) are rendered once more by
Jupyter Book's ``singlehtml`` builder, every chapter on one page in the order of the table of
contents; headless Chromium, with the network off, opens that page, waits until MathJax has typeset
every formula, and prints it (A4, with the theme's print styles: no sidebars). Nothing is executed
again: the PDF shows the outputs of the last book build.
"""
from __future__ import annotations

from pathlib import Path

from .browser import Browser, chromium
from .site import jupyter_book

PDF_NAME = "lgp-book.pdf"


def build_pdf(build_dir: Path, settle: float = 300) -> Path:
    """``build_dir/html/lgp-book.pdf`` from ``build_dir/site-src``; returns its path. ``settle``:
    the most seconds to wait for MathJax on the one long page."""
    build_dir = Path(build_dir)
    src = build_dir / "site-src"
    if not (src / "_config.yml").is_file():
        raise RuntimeError(f"no book sources in {src}: run `make book` first (it writes them)")
    executable = chromium()
    if executable is None:
        raise RuntimeError("no Chromium found; install it (Debian: apt-get install chromium) to print the book")
    page = jupyter_book(src, build_dir / "site-single", "singlehtml")
    target = build_dir / "html" / PDF_NAME
    target.parent.mkdir(parents=True, exist_ok=True)
    with Browser(executable, timeout=120) as browser:
        loaded = browser.load(page.as_uri(), 1000, 1400, settle=settle)
        loaded.pdf(target)
        loaded.close()
    return target
