"""What every environment of the book declares: the contract of :class:`FrameEnv`.

An environment of the book is a gymnasium environment whose physical state lives in ``self.state``
(a numpy vector) and which draws 64 x 64 frames of it. Everything the rest of the library needs to
know about a system is declared on its class, so that nothing outside the environment's own module
and the registry (``lgp_minimal.envs``) branches on which system it is:

======================  ===========================================================================
``env_id``              the gymnasium id it is registered under (``lgp/<Name>-v0``)
``state_size``          P, the size of the physical state ``self.state``
``observed_size``       S, the size of the observed encoding (angles as cos and sin) the GP models
                        on physical states and ``true_dynamics.TrueDynamics`` work in
``latent_dim``          the latent size of its autoencoders and joint models (Section 5.5)
``action_repeat``       environment steps per step of its latent models (Section 5.7.2)
``starts``              start names; the first is the random start the data are collected from
``task_start``          the start of its control task (``control.mpc_episode``'s default)
``joint_autoencoder``   the Section 5.5 variant the separate model uses and the joint model starts
                        from ("AE" or "VAE", Section 5.7.1)
``states_kwargs``       the environment's settings for a model that needs no images (chapter 5.6's
                        GPs on physical states; default none)
``planner``             the CEM options beyond Algorithm 1 its task needs (``planning.CEMConfig``
                        fields, e.g. ``initial_std``; default none: the thesis's planner)
``observe(states)``     (..., P) -> (..., S) float32; ``unobserve`` the inverse
``render_states``       (B, P) -> (B, H, W, 3) uint8 frames
``model_step(s, a)``    one environment step of B observed states (B, S) and actions (B, 1) in torch
``model_reward(s, a)``  the reward r(s_t, a_t) of observed states (..., S) and actions (..., 1) in torch
``goal_angle(states)``  signed degrees from the goal posture of physical states (..., P)
``rest_states(deg)``    physical states (n, P) at rest, tilted by ``deg`` (n,) from the goal posture
======================  ===========================================================================

``reset`` and ``step`` are gymnasium's; ``step`` scores the state *before* the step (as
Pendulum-v1 does). ``docs/library.md`` ("Adding a system") lists the steps of adding one.
"""
from __future__ import annotations

import math

import gymnasium
import numpy as np
from gymnasium import spaces


def angle_normalize(theta):
    """Map angles to [-pi, pi)."""
    return ((theta + np.pi) % (2 * np.pi)) - np.pi


def scalar_action(action, space: spaces.Box) -> float:
    """The one number of an action, or a clear error (wrong shape, NaN)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.size != 1:
        raise ValueError(f"action must be a single number (shape (1,)), got shape {np.shape(action)}")
    if not np.isfinite(a[0]):
        raise ValueError(f"action is {a[0]}; actions must be finite numbers in "
                         f"[{space.low[0]}, {space.high[0]}]")
    return float(a[0])


def positive(name, value):
    """``value`` as a float if it is a positive number, else a ValueError naming ``name``."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


class FrameEnv(gymnasium.Env):
    """The base of the book's environments: render modes, frame size, start options, and the
    declarations listed in the module's docstring (each subclass sets them all)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    env_id: str
    state_size: int
    observed_size: int
    latent_dim: int
    action_repeat: int = 1
    starts: tuple[str, ...] = ()
    task_start: str
    joint_autoencoder: str = "AE"
    states_kwargs: dict = {}
    planner: dict = {}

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

    def render_observed(self, obs) -> np.ndarray:
        """Frames (B, H, W, 3) of observation-encoded states (B, S), e.g. a model's predictions."""
        return self.render_states(self.unobserve(obs))

    # the declarations every system implements
    @staticmethod
    def observe(states):
        raise NotImplementedError

    @staticmethod
    def unobserve(obs):
        raise NotImplementedError

    def render_states(self, states) -> np.ndarray:
        raise NotImplementedError

    def model_step(self, s, a):
        raise NotImplementedError

    def model_reward(self, states, actions):
        raise NotImplementedError

    def goal_angle(self, states) -> np.ndarray:
        raise NotImplementedError

    def rest_states(self, degrees) -> np.ndarray:
        raise NotImplementedError
