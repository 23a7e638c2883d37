"""Grading a class: every submitted exercise notebook run against the official checks.

``python -m lgp_minimal grade SUBMISSIONS/`` (:func:`grade`) takes every ``*.ipynb`` under
``SUBMISSIONS`` (one folder per student: ``SUBMISSIONS/<student>/<exercise>.ipynb``), and for each

1. finds its solution notebook in ``solutions/`` by file name (a copy an LMS renamed, e.g.
   ``..._exercises (1).ipynb``, is matched with a warning in its rows);
2. replaces its check cells (tagged ``check``) with the official ones from the solution, at the
   places the exercise had them (each generated cell remembers its place in
   ``metadata.lgp_exercise_cell``), so that no edited, deleted or added check counts;
3. puts a guard before each official check: it removes the IPython hooks a submission may have
   installed (input and AST transformers, a custom exception handler, event callbacks, a trace
   function) and imports the library and the check functions afresh from the installed files, so
   a rebound ``check_*`` name or a patched ``compare`` is not what scores; each check ends by
   printing a token drawn for this run, and only a check that printed it without an error passes;
4. runs it in a fresh kernel (at the ``ci`` budget unless ``LGP_BUDGET`` says otherwise) in a
   temporary copy of the student's folder, with ``$HOME`` and the caches there too, isolated by
   ``sandbox`` (user namespaces where the machine has them: the rest of the filesystem read-only,
   the other submissions, ``solutions/`` and the grades hidden, no network); with a time limit
   per cell, past errors, crashes and endless loops (an interrupted cell fails, the next ones
   still run); every process the notebook started is ended before its scores are read;
5. scores each official check: its ``points`` (cell metadata, default 1) if it passed, else 0 with
   the error's message; instructor-only checks (tagged ``hidden`` in the solution, absent from the
   exercise) run and score like the others;
6. adds the written questions' points from the rubric file (:mod:`.rubric`), and keeps the
   executed notebook with its scores as the student's feedback (:mod:`.feedback`).

It writes, beside the submissions folder and once every submission's processes are gone:
``SUBMISSIONS-grades.csv`` (student, notebook, check, points, max, message: one row per check,
atomically), ``SUBMISSIONS-gradebook.csv`` (one row per student, :mod:`.gradebook`),
``SUBMISSIONS-feedback/`` and, the first time, the rubric template ``SUBMISSIONS-rubric.csv``.
Ctrl-C or SIGTERM stops grading and writes what was graded so far, with a row saying after how
many notebooks it stopped. The library's files are hashed before grading and after each
submission: a submission that changed them stops the grading with its name.
"""
from __future__ import annotations

import csv
import hashlib
import io
import os
import secrets
import shutil
import signal
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import nbformat

from ..files import atomic_write
from ..paths import REPO_ROOT
from .check_cells import check_imports, guarded, official_checks, score_check, with_official_checks
from .feedback import FeedbackFolder, feedback_notebook
from .gradebook import check_gradebook_path, exercise_name, gradebook_csv
from .interrupts import kernel_was_signalled, sigterm_as_interrupt
from .kernels import ipc_kernel_manager, shut_down
from .rubric import Question, answer, read_marks, template, written_questions
from .sandbox import isolation, kernel_prefix

HEADER = ["student", "notebook", "check", "points", "max", "message"]
LIBRARY = REPO_ROOT / "lgp_minimal"                 # the checks and their references


@dataclass
class Grade:
    student: str
    notebook: str
    check: str
    points: float
    max_points: float
    message: str


@dataclass
class GradedNotebook:
    """What grading one notebook gives: its rows, the notebook as it ran (None if the submission
    could not be read), the submission as handed in, the solution's written questions, and the
    token its checks printed."""
    rows: list[Grade]
    executed: nbformat.NotebookNode | None = None
    submission: nbformat.NotebookNode | None = None
    questions: tuple[Question, ...] = ()
    token: str = ""


def _kernel_manager(folder: Path, hide: list[Path]):
    """A kernel manager whose kernel starts inside ``sandbox.kernel_prefix`` and talks to the
    grader over Unix sockets in ``folder`` (there is no network inside the sandbox)."""
    return ipc_kernel_manager(folder, kernel_prefix(folder, hide))


def _run(nb: nbformat.NotebookNode, folder: Path, cwd: Path, timeout: int, hide: list[Path]) -> nbformat.NotebookNode:
    """Execute ``nb`` in a sandboxed kernel working in ``cwd`` with everything it may write in
    ``folder``; every process it started is ended before this returns."""
    from nbclient import NotebookClient

    from ..budget import BUDGET_ENV_VAR

    env = {k: v for k, v in os.environ.items() if not k.startswith(("JPY_", "JUPYTER_", "LGP_"))}
    for name, sub in (("HOME", "home"), ("LGP_CACHE", "cache"), ("IPYTHONDIR", "ipython"),
                      ("MPLCONFIGDIR", "matplotlib"), ("JUPYTER_RUNTIME_DIR", "runtime"), ("TMPDIR", "tmp"),
                      ("LGP_RESULTS_DIR", "results"), ("XDG_CACHE_HOME", "xdg-cache")):
        (folder / sub).mkdir(exist_ok=True)
        env[name] = str(folder / sub)
    env[BUDGET_ENV_VAR] = os.environ.get(BUDGET_ENV_VAR, "ci")   # the checks need no more than the ci sizes
    env["MPLBACKEND"] = "Agg"
    km = _kernel_manager(folder, hide)
    group = {}

    def note_group(**_):                              # the kernel's process group, once it runs
        if km.provisioner is not None:
            group.setdefault("pgid", getattr(km.provisioner, "pgid", None))

    client = NotebookClient(nb, km=km, timeout=timeout, allow_errors=True, interrupt_on_timeout=True,
                            resources={"metadata": {"path": str(cwd)}}, on_cell_start=note_group)
    try:
        client.execute(env=env, cwd=str(cwd))
    except Exception as exc:                          # the kernel died: the remaining checks score 0
        nb.metadata["grading_error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200] if str(exc) else ''}"
    finally:
        shut_down(km)
        if group.get("pgid"):                         # what the notebook started in the kernel's group
            try:
                os.killpg(group["pgid"], signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
    if kernel_was_signalled(client):                  # Ctrl-C or SIGTERM: grading stops too
        raise KeyboardInterrupt
    return nb


def solution_for(path: Path, solutions_dir: Path) -> tuple[Path | None, str]:
    """The solution of a submitted notebook: the same file name, or the name an LMS download gives a
    second copy (``name (1).ipynb``, ``name-1.ipynb``) with a note saying so; (None, "") if none."""
    exact = Path(solutions_dir) / path.name
    if exact.exists():
        return exact, ""
    base = exercise_name(path.name)
    renamed = Path(solutions_dir) / f"{base}.ipynb"
    if base != path.stem and renamed.exists():
        return renamed, f" (graded as {renamed.name})"
    return None, ""


def grade_notebook(path: Path, student: str, solutions_dir: Path, timeout: int = 120,
                   hide: list[Path] | None = None) -> GradedNotebook:
    """Grade one submitted notebook, in a temporary copy of its folder (see the module
    docstring): one row per official check, and the notebook as it ran. ``hide``: folders its
    kernel must not see."""
    solution_path, renamed = solution_for(path, solutions_dir)
    if solution_path is None:
        return GradedNotebook([Grade(student, path.name, "-", 0, 0, f"no exercise of this name in {solutions_dir}")])
    solution = nbformat.read(solution_path, as_version=4)
    checks, questions = official_checks(solution), tuple(written_questions(solution))
    try:
        submission = nbformat.read(path, as_version=4)
    except Exception as exc:
        return GradedNotebook([Grade(student, path.name, f"check {k + 1}", 0, float(c.metadata.get("points", 1)),
                                     f"the notebook cannot be read: {type(exc).__name__}{renamed}")
                               for k, (_, c) in enumerate(checks)], questions=questions)
    token = f"lgp-check-passed-{secrets.token_hex(16)}"
    nb = guarded(with_official_checks(submission, solution), check_imports(solution), token)
    with tempfile.TemporaryDirectory(prefix="lgp-grade-") as tmp:
        folder = Path(tmp)
        work = folder / "work"
        shutil.copytree(path.parent, work, symlinks=True,
                        ignore=lambda d, names: [n for n in names if n == ".ipynb_checkpoints"])
        graded = _run(nb, folder, work, timeout, list(hide or []))
    problem = graded.metadata.get("grading_error")
    rows = []
    for cell in graded.cells:
        if "grade_id" in cell.get("metadata", {}):
            ok, message = score_check(cell, problem, token)
            top = float(cell.metadata.get("points", 1))
            rows.append(Grade(student, path.name, cell.metadata["grade_id"], top if ok else 0.0, top, message + renamed))
    return GradedNotebook(rows, graded, submission, questions, token)


def library_digest() -> str:
    """A hash of the library's Python files (the checks and the references they compare with)."""
    h = hashlib.sha256()
    for f in sorted(LIBRARY.rglob("*.py")):
        h.update(str(f.relative_to(LIBRARY)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def default_out(submissions_dir: Path) -> Path:
    """Where ``grade`` writes by default: ``<submissions>-grades.csv`` beside the folder."""
    submissions_dir = Path(submissions_dir).resolve()
    return submissions_dir.with_name(f"{submissions_dir.name}-grades.csv")


def companions(out_csv: Path) -> dict[str, Path]:
    """The files named after the grades CSV ``X-grades.csv`` (or ``X.csv``): the gradebook
    ``X-gradebook.csv``, the feedback folder ``X-feedback/`` and the default rubric ``X-rubric.csv``."""
    out_csv = Path(out_csv)
    base = out_csv.name[:-len("-grades.csv")] if out_csv.name.endswith("-grades.csv") else out_csv.stem
    return {"gradebook": out_csv.with_name(f"{base}-gradebook.csv"), "feedback": out_csv.with_name(f"{base}-feedback"),
            "rubric": out_csv.with_name(f"{base}-rubric.csv")}


def _outside(path: Path, submissions_dir: Path, what: str) -> None:
    p, subs = Path(path).resolve(), Path(submissions_dir).resolve()
    if p == subs or subs in p.parents:
        raise ValueError(f"{what} {path} is inside the submissions folder {submissions_dir}, where a "
                         "notebook could reach it; choose a file outside it")


def _check_out(out_csv: Path, submissions_dir: Path) -> None:
    _outside(out_csv, submissions_dir, "--out")
    out = Path(out_csv).resolve()
    if out.is_dir():
        raise ValueError(f"--out {out_csv} is a folder; give the CSV file to write")
    if out.exists():
        try:
            first = out.read_text().splitlines()[:1]
        except (OSError, UnicodeDecodeError):
            first = None
        if first != [",".join(HEADER)]:
            raise ValueError(f"--out {out_csv} exists and is not a grades.csv of this grader; it is "
                             "left as it is: choose another file or move it away")


def hidden_folders(submissions_dir: Path, solutions_dir: Path, *outputs: Path) -> list[Path]:
    """The folders a submission's kernel sees empty: the submissions, the solutions, the folders of
    the grader's outputs (``outputs``: the grades, the rubric, ...) and the instructor's ``$HOME``,
    each unless Python or the library lives in it (the kernel needs them; in the sandbox they are
    read-only)."""
    needed = [LIBRARY, Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve(), Path(sys.executable).resolve()]
    folders = [Path(submissions_dir), Path(solutions_dir), *(Path(o).resolve().parent for o in outputs), Path.home()]
    out = []
    for folder in (f.resolve() for f in folders):
        if folder not in out and not any(folder == p or folder in p.parents for p in needed):
            out.append(folder)
    return out


def _written_rows(result: GradedNotebook, student: str, notebook: str, marks, rubric_path: Path) -> list[Grade]:
    """A row per written question: the points entered in the rubric file, or 0 and "not marked yet"."""
    rows = []
    for q in result.questions:
        points, comment = (marks or {}).get((student, notebook, q.name), (None, ""))
        if points is None:
            message = f"not marked yet: enter its points in {rubric_path}"
        else:
            message = "marked" + (f": {comment}" if comment else "")
        rows.append(Grade(student, notebook, q.name, points or 0.0, q.points, message))
    return rows


class LibraryChanged(Exception):
    """A submission changed the library's files: grading stops (raised inside :func:`grade`)."""


def grade(submissions_dir: Path, solutions_dir: Path, out_csv: Path | None = None,
          timeout: int = 120, report=print, rubric: Path | None = None) -> list[Grade]:
    """Grade every ``*.ipynb`` under ``submissions_dir``; writes ``out_csv`` (default
    :func:`default_out`) and its :func:`companions`, and returns the rows. ``rubric``: the marks
    of the written questions (default: the companion ``X-rubric.csv``; written as a template when
    it does not exist). ``report``: called with each line of progress."""
    submissions_dir = Path(submissions_dir)
    if not submissions_dir.is_dir():
        raise ValueError(f"{submissions_dir} is not a folder of submissions")
    if not Path(solutions_dir).is_dir():
        raise ValueError(f"{solutions_dir} is not a folder of solution notebooks (--solutions-dir)")
    out_csv = Path(out_csv) if out_csv else default_out(submissions_dir)
    _check_out(out_csv, submissions_dir)
    outputs = companions(out_csv)
    rubric_path = Path(rubric) if rubric else outputs["rubric"]
    for what, path in (("the gradebook", outputs["gradebook"]), ("the feedback folder", outputs["feedback"]),
                       ("--rubric", rubric_path)):
        _outside(path, submissions_dir, what)
    check_gradebook_path(outputs["gradebook"])
    paths = [p for p in sorted(submissions_dir.rglob("*.ipynb")) if ".ipynb_checkpoints" not in p.parts]
    students = {p: (p.relative_to(submissions_dir).parts[0] if len(p.relative_to(submissions_dir).parts) > 1 else "-")
                for p in paths}
    marks = None
    if rubric_path.exists():
        marks = read_marks(rubric_path, _expected_marks(paths, students, Path(solutions_dir)))
    hide = hidden_folders(submissions_dir, Path(solutions_dir), out_csv, rubric_path, outputs["feedback"])
    report(f"isolation: {isolation()}")
    feedback = FeedbackFolder(outputs["feedback"])
    try:
        rows, to_mark = _grade_all(paths, students, submissions_dir, solutions_dir, timeout, hide, marks,
                                   rubric_path, feedback, report)
    except BaseException:
        feedback.discard()
        raise
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(HEADER)
    writer.writerows([[g.student, g.notebook, g.check, g.points, g.max_points, g.message] for g in rows])
    atomic_write(out_csv, text.getvalue().encode())
    gradebook_csv(outputs["gradebook"], rows)
    report(f"feedback notebooks: {feedback.publish()}")
    if marks is None and to_mark and not rubric_path.exists():
        template(rubric_path, to_mark)
        report(f"rubric: {len(to_mark)} written answers to mark, listed in {rubric_path}; enter their points "
               "and run grade again")
    elif marks is not None:
        report(f"rubric: {sum(p is not None for p, _ in marks.values())} of {len(to_mark)} written answers "
               f"marked in {rubric_path}")
    return rows


def _grade_all(paths, students, submissions_dir, solutions_dir, timeout, hide, marks, rubric_path,
               feedback, report) -> tuple[list[Grade], list]:
    """Grade ``paths`` in turn into rows and feedback; Ctrl-C, SIGTERM or a changed library stops
    the loop with a row saying after how many notebooks. Also returns the written answers to mark."""
    digest = library_digest()
    rows, done, to_mark = [], 0, []
    try:
        with sigterm_as_interrupt() as rearm:
            for path in paths:
                rearm()
                student = students[path]
                result = grade_notebook(path, student, solutions_dir, timeout, hide)
                written = _written_rows(result, student, path.name, marks, rubric_path)
                rows += result.rows + written
                to_mark += [(student, path.name, q, answer(result.submission, q) if result.submission else "")
                            for q in result.questions]
                feedback.write(student, path.name, feedback_notebook(result.executed, student, path.name,
                                                                     result.rows + written, result.token))
                done += 1
                if library_digest() != digest:
                    rows.append(Grade(student, path.name, "-", 0, 0, "this submission changed the library's files"))
                    raise LibraryChanged(f"{path.relative_to(submissions_dir)} changed the library's files in "
                                         f"{LIBRARY}; restore them (git checkout lgp_minimal) before grading again")
    except (KeyboardInterrupt, LibraryChanged) as exc:
        why = str(exc) or "interrupted"
        rows.append(Grade("-", "-", "interrupted", 0, 0, f"grading stopped after {done} of {len(paths)} notebooks: {why}"))
        report(f"grading stopped after {done} of {len(paths)} notebooks ({why}); what was graded is written")
    return rows, to_mark


def _expected_marks(paths, students, solutions_dir: Path) -> dict[tuple[str, str, str], float]:
    """The maximum of every written question a submission has, by (student, notebook, question)."""
    expected, questions = {}, {}
    for path in paths:
        solution, _ = solution_for(path, solutions_dir)
        if solution is None:
            continue
        if solution not in questions:
            try:
                questions[solution] = written_questions(nbformat.read(solution, as_version=4))
            except Exception:                        # an unreadable solution: grade_notebook names it
                questions[solution] = []
        expected.update({(students[path], path.name, q.name): q.points for q in questions[solution]})
    return expected
