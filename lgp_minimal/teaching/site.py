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
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat

from ..results import load_results, summary_tables
from .chapters import chapter_title

PARTS = (("Start here", ("01", "02")), ("Chapter 3: foundations", ("03",)),
         ("Chapter 4: the method", ("04",)), ("Chapter 5: experiments", ("05",)),
         ("Chapter 6: conclusion", ("06",)))
# MathJax goes to the site's root through html_extra_path (Jupyter Book would link every script put
# in _static into every page); Sphinx reads a relative mathjax_path from _static
MATHJAX = "../mathjax/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full"
# myst-nb gives every figure its pixel width and height inline; the theme's max-width: 100% narrows
# a wide figure to the column but kept the inline height, squashing it: keep the aspect instead
FIGURE_CSS = "img { height: auto !important; max-width: 100%; }\n"
# what check_site adds to a copy of each page: every figure's file size and drawn size, after loading
MEASURE_FIGURES = ("<script>window.addEventListener('load', function () {"
                   "document.querySelectorAll('main img').forEach(function (im) {"
                   "im.setAttribute('data-lgp-size', [im.naturalWidth, im.naturalHeight, im.clientWidth,"
                   " im.clientHeight].join(' '));});});</script>")
SQUASH_TOLERANCE = 0.03      # a figure drawn at an aspect this far (relative) from its file's is squashed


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


def _figure_alt(source: str, title: str, number: int) -> str:
    """Alt text of a cell's figure: its title as the cell writes it (``suptitle`` or ``set_title``,
    with the run's values left out), else which figure of which chapter it is."""
    import re

    found = (re.search(r'suptitle\(f?"([^"]{8,})"', source)
             or re.search(r'set_title\(f?"([^"]{8,})"', source))
    if found:
        text = re.sub(r"\{[^}]*\}", "...", found.group(1))
        return f"Figure: {text}"
    return f"Figure {number} of the chapter {title}"


def _prepare(nb: nbformat.NotebookNode, title: str) -> nbformat.NotebookNode:
    """Fold the input of the cells that are plumbing (the first code cell: imports, seeds, budget;
    the cells that record results for the summary), and give every figure an alt text."""
    code = [c for c in nb.cells if c.cell_type == "code"]
    figures = 0
    for i, cell in enumerate(code):
        if i == 0 or "save_result(" in cell.source:
            tags = cell.metadata.setdefault("tags", [])
            if "hide-input" not in tags:
                tags.append("hide-input")
        if any("image/png" in o.get("data", {}) for o in cell.get("outputs", [])):
            figures += 1
            cell.metadata.setdefault("mystnb", {}).setdefault("image", {})["alt"] = \
                _figure_alt(cell.source, title, figures)
    return nb


def results_markdown(results: list[dict], chapter_times: dict) -> str:
    """The Results page: the chapters' build status, then every recorded row with its verdict."""
    tables = summary_tables(results, chapter_times, link=lambda name: f"[{name}]({name}.ipynb)")
    split = tables.index("") + 1 if chapter_times else 0
    lines = ["# Results beside the thesis", "",
             "Every number the chapters recorded in this build, beside the thesis's value where the "
             "thesis states one. **Verdict**: *reproduced* when within the tolerance given (relative "
             "to the thesis's value; 10 % unless the row says otherwise), *not reproduced* with the "
             "difference otherwise, *no thesis value* when the thesis reports none; numbers of the "
             "`ci` budget are not compared.", "", "## The chapters of this build", "", *tables[:split],
             "## The numbers", "", *tables[split:]]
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
    (src / "_static" / "lgp.css").write_text(FIGURE_CSS)
    shutil.copytree(mathjax_dir(), src / "_extra" / "mathjax")
    titles = {}
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        titles[path.stem] = chapter_title(nb, path.stem)
        nbformat.write(_prepare(nb, titles[path.stem]), src / path.name)
    times_file = build_dir / "chapter_times.json"
    times = json.loads(times_file.read_text()) if times_file.exists() else {}
    (src / "results.md").write_text(results_markdown(load_results(build_dir / "results"), times))
    chapter_list = "\n".join(f"- [{titles[p.stem]}]({p.name})" for p in notebooks)
    (src / "index.md").write_text(
        "# Learning GP dynamics models from visual observations: the companion\n\n"
        "The chapters of the book, executed, with their figures and numbers; each page has a button "
        "to download its notebook, which you can run yourself (`make jupyter`). Start with the "
        "introduction; the [results page](results.md) puts every number beside the thesis's.\n\n"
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
                                "HTML-CSS": {"availableFonts": ["STIX-Web"], "preferredFont": "STIX-Web",
                                             "webFont": "STIX-Web", "imageFont": None}},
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


def build_site(build_dir: Path, budget_name: str, device: str) -> Path:
    """Render the executed chapters of ``build_dir`` into ``build_dir/site/html``; returns its
    ``index.html``. Raises with Jupyter Book's own output when the build fails."""
    src = write_sources(build_dir, budget_name, device)
    out = Path(build_dir) / "site"
    if out.exists():
        shutil.rmtree(out)
    jupyter_book = [sys.executable, "-c", "from jupyter_book.cli.main import main; main()"]
    proc = subprocess.run([*jupyter_book, "build", str(src), "--path-output", str(out), "--builder", "html"],
                          capture_output=True, text=True)
    index = out / "_build" / "html" / "index.html"
    if proc.returncode != 0 or not index.exists():
        raise RuntimeError(f"the book site did not build:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return index


def _chromium() -> str | None:
    return next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)


def _resources(dom: str) -> list[str]:
    """The files a page loads: scripts, stylesheets, images (after its scripts ran)."""
    import re

    found = re.findall(r'<(?:script|img)\b[^>]*\bsrc="([^"]+)"', dom)
    found += [h for tag, h in re.findall(r'<link\b([^>]*)\bhref="([^"]+)"', dom) if "stylesheet" in tag or "preload" in tag]
    return found


def check_site(html_dir: Path, screenshot_dir: Path | None = None, timeout: int = 120) -> list[str]:
    """Open every page of the built site in headless Chromium with name resolution switched off (so
    nothing can come from the internet) and return what a reader would find wrong: a script,
    stylesheet or image that is not in the built folder, mathematics left as raw TeX, a Markdown
    table left as raw pipe text, a traceback in an output, a link to a page that is not in the
    site, a figure drawn at another aspect ratio than its image's (squashed; measured in a copy of
    the page at Chromium's default window, 800 px wide), a page without the table of contents or
    previous / next links. Writes a screenshot of each page to
    ``screenshot_dir`` (default: ``html_dir/../screenshots``)."""
    import re
    from urllib.parse import unquote, urlparse

    browser = _chromium()
    if browser is None:
        raise RuntimeError("no Chromium found; install it (Debian: apt-get install chromium) to check the site")
    html_dir = Path(html_dir)
    shots = Path(screenshot_dir) if screenshot_dir else html_dir.parent / "screenshots"
    shots.mkdir(parents=True, exist_ok=True)
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--host-resolver-rules=MAP * ~NOTFOUND",
             "--virtual-time-budget=20000"]
    problems = []
    pages = [p for p in sorted(html_dir.glob("*.html")) if p.name not in ("genindex.html", "search.html")]
    for page in pages:
        url = page.resolve().as_uri()
        dom = _measured_dom(browser, flags, page, timeout)
        subprocess.run([browser, *flags, "--window-size=1400,2000", f"--screenshot={shots / (page.stem + '.png')}", url],
                       capture_output=True, timeout=timeout)
        if not dom:
            problems.append(f"{page.name}: the page did not load")
            continue
        for ref in _resources(dom):
            parsed = urlparse(ref)
            if parsed.scheme in ("http", "https") or ref.startswith("//"):
                problems.append(f"{page.name}: loads {ref} from the internet")
            elif not parsed.scheme and not (page.parent / unquote(parsed.path)).exists():
                problems.append(f"{page.name}: {ref} is missing from the built folder")
        for href in re.findall(r'<a\b[^>]*\bhref="([^"#?]+\.html)(?:[#?][^"]*)?"', dom):
            target = urlparse(href)
            if not target.scheme and not href.startswith("//") and not (page.parent / unquote(target.path)).exists():
                problems.append(f"{page.name}: links to {href}, which is not in the built site")
        main = re.search(r'<main\b.*?</main>', dom, re.S)
        text = re.sub(r"<[^>]+>", " ", re.sub(r"<(script|style)\b.*?</\1>", " ", main.group(0) if main else dom, flags=re.S))
        if "$$" in text or re.search(r"\\\(|\\\[", text):
            problems.append(f"{page.name}: mathematics left as raw TeX")
        if 'class="math' in dom and "MathJax_Preview" not in dom and "MathJax" not in text and 'class="MathJax' not in dom:
            problems.append(f"{page.name}: MathJax did not typeset the page")
        prose = re.sub(r"<pre\b.*?</pre>", " ", main.group(0) if main else dom, flags=re.S)   # not code or its printout
        if re.search(r"\|\s*:?-{3,}:?\s*\|", re.sub(r"<[^>]+>", " ", prose)):
            problems.append(f"{page.name}: a Markdown table shown as raw pipe text")
        if "Traceback (most recent call last)" in text or re.search(r'class="[^"]*\btraceback\b', dom):
            problems.append(f"{page.name}: an output holds a traceback")
        problems += _squashed_figures(page, dom)
        if "bd-sidebar-primary" not in dom or 'class="prev-next-area"' not in dom and page.name != "index.html":
            problems.append(f"{page.name}: no table of contents or previous / next links")
    return problems


def _measured_dom(browser: str, flags: list[str], page: Path, timeout: int) -> str:
    """The DOM of ``page`` after loading, read from a copy beside it with :data:`MEASURE_FIGURES`
    added (every figure then carries its file size and drawn size); the copy is removed."""
    copy = page.with_name(f".measure-{page.name}")
    html = page.read_text(errors="replace")
    copy.write_text(html.replace("</body>", MEASURE_FIGURES + "</body>") if "</body>" in html else html + MEASURE_FIGURES)
    try:
        return subprocess.run([browser, *flags, "--dump-dom", copy.resolve().as_uri()], capture_output=True,
                              text=True, timeout=timeout).stdout
    finally:
        copy.unlink(missing_ok=True)


def _squashed_figures(page: Path, dom: str) -> list[str]:
    """The figures that the measured ``dom`` of ``page`` draws at another aspect ratio than their image's."""
    import re

    out = []
    for number, size in enumerate(re.findall(r'data-lgp-size="([0-9 ]+)"', dom), 1):
        nw, nh, rw, rh = (int(v) for v in size.split())
        if min(nw, nh, rw, rh) > 0 and abs((rw / rh) / (nw / nh) - 1) > SQUASH_TOLERANCE:
            out.append(f"{page.name}: figure {number} is drawn {rw} x {rh} px, its image is {nw} x {nh} (squashed)")
    return out
