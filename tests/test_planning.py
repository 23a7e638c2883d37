import pytest
import torch

from lgp_minimal.planning import CEMConfig, cem, cem_refit, expected_saturating_reward


def test_cem_finds_a_known_optimum():
    target = torch.tensor([[0.5], [-1.0], [1.5]], dtype=torch.float64)      # (H, A)
    objective = lambda a: -((a - target) ** 2).sum((1, 2))
    trace = []
    plan = cem(objective, CEMConfig(horizon=3, iterations=15, candidates=300, elites=30),
               action_dim=1, action_bounds=(-2.0, 2.0), seed=0, trace=trace)
    assert plan.shape == (3, 1)
    torch.testing.assert_close(plan, target, atol=0.05, rtol=0)
    assert len(trace) == 15 and trace[-1].elite_return > trace[0].elite_return


def test_the_trace_records_algorithm_1_iteration_by_iteration():
    objective = lambda a: -(a - 0.4).square().sum((1, 2))
    config = CEMConfig(horizon=4, iterations=3, candidates=40, elites=6)
    trace = []
    plan = cem(objective, config, 2, (-1.0, 1.0), seed=5, trace=trace)
    torch.testing.assert_close(trace[0].sample_mean, torch.zeros(4, 2, dtype=torch.float64))
    torch.testing.assert_close(trace[0].sample_std, torch.ones(4, 2, dtype=torch.float64))
    for i, it in enumerate(trace):
        assert it.candidates.shape == (40, 4, 2) and it.returns.shape == (40,) and it.elites.shape == (6,)
        torch.testing.assert_close(it.returns, objective(it.candidates), rtol=0, atol=0)
        # lines 5-7: the elites are the K best, and f_i is refitted to them (Eq. 4.7.5)
        assert it.returns[it.elites].min() >= it.returns.topk(6).values.min()
        mean, std = cem_refit(it.candidates, it.returns, 6)
        torch.testing.assert_close(it.elite_mean, mean, rtol=0, atol=0)
        torch.testing.assert_close(it.elite_std, std, rtol=0, atol=0)
        if i:                                              # f_i samples the next iteration
            assert it.sample_mean is trace[i - 1].elite_mean
    torch.testing.assert_close(plan, trace[-1].elite_mean, rtol=0, atol=0)


def test_cem_respects_the_bounds_and_is_deterministic_per_seed():
    seen = []

    def objective(a):
        seen.append(a)
        return a.sum((1, 2))                                                # optimum beyond +1
    config = CEMConfig(horizon=4, iterations=5, candidates=50, elites=5)
    plan = cem(objective, config, 2, (-1.0, 1.0), seed=1)
    assert all(a.min() >= -1 and a.max() <= 1 for a in seen)
    assert plan.min() > 0.9
    again = cem(lambda a: a.sum((1, 2)), config, 2, (-1.0, 1.0), seed=1)
    torch.testing.assert_close(plan, again, rtol=0, atol=0)


def test_cem_starts_at_the_given_mean_and_standard_deviation():
    config = CEMConfig(horizon=3, iterations=2, candidates=30, elites=5, initial_std=2.0)
    start = torch.tensor([[0.5], [-0.25], [1.0]], dtype=torch.float64)
    trace = []
    cem(lambda a: -a.square().sum((1, 2)), config, 1, (-4.0, 4.0), seed=0, trace=trace, initial_mean=start)
    torch.testing.assert_close(trace[0].sample_mean, start, rtol=0, atol=0)
    torch.testing.assert_close(trace[0].sample_std, torch.full((3, 1), 2.0, dtype=torch.float64))
    assert trace[0].sample_mean is not start                              # the caller's tensor is not changed
    # the options are left out of fields() at their defaults, so keys of the thesis's sizes stay
    assert CEMConfig(2, 3, 10, 5).fields() == {"horizon": 2, "iterations": 3, "candidates": 10, "elites": 5}
    assert config.replace(warm_start=True).fields()["warm_start"] is True
    with pytest.raises(ValueError, match="initial_mean must be 3 x 1"):
        cem(lambda a: a.sum((1, 2)), config, 1, (-1.0, 1.0), initial_mean=torch.zeros(2, 1))
    with pytest.raises(ValueError, match="initial_std must be a finite number > 0"):
        CEMConfig(2, 3, 10, 5, initial_std=0.0)
    with pytest.raises(ValueError, match="warm_start must be True or False"):
        CEMConfig(2, 3, 10, 5, warm_start=1)


def test_cem_bad_arguments():
    with pytest.raises(ValueError, match="elites <= candidates"):
        CEMConfig(2, 3, 10, 20)
    with pytest.raises(ValueError, match="CEMConfig.horizon must be a positive integer"):
        CEMConfig(0, 3, 10, 5)
    with pytest.raises(ValueError, match="CEMConfig.candidates must be a positive integer"):
        CEMConfig(2, 3, 10.0, 5)
    config = CEMConfig(2, 3, 10, 5)
    with pytest.raises(ValueError, match="low < high"):
        cem(lambda a: a.sum((1, 2)), config, 1, (1, -1))
    with pytest.raises(ValueError, match="returns"):
        cem(lambda a: a.sum(), config, 1, (-1, 1))
    with pytest.raises(TypeError, match="config must be a CEMConfig"):
        cem(lambda a: a.sum((1, 2)), dict(horizon=2, iterations=3, candidates=10, elites=5), 1, (-1, 1))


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


def test_a_system_s_declared_planner_options_reach_its_cem_config(monkeypatch):
    from lgp_minimal import envs
    from lgp_minimal.budget import get_budget
    from lgp_minimal.recipes import cem_config
    budget = get_budget("ci")
    plain = cem_config(budget)
    assert cem_config(budget, "lgp/Pendulum-v0") == plain                   # the thesis's systems: Algorithm 1
    assert cem_config(budget, "lgp/Acrobot-v0") == plain.replace(**envs.AcrobotEnv.planner)
    monkeypatch.setattr(envs.AcrobotEnv, "planner", {"initial_std": 0.5, "warm_start": True})
    assert cem_config(budget, "lgp/Acrobot-v0").fields() == {**plain.fields(), "initial_std": 0.5, "warm_start": True}
    monkeypatch.setattr(envs.AcrobotEnv, "planner", {"spread": 2.0})
    with pytest.raises(ValueError, match="AcrobotEnv.planner .* names no CEMConfig option"):
        cem_config(budget, "lgp/Acrobot-v0")
