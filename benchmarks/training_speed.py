"""Benchmark: how long the book's network training takes per epoch, and so per budget, on a device.

For a budget (``cpu`` or ``full``) and a device (``--device``, default ``$LGP_DEVICE`` or cpu) it
times one epoch of the two training loops the chapters run most:

- an autoencoder of Section 5.5 (the Pendulum AE at the budget's width, batch size and
  ``train_rollouts x (rollout_length + 1)`` observations), ``train_autoencoder``;
- a joint model of Section 5.7.2 (MLL objective with the prediction term, at the budget's width,
  batch size, evidence and ``joint_sequences x joint_transitions`` transitions), ``train_joint``,
  warm-started from that autoencoder as in the book (a joint model from a random start has
  near-constant latents, and its epochs are slower).

Each loop runs ``--epochs`` epochs (default 2) and the median of all but the first is taken (the
first pays one-time costs: memory, kernel selection). ``--fraction f`` trains on the first f of the
training data, validates on the first f of the validation data and gives the GP f of its evidence
(for the ``full`` budget on a CPU, where one epoch takes many minutes), with the budget's batch
size, and scales the epoch time by 1 / f; at least one full batch is kept. From the epoch times it
prints the training time of one model (the budget's epochs) and of the book (5.5: every variant,
both environments, every ``ae_seeds``; 5.7: the Pendulum joint models of every ``joint_seeds``, the
thesis-objective model and the CartPole model, all taken at the Pendulum's epoch time).

    python benchmarks/training_speed.py [--budget cpu] [--device cuda] [--width 32] [--epochs 2]
                                        [--fraction 0.1]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import lgp_minimal.envs  # noqa: F401
from lgp_minimal import get_budget, get_device
from lgp_minimal.autoencoders import Autoencoder, train_autoencoder
from lgp_minimal.latent_training import train_joint
from lgp_minimal.recipes import THESIS_SYSTEMS, joint_config, joint_data, representation_data
from lgp_minimal import envs
from lgp_minimal.representation import VARIANTS

PENDULUM = "lgp/Pendulum-v0"


def _epoch_time(history: dict) -> float:
    times = history["epoch_time_s"]
    return float(np.median(times[1:] if len(times) > 1 else times))


def autoencoder_epoch(budget, device, fraction: float, epochs: int):
    data = representation_data(PENDULUM, budget, seed=0, progress=False)
    train, val = data.observations("train"), data.observations("val")
    n = min(len(train), max(budget.ae_batch_size, round(fraction * len(train))))
    n_val = max(1, round(len(val) * n / len(train)))
    torch.manual_seed(0)
    model = Autoencoder(envs.system(PENDULUM).latent_dim, variational=False, width=budget.ae_width)
    h = train_autoencoder(model, train[:n], val[:n_val], epochs=epochs, batch_size=budget.ae_batch_size,
                          device=device, progress=False)
    return _epoch_time(h) * len(train) / n, model


def joint_epoch(budget, device, fraction: float, epochs: int, autoencoder) -> float:
    train, val, _ = joint_data(PENDULUM, budget, seed=0, progress=False)
    one_batch = -(-budget.joint_batch_size // budget.joint_transitions)     # sequences in a batch
    m = min(train.n_rollouts, max(one_batch, round(fraction * train.n_rollouts)))
    train, val = train.split(m)[0], val.split(max(1, round(val.n_rollouts * m / train.n_rollouts)))[0]
    small = joint_config(budget, seed=0, prediction=1.0).replace(
        epochs=epochs, evidence=max(1, round(budget.gp_evidence * m / budget.joint_sequences)))
    _, h = train_joint(PENDULUM, train, val, small, init_from=autoencoder, device=device, progress=False)
    return _epoch_time(h) * budget.joint_sequences / m


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", default="cpu")
    parser.add_argument("--device", default=None, help="default: $LGP_DEVICE or cpu")
    parser.add_argument("--width", type=int, default=None,
                        help="network width instead of the budget's ae_width (32 = the thesis's)")
    parser.add_argument("--epochs", type=int, default=2, help="epochs per loop (the first is not used)")
    parser.add_argument("--fraction", type=float, default=1.0,
                        help="share of the training data to time (the epoch time is scaled by 1 / f)")
    args = parser.parse_args()
    if not 0 < args.fraction <= 1:
        parser.error(f"--fraction must be in (0, 1], got {args.fraction}")
    budget, device = get_budget(args.budget), get_device(args.device)
    if args.width is not None:
        budget = budget.replace(ae_width=args.width)
    print(f"budget {budget.name!r} on {device} ({torch.get_num_threads()} CPU threads), timing "
          f"{args.fraction:g} of each epoch's training data")
    t0 = time.perf_counter()
    ae, autoencoder = autoencoder_epoch(budget, device, args.fraction, args.epochs)
    joint = joint_epoch(budget, device, args.fraction, args.epochs, autoencoder)
    n_ae = len(VARIANTS) * len(THESIS_SYSTEMS) * len(budget.ae_seeds)
    n_joint = len(budget.joint_seeds) + 2
    ae_h, joint_h = ae * budget.ae_epochs / 3600, joint * budget.joint_epochs / 3600
    print(f"autoencoder (width {budget.ae_width}, batch {budget.ae_batch_size}): {ae:8.2f} s per epoch, "
          f"{budget.ae_epochs} epochs = {ae_h:8.2f} h per model, {n_ae} models in 5.5 = {n_ae * ae_h:8.1f} h")
    print(f"joint model (width {budget.ae_width}, batch {budget.joint_batch_size}, evidence "
          f"{budget.gp_evidence}): {joint:8.2f} s per epoch, {budget.joint_epochs} epochs = {joint_h:8.2f} h "
          f"per model, {n_joint} models in 5.7 = {n_joint * joint_h:8.1f} h")
    print(f"(benchmark ran {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
