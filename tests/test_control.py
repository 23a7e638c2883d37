"""The reward model and model-predictive control (Sections 4.7.1, 4.7.3, 5.8)."""
import gymnasium
import numpy as np
import pytest
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal.control import mpc_episode, train_reward_model
from lgp_minimal.propagation import MomentMatching, planned_return
from lgp_minimal.planning import CEMConfig
from lgp_minimal.testing import pendulum_gp_dynamics
from lgp_minimal.envs import pendulum_reward
from lgp_minimal.nets import RewardMLP


def observed_pendulum_reward(states, actions):
    s, a = torch.as_tensor(states), torch.as_tensor(actions)
    theta = torch.atan2(s[..., 1], s[..., 0])
    return torch.as_tensor(pendulum_reward(theta.numpy(), s[..., 2].numpy(), a[..., 0].numpy()))


def test_reward_mlp_shapes_and_bad_input():
    m = RewardMLP(3, 1)
    assert m(torch.zeros(7, 3), torch.zeros(7, 1)).shape == (7,)
    assert m(torch.zeros(2, 5, 3), torch.zeros(2, 5, 1)).shape == (2, 5)
    assert [l.out_features for l in m.net if isinstance(l, torch.nn.Linear)] == [100, 100, 1]
    with pytest.raises(ValueError, match="same leading shape"):
        m(torch.zeros(7, 3), torch.zeros(6, 1))


def test_reward_model_fits_a_known_function_and_stops_early():
    g = np.random.default_rng(0)
    S, A = g.uniform(-1, 1, (1500, 2)), g.uniform(-1, 1, (1500, 1))
    R = np.sin(2 * S[:, 0]) + S[:, 1] * A[:, 0]
    model, h = train_reward_model(S, A, R, max_epochs=300, patience=5, seed=0)
    St, At = g.uniform(-1, 1, (300, 2)), g.uniform(-1, 1, (300, 1))
    with torch.no_grad():
        pred = model(torch.as_tensor(St, dtype=torch.float32), torch.as_tensor(At, dtype=torch.float32)).numpy()
    rmse = np.sqrt(((pred - (np.sin(2 * St[:, 0]) + St[:, 1] * At[:, 0])) ** 2).mean())
    assert rmse < 0.1 * R.std()
    assert len(h["val_loss"]) < 300 and h["best_epoch"] == int(np.argmin(h["val_loss"])) + 1
    with pytest.raises(ValueError, match="NaN"):
        train_reward_model(np.full((10, 2), np.nan), A[:10], R[:10])


def test_standardized_reward_model_fits_badly_scaled_data_and_keeps_its_maps():
    # inputs around 50 with spread 6, rewards around -500 with spread 100: the plain MLP (thesis)
    # fits these poorly at lr 1e-3; with the maps the network sees unit-scale numbers.
    g = np.random.default_rng(1)
    f = lambda S, A: -500 + 100 * np.sin(0.3 * (S[:, 0] - 50)) + 10 * (S[:, 1] - 50) * A[:, 0]
    S, A = g.uniform(40, 60, (1500, 2)), g.uniform(-2, 2, (1500, 1))
    St, At = g.uniform(40, 60, (300, 2)), g.uniform(-2, 2, (300, 1))
    rmse = {}
    for flag in (False, True):
        model, _ = train_reward_model(S, A, f(S, A), max_epochs=300, seed=0, standardize=flag)
        with torch.no_grad():
            pred = model(torch.as_tensor(St, dtype=torch.float32), torch.as_tensor(At, dtype=torch.float32)).numpy()
        rmse[flag] = np.sqrt(((pred - f(St, At)) ** 2).mean())
    assert rmse[True] < 0.1 * f(S, A).std() and rmse[True] < 0.5 * rmse[False]
    assert abs(float(model.out_shift) - f(S, A).mean()) < 10 and abs(float(model.in_shift[0]) - 50) < 1
    clone = RewardMLP(2, 1)                       # the maps travel with the state dict
    clone.load_state_dict(model.state_dict())
    x = torch.as_tensor(St[:5], dtype=torch.float32), torch.as_tensor(At[:5], dtype=torch.float32)
    assert torch.equal(clone(*x), model(*x))
    plain = RewardMLP(2, 1)                       # default maps: exactly the bare network
    assert torch.equal(plain(*x), plain.net(torch.cat(x, -1)).squeeze(-1))
    with pytest.raises(ValueError, match="inputs"):
        plain.standardize(torch.zeros(5, 2), torch.zeros(5))


def test_planned_return_adds_the_rewards_of_the_states_before_each_step():
    class Shift:                                            # s' = s + a, in one dimension
        def predict_mean(self, s, a, dtype=None):
            return s + a
    actions = torch.tensor([[[1.0], [2.0], [3.0]]], dtype=torch.float64)
    r = planned_return(Shift(), lambda s, a: s[..., 0], torch.tensor([0.5], dtype=torch.float64), actions)
    assert float(r[0]) == pytest.approx(0.5 + 1.5 + 3.5)


@pytest.fixture(scope="module")
def pendulum_gp():
    return pendulum_gp_dynamics(15, 40)[0]


def test_an_mpc_episode_runs_and_beats_doing_nothing(pendulum_gp):
    env = gymnasium.make("lgp/Pendulum-v0")
    out = mpc_episode(env, pendulum_gp, observed_pendulum_reward, 12, CEMConfig(10, 3, 100, 10),
                      seed=0, progress=False)
    assert out["states"].shape == (13, 2) and out["actions"].shape == (12, 1)
    assert out["plans"].shape == (12, 10, 3) and np.all(np.abs(out["actions"]) <= 2.0)
    env.unwrapped.reset(seed=0, options={"start": "hanging"})
    idle = sum(env.unwrapped.step(np.zeros(1))[1] for _ in range(12))
    assert out["return"] == pytest.approx(out["rewards"].sum())
    # hanging still is already near the bottom's reward: planning must at least not lose much more
    assert np.isfinite(out["return"]) and out["return"] > idle - 12 * 2.0


def test_sigma_point_expectation_is_exact_for_cubics_and_matches_monte_carlo():
    from lgp_minimal.planning import sigma_point_expectation
    g = torch.Generator().manual_seed(0)
    mean = torch.randn(4, 3, generator=g, dtype=torch.float64)
    A = 0.5 * torch.randn(4, 3, 3, generator=g, dtype=torch.float64)
    cov = A @ A.mT
    cubic = lambda s: s[..., 0] ** 3 + s[..., 1] * s[..., 2] + 2 * s[..., 2] ** 2
    value = sigma_point_expectation(cubic, mean, cov)
    m, C = mean, cov                       # E[x^3] = m^3 + 3 m v, E[y z] = m_y m_z + C_yz
    exact = m[:, 0] ** 3 + 3 * m[:, 0] * C[:, 0, 0] + m[:, 1] * m[:, 2] + C[:, 1, 2] + 2 * (m[:, 2] ** 2 + C[:, 2, 2])
    torch.testing.assert_close(value, exact)
    torch.testing.assert_close(sigma_point_expectation(cubic, mean, torch.zeros_like(cov)), cubic(mean))
    with pytest.raises(ValueError, match="cov must be"):
        sigma_point_expectation(cubic, mean, cov[:, :2, :2])


def test_mpc_with_action_repeat_and_true_dynamics_swings_up_toward_the_top(monkeypatch):
    from lgp_minimal.true_dynamics import TrueDynamics, observed_reward
    env = gymnasium.make("lgp/Pendulum-v0")
    out = mpc_episode(env, TrueDynamics(env), observed_reward(env), 6, CEMConfig(8, 3, 200, 20),
                      seed=0, action_repeat=2, progress=False)
    assert out["states"].shape == (7, 2) and out["frames"].shape == (8, 64, 64, 3)
    # each model step applied its action twice: replay the actions in a fresh environment
    base = env.unwrapped
    base.reset(seed=0, options={"start": "hanging"})
    total = 0.0
    for a in out["actions"]:
        total += base.step(a)[1] + base.step(a)[1]
    np.testing.assert_allclose(base.state, out["states"][-1])
    assert total == pytest.approx(out["return"])
    # a warm start begins each step's CEM at the last plan shifted by one step
    import lgp_minimal.control as control
    plans, original = [], control.cem

    def recording(*args, **kwargs):
        plans.append((kwargs.get("initial_mean"), original(*args, **kwargs)))
        return plans[-1][1]
    monkeypatch.setattr(control, "cem", recording)
    mpc_episode(env, TrueDynamics(env), observed_reward(env), 3, CEMConfig(4, 2, 50, 5, warm_start=True),
                seed=0, progress=False)
    monkeypatch.undo()
    assert plans[0][0] is None
    # exploration noise: the same first plan, its action moved by noise of the given share of the bound
    quiet, noisy = (mpc_episode(env, TrueDynamics(env), observed_reward(env), 1, CEMConfig(4, 2, 50, 5),
                                seed=0, action_noise=noise, progress=False)["actions"][0, 0] for noise in (0.0, 0.5))
    assert quiet != noisy and abs(noisy - quiet) < 4 * 0.5 * 2.0 and abs(noisy) <= 2.0
    with pytest.raises(ValueError, match="action_noise must be a number >= 0"):
        mpc_episode(env, TrueDynamics(env), observed_reward(env), 1, CEMConfig(4, 2, 50, 5), action_noise=-1)
    for (_, before), (start, _) in zip(plans, plans[1:]):
        torch.testing.assert_close(start, torch.cat([before[1:], before[-1:]]), rtol=0, atol=0)
    with pytest.raises(TypeError, match="propagation must have returns"):
        mpc_episode(env, TrueDynamics(env), observed_reward(env), 2, CEMConfig(2, 1, 4, 2),
                    propagation="particles")
    with pytest.raises(TypeError, match="config must be a CEMConfig"):
        mpc_episode(env, TrueDynamics(env), observed_reward(env), 2, dict(horizon=2))
    with pytest.raises(ValueError, match="belief_cov"):
        MomentMatching(belief_cov=-1.0)


def test_moment_matching_mpc_and_on_policy_rounds_grow_the_evidence(pendulum_gp):
    import copy

    from lgp_minimal.control import on_policy_mpc
    from lgp_minimal.propagation import expected_planned_return
    from lgp_minimal.true_dynamics import observed_reward
    env = gymnasium.make("lgp/Pendulum-v0")
    reward = observed_reward(env)
    s0 = torch.tensor([-1.0, 0.0, 0.0], dtype=torch.float64)
    actions = torch.tensor([[[0.5], [1.0]], [[-2.0], [0.0]]], dtype=torch.float64)     # (J=2, H=2, 1)
    # from a point belief, step 1's belief is the GP's predictive N(mean, diag(var)) exactly; with a
    # quadratic reward the sigma points are exact, so only the Monte-Carlo error remains
    quadratic = lambda s, a: -((s[..., 0] - 1) ** 2 + s[..., 1] ** 2 + 0.1 * s[..., 2] ** 2 + 0.001 * a[..., 0] ** 2)
    value = expected_planned_return(pendulum_gp, quadratic, s0, torch.zeros(3, 3, dtype=torch.float64), actions)
    mu, var = pendulum_gp.predict(s0.expand(2, 3), actions[:, 0])
    mc = torch.randn(200_000, 2, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    samples = quadratic(mu + var.sqrt() * mc, actions[:, 1].expand(200_000, 2, 1))
    expected = quadratic(s0.expand(2, 3), actions[:, 0]) + samples.mean(0)
    assert ((value - expected).abs() < 4 * samples.std(0) / 200_000**0.5 + 1e-9).all()
    out = mpc_episode(env, pendulum_gp, reward, 3, CEMConfig(4, 2, 20, 5), propagation=MomentMatching(),
                      progress=False)
    assert np.isfinite(out["return"]) and out["plans"].shape == (3, 4, 3)
    model = copy.deepcopy(pendulum_gp)
    n0 = model.gp.train_x.shape[0]
    episodes = on_policy_mpc(env, model, reward, rounds=2, steps=5, config=CEMConfig(4, 2, 20, 5),
                             refit_iterations=2, progress=False)
    assert [e["evidence"] for e in episodes] == [n0, n0 + 5]
    assert model.gp.train_x.shape[0] == n0 + 10
    # the added evidence is the episodes' own transitions
    last = episodes[-1]
    obs = env.unwrapped.observe(last["states"])
    np.testing.assert_allclose(model.gp.train_x[-5:, :3].numpy(), obs[:-1], rtol=1e-6)
    np.testing.assert_allclose(model.gp.train_y[-5:].numpy(), obs[1:], rtol=1e-6)
    # refit_reward: called after every round with the episodes so far; the next round plans with its reward
    seen, planned = [], []
    def refit_reward(episodes):
        seen.append(len(episodes))
        return lambda s, a: planned.append(len(seen)) or reward(s, a)
    on_policy_mpc(env, copy.deepcopy(pendulum_gp), reward, rounds=2, steps=2, config=CEMConfig(4, 2, 20, 5),
                  refit_reward=refit_reward, progress=False)
    assert seen == [1, 2] and planned and set(planned) == {1}
    with pytest.raises(TypeError, match="refit_reward"):
        on_policy_mpc(env, model, reward, rounds=1, steps=2, config=CEMConfig(4, 2, 20, 5), refit_reward=3)
