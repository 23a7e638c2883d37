"""Dynamics-unaware representation learning (Section 5.5): the AE / VAE / beta-VAE variants of
Tables 5.1 and 5.2, their data and their evaluation.

The book's models of every variant and seed are ``recipes.autoencoder_recipe``s (stored with the
book, or trained with ``autoencoders.train_autoencoder``); the separate (two-stage) latent GP model
of Section 5.7.1 reuses the AE (Pendulum) and the VAE (CartPole).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .autoencoders import Autoencoder, encode, reconstruct
from .data import Rollouts, collect_rollouts
from .metrics import frame_errors, reconstruction_error, svr_regression_error

# name -> (variational, beta), in the order of Tables 5.1 and 5.2
VARIANTS = {"VAE": (True, 1.0), "beta-VAE, beta=10": (True, 10.0), "beta-VAE, beta=100": (True, 100.0),
            "beta-VAE, beta=0.1": (True, 0.1), "beta-VAE, beta=0": (True, 0.0), "AE": (False, 0.0)}
# Beyond the thesis: the AE with the motion term (``autoencoders``, chapter 5.5)
MOTION_VARIANTS = {"AE + motion term": (False, 0.0)}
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


def collect_representation_data(env_id: str, train: int, val: int, test: int, length: int, seed: int = 0,
                                progress: bool = True) -> RepresentationData:
    """Random-action rollouts (Section 5.2) of ``length`` steps, split by rollout into ``train`` /
    ``val`` / ``test`` rollouts (Section 5.5)."""
    rollouts = collect_rollouts(env_id, train + val + test, length, seed=seed, progress=progress)
    return RepresentationData(*rollouts.split(train, val, test))


LEFT_MEAN_IMAGE = 0.8      # a model has left the mean image below this fraction of its error


def at_mean_image(reconstruction: float, baseline: float) -> bool:
    """Whether a reconstruction error sits at the mean image's (``baseline``,
    :func:`mean_image_error`): not below ``LEFT_MEAN_IMAGE`` times it. Such a model has collapsed
    onto drawing the mean training image, whatever its error beside another's."""
    return not reconstruction < LEFT_MEAN_IMAGE * baseline


def mean_image_error(data: RepresentationData) -> float:
    """The reconstruction error (Section 5.3) of drawing every test observation as the mean
    training image: what a model that has learned nothing of the scene's moving parts scores."""
    test = data.observations("test").numpy()
    mean_image = np.broadcast_to(data.observations("train").numpy().mean(0), test.shape)
    return reconstruction_error(mean_image, test)


def evaluate_variant(model: Autoencoder, data: RepresentationData) -> dict:
    """Section 5.3 on the test split: reconstruction error, SVR regression error (overall and per
    state dimension; the regressor is fitted on the train split's latents)."""
    test_obs = data.observations("test")
    z_train, z_test = encode(model, data.observations("train")), encode(model, test_obs)
    per_dim = svr_regression_error(z_train, data.states("train"), z_test, data.states("test"),
                                   per_dimension=True)
    return {"reconstruction": reconstruction_error(reconstruct(model, test_obs), test_obs.numpy()),
            "regression": float(np.sqrt(np.mean(per_dim ** 2))),     # the RMSE over all dimensions
            "regression_per_dim": per_dim}


def latent_contents(z_train, z_test, data: RepresentationData, reconstructions=None) -> dict:
    """What a latent space holds of the physical state (Section 5.3's read-out, relative), for
    latents of ``data``'s train and test observations (N, latent_dim) from any encoder (an AE of this
    chapter or a joint model's), and, given the test reconstructions, its frame errors.

    Returns ``readout`` (S,): the SVR read-out RMSE of each state dimension over that dimension's
    standard deviation (0: read off exactly, 1: no better than its mean); ``speed``: the same for
    |theta_dot| (the last state dimension), which shows whether a space that lacks the velocity
    holds at least how fast the rod moves (the blur between the frames) without its direction;
    with ``reconstructions`` (N_test, 6, H, W): ``reconstruction`` (Section 5.3) and the three
    numbers of ``metrics.frame_errors``.

    The speed is read by the mean of the 10 nearest training latents (standardised with the train
    statistics), not by the SVR: in a space that holds theta_dot, |theta_dot| has a kink where the
    rod turns, which the SVR's defaults (C = 1, gamma = "scale") smooth away (the joint model of
    Section 5.7, seed 1, at ``cpu``: relative RMSE 0.81 by SVR, 0.21 by nearest neighbours, its
    velocity 0.07 by SVR).
    """
    from sklearn.neighbors import KNeighborsRegressor   # imported here, as in ``metrics``
    from sklearn.preprocessing import StandardScaler

    s_train, s_test = data.states("train"), data.states("test")
    rmse = svr_regression_error(z_train, s_train, z_test, s_test, per_dimension=True)
    scaler = StandardScaler().fit(np.asarray(z_train, np.float64))
    speed = KNeighborsRegressor(10).fit(scaler.transform(z_train), np.abs(s_train[:, -1]))
    speed_rmse = np.sqrt(np.mean((speed.predict(scaler.transform(z_test)) - np.abs(s_test[:, -1])) ** 2))
    out = {"readout": rmse / s_test.std(0), "speed": float(speed_rmse / np.abs(s_test[:, -1]).std())}
    if reconstructions is not None:
        out.update(frame_errors(reconstructions, data.observations("test").numpy()))
        out["reconstruction"] = out["current"] + out["previous"]      # the two frames' sums together
    return out


def autoencoder_contents(model: Autoencoder, data: RepresentationData) -> dict:
    """:func:`latent_contents` of an autoencoder on ``data``: its latents of the train and test
    observations and its reconstructions of the test ones."""
    test_obs = data.observations("test")
    return latent_contents(encode(model, data.observations("train")), encode(model, test_obs), data,
                           reconstruct(model, test_obs))
