"""A recipe's trained model, from wherever it can come from fastest, and its stored form.

:func:`get_model` returns the model of a ``recipes.Recipe``

1. from the store that ships with the book (``models/``, its sha256 verified), unless
   ``$LGP_RETRAIN`` is 1;
2. else from the reader's cache, where an earlier run finished it (``~/.cache/lgp/models``: the
   networks' checkpoints; ``~/.cache/lgp/fits``: fitted GPs, in the store's format);
3. else by training it now with the library's training code; a network writes a checkpoint after
   every epoch, so an interrupted run resumes.

Each kind of recipe (``recipes.KINDS``) is trained, stored and loaded its own way: one
``model_kinds.ModelKind`` per kind, in ``model_kinds.MODEL_KINDS``. :func:`to_payload` and
:func:`from_payload` turn a model into its stored form (``stored_form``: what a file holds) and
back; a manifest entry names the code and machine that trained it (``provenance``).

``python -m lgp_minimal models`` (``make models``) retrains the stored models from scratch with
:func:`rebuild_store`; on the same CPU and library the files come out identical, bit for bit.
"""
from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from . import store, stored_form
from .budget import Budget
from .checkpoint import read_checkpoint
from .data import CACHE_ENV_VAR, cache_dir
from .files import ensure_writable, exclusive
from .model_kinds import kind_of
from .paths import REPO_ROOT, RETRAIN_ENV_VAR
from .provenance import code_version, cpu_model, machine, without_threads  # noqa: F401  (cpu_model: still importable from here)
from .recipes import STORED_BUDGET, Recipe, book_recipes
from .stored_form import gp_from_state as _gp_from_state  # noqa: F401  (its name here before stored_form)


@dataclass
class Obtained:
    """A recipe's model with its training history. ``source``: "store" (shipped with the book),
    "cache" (trained by an earlier run on this machine) or "trained" (now); ``seconds``: its
    training time, and ``trained_on`` the machine (from the manifest for a stored model)."""

    recipe: Recipe
    model: torch.nn.Module
    history: dict
    source: str
    seconds: float
    trained_on: str = ""


RETRAIN_VALUES = {"1": True, "true": True, "yes": True, "0": False, "false": False, "no": False, "": False}


def retrain_requested() -> bool:
    """``$LGP_RETRAIN`` is 1 (or true / yes): chapters train instead of loading the store; 0, false,
    no or unset: they load it. Any other value is refused (a typo must not silently mean "no")."""
    value = os.environ.get(RETRAIN_ENV_VAR, "").strip().lower()
    if value not in RETRAIN_VALUES:
        raise ValueError(f"${RETRAIN_ENV_VAR}={os.environ[RETRAIN_ENV_VAR]!r} is not understood; set it to 1 "
                         "(train the models) or 0 (load them from the store), or unset it")
    return RETRAIN_VALUES[value]


def checkpoint_file(recipe: Recipe, folder: Path | None = None) -> Path:
    """The reader's checkpoint of a network recipe (deleting it retrains that model)."""
    return (folder or cache_dir() / "models") / f"{recipe.slug}.pt"


def get_model(recipe: Recipe, device=None, progress: bool = True, use_store: bool | None = None,
              checkpoints: Path | None = None) -> Obtained:
    """The model of ``recipe``: from the store, else the cache, else trained now (see the module
    docstring), on the CPU. ``use_store``: None reads ``$LGP_RETRAIN``; ``device``: where a network
    that must be trained trains; ``checkpoints``: a folder for the networks' checkpoints instead of
    the cache's. Raises ``store.StoreError`` for a stored file that is damaged or holds another
    model (it is never loaded, and nothing is trained in its place)."""
    if use_store is None:
        use_store = not retrain_requested()
    if use_store:
        found = store.load(recipe.key)
        if found is not None:
            payload, entry = found
            model, history = from_payload(recipe, payload, device, progress)
            store.SERVED[recipe.key] = {"name": recipe.name, "sha256": entry["sha256"]}
            return Obtained(recipe, model, history, "store", entry["trained"]["seconds"],
                            entry["trained"]["machine"])
    # one process at a time trains or fits a recipe; another that asks for it meanwhile waits,
    # then loads the result from the cache
    with exclusive(cache_dir() / "locks" / f"{recipe.key}.lock"):
        return _from_cache_or_trained(recipe, device, progress, use_store, checkpoints)


def _from_cache_or_trained(recipe: Recipe, device, progress: bool, use_store: bool,
                           checkpoints: Path | None) -> Obtained:
    if not kind_of(recipe).network:                   # a GP fit: cached in the store's format
        folder = cache_dir() / "fits"
        try:
            found = store.load(recipe.key, folder)
        except store.StoreError as err:             # a cache, unlike the store: fit it again
            warnings.warn(f"the cached fit of {recipe.name} in {folder} cannot be used "
                          f"({str(err).split(';')[0]}); fitting it again")
            found = None
        if found is not None:
            payload, entry = found
            model, history = from_payload(recipe, payload, device, progress, use_store)
            return Obtained(recipe, model, history, "cache", entry["trained"]["seconds"], machine())
        ensure_writable(folder, f"the fit of {recipe.name}",
                        f"set ${CACHE_ENV_VAR} to a writable folder")
        model, history, seconds = train(recipe, None, device, progress, checkpoints, use_store)
        store.save(to_payload(recipe, model, history), _entry(recipe, history, "", seconds, "cpu"), folder)
        return Obtained(recipe, model, history, "trained", seconds, machine())
    path = checkpoint_file(recipe, checkpoints)
    finished = _finished(path, recipe)
    model, history, seconds = train(recipe, path, device, progress, checkpoints, use_store)
    return Obtained(recipe, model, history, "cache" if finished else "trained", seconds, machine())


def _finished(path: Path, recipe: Recipe) -> bool:
    if not path.exists():
        return False
    try:
        return read_checkpoint(path).get("epoch") == recipe.config["epochs"]
    except (ValueError, OSError):   # a damaged or unreadable checkpoint: train() names it
        return False


def _base(recipe: Recipe, device, progress, checkpoints=None, use_store=None) -> torch.nn.Module:
    """The model a recipe starts from or builds on."""
    return get_model(recipe.init_from, device=device, progress=progress, use_store=use_store,
                     checkpoints=checkpoints).model


def train(recipe: Recipe, checkpoint: Path | None, device=None, progress: bool = True,
          checkpoints: Path | None = None, use_store: bool | None = None):
    """Train the model of ``recipe`` with the library's training code (a network resumes
    ``checkpoint``). Returns (model, history, training seconds): a network's epoch times, else
    the fit's wall time (without loading the model it builds on)."""
    kind = kind_of(recipe)
    base = None if recipe.init_from is None else _base(recipe, device, progress, checkpoints, use_store)
    t0 = time.perf_counter()
    model, history = kind.train(recipe, base, checkpoint, device, progress)
    seconds = float(np.sum(history["epoch_time_s"])) if kind.network else time.perf_counter() - t0
    return model, history, seconds


# ----- stored form (its layout: stored_form) -----------------------------------------------------
def to_payload(recipe: Recipe, model: torch.nn.Module, history: dict) -> dict:
    """The stored form of a trained model: its weights (a GP's hyperparameters and evidence; of a
    separate or refit model only the GP, the networks are its base recipe's) and its history as
    tensors, without the epoch times."""
    return stored_form.payload(recipe, kind_of(recipe).stored(model), history)


def from_payload(recipe: Recipe, payload: dict, device=None, progress: bool = True,
                 use_store: bool | None = None) -> tuple[torch.nn.Module, dict]:
    """The model and history of a stored payload (the inverse of :func:`to_payload`)."""
    kind = kind_of(recipe)
    base = None if kind.stores_networks else _base(recipe, device, progress, use_store=use_store)
    model = kind.load(recipe, payload["state"], base)
    model.eval()
    return model, stored_form.stored_history(payload)


def validation_figures(recipe: Recipe, history: dict) -> dict:
    """The final validation numbers a manifest entry records."""
    return kind_of(recipe).figures(history)


def _entry(recipe: Recipe, history: dict, budget_name: str, seconds: float, device: str,
           trained_by: str | None = None) -> dict:
    return {"name": recipe.name, "file": f"{recipe.slug}.pt", "kind": recipe.kind, "budget": budget_name,
            "config": recipe.spec,
            "trained": {"code": trained_by or code_version(), "machine": machine(), "device": device,
                        "seconds": round(float(seconds), 1), "date": time.strftime("%Y-%m-%d")},
            "validation": validation_figures(recipe, history)}


def store_model(recipe: Recipe, model: torch.nn.Module, history: dict, budget_name: str,
                seconds: float, device: str = "cpu", folder: Path | None = None,
                trained_by: str | None = None) -> dict:
    """Write a trained model into the store with its manifest entry; returns the entry."""
    entry = _entry(recipe, history, budget_name, seconds, device, trained_by)
    return store.save(to_payload(recipe, model, history), entry, folder)


def rebuild_store(budget: Budget, names: list[str] | None = None, device=None,
                  workdir: Path | None = None, progress: bool = True) -> list[tuple[Recipe, dict, bool | None]]:
    """Retrain the book's models of ``budget`` from scratch (those whose name contains one of
    ``names``, or all) and write them into the store, replacing their files and manifest entries.

    Checkpoints go to ``workdir`` (default ``build/models-retrain``): an interrupted rebuild resumes
    the network it was training. A model built on another (a joint model's warm start, a refit's
    joint model) uses the store's copy of it, rebuilt first when both are chosen. Returns (recipe,
    new entry, whether the new file is identical to the one it replaced: None if there was none)
    per model, and adds a note saying so to the manifest."""
    chosen = [r for r in book_recipes(budget) if not names or any(n in r.name for n in names)]
    if not chosen:
        raise ValueError(f"no model of the {budget.name!r} budget matches {names}; models are: "
                         + "; ".join(r.name for r in book_recipes(budget)))
    workdir = Path(workdir) if workdir else REPO_ROOT / "build" / "models-retrain"
    device_name = str(torch.device("cpu" if device is None else device))
    done = []
    for recipe in chosen:
        old = store.find(recipe.key)
        model, history, seconds = train(recipe, checkpoint_file(recipe, workdir), device, progress,
                                        checkpoints=workdir, use_store=True)
        entry = store_model(recipe, model, history, budget.name, seconds, device=device_name)
        same = None if old is None else old["sha256"] == entry["sha256"]
        done.append((recipe, entry, same))
        checkpoint_file(recipe, workdir).unlink(missing_ok=True)
        if progress:
            verdict = {None: "new", True: "identical to the stored file", False: "differs from the stored file"}
            print(f"{recipe.name}: {seconds / 60:.1f} min, {verdict[same]}", flush=True)
    compared = [same for _, _, same in done if same is not None]
    replaced = (f"{sum(compared)} of the {len(compared)} that replaced a stored file identical to it "
                "bit for bit") if compared else "all new"
    with store.manifest_lock():
        manifest = store.read_manifest()
        manifest["notes"].append(
            f"{time.strftime('%Y-%m-%d')}: {len(done)} model(s) trained from scratch by `python -m "
            f"lgp_minimal models --budget {budget.name}` ({code_version()}) on {machine()}, device "
            f"{device_name}: {replaced} ({', '.join(r.name for r, _, _ in done)})")
        store.write_manifest(manifest)
    return done


def unserved(obtained: list[Obtained], budget: Budget) -> list[str]:
    """What is wrong with where a chapter's models came from (empty: nothing): a model that is not
    among ``recipes.book_recipes`` (so the store cannot hold it), or, at the stored budget, a model
    that was not loaded from the store although ``$LGP_RETRAIN`` did not ask for training."""
    book = set(book_recipes(budget))
    out = [f"{o.recipe.name} is not among recipes.book_recipes({budget.name!r}); add it there so "
           "that the store can hold it" for o in obtained if o.recipe not in book]
    if budget.name == STORED_BUDGET and not retrain_requested():
        out += [f"{o.recipe.name} was {'trained' if o.source == 'trained' else 'taken from the cache'}"
                f", not loaded from the store; store it with `python -m lgp_minimal models --only "
                f"'{o.recipe.name}'`" for o in obtained if o.source != "store"]
    return out


def models_table(obtained: list[Obtained]) -> str:
    """A Markdown table of the models a chapter used: where each came from, its training time and
    the machine (its processor and cores; how many torch threads the training had is in the
    store's manifest, not on the page)."""
    where = {"store": "loaded from the book's store", "cache": "loaded from your cache",
             "trained": "trained in this run"}
    lines = ["| model | source | training time | trained on |", "|---|---|---|---|"]
    lines += [f"| {o.recipe.name} | {where[o.source]} | {o.seconds / 60:.1f} min | {without_threads(o.trained_on)} |"
              for o in obtained]
    return "\n".join(lines)
