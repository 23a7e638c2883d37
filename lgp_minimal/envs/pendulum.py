"""Pendulum: gymnasium Pendulum-v1's physics and reward with 64 x 64 frames (Sections 5.1, 5.2).

Semi-implicit Euler, dt 0.05, g 10, l 1, torque in [-2, 2], velocity clipped to +-8, reward
computed before the step; frames without the action arrow (Section 5.1). Variants of Section
5.9: ``mass``, ``invert_actions`` (apply -u) and a viscous ``friction`` (torque
u - friction * theta_dot). Physical state [theta, theta_dot] (theta = 0 upright); observed
encoding [cos theta, sin theta, theta_dot].
"""
from __future__ import annotations

import math

import numpy as np
import torch
from gymnasium import spaces

from ..rendering import render_pendulum
from .frame_env import FrameEnv, angle_normalize, positive, scalar_action


def pendulum_reward(theta, theta_dot, u):
    """Pendulum-v1: -(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2), u the clipped torque."""
    return -(angle_normalize(theta) ** 2 + 0.1 * theta_dot**2 + 0.001 * u**2)


def torch_angle_normalize(theta: torch.Tensor) -> torch.Tensor:
    """``angle_normalize`` in torch."""
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


class PendulumEnv(FrameEnv):
    """Gymnasium Pendulum-v1 physics and reward; frames without the action arrow."""

    env_id = "lgp/Pendulum-v0"
    starts = ("uniform", "hanging")
    task_start = "hanging"                 # Section 5.8: swing up from hanging at rest
    state_size, observed_size = 2, 3
    latent_dim = 3                         # Section 5.5
    action_repeat = 1                      # Section 5.7.2
    joint_autoencoder = "AE"               # Section 5.7.1
    max_speed, max_torque, dt, l = 8.0, 2.0, 0.05, 1.0

    def __init__(self, render_mode=None, mass=1.0, invert_actions=False, friction=0.0, g=10.0,
                 frame_size=64):
        super().__init__(render_mode, frame_size)
        self.m = positive("mass", mass)
        self.g = positive("g", g)
        if not (math.isfinite(friction) and friction >= 0):
            raise ValueError(f"friction must be >= 0, got {friction!r}")
        self.friction, self.invert_actions = float(friction), bool(invert_actions)
        self.action_space = spaces.Box(-self.max_torque, self.max_torque, (1,), np.float32)
        high = np.array([1.0, 1.0, self.max_speed], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        """Start "uniform" over [0, 2 pi) x [-8, 8] (Section 5.2, default), "hanging" at rest
        (theta = pi, both coordinates +- U(0.05); Section 5.8), or options={"state": [th, thdot]}."""
        super().reset(seed=seed)
        start = self._start(options)
        if isinstance(start, np.ndarray):
            self.state = start
        elif start == "uniform":
            self.state = np.array([self.np_random.uniform(0, 2 * np.pi),
                                   self.np_random.uniform(-self.max_speed, self.max_speed)])
        else:
            self.state = np.array([np.pi, 0.0]) + self.np_random.uniform(-0.05, 0.05, 2)
        return self.observe(self.state), {}

    @staticmethod
    def observe(state):
        """(..., 2) [theta, theta_dot] -> (..., 3) [cos theta, sin theta, theta_dot] float32."""
        state = np.asarray(state)
        return np.stack([np.cos(state[..., 0]), np.sin(state[..., 0]), state[..., 1]], -1).astype(np.float32)

    @staticmethod
    def unobserve(obs):
        """(..., 3) [cos, sin, theta_dot] -> (..., 2) [theta, theta_dot] (theta in (-pi, pi])."""
        obs = np.asarray(obs, dtype=np.float64)
        return np.stack([np.arctan2(obs[..., 1], obs[..., 0]), obs[..., 2]], -1)

    def step(self, action):
        u = scalar_action(action, self.action_space)
        if self.invert_actions:
            u = -u
        u = float(np.clip(u, -self.max_torque, self.max_torque))
        th, thdot = self.state
        reward = pendulum_reward(th, thdot, u)                 # before the step, as Pendulum-v1
        torque = u - self.friction * thdot
        g, m, l, dt = self.g, self.m, self.l, self.dt
        newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * torque) * dt
        newthdot = np.clip(newthdot, -self.max_speed, self.max_speed)
        newth = th + newthdot * dt
        self.state = np.array([newth, newthdot])
        return self.observe(self.state), float(reward), False, False, {}

    def render_states(self, states) -> np.ndarray:
        """Frames (B, H, W, 3) uint8 of physical states (B, 2)."""
        return render_pendulum(np.asarray(states)[..., 0], self.frame_size)

    def model_step(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """``step``'s equations on observed states (B, 3) and actions (B, 1)."""
        u = a[:, 0]
        if self.invert_actions:
            u = -u
        u = u.clamp(-self.max_torque, self.max_torque)
        th, thdot = torch.atan2(s[:, 1], s[:, 0]), s[:, 2]
        torque = u - self.friction * thdot
        thdot = thdot + (3 * self.g / (2 * self.l) * torch.sin(th) + 3.0 / (self.m * self.l**2) * torque) * self.dt
        thdot = thdot.clamp(-self.max_speed, self.max_speed)
        th = th + thdot * self.dt
        return torch.stack([th.cos(), th.sin(), thdot], -1)

    def model_reward(self, states, actions) -> torch.Tensor:
        """``pendulum_reward`` on observed states (..., 3) and actions (..., 1)."""
        s, u = torch.as_tensor(states), torch.as_tensor(actions)[..., 0]
        u = (-u if self.invert_actions else u).clamp(-self.max_torque, self.max_torque)
        th = torch_angle_normalize(torch.atan2(s[..., 1], s[..., 0]))
        return -(th**2 + 0.1 * s[..., 2] ** 2 + 0.001 * u**2)

    def goal_angle(self, states) -> np.ndarray:
        """Degrees from upright of physical states (..., 2), wrapped to (-180, 180]."""
        return np.degrees(np.angle(np.exp(1j * np.asarray(states)[..., 0])))

    def rest_states(self, degrees) -> np.ndarray:
        """[theta, 0] at ``degrees`` (n,) from upright: (n, 2)."""
        angles = np.radians(np.asarray(degrees, dtype=float))
        return np.stack([angles, np.zeros_like(angles)], -1)
