"""Experiment results on disk: each chapter records its numbers beside the thesis's values.

A record is one JSON file ``<results_dir>/<chapter>.json`` with the budget name, seed, wall time
and rows ``{quantity, value, thesis, note}``. The book build collects them into a summary table
(:func:`summary_tables`). ``results_dir`` defaults to ``$LGP_RESULTS_DIR`` or ``results/`` beside
the package (the repository root for an editable install); the book build points it into its
build folder.

Experiments (``experiments/*.py``, one question each, beyond what a chapter runs in its own cells)
write the same records, with the code version, machine and duration, into ``experiments/results/``
(kept with the repository); the chapters render them with ``experiment_markdown``.
"""
from __future__ import annotations

import json
import re
import time
import warnings
from pathlib import Path
from typing import Callable

from .files import atomic_write, env_path
from .paths import REPO_ROOT, RESULTS_ENV_VAR
from .provenance import code_version, machine, same_processor, without_threads

EXPERIMENTS_DIR = REPO_ROOT / "experiments" / "results"


def default_results_dir() -> Path:
    return env_path(RESULTS_ENV_VAR) or REPO_ROOT / "results"


def save_result(chapter: str, rows: list[dict], *, budget: str, seed: int, wall_time_s: float,
                results_dir: Path | None = None, provenance: dict | None = None) -> Path:
    """Write the rows of one chapter (or experiment); each row needs ``quantity`` and ``value``.

    ``thesis`` (the thesis's value, or None) and ``note`` are optional; ``provenance`` (e.g. the
    command, code version and machine of an experiment) is stored as given. What :func:`verdict`
    reads is optional too: ``better`` ("lower" or "higher": which side of the thesis's value is
    better), ``tolerance``, ``criterion`` (the chapter's own rule, ``{"text": ..., "met": bool}``)
    ``method_change`` (what the result needs beyond the thesis's method), ``collapsed`` (how the
    model failed where its number could read as a success, e.g. "draws the mean image") and
    ``not_compared`` (why a value beside the thesis's is not a result of it, e.g. a cost on other
    hardware). A row's optional
    ``data`` (a dict of numbers, strings, and lists and dicts of them) is kept as it is, for a chapter that draws a record
    (e.g. a curve over epochs) rather than printing its table.
    """
    clean = []
    for row in rows:
        if "quantity" not in row or "value" not in row:
            raise ValueError(f"each row needs 'quantity' and 'value', got {row}")
        if row.get("better") not in (None, "lower", "higher"):
            raise ValueError(f"a row's 'better' is 'lower', 'higher' or None, got {row['better']!r} "
                             f"({row['quantity']})")
        rule = row.get("criterion")
        thesis = row.get("thesis")
        if thesis is not None and not isinstance(thesis, str) and row.get("better") is None and rule is None:
            raise ValueError(f"the row {row['quantity']!r} has a thesis value but no direction: say which side "
                             "is better (better='lower' or 'higher') or give the chapter's own rule "
                             "(criterion={'text': ..., 'met': ...})")
        if rule is not None and not (isinstance(rule, dict) and isinstance(rule.get("text"), str)
                                     and isinstance(rule.get("met"), bool)):
            raise ValueError(f"a row's 'criterion' is {{'text': str, 'met': bool}}, got {rule!r} ({row['quantity']})")
        for k in ("collapsed", "not_compared"):
            if row.get(k) is not None and not (isinstance(row[k], str) and row[k]):
                raise ValueError(f"a row's {k!r} is a non-empty text saying why, got {row[k]!r} ({row['quantity']})")
        clean.append({"quantity": str(row["quantity"]), "value": _plain(row["value"]),
                      "thesis": _plain(row.get("thesis")), "note": str(row.get("note", "")),
                      **({"tolerance": float(row["tolerance"])} if row.get("tolerance") is not None else {}),
                      **{k: row[k] for k in ("better", "criterion", "collapsed", "not_compared")
                         if row.get(k) is not None},
                      **({"method_change": str(row["method_change"])} if row.get("method_change") else {}),
                      **({"data": {str(k): _plain(v) for k, v in row["data"].items()}} if row.get("data") else {})})
    folder = Path(results_dir) if results_dir is not None else default_results_dir()
    path = folder / f"{chapter}.json"
    atomic_write(path, json.dumps({"chapter": chapter, "budget": budget, "seed": seed,
                                "wall_time_s": round(float(wall_time_s), 2),
                                "written": time.strftime("%Y-%m-%d %H:%M:%S"),
                                **({"provenance": provenance} if provenance else {}),
                                "rows": clean}, indent=1).encode())
    return path


def _plain(v):
    if v is None or isinstance(v, str):
        return v
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


DEFAULT_TOLERANCE = 0.10       # relative to the thesis's value


def verdict(row: dict, budget: str) -> str:
    """Whether a recorded row reproduces the thesis's value.

    - "no thesis value"; at the ``ci`` budget (a smoke test) "ci: not compared";
    - a row whose value is not a result of the thesis's kind (its ``not_compared``: e.g. a cost on
      other hardware) "not compared (<why>)";
    - a row whose model ``collapsed`` "collapsed (<how>)": never "reproduced", and never "better",
      however its number compares (a VAE that draws the mean image can have a lower error than
      the thesis's);
    - a row with the chapter's own ``criterion`` ({"text", "met"}, e.g. "within 5 % of the
      physical GP") is judged by it: "reproduced (<text>)" or "not reproduced (<text>)";
    - text values must match: "reproduced" or "not reproduced";
    - numbers: "reproduced (within 10 %)" (the row's relative ``tolerance``, default 10 %); past
      it on the ``better`` side ("lower" or "higher") "reproduced (better: -13 %)"; else "not
      reproduced (+23 %)".

    A row with a ``method_change`` adds "; with <change>", so that a result which needs a change
    to the thesis's method says so."""
    value, thesis = row.get("value"), row.get("thesis")
    if thesis is None:
        return "no thesis value"
    if budget == "ci":
        return "ci: not compared"
    if row.get("not_compared"):
        return f"not compared ({row['not_compared']})"
    if row.get("collapsed"):
        return f"collapsed ({row['collapsed']})"
    changed = f"; with {row['method_change']}" if row.get("method_change") else ""
    rule = row.get("criterion")
    if rule is not None:
        return f"{'reproduced' if rule['met'] else 'not reproduced'} ({rule['text']}){changed}"
    if isinstance(value, str) or isinstance(thesis, str):
        return ("reproduced" if str(value) == str(thesis) else "not reproduced") + changed
    if value is None or thesis == 0:
        return "not compared"
    tolerance = float(row.get("tolerance") or DEFAULT_TOLERANCE)
    off = (value - thesis) / abs(thesis)
    better = row.get("better")
    if abs(off) <= tolerance:
        out = f"reproduced (within {tolerance:.0%})"
    elif (better == "lower" and off < 0) or (better == "higher" and off > 0):
        out = f"reproduced (better: {off:+.0%})"
    else:
        out = f"not reproduced ({off:+.0%})"
    return out + changed


def _md(v) -> str:
    """A value as the text of a Markdown table cell."""
    if v is None:
        return ""
    return (f"{v:.4g}" if isinstance(v, float) else str(v)).replace("|", "/").replace("\n", " ")


BESIDE_THESIS_HEADER = "| quantity | this book | thesis | verdict |"


def beside_thesis(rows: list[dict], budget: str) -> str:
    """The rows that have a thesis value, as the Markdown table a chapter shows under its results:
    quantity, this book's value, the thesis's, and the :func:`verdict` the results page gives."""
    lines = [BESIDE_THESIS_HEADER, "|---|---|---|---|"]
    lines += [f"| {_md(row['quantity'])} | {_md(_plain(row['value']))} | {_md(_plain(row['thesis']))} | "
              f"{verdict(row, budget)} |" for row in rows if row.get("thesis") is not None]
    return "\n".join(lines)


def shown_verdicts(nb: dict) -> dict[str, str]:
    """{quantity: verdict} of every :func:`beside_thesis` table an executed notebook displays."""
    shown = {}
    for cell in nb.get("cells", []):
        for out in cell.get("outputs", []):
            text = out.get("data", {}).get("text/markdown", "")
            text = "".join(text) if isinstance(text, list) else text
            if BESIDE_THESIS_HEADER not in text:
                continue
            for line in text.split(BESIDE_THESIS_HEADER, 1)[1].splitlines()[2:]:
                cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
                if len(cells) == 4:
                    shown[cells[0]] = cells[3]
    return shown


def verdict_disagreements(nb: dict, record: dict) -> list[str]:
    """Where the chapter (its executed notebook ``nb``) and the results page (its ``record``) say
    different things: a row with a thesis value whose verdict the chapter does not show, or shows
    otherwise; a verdict the chapter shows for a row the record lacks. [] when they agree."""
    shown = shown_verdicts(nb)
    problems, recorded = [], set()
    for row in record["rows"]:
        if row.get("thesis") is None:
            continue
        quantity, judged = _md(row["quantity"]), verdict(row, record["budget"])
        recorded.add(quantity)
        if quantity not in shown:
            problems.append(f"{quantity!r}: the results page says {judged!r}, the chapter shows no verdict")
        elif shown[quantity] != judged:
            problems.append(f"{quantity!r}: the results page says {judged!r}, the chapter {shown[quantity]!r}")
    problems += [f"{q!r}: the chapter says {v!r}, the record has no such row" for q, v in shown.items()
                 if q not in recorded]
    return problems


def build_status(status: str) -> str:
    """A chapter's build status in one short line: "ok", or where it failed and with what error
    (not the failing cell's source), e.g. "failed at cell 12 (KeyboardInterrupt)"."""
    if not status.startswith("FAILED"):
        return _md(status)
    cell = re.search(r"\bcell (\d+)", status)
    error = re.search(r"\): ([A-Za-z_][\w.]*):", status) or re.search(r": ([A-Za-z_][\w.]*(?:Error|Interrupt|Exception)):", status)
    where = f" at cell {cell.group(1)}" if cell else ""
    return f"failed{where}" + (f" ({error.group(1)})" if error else "")


def verdict_kind(judged: str) -> str:
    """A verdict's kind, without its detail: "reproduced", "not reproduced", "collapsed", "not
    compared", "ci: not compared" or "no thesis value"."""
    return judged.split(" (")[0].split(";")[0]


def summary_sections(results: list[dict], chapter_times: dict | None = None,
                     link: Callable[[str], str] = str, row_link: Callable[[str], str] = str) -> dict[str, list[str]]:
    """The summary's Markdown tables, each a list of lines: ``builds``, every chapter's build (time,
    budget, device, status, when) and the total (empty without ``chapter_times``); ``verdicts``,
    how many rows each kind of verdict has; ``beside``, the rows beside a thesis value with their
    :func:`verdict`; ``other``, the rows without one. A row a record holds twice (the same
    quantity, value and note) is shown once. ``link`` turns a chapter's name into what its cell
    shows in the builds table (e.g. a link to its page), ``row_link`` in the others."""
    builds = []
    if chapter_times:
        builds += ["| chapter | build time (min) | budget | device | status | built |", "|---|---|---|---|---|---|"]
        builds += [f"| {link(name)} | {t['seconds'] / 60:.1f} | {t['budget']} | {t['device']} | {build_status(t['status'])} | "
                   f"{t['built']} |" for name, t in sorted(chapter_times.items())]
        budgets = sorted({t["budget"] for t in chapter_times.values()})
        total = sum(t["seconds"] for t in chapter_times.values())
        builds += [f"| total | {total / 60:.1f} | {', '.join(budgets)} | | | |"]
    seen, beside, other, counts = set(), [], [], {}
    for r in results:
        for row in r["rows"]:
            key = (r["chapter"], _md(row["quantity"]), _md(row["value"]), _md(row["note"]))
            if key in seen:
                continue
            seen.add(key)
            if row.get("thesis") is None:
                other.append(f"| {row_link(r['chapter'])} | {_md(row['quantity'])} | {_md(row['value'])} | "
                             f"{r['budget']} | {_md(row['note'])} |")
                continue
            judged = verdict(row, r["budget"])
            counts[verdict_kind(judged)] = counts.get(verdict_kind(judged), 0) + 1
            beside.append(f"| {row_link(r['chapter'])} | {_md(row['quantity'])} | {_md(row['value'])} | "
                          f"{_md(row['thesis'])} | {judged} | {r['budget']} | {_md(row['note'])} |")
    verdicts = ["| verdict | rows beside a thesis value |", "|---|---|",
                *[f"| {kind} | {n} |" for kind, n in sorted(counts.items(), key=lambda kv: -kv[1])],
                f"| total | {len(beside)} |"]
    return {"builds": builds, "verdicts": verdicts,
            "beside": ["| chapter | quantity | ours | thesis | verdict | budget | note |", "|---|---|---|---|---|---|---|",
                       *beside],
            "other": ["| chapter | quantity | ours | budget | note |", "|---|---|---|---|---|", *other]}


def summary_tables(results: list[dict], chapter_times: dict | None = None,
                   link: Callable[[str], str] = str, row_link: Callable[[str], str] = str) -> list[str]:
    """Markdown lines: the tables of :func:`summary_sections` that have rows, separated by empty
    lines."""
    sections = summary_sections(results, chapter_times, link, row_link)
    return [line for table in sections.values() if table for line in (*table, "")][:-1]


class DamagedRecordError(ValueError):
    """A results file that is not a record (truncated, edited, or not JSON)."""


def read_record(path: Path) -> dict:
    """One record; a damaged file raises DamagedRecordError naming it and how to rewrite it."""
    try:
        record = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DamagedRecordError(f"the results file {path} is damaged ({err}); delete it and run "
                                 "its chapter or experiment again") from err
    if not (isinstance(record, dict) and isinstance(record.get("rows"), list)):
        raise DamagedRecordError(f"the results file {path} is not a record (no 'rows' list); "
                                 "delete it and run its chapter or experiment again")
    return record


def load_results(results_dir: Path) -> list[dict]:
    """All records in ``results_dir``, sorted by chapter. A damaged file is left out with a
    warning naming it, so one bad file does not stop a whole book's summary."""
    folder = Path(results_dir)
    records = []
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            records.append(read_record(path))
        except DamagedRecordError as err:
            warnings.warn(str(err), RuntimeWarning, stacklevel=2)
    return records


def cached_row(cache: str | Path | None, key: str, compute) -> dict:
    """A record row kept in the folder ``cache`` as ``<key>.json``: read if it is there, else
    ``compute()`` and written (``cache`` None: always computed). For studies whose rows each cost
    minutes, so that an interrupted run computes only the rows it lacks."""
    path = None if cache is None else Path(cache) / f"{key}.json"
    if path is not None and path.is_file():
        return json.loads(path.read_text())
    row = compute()
    if path is not None:
        atomic_write(path, json.dumps(row).encode())
    return row


def load_record(name: str, results_dir: Path | None = None) -> dict | None:
    """The record ``<results_dir>/<name>.json`` (default: ``EXPERIMENTS_DIR``), or None if it
    does not exist; DamagedRecordError if it is damaged."""
    path = Path(results_dir if results_dir is not None else EXPERIMENTS_DIR) / f"{name}.json"
    return read_record(path) if path.is_file() else None


def experiment_markdown(name: str, results_dir: Path | None = None) -> str:
    """An experiment's record as Markdown: where it came from, then its rows as a table; or how
    to produce it when it has not been run."""
    record = load_record(name, results_dir)
    if record is None:
        return (f"*Not run yet: `python experiments/{name}.py` writes "
                f"`experiments/results/{name}.json` (at the budget `LGP_BUDGET` names).*")
    source = record.get("provenance", {})
    lines = [f"*From `experiments/results/{name}.json`: budget `{record['budget']}`, written "
             f"{record['written']}, {record['wall_time_s'] / 60:.1f} min"
             + (f" on {source['machine']}" if "machine" in source else "")
             + (f", {source['code']}" if "code" in source else "") + ".*", "",
             "| quantity | value | note |", "|---|---|---|"]
    differs = build_differs(source)
    if differs:
        lines[1:1] = ["", f"*This page was built {differs}: rerun the script to make the record on it.*"]
    stale = stale_models(record)
    if stale:
        lines[1:1] = ["", f"*The record was made with stored models that have changed since ({', '.join(stale)}): "
                          f"rerun `python experiments/{name}.py` for numbers of the models this book serves.*"]
    for row in record["rows"]:
        value = row["value"]
        shown = f"{value:.4g}" if isinstance(value, float) else ("" if value is None else str(value))
        lines.append(f"| {row['quantity']} | {shown} | {row['note']} |")
    return "\n".join(lines)


def build_differs(source: dict) -> str:
    """How this build's machine differs from a record's (``source``: its provenance), in words
    ("on another processor (...)"), or "" if it does not (or the record does not say). Only the
    processor counts, not the share of its cores a process had: float32 planning rounds
    differently on another processor, so a live episode may then drift from the record's. The code
    is not compared (every later commit would differ): the record names its own."""
    if not source.get("machine") or same_processor(source["machine"]):
        return ""
    return f"on another processor ({without_threads(machine())})"


def provenance(script: str, started: float) -> dict:
    """What an experiment record says about its run: the command, the library's code version, the
    machine, the seconds since ``started`` (a ``time.perf_counter()``) and the stored models it
    was served (``store.served_models``)."""
    from .store import served_models

    return {"command": f"python experiments/{Path(script).name}", "code": code_version(),
            "machine": machine(), "seconds": round(time.perf_counter() - started, 1), "models": served_models()}


def stale_models(record: dict, store_folder: Path | None = None) -> list[str]:
    """The stored models a record was made with that the store no longer holds as they were (the
    file's sha256 changed, or the entry is gone), by name; [] for a record that names none."""
    from . import store

    manifest = store.read_manifest(store_folder)["models"]
    return [used["name"] for key, used in record.get("provenance", {}).get("models", {}).items()
            if manifest.get(key, {}).get("sha256") != used["sha256"]]


def run_experiment(script: str, doc: str, measure) -> Path:
    """The command line of an experiment script: ``python experiments/NAME.py [--results-dir DIR]``.

    Reads the budget from ``$LGP_BUDGET`` (default ``cpu``), calls ``measure(budget)`` for the
    rows, and writes them as the record ``NAME`` with their provenance (default folder:
    ``EXPERIMENTS_DIR``). ``doc``: the script's docstring, whose first line is its description.
    """
    import argparse

    from .budget import get_budget

    parser = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    parser.add_argument("--results-dir", type=Path, default=EXPERIMENTS_DIR,
                        help="where the record goes (default: experiments/results/)")
    args = parser.parse_args()
    started = time.perf_counter()
    budget = get_budget()
    rows = measure(budget)
    path = save_result(Path(script).stem, rows, budget=budget.name, seed=0,
                       wall_time_s=time.perf_counter() - started, results_dir=args.results_dir,
                       provenance=provenance(script, started))
    print(f"wrote {path}")
    return path
