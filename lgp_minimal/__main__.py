"""Command line: ``python -m lgp_minimal book | site-check | models | exercises | grade | release``.

    python -m lgp_minimal book [--budget ci|cpu|full] [--device cpu|cuda] [--only CHAPTER ...]
    python -m lgp_minimal site-check [--build-dir build]
    python -m lgp_minimal models [--budget cpu] [--only NAME ...] [--check] [--device cuda]
    python -m lgp_minimal exercises [--check] [--force]
    python -m lgp_minimal exercises start CHAPTER [--into work]
    python -m lgp_minimal grade SUBMISSIONS [--timeout 120] [--out grades.csv] [--rubric marks.csv]
    python -m lgp_minimal release [OUT.zip]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .budget import BUDGETS, get_device
from .files import NotWritableError
from .teaching.book import REPO_ROOT, build_book
from .teaching.exercise_generation import UNREADABLE, generate_exercises


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lgp_minimal",
                                     description="The lgp textbook companion.")
    sub = parser.add_subparsers(dest="command", required=True)
    book = sub.add_parser("book", help="execute the chapters and build the HTML pages")
    book.add_argument("--budget", choices=list(BUDGETS), default=None,
                      help="run sizes (default: $LGP_BUDGET or cpu)")
    book.add_argument("--device", default=None,
                      help="where the networks train: cpu, cuda, cuda:N (default: $LGP_DEVICE or cpu)")
    book.add_argument("--only", nargs="+", metavar="CHAPTER",
                      help="chapters whose notebook name contains this (e.g. 03 or gaussian)")
    book.add_argument("--book-dir", type=Path, default=None, help="default: book/")
    book.add_argument("--build-dir", type=Path, default=None, help="default: build/")
    book.add_argument("--timeout", type=int, default=3600, help="seconds per cell")
    check = sub.add_parser("site-check", help="open the built pages in headless Chromium, offline, and "
                           "report what a reader would find wrong (and in the executed chapters: printed paths, warnings, "
                           "verdicts that differ from the results page); screenshots go to build/screenshots")
    check.add_argument("--build-dir", type=Path, default=REPO_ROOT / "build")
    pdf = sub.add_parser("pdf", help="print the built book to one PDF, build/html/lgp-book.pdf (after `make book`)")
    pdf.add_argument("--build-dir", type=Path, default=REPO_ROOT / "build")
    models = sub.add_parser("models", help="retrain the book's stored models from scratch (or --check them)")
    models.add_argument("--budget", choices=list(BUDGETS), default="cpu",
                        help="whose models (default: cpu, the budget the store serves)")
    models.add_argument("--only", nargs="+", metavar="NAME",
                        help="models whose name contains this (e.g. 'Pendulum AE' or 'joint')")
    models.add_argument("--device", default=None, help="where to train (default: $LGP_DEVICE or cpu)")
    models.add_argument("--check", action="store_true",
                        help="train nothing; exit 1 unless every model of the budget is stored intact")
    ex = sub.add_parser("exercises", help="regenerate exercises/ from solutions/ (never over a notebook "
                        "edited since it was generated, unless --force), or `start` a student's copy")
    ex.add_argument("action", nargs="?", choices=["start"],
                    help="start CHAPTER: copy the blank exercise into your working folder (--into)")
    ex.add_argument("chapter", nargs="?", help="with start: part of the exercise's name, e.g. 03_3")
    ex.add_argument("--into", type=Path, default=REPO_ROOT / "work",
                    help="with start: the folder for your copies (default: work/, which git ignores)")
    ex.add_argument("--check", action="store_true",
                    help="write nothing; say what is out of date or edited, exit 1 if anything is")
    ex.add_argument("--force", action="store_true",
                    help="also regenerate edited notebooks, after backing each up to exercises/.backup/")
    ex.add_argument("--solutions-dir", type=Path, default=REPO_ROOT / "solutions")
    ex.add_argument("--exercises-dir", type=Path, default=REPO_ROOT / "exercises")
    gr = sub.add_parser("grade", help="run every submitted exercise notebook against the official checks "
                        "of solutions/ and write grades.csv")
    gr.add_argument("submissions", type=Path, help="a folder with one subfolder of notebooks per student")
    gr.add_argument("--solutions-dir", type=Path, default=REPO_ROOT / "solutions")
    gr.add_argument("--timeout", type=int, default=120, help="seconds per cell before it is interrupted")
    gr.add_argument("--out", type=Path, default=None,
                    help="the CSV (default: SUBMISSIONS-grades.csv beside the folder); never inside the "
                         "submissions, never over a file that is not an earlier grades.csv; the gradebook "
                         "X-gradebook.csv and the feedback folder X-feedback/ are named after it")
    gr.add_argument("--rubric", type=Path, default=None,
                    help="the written questions' points, entered by hand (default: X-rubric.csv beside the "
                         "CSV; the first run writes it as a template with every answer to mark)")
    rel = sub.add_parser("release", help="zip the repository for students: every tracked file without solutions/ "
                         "(refused while an exercise is out of date; never over an existing file)")
    rel.add_argument("out", nargs="?", type=Path, default=REPO_ROOT / "build" / "lgp-student-release.zip",
                     help="the zip to write (default: build/lgp-student-release.zip)")
    args = parser.parse_args(argv)
    if any(not str(o).strip() for o in (getattr(args, "only", None) or [])):
        parser.error("--only needs non-empty names (an empty one would match everything); "
                     "leave --only out to take them all")

    if args.command == "book":
        try:
            get_device(args.device)                 # refuse an unknown or absent device up front
        except ValueError as err:
            parser.error(str(err))
        try:
            return build_book(args.budget, args.only, args.book_dir, args.build_dir, args.timeout,
                              args.device)
        except NotWritableError as err:
            parser.error(str(err))
    if args.command == "models":
        try:
            return models_command(args, parser)
        except NotWritableError as err:
            parser.error(str(err))
    if args.command == "grade":
        from .teaching.gradebook import summary_table
        from .teaching.grading import companions, default_out, grade

        try:
            rows = grade(args.submissions, args.solutions_dir, args.out, args.timeout, rubric=args.rubric)
        except ValueError as err:
            parser.error(str(err))
        out = args.out or default_out(args.submissions)
        print(summary_table(rows))
        print(f"\none row per check: {out}\none row per student (for an LMS gradebook): "
              f"{companions(out)['gradebook']}")
        return 130 if rows and rows[-1].check == "interrupted" else 0
    if args.command == "release":
        from .teaching.release import make_release

        try:
            make_release(args.out, REPO_ROOT)
        except ValueError as err:
            parser.error(str(err))
        return 0
    if args.command == "pdf":
        from .teaching.pdf import build_pdf

        try:
            print(f"the book as one PDF: {build_pdf(args.build_dir)}")
        except RuntimeError as err:
            parser.error(str(err))
        return 0
    if args.command == "site-check":
        from .teaching.site_check import check_site

        html_dir = args.build_dir / "html"
        if not (html_dir / "index.html").exists():
            parser.error(f"no built site in {html_dir}; run `make book` first")
        from .teaching.book import build_problems

        problems = build_problems(args.build_dir) + check_site(html_dir, args.build_dir / "screenshots")
        print("\n".join(problems) if problems else
              f"every page of {html_dir} reads offline; screenshots in {args.build_dir / 'screenshots'}")
        return 1 if problems else 0
    return exercises_command(args, parser)


def exercises_command(args, parser) -> int:
    from .teaching.exercise_generation import STATUS_TEXT, exercise_status, start_exercise

    if args.action == "start":
        if not args.chapter:
            parser.error("exercises start needs a chapter, e.g. `python -m lgp_minimal exercises start 03_3`")
        try:
            copy = start_exercise(args.chapter, args.exercises_dir, args.into)
        except (ValueError, FileExistsError) as err:
            print(err)
            return 1
        print(f"your copy: {copy} (open it with `make jupyter`; regenerating exercises/ never touches it)")
        return 0
    if not Path(args.solutions_dir).is_dir():
        parser.error(f"{args.solutions_dir} is not a folder of solution notebooks: regenerating or checking "
                     "exercises/ needs the instructor's solutions/ (a student release has none; "
                     "`python -m lgp_minimal exercises start CHAPTER` copies an exercise to work on)")
    if args.check:
        stale = {p: s for p, s in exercise_status(args.solutions_dir, args.exercises_dir).items()
                 if s != "up to date"}
        for path, state in stale.items():
            print(f"{path}: {STATUS_TEXT[state]}")
        if not stale:
            print("exercises/ is up to date")
        return 1 if stale else 0
    written = generate_exercises(args.solutions_dir, args.exercises_dir, force=args.force)
    print(f"wrote {len(written)} exercise notebook(s)" + "".join(f"\n  {p}" for p in written))
    unreadable = False
    for path, state in exercise_status(args.solutions_dir, args.exercises_dir).items():
        if state != "up to date":
            print(f"left alone: {path}: {STATUS_TEXT[state]}")
            unreadable |= state in UNREADABLE
    return 1 if unreadable else 0


def models_command(args, parser) -> int:
    from . import recipes, store, trained_models
    from .budget import get_budget

    budget = get_budget(args.budget)
    if args.check:
        problems = store.verify()
        stored = store.read_manifest()["models"]
        missing = [r.name for r in recipes.book_recipes(budget) if r.key not in stored]
        problems += [f"not stored: {name} (train it with `python -m lgp_minimal models --budget "
                     f"{budget.name} --only '{name}'`)" for name in missing]
        for line in problems:
            print(line)
        print(f"store {store.store_dir()}: {len(stored)} model(s); the {budget.name!r} budget's "
              f"{len(recipes.book_recipes(budget))} are " + ("all stored and intact" if not problems
                                                             else f"not all usable ({len(problems)} problem(s))"))
        return 1 if problems else 0
    try:
        device = get_device(args.device)
        done = trained_models.rebuild_store(budget, args.only, device=device)
    except ValueError as err:
        parser.error(str(err))
    same = [s for _, _, s in done if s is not None]
    print(f"stored {len(done)} model(s) in {store.store_dir()}; {sum(same)} of {len(same)} identical "
          "bit for bit to the files they replaced")
    return 0


if __name__ == "__main__":
    sys.exit(main())
