"""Acrobot: gymnasium Acrobot-v1's physics with a continuous torque, a dense swing-up reward and
64 x 64 frames (beyond the thesis: the book's third system).

Two links of length 1 and mass 1 hang from a fixed pivot; the torque acts at the joint between
them (the "elbow"), the pivot is passive. The equations are Acrobot-v1's ("book" dynamics of
Sutton and Barto, integrated by one step of RK4 over dt = 0.2 s, angles wrapped to [-pi, pi],
velocities clipped to +-4 pi and +-9 pi), with a continuous torque u in [-2, 2] instead of
Acrobot-v1's three choices {-1, 0, 1}: with those three torques it is Acrobot-v1 step for step
(``tests/test_envs.py``). The bound is twice Acrobot-v1's: with |u| <= 1, the book's CEM planner
on the simulator itself (its ``cpu`` sizes, 100 steps from hanging) did not bring the arm within
30 degrees of upright in our trials, so nothing learned could be judged against a swing-up.
No termination.

The reward is DM-Control's acrobot swing-up reward, the tolerance of the distance d of the tip to
the target straight above the pivot at the arm's full reach (target radius 0.2, Gaussian,
0.1 at the margin): 1 for d <= 0.2, else 0.1^(((d - 0.2) / margin)^2). DM-Control's dense task
uses margin 1, at which the hanging acrobot (d = 4) scores 0.1^14.4 ~ 4e-15; here the margin is
2, the length of the two links: hanging scores 0.1^3.6 ~ 2.5e-4, the arm straight out sideways
0.02, upright 1. In our trials of the simulator's own CEM planner from hanging, margin 2 gave
higher returns than margin 1 even when both were scored with margin 1; a margin of 4 rewards the
folded arm (tip at the pivot's height) with 0.63 per step, and the planner stopped there.

Physical state [theta1, theta2, theta1_dot, theta2_dot] (theta1 = 0: the first link hangs down;
theta2: the second link relative to the first); observed encoding gymnasium's [cos theta1,
sin theta1, cos theta2, sin theta2, theta1_dot, theta2_dot].
"""
from __future__ import annotations

import math

import numpy as np
import torch
from gymnasium import spaces

from ..rendering import render_acrobot
from .frame_env import FrameEnv, angle_normalize, positive, scalar_action

TARGET_RADIUS = 0.2               # DM-Control acrobot
REWARD_MARGIN = 2.0               # DM-Control's dense swing-up: 1 (see the module docstring)


def tolerance_reward(distance, margin: float = REWARD_MARGIN):
    """DM-Control's ``tolerance(d, bounds=(0, 0.2), margin, sigmoid="gaussian")``, 0.1 at the margin
    (numpy arrays or torch tensors)."""
    return 0.1 ** (((distance - TARGET_RADIUS).clip(min=0.0) / margin) ** 2)


def tip_position(cos1, sin1, cos12, sin12, l1=1.0, l2=1.0):
    """(x, y) of the second link's end, the pivot at the origin, y up (cos12 = cos(theta1 + theta2))."""
    return l1 * sin1 + l2 * sin12, -l1 * cos1 - l2 * cos12


def observed_tip(states, l1=1.0, l2=1.0):
    """(x, y) of the tip from observed states (..., 6) [cos theta1, sin theta1, cos theta2,
    sin theta2, ...], by the angle-sum identities (no angle recovered)."""
    c1, s1, c2, s2 = states[..., 0], states[..., 1], states[..., 2], states[..., 3]
    return tip_position(c1, s1, c1 * c2 - s1 * s2, s1 * c2 + c1 * s2, l1, l2)


def acrobot_reward(theta1, theta2, l1=1.0, l2=1.0, margin: float = REWARD_MARGIN):
    """The swing-up reward of physical angles (numpy): ``tolerance_reward`` of the tip's distance
    to (0, l1 + l2)."""
    x, y = tip_position(np.cos(theta1), np.sin(theta1), np.cos(theta1 + theta2), np.sin(theta1 + theta2), l1, l2)
    return tolerance_reward(np.hypot(x, y - (l1 + l2)), margin)


class AcrobotEnv(FrameEnv):
    """Gymnasium Acrobot-v1 physics with a continuous torque in [-2, 2]; DM-Control's swing-up reward.

    ``mass_1``, ``mass_2``: the links' masses (1, 1 in Acrobot-v1); ``invert_actions``: apply -u.
    A subclass that changes a class attribute (e.g. ``link_mass_2 = 2.0``) and has its own
    ``env_id`` is a new system for ``lgp_minimal.envs.register``.
    """

    env_id = "lgp/Acrobot-v0"
    starts = ("uniform", "hanging")
    task_start = "hanging"
    state_size, observed_size = 4, 6
    latent_dim = 6                          # as many as the observed encoding, as for the others
    action_repeat = 1
    joint_autoencoder = "AE"
    dt, g = 0.2, 9.8
    link_length_1 = link_length_2 = 1.0
    link_mass_1 = link_mass_2 = 1.0
    link_com_1 = link_com_2 = 0.5           # centre of mass along each link
    link_moi = 1.0                          # both links' moment of inertia
    max_vel_1, max_vel_2 = 4 * math.pi, 9 * math.pi
    max_torque = 2.0                        # Acrobot-v1: 1 (see the module docstring)
    # CEM's first samples across the torque range, a warm start from the last plan and a 6 s
    # look-ahead: of the settings experiments/acrobot_planner.py compares, the one whose simulator
    # agent holds the arm up in every episode with the highest return (its record: chapter 6.3)
    planner = {"initial_std": max_torque, "warm_start": True, "horizon": 30}

    def __init__(self, render_mode=None, mass_1=None, mass_2=None, invert_actions=False, frame_size=64):
        super().__init__(render_mode, frame_size)
        self.m1 = self.link_mass_1 if mass_1 is None else positive("mass_1", mass_1)
        self.m2 = self.link_mass_2 if mass_2 is None else positive("mass_2", mass_2)
        self.invert_actions = bool(invert_actions)
        self.action_space = spaces.Box(-self.max_torque, self.max_torque, (1,), np.float32)
        high = np.array([1.0, 1.0, 1.0, 1.0, self.max_vel_1, self.max_vel_2], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        """Start "uniform" (both angles U[-pi, pi), velocities uniform within half their limits,
        which covers a swing-up's; the random rollouts' start, default), "hanging" (Acrobot-v1's reset: every
        coordinate U(-0.1, 0.1)), or options={"state": [theta1, theta2, theta1_dot, theta2_dot]}."""
        super().reset(seed=seed)
        start = self._start(options)
        if isinstance(start, np.ndarray):
            self.state = start
        elif start == "uniform":
            half = np.array([np.pi, np.pi, self.max_vel_1 / 2, self.max_vel_2 / 2])
            self.state = self.np_random.uniform(-half, half)
        else:
            self.state = self.np_random.uniform(-0.1, 0.1, 4)
        return self.observe(self.state), {}

    @staticmethod
    def observe(state):
        """(..., 4) [theta1, theta2, theta1_dot, theta2_dot] -> (..., 6) [cos theta1, sin theta1,
        cos theta2, sin theta2, theta1_dot, theta2_dot] float32 (Acrobot-v1's observation)."""
        s = np.asarray(state)
        return np.stack([np.cos(s[..., 0]), np.sin(s[..., 0]), np.cos(s[..., 1]), np.sin(s[..., 1]),
                         s[..., 2], s[..., 3]], -1).astype(np.float32)

    @staticmethod
    def unobserve(obs):
        """(..., 6) observed -> (..., 4) [theta1, theta2, theta1_dot, theta2_dot] (angles in (-pi, pi])."""
        o = np.asarray(obs, dtype=np.float64)
        return np.stack([np.arctan2(o[..., 1], o[..., 0]), np.arctan2(o[..., 3], o[..., 2]),
                         o[..., 4], o[..., 5]], -1)

    def _torque(self, u):
        u = -u if self.invert_actions else u
        return u.clamp(-self.max_torque, self.max_torque) if isinstance(u, torch.Tensor) else \
            float(np.clip(u, -self.max_torque, self.max_torque))

    def _derivatives(self, th1, th2, dth1, dth2, torque, lib):
        """Acrobot-v1's ``_dsdt`` ("book" dynamics): (dtheta1, dtheta2, ddtheta1, ddtheta2)."""
        m1, m2, l1 = self.m1, self.m2, self.link_length_1
        lc1, lc2, I1, I2, g = self.link_com_1, self.link_com_2, self.link_moi, self.link_moi, self.g
        d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * lib.cos(th2)) + I1 + I2
        d2 = m2 * (lc2**2 + l1 * lc2 * lib.cos(th2)) + I2
        phi2 = m2 * lc2 * g * lib.cos(th1 + th2 - math.pi / 2.0)
        phi1 = (-m2 * l1 * lc2 * dth2**2 * lib.sin(th2) - 2 * m2 * l1 * lc2 * dth2 * dth1 * lib.sin(th2)
                + (m1 * lc1 + m2 * l1) * g * lib.cos(th1 - math.pi / 2) + phi2)
        ddth2 = (torque + d2 / d1 * phi1 - m2 * l1 * lc2 * dth1**2 * lib.sin(th2) - phi2) / (
            m2 * lc2**2 + I2 - d2**2 / d1)
        ddth1 = -(d2 * ddth2 + phi1) / d1
        return dth1, dth2, ddth1, ddth2

    def _rk4(self, state, torque, lib):
        """One RK4 step of dt over the four coordinates (Acrobot-v1's ``rk4`` over [0, dt])."""
        f = lambda y: self._derivatives(*y, torque, lib)
        h = self.dt
        k1 = f(state)
        k2 = f([y + h / 2.0 * k for y, k in zip(state, k1)])
        k3 = f([y + h / 2.0 * k for y, k in zip(state, k2)])
        k4 = f([y + h * k for y, k in zip(state, k3)])
        return [y + h / 6.0 * (a + 2 * b + 2 * c + d) for y, a, b, c, d in zip(state, k1, k2, k3, k4)]

    def step(self, action):
        torque = self._torque(scalar_action(action, self.action_space))
        th1, th2, dth1, dth2 = self.state
        reward = acrobot_reward(th1, th2, self.link_length_1, self.link_length_2)   # before the step
        th1, th2, dth1, dth2 = self._rk4([th1, th2, dth1, dth2], torque, np)
        self.state = np.array([_wrap(th1), _wrap(th2), np.clip(dth1, -self.max_vel_1, self.max_vel_1),
                               np.clip(dth2, -self.max_vel_2, self.max_vel_2)], dtype=np.float64)
        return self.observe(self.state), float(reward), False, False, {}

    def render_states(self, states) -> np.ndarray:
        """Frames (B, H, W, 3) uint8 of physical states (B, 4)."""
        s = np.asarray(states)
        return render_acrobot(s[..., 0], s[..., 1], self.frame_size, self.link_length_1, self.link_length_2)

    def model_step(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """``step``'s equations on observed states (B, 6) and actions (B, 1)."""
        state = [torch.atan2(s[:, 1], s[:, 0]), torch.atan2(s[:, 3], s[:, 2]), s[:, 4], s[:, 5]]
        th1, th2, dth1, dth2 = self._rk4(state, self._torque(a[:, 0]), torch)
        return torch.stack([th1.cos(), th1.sin(), th2.cos(), th2.sin(),
                            dth1.clamp(-self.max_vel_1, self.max_vel_1),
                            dth2.clamp(-self.max_vel_2, self.max_vel_2)], -1)

    def model_reward(self, states, actions) -> torch.Tensor:
        """``acrobot_reward`` on observed states (..., 6) (the action does not enter)."""
        x, y = observed_tip(torch.as_tensor(states), self.link_length_1, self.link_length_2)
        reach = self.link_length_1 + self.link_length_2
        return tolerance_reward(torch.sqrt(x**2 + (y - reach) ** 2))

    def goal_angle(self, states) -> np.ndarray:
        """Signed degrees from upright of the link farther from it, of physical states (..., 4)."""
        s = np.asarray(states)
        first = angle_normalize(s[..., 0] - np.pi)                  # link 1's direction from upright
        second = angle_normalize(s[..., 0] + s[..., 1] - np.pi)     # link 2's
        return np.degrees(np.where(np.abs(first) >= np.abs(second), first, second))

    def rest_states(self, degrees) -> np.ndarray:
        """The arm straight, at rest, tilted by ``degrees`` (n,) from upright: (n, 4)."""
        angles = np.radians(np.asarray(degrees, dtype=float))
        zeros = np.zeros_like(angles)
        return np.stack([np.pi + angles, zeros, zeros, zeros], -1)


def _wrap(theta: float) -> float:
    """Acrobot-v1's ``wrap(theta, -pi, pi)`` (steps of 2 pi until inside [-pi, pi])."""
    while theta > math.pi:
        theta -= 2 * math.pi
    while theta < -math.pi:
        theta += 2 * math.pi
    return theta
