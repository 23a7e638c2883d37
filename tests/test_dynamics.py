"""GP dynamics on states, mean propagation and the multi-step metrics."""
import numpy as np
import pytest
import torch

from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import GPDynamics, transitions
from lgp_minimal.metrics import multistep_errors
from lgp_minimal.propagation import mean_propagation
from lgp_minimal.testing import pendulum_gp_dynamics


@pytest.fixture(scope="module")
def pendulum_model():
    return pendulum_gp_dynamics(6, 25)


def test_transitions_stack_rollouts():
    states = np.arange(2 * 4 * 3, dtype=float).reshape(2, 4, 3)
    actions = np.ones((2, 3, 1))
    S, A, S2 = transitions(states, actions)
    assert S.shape == (6, 3) and A.shape == (6, 1)
    np.testing.assert_array_equal(S2[0].numpy(), states[0, 1])
    np.testing.assert_array_equal(S[3].numpy(), states[1, 0])
    with pytest.raises(ValueError, match="T \\+ 1"):
        transitions(states, np.ones((2, 4, 1)))


def test_fit_learns_one_step_dynamics(pendulum_model):
    model, data = pendulum_model
    test = collect_rollouts("lgp/Pendulum-v0", 3, 25, seed=1, cache=False, progress=False)
    rmse = model.one_step_rmse(*transitions(test.states, test.actions))
    spread = np.std(test.states[:, 1:] - test.states[:, :-1])
    assert rmse < 0.2 * spread                               # far better than "no change"
    mean, var = model.predict(*transitions(test.states, test.actions)[:2])
    assert mean.shape == var.shape == (75, 3) and bool((var >= model.gp.noise).all())


def test_history_records_validation_rmse():
    data = collect_rollouts("lgp/Pendulum-v0", 3, 10, seed=2, cache=False, progress=False)
    model = GPDynamics(3, 1)
    h = model.fit(*transitions(data.states[:2], data.actions[:2]), iterations=5,
                  validation=transitions(data.states[2:], data.actions[2:]), progress=False)
    assert h["val_rmse"].shape == (6,) and h["mll"].shape == (6, 3)
    val = transitions(data.states[2:], data.actions[2:])
    assert h["val_rmse"][-1] == pytest.approx(model.one_step_rmse(*val), rel=1e-12)


def test_far_from_the_data_the_state_is_unchanged(pendulum_model):
    model, _ = pendulum_model
    far = torch.tensor([[30.0, -40.0, 100.0]], dtype=torch.float64)
    mean, var = model.predict(far, torch.tensor([[50.0]], dtype=torch.float64))
    torch.testing.assert_close(mean, far)                    # identity mean, Section 4.2
    torch.testing.assert_close(var, (model.gp.outputscale + model.gp.noise)[None].detach())


def test_mean_propagation_equals_iterating_predict(pendulum_model):
    model, data = pendulum_model
    s0 = torch.as_tensor(data.states[:4, 0], dtype=torch.float64)
    actions = torch.as_tensor(data.actions[:4, :8], dtype=torch.float64)
    traj = mean_propagation(model, s0, actions)
    assert traj.shape == (4, 8, 3)
    s = s0
    for t in range(8):
        with torch.no_grad():
            s, _ = model.predict(s, actions[:, t])
        torch.testing.assert_close(traj[:, t], s, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="same B"):
        mean_propagation(model, s0, actions[:2])


def test_float32_fast_mean_agrees(pendulum_model):
    model, data = pendulum_model
    S, A, _ = transitions(data.states, data.actions)
    ref = model.predict_mean(S, A)
    torch.testing.assert_close(model.predict(S, A)[0].detach(), ref, rtol=1e-10, atol=1e-10)
    assert (model.predict_mean(S, A, dtype=torch.float32) - ref).abs().max() < 1e-4


def test_replacing_the_evidence_keeps_hyperparameters(pendulum_model):
    model, data = pendulum_model
    params = [p.detach().clone() for p in model.gp.parameters()]
    S, A, S2 = transitions(data.states, data.actions)
    before = model.predict_mean(S[:5], A[:5])
    other = collect_rollouts("lgp/Pendulum-v0", 6, 25, seed=5, cache=False, progress=False)
    model.set_data(*transitions(other.states, other.actions))
    after = model.predict_mean(S[:5], A[:5])
    assert not torch.allclose(before, after)
    for p, q in zip(params, model.gp.parameters()):
        torch.testing.assert_close(p, q.detach(), rtol=0, atol=0)
    model.extend_data(S, A, S2)
    assert model.gp.train_x.shape[0] == 2 * S.shape[0]
    model.set_data(S, A, S2)                                 # restore for other tests
    torch.testing.assert_close(model.predict_mean(S[:5], A[:5]), before)


def test_refit_improves_the_objective_on_unchanged_evidence():
    data = collect_rollouts("lgp/Pendulum-v0", 6, 25, seed=0, cache=False, progress=False)
    test = collect_rollouts("lgp/Pendulum-v0", 3, 25, seed=9, cache=False, progress=False)
    model = GPDynamics(3, 1)
    model.set_data(*transitions(data.states, data.actions))     # default hyperparameters, no fit
    x, y = model.gp.train_x.clone(), model.gp.train_y.clone()
    before = model.one_step_rmse(*transitions(test.states, test.actions))
    history = model.refit(40)
    assert history["loss"][-1] < history["loss"][0]
    torch.testing.assert_close(model.gp.train_x, x, rtol=0, atol=0)
    torch.testing.assert_close(model.gp.train_y, y, rtol=0, atol=0)
    assert model.one_step_rmse(*transitions(test.states, test.actions)) < 0.5 * before
    with pytest.raises(ValueError, match="iterations"):
        model.refit(0)
    with pytest.raises(RuntimeError, match="no evidence"):
        GPDynamics(3, 1).refit(5)


def test_multistep_errors_grow_and_render(pendulum_model):
    import gymnasium
    model, data = pendulum_model
    env = gymnasium.make("lgp/Pendulum-v0").unwrapped
    e = multistep_errors(model, data.states, data.actions, 10, render=env.render_observed)
    assert e["state_rmse"].shape == e["image_rmse"].shape == (10,)
    assert e["state_rmse"][-1] > e["state_rmse"][0]
    with pytest.raises(ValueError, match="horizon"):
        multistep_errors(model, data.states, data.actions, 99)


def test_bad_input():
    model = GPDynamics(3, 1)
    with pytest.raises(RuntimeError, match="fit"):
        model.predict(torch.zeros(1, 3), torch.zeros(1, 1))
    with pytest.raises(ValueError, match=r"states must be \(B, 3\)"):
        model.set_data(torch.zeros(4, 2), torch.zeros(4, 1), torch.zeros(4, 3))
    with pytest.raises(ValueError, match="next_states"):
        model.set_data(torch.zeros(4, 3), torch.zeros(4, 1), torch.zeros(4, 2))
    with pytest.raises(ValueError, match="train_x contains NaN"):
        model.set_data(torch.full((4, 3), float("nan")), torch.zeros(4, 1), torch.zeros(4, 3))
