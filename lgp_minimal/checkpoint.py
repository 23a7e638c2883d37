"""Checkpoints of long training runs: written atomically, so an interrupted write never leaves a
half file that a resumed run would trust, and read onto the CPU, so a run trained on a GPU
resumes or loads on a machine without one. A checkpoint records the settings it was written with
(configuration, a fingerprint of the data and of the warm start) and is refused for others; it
carries the sha256 of its bytes, and a damaged one is refused with a message naming it."""
from __future__ import annotations

import copy
import hashlib
import io
import pickle
import warnings
import zipfile
from pathlib import Path

import torch
from torch import nn

from .files import atomic_write, ensure_writable


MAGIC = b"LGP-CHECKPOINT-1\n"          # then the sha256 of the rest (32 bytes), then torch.save's bytes
WRITE_FIX = "pass another checkpoint path (the book's models: set $LGP_CACHE to a writable folder)"


def checkpoint_path(checkpoint: str | Path | None) -> Path | None:
    """``checkpoint`` as a Path whose folder is writable (checked before any training, so a
    read-only folder fails now rather than after the first epoch), or None."""
    if checkpoint is None:
        return None
    path = Path(checkpoint).expanduser()
    ensure_writable(path.parent, "the training checkpoint", WRITE_FIX)
    return path


def save_checkpoint(state: dict, path: str | Path) -> None:
    """torch.save ``state`` to ``path`` atomically (``files.atomic_write``), behind a header
    holding the sha256 of the bytes, so that a damaged file is refused instead of resumed."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    body = buffer.getvalue()
    atomic_write(path, MAGIC + hashlib.sha256(body).digest() + body)


def read_torch_file(path: str | Path, weights_only: bool = False) -> dict:
    """torch.load onto the CPU; a damaged or truncated file raises a ValueError naming it."""
    return _torch_load(Path(path), Path(path), weights_only)


def _torch_load(source, path: Path, weights_only: bool):
    try:
        return torch.load(source, weights_only=weights_only, map_location="cpu")
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, AttributeError,
            ValueError) as err:
        raise ValueError(f"{path} is damaged or not a torch file ({type(err).__name__}: "
                         f"{str(err).splitlines()[0][:120]}); {RETRAIN_HINT}") from err


RETRAIN_HINT = "delete it and run again to retrain"
_UNVERIFIED: set = set()                          # checkpoints without a checksum, warned about


def read_checkpoint(path: str | Path) -> dict:
    """A checkpoint written by :func:`save_checkpoint`, its checksum verified; a damaged file
    raises ValueError naming it. A file from before checksums loads with a warning."""
    path = Path(path)
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        saved = read_torch_file(path)
        if isinstance(saved, dict) and path.resolve() not in _UNVERIFIED:   # once per file
            _UNVERIFIED.add(path.resolve())
            warnings.warn(f"checkpoint {path} has no checksum (written by an older version), so "
                          "damage to it cannot be detected; the next save of it adds one. If in "
                          "doubt, delete it and run again to retrain", RuntimeWarning)
    else:
        digest, body = data[len(MAGIC):len(MAGIC) + 32], data[len(MAGIC) + 32:]
        if hashlib.sha256(body).digest() != digest:
            raise ValueError(f"checkpoint {path} is damaged (its sha256 does not match the one "
                             f"written with it); {RETRAIN_HINT}")
        saved = _torch_load(io.BytesIO(body), path, weights_only=False)
    if not isinstance(saved, dict):
        raise ValueError(f"{path} is not a training checkpoint; {RETRAIN_HINT}")
    return saved


def load_checkpoint(path: str | Path, expected: dict) -> dict:
    """Load a checkpoint and refuse it if its settings differ from ``expected`` (e.g. the seed)."""
    saved = read_checkpoint(path)
    differing = [k for k, v in expected.items() if saved.get(k) != v]
    if differing:
        raise ValueError(f"checkpoint {path} was written with other settings ({', '.join(differing)}); "
                         "delete it or pass another checkpoint path")
    return saved


def cpu_state(module: nn.Module) -> dict:
    """A copy of ``module.state_dict()`` with every tensor on the CPU (the best epoch's weights,
    snapshots, checkpoints), whichever device the module trains on."""
    state = copy.copy(module.state_dict())
    for k, v in state.items():
        state[k] = v.detach().to("cpu", copy=True)
    return state


def tensor_fingerprint(*tensors: torch.Tensor) -> str:
    """sha256 (first 16 hex digits) of the tensors' dtypes, shapes and bytes."""
    h = hashlib.sha256()
    for t in tensors:
        t = t.detach().to("cpu").contiguous()
        h.update(f"{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()[:16]


def state_fingerprint(module: nn.Module) -> str:
    """A fingerprint of every parameter and buffer of ``module`` (e.g. a warm start's weights)."""
    state = module.state_dict()
    h = hashlib.sha256()
    for k in sorted(state):
        h.update(k.encode())
        h.update(tensor_fingerprint(state[k]).encode())
    return h.hexdigest()[:16]
