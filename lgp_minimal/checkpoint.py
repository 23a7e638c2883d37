"""Checkpoints of long training runs: written atomically, so an interrupted write never leaves a
half file that a resumed run would trust, and read onto the CPU, so a run trained on a GPU
resumes or loads on a machine without one."""
from __future__ import annotations

import copy
import os
from pathlib import Path

import torch
from torch import nn


def save_checkpoint(state: dict, path: str | Path) -> None:
    """torch.save to a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path, expected: dict) -> dict:
    """Load a checkpoint and refuse it if its settings differ from ``expected`` (e.g. the seed)."""
    saved = torch.load(Path(path), weights_only=False, map_location="cpu")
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
