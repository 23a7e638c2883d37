"""The store of trained models that ships with the book: plain files in ``models/`` with a
manifest, so that a chapter loads in seconds what takes minutes or hours to train.

Every stored file is found by the key of the configuration that trained it (``artefact_key``: a
sha256 of every setting that changes the weights, as JSON), so a stored model is never served for
other settings. Its manifest entry holds that configuration, the code that trained it, the
training time and machine, its final validation figures and the sha256 of the file. A file whose
hash or recorded key does not match is refused with a ``StoreError`` naming it and what to run;
nothing is loaded silently.

Files are ``torch.save`` archives of tensors, numbers and strings only (loaded with
``weights_only=True``, so a stored file cannot run code), written deterministically: retraining
on the same CPU with the same library reproduces them bit for bit.

``$LGP_STORE`` points elsewhere (tests use a temporary store); the default is ``models/`` beside
the package.
"""
from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import torch

from .checkpoint import read_torch_file
from .files import atomic_write, env_path, exclusive, file_sha256
from .paths import REPO_ROOT, STORE_ENV_VAR

FORMAT = 1                         # of the stored files; bump when their layout changes
MANIFEST = "manifest.json"
RESTORE_HINT = ("restore it with `git checkout -- models/`, rebuild the store with `make models`, "
                "or train the model yourself with LGP_RETRAIN=1")


# every stored model this process was served, by store key: its name and the sha256 of its file (an
# experiment's record keeps them, so that a record made with models the store no longer holds is named)
SERVED: dict[str, dict] = {}


def served_models() -> dict[str, dict]:
    """{store key: {"name", "sha256"}} of the stored models this process loaded so far
    (``trained_models.get_model`` notes each one it serves from the store)."""
    return {k: dict(v) for k, v in sorted(SERVED.items())}


class StoreError(ValueError):
    """A stored model that must not be loaded: damaged, edited, or stored for other settings."""


def store_dir() -> Path:
    """``$LGP_STORE`` or ``models/`` beside the package (the repository's store)."""
    return env_path(STORE_ENV_VAR) or REPO_ROOT / "models"


def canonical_json(config) -> str:
    """The configuration as JSON with sorted keys and no spaces: one text per configuration."""
    return json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)


def artefact_key(config) -> str:
    """16 hex digits of sha256(canonical JSON): any change of any setting changes the key."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()[:16]


def read_manifest(folder: Path | None = None) -> dict:
    """The manifest ``{"notes": [...], "models": {key: entry}}`` (empty if there is none)."""
    path = (folder or store_dir()) / MANIFEST
    if not path.exists():
        return {"notes": [], "models": {}}
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise StoreError(f"the store's manifest {path} is not valid JSON ({err}); {RESTORE_HINT}")
    if not isinstance(manifest.get("models"), dict):
        raise StoreError(f"the store's manifest {path} has no 'models' table; {RESTORE_HINT}")
    return manifest


def write_manifest(manifest: dict, folder: Path | None = None) -> Path:
    folder = folder or store_dir()
    folder.mkdir(parents=True, exist_ok=True)
    models = dict(sorted(manifest["models"].items(), key=lambda kv: kv[1]["name"]))
    text = json.dumps({**manifest, "models": models}, indent=1, sort_keys=False) + "\n"
    return atomic_write(folder / MANIFEST, text.encode())


def find(key: str, folder: Path | None = None) -> dict | None:
    """The manifest entry stored under ``key``, or None."""
    return read_manifest(folder)["models"].get(key)


def save(payload: dict, entry: dict, folder: Path | None = None) -> dict:
    """Write ``payload`` (tensors, numbers, strings; with its ``key``) as ``<file>`` and its
    manifest ``entry`` (which names the ``file``); the entry gets the file's sha256 and size."""
    folder = folder or store_dir()
    key = payload["key"]
    buffer = io.BytesIO()
    torch.save({**payload, "format": FORMAT}, buffer)
    path = atomic_write(folder / entry["file"], buffer.getvalue())
    entry = {**entry, "key": key, "sha256": file_sha256(path), "bytes": path.stat().st_size}
    with manifest_lock(folder):
        manifest = read_manifest(folder)
        manifest["models"] = {k: v for k, v in manifest["models"].items()
                              if k != key and v["file"] != entry["file"]}
        manifest["models"][key] = entry
        write_manifest(manifest, folder)
    return entry


def manifest_lock(folder: Path | None = None):
    """Hold for a read-change-write of the manifest, so that two ``models`` runs training at once
    (one model each) cannot drop each other's entries."""
    return exclusive((folder or store_dir()) / ".manifest.lock")


def load(key: str, folder: Path | None = None) -> tuple[dict, dict] | None:
    """(payload, manifest entry) of the model stored under ``key``; None if none is.

    Raises StoreError if the file is missing, its sha256 differs from the manifest's, it cannot be
    read, or it records another key."""
    folder = folder or store_dir()
    entry = find(key, folder)
    if entry is None:
        return None
    path = folder / entry["file"]
    if not path.is_file():
        what = "a folder, not a file" if path.is_dir() else "missing"
        raise StoreError(f"stored model {path} ({entry['name']}) is listed in the manifest but "
                         f"{what}; {RESTORE_HINT}")
    digest = file_sha256(path)
    if digest != entry["sha256"]:
        raise StoreError(f"stored model {path} ({entry['name']}) is damaged or was changed: its "
                         f"sha256 is {digest[:16]}..., the manifest says {entry['sha256'][:16]}...; "
                         f"{RESTORE_HINT}")
    try:
        payload = read_torch_file(path, weights_only=True)
    except ValueError as err:
        raise StoreError(f"stored model {path} cannot be read ({err}); {RESTORE_HINT}") from err
    if payload.get("key") != key or payload.get("format") != FORMAT:
        raise StoreError(f"stored model {path} holds another model (key {payload.get('key')!r}, "
                         f"format {payload.get('format')!r}) than its manifest entry ({key!r}, "
                         f"format {FORMAT}); {RESTORE_HINT}")
    return payload, entry


def verify(folder: Path | None = None) -> list[str]:
    """Problems of the store: every manifest entry's file present, with its sha256 and key.
    Returns one line per problem (empty: the store is sound)."""
    folder = Path(folder or store_dir())
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        return [f"the store {folder} {what} (${STORE_ENV_VAR} or models/ beside the package); {RESTORE_HINT}"]
    if not (folder / MANIFEST).is_file():
        return [f"the store {folder} has no {MANIFEST}; {RESTORE_HINT}"]
    problems = []
    for key in read_manifest(folder)["models"]:
        try:
            load(key, folder)
        except StoreError as err:
            problems.append(str(err))
    return problems
