"""Checkpoints of long training runs: written atomically, so an interrupted write never leaves a
half file that a resumed run would trust, and read onto the CPU, so a run trained on a GPU
resumes or loads on a machine without one. A checkpoint records the settings it was written with
(configuration, a fingerprint of the data and of the warm start) and is refused for others."""
from __future__ import annotations

import copy
import hashlib
import io
import pickle
import zipfile
from pathlib import Path

import torch
from torch import nn

from .files import atomic_write


def save_checkpoint(state: dict, path: str | Path) -> None:
    """torch.save ``state`` to ``path`` atomically (``files.atomic_write``)."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    atomic_write(path, buffer.getvalue())


def read_torch_file(path: str | Path, weights_only: bool = False) -> dict:
    """torch.load onto the CPU; a damaged or truncated file raises a ValueError naming it."""
    path = Path(path)
    try:
        return torch.load(path, weights_only=weights_only, map_location="cpu")
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, AttributeError,
            ValueError) as err:
        raise ValueError(f"{path} is damaged or not a torch file ({type(err).__name__}: "
                         f"{str(err).splitlines()[0][:120]}); delete it and run again to "
                         "retrain") from err


def load_checkpoint(path: str | Path, expected: dict) -> dict:
    """Load a checkpoint and refuse it if its settings differ from ``expected`` (e.g. the seed)."""
    saved = read_torch_file(path)
    if not isinstance(saved, dict):
        raise ValueError(f"{path} is not a training checkpoint; delete it to retrain")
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
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()[:16]


def state_fingerprint(module: nn.Module) -> str:
    """A fingerprint of every parameter and buffer of ``module`` (e.g. a warm start's weights)."""
    state = module.state_dict()
    h = hashlib.sha256()
    for k in sorted(state):
        h.update(k.encode())
        h.update(tensor_fingerprint(state[k]).encode())
    return h.hexdigest()[:16]
