"""Command line: ``python -m lgp_minimal book | exercises``.

    python -m lgp_minimal book [--budget ci|cpu|full] [--device cpu|cuda] [--only CHAPTER ...]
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


if __name__ == "__main__":
    sys.exit(main())
