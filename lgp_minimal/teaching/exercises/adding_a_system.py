"""Checkers of the exercises of chapter 6.2 (exercises/06_2_adding_a_system_exercises.ipynb): a
variant of the Acrobot added through the registry, ``check_heavy_acrobot``, and a reward written
on the observed encoding, ``check_tip_height_reward``, each against ``envs.AcrobotEnv``."""
from __future__ import annotations

from typing import Callable

import gymnasium
import numpy as np
import torch

from ... import envs
from ...envs.acrobot import AcrobotEnv, observed_tip
from ...true_dynamics import TrueDynamics
from .compare import DT, CheckFailed, call_student, compare

HEAVY_MASS = 2.0             # the second link's mass of the exercise's variant (Acrobot-v1: 1)


def _steps(env, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The state after one ``step`` from each of ``states`` (n, 4) with ``actions`` (n, 1)."""
    out = []
    for s, a in zip(states, actions):
        env.state = s.copy()
        env.step(a)
        out.append(env.state.copy())
    return np.array(out)


def check_heavy_acrobot(student_cls, n_cases: int = 40, seed: int = 62) -> None:
    """Check a registered Acrobot whose second link weighs ``HEAVY_MASS``: a subclass of
    ``envs.AcrobotEnv`` with an ``env_id`` of its own, in ``envs.SYSTEMS`` (``envs.register``),
    made by ``gymnasium.make(env_id)``, whose step equals ``AcrobotEnv(mass_2=2.0)``'s from random
    states and torques, and whose torch model (``TrueDynamics``) equals its step."""
    if not (isinstance(student_cls, type) and issubclass(student_cls, AcrobotEnv)):
        raise CheckFailed(f"expected a subclass of lgp_minimal.envs.AcrobotEnv, got {student_cls!r}")
    env_id = getattr(student_cls, "env_id", None)
    if env_id == AcrobotEnv.env_id:
        raise CheckFailed(f"the variant still has the Acrobot's env_id {env_id!r}; give it one of its "
                          "own, e.g. 'lgp/HeavyAcrobot-v0'")
    if envs.SYSTEMS.get(env_id) is not student_cls:
        where = ("gymnasium knows it, the library does not: register it with lgp_minimal.envs.register, "
                 "which also registers it with gymnasium" if env_id in gymnasium.registry else
                 "call lgp_minimal.envs.register(<your class>) after defining it")
        raise CheckFailed(f"{env_id!r} is not in lgp_minimal.envs.SYSTEMS: {where}")
    made = gymnasium.make(env_id).unwrapped
    if type(made) is not student_cls:
        raise CheckFailed(f"gymnasium.make({env_id!r}) makes a {type(made).__name__}, not your class")
    rng = np.random.default_rng(seed)
    states = rng.uniform([-np.pi, -np.pi, -6.0, -12.0], [np.pi, np.pi, 6.0, 12.0], (n_cases, 4))
    actions = rng.uniform(-2.0, 2.0, (n_cases, 1)).astype(np.float32)
    got = torch.as_tensor(_steps(made, states, actions), dtype=DT)
    expected = torch.as_tensor(_steps(AcrobotEnv(mass_2=HEAVY_MASS), states, actions), dtype=DT)
    compare("the state after one step", got, expected, f"{n_cases} random states and torques",
            rtol=1e-9, atol=1e-9,
            diagnoses={"the first link is the heavy one (link_mass_1 instead of link_mass_2)":
                           torch.as_tensor(_steps(AcrobotEnv(mass_1=HEAVY_MASS), states, actions), dtype=DT),
                       "no mass was changed (set the class attribute link_mass_2; the constructor "
                       "reads it)": torch.as_tensor(_steps(AcrobotEnv(), states, actions), dtype=DT)})
    model = TrueDynamics(made).predict_mean(torch.as_tensor(made.observe(states), dtype=DT),
                                            torch.as_tensor(actions, dtype=DT))
    compare("TrueDynamics of your class (its model_step)", model,
            torch.as_tensor(made.observe(got.numpy()), dtype=DT), f"{n_cases} random states", rtol=1e-5, atol=1e-5)
    print(f"check_heavy_acrobot: {env_id} registered, its step and its torch model are the Acrobot's "
          f"with a second link of mass {HEAVY_MASS:g} on {n_cases} random states")


def tip_height_reward(states: torch.Tensor) -> torch.Tensor:
    """The reference: (y_tip + 2) / 4 of observed Acrobot states (..., 6), 0 hanging, 1 upright."""
    return (observed_tip(states)[1] + 2.0) / 4.0


def check_tip_height_reward(student_reward: Callable, n_cases: int = 200, seed: int = 63) -> None:
    """Check ``student_reward(states (B, 6), actions (B, 1)) -> (B,)``: the tip's height over the
    pivot, scaled to [0, 1], from the observed encoding [cos theta1, sin theta1, cos theta2,
    sin theta2, theta1_dot, theta2_dot] (no angle recovered with atan2 needed)."""
    rng = np.random.default_rng(seed)
    physical = rng.uniform([-np.pi, -np.pi, -6.0, -12.0], [np.pi, np.pi, 6.0, 12.0], (n_cases, 4))
    states = torch.as_tensor(AcrobotEnv.observe(physical), dtype=DT)
    actions = torch.as_tensor(rng.uniform(-2.0, 2.0, (n_cases, 1)), dtype=DT)
    got = call_student(student_reward, states, actions)
    c1, s1, c2, s2 = (states[:, k] for k in range(4))
    compare("the reward", got, tip_height_reward(states), f"{n_cases} random states", rtol=1e-6, atol=1e-6,
            diagnoses={"cos(theta1 + theta2) is written cos theta1 cos theta2 + sin theta1 sin theta2 "
                       "(the sign of the product of sines)": (2.0 - c1 - (c1 * c2 + s1 * s2)) / 4.0,
                       "theta2 is taken as the second link's own angle from hanging, not relative to "
                       "the first link": (-c1 - c2 + 2.0) / 4.0,
                       "the height is not shifted and scaled to [0, 1]": -c1 - (c1 * c2 - s1 * s2)})
    print(f"check_tip_height_reward: correct on {n_cases} random states")
