"""Moment matching against Monte-Carlo, quadrature, the deterministic limit and finite differences."""
import numpy as np
import pytest
import torch

from lgp_minimal import GP, IdentityMean
from lgp_minimal.propagation import (mean_propagation, moment_matching, moment_matching_propagation,
                                     monte_carlo_propagation)
from lgp_minimal.testing import assert_moments_match, pendulum_gp_dynamics, random_belief, random_gp

DT = torch.float64


@pytest.mark.parametrize("D, E, mean", [(1, 1, None), (3, 2, None), (5, 3, None), (4, 3, "identity")])
def test_agrees_with_monte_carlo(D, E, mean):
    gp = random_gp(D * 10 + E, D=D, E=E, mean=IdentityMean(E) if mean else None)
    m, cov = random_belief(D, 2, D)
    assert_moments_match(moment_matching, gp, m, cov)


def test_the_moment_contract_catches_a_wrong_covariance():
    gp = random_gp(7, D=2, E=2)
    m, cov = random_belief(7, 1, 2)

    def no_input_uncertainty(gp, mean, cov):               # forgets the spread of the input
        M, S, C = moment_matching(gp, mean, torch.zeros_like(cov))
        return M, S, C
    with pytest.raises(AssertionError, match="belief 0"):
        assert_moments_match(no_input_uncertainty, gp, m, cov, n=50_000)


def test_one_dimensional_quadrature():
    gp = random_gp(1, N=15, D=1, E=1)
    m, s2 = torch.tensor([[0.3]], dtype=DT), torch.tensor([[[0.5]]], dtype=DT)
    nodes, weights = np.polynomial.hermite_e.hermegauss(120)                # weight exp(-x^2 / 2)
    x = torch.as_tensor(0.3 + np.sqrt(0.5) * nodes, dtype=DT)[:, None]
    w = torch.as_tensor(weights / np.sqrt(2 * np.pi), dtype=DT)
    with torch.no_grad():
        mu, var = gp.predict(x)
    mean = (w * mu[:, 0]).sum()
    second = (w * (mu[:, 0] ** 2 + var[:, 0])).sum()
    cross = (w * (x[:, 0] - 0.3) * mu[:, 0]).sum()
    M, S, C = moment_matching(gp, m, s2)
    torch.testing.assert_close(M[0, 0], mean, rtol=1e-9, atol=1e-11)
    torch.testing.assert_close(S[0, 0, 0], second - mean**2, rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(C[0, 0, 0], cross, rtol=1e-8, atol=1e-10)


def test_deterministic_limit_is_the_gp_posterior():
    gp = random_gp(3, D=4, E=3)
    m = torch.randn(5, 4, dtype=DT)
    M, S, C = moment_matching(gp, m, torch.zeros(5, 4, 4, dtype=DT), noise=True)
    with torch.no_grad():
        mu, var = gp.predict(m, noise=True)
    torch.testing.assert_close(M, mu, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(torch.diagonal(S, dim1=-2, dim2=-1), var, rtol=1e-8, atol=1e-10)
    off = S - torch.diag_embed(torch.diagonal(S, dim1=-2, dim2=-1))
    assert off.abs().max() < 1e-10 and C.abs().max() == 0


def test_batch_equals_loop_and_chunks():
    gp = random_gp(4, D=3, E=2)
    m, cov = random_belief(4, 7, 3)
    full = moment_matching(gp, m, cov, chunk=3)
    for b in range(7):
        one = moment_matching(gp, m[b:b + 1], cov[b:b + 1])
        for x, y in zip(full, one):
            torch.testing.assert_close(x[b:b + 1], y, rtol=1e-12, atol=1e-12)


def test_gradcheck_in_the_input_moments():
    gp = random_gp(5, N=12, D=2, E=2)
    m, cov = random_belief(5, 2, 2)
    A = torch.linalg.cholesky(cov).clone().requires_grad_()

    def f(mean, factor):
        M, S, C = moment_matching(gp, mean, factor @ factor.mT)
        return M, S, C

    assert torch.autograd.gradcheck(f, (m.clone().requires_grad_(), A))


def test_propagation_matches_monte_carlo_and_mean_propagation():
    model, data = pendulum_gp_dynamics(4, 20)
    s0 = torch.as_tensor(data.states[:2, 0], dtype=DT)
    actions = torch.as_tensor(data.actions[:2, :5], dtype=DT)
    cov0 = 1e-3 * torch.eye(3, dtype=DT).expand(2, 3, 3)
    means, covs = moment_matching_propagation(model, s0, cov0, actions)
    mc_means, mc_covs, particles = monte_carlo_propagation(model, s0, cov0, actions, 20_000, seed=0)
    assert means.shape == mc_means.shape == (2, 5, 3) and particles.shape == (2, 20_000, 5, 3)
    torch.testing.assert_close(means, mc_means, atol=0.01, rtol=0)
    torch.testing.assert_close(covs, mc_covs, atol=0.01, rtol=0.1)
    # from a point belief the first step is the GP posterior; later steps carry its variance
    tiny, _ = moment_matching_propagation(model, s0, torch.zeros(2, 3, 3, dtype=DT), actions, noise=False)
    torch.testing.assert_close(tiny[:, 0], mean_propagation(model, s0, actions)[:, 0], atol=1e-10, rtol=0)


def test_bad_input():
    gp = random_gp(0)
    with pytest.raises(ValueError, match=r"mean must be \(B, 3\)"):
        moment_matching(gp, torch.zeros(2, 4, dtype=DT), torch.zeros(2, 4, 4, dtype=DT))
    with pytest.raises(ValueError, match="mean contains NaN"):
        moment_matching(gp, torch.full((1, 3), float("nan"), dtype=DT), torch.zeros(1, 3, 3, dtype=DT))
    with pytest.raises(NotImplementedError, match="IdentityMean"):
        moment_matching(GP(torch.zeros(3, 1), torch.zeros(3), mean=lambda x: x), torch.zeros(1, 1),
                        torch.zeros(1, 1, 1))
