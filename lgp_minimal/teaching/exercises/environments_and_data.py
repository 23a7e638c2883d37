"""Checkers of the environment and data exercises (Sections 5.1, 5.2,
exercises/05_1_environments_and_data_exercises.ipynb): ``check_stack_frames``,
``check_cartpole_reward``."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ...data import stack_frames
from ...envs import cartpole_reward
from .compare import DT, CheckFailed, call_student, compare


def _as_float_tensor(name, value):
    if isinstance(value, torch.Tensor):
        return value
    try:
        return torch.as_tensor(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        raise CheckFailed(f"{name} should be a numpy array, got {type(value).__name__}")


def check_stack_frames(student_stack: Callable, n_cases: int = 10, seed: int = 3) -> None:
    """Check ``student_stack(frames (T + 2, H, W, 3) uint8) -> (T + 1, 6, H, W)`` in [0, 1]."""
    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        T, H, W = (int(v) for v in rng.integers(1, 6, 3))
        frames = rng.integers(0, 256, (T + 2, H, W, 3), dtype=np.uint8)
        expected = torch.as_tensor(stack_frames(frames / 255.0), dtype=DT)
        f = frames / 255.0
        swapped = np.concatenate([np.moveaxis(f[:-1], -1, 1), np.moveaxis(f[1:], -1, 1)], 1)
        diagnoses = {"the frames are in the wrong order (o_t = [i_t, i_(t-1)]: the current frame first)":
                     torch.as_tensor(swapped),
                     "the frames are not scaled to [0, 1] (divide by 255)": expected * 255}
        got = call_student(student_stack, frames)
        compare("stack_frames(frames)", _as_float_tensor("stack_frames(frames)", got), expected,
                f"frames of shape {frames.shape}", rtol=1e-6, atol=1e-6, diagnoses=diagnoses)
    print(f"check_stack_frames: correct on {n_cases} random frame sequences")


def check_cartpole_reward(student_reward: Callable, n_cases: int = 200, seed: int = 4) -> None:
    """Check ``student_reward(x, theta, theta_dot, u)`` (numpy arrays) against the DM-Control reward."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([[0.0, 2.0, 0.0, 0.0, 0.0], rng.uniform(-2.2, 2.2, n_cases)])
    theta = np.concatenate([[0.0, 0.0, np.pi, 0.0, 0.0], rng.uniform(-4, 4, n_cases)])
    theta_dot = np.concatenate([[0.0, 0.0, 0.0, 5.0, 0.0], rng.uniform(-10, 10, n_cases)])
    u = np.concatenate([[0.0, 0.0, 0.0, 0.0, 1.0], rng.uniform(-1, 1, n_cases)])
    expected = torch.as_tensor(cartpole_reward(x, theta, theta_dot, u))
    up = (np.cos(theta) + 1) / 2
    rest = cartpole_reward(x, 0.0 * theta, theta_dot, u)
    diagnoses = {"upright is cos(theta) instead of (cos(theta) + 1) / 2":
                 torch.as_tensor(np.cos(theta) * rest),
                 "the control factor uses the force 10 u instead of u = force / 10":
                 torch.as_tensor(cartpole_reward(x, theta, theta_dot, 10 * u)),
                 "a factor is missing its (1 + ...) / 2 or (4 + ...) / 5 averaging":
                 torch.as_tensor(up * 0.1 ** ((x / 2) ** 2) * (1 - u**2) * 0.1 ** ((theta_dot / 5) ** 2))}
    got = call_student(student_reward, x, theta, theta_dot, u)
    compare("cartpole_reward(x, theta, theta_dot, u)", _as_float_tensor("the reward", got), expected,
            f"{len(x)} states (the first five: at rest upright, x at the margin 2, hanging, "
            f"theta_dot at the margin 5, full control)", rtol=1e-7, atol=1e-10, diagnoses=diagnoses)
    print(f"check_cartpole_reward: correct on {len(x)} states")
