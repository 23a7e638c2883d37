"""The book build: `python -m lgp_minimal book` on the real GP chapter and on a failing notebook."""
import json
import subprocess
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "lgp_minimal", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=900)


def test_book_builds_the_gp_chapter(tmp_path):
    proc = run_cli("book", "--budget", "ci", "--only", "03_3", "--build-dir", str(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "03_3_gaussian_processes" in proc.stdout and " s  ok" in proc.stdout
    index = (tmp_path / "html" / "index.html").read_text()
    assert "03_3_gaussian_processes.html" in index and "0.5043" in index   # thesis value beside ours
    page = (tmp_path / "html" / "03_3_gaussian_processes.html").read_text()
    assert page.count("image/png") >= 6                                     # the figures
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
    assert not [o for c in executed.cells for o in c.get("outputs", []) if o.output_type == "error"]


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


def test_unknown_chapter_and_budget_are_clear_errors():
    proc = run_cli("book", "--only", "no_such_chapter")
    assert proc.returncode != 0 and "chapters are" in proc.stderr
    proc = run_cli("book", "--budget", "huge")
    assert proc.returncode != 0 and "invalid choice" in proc.stderr


def test_exercises_check_command():
    proc = run_cli("exercises", "--check")
    assert proc.returncode == 0, proc.stdout
