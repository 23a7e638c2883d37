"""The environments' own physics and rewards as batched torch models on the observed state encoding.

Planning on the true dynamics is the reference of Table 5.4 ("CEM on the true dynamics, about
-330 from the hanging start"): the same CEM and MPC loop as for the learned models, with the
model replaced by the simulator. ``TrueDynamics(env).predict_mean(states, actions)`` steps B
states at once with the environment's own equations (``model_step`` of its class, with its mass,
inverted actions, friction and walls), in the encoding the GP dynamics models use (the system's
``observe``: Pendulum [cos theta, sin theta, theta_dot], CartPole [x, x_dot, cos theta, sin theta,
theta_dot], Acrobot [cos theta1, sin theta1, cos theta2, sin theta2, theta1_dot, theta2_dot]).
``observed_reward(env)`` is the reward of (state t, action t) in the same encoding (its
``model_reward``), so any model in that encoding can be scored with the true reward.

Thesis: Sections 5.1, 5.8. The physics are gymnasium's (``envs``).
"""
from __future__ import annotations

import torch

from .envs import unwrap


class TrueDynamics:
    """The simulator of ``env`` as a deterministic model: ``predict_mean`` (B, S), (B, A) -> (B, S).

    ``action_repeat``: environment steps per model step, each with the same action (the time
    step of the CartPole models of Section 5.7.2 is 3)."""

    def __init__(self, env, action_repeat: int = 1):
        self.env = unwrap(env)
        if not (isinstance(action_repeat, int) and action_repeat >= 1):
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        self.action_repeat = action_repeat
        self.state_dim = self.env.observed_size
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
            s = self.env.model_step(s, a)
        return s


def observed_reward(env):
    """The environment's reward r(s_t, a_t) as a torch function of observed states (..., S) and
    actions (..., 1) (``envs.pendulum_reward``, ``envs.cartpole_reward``, ``envs.acrobot_reward``
    in torch)."""
    return unwrap(env).model_reward
