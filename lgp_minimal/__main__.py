"""Command line: ``python -m lgp_minimal book | site-check | models | exercises``.

    python -m lgp_minimal book [--budget ci|cpu|full] [--device cpu|cuda] [--only CHAPTER ...]
    python -m lgp_minimal site-check [--build-dir build]
    python -m lgp_minimal models [--budget cpu] [--only NAME ...] [--check] [--device cuda]
    python -m lgp_minimal exercises [--check]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .book import REPO_ROOT, build_book
from .budget import BUDGETS, get_device
from .exercise_generation import generate_exercises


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
                           "report what a reader would find wrong; screenshots go to build/screenshots")
    check.add_argument("--build-dir", type=Path, default=REPO_ROOT / "build")
    models = sub.add_parser("models", help="retrain the book's stored models from scratch (or --check them)")
    models.add_argument("--budget", choices=list(BUDGETS), default="cpu",
                        help="whose models (default: cpu, the budget the store serves)")
    models.add_argument("--only", nargs="+", metavar="NAME",
                        help="models whose name contains this (e.g. 'Pendulum AE' or 'joint')")
    models.add_argument("--device", default=None, help="where to train (default: $LGP_DEVICE or cpu)")
    models.add_argument("--check", action="store_true",
                        help="train nothing; exit 1 unless every model of the budget is stored intact")
    ex = sub.add_parser("exercises", help="regenerate exercises/ from solutions/")
    ex.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if exercises/ is stale")
    ex.add_argument("--solutions-dir", type=Path, default=REPO_ROOT / "solutions")
    ex.add_argument("--exercises-dir", type=Path, default=REPO_ROOT / "exercises")
    args = parser.parse_args(argv)

    if args.command == "book":
        try:
            get_device(args.device)                 # refuse an unknown or absent device up front
        except ValueError as err:
            parser.error(str(err))
        return build_book(args.budget, args.only, args.book_dir, args.build_dir, args.timeout,
                          args.device)
    if args.command == "models":
        return models_command(args, parser)
    if args.command == "site-check":
        from .site import check_site

        html_dir = args.build_dir / "html"
        if not (html_dir / "index.html").exists():
            parser.error(f"no built site in {html_dir}; run `make book` first")
        problems = check_site(html_dir, args.build_dir / "screenshots")
        print("\n".join(problems) if problems else
              f"every page of {html_dir} reads offline; screenshots in {args.build_dir / 'screenshots'}")
        return 1 if problems else 0
    changed = generate_exercises(args.solutions_dir, args.exercises_dir, check=args.check)
    if args.check:
        if changed:
            print("exercises/ is stale; run `python -m lgp_minimal exercises`. Stale:\n"
                  + "\n".join(f"  {p}" for p in changed))
            return 1
        print("exercises/ is up to date")
        return 0
    print(f"wrote {len(changed)} exercise notebook(s)" + "".join(f"\n  {p}" for p in changed))
    return 0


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
