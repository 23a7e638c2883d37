"""The whole book as one PDF, for reading offline and printing.

The site's sources (``build/site-src``, which ``make book`` writes) are rendered once more by
Jupyter Book's ``singlehtml`` builder, every chapter on one page in the order of the table of
contents; headless Chromium, with the network off, opens that page, waits until MathJax has typeset
every formula, and prints it (A4, with the theme's print styles: no sidebars). Nothing is executed
again: the PDF shows the outputs of the last book build.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from .browser import Browser

PDF_NAME = "lgp-book.pdf"


def chromium() -> str | None:
    """The Chromium executable on the PATH, or None."""
    return next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)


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
    out = build_dir / "site-single"
    if out.exists():
        shutil.rmtree(out)
    jupyter_book = [sys.executable, "-c", "from jupyter_book.cli.main import main; main()"]
    proc = subprocess.run([*jupyter_book, "build", str(src), "--path-output", str(out), "--builder", "singlehtml"],
                          capture_output=True, text=True)
    page = out / "_build" / "singlehtml" / "index.html"
    if proc.returncode != 0 or not page.is_file():
        raise RuntimeError(f"the one-page book did not build:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    target = build_dir / "html" / PDF_NAME
    target.parent.mkdir(parents=True, exist_ok=True)
    with Browser(executable, timeout=120) as browser:
        loaded = browser.load(page.as_uri(), 1000, 1400, settle=settle)
        loaded.pdf(target)
        loaded.close()
    return target
