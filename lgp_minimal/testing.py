"""Shared test helpers: the library's own tests use them, and so can a student who extends it
(a new kernel, another way to propagate a belief) and wants the same checks.

- ``random_gp``: a GP on random data with random, well-conditioned hyperparameters.
- ``random_belief``: a batch of Gaussian beliefs N(mean, cov) with positive definite covariances.
- ``monte_carlo_moments``: the predictive moments of a GP at a Gaussian input, estimated by
  sampling the input (the reference that moment matching, Section 4.6.2, must agree with).
- ``assert_moments_match``: the contract test of a moment-matching function against that reference.
- ``pendulum_gp_dynamics``: a small GP dynamics model fitted on random Pendulum rollouts (Section 5.6).

Everything is seeded: the same arguments give the same objects.
"""
from __future__ import annotations

from typing import Callable

import torch

from .data import Rollouts, collect_rollouts
from .dynamics import GPDynamics, transitions
from .gp import GP

DT = torch.float64


def random_gp(seed: int, N: int = 40, D: int = 3, E: int = 2, mean=None, noise: float = 0.01) -> GP:
    """E GPs on N inputs (N, D) from N(0, I), targets sin(X w_e) (plus x_e with ``mean``, e.g.
    ``IdentityMean(E)``), lengthscales in [0.6, 1.6), outputscales in [0.3, 1.3), float64."""
    g = torch.Generator().manual_seed(seed)
    X = torch.randn(N, D, generator=g, dtype=DT)
    Y = torch.stack([torch.sin(X @ torch.randn(D, generator=g, dtype=DT)) for _ in range(E)], -1)
    if mean is not None:
        Y = Y + X[:, :E]
    return GP(X, Y, lengthscale=torch.rand(E, D, generator=g, dtype=DT) + 0.6,
              outputscale=torch.rand(E, generator=g, dtype=DT) + 0.3, noise=noise, mean=mean)


def random_belief(seed: int, B: int, D: int, scale: float = 0.4) -> tuple[torch.Tensor, torch.Tensor]:
    """Means (B, D) and positive definite covariances (B, D, D) of spread about ``scale``."""
    g = torch.Generator().manual_seed(seed)
    m = 0.5 * torch.randn(B, D, generator=g, dtype=DT)
    A = scale * torch.randn(B, D, D, generator=g, dtype=DT)
    return m, A @ A.mT + 0.02 * torch.eye(D, dtype=DT)


def monte_carlo_moments(gp: GP, mean: torch.Tensor, cov: torch.Tensor, n: int = 200_000,
                        seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Moments of f(x), x ~ N(mean (D,), cov (D, D)), from n samples of x.

    By the law of total (co)variance (the E GPs are independent given x): E[f] = E[mu(x)],
    cov[f] = cov[mu(x)] + diag E[var(x)], cov[x, f] = cov[x, mu(x)].
    Returns mean (E,), covariance (E, E), input-output covariance (D, E) and the standard error
    of the mean estimate (E,).
    """
    g = torch.Generator().manual_seed(seed)
    x = mean + (torch.linalg.cholesky(cov) @ torch.randn(mean.shape[0], n, generator=g, dtype=DT)).T
    with torch.no_grad():
        mu, var = gp.predict(x)
    centred_x, centred_mu = x - x.mean(0), mu - mu.mean(0)
    return (mu.mean(0), torch.cov(mu.T).reshape(mu.shape[1], -1) + torch.diag(var.mean(0)),
            centred_x.T @ centred_mu / (n - 1), mu.std(0) / n ** 0.5)


def assert_moments_match(moments: Callable, gp: GP, mean: torch.Tensor, cov: torch.Tensor,
                         n: int = 200_000, atol: float = 0.01, rtol: float = 0.02) -> None:
    """Check ``moments(gp, mean (B, D), cov (B, D, D)) -> (M (B, E), S (B, E, E), C (B, D, E))``
    (e.g. ``moment_matching.moment_matching``, or your own) against ``monte_carlo_moments`` of each
    belief: the mean within 5 standard errors, the covariances within ``atol`` + ``rtol``."""
    M, S, C = moments(gp, mean, cov)
    B, D = mean.shape
    E = gp.n_outputs
    if M.shape != (B, E) or S.shape != (B, E, E) or C.shape != (B, D, E):
        raise AssertionError(f"moments must return shapes {(B, E)}, {(B, E, E)}, {(B, D, E)}; got "
                             f"{tuple(M.shape)}, {tuple(S.shape)}, {tuple(C.shape)}")
    for b in range(B):
        Mmc, Smc, Cmc, se = monte_carlo_moments(gp, mean[b], cov[b], n=n, seed=b)
        off = (M[b] - Mmc).abs()
        if not bool((off < 5 * se + 1e-4).all()):
            raise AssertionError(f"belief {b}: mean {M[b].tolist()} vs Monte-Carlo {Mmc.tolist()} "
                                 f"(standard error {se.tolist()})")
        torch.testing.assert_close(S[b], Smc, atol=atol, rtol=rtol, msg=lambda m: f"belief {b}, covariance: {m}")
        torch.testing.assert_close(C[b], Cmc, atol=atol, rtol=rtol,
                                   msg=lambda m: f"belief {b}, input-output covariance: {m}")


def pendulum_gp_dynamics(n_rollouts: int = 6, length: int = 25, iterations: int = 30,
                         seed: int = 0) -> tuple[GPDynamics, Rollouts]:
    """A GP dynamics model (Section 5.6's priors and penalty) fitted with ``iterations`` Adam steps
    on ``n_rollouts`` random Pendulum rollouts of ``length`` steps (not cached), and the rollouts."""
    data = collect_rollouts("lgp/Pendulum-v0", n_rollouts, length, seed=seed, cache=False, progress=False)
    model = GPDynamics(3, 1)
    model.fit(*transitions(data.states, data.actions), iterations=iterations, progress=False)
    return model, data
