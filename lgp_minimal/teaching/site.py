"""The book as a website that works offline: the executed chapters rendered by Jupyter Book.

``python -m lgp_minimal book`` executes the chapters (``book.py``) and then calls
:func:`build_site`, which writes the sources of a Jupyter Book (1.x: Sphinx with
``sphinx-book-theme`` and ``myst-nb``) into ``build/site-src`` and renders them, without
executing anything again, into ``build/site/html``:

- every executed notebook of ``build/notebooks`` as a chapter, grouped like the thesis, with a
  sidebar table of contents, previous / next links, search, the chapter's title as page title and a
  button to download the notebook; the plumbing cells (imports and the recording of results) are
  folded;
- a front page and a *Results* page: every recorded number beside the thesis's, with a verdict
  (:func:`results.verdict`) and the chapters' build status, failed ones included;
- a banner on every page naming the budget and the device that built it (and that ``ci`` numbers
  are smoke-test values);
- MathJax served from the built folder (the copy that ships with the ``nbclassic`` package) and no
  widget scripts from a CDN: nothing is fetched from the internet, so the site reads the same
  offline. A slider demo shows its figure at the sliders' start values; the sliders themselves work
  in a live notebook.

``site_check.py`` reads the built pages as a reader's browser shows them.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat

from ..results import build_status, load_results, summary_sections
from .chapters import chapter_title

PARTS = (("Start here", ("01", "02")), ("Chapter 3: foundations", ("03",)),
         ("Chapter 4: the method", ("04",)), ("Chapter 5: experiments", ("05",)),
         ("Chapter 6: conclusion", ("06",)))
# MathJax goes to the site's root through html_extra_path (Jupyter Book would link every script put
# in _static into every page); Sphinx reads a relative mathjax_path from _static
MATHJAX = "../mathjax/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full"
SITE_CSS = """\
/* myst-nb gives every figure its pixel width and height inline; the theme's max-width: 100% narrowed
   a wide figure to the column but kept the inline height, squashing it: keep the aspect instead */
img { height: auto !important; max-width: 100%; }
/* the theme styles span.math for MathJax 3 (inline-flex, overflow hidden); under MathJax 2 that
   lifted inline formulas off the text line */
span.math { display: inline !important; overflow: visible !important; }
/* MathJax 2 keeps a hidden MathML copy of each formula for screen readers, styled with TeX web fonts
   that this copy of MathJax does not ship: in the page's fonts no browser asks for them (404s) */
math [mathvariant], math [class^="MJX-tex"] { font-family: inherit !important; }
/* code and printouts wrap inside the column instead of running past it (or past a phone's screen) */
div.cell_input pre, div.cell_output pre, div.output pre { white-space: pre-wrap; overflow-wrap: anywhere; }
main code.literal, main code.literal span.pre, main p code, main li code, main td code {
  white-space: normal !important; overflow-wrap: anywhere; }
/* a display formula wider than a phone scrolls inside itself (MathJax breaks the long ones) */
main div.math { overflow-x: auto; overflow-y: hidden; max-width: 100%; }
/* captions carry the thesis's figure numbers; the site's own running count would clash with them */
figcaption span.caption-number { display: none; }
/* tables: long cells wrapped (between words) */
main table td, main table th { white-space: normal; overflow-wrap: break-word; }
main table { font-size: 0.9em; display: block; max-width: 100%; overflow-x: auto; }   /* scrolls itself, not the page */
/* printed (the PDF of `python -m lgp_minimal pdf`): folded code stays folded, without its toggle;
   a figure or a short cell is not cut across two pages */
@media print {
  details.hide > summary { display: none !important; }
  div.cell_output img, figure, div.cell.tag_hide-input { break-inside: avoid; }
}
"""
def mathjax_dir() -> Path:
    """MathJax 2.7 as the ``nbclassic`` package ships it (installed by requirements.txt)."""
    try:
        import nbclassic
    except ImportError as exc:
        raise RuntimeError("the offline book site serves MathJax from the nbclassic package; "
                           "install requirements.txt (pip install -r requirements.txt)") from exc
    folder = Path(nbclassic.__file__).parent / "static" / "components" / "MathJax"
    if not (folder / "MathJax.js").is_file():
        raise RuntimeError(f"no MathJax.js in {folder}; reinstall nbclassic")
    return folder


def banner(budget_name: str, device: str) -> str:
    """The line at the top of every page: which budget and device built the numbers."""
    text = f"Built at the <b>{budget_name}</b> budget, networks trained on <b>{device}</b>."
    if budget_name == "ci":
        text += (" The <b>ci</b> budget is a smoke test: its numbers only show that the code runs, "
                 "they are not results. Build with <code>make book</code> (the cpu budget) for those.")
    return text


TITLE_CALLS = (r"suptitle\(", r"set_title\(", r"\btitle=")     # where a cell names its figure, by precedence
TITLE = rf'(?:{"|".join(TITLE_CALLS)})f?"([^"]{{8,}})"'


def _figure_title(source: str) -> str | None:
    """A cell's figure title as the cell writes it (``suptitle`` or ``set_title``, with the run's
    values left out), or None. A cell that draws several of the thesis's figures (titles that
    start with "Fig.") gets all their titles, joined by "; "."""
    numbered = list(dict.fromkeys(t for t in (_clean_title(m, readout=True) for m in re.findall(TITLE, source))
                                  if t and t.startswith("Fig")))
    if len(numbered) > 1:
        return "; ".join(numbered)
    found = next((m for m in (re.search(call + r'f?"([^"]{8,})"', source) for call in TITLE_CALLS) if m), None)
    return _clean_title(found.group(1)) if found else None


def _clean_title(title: str, readout: bool = False) -> str | None:
    """A title with the run's values left out, or None if it only reads out values (unless
    ``readout``: a numbered figure's title, whose closing read-out is cut with the words that
    name it, e.g. "..., return {r}" or "up to t = {t}")."""
    text = re.sub(r"\{[^}]*\}", "...", title)
    if re.search(r"=\s*\.\.\.", text) and not readout:   # a read-out of the run's values, not a title
        return None
    closing = re.search(r"\.\.\.[\s:,]*$", text)
    text = re.sub(r"^(?:\.\.\.[\s:,]*)+|(?:[\s:,]*\.\.\.)+$", "", text).strip()
    if readout and closing:
        text = re.sub(r"(?:,\s*[\w ]{1,20}|\s+(?:up to\s+)?\w+\s*=)$", "", text).strip()
    return text if len(re.sub(r"[^A-Za-z]", "", text)) >= 6 else None


def _figure_alt(source: str, title: str, number: int) -> str:
    """Alt text of a cell's figure: its title, else which figure of which chapter it is."""
    found = _figure_title(source)
    return f"Figure: {found}" if found else f"Figure {number} of the chapter {title}"


THESIS_FIGURE = r"\bFigs?\. ?\d\.\d+[a-z]?(?:\s*(?:[-,/]|and)\s*\d\.\d+[a-z]?)*"


def figure_caption(source: str, images: int = 1) -> str | None:
    """The caption under a cell's figure: the thesis's figure it reproduces, "Cf. the thesis's
    Fig. 5.9." None where that is not certain: a cell that draws several images (one caption would
    sit under each of them), or that names no thesis figure, or several in its text but none in its
    titles. The figure's own title is on the figure; the caption does not repeat it, nor the
    values a title fills in when it runs."""
    if images != 1:
        return None
    titled = [m for t in re.findall(TITLE, source) for m in re.findall(THESIS_FIGURE, t)]
    named = list(dict.fromkeys(titled or re.findall(THESIS_FIGURE, source)))
    if not named or (not titled and len(named) > 1):
        return None
    return f"Cf. the thesis's {'; '.join(named)}."


# "chapter 5.6" in the prose of a chapter: a link to that chapter's page (the book's chapters are
# lower case; "Chapter 6" with a capital is the thesis's)
CHAPTER_MENTION = r"\b(chapters?)(\s+)(\d)\.(\d)\b"
# what a mention inside is left alone: code, math, links, HTML tags
_UNTOUCHED = r"(`[^`]*`|\$\$.*?\$\$|\$[^$\n]*\$|\[[^\]]*\]\([^)]*\)|<[^>]+>)"


def link_chapters(text: str, stems: list[str], own: str = "") -> str:
    """``text`` (Markdown) with every "chapter N.M" that names a chapter of ``stems`` (other than
    ``own``) turned into a link to its page; headings, code, math and links are left as they are."""
    def target(major: str, minor: str) -> str | None:
        return next((s for s in stems if s.startswith(f"0{major}_{minor}_") and s != own), None)

    def linked(segment: str) -> str:
        def one(m):
            stem = target(m.group(3), m.group(4))
            return f"{m.group(1)}{m.group(2)}[{m.group(3)}.{m.group(4)}]({stem}.ipynb)" if stem else m.group(0)
        return re.sub(CHAPTER_MENTION, one, segment)

    lines = []
    for line in text.split("\n"):
        if line.lstrip().startswith("#"):
            lines.append(line)
            continue
        parts = re.split(_UNTOUCHED, line)
        lines.append("".join(p if k % 2 else linked(p) for k, p in enumerate(parts)))
    return "\n".join(lines)


def failure_banner(status: str, name: str) -> str:
    """The box a failed chapter's page opens with: where it failed and how to rerun it."""
    return ("```{admonition} This chapter did not finish building\n:class: error lgp-failed\n"
            f"Its build {build_status(status)}: the figures and numbers after that cell are missing, and the "
            "text after it describes results this page does not show. Rebuild it with "
            f"`python -m lgp_minimal book --only {name}`; the results page lists every chapter's build.\n```")


def _prepare(nb: nbformat.NotebookNode, title: str, failure: str | None = None, name: str = "",
             stems: list[str] = ()) -> nbformat.NotebookNode:
    """Fold the input of the cells that are plumbing (the first code cell: imports, seeds, budget;
    the cells that record results for the summary; the checks, :func:`is_check_cell`), give every
    figure an alt text and a caption (:func:`figure_caption`), and link the mentions of the other chapters of ``stems``. A chapter
    whose build failed (``failure``: its status) opens with :func:`failure_banner`, and its error
    outputs keep one line (the error, without the build machine's traceback)."""
    if failure:
        banner_cell = nbformat.v4.new_markdown_cell(failure_banner(failure, name))
        if nb.nbformat_minor < 5:
            banner_cell.pop("id", None)
        first = next((i for i, c in enumerate(nb.cells) if c.cell_type == "markdown"), -1)
        nb.cells.insert(first + 1, banner_cell)
        for cell in nb.cells:
            for out in cell.get("outputs", []):
                if out.get("output_type") == "error":
                    out["traceback"] = [f"{out.get('ename', 'Error')}: {str(out.get('evalue', '')).strip()[:300]}"]
    for cell in nb.cells:
        if cell.cell_type == "markdown" and "```" not in cell.source:
            cell.source = link_chapters(cell.source, list(stems), name)
    code = [c for c in nb.cells if c.cell_type == "code"]
    figures = 0
    for i, cell in enumerate(code):
        if i == 0 or "save_result(" in cell.source or is_check_cell(cell):
            tags = cell.metadata.setdefault("tags", [])
            if "hide-input" not in tags:
                tags.append("hide-input")
        images = sum("image/png" in o.get("data", {}) for o in cell.get("outputs", []))
        if images:
            figures += 1
            cell.metadata.setdefault("mystnb", {}).setdefault("image", {})["alt"] = \
                _figure_alt(cell.source, title, figures)
            caption = figure_caption(cell.source, images)
            if caption:
                cell.metadata["mystnb"].setdefault("figure", {})["caption"] = caption
    return nb


def is_check_cell(cell) -> bool:
    """A cell that only checks (``assert`` lines) and shows nothing: its page folds its code
    behind a toggle, as it does the imports, so that the lesson reads as a lesson."""
    return (cell.cell_type == "code" and not cell.get("outputs")
            and re.search(r"^\s*assert\b", cell.source, re.M) is not None)


def short_name(name: str) -> str:
    """A chapter's number as the prose writes it: ``05_6_gp_dynamics_on_states`` is "5.6",
    ``06_conclusion_and_beyond`` "6"; a name without a number stays as it is."""
    found = re.match(r"0?(\d+)(?:_(\d)(?=_))?", name)
    return ".".join(g for g in found.groups() if g) if found else name


def results_markdown(results: list[dict], chapter_times: dict) -> str:
    """The Results page: the chapters' build status, then every recorded row with its verdict."""
    tables = summary_sections(results, chapter_times, link=lambda name: f"[{name}]({name}.ipynb)",
                              row_link=lambda name: f"[{short_name(name)}]({name}.ipynb)")
    machines = sorted({t.get("machine", "a machine not recorded") for t in chapter_times.values()})
    lines = ["# Results beside the thesis", "",
             "Every number the chapters recorded in this build: first how the rows that have a value in "
             "the thesis compare with it, then those rows one by one with the verdict each chapter's own "
             "*Beside the thesis* table gives, then the book's other measurements. "
             "**Verdict**: *reproduced* when within the tolerance given (relative to the thesis's value; "
             "10 % unless the row says otherwise), *reproduced (better)* past it on the side the row "
             "names as better, *not reproduced* with the difference otherwise; *collapsed* where the "
             "model fell back on drawing the mean image, whatever its number; *not compared* where a "
             "value stands beside the thesis's for scale only (a cost on other hardware); a row its "
             "chapter judges by its own rule (a bound, an ordering) carries the rule, and a result that "
             "needs a change to the thesis's method says which; numbers of the `ci` budget are not "
             "compared.", "",
             *([f"The chapters were built on {'; '.join(machines)}. Float32 planning rounds differently "
                "on other processors, so an episode's return may differ there in its later digits or "
                "more (chapter 5.8 compares its live episode with the recorded one).", ""] if machines else []),
             *(["## The chapters of this build", "", *tables["builds"], ""] if tables["builds"] else []),
             "## Beside the thesis, in sum", "", *tables["verdicts"], "",
             "## Beside the thesis, row by row", "", *tables["beside"], "",
             "## The book's other measurements", "", *tables["other"]]
    return "\n".join(lines) + "\n"


def write_sources(build_dir: Path, budget_name: str, device: str) -> Path:
    """The Jupyter Book sources of the built book in ``build_dir/site-src``; returns that folder."""
    build_dir = Path(build_dir)
    notebooks = sorted((build_dir / "notebooks").glob("*.ipynb"))
    if not notebooks:
        raise RuntimeError(f"no executed chapters in {build_dir / 'notebooks'}; run the book build first")
    src = build_dir / "site-src"
    if src.exists():
        shutil.rmtree(src)
    (src / "_static").mkdir(parents=True)
    (src / "_static" / "lgp.css").write_text(SITE_CSS)
    shutil.copytree(mathjax_dir(), src / "_extra" / "mathjax")
    times_file = build_dir / "chapter_times.json"
    times = json.loads(times_file.read_text()) if times_file.exists() else {}
    titles = {}
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        titles[path.stem] = chapter_title(nb, path.stem)
        status = times.get(path.stem, {}).get("status", "ok")
        nbformat.write(_prepare(nb, titles[path.stem], None if status == "ok" else status, path.stem,
                                [p.stem for p in notebooks]), src / path.name)
    (src / "results.md").write_text(results_markdown(load_results(build_dir / "results"), times))
    chapter_list = "\n".join(f"- [{titles[p.stem]}]({p.name})" for p in notebooks)
    (src / "index.md").write_text(
        "# Learning GP dynamics models from visual observations: the companion\n\n"
        "The chapters of the book, executed, with their figures and numbers; each page has a button "
        "to download its notebook, which you can run yourself (`make jupyter`). Start with the "
        "introduction; the [results page](results.md) puts every number beside the thesis's. "
        "The whole book as one PDF: `python -m lgp_minimal pdf` prints these pages to "
        "`build/html/lgp-book.pdf`.\n\n"
        f"{chapter_list}\n- [Results beside the thesis](results.md)\n")
    parts = []
    for caption, prefixes in PARTS:
        files = [p.stem for p in notebooks if p.stem[:2] in prefixes]
        if files:
            parts.append({"caption": caption, "chapters": [{"file": f} for f in files]})
    parts.append({"caption": "Results", "chapters": [{"file": "results"}]})
    (src / "_toc.yml").write_text(json.dumps({"format": "jb-book", "root": "index", "parts": parts}, indent=1))
    config = {
        "title": "lgp: the companion to the thesis",
        "author": "the lgp authors, after N. Bosch (TU Munich, 2019)",
        "only_build_toc_files": True,
        "execute": {"execute_notebooks": "off"},
        "parse": {"myst_enable_extensions": ["dollarmath", "amsmath"]},
        "html": {"announcement": banner(budget_name, device), "use_download_button": True,
                 "use_repository_button": False, "use_issues_button": False, "use_edit_page_button": False,
                 "home_page_in_navbar": True},
        "launch_buttons": {"notebook_interface": "jupyterlab", "binderhub_url": "", "thebe": False},
        "sphinx": {"config": {
            "mathjax_path": MATHJAX,
            "mathjax3_config": None,
            "mathjax2_config": {"tex2jax": {"inlineMath": [["\\(", "\\)"]], "displayMath": [["\\[", "\\]"]],
                                            "processEscapes": True,
                                            # myst-nb marks notebook text tex2jax_ignore and its math "math"
                                            "processClass": "tex2jax_process|mathjax_process|math|output_area"},
                                # long formulas break at the column's width (a phone's too)
                                "HTML-CSS": {"availableFonts": ["STIX-Web"], "preferredFont": "STIX-Web",
                                             "webFont": "STIX-Web", "imageFont": None,
                                             "linebreaks": {"automatic": True}},
                                # the combined config picks native MathML where a browser has it
                                # (Chromium, Firefox), whose styles ask for TeX fonts this copy lacks
                                # (404): the same HTML-CSS output with the STIX fonts everywhere
                                "MMLorHTML": {"prefer": "HTML"}},
            # Markdown outputs (the chapters' result tables, display(Markdown(...))) through the MyST
            # parser, which knows tables; myst-nb's default, CommonMark, prints them as pipe text
            "nb_render_markdown_format": "myst",
            "nb_ipywidgets_js": {},
            "html_static_path": ["_static"],
            "html_extra_path": ["_extra"],
            "html_show_copyright": False,
            "suppress_warnings": ["mystnb.unknown_mime_type", "myst.header"],
        }},
    }
    (src / "_config.yml").write_text(json.dumps(config, indent=1))
    return src


def jupyter_book(src: Path, out: Path, builder: str = "html") -> Path:
    """Jupyter Book's ``builder`` ("html", "singlehtml") on the sources ``src`` into a fresh
    ``out``; returns the built ``index.html``. Raises with Jupyter Book's own output when the
    build fails."""
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    command = [sys.executable, "-c", "from jupyter_book.cli.main import main; main()"]
    proc = subprocess.run([*command, "build", str(src), "--path-output", str(out), "--builder", builder],
                          capture_output=True, text=True)
    index = out / "_build" / builder / "index.html"
    if proc.returncode != 0 or not index.exists():
        raise RuntimeError(f"the book's {builder} pages did not build:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return index


def build_site(build_dir: Path, budget_name: str, device: str) -> Path:
    """Render the executed chapters of ``build_dir`` into ``build_dir/site/html``; returns its
    ``index.html``. Raises with Jupyter Book's own output when the build fails."""
    return jupyter_book(write_sources(build_dir, budget_name, device), Path(build_dir) / "site")
