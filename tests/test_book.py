"""The book build: `python -m lgp_minimal book` on the real GP chapter and on a failing notebook."""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from lgp_minimal.__main__ import main

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "lgp_minimal", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=900)


@pytest.fixture(scope="module")
def gp_build(tmp_path_factory):
    """The book command on the real GP chapter at the ci budget (built once for the tests below)."""
    out = tmp_path_factory.mktemp("build")
    proc = run_cli("book", "--budget", "ci", "--only", "03_3", "--build-dir", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, proc


def test_the_built_book_prints_to_one_pdf(gp_build):
    from lgp_minimal.teaching.browser import chromium
    from lgp_minimal.teaching.pdf import build_pdf
    if chromium() is None:
        pytest.skip("no Chromium to print with")
    tmp_path, _ = gp_build
    pdf = build_pdf(tmp_path, settle=60)
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF") and len(re.findall(rb"/Type\s*/Page[^s]", data)) >= 5
    assert (tmp_path / "site-single" / "_build" / "singlehtml" / "index.html").is_file()


def test_book_builds_the_gp_chapter(gp_build):
    tmp_path, proc = gp_build
    assert "03_3_gaussian_processes" in proc.stdout and " s  ok" in proc.stdout
    index = (tmp_path / "html" / "index.html").read_text()
    assert "03_3_gaussian_processes.html" in index and "results.html" in index
    results_page = (tmp_path / "html" / "results.html").read_text()
    assert "0.5043" in results_page and "ci: not compared" in results_page   # the thesis value, and no verdict at ci
    page = (tmp_path / "html" / "03_3_gaussian_processes.html").read_text()
    images = re.findall(r'<img[^>]+src="(_images/[^"]+)"', page)
    assert len(images) >= 6 and all((tmp_path / "html" / i).exists() for i in images)   # the figures
    assert "smoke test" in page and "<title>Gaussian processes" in page      # the budget banner, a real title
    assert "03_3_gaussian_processes.ipynb" in page                            # the notebook to download
    record = json.loads((tmp_path / "results" / "03_3_gaussian_processes.json").read_text())
    assert record["budget"] == "ci" and record["rows"]
    summary = (tmp_path / "results" / "SUMMARY.md").read_text()
    assert "0.5043" in summary
    times = json.loads((tmp_path / "chapter_times.json").read_text())
    assert times["03_3_gaussian_processes"]["status"] == "ok" and times["03_3_gaussian_processes"]["seconds"] > 0
    times_table = summary.split("| chapter | quantity")[0]
    assert "| 03_3_gaussian_processes | " in times_table and "| ci | cpu | ok |" in times_table
    assert "| total |" in times_table
    executed = nbformat.read(tmp_path / "notebooks" / "03_3_gaussian_processes.ipynb", 4)
    outputs = [o for c in executed.cells for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    # progress bars (the GP fits) are text lines, not widgets frozen where they started
    frozen = [o for o in outputs if "application/vnd.jupyter.widget-view+json" in o.get("data", {})
              and ("FloatProgress" in o["data"].get("text/plain", "") or "%|" in o["data"].get("text/plain", ""))]
    assert not frozen
    assert not [o for o in outputs if o.output_type == "stream" and "\r" in o.text]
    from lgp_minimal.teaching.book import build_problems
    assert build_problems(tmp_path) == []          # no trace; its verdict table agrees with its record
    assert "| quantity | this book | thesis | verdict |" in json.dumps(executed.cells[28].outputs)


def test_output_traces_names_paths_warnings_and_kernel_messages():
    from lgp_minimal.teaching.book import output_traces
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x")])
    nb.cells[0].outputs = [nbformat.v4.new_output("stream", name="stdout", text="saved PosixPath('build/results/x.json')\n"),
                           nbformat.v4.new_output("stream", name="stderr", text="/x/y.py:3: UserWarning: careful\n"),
                           nbformat.v4.new_output("execute_result", data={"text/plain": "'/tmp/build/results/x.json'"})]
    found = output_traces(nb)
    assert [f.split(" (")[0] for f in found] == ["cell 0: a printed path object", "cell 0: a warning",
                                                  "cell 0: a path of the machine that built it"]
    nb.cells[0].outputs = [nbformat.v4.new_output("stream", name="stdout", text="RMSE 0.1 / 0.2 (a ratio)\n")]
    assert output_traces(nb) == []


@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium (.ci/run installs it)")
def test_the_built_pages_read_offline(gp_build):
    """In headless Chromium with no name resolution: nothing from the internet, math typeset, the
    table of contents and previous / next links on every page; screenshots in the build folder."""
    from lgp_minimal.teaching.site_check import check_site
    tmp_path, _ = gp_build
    assert check_site(tmp_path / "html", tmp_path / "screenshots") == []
    assert (tmp_path / "screenshots" / "03_3_gaussian_processes.png").stat().st_size > 10_000


def site_problems(folder: Path, main: str, head: str = "") -> list[str]:
    """What site-check says of one page with the theme's sidebar and previous / next links around
    ``main`` (the page's content) and ``head`` in its head; skips without Chromium."""
    from lgp_minimal.teaching.browser import chromium
    from lgp_minimal.teaching.site_check import check_site
    if chromium() is None:
        pytest.skip("no Chromium on this machine (.ci/run installs it)")
    (folder / "page.html").write_text(f'<html><head>{head}</head><body><div class="bd-sidebar-primary"></div>'
                                      f'<main>{main}</main><div class="prev-next-area"></div></body></html>')
    return check_site(folder, folder / "shots")


def test_site_check_names_raw_tables_and_tracebacks(tmp_path):
    problems = site_problems(tmp_path, '<p>| a | b |\n|---|---|\n| 1 | 2 |</p>'
                                       '<pre>Traceback (most recent call last):\n  File "x.py"</pre>'
                                       '<a href="page.html#top">here</a><a href="05_9_missing.html">5.9</a>')
    assert problems == ["page.html: links to 05_9_missing.html, which is not in the built site",
                        "page.html: a Markdown table shown as raw pipe text", "page.html: an output holds a traceback"]


def test_site_check_names_a_squashed_figure(tmp_path):
    from PIL import Image
    Image.new("RGB", (400, 100), "white").save(tmp_path / "wide.png")
    problems = site_problems(tmp_path, '<img src="wide.png" style="width: 400px; height: 100px; max-width: 100px">'
                                       '<img src="wide.png" style="width: 200px; height: 50px">')   # narrowed; kept
    assert problems == ["page.html: figure 1 is drawn 100 x 100 px, its image is 400 x 100 (squashed)"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["page.html", "shots", "wide.png"]   # no copy left


def test_site_check_names_missing_files_wide_content_lifted_math_and_a_failed_chapter(tmp_path):
    problems = site_problems(
        tmp_path,
        '<p>a formula <span class="math">x</span></p><pre style="overflow: auto">' + "x" * 400 + '</pre>'
        '<div class="admonition error lgp-failed">this chapter did not finish building</div>'
        '<p style="width: 600px">a line wider than a phone</p>',
        head='<meta name="viewport" content="width=device-width, initial-scale=1"><style>@font-face { font-family: '
             'TeX; src: url(fonts/TeX-Main.otf); } span.math { display: inline-flex; font-family: TeX; } '
             'main { width: 300px; }</style>')
    assert problems == [
        "page.html: requests fonts/TeX-Main.otf, which is not in the built folder (404)",
        "page.html: MathJax did not typeset the page",
        "page.html: 1 code blocks, printouts or tables are wider than the column (at 1400 px)",
        "page.html: 1 inline formulas are laid out off the text line (span.math is inline-flex)",
        "page.html: the page is 608 px wide on a 390 px phone screen (it scrolls sideways)",
        "page.html: the chapter failed to build (its page says so)"], problems
    assert (tmp_path / "shots" / "phone-page.png").exists() and (tmp_path / "shots" / "page.png").exists()


def test_the_site_links_chapters_captions_figures_and_flags_a_failed_chapter():
    from lgp_minimal.results import build_status
    from lgp_minimal.teaching.site import _prepare, figure_caption, link_chapters
    stems = ["05_6_gp_dynamics_on_states", "05_8_control"]
    text = "as chapter 5.6 shows (`chapter 5.6`, $chapter 5.6$); chapter 5.8 is this one; Chapter 6; chapter 9.1"
    assert link_chapters(text, stems, "05_8_control") == (
        "as chapter [5.6](05_6_gp_dynamics_on_states.ipynb) shows (`chapter 5.6`, $chapter 5.6$); chapter 5.8 "
        "is this one; Chapter 6; chapter 9.1")
    assert link_chapters("## chapter 5.6", stems) == "## chapter 5.6"
    # a caption names the thesis figure a cell's one image reproduces, never its run's values
    assert figure_caption('fig.suptitle(f"Errors over {H} steps")  # Fig. 5.9') == "Cf. the thesis's Fig. 5.9."
    assert figure_caption("plt.plot(x)") is None
    assert figure_caption('fig.suptitle("Fig. 5.10: rollouts")', images=2) is None   # one caption under two images
    # the figures its titles name, not the first one its text mentions
    two = ('# the true state space of Fig. 5.2 beside the latents\nax.set_title("true rewards")\n'
           'fig.suptitle(f"Fig. 5.24: rewards (seed {s})")\n'
           'ax.set_title(f"Fig. 5.26a: plans and the trajectory, return {r:.1f}")')
    assert figure_caption(two) == "Cf. the thesis's Fig. 5.24; Fig. 5.26a."
    assert figure_caption('ax.set_title(f"latents at epoch {e}")  # Figs. 5.4 and 5.5') == \
        "Cf. the thesis's Figs. 5.4 and 5.5."
    assert figure_caption('ax.set_title(f"latents at epoch {e}")  # cf. Fig. 5.2 and Fig. 5.4') is None
    # the checks fold behind a toggle like the imports; a cell that shows something does not
    from lgp_minimal.teaching.site import is_check_cell
    check, shows = nbformat.v4.new_code_cell("# Check: finite\nassert x > 0"), nbformat.v4.new_code_cell("assert x\nprint(x)")
    shows.outputs = [nbformat.v4.new_output("stream", text="1")]
    assert is_check_cell(check) and not is_check_cell(shows) and not is_check_cell(nbformat.v4.new_code_cell("x = 1"))
    page = _prepare(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("import x"), check, shows]), "c")
    assert [("hide-input" in c.metadata.get("tags", [])) for c in page.cells] == [True, True, False]
    status = "FAILED: cell 12 ('run_episodes(agents, 8)'): KeyboardInterrupt: "
    assert build_status(status) == "failed at cell 12 (KeyboardInterrupt)" and build_status("ok") == "ok"
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# A chapter"), nbformat.v4.new_code_cell("x")])
    nb.cells[1].outputs = [nbformat.v4.new_output("error", ename="KeyboardInterrupt", evalue="",
                                                  traceback=["File /home/me/build/x.py, line 3", "KeyboardInterrupt"])]
    page = _prepare(nb, "A chapter", status, "05_9_transfer")
    assert "did not finish building" in page.cells[1].source and "--only 05_9_transfer" in page.cells[1].source
    assert page.cells[2].outputs[0].traceback == ["KeyboardInterrupt: "]          # no build paths on the page


def test_verdicts_beside_the_thesis():
    from lgp_minimal.results import verdict
    assert verdict({"value": 22.9, "thesis": 22.43}, "cpu") == "reproduced (within 10%)"
    assert verdict({"value": 25.0, "thesis": 22.43}, "cpu") == "not reproduced (+11%)"
    assert verdict({"value": 25.0, "thesis": 22.43, "tolerance": 0.2}, "cpu") == "reproduced (within 20%)"
    assert verdict({"value": "holds", "thesis": "holds"}, "cpu") == "reproduced"
    assert verdict({"value": 3.0, "thesis": None}, "cpu") == "no thesis value"
    assert verdict({"value": 1431.0, "thesis": 22.43}, "ci") == "ci: not compared"
    # a direction: better than the thesis is reproduced, worse is not
    assert verdict({"value": 0.0061, "thesis": 0.007, "better": "lower"}, "cpu") == "reproduced (better: -13%)"
    assert verdict({"value": 0.0061, "thesis": 0.007, "better": "higher"}, "cpu") == "not reproduced (-13%)"
    assert verdict({"value": -300.0, "thesis": -335.68, "better": "higher"}, "cpu") == "reproduced (better: +11%)"
    assert verdict({"value": -400.0, "thesis": -335.68, "better": "higher"}, "cpu") == "not reproduced (-19%)"
    # the chapter's stricter rule decides, and a change to the method is named
    rule = {"text": "1 of 3 seeds within 5 % of the physical GP", "met": False}
    assert verdict({"value": -355.6, "thesis": -348.91, "criterion": rule}, "cpu") == f"not reproduced ({rule['text']})"
    assert verdict({"value": "holds", "thesis": "holds", "method_change": "the prediction term"}, "cpu") == \
        "reproduced; with the prediction term"
    # a collapsed model is never reproduced nor better, whatever its number; a cost is not a result
    mean_image = {"value": 19.77, "thesis": 60.5, "better": "lower", "collapsed": "draws the mean image"}
    assert verdict(mean_image, "cpu") == "collapsed (draws the mean image)"
    assert verdict({**mean_image, "collapsed": None}, "cpu") == "reproduced (better: -67%)"
    cost = {"value": 12.0, "thesis": 900.0, "better": "lower", "not_compared": "a cost: this CPU, the thesis's GPU"}
    assert verdict(cost, "cpu") == "not compared (a cost: this CPU, the thesis's GPU)"
    from lgp_minimal.results import save_result
    with pytest.raises(ValueError, match="'collapsed' is a non-empty text"):
        save_result("x", [{**mean_image, "quantity": "q", "collapsed": True}], budget="cpu", seed=0, wall_time_s=0)


def test_progress_text_keeps_each_bars_last_state():
    from lgp_minimal.teaching.book import clean_progress_text
    stream = nbformat.v4.new_output
    cell = nbformat.v4.new_code_cell("")
    cell.outputs = [stream("stream", name="stderr", text="\rfit:   0%| 0/5"),
                    stream("stream", name="stderr", text="\rfit: 100%| 5/5"),
                    stream("stream", name="stderr", text="\n"),
                    stream("stream", name="stdout", text="done\n"),
                    stream("stream", name="stderr", text="\rgone:  50%| 1/2"),
                    stream("stream", name="stderr", text="\r          \r")]
    nb = nbformat.v4.new_notebook()
    nb.cells = [cell]
    clean_progress_text(nb)
    assert [(o.name, o.text) for o in nb.cells[0].outputs] == [("stderr", "fit: 100%| 5/5\n"),
                                                                ("stdout", "done\n")]


def test_book_reports_the_failing_chapter_and_cell(tmp_path):
    book = tmp_path / "book"
    book.mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# Broken"), nbformat.v4.new_code_cell("x = 1"),
                nbformat.v4.new_code_cell("raise RuntimeError('boom')")]
    nbformat.write(nb, book / "01_broken.ipynb")
    proc = run_cli("book", "--budget", "ci", "--book-dir", str(book), "--build-dir", str(tmp_path / "b"))
    assert proc.returncode == 1
    assert "FAILED: chapter 01_broken, cell 2" in proc.stdout and "boom" in proc.stdout


def cli_in_process(capsys, *args):
    """The CLI's exit code, stdout and stderr, without starting a Python process."""
    try:
        code = main(list(args))
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    if isinstance(code, str):                  # sys.exit(message): Python prints it, exit status 1
        return 1, captured.out, captured.err + code
    return code, captured.out, captured.err


def test_unknown_chapter_and_budget_are_clear_errors(capsys):
    code, _, err = cli_in_process(capsys, "book", "--only", "no_such_chapter")
    assert code != 0 and "chapters are" in err
    code, _, err = cli_in_process(capsys, "book", "--budget", "huge")
    assert code != 0 and "invalid choice" in err


@pytest.mark.needs_solutions
def test_exercises_check_command(capsys):
    code, out, _ = cli_in_process(capsys, "exercises", "--check")
    assert code == 0, out


def test_exercises_without_the_solutions_folder_say_what_a_release_lacks(capsys, tmp_path):
    code, _, err = cli_in_process(capsys, "exercises", "--check", "--solutions-dir", str(tmp_path / "solutions"))
    assert code == 2 and "a student release has none" in err and "Traceback" not in err


CHAPTERS = sorted((ROOT / "book").glob("*.ipynb"))
REFERENCE_PAGES = {"02_notation"}           # a page of the book that is not a lesson


def _bullets(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith(("- ", "* "))]


@pytest.mark.parametrize("path", [p for p in CHAPTERS if p.stem not in REFERENCE_PAGES], ids=lambda p: p.stem)
def test_every_chapter_has_the_shape_of_a_lesson(path):
    """Title with the thesis's section; what you will learn (3-5 points) and what to read first;
    at the end takeaways (3-5), exercises and further reading; no words of the project's process."""
    from lgp_minimal.teaching.book import read_first
    nb = nbformat.read(path, 4)
    markdown = [c.source for c in nb.cells if c.cell_type == "markdown"]
    first = markdown[0]
    assert re.match(r"# .+\(thesis (Sections?|Chapters?) ", first.splitlines()[0]), first.splitlines()[0]
    assert "**What you will learn**" in first and "**Read first**" in first
    learn = first.split("**What you will learn**")[1].split("**Read first**")[0]
    assert 3 <= len(_bullets(learn)) <= 5, learn
    assert read_first(nb)
    text = "\n\n".join(markdown)
    assert "## Takeaways" in text
    tail = text[text.rindex("## Takeaways"):]
    takeaways = tail.split("**Exercises**")[0]
    assert 3 <= len(_bullets(takeaways)) <= 5, takeaways
    assert "**Exercises**" in tail and "**Further reading**:" in tail
    for word in ("issue", "the design asks", "todo"):
        assert not re.search(rf"\b{word}\b", text.lower()), f"{path.stem}: {word!r} in the prose"


def test_the_introduction_lists_every_chapter_with_what_to_read_first():
    from lgp_minimal.teaching.book import chapter_guide
    guide = chapter_guide()
    for path in CHAPTERS:
        assert f"`{path.stem}`" in guide
    assert guide.count("\n| `") == len(CHAPTERS)


def test_sigterm_stops_the_book_without_publishing_the_interrupted_chapter(tmp_path):
    import os
    import signal
    import time
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "lgp_minimal", "book", "--budget", "ci", "--only", "03_3",
                             "--build-dir", str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    lines = []
    for line in proc.stdout:            # wait until the chapter's cells run (a kernel is busy) ...
        lines.append(line)
        if line.startswith("03_3_gaussian_processes:"):
            break
    time.sleep(2)                       # ... but stop well before it ends (about 6 s on an idle machine)
    proc.send_signal(signal.SIGTERM)
    out = "".join(lines) + proc.stdout.read()
    assert proc.wait(timeout=120) == 130, out
    assert "STOPPED after 0 of 1 chapter(s)" in out
    # no traceback of the build itself (the ended kernel may print its own on the way out)
    assert "lgp_minimal/teaching" not in out and "lgp_minimal/__main__" not in out, out
    assert not (tmp_path / "notebooks" / "03_3_gaussian_processes.ipynb").exists()
    assert not (tmp_path / "html").exists()


def test_a_notebook_cell_that_prints_a_trace_fails_the_test_run(tmp_path):
    """The page_traces plugin: under nbval, a cell that prints a path or a warning fails, one that
    prints a number passes."""
    import subprocess
    import sys
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print('RMSE 0.1')"),
                                         nbformat.v4.new_code_cell("from pathlib import Path; print(Path('results'))"),
                                         nbformat.v4.new_code_cell("print(repr(__import__('pathlib').Path('x.json')))"),
                                         nbformat.v4.new_code_cell("import warnings; warnings.warn('careful')")])
    nbformat.write(nb, tmp_path / "page.ipynb")
    run = subprocess.run([sys.executable, "-m", "pytest", str(tmp_path / "page.ipynb"), "--nbval-lax",
                          "--nbval-current-env", "-p", "no:cacheprovider", "-p", "lgp_minimal.teaching.page_traces",
                          "-q", "-rf"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert "2 failed, 2 passed" in run.stdout, run.stdout
    assert "a printed path object" in run.stdout and "a warning" in run.stdout


def _executed(markdown_outputs: list[str]) -> dict:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x")])
    nb.cells[0].outputs = [nbformat.v4.new_output("display_data", data={"text/markdown": m, "text/plain": "<Markdown>"})
                           for m in markdown_outputs]
    return nb


def test_the_chapter_and_the_results_page_give_each_row_the_same_verdict():
    """verdict_disagreements: a chapter's "Beside the thesis" table against its record, as the
    results page judges it; a row left out, judged otherwise, or not in the record is named."""
    from lgp_minimal.results import beside_thesis, verdict_disagreements
    rows = [{"quantity": "Table 5.3 RMSE", "value": 0.0061, "thesis": 0.007, "better": "lower", "note": ""},
            {"quantity": "Table 5.4 seed 1", "value": -360.1, "thesis": -348.9, "better": "higher", "note": "",
             "criterion": {"text": "6.2 % less reward than the physical GP; within 5 % counts", "met": False}},
            {"quantity": "a time (s)", "value": 1.0, "thesis": None, "note": ""}]
    record = {"chapter": "x", "budget": "cpu", "rows": rows}
    table = beside_thesis(rows, "cpu")
    assert "reproduced (better: -13%)" in table and "not reproduced (6.2 % less reward" in table
    assert "a time" not in table                                     # no thesis value: not judged
    assert verdict_disagreements(_executed([table]), record) == []
    # the chapter shows an older judgement of seed 1 (the 10 % band)
    stale = table.replace("not reproduced (6.2 % less reward than the physical GP; within 5 % counts)",
                          "reproduced (within 10%)")
    assert verdict_disagreements(_executed([stale]), record) == [
        "'Table 5.4 seed 1': the results page says 'not reproduced (6.2 % less reward than the physical GP; "
        "within 5 % counts)', the chapter 'reproduced (within 10%)'"]
    # the chapter shows no table, or the table of another run with a row the record lacks
    assert len(verdict_disagreements(_executed([]), record)) == 2
    other = beside_thesis(rows[:1] + [{"quantity": "Table 5.1 AE", "value": 2.0, "thesis": 0.29, "better": "lower"}], "cpu")
    found = verdict_disagreements(_executed([other]), record)
    assert [f.split(":")[0] for f in found] == ["'Table 5.4 seed 1'", "'Table 5.1 AE'"]


def test_a_thesis_number_without_a_direction_is_refused(tmp_path):
    from lgp_minimal.results import save_result
    with pytest.raises(ValueError, match="no direction.*better='lower' or 'higher'"):
        save_result("x", [{"quantity": "RMSE", "value": 0.1, "thesis": 0.2}], budget="cpu", seed=0, wall_time_s=1,
                    results_dir=tmp_path)
    assert not (tmp_path / "x.json").exists()
    save_result("x", [{"quantity": "claim", "value": "holds", "thesis": "holds"},
                      {"quantity": "noise", "value": 0.6, "thesis": 0.5, "criterion": {"text": "r", "met": True}}],
                budget="cpu", seed=0, wall_time_s=1, results_dir=tmp_path)


def test_build_problems_names_traces_and_disagreeing_verdicts(tmp_path):
    from lgp_minimal.results import save_result
    from lgp_minimal.teaching.book import build_problems
    (tmp_path / "notebooks").mkdir()
    rows = [{"quantity": "Table 5.3 RMSE", "value": 0.0061, "thesis": 0.007, "better": "lower"}]
    save_result("ch", rows, budget="cpu", seed=0, wall_time_s=1, results_dir=tmp_path / "results")
    nb = _executed(["| quantity | this book | thesis | verdict |\n|---|---|---|---|\n"
                    "| Table 5.3 RMSE | 0.0061 | 0.007 | not reproduced (-13%) |"])
    nb.cells[0].outputs.append(nbformat.v4.new_output("stream", name="stdout", text="wrote PosixPath('x')\n"))
    nbformat.write(nb, tmp_path / "notebooks" / "ch.ipynb")
    found = build_problems(tmp_path)
    assert len(found) == 2 and "a printed path object" in found[0]
    assert "the results page says 'reproduced (better: -13%)', the chapter 'not reproduced (-13%)'" in found[1]


def test_the_notation_page_lists_every_letter_of_the_chapters():
    from lgp_minimal.teaching.notation import math_symbols, undocumented_symbols
    assert undocumented_symbols(ROOT / "book") == {}
    # what counts as a symbol: letters, Greek and calligraphic letters, not TeX's words or code
    assert math_symbols(r"$\mathbf u = L \mathbf{v}$, $$\frac{a}{b}\, \mathcal{H}$$ `$HOME` $\text{III}_x$") == \
        {"u", "L", "v", "a", "b", "\\mathcal H", "x"}


def test_a_busy_machine_gives_the_chapter_only_the_cores_left(tmp_path, monkeypatch):
    from lgp_minimal.teaching import cpu_share
    stat = tmp_path / "stat"
    samples = iter(["cpu 100 0 100 800 0 0 0 0 0 0\n", "cpu 180 0 120 900 0 0 0 0 0 0\n"])
    monkeypatch.setattr(cpu_share.time, "sleep", lambda s: stat.write_text(next(samples, stat.read_text())))
    stat.write_text(next(samples))
    monkeypatch.setattr(cpu_share.os, "cpu_count", lambda: 2)
    busy = cpu_share.busy_cores(stat=stat)          # 100 of 200 jiffies busy on 2 cores
    assert busy == pytest.approx(1.0)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert cpu_share.kernel_threads(2, lambda: busy) == 1
    assert cpu_share.kernel_threads(2, lambda: 0.2) is None and cpu_share.kernel_threads(2, lambda: None) is None
    assert cpu_share.kernel_threads(2, lambda: 3.5) == 1                                            # never 0
    monkeypatch.setenv("OMP_NUM_THREADS", "2")                                                      # the user's choice:
    assert cpu_share.kernel_threads(2, lambda: pytest.fail("measured")) is None                    # not even measured
    assert cpu_share.busy_cores(stat=tmp_path / "missing") is None                                 # not Linux


def test_each_chapter_keeps_the_time_it_was_built(tmp_path):
    from lgp_minimal.teaching.book import ChapterRun, update_chapter_times
    runs = [ChapterRun("01_a", "A", 1.0, finished="2026-12-21 10:00"), ChapterRun("02_b", "B", 2.0, finished="2026-12-21 10:05")]
    times = update_chapter_times(runs, "ci", "cpu", tmp_path / "chapter_times.json")
    assert [times[k]["built"] for k in ("01_a", "02_b")] == ["2026-12-21 10:00", "2026-12-21 10:05"]
    assert times["01_a"]["machine"]


def test_the_results_summary_counts_verdicts_and_separates_the_rows_without_a_thesis_value():
    from lgp_minimal.results import summary_tables
    rows = [{"quantity": "a", "value": 1.0, "thesis": 1.05, "note": ""},
            {"quantity": "b", "value": 19.77, "thesis": 60.5, "better": "lower", "collapsed": "draws the mean image", "note": ""},
            {"quantity": "c", "value": 3.0, "thesis": None, "note": "seconds"},
            {"quantity": "c", "value": 3.0, "thesis": None, "note": "seconds"}]
    lines = summary_tables([{"chapter": "05_5_x", "budget": "cpu", "rows": rows}])
    text = "\n".join(lines)
    assert "| reproduced | 1 |" in text and "| collapsed | 1 |" in text and "| total | 2 |" in text
    beside, other = text.split("\n\n")[1:3]
    assert "| a |" in beside and "| c |" not in beside
    assert other.count("| c |") == 1                    # a row recorded twice is shown once
