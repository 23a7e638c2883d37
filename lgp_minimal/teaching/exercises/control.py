"""Checkers of the control exercises (Section 5.8, exercises/05_8_control_exercises.ipynb): the
reward model's data, ``check_reward_data``, and one MPC step in latent space,
``check_latent_mpc_action``."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ...propagation import planned_return
from ...data import stack_frames
from ...nets import RewardMLP
from ...planning import CEMConfig, cem
from .compare import DT, CheckFailed, call_student, compare
from .fixtures import tiny_latent_model


def _tiny_rollouts(seed: int):
    from ...data import collect_rollouts

    return collect_rollouts("lgp/Pendulum-v0", 2, 6, seed=seed, cache=False, progress=False)


def check_reward_data(student_data: Callable, seed: int = 24) -> None:
    """Check ``student_data(model, rollouts) -> (z (n T, S), actions (n T, A), rewards (n T,))``: the
    reward model's training data of Section 5.8, the encoding of the observation o_t at which each
    action a_t was taken and its reward r_t received."""
    model, rollouts = tiny_latent_model(seed), _tiny_rollouts(seed)
    got = call_student(student_data, model, rollouts)
    if not (isinstance(got, (tuple, list)) and len(got) == 3):
        raise CheckFailed("return (z, actions, rewards)")
    z, a, r = (torch.as_tensor(np.asarray(v), dtype=DT) for v in got)
    expected_z = model.encode_rollouts(rollouts).to(DT)
    obs = torch.as_tensor(rollouts.observations)[:, 1:]
    shifted = model.encode(obs.reshape(-1, *obs.shape[2:])).to(DT)
    case = f"{rollouts.n_rollouts} rollouts of {rollouts.actions.shape[1]} steps"
    compare("z", z, expected_z, case, diagnoses={
        "z holds the encodings of o_{t+1}: the reward r_t belongs to the state s_t at which a_t was taken":
            shifted})
    compare("the actions", a, torch.as_tensor(rollouts.actions.reshape(-1, rollouts.actions.shape[-1]), dtype=DT), case)
    compare("the rewards", r, torch.as_tensor(rollouts.rewards.reshape(-1), dtype=DT), case)
    print("check_reward_data: z, actions and rewards aligned")


def check_latent_mpc_action(student_action: Callable, n_cases: int = 3, seed: int = 25) -> None:
    """Check ``student_action(model, reward, frames (2, 64, 64, 3) uint8 [i_{t-1}, i_t], config,
    seed) -> (A,)``: one step of Section 5.8's MPC in latent space, the first action of the CEM plan
    (sizes ``config``, a ``planning.CEMConfig``) from the encoding of o_t = [i_t, i_{t-1}]."""
    rollouts = _tiny_rollouts(seed)
    config = CEMConfig(horizon=5, iterations=2, candidates=20, elites=4)
    for k in range(n_cases):
        model = tiny_latent_model(seed + k, motion=True)
        torch.manual_seed(seed + k)
        reward = RewardMLP(3, 1)
        frames = rollouts.frames[k % 2, 3 + k:5 + k]                           # i_{t-1}, i_t (uint8)

        def first_action(pair):
            obs = torch.from_numpy(stack_frames(pair[None].astype(np.float32) / 255.0)[0, -1:])
            belief = model.encode(obs)[0].to(DT)
            plan = cem(lambda a: planned_return(model, reward, belief, a), config, 1, (-2.0, 2.0), seed=k)
            return plan[0]

        expected = first_action(frames)
        got = call_student(student_action, model, reward, frames, config, k)
        compare("the action", torch.as_tensor(got, dtype=DT).reshape(-1), expected.to(DT), f"case {k + 1}",
                rtol=1e-6, diagnoses={"the two frames are stacked in the wrong order (o_t is [i_t, i_{t-1}])":
                                      first_action(frames[::-1].copy()).to(DT)})
    print(f"check_latent_mpc_action: the first action of the plan on {n_cases} cases")
