"""Building the book: execute each chapter in a fresh kernel, write executed copies and HTML pages.

``python -m lgp_minimal book [--budget NAME] [--device DEVICE] [--only CHAPTER]`` runs every
notebook of book/ with ``LGP_BUDGET`` (and ``LGP_DEVICE``, where the networks train) set, shows
progress per cell, prints per-chapter wall times, and writes

    build/notebooks/<chapter>.ipynb   executed copies
    build/html/index.html             the book as a website that reads offline (``site.py``: table
                                      of contents, previous / next, search, the results page)
    build/results/<chapter>.json      the numbers each chapter recorded (lgp_minimal.results)
    build/chapter_times.json          each chapter's build: wall time, budget, device, status, date
                                      (a build with --only updates its chapters and keeps the rest)
    build/results/SUMMARY.md          the chapters' build times and their total, then every
                                      recorded number beside the thesis's, with its budget

A failing cell is reported with its chapter, cell number and error; the other chapters still run
and the command exits non-zero.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
from tqdm import tqdm

from ..budget import get_budget, get_device
from ..files import ensure_writable
from ..paths import BUDGET_ENV_VAR, DEVICE_ENV_VAR, PROGRESS_ENV_VAR, REPO_ROOT, RESULTS_ENV_VAR
from ..provenance import machine, without_threads
from ..results import load_results, read_record, summary_tables, verdict_disagreements
from .chapters import chapter_title, read_first, select_chapters
from .cpu_share import kernel_threads
from .interrupts import kernel_was_signalled, sigterm_as_interrupt
from .kernels import ipc_kernel_manager, shut_down
from .site import build_site

# each chapter's build time in the reference build of the book (``make book`` at the cpu budget from
# a fresh clone; each entry names its machine), shown in the introduction's reading order until the
# reader builds the book
REFERENCE_TIMES = REPO_ROOT / "docs" / "chapter_times_cpu.json"


@dataclass
class ChapterRun:
    name: str
    title: str
    seconds: float
    error: str | None = None
    threads: int | None = None          # the kernel's torch threads on a busy machine (None: torch's default)
    finished: str = field(default_factory=lambda: time.strftime("%Y-%m-%d %H:%M"))   # when it was built


def load_chapter_times(build_dir: Path | None = None) -> tuple[dict, str]:
    """Each chapter's build time: from this machine's latest build (``build/chapter_times.json``)
    if there is one, else from the reference build; and which of the two it is."""
    local = Path(build_dir or REPO_ROOT / "build") / "chapter_times.json"
    for path, origin in ((local, "your latest build of the book"),
                         (REFERENCE_TIMES, "the reference build: `make book` at the cpu budget from a fresh "
                                           "clone and an empty data cache, on {machine}")):
        if path.exists():
            times = json.loads(path.read_text())
            if times:
                machines = sorted({without_threads(t.get("machine", "a 2-core laptop CPU"))
                                   for t in times.values()})
                return times, origin.format(machine=" and ".join(machines))
    return {}, ""


def chapter_guide(book_dir: Path | None = None, build_dir: Path | None = None) -> str:
    """The reading order as a Markdown table: every chapter of ``book_dir`` in order, its title, what
    to read first (from the chapter itself) and its build time (``load_chapter_times``), with a
    line saying where the times come from."""
    times, origin = load_chapter_times(build_dir)
    rows = ["| chapter | read first | build time (budget, device) |", "|---|---|---|"]
    for path in select_chapters(Path(book_dir or REPO_ROOT / "book"), None):
        nb = nbformat.read(path, as_version=4)
        t = times.get(path.stem)
        when = f"{t['seconds'] / 60:.1f} min (budget {t['budget']}, {t['device']})" if t else "not built yet"
        rows.append(f"| `{path.stem}`: {chapter_title(nb, path.stem)} | {read_first(nb) or '-'} | {when} |")
    total = sum(t["seconds"] for t in times.values())
    note = (f"Build times from {origin} ({total / 60:.0f} min in all), with the book's stored "
            "models; a chapter that trains its models (`LGP_RETRAIN=1`) takes longer."
            if times else "Build the book once (`make book`) to see each chapter's time on your machine.")
    return "\n".join(rows) + "\n\n" + note


def execute_chapter(path: Path, budget_name: str, out_dir: Path, results_dir: Path,
                    timeout: int, device: str = "cpu") -> tuple[nbformat.NotebookNode, ChapterRun]:
    """Execute one notebook in a fresh kernel; returns the executed notebook and its run record."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(path, as_version=4)
    title = chapter_title(nb, path.stem)
    n_code = sum(c.cell_type == "code" for c in nb.cells)
    bar = tqdm(total=n_code, desc=path.stem, unit="cell", leave=False)
    current = {"index": None}

    def on_start(cell, cell_index, **_):
        current["index"] = cell_index

    def on_done(cell, cell_index, **_):
        bar.update(1)

    env = dict(os.environ)
    env[BUDGET_ENV_VAR] = budget_name
    env[DEVICE_ENV_VAR] = device
    env[RESULTS_ENV_VAR] = str(results_dir)
    env[PROGRESS_ENV_VAR] = "text"                  # bars as text lines, not widgets (progress.py)
    env["IPYTHONDIR"] = str(_sharp_figures_profile(out_dir.parent / "ipython"))
    env.pop("MPLBACKEND", None)                     # inline figures in the pages
    threads = kernel_threads()
    if threads is not None:                         # a busy machine: only the cores left (cpu_share.py)
        env["OMP_NUM_THREADS"] = str(threads)
    sockets = tempfile.TemporaryDirectory(prefix="lgp-kernel-")     # the kernel's Unix sockets
    km = ipc_kernel_manager(Path(sockets.name))
    client = NotebookClient(nb, km=km, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}},
                            on_cell_start=on_start, on_cell_executed=on_done)
    t0 = time.perf_counter()
    error = None
    try:
        client.execute(env=env)
    except CellExecutionError as exc:
        i = current["index"]
        first = nb.cells[i].source.strip().splitlines()[0][:70] if i is not None else ""
        error = (f"cell {i} ({first!r}): {getattr(exc, 'ename', '')}: "
                 f"{getattr(exc, 'evalue', str(exc).splitlines()[-1])}")
    except Exception as exc:                        # kernel death, timeout
        error = f"cell {current['index']}: {type(exc).__name__}: {exc}"
    finally:
        bar.close()
        shut_down(km)
        sockets.cleanup()
    if kernel_was_signalled(client):
        # the build stops, and this half-run chapter is not written where the site would publish it
        raise KeyboardInterrupt
    if error is None:                               # errors that do not stop a cell (display hooks)
        for i, cell in enumerate(nb.cells):
            bad = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
            if bad:
                first = cell.source.strip().splitlines()[0][:70]
                error = f"cell {i} ({first!r}): {bad[0].get('ename')}: {bad[0].get('evalue', '').strip()[:200]}"
                break
    clean_progress_text(nb)
    out_dir.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, out_dir / path.name)
    return nb, ChapterRun(path.stem, title, time.perf_counter() - t0, error, threads)


TRACE_PATTERNS = {          # what an executed page must not show a reader, and how to say it
    r"PosixPath\(": "a printed path object",
    r"\b\w*Warning: ": "a warning",
    r"Kernel is running over TCP": "the kernel's connection message",
    r"(?<![\w.])/(?:tmp|root|home|work|Users)/\S+": "a path of the machine that built it",
}


def output_traces(nb: nbformat.NotebookNode) -> list[str]:
    """What an executed notebook's outputs show that belongs to the build, not the lesson: printed
    paths (a ``PosixPath`` or the building machine's folders), warnings, kernel messages; one
    "cell k: what (the text)" per finding."""
    return [f"cell {i}: {trace}" for i, cell in enumerate(nb.cells) for trace in traces(cell.get("outputs", []))]


def traces(outputs: list) -> list[str]:
    """:func:`output_traces` for one cell's outputs (nbformat output dicts): "what (the text)"."""
    found = []
    for out in outputs:
        text = out.get("text", "") if out.get("output_type") == "stream" else \
            out.get("data", {}).get("text/plain", "") + out.get("data", {}).get("text/markdown", "")
        for pattern, what in TRACE_PATTERNS.items():
            hit = re.search(pattern, str(text))
            if hit:
                found.append(f"{what} ({hit.group(0)[:60]!r})")
    return found


def build_problems(build_dir: Path) -> list[str]:
    """What the executed chapters of a build (``build_dir/notebooks``, ``build_dir/results``) show
    that a reader must not find: the traces of :func:`output_traces`, and every verdict on which a
    chapter and the results page disagree (``results.verdict_disagreements``)."""
    problems = []
    for path in sorted((Path(build_dir) / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(path, 4)
        problems += [f"{path.stem}, {trace}: not for a reader's page" for trace in output_traces(nb)]
        record = Path(build_dir) / "results" / f"{path.stem}.json"
        if record.is_file():
            problems += [f"{path.stem}, {p}" for p in verdict_disagreements(nb, read_record(record))]
    return problems


def _sharp_figures_profile(folder: Path) -> Path:
    """An IPython folder whose kernels draw inline figures at twice the resolution (sharp on high-DPI
    screens, shown at their usual size)."""
    config = folder / "profile_default" / "ipython_kernel_config.py"
    config.parent.mkdir(parents=True, exist_ok=True)
    config.write_text('c.InlineBackend.figure_formats = {"retina"}\n')
    return folder


def clean_progress_text(nb: nbformat.NotebookNode) -> None:
    """Keep what a terminal would show: consecutive stream outputs merged, and of each line of a
    progress bar only its last state (the text after its last carriage return); lines left blank
    by bars that erase themselves are dropped."""
    from nbconvert.preprocessors import CoalesceStreamsPreprocessor
    merge = CoalesceStreamsPreprocessor()
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        merge.preprocess_cell(cell, {}, i)
        for out in cell.outputs:
            if out.output_type == "stream":
                lines = [line.rsplit("\r", 1)[-1] for line in out.text.split("\n")]
                kept = [line for line in lines[:-1] if line.strip()] + [lines[-1].strip() and lines[-1]]
                out.text = "\n".join(kept)
        cell.outputs = [o for o in cell.outputs if o.output_type != "stream" or o.text.strip()]


def update_chapter_times(runs: list[ChapterRun], budget_name: str, device: str, target: Path) -> dict:
    """Record this build's chapters in ``chapter_times.json`` (keeping chapters built earlier)."""
    times = json.loads(target.read_text()) if target.exists() else {}
    for r in runs:
        times[r.name] = {"seconds": round(r.seconds, 1), "budget": budget_name, "device": device,
                         "status": "ok" if r.error is None else f"FAILED: {r.error}",
                         "built": r.finished, "machine": machine()}
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(dict(sorted(times.items())), indent=1) + "\n")
    return times


def write_summary(results: list[dict], target: Path, chapter_times: dict | None = None) -> None:
    """SUMMARY.md: ``results.summary_tables``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text("\n".join(["# Results summary", "", *summary_tables(results, chapter_times)]) + "\n")


def build_book(budget_name: str | None = None, only: list[str] | None = None,
               book_dir: Path | None = None, build_dir: Path | None = None,
               timeout: int = 3600, device: str | None = None) -> int:
    """Execute the chapters and write the pages; returns the process exit code. ``device``:
    where the chapters train their networks (default ``$LGP_DEVICE`` or cpu; checked here)."""
    budget = get_budget(budget_name)
    device = str(get_device(device))
    book_dir = Path(book_dir) if book_dir else REPO_ROOT / "book"
    build_dir = Path(build_dir) if build_dir else REPO_ROOT / "build"
    chapters = select_chapters(book_dir, only)
    results_dir = build_dir / "results"
    for folder in (build_dir / "notebooks", results_dir):
        ensure_writable(folder, "the book's build", "pass --build-dir with a writable folder")
    runs = []
    print(f"Building {len(chapters)} chapter(s) at the {budget.name!r} budget, training on {device}, "
          f"into {build_dir}")
    try:
        with sigterm_as_interrupt() as rearm:
            for path in tqdm(chapters, desc="book", unit="chapter"):
                rearm()
                nb, run = execute_chapter(path, budget.name, build_dir / "notebooks", results_dir, timeout,
                                          device)
                runs.append(run)
                status = "ok" if run.error is None else f"FAILED in {run.error}"
                busy = "" if run.threads is None else \
                    f" ({run.threads} torch thread{'s' * (run.threads > 1)}: other processes kept the other cores busy)"
                tqdm.write(f"  {path.stem:40s} {run.seconds:7.1f} s  {status}{busy}")
    except KeyboardInterrupt:
        if runs:
            update_chapter_times(runs, budget.name, device, build_dir / "chapter_times.json")
        print(f"STOPPED after {len(runs)} of {len(chapters)} chapter(s): the interrupted chapter was not "
              "written and the site was not published; run the command again to build the rest")
        return 130
    times = update_chapter_times(runs, budget.name, device, build_dir / "chapter_times.json")
    for problem in build_problems(build_dir):
        print(f"  {problem}")
    write_summary(load_results(results_dir), results_dir / "SUMMARY.md", times)
    print(f"Chapter times: {results_dir / 'SUMMARY.md'} (this build: {sum(r.seconds for r in runs) / 60:.1f} min)")
    site_error = publish_site(build_dir, budget.name, device)
    failed = [r for r in runs if r.error is not None]
    for r in failed:
        print(f"FAILED: chapter {r.name}, {r.error}")
    if site_error:
        print(f"FAILED: the book site: {site_error}")
    return 1 if failed or site_error else 0


def publish_site(build_dir: Path, budget_name: str, device: str) -> str | None:
    """Render every executed chapter of ``build_dir`` (this build's and earlier ones') as the book
    site in ``build_dir/html``; returns None, or what went wrong."""
    try:
        index = build_site(build_dir, budget_name, device)
    except RuntimeError as exc:
        return str(exc)
    html_dir = Path(build_dir) / "html"
    if html_dir.exists():
        shutil.rmtree(html_dir)
    shutil.copytree(index.parent, html_dir)
    print(f"Pages: {html_dir / 'index.html'} (they read offline)")
    return None
