import pytest
import torch

from lgp_minimal.planning import cem, expected_saturating_reward


def test_cem_finds_a_known_optimum():
    target = torch.tensor([[0.5], [-1.0], [1.5]], dtype=torch.float64)      # (H, A)
    objective = lambda a: -((a - target) ** 2).sum((1, 2))
    history = []
    plan = cem(objective, horizon=3, action_dim=1, action_bounds=(-2.0, 2.0), iterations=15,
               candidates=300, elites=30, seed=0, history=history)
    assert plan.shape == (3, 1)
    torch.testing.assert_close(plan, target, atol=0.05, rtol=0)
    assert history[-1] > history[0]


def test_cem_respects_the_bounds_and_is_deterministic_per_seed():
    seen = []

    def objective(a):
        seen.append(a)
        return a.sum((1, 2))                                                # optimum beyond +1
    plan = cem(objective, 4, 2, (-1.0, 1.0), iterations=5, candidates=50, elites=5, seed=1)
    assert all(a.min() >= -1 and a.max() <= 1 for a in seen)
    assert plan.min() > 0.9
    again = cem(lambda a: a.sum((1, 2)), 4, 2, (-1.0, 1.0), 5, 50, 5, seed=1)
    torch.testing.assert_close(plan, again, rtol=0, atol=0)


def test_cem_bad_arguments():
    with pytest.raises(ValueError, match="elites"):
        cem(lambda a: a.sum((1, 2)), 2, 1, (-1, 1), 3, 10, 20)
    with pytest.raises(ValueError, match="low < high"):
        cem(lambda a: a.sum((1, 2)), 2, 1, (1, -1), 3, 10, 5)
    with pytest.raises(ValueError, match="returns"):
        cem(lambda a: a.sum(), 2, 1, (-1, 1), 3, 10, 5)


def test_expected_saturating_reward_matches_monte_carlo():
    g = torch.Generator().manual_seed(0)
    mean = torch.tensor([0.3, -0.2, 1.0], dtype=torch.float64)
    A = 0.4 * torch.randn(3, 3, generator=g, dtype=torch.float64)
    cov = A @ A.T
    target = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    W = torch.diag(torch.tensor([2.0, 2.0, 0.3], dtype=torch.float64))
    x = mean + (torch.linalg.cholesky(cov) @ torch.randn(3, 400_000, generator=g, dtype=torch.float64)).T
    r = torch.exp(-0.5 * (((x - target) @ W) * (x - target)).sum(-1))
    value = expected_saturating_reward(mean, cov, target, W)
    assert abs(value - r.mean()) < 4 * r.std() / 400_000**0.5
    at_mean = expected_saturating_reward(mean[None], torch.zeros(1, 3, 3, dtype=torch.float64), target, W)
    torch.testing.assert_close(at_mean[0], torch.exp(-0.5 * (mean - target) @ W @ (mean - target)))


def test_cem_init_mean_shifts_the_first_sampling_distribution():
    # one iteration with every candidate an elite: the plan is the mean of f_0's samples, so with the
    # same seed (and no clipping) a warm start moves the plan by exactly the initial mean
    init = torch.tensor([[0.7], [-0.3], [1.1]], dtype=torch.float64)
    objective = lambda a: -a.square().sum((1, 2))
    cold = cem(objective, 3, 1, (-10.0, 10.0), iterations=1, candidates=50, elites=50, seed=3)
    warm = cem(objective, 3, 1, (-10.0, 10.0), iterations=1, candidates=50, elites=50, seed=3, init_mean=init)
    torch.testing.assert_close(warm - cold, init, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="init_mean"):
        cem(objective, 3, 1, (-1, 1), 1, 10, 5, init_mean=torch.zeros(2, 1))
    with pytest.raises(ValueError, match="init_mean"):
        cem(objective, 3, 1, (-1, 1), 1, 10, 5, init_mean=torch.full((3, 1), float("nan")))
