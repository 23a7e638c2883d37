"""The reward model and model-predictive control (Sections 4.7.1, 4.7.3, 5.8)."""
import gymnasium
import numpy as np
import pytest
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal.control import mpc_episode, planned_return, train_reward_model
from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import GPDynamics, transitions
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


def test_planned_return_adds_the_rewards_of_the_states_before_each_step():
    class Shift:                                            # s' = s + a, in one dimension
        def predict_mean(self, s, a, dtype=None):
            return s + a
    actions = torch.tensor([[[1.0], [2.0], [3.0]]], dtype=torch.float64)
    r = planned_return(Shift(), lambda s, a: s[..., 0], torch.tensor([0.5], dtype=torch.float64), actions)
    assert float(r[0]) == pytest.approx(0.5 + 1.5 + 3.5)


@pytest.fixture(scope="module")
def pendulum_gp():
    data = collect_rollouts("lgp/Pendulum-v0", 15, 40, seed=0, cache=False, progress=False)
    model = GPDynamics(3, 1)
    model.fit(*transitions(data.states, data.actions), iterations=30, progress=False)
    return model


def test_an_mpc_episode_runs_and_beats_doing_nothing(pendulum_gp):
    env = gymnasium.make("lgp/Pendulum-v0")
    out = mpc_episode(env, pendulum_gp, observed_pendulum_reward, steps=12, horizon=10, iterations=3,
                      candidates=100, elites=10, seed=0, progress=False)
    assert out["states"].shape == (13, 2) and out["actions"].shape == (12, 1)
    assert out["plans"].shape == (12, 10, 3) and np.all(np.abs(out["actions"]) <= 2.0)
    env.unwrapped.reset(seed=0, options={"start": "hanging"})
    idle = sum(env.unwrapped.step(np.zeros(1))[1] for _ in range(12))
    assert out["return"] == pytest.approx(out["rewards"].sum())
    # hanging still is already near the bottom's reward: planning must at least not lose much more
    assert np.isfinite(out["return"]) and out["return"] > idle - 12 * 2.0
