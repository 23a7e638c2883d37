"""Propagating states through a learned dynamics model over a horizon (Section 4.6).

- Mean propagation (4.6.1): feed the predicted mean back as the next input.
- Moment matching (4.6.2): carry a Gaussian belief, each step's moments in closed form
  (``moment_matching.moment_matching``, one step of a GP with a Gaussian input).
- Monte-Carlo particles (Chapter 6's alternative): each particle samples its own next state.

Any model with ``predict_mean(states (B, S), actions (B, A)) -> (B, S)`` works (``GPDynamics``
and, in latent space, the latent models).

What a planner ranks action sequences by (Section 4.7.2's performance function) follows from the
propagation: ``planned_return`` (the return of the mean trajectory) and ``expected_planned_return``
(the expected return under a moment-matched belief), and as the planner's choice of scheme,
``MeanPropagation`` and ``MomentMatching`` (``control.mpc_episode(propagation=...)``).

Thesis: Section 4.6.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .linalg import all_finite
from .moment_matching import moment_matching
from .planning import sigma_point_expectation

__all__ = ["mean_propagation", "moment_matching", "moment_matching_propagation",
           "monte_carlo_propagation", "planned_return", "expected_planned_return", "MeanPropagation",
           "MomentMatching"]


def mean_propagation(model, s0, actions, dtype: torch.dtype | None = None) -> torch.Tensor:
    """Mean propagation, Section 4.6.1: s_{t+1} = E[f(s_t, a_t)], batched over B.

    Args:
        model: has ``predict_mean(states, actions, dtype=...)``.
        s0: (B, S) initial states. actions: (B, H, A) action sequences.
    Returns:
        (B, H, S): the predicted states s_1 .. s_H (s0 not included).
    """
    s = torch.as_tensor(s0, dtype=torch.float64)
    actions = torch.as_tensor(actions, dtype=torch.float64)
    if s.dim() != 2 or actions.dim() != 3 or actions.shape[0] != s.shape[0]:
        raise ValueError(f"s0 must be (B, S) and actions (B, H, A) with the same B; got "
                         f"{tuple(s.shape)} and {tuple(actions.shape)}")
    B, H, A = actions.shape
    out = []
    for t in range(H):
        s = model.predict_mean(s, actions[:, t], dtype=dtype)               # (B, S)
        out.append(s)
    return torch.stack(out, 1)                                              # (B, H, S)


def moment_matching_propagation(model, mean0, cov0, actions, noise: bool = True):
    """Carry a Gaussian state belief through H steps of GP dynamics (Section 4.6.2): ``model`` is
    a ``GPDynamics``, or a ``LatentGPDynamics`` in latent space (anything with ``require_gp()``).

    The input of each step is the joint Gaussian of [s_t, a_t] with a known action (zero action
    covariance); the identity mean adds the state and its cross-covariances.

    Args: mean0 (B, S), cov0 (B, S, S), actions (B, H, A).
    Returns: means (B, H, S) and covariances (B, H, S, S) of s_1 .. s_H.
    """
    gp = model.require_gp()
    m = torch.as_tensor(mean0, dtype=gp.train_x.dtype)
    Sigma = torch.as_tensor(cov0, dtype=gp.train_x.dtype)
    actions = torch.as_tensor(actions, dtype=gp.train_x.dtype)
    B, H, A = actions.shape
    S = m.shape[1]
    means, covs = [], []
    for t in range(H):
        x_mean = torch.cat([m, actions[:, t]], -1)                             # (B, S + A)
        x_cov = m.new_zeros(B, S + A, S + A)
        x_cov[:, :S, :S] = Sigma
        try:
            m, Sigma, _ = moment_matching(gp, x_mean, x_cov, noise=noise)
        except ValueError as err:
            if t == 0:
                raise
            raise ValueError(f"moment matching at step {t} of {H}: {err}. The belief came from "
                             f"step {t - 1}'s moments, which rounding made indefinite: use a "
                             f"float64 GP (this one is {gp.train_x.dtype}) or noise=True") from err
        means.append(m)
        covs.append(Sigma)
    return torch.stack(means, 1), torch.stack(covs, 1)


def monte_carlo_propagation(model, mean0, cov0, actions, n_samples: int, seed: int,
                            noise: bool = True):
    """Particles through H steps of GP dynamics (``model`` as in ``moment_matching_propagation``):
    each particle draws its next state from the GP's predictive at its own state (Chapter 6's
    alternative to moment matching).

    Returns:

    | Symbol    | Shape          | Description                                  |
    |-----------|----------------|----------------------------------------------|
    | means     | (B, H, S)      | the particles' sample means of s_1 .. s_H    |
    | covs      | (B, H, S, S)   | their sample covariances                     |
    | particles | (B, n, H, S)   | the n = ``n_samples`` particles themselves   |
    """
    gp = model.require_gp()
    g = torch.Generator().manual_seed(seed)
    m = torch.as_tensor(mean0, dtype=torch.float64)
    Sigma = torch.as_tensor(cov0, dtype=torch.float64)
    actions = torch.as_tensor(actions, dtype=torch.float64)
    B, H, A = actions.shape
    S = m.shape[1]
    L = torch.linalg.cholesky(Sigma + 1e-12 * torch.eye(S, dtype=Sigma.dtype))
    s = m[:, None] + (L[:, None] @ torch.randn(B, n_samples, S, 1, generator=g, dtype=Sigma.dtype)).squeeze(-1)
    particles = []
    with torch.no_grad():
        for t in range(H):
            a = actions[:, t, None].expand(B, n_samples, A).reshape(-1, A)
            mu, var = gp.predict(torch.cat([s.reshape(-1, S), a], -1), noise=noise)
            s = (mu + var.sqrt() * torch.randn(mu.shape, generator=g, dtype=mu.dtype)).reshape(B, n_samples, S)
            particles.append(s)
    particles = torch.stack(particles, 2)                                      # (B, n, H, S)
    centred = particles - particles.mean(1, keepdim=True)
    covs = torch.einsum("bphi,bphj->bhij", centred, centred) / (n_samples - 1)
    return particles.mean(1), covs, particles


def planned_return(model, reward, s0: torch.Tensor, actions: torch.Tensor,
                   dtype: torch.dtype | None = None) -> torch.Tensor:
    """Predicted return of action sequences (J, H, A) from the belief s0 (S,) under mean
    propagation: sum_t r(s_t, a_t) with s_0 = s0 and s_1.. predicted (rewards of the state before
    each step, as the environments compute them). ``dtype``: of the GP's mean computation
    (float32 is faster and changes predictions by about 1e-5)."""
    J, H, _ = actions.shape
    start = s0.reshape(1, -1).expand(J, -1).to(torch.float64)
    with torch.no_grad():
        future = mean_propagation(model, start, actions, dtype=dtype)      # (J, H, S)
        if not all_finite(future):
            raise ValueError(f"the dynamics model {type(model).__name__} predicted NaN or inf "
                             "states; planning cannot rank action sequences with it")
        states = torch.cat([start[:, None], future[:, :-1]], 1)             # s_0 .. s_{H-1}
        rewards = torch.as_tensor(reward(states, actions), dtype=torch.float64)  # (J, H)
        if not all_finite(rewards):
            raise ValueError(f"the reward {type(reward).__name__} returned NaN or inf for finite "
                             "predicted states; planning cannot rank action sequences with it")
        return rewards.sum(-1)


def expected_planned_return(model, reward, s0: torch.Tensor, cov0: torch.Tensor,
                            actions: torch.Tensor) -> torch.Tensor:
    """Expected return of action sequences (J, H, A) under moment matching (Section 4.6.2):
    the Gaussian belief N(s0 (S,), cov0 (S, S)) is carried through the GP dynamics exactly in its
    first two moments, and each step's reward is averaged over the belief with sigma points
    (``planning.sigma_point_expectation``), so any reward (true or learned) can be used."""
    J, H, _ = actions.shape
    mean0 = s0.reshape(1, -1).expand(J, -1).to(torch.float64)
    P0 = torch.as_tensor(cov0, dtype=torch.float64).expand(J, -1, -1)
    with torch.no_grad():
        means, covs = moment_matching_propagation(model, mean0, P0, actions)
        means = torch.cat([mean0[:, None], means[:, :-1]], 1)                # beliefs at 0 .. H-1
        covs = torch.cat([P0[:, None], covs[:, :-1]], 1)
        per_point = lambda s: reward(s, actions.expand(s.shape[0], *actions.shape))
        return sigma_point_expectation(per_point, means, covs).sum(-1)


@dataclass(frozen=True)
class MeanPropagation:
    """Plan with the return of the mean trajectory (Section 4.6.1, the thesis's planner).
    ``dtype``: of the GP's mean computation (None: the model's float64; float32 is faster and
    changes predictions by about 1e-5)."""

    dtype: torch.dtype | None = None

    def returns(self, model, reward, belief: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return planned_return(model, reward, belief, actions, dtype=self.dtype)


@dataclass(frozen=True)
class MomentMatching:
    """Plan with the expected return under a Gaussian belief N(belief, ``belief_cov`` I) carried
    by moment matching (Section 4.6.2; GP models only, see ``expected_planned_return``)."""

    belief_cov: float = 1e-4

    def __post_init__(self):
        if not (np.isfinite(self.belief_cov) and self.belief_cov >= 0):
            raise ValueError(f"belief_cov must be a number >= 0 (the belief's variance), got "
                             f"{self.belief_cov!r}")

    def returns(self, model, reward, belief: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        cov = self.belief_cov * torch.eye(belief.shape[0], dtype=torch.float64)
        return expected_planned_return(model, reward, belief, cov, actions)
