"""``python -m lgp_minimal site-check``: the built site read as a reader's browser shows it.

:func:`check_site` opens every page of the site that ``site.py`` built in headless Chromium
(``browser.py``: one browser, name resolution off, a 1400 px window and a 390 px phone) and names
what a reader would find wrong; the tests feed it a page with each defect.
"""
from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote, urlparse

# what check_site runs in each loaded page: every figure's file size and drawn size, every code
# block, printout and table wider than the column, the page's own width and how inline math is laid
# out, written into the DOM, which it returns
MEASURE = """(function () {
var b = document.body;
document.querySelectorAll('main img').forEach(function (im) {
  im.setAttribute('data-lgp-size', [im.naturalWidth, im.naturalHeight, im.clientWidth, im.clientHeight].join(' '));});
var wide = 0; document.querySelectorAll('main pre, main table').forEach(function (el) {
  if (el.scrollWidth > el.clientWidth + 2) { wide += 1; } });
var lifted = Array.prototype.filter.call(document.querySelectorAll('main span.math'), function (el) {
  return getComputedStyle(el).display == 'inline-flex'; }).length;
b.setAttribute('data-lgp-page', [wide, document.documentElement.scrollWidth, document.documentElement.clientWidth, lifted].join(' '));
return document.documentElement.outerHTML; })()"""
SQUASH_TOLERANCE = 0.03      # a figure drawn at an aspect this far (relative) from its file's is squashed
DESKTOP, PHONE = (1400, 1000), (390, 844)     # the viewports check_site reads each page in


def _resources(dom: str) -> list[str]:
    """The files a page loads: scripts, stylesheets, images (after its scripts ran)."""
    found = re.findall(r'<(?:script|img)\b[^>]*\bsrc="([^"]+)"', dom)
    found += [h for tag, h in re.findall(r'<link\b([^>]*)\bhref="([^"]+)"', dom) if "stylesheet" in tag or "preload" in tag]
    return found


def check_site(html_dir: Path, screenshot_dir: Path | None = None, timeout: int = 120) -> list[str]:
    """Open every page of the built site in headless Chromium with name resolution switched off (so
    nothing can come from the internet) and return what a reader would find wrong: a script,
    stylesheet or image that is not in the built folder, a file the page requested that is not
    there (a 404: fonts and images its scripts asked for included), mathematics left as raw TeX, a
    Markdown table left as raw pipe text, a traceback in an output, a link to a page that is not in
    the site, a figure drawn at another aspect ratio than its image's (squashed), a code block,
    printout or table wider than the column, inline math styled off the text line (measured in a
    1400 px wide window), a page wider than a 390 px phone screen (it scrolls sideways there), a
    chapter that failed to build, a page without the table of contents or previous / next links.
    Writes a screenshot of each page at 1400 px, and one at 390 px (``phone-<page>.png``), to
    ``screenshot_dir`` (default: ``html_dir/../screenshots``)."""
    from .browser import Browser, BrowserError, chromium

    executable = chromium()
    if executable is None:
        raise RuntimeError("no Chromium found; install it (Debian: apt-get install chromium) to check the site")
    html_dir = Path(html_dir)
    shots = Path(screenshot_dir) if screenshot_dir else html_dir.parent / "screenshots"
    shots.mkdir(parents=True, exist_ok=True)
    problems = []
    pages = [p for p in sorted(html_dir.glob("*.html")) if p.name not in ("genindex.html", "search.html")]
    with Browser(executable, timeout=timeout) as chrome:
        for page in pages:
            url = page.resolve().as_uri()
            try:
                dom, failed = _read(chrome, url, DESKTOP, shots / f"{page.stem}.png")
                phone, _ = _read(chrome, url, PHONE, shots / f"phone-{page.stem}.png")
            except BrowserError as err:
                problems.append(f"{page.name}: the page did not load ({err})")
                continue
            for ref in sorted(set(failed)):
                parsed = urlparse(ref)
                if parsed.scheme == "file":
                    path = Path(unquote(parsed.path))
                    shown = path.relative_to(page.parent.resolve()).as_posix() if page.parent.resolve() in path.parents else str(path)
                    problems.append(f"{page.name}: requests {shown}, which is not in the built folder (404)")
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
            problems += _layout_problems(page, dom, phone)
            if re.search(r'class="[^"]*\blgp-failed\b', dom):
                problems.append(f"{page.name}: the chapter failed to build (its page says so)")
            if "bd-sidebar-primary" not in dom or 'class="prev-next-area"' not in dom and page.name != "index.html":
                problems.append(f"{page.name}: no table of contents or previous / next links")
    return problems


def _read(chrome, url: str, window: tuple[int, int], screenshot: Path) -> tuple[str, list[str]]:
    """The measured DOM (:data:`MEASURE`) of ``url`` in a ``window`` (width, height) viewport and
    the URLs it failed to load; a screenshot of the whole page goes to ``screenshot``."""
    page = chrome.load(url, *window)
    try:
        dom = page.evaluate(MEASURE) or ""
        page.screenshot(screenshot)
        return dom, page.failed
    finally:
        page.close()


def _layout_problems(page: Path, dom: str, phone_dom: str) -> list[str]:
    """Printouts and tables wider than the column and inline math off the line (``dom``, desktop),
    and a page wider than the phone's screen (``phone_dom``)."""
    out = []
    desktop, phone = _page_numbers(dom), _page_numbers(phone_dom)
    if desktop:
        wide, _, _, lifted = desktop
        if wide:
            out.append(f"{page.name}: {wide} code blocks, printouts or tables are wider than the column (at {DESKTOP[0]} px)")
        if lifted:
            out.append(f"{page.name}: {lifted} inline formulas are laid out off the text line (span.math is inline-flex)")
    if phone:
        _, width, window, _ = phone
        if width > window + 2:
            out.append(f"{page.name}: the page is {width} px wide on a {window} px phone screen (it scrolls sideways)")
    return out


def _page_numbers(dom: str) -> tuple[int, ...] | None:
    """What :data:`MEASURE` wrote on the page's body: wide blocks, page width, window width and
    inline formulas off the line."""
    found = re.search(r'data-lgp-page="(\d+) (\d+) (\d+) (\d+)"', dom)
    return tuple(int(v) for v in found.groups()) if found else None


def _squashed_figures(page: Path, dom: str) -> list[str]:
    """The figures that the measured ``dom`` of ``page`` draws at another aspect ratio than their image's."""
    out = []
    for number, size in enumerate(re.findall(r'data-lgp-size="([0-9 ]+)"', dom), 1):
        nw, nh, rw, rh = (int(v) for v in size.split())
        if min(nw, nh, rw, rh) > 0 and abs((rw / rh) / (nw / nh) - 1) > SQUASH_TOLERANCE:
            out.append(f"{page.name}: figure {number} is drawn {rw} x {rh} px, its image is {nw} x {nh} (squashed)")
    return out
