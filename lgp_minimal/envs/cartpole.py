"""CartPole: gymnasium CartPole-v1's physics with a continuous force, walls and the DM-Control
smooth reward, 64 x 64 frames with a wider pole (Sections 5.1, 5.2).

Euler, tau 0.02, force in [-10, 10], no termination. The track is bounded by inelastic walls at
|x| = ``x_limit`` = 2.2 m, where the cart box meets the frame edge: a step that would cross a wall
puts the cart at the wall with zero cart velocity (the pole keeps its angular state). Inside the
walls the physics is CartPole-v1's. ``x_limit=None`` removes the walls (the thesis's unbounded
track, on which the cart can leave the picture). The reward is computed from the state before the
step (DM-Control scores the state after its physics step). Physical state [x, x_dot, theta,
theta_dot] (theta = 0 upright); observed encoding [x, x_dot, cos theta, sin theta, theta_dot].
"""
from __future__ import annotations

import math

import numpy as np
import torch
from gymnasium import spaces

from ..rendering import render_cartpole
from .frame_env import FrameEnv, angle_normalize, positive, scalar_action


def cartpole_reward(x, theta, theta_dot, u):
    """DM-Control cartpole smooth reward: upright * centered * small_control * small_velocity.

    u = force / 10 in [-1, 1]. With DM-Control's tolerance functions written out:
    upright = (cos theta + 1) / 2; centered = (1 + 0.1^((x / 2)^2)) / 2 (Gaussian, margin 2);
    small_control = (4 + max(1 - u^2, 0)) / 5 (quadratic, margin 1, 0 at the margin);
    small_velocity = (1 + 0.1^((theta_dot / 5)^2)) / 2 (Gaussian, margin 5). The cart velocity
    is not used. Vectorised over numpy arrays.
    """
    upright = (np.cos(theta) + 1.0) / 2.0
    centered = (1.0 + 0.1 ** ((x / 2.0) ** 2)) / 2.0
    small_control = (4.0 + np.where(np.abs(u) < 1.0, 1.0 - u**2, 0.0)) / 5.0
    small_velocity = (1.0 + 0.1 ** ((theta_dot / 5.0) ** 2)) / 2.0
    return upright * centered * small_control * small_velocity


class CartPoleEnv(FrameEnv):
    """Gymnasium CartPole-v1 physics with a continuous force, walls, the DM-Control reward."""

    env_id = "lgp/CartPole-v0"
    starts = ("upright", "hanging")
    task_start = "hanging"                 # Section 5.8: swing up
    state_size, observed_size = 4, 5
    latent_dim = 5                         # Section 5.5
    action_repeat = 3                      # Section 5.7.2
    joint_autoencoder = "VAE"              # Section 5.7.1
    # a model on physical states needs no frames, so it gets the thesis's unbounded track: a wall
    # is a discontinuity no smooth GP predicts (chapter 5.6)
    states_kwargs = {"x_limit": None}
    gravity, masscart, tau, force_mag = 9.8, 1.0, 0.02, 10.0

    def __init__(self, render_mode=None, masspole=0.1, length=0.5, invert_actions=False,
                 pole_width=0.2, frame_size=64, x_limit: float | None = 2.2):
        super().__init__(render_mode, frame_size)
        self.x_limit = None if x_limit is None else positive("x_limit", x_limit)
        self.masspole = positive("masspole", masspole)
        self.length = positive("length", length)           # half the pole's length, as gymnasium
        self.pole_width = positive("pole_width", pole_width)
        self.invert_actions = bool(invert_actions)
        self.total_mass = self.masspole + self.masscart
        self.polemass_length = self.masspole * self.length
        self.action_space = spaces.Box(-self.force_mag, self.force_mag, (1,), np.float32)
        high = np.array([self.x_limit or np.inf, np.inf, 1.0, 1.0, np.inf], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        """Start "upright" (every coordinate U(-0.05, 0.05), Section 5.2, default), "hanging"
        (theta = pi plus the same noise), or options={"state": [x, x_dot, theta, theta_dot]}."""
        super().reset(seed=seed)
        start = self._start(options)
        if isinstance(start, np.ndarray):
            self.state = start
        else:
            self.state = self.np_random.uniform(-0.05, 0.05, 4)
            if start == "hanging":
                self.state[2] += np.pi
        return self.observe(self.state), {}

    @staticmethod
    def observe(state):
        """(..., 4) [x, x_dot, theta, theta_dot] -> (..., 5) [x, x_dot, cos, sin, theta_dot] float32."""
        s = np.asarray(state)
        return np.stack([s[..., 0], s[..., 1], np.cos(s[..., 2]), np.sin(s[..., 2]), s[..., 3]],
                        -1).astype(np.float32)

    @staticmethod
    def unobserve(obs):
        """(..., 5) [x, x_dot, cos, sin, theta_dot] -> (..., 4) [x, x_dot, theta, theta_dot]."""
        o = np.asarray(obs, dtype=np.float64)
        return np.stack([o[..., 0], o[..., 1], np.arctan2(o[..., 3], o[..., 2]), o[..., 4]], -1)

    def step(self, action):
        force = float(np.clip(scalar_action(action, self.action_space), -self.force_mag, self.force_mag))
        if self.invert_actions:
            force = -force
        x, x_dot, theta, theta_dot = self.state
        reward = cartpole_reward(x, theta, theta_dot, force / self.force_mag)
        # CartPole-v1's equations of motion and its "euler" integrator
        costheta, sintheta = np.cos(theta), np.sin(theta)
        temp = (force + self.polemass_length * np.square(theta_dot) * sintheta) / self.total_mass
        thetaacc = (self.gravity * sintheta - costheta * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * np.square(costheta) / self.total_mass))
        xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass
        x = x + self.tau * x_dot
        x_dot = x_dot + self.tau * xacc
        theta = theta + self.tau * theta_dot
        theta_dot = theta_dot + self.tau * thetaacc
        if self.x_limit is not None and abs(x) > self.x_limit:  # inelastic wall
            x, x_dot = math.copysign(self.x_limit, x), 0.0
        self.state = np.array([x, x_dot, theta, theta_dot], dtype=np.float64)
        return self.observe(self.state), float(reward), False, False, {}

    def render_states(self, states) -> np.ndarray:
        """Frames (B, H, W, 3) uint8 of physical states (B, 4)."""
        states = np.asarray(states)
        return render_cartpole(states[..., 0], states[..., 2], self.frame_size, self.pole_width)

    def model_step(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """``step``'s equations (walls included) on observed states (B, 5) and actions (B, 1)."""
        force = a[:, 0].clamp(-self.force_mag, self.force_mag)
        if self.invert_actions:
            force = -force
        x, x_dot, th, th_dot = s[:, 0], s[:, 1], torch.atan2(s[:, 3], s[:, 2]), s[:, 4]
        cos, sin = th.cos(), th.sin()
        temp = (force + self.polemass_length * th_dot**2 * sin) / self.total_mass
        thacc = (self.gravity * sin - cos * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * cos**2 / self.total_mass))
        xacc = temp - self.polemass_length * thacc * cos / self.total_mass
        x, x_dot = x + self.tau * x_dot, x_dot + self.tau * xacc
        th, th_dot = th + self.tau * th_dot, th_dot + self.tau * thacc
        if self.x_limit is not None:                                        # inelastic walls
            hit = x.abs() > self.x_limit
            x = torch.where(hit, x.clamp(-self.x_limit, self.x_limit), x)
            x_dot = torch.where(hit, torch.zeros_like(x_dot), x_dot)
        return torch.stack([x, x_dot, th.cos(), th.sin(), th_dot], -1)

    def model_reward(self, states, actions) -> torch.Tensor:
        """``cartpole_reward`` on observed states (..., 5) and actions (..., 1)."""
        s, a = torch.as_tensor(states), torch.as_tensor(actions)[..., 0]
        u = a.clamp(-self.force_mag, self.force_mag) / self.force_mag
        upright = (s[..., 2] + 1.0) / 2.0                                   # (cos theta + 1) / 2
        centered = (1.0 + 0.1 ** ((s[..., 0] / 2.0) ** 2)) / 2.0
        small_control = (4.0 + (1.0 - u**2).clamp(min=0.0)) / 5.0
        small_velocity = (1.0 + 0.1 ** ((s[..., 4] / 5.0) ** 2)) / 2.0
        return upright * centered * small_control * small_velocity

    def goal_angle(self, states) -> np.ndarray:
        """Degrees of the pole from upright of physical states (..., 4), wrapped to (-180, 180]."""
        return np.degrees(np.angle(np.exp(1j * np.asarray(states)[..., 2])))

    def rest_states(self, degrees) -> np.ndarray:
        """The cart at rest in the middle, the pole at ``degrees`` (n,) from upright: (n, 4)."""
        angles = np.radians(np.asarray(degrees, dtype=float))
        zeros = np.zeros_like(angles)
        return np.stack([zeros, zeros, angles, zeros], -1)
