"""The task-including training scheme (Chapter 6's proposal): rounds of collecting episodes with
the current agent and training the whole model on all data, resumable round by round."""
import numpy as np
import pytest
import torch

import lgp_minimal.training_scheme as scheme_module
from lgp_minimal.data import collect_rollouts, concatenate, episode_sequences
from lgp_minimal.latent_training import JointConfig
from lgp_minimal.planning import CEMConfig
from lgp_minimal.training_scheme import SchemeConfig, task_including_training

PENDULUM = "lgp/Pendulum-v0"


@pytest.fixture(scope="module")
def sequences():
    return collect_rollouts(PENDULUM, 6, 8, seed=3, cache=False, progress=False).split(4, 2)


def test_episodes_become_sequences_with_their_own_noise_and_join_the_random_ones(sequences):
    train, _ = sequences
    T = 19
    rng = np.random.default_rng(0)
    episode = {"frames": train.frames[0, :1].repeat(T + 2, 0) + 0, "states": rng.standard_normal((T + 1, 2)),
               "actions": rng.uniform(-2, 2, (T, 1)), "rewards": rng.standard_normal(T)}
    episode["frames"][5:] = 255 - episode["frames"][5:]
    cut = episode_sequences(PENDULUM, [episode], 8, train, first_id=100)
    assert cut.n_rollouts == 2 and cut.length == 8                 # 19 steps: two sequences of 8, 3 left out
    np.testing.assert_array_equal(cut.frames[1], episode["frames"][8:18])
    np.testing.assert_allclose(cut.physical_states[1], episode["states"][8:17])
    np.testing.assert_allclose(cut.rewards[1], episode["rewards"][8:16])
    np.testing.assert_allclose(cut.states[0, :, 0], np.cos(episode["states"][:9, 0]), rtol=1e-6)
    joined = concatenate(train, cut)
    assert joined.n_rollouts == train.n_rollouts + 2
    np.testing.assert_array_equal(joined.observations_for([0]), train.observations_for([0]))   # noise kept
    assert not np.array_equal(joined.observations_for([train.n_rollouts]),
                              episode_sequences(PENDULUM, [episode], 8, train, first_id=200).observations_for([0]))
    with pytest.raises(ValueError, match="share rollout ids"):
        concatenate(train, episode_sequences(PENDULUM, [episode], 8, train, first_id=0))
    with pytest.raises(ValueError, match="no sequence of 30 steps"):
        episode_sequences(PENDULUM, [episode], 30, train, first_id=100)


def test_a_round_collects_with_the_agent_trains_on_all_data_and_resumes(sequences, tmp_path, monkeypatch):
    train, val = sequences
    joint = JointConfig(epochs=2, batch_size=16, evidence=20, width=4, seed=0, multistep=2)
    scheme = SchemeConfig(rounds=1, episodes=1, steps=9, epochs=1, exploration=0.3)
    cem = CEMConfig(horizon=3, iterations=1, candidates=8, elites=2)
    out = task_including_training(PENDULUM, train, val, joint, scheme, cem, folder=tmp_path, progress=False)
    assert [r["round"] for r in out["rounds"]] == [0, 1]
    assert out["data"].n_rollouts == train.n_rollouts + 1              # 9 steps: one sequence of 8
    assert out["rounds"][1]["sequences"] == train.n_rollouts + 1 and len(out["rounds"][1]["returns"]) == 1
    episode = out["episodes"][1][0]
    np.testing.assert_array_equal(out["data"].actions[-1], episode["actions"][:8])
    # resumed: the episodes are read back, the trainings from their checkpoints, nothing is collected
    monkeypatch.setattr(scheme_module, "mpc_episode", lambda *a, **k: pytest.fail("collected again"))
    again = task_including_training(PENDULUM, train, val, joint, scheme, cem, folder=tmp_path, progress=False)
    for k, v in out["model"].state_dict().items():
        torch.testing.assert_close(again["model"].state_dict()[k], v)
    other = SchemeConfig(rounds=1, episodes=1, steps=9, epochs=1, exploration=0.1)
    with pytest.raises(ValueError, match="round-1-episodes.npz holds episodes collected with other settings"):
        task_including_training(PENDULUM, train, val, joint, other, cem, folder=tmp_path, progress=False)
    with pytest.raises(ValueError, match="SchemeConfig.epochs must be an integer >= 1"):
        SchemeConfig(rounds=1, epochs=0)
    with pytest.raises(ValueError, match="exploration must be a number >= 0"):
        SchemeConfig(rounds=1, exploration=-0.1)
    with pytest.raises(ValueError, match="steps \\(7\\) must be at least the sequences' length \\(8\\)"):
        task_including_training(PENDULUM, train, val, joint, SchemeConfig(rounds=1, steps=7), cem)
    with pytest.raises(TypeError, match="scheme must be a SchemeConfig"):
        task_including_training(PENDULUM, train, val, joint, {"rounds": 1}, cem)


def test_the_agent_acts_at_the_time_step_of_the_random_sequences(tmp_path):
    import gymnasium
    train, val = collect_rollouts(PENDULUM, 4, 8, seed=5, action_repeat=2, cache=False, progress=False).split(3, 1)
    joint = JointConfig(epochs=1, batch_size=16, evidence=16, width=4, seed=0)
    scheme = SchemeConfig(rounds=1, episodes=1, steps=8, epochs=1, exploration=0.0)
    cem = CEMConfig(horizon=2, iterations=1, candidates=4, elites=2)
    episode = task_including_training(PENDULUM, train, val, joint, scheme, cem, progress=False)["episodes"][1][0]
    env = gymnasium.make(PENDULUM)
    env.reset(seed=0)
    env.unwrapped.state = np.array(episode["states"][0], dtype=float)
    for _ in range(2):                                              # one model step: the action twice
        env.step(episode["actions"][0])
    np.testing.assert_allclose(env.unwrapped.state, episode["states"][1], rtol=1e-6, atol=1e-8)
