"""Pendulum and a continuous CartPole as gymnasium environments, with 64x64 frames (Section 5.1).

Importing this module registers ``lgp/Pendulum-v0`` and ``lgp/CartPole-v0`` with gymnasium.

- Pendulum: gymnasium Pendulum-v1's physics and reward (semi-implicit Euler, dt 0.05, g 10,
  l 1, torque in [-2, 2], velocity clipped to +-8, reward computed before the step), frames
  without the action arrow (Section 5.1). Variants of Section 5.9: ``mass``, ``invert_actions``
  (apply -u), and a viscous ``friction`` (torque u - friction * theta_dot).
- CartPole: gymnasium CartPole-v1's physics (Euler, tau 0.02) with a continuous force in
  [-10, 10], no termination, the DM-Control smooth reward, a wider pole. The track is bounded by
  inelastic walls at |x| = ``x_limit`` = 2.2 m, where the cart box meets the frame edge: a step
  that would cross a wall puts the cart at the wall with zero cart velocity (the pole keeps its
  angular state). Inside the walls the physics is CartPole-v1's. ``x_limit=None`` removes the
  walls (the thesis's unbounded track, on which the cart can leave the picture).

Both keep the physical state in ``env.unwrapped.state`` ([theta, theta_dot] and
[x, x_dot, theta, theta_dot]) and render it with :mod:`lgp_minimal.rendering`.
Rewards belong to (state t, action t): both are computed from the state before the step (for the
CartPole this differs from DM-Control, which scores the state after its physics step).
"""
from __future__ import annotations

import math

import gymnasium
import numpy as np
from gymnasium import spaces

from .rendering import render_cartpole, render_pendulum


def angle_normalize(theta):
    """Map angles to [-pi, pi)."""
    return ((theta + np.pi) % (2 * np.pi)) - np.pi


def pendulum_reward(theta, theta_dot, u):
    """Pendulum-v1: -(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2), u the clipped torque."""
    return -(angle_normalize(theta) ** 2 + 0.1 * theta_dot**2 + 0.001 * u**2)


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


def _scalar_action(action, space: spaces.Box) -> float:
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.size != 1:
        raise ValueError(f"action must be a single number (shape (1,)), got shape {np.shape(action)}")
    if not np.isfinite(a[0]):
        raise ValueError(f"action is {a[0]}; actions must be finite numbers in "
                         f"[{space.low[0]}, {space.high[0]}]")
    return float(a[0])


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


class _FrameEnv(gymnasium.Env):
    """Shared plumbing: render modes, frame size, start options."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    starts: tuple[str, ...] = ()

    def __init__(self, render_mode, frame_size):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not (isinstance(frame_size, int) and frame_size >= 8):
            raise ValueError(f"frame_size must be an integer >= 8, got {frame_size!r}")
        self.render_mode, self.frame_size = render_mode, frame_size
        self.state = None

    def _start(self, options) -> str | np.ndarray:
        options = options or {}
        if "state" in options:
            state = np.asarray(options["state"], dtype=np.float64)
            if state.shape != (self.state_size,) or not np.isfinite(state).all():
                raise ValueError(f"options['state'] must be {self.state_size} finite numbers, got {state}")
            return state
        start = options.get("start", self.starts[0])
        if start not in self.starts:
            raise ValueError(f"unknown start {start!r}; choose one of {self.starts} or pass "
                             f"options={{'state': [...]}}")
        return start

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.render_states(self.state[None])[0]


class PendulumEnv(_FrameEnv):
    """Gymnasium Pendulum-v1 physics and reward; frames without the action arrow."""

    starts = ("uniform", "hanging")
    state_size = 2
    max_speed, max_torque, dt, l = 8.0, 2.0, 0.05, 1.0

    def __init__(self, render_mode=None, mass=1.0, invert_actions=False, friction=0.0, g=10.0,
                 frame_size=64):
        super().__init__(render_mode, frame_size)
        self.m = _positive("mass", mass)
        self.g = _positive("g", g)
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

    def render_observed(self, obs) -> np.ndarray:
        """Frames (B, H, W, 3) of observation-encoded states (B, 3), e.g. a model's predictions."""
        return self.render_states(self.unobserve(obs))

    def step(self, action):
        u = _scalar_action(action, self.action_space)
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


class CartPoleEnv(_FrameEnv):
    """Gymnasium CartPole-v1 physics with a continuous force, walls, the DM-Control reward."""

    starts = ("upright", "hanging")
    state_size = 4
    gravity, masscart, tau, force_mag = 9.8, 1.0, 0.02, 10.0

    def __init__(self, render_mode=None, masspole=0.1, length=0.5, invert_actions=False,
                 pole_width=0.2, frame_size=64, x_limit: float | None = 2.2):
        super().__init__(render_mode, frame_size)
        self.x_limit = None if x_limit is None else _positive("x_limit", x_limit)
        self.masspole = _positive("masspole", masspole)
        self.length = _positive("length", length)          # half the pole's length, as gymnasium
        self.pole_width = _positive("pole_width", pole_width)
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

    def render_observed(self, obs) -> np.ndarray:
        """Frames (B, H, W, 3) of observation-encoded states (B, 5), e.g. a model's predictions."""
        return self.render_states(self.unobserve(obs))

    def step(self, action):
        force = float(np.clip(_scalar_action(action, self.action_space), -self.force_mag, self.force_mag))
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


ENV_IDS = {"lgp/Pendulum-v0": PendulumEnv, "lgp/CartPole-v0": CartPoleEnv}
for _env_id, _cls in ENV_IDS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(id=_env_id, entry_point=f"{__name__}:{_cls.__name__}")
