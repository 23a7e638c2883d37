"""Dynamics-unaware representation learning (Section 5.5): the AE / VAE / beta-VAE variants of
Tables 5.1 and 5.2, their data, training with cached checkpoints, and their evaluation.

The chapter *Representation learning* trains every variant for every seed of the budget; the
separate (two-stage) latent GP model of Section 5.7.1 reuses the AE (Pendulum) and the VAE
(CartPole) trained here, found by the same checkpoint name.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .autoencoders import Autoencoder, encode, reconstruct, train_autoencoder
from .budget import Budget
from .data import Rollouts, cache_dir, collect_rollouts
from .metrics import reconstruction_error, svr_regression_error

MODEL_VERSION = 1               # bump when training changes, to invalidate cached checkpoints
LATENT_DIMS = {"lgp/Pendulum-v0": 3, "lgp/CartPole-v0": 5}     # Section 5.5
# name -> (variational, beta), in the order of Tables 5.1 and 5.2
VARIANTS = {"VAE": (True, 1.0), "beta-VAE, beta=10": (True, 10.0), "beta-VAE, beta=100": (True, 100.0),
            "beta-VAE, beta=0.1": (True, 0.1), "beta-VAE, beta=0": (True, 0.0), "AE": (False, 0.0)}
# Thesis Tables 5.1 / 5.2: (reconstruction error, regression error), mean +- std
THESIS_TABLES = {
    "lgp/Pendulum-v0": {"VAE": ((22.43, 0.06), (0.54, 0.13)), "beta-VAE, beta=10": ((26.59, 0.32), (0.62, 0.10)),
                        "beta-VAE, beta=100": ((79.01, 0.01), (1.17, 0.10)),
                        "beta-VAE, beta=0.1": ((22.57, 0.28), (0.35, 0.02)),
                        "beta-VAE, beta=0": ((22.52, 0.30), (0.39, 0.04)), "AE": ((22.00, 0.1), (0.29, 0.05))},
    "lgp/CartPole-v0": {"VAE": ((6.12, None), (0.52, None)), "beta-VAE, beta=10": ((10.79, None), (0.63, None)),
                        "beta-VAE, beta=100": ((60.5, None), (0.75, None)),
                        "beta-VAE, beta=0.1": ((5.30, None), (0.53, None)),
                        "beta-VAE, beta=0": ((4.56, None), (0.54, None)), "AE": ((4.21, None), (0.53, None))},
}


@dataclass(frozen=True)
class RepresentationData:
    """Train / validation / test rollouts of Section 5.5 and their flattened observations."""

    train: Rollouts
    val: Rollouts
    test: Rollouts

    @staticmethod
    def _flat(r: Rollouts) -> torch.Tensor:
        return torch.from_numpy(r.observations.reshape(-1, 6, *r.frames.shape[2:4]))

    def observations(self, split: str) -> torch.Tensor:
        """All observations of a split, (n (T + 1), 6, 64, 64) float32 (built once, kept)."""
        cache = self.__dict__.setdefault("_obs", {})
        if split not in cache:
            cache[split] = self._flat(getattr(self, split))
        return cache[split]

    def states(self, split: str) -> np.ndarray:
        """The true states of the same observations, (n (T + 1), S)."""
        s = getattr(self, split).states
        return s.reshape(-1, s.shape[-1])


def representation_data(env_id: str, budget: Budget, seed: int = 0, progress: bool = True) -> RepresentationData:
    """Random-action rollouts (Section 5.2) split by rollout into train / val / test (Section 5.5)."""
    n = (budget.train_rollouts, budget.val_rollouts, budget.test_rollouts)
    rollouts = collect_rollouts(env_id, sum(n), budget.rollout_length, seed=seed, progress=progress)
    return RepresentationData(*rollouts.split(*n))


def checkpoint_path(env_id: str, variant: str, budget: Budget, seed: int) -> Path:
    """Where a variant's training run is cached (deleting it retrains)."""
    tag = (f"{env_id.split('/')[-1]}-{variant.replace(', ', '-').replace('=', '')}-w{budget.ae_width}"
           f"-n{budget.train_rollouts}x{budget.rollout_length}-b{budget.ae_batch_size}"
           f"-e{budget.ae_epochs}-seed{seed}-v{MODEL_VERSION}")
    return cache_dir() / "models" / f"{tag}.pt"


def train_variant(env_id: str, variant: str, data: RepresentationData, budget: Budget, seed: int,
                  snapshot_epochs=(), cache: bool = True, device=None, progress: bool = True):
    """Train one row of Table 5.1 / 5.2 (Adam 1e-3, model selection on validation loss).

    Returns ``(model, history)`` (the model on the CPU; ``device``: where it trains, see
    ``train_autoencoder``); with ``cache`` the run is checkpointed under :func:`checkpoint_path`,
    resumed if interrupted and reused once complete.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {list(VARIANTS)}")
    if env_id not in LATENT_DIMS:
        raise ValueError(f"unknown env_id {env_id!r}; choose one of {list(LATENT_DIMS)}")
    variational, beta = VARIANTS[variant]
    torch.manual_seed(seed)
    model = Autoencoder(LATENT_DIMS[env_id], variational=variational, beta=beta, width=budget.ae_width)
    history = train_autoencoder(
        model, data.observations("train"), data.observations("val"), epochs=budget.ae_epochs,
        batch_size=budget.ae_batch_size, lr=1e-3, seed=seed, snapshot_epochs=snapshot_epochs,
        checkpoint=checkpoint_path(env_id, variant, budget, seed) if cache else None, device=device,
        progress=progress)
    return model, history


def evaluate_variant(model: Autoencoder, data: RepresentationData) -> dict:
    """Section 5.3 on the test split: reconstruction error, SVR regression error (overall and per
    state dimension; the regressor is fitted on the train split's latents)."""
    test_obs = data.observations("test")
    z_train, z_test = encode(model, data.observations("train")), encode(model, test_obs)
    s_train, s_test = data.states("train"), data.states("test")
    return {"reconstruction": reconstruction_error(reconstruct(model, test_obs), test_obs.numpy()),
            "regression": svr_regression_error(z_train, s_train, z_test, s_test),
            "regression_per_dim": svr_regression_error(z_train, s_train, z_test, s_test,
                                                       per_dimension=True)}
