"""The environments' own physics and rewards as batched torch models on the observed state encoding.

Planning on the true dynamics is the reference of Table 5.4 ("CEM on the true dynamics, about
-330 from the hanging start"): the same CEM and MPC loop as for the learned models, with the
model replaced by the simulator. ``TrueDynamics(env).predict_mean(states, actions)`` steps B
states at once with the equations of ``envs.PendulumEnv.step`` / ``envs.CartPoleEnv.step``
(including the environment's mass, inverted actions, friction and walls), in the encoding the GP
dynamics models use: Pendulum [cos theta, sin theta, theta_dot], CartPole [x, x_dot, cos theta,
sin theta, theta_dot]. ``observed_reward(env)`` is the reward of (state t, action t) in the same
encoding, so any model in that encoding can be scored with the true reward.

Thesis: Sections 5.1, 5.8. The physics are gymnasium's Pendulum-v1 and CartPole-v1 (``envs``).
"""
from __future__ import annotations

import math

import torch

from .envs import CartPoleEnv, PendulumEnv


def _unwrap(env):
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, (PendulumEnv, CartPoleEnv)):
        raise TypeError(f"env must be an lgp Pendulum or CartPole environment, got {type(base).__name__}")
    return base


def _angle_normalize(theta: torch.Tensor) -> torch.Tensor:
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


class TrueDynamics:
    """The simulator of ``env`` as a deterministic model: ``predict_mean`` (B, S), (B, A) -> (B, S).

    ``action_repeat``: environment steps per model step, each with the same action (the time
    step of the CartPole models of Section 5.7.2 is 3)."""

    def __init__(self, env, action_repeat: int = 1):
        self.env = _unwrap(env)
        if not (isinstance(action_repeat, int) and action_repeat >= 1):
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        self.action_repeat = action_repeat
        self.state_dim = 3 if isinstance(self.env, PendulumEnv) else 5
        self.action_dim = 1

    def belief(self, observed_states, frames=None) -> torch.Tensor:
        """The observed states (T, S) as the model's states, float64 (``control.mpc_episode``)."""
        return torch.as_tensor(observed_states, dtype=torch.float64)

    def predict_mean(self, states, actions, dtype: torch.dtype | None = None) -> torch.Tensor:
        s = torch.as_tensor(states, dtype=dtype or torch.float64)
        a = torch.as_tensor(actions, dtype=s.dtype)
        if s.dim() != 2 or s.shape[-1] != self.state_dim or a.shape != (s.shape[0], 1):
            raise ValueError(f"states must be (B, {self.state_dim}) and actions (B, 1); got "
                             f"{tuple(s.shape)} and {tuple(a.shape)}")
        for _ in range(self.action_repeat):
            s = self._step(s, a)
        return s

    def _step(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        e = self.env
        u = a[:, 0]
        if isinstance(e, PendulumEnv):
            if e.invert_actions:
                u = -u
            u = u.clamp(-e.max_torque, e.max_torque)
            th, thdot = torch.atan2(s[:, 1], s[:, 0]), s[:, 2]
            torque = u - e.friction * thdot
            thdot = thdot + (3 * e.g / (2 * e.l) * torch.sin(th) + 3.0 / (e.m * e.l**2) * torque) * e.dt
            thdot = thdot.clamp(-e.max_speed, e.max_speed)
            th = th + thdot * e.dt
            return torch.stack([th.cos(), th.sin(), thdot], -1)
        force = u.clamp(-e.force_mag, e.force_mag)
        if e.invert_actions:
            force = -force
        x, x_dot, th, th_dot = s[:, 0], s[:, 1], torch.atan2(s[:, 3], s[:, 2]), s[:, 4]
        cos, sin = th.cos(), th.sin()
        temp = (force + e.polemass_length * th_dot**2 * sin) / e.total_mass
        thacc = (e.gravity * sin - cos * temp) / (e.length * (4.0 / 3.0 - e.masspole * cos**2 / e.total_mass))
        xacc = temp - e.polemass_length * thacc * cos / e.total_mass
        x, x_dot = x + e.tau * x_dot, x_dot + e.tau * xacc
        th, th_dot = th + e.tau * th_dot, th_dot + e.tau * thacc
        if e.x_limit is not None:                                           # inelastic walls
            hit = x.abs() > e.x_limit
            x = torch.where(hit, x.clamp(-e.x_limit, e.x_limit), x)
            x_dot = torch.where(hit, torch.zeros_like(x_dot), x_dot)
        return torch.stack([x, x_dot, th.cos(), th.sin(), th_dot], -1)


def observed_reward(env):
    """The environment's reward r(s_t, a_t) as a torch function of observed states (..., S) and
    actions (..., 1) (``envs.pendulum_reward`` / ``envs.cartpole_reward`` in torch)."""
    e = _unwrap(env)
    if isinstance(e, PendulumEnv):
        def pendulum(states, actions):
            s, u = torch.as_tensor(states), torch.as_tensor(actions)[..., 0]
            u = (-u if e.invert_actions else u).clamp(-e.max_torque, e.max_torque)
            th = _angle_normalize(torch.atan2(s[..., 1], s[..., 0]))
            return -(th**2 + 0.1 * s[..., 2] ** 2 + 0.001 * u**2)
        return pendulum

    def cartpole(states, actions):
        s, a = torch.as_tensor(states), torch.as_tensor(actions)[..., 0]
        u = a.clamp(-e.force_mag, e.force_mag) / e.force_mag
        upright = (s[..., 2] + 1.0) / 2.0                                   # (cos theta + 1) / 2
        centered = (1.0 + 0.1 ** ((s[..., 0] / 2.0) ** 2)) / 2.0
        small_control = (4.0 + (1.0 - u**2).clamp(min=0.0)) / 5.0
        small_velocity = (1.0 + 0.1 ** ((s[..., 4] / 5.0) ** 2)) / 2.0
        return upright * centered * small_control * small_velocity
    return cartpole
