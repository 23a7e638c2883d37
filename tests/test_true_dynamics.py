"""The simulators as batched models: equal to the environments' own steps and rewards."""
import gymnasium
import numpy as np
import pytest
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal.true_dynamics import TrueDynamics, observed_reward


@pytest.mark.parametrize("env_id,kwargs", [
    ("lgp/Pendulum-v0", {}), ("lgp/Pendulum-v0", {"mass": 0.2}),
    ("lgp/Pendulum-v0", {"invert_actions": True, "friction": 0.3}),
    ("lgp/CartPole-v0", {}), ("lgp/CartPole-v0", {"invert_actions": True, "masspole": 0.3}),
    ("lgp/Acrobot-v0", {}), ("lgp/Acrobot-v0", {"invert_actions": True, "mass_2": 2.0})])
def test_true_dynamics_and_reward_equal_the_environment(env_id, kwargs):
    env = gymnasium.make(env_id, **kwargs)
    base = env.unwrapped
    model, reward = TrueDynamics(env), observed_reward(env)
    rng = np.random.default_rng(0)
    low, high = base.action_space.low[0], base.action_space.high[0]
    for k in range(40):
        base.reset(seed=k, options={"start": base.starts[0]})          # the random start
        if env_id.endswith("CartPole-v0"):                  # far from the start, some at the walls
            base.state = rng.uniform([-2.3, -3, -np.pi, -6], [2.3, 3, np.pi, 6])
        obs = base.observe(base.state)
        a = rng.uniform(1.2 * low, 1.2 * high, 1).astype(np.float32)       # beyond the bounds too
        _, r, *_ = base.step(a)
        s = torch.as_tensor(obs, dtype=torch.float64)[None]
        at = torch.as_tensor(a, dtype=torch.float64)[None]
        np.testing.assert_allclose(model.predict_mean(s, at)[0].numpy(), base.observe(base.state),
                                   rtol=1e-5, atol=1e-5)
        assert float(reward(s, at)[0]) == pytest.approx(r, rel=1e-5, abs=1e-5)


def test_true_dynamics_batches_and_checks_shapes():
    env = gymnasium.make("lgp/Pendulum-v0")
    model = TrueDynamics(env)
    s = torch.tensor([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=torch.float64)
    out = model.predict_mean(s, torch.zeros(2, 1, dtype=torch.float64))
    torch.testing.assert_close(out, s)                          # both equilibria stay put
    with pytest.raises(ValueError, match=r"\(B, 3\)"):
        model.predict_mean(torch.zeros(2, 2), torch.zeros(2, 1))
    with pytest.raises(TypeError, match="book's environments"):
        TrueDynamics(gymnasium.make("CartPole-v1"))


def test_action_repeat_steps_the_simulator_several_times():
    env = gymnasium.make("lgp/CartPole-v0")
    s = torch.tensor([[0.1, 0.2, 0.9, 0.1, -0.3]], dtype=torch.float64)
    a = torch.tensor([[3.0]], dtype=torch.float64)
    once = TrueDynamics(env)
    thrice = once.predict_mean(once.predict_mean(once.predict_mean(s, a), a), a)
    torch.testing.assert_close(TrueDynamics(env, action_repeat=3).predict_mean(s, a), thrice)
    with pytest.raises(ValueError, match="action_repeat"):
        TrueDynamics(env, action_repeat=0)
