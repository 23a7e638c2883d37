"""Section 5.9 (Figs. 5.28, 5.29): transfer to changed physics, every episode of chapter 5.9.

For a pole of mass 0.2 and for an inverted torque, the physical-state GP of Section 5.6 and the
joint latent model of Section 5.7 (first two joint seeds) each run one swing-up with the model as
trained on the standard Pendulum ("unchanged") and one with its GP's evidence replaced by the
changed Pendulum's random transitions ("updated"); per episode the record keeps its return, its
plan error, its trajectory and every 10th plan (``lgp_minimal.transfer.transfer_study``).

It writes ``experiments/results/transfer.json``, which chapter 5.9 renders at the same budget (it
runs one episode live). Each episode's row is kept in the cache as it is finished, so an
interrupted run computes only what it lacks; delete ``~/.cache/lgp/experiments/transfer/`` after
changing the code.

    LGP_BUDGET=cpu python experiments/transfer.py [--results-dir DIR]
"""
from __future__ import annotations

import torch

from lgp_minimal import get_device
from lgp_minimal.data import cache_dir
from lgp_minimal.results import run_experiment
from lgp_minimal.transfer import transfer_study


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    report = lambda row: print(row["quantity"], f"{row['value']:.2f}", row["note"], flush=True)
    return transfer_study(budget, device=get_device(), cache=cache_dir() / "experiments" / "transfer",
                          report=report)


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
