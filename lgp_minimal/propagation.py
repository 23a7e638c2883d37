"""Propagating states through a learned dynamics model over a horizon (Section 4.6).

- Mean propagation (4.6.1): feed the predicted mean back as the next input.
- Moment matching (4.6.2): carry a Gaussian belief, each step's moments in closed form
  (``moment_matching.moment_matching``, one step of a GP with a Gaussian input).
- Monte-Carlo particles (Chapter 6's alternative): each particle samples its own next state.

Any model with ``predict_mean(states (B, S), actions (B, A)) -> (B, S)`` works (``GPDynamics``
and, in latent space, the latent models).

Thesis: Section 4.6.
"""
from __future__ import annotations

import torch

from .moment_matching import moment_matching

__all__ = ["mean_propagation", "moment_matching", "moment_matching_propagation",
           "monte_carlo_propagation"]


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

