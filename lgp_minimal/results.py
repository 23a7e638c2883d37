"""Experiment results on disk: each chapter records its numbers beside the thesis's values.

A record is one JSON file ``<results_dir>/<chapter>.json`` with the budget name, seed, wall time
and rows ``{quantity, value, thesis, note}``. The book build collects them into a summary table.
``results_dir`` defaults to ``$LGP_RESULTS_DIR`` or ``results/`` beside the package (the
repository root for an editable install); the book build points it into its build folder.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

RESULTS_ENV_VAR = "LGP_RESULTS_DIR"


def default_results_dir() -> Path:
    env = os.environ.get(RESULTS_ENV_VAR)
    return Path(env) if env else Path(__file__).resolve().parents[1] / "results"


def save_result(chapter: str, rows: list[dict], *, budget: str, seed: int, wall_time_s: float,
                results_dir: Path | None = None) -> Path:
    """Write the rows of one chapter; each row needs ``quantity`` and ``value``.

    ``thesis`` (the thesis's value, or None) and ``note`` are optional.
    """
    clean = []
    for row in rows:
        if "quantity" not in row or "value" not in row:
            raise ValueError(f"each row needs 'quantity' and 'value', got {row}")
        clean.append({"quantity": str(row["quantity"]), "value": _plain(row["value"]),
                      "thesis": _plain(row.get("thesis")), "note": str(row.get("note", ""))})
    folder = Path(results_dir) if results_dir is not None else default_results_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{chapter}.json"
    path.write_text(json.dumps({"chapter": chapter, "budget": budget, "seed": seed,
                                "wall_time_s": round(float(wall_time_s), 2),
                                "written": time.strftime("%Y-%m-%d %H:%M:%S"),
                                "rows": clean}, indent=1))
    return path


def _plain(v):
    if v is None or isinstance(v, str):
        return v
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def load_results(results_dir: Path) -> list[dict]:
    """All records in ``results_dir``, sorted by chapter."""
    folder = Path(results_dir)
    return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))] if folder.is_dir() else []
