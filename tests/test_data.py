import numpy as np
import pytest

from lgp_minimal.data import Rollouts, collect_rollouts, stack_frames


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LGP_CACHE", str(tmp_path / "cache"))


def test_shapes_and_types():
    r = collect_rollouts("lgp/Pendulum-v0", 3, 7, seed=0, progress=False)
    assert r.frames.shape == (3, 9, 64, 64, 3) and r.frames.dtype == np.uint8
    assert r.states.shape == (3, 8, 3) and r.physical_states.shape == (3, 8, 2)
    assert r.actions.shape == (3, 7, 1) and r.rewards.shape == (3, 7)
    obs = r.observations
    assert obs.shape == (3, 8, 6, 64, 64) and obs.dtype == np.float32
    assert 0.0 <= obs.min() and obs.max() <= 1.0
    assert np.all(np.abs(r.actions) <= 2.0)
    c = collect_rollouts("lgp/CartPole-v0", 2, 5, seed=0, progress=False)
    assert c.states.shape == (2, 6, 5) and c.actions.shape == (2, 5, 1)


def test_two_frame_observations_and_noise():
    r = collect_rollouts("lgp/Pendulum-v0", 2, 5, seed=1, progress=False)
    clean = Rollouts(**{**r.__dict__, "pixel_noise": 0.0})
    obs = clean.observations
    # o_t = [i_t, i_{t-1}], frames[:, 0] is i_{-1}
    np.testing.assert_allclose(obs[1, 3, :3], np.moveaxis(r.frames[1, 4], -1, 0) / 255, atol=1e-7)
    np.testing.assert_allclose(obs[1, 3, 3:], np.moveaxis(r.frames[1, 3], -1, 0) / 255, atol=1e-7)
    np.testing.assert_array_equal(obs[0, 0, :3], obs[0, 1, 3:])         # consecutive share a frame
    noisy = r.observations
    np.testing.assert_array_equal(noisy[0, 0, :3], noisy[0, 1, 3:])     # with the same noise
    assert 0.005 < np.std(noisy - obs) < 0.015                          # std 0.01, clipped at 0 and 1
    np.testing.assert_array_equal(r.observation_batch([1, 0], [3, 5]), noisy[[1, 0], [3, 5]])
    np.testing.assert_array_equal(stack_frames(r.frames[0] / 255.0), obs[0])


def test_first_frame_shows_the_state_before():
    r = collect_rollouts("lgp/Pendulum-v0", 4, 3, seed=2, progress=False)
    assert not np.array_equal(r.frames[:, 0], r.frames[:, 1])          # a real previous frame
    from lgp_minimal.envs import PendulumEnv
    env = PendulumEnv()
    np.testing.assert_array_equal(env.render_states(r.physical_states[:, 0]), r.frames[:, 1])


def test_rewards_and_action_repeat():
    import gymnasium
    r = collect_rollouts("lgp/CartPole-v0", 2, 4, seed=3, action_repeat=3, progress=False)
    env = gymnasium.make("lgp/CartPole-v0").unwrapped
    env.reset(options={"state": r.physical_states[1, 2]})
    total = sum(env.step(r.actions[1, 2])[1] for _ in range(3))
    assert total == pytest.approx(r.rewards[1, 2])
    np.testing.assert_allclose(env.state, r.physical_states[1, 3])


def test_determinism_and_cache(tmp_path, monkeypatch):
    a = collect_rollouts("lgp/Pendulum-v0", 2, 4, seed=7, cache=False, progress=False)
    b = collect_rollouts("lgp/Pendulum-v0", 2, 4, seed=7, cache=False, progress=False)
    for name in ("frames", "states", "actions", "rewards"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.observations, b.observations)
    c = collect_rollouts("lgp/Pendulum-v0", 2, 4, seed=8, cache=False, progress=False)
    assert not np.array_equal(a.states, c.states)
    cache = tmp_path / "cache"
    collect_rollouts("lgp/Pendulum-v0", 2, 4, seed=7, progress=False)          # miss: writes
    files = list(cache.glob("*.npz"))
    assert len(files) == 1
    import lgp_minimal.data as data
    monkeypatch.setattr(data, "_generate", lambda *a, **k: pytest.fail("cache miss"))
    hit = collect_rollouts("lgp/Pendulum-v0", 2, 4, seed=7, progress=False)   # hit: no generation
    np.testing.assert_array_equal(hit.frames, a.frames)
    with pytest.raises(BaseException, match="cache miss"):                      # other config: miss
        collect_rollouts("lgp/Pendulum-v0", 2, 4, seed=7, mass=2.0, progress=False)


def test_splits_keep_their_noise():
    r = collect_rollouts("lgp/Pendulum-v0", 6, 3, seed=0, progress=False)
    train, val, test = r.split(3, 2, 1)
    assert (train.n_rollouts, val.n_rollouts, test.n_rollouts) == (3, 2, 1)
    np.testing.assert_array_equal(val.observations[1], r.observations_for(4)[0])
    with pytest.raises(ValueError, match="cannot split"):
        r.split(5, 5)


@pytest.mark.parametrize("kwargs, match", [
    (dict(env_id="Pendulum-v1"), "unknown env_id"),
    (dict(n_rollouts=0), "n_rollouts must be a positive integer"),
    (dict(length=-3), "length"),
    (dict(action_repeat=0), "action_repeat"),
    (dict(pixel_noise=float("nan")), "pixel_noise"),
])
def test_bad_arguments(kwargs, match):
    args = dict(env_id="lgp/Pendulum-v0", n_rollouts=2, length=3, seed=0) | kwargs
    with pytest.raises(ValueError, match=match):
        collect_rollouts(**args, progress=False)
