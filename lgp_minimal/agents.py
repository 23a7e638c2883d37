"""The agents of Section 5.8: a dynamics model, a reward, and the MPC loop run for episodes.

Chapter 5.8 and the control experiments (``experiments/``) compare agents that differ only in the
model they plan with; this module builds them the same way everywhere:

- ``run_episodes``: ``episodes`` MPC episodes from the hanging start with the budget's CEM sizes
  (``recipes.cem_config``) and float32 mean propagation, episode e with seed e (the start's noise
  and the planner's samples), and ``returns_summary`` of them (mean, std, returns);
- ``latent_agent``: the joint model of a Section 5.7 recipe (from the book's store, the cache
  or trained) with the thesis's reward MLP fitted on the encodings of its training sequences
  (Section 5.8), with Section 5.3's read-out of the physical state from its latent state
  (``LatentAgent.readout``), and ``hold_angle``: where an episode holds the pendulum (degrees
  from upright, the mean over its last 20 steps).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .budget import Budget
from .control import MeanPropagation, mpc_episode, train_reward_model
from .data import Rollouts
from .metrics import svr_regression_error
from .planning import CEMConfig
from .recipes import Recipe, cem_config, rollouts
from .trained_models import Obtained, get_model


BOOK_PROPAGATION = MeanPropagation(dtype=torch.float32)   # what the book's agents plan with


def run_episodes(env, model, reward, budget: Budget, episodes: int | None = None, *,
                 config: CEMConfig | None = None, propagation=BOOK_PROPAGATION, **mpc_kwargs) -> list[dict]:
    """``episodes`` (default ``budget.control_episodes``) MPC episodes of ``budget.control_steps``
    steps; episode e uses seed e. ``config``: the CEM sizes (default ``recipes.cem_config(budget)``);
    ``propagation`` and ``mpc_kwargs`` go to ``control.mpc_episode``."""
    count = budget.control_episodes if episodes is None else episodes
    if count < 1:
        raise ValueError(f"episodes must be at least 1, got {count}")
    config = cem_config(budget) if config is None else config
    mpc_kwargs.setdefault("progress", False)
    return [mpc_episode(env, model, reward, budget.control_steps, config, propagation=propagation,
                        seed=e, **mpc_kwargs) for e in range(count)]


def returns_summary(runs: list[dict]) -> tuple[float, float, np.ndarray]:
    """(mean, standard deviation, returns) of episodes."""
    returns = np.array([run["return"] for run in runs], dtype=float)
    return float(returns.mean()), float(returns.std()), returns


def hold_angle(run: dict, last: int = 20) -> float:
    """Degrees from upright at which an episode holds the pendulum: the mean wrapped angle of its
    last ``last`` steps."""
    return float(np.degrees(np.angle(np.exp(1j * run["states"][-last:, 0]))).mean())


@dataclass
class LatentAgent:
    """A joint latent model with its reward model and the data the reward model saw."""
    obtained: Obtained            # the joint model and where it came from (store, cache, trained)
    reward: torch.nn.Module       # the reward MLP on latent states and actions (Section 5.8)
    reward_history: dict          # its train/val losses and best epoch
    z: np.ndarray                 # (N, latent) encodings of the training observations
    train: Rollouts               # the joint model's training sequences (z and the rewards are theirs)
    test: Rollouts                # its test sequences

    @property
    def model(self):
        return self.obtained.model

    @property
    def actions(self) -> np.ndarray:
        """(N, A) the training actions, aligned with ``z``."""
        return self.train.actions.reshape(-1, self.train.actions.shape[-1])

    @property
    def rewards(self) -> np.ndarray:
        """(N,) the training rewards, aligned with ``z``."""
        return self.train.rewards.reshape(-1)

    @property
    def reward_val(self) -> float:
        """Validation MSE of the reward model at its best epoch."""
        return float(self.reward_history["val_loss"][self.reward_history["best_epoch"] - 1])

    def readout(self) -> np.ndarray:
        """Section 5.3's read-out of the physical state from the latent state: one RBF SVR per
        physical dimension, fitted on the training encodings and tested on the test sequences;
        the test RMSE relative to each dimension's spread (0: read off exactly; 1: no better than
        the dimension's mean), (P,)."""
        flat = lambda states: states[:, :-1].reshape(-1, states.shape[-1])   # the states of o_0..o_{T-1}
        z_test = self.model.encode_rollouts(self.test).numpy()
        rmse = svr_regression_error(self.z, flat(self.train.states), z_test, flat(self.test.states),
                                    per_dimension=True)
        return rmse / flat(self.test.states).std(0)


def latent_agent(recipe: Recipe, device=None, reward_seed: int = 0) -> LatentAgent:
    """The joint model of ``recipe`` (e.g. ``recipes.joint_recipe(env_id, budget, seed)``) and the
    thesis's reward MLP fitted (seed ``reward_seed``) on the encodings of its training sequences."""
    if recipe.kind != "joint":
        raise ValueError(f"latent_agent needs a joint model's recipe (recipes.joint_recipe), got "
                         f"{recipe.name!r} of kind {recipe.kind!r}")
    got = get_model(recipe, device=device, progress=False)
    train, _, test = rollouts(recipe.config["data"], progress=False)
    z = got.model.encode_rollouts(train).numpy()
    actions = train.actions.reshape(-1, train.actions.shape[-1])
    reward, history = train_reward_model(z, actions, train.rewards.reshape(-1), seed=reward_seed)
    return LatentAgent(got, reward, history, z, train, test)
