"""The letters of the book's mathematics against its notation page (``book/02_notation.ipynb``).

:func:`math_symbols` reads the symbols out of the ``$...$`` and ``$$...$$`` mathematics of Markdown
text: single letters, Greek letters and decorated letters (``\\mathbf u``, ``\\mathcal H``), not the
operators, functions and spacing of TeX. :func:`undocumented_symbols` names, for every chapter,
those the notation page does not list, so that the page stays the one place a reader looks a
letter up.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

NOTATION_PAGE = "02_notation.ipynb"
MATH = re.compile(r"\$\$(.+?)\$\$|\$(.+?)\$", re.S)
CODE = re.compile(r"```.*?```|`[^`]*`", re.S)              # code, whose $ are not mathematics
TEXT = re.compile(r"\\(?:text|mathrm|operatorname|textstyle)\{[^}]*\}")
# a decorated letter (the decoration, the letter), or a TeX command or letter (its third group)
SYMBOL = re.compile(r"\\(mathbf|boldsymbol|mathcal|hat|bar|tilde)\s*\{?(\\?[A-Za-z]+)\}?|(\\[A-Za-z]+|[A-Za-z])")
TEX_WORDS = set(r"""\frac \tfrac \dfrac \left \right \big \Big \bigg \Bigg \sum \prod \int \log \exp \sin \cos \tan \det
\tr \diag \min \max \arg \lim \top \cdot \cdots \ldots \dots \quad \qquad \le \ge \leq \geq \ll \gg \in \notin \to
\mapsto \rightarrow \leftarrow \Rightarrow \iff \implies \sim \approx \propto \mid \partial \nabla \infty \times
\circ \odot \otimes \sqrt \mathbb \neq \equiv \lVert \rVert \lvert \rvert \Vert \vert \langle \rangle \lfloor
\rfloor \pm \perp \backslash \underbrace \overbrace \begin \end \tag \label \limits \displaystyle \dot \ddot
\pmatrix \bmatrix \hline \phantom \forall \exists \color \not \setminus \cup \cap \subset \emptyset \mathcal
\mathbf \boldsymbol \hat \bar \tilde \mathrm \text \operatorname \textstyle \aligned""".split())
# spacing and punctuation commands (\, \; \! \|) never match SYMBOL: it needs a letter after the backslash


def math_symbols(markdown: str) -> set[str]:
    """The symbols of the mathematics in ``markdown`` (e.g. ``{"K", "\\sigma", "\\mathcal H"}``;
    a bold, barred or hatted letter counts as the letter)."""
    found = set()
    for display, inline in MATH.findall(CODE.sub(" ", markdown)):
        body = TEXT.sub(" ", display or inline)
        for decoration, base, plain in SYMBOL.findall(body):
            # a bold, barred or hatted letter is that letter; a calligraphic one is its own
            letter = plain or (f"\\mathcal {base}" if decoration == "mathcal" else base)
            if letter not in TEX_WORDS:
                found.add(letter)
    return found


def _markdown(notebook: Path) -> str:
    cells = json.loads(Path(notebook).read_text())["cells"]
    return "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")


def undocumented_symbols(book_dir: Path) -> dict[str, list[str]]:
    """{symbol: the chapters that use it} for every symbol of the chapters' mathematics that the
    notation page's mathematics does not contain; {} when the page lists them all."""
    book_dir = Path(book_dir)
    listed = math_symbols(_markdown(book_dir / NOTATION_PAGE))
    missing: dict[str, list[str]] = {}
    for notebook in sorted(book_dir.glob("*.ipynb")):
        if notebook.name == NOTATION_PAGE:
            continue
        for symbol in sorted(math_symbols(_markdown(notebook)) - listed):
            missing.setdefault(symbol, []).append(notebook.stem)
    return missing
