"""The agents of Section 5.8: a dynamics model, a reward, and the MPC loop run for episodes.

Chapter 5.8 and the control experiments (``experiments/``) compare agents that differ only in the
model they plan with; this module builds them the same way everywhere:

- ``run_episodes``: ``episodes`` MPC episodes from the task's start (hanging) with the budget's CEM sizes
  (``recipes.cem_config``) and float32 mean propagation, episode e with seed e (the start's noise
  and the planner's samples), and ``returns_summary`` of them (mean, std, returns);
- ``latent_agent``: the joint model of a Section 5.7 recipe (from the book's store, the cache
  or trained) with the thesis's reward MLP fitted on the encodings of its training sequences
  (Section 5.8), with Section 5.3's read-out of the physical state from its latent state
  (``LatentAgent.readout``);
- episode summaries: ``first_up`` (the first step within 30 degrees of upright), ``steps_up``
  (the steps a balance episode stays within 0.5 rad of upright) and
  ``hold_angle`` (where an episode holds the pendulum, the mean of its last 20 steps' degrees
  from upright), both from the environment's ``goal_angle`` that ``mpc_episode`` records;
- ``on_policy_agent``: a latent agent after Chapter 6's on-policy rounds (its own episodes added
  to the GP's evidence and the reward model's data).
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from . import envs
from .budget import Budget
from .control import mpc_episode, on_policy_mpc, train_reward_model
from .propagation import MeanPropagation
from .data import Rollouts
from .metrics import svr_regression_error
from .planning import CEMConfig
from .recipes import Recipe, cem_config, reward_recipe, rollouts
from .trained_models import Obtained, get_model


BOOK_PROPAGATION = MeanPropagation(dtype=torch.float32)   # what the book's agents plan with


def run_episodes(env, model, reward, budget: Budget, episodes: int | None = None, *,
                 config: CEMConfig | None = None, propagation=BOOK_PROPAGATION, first_seed: int = 0,
                 **mpc_kwargs) -> list[dict]:
    """``episodes`` (default ``budget.control_episodes``) MPC episodes of ``budget.control_steps``
    steps; episode e uses seed ``first_seed`` + e (0 + e: the book's evaluation episodes).
    ``config``: the CEM sizes (default ``recipes.cem_config(budget, env_id)``: the budget's, with
    the planner options ``env``'s system declares); ``propagation`` and ``mpc_kwargs`` go to
    ``control.mpc_episode``."""
    count = budget.control_episodes if episodes is None else episodes
    if count < 1:
        raise ValueError(f"episodes must be at least 1, got {count}")
    config = cem_config(budget, envs.system(env).env_id) if config is None else config
    mpc_kwargs.setdefault("progress", False)
    return [mpc_episode(env, model, reward, budget.control_steps, config, propagation=propagation,
                        seed=first_seed + e, **mpc_kwargs) for e in range(count)]


def returns_summary(runs: list[dict]) -> tuple[float, float, np.ndarray]:
    """(mean, standard deviation, returns) of episodes."""
    returns = np.array([run["return"] for run in runs], dtype=float)
    return float(returns.mean()), float(returns.std()), returns


def goal_angles(run: dict) -> np.ndarray:
    """An episode's degrees from the goal posture per state: its ``goal_angle`` (``mpc_episode``
    records the environment's), else the wrapped angle of the states' first column (a pendulum's)."""
    if "goal_angle" in run:
        return np.asarray(run["goal_angle"])
    return np.degrees(np.angle(np.exp(1j * np.asarray(run["states"])[:, 0])))


def first_up(run: dict, degrees: float = 30.0) -> int | None:
    """The first step at which an episode's pendulum (or system) is within ``degrees`` of upright
    (:func:`goal_angles`; None if never)."""
    near = np.flatnonzero(np.abs(goal_angles(run)) < degrees)
    return int(near[0]) if len(near) else None


BALANCE_RADIANS = 0.5               # a balanced pole stays within this of upright (chapter 5.8)


def steps_up(run: dict, radians: float = BALANCE_RADIANS) -> int:
    """Model steps of a balance episode until the system first leaves ``radians`` of its goal
    posture (:func:`goal_angles` from the first step on; all of them if never)."""
    away = np.flatnonzero(np.abs(goal_angles(run)[1:]) >= np.degrees(radians))
    return int(away[0]) if len(away) else len(goal_angles(run)) - 1


def hold_angle(run: dict, last: int = 20) -> float:
    """Degrees from upright at which an episode holds the pendulum (or the system its goal
    posture): the mean wrapped angle of its last ``last`` steps (:func:`goal_angles`)."""
    return float(goal_angles(run)[-last:].mean())


@dataclass
class LatentAgent:
    """A joint latent model with its reward model and the data the reward model saw."""
    obtained: Obtained            # the joint model and where it came from (store, cache, trained)
    reward: torch.nn.Module       # the reward MLP on latent states and actions (Section 5.8)
    reward_history: dict          # its train/val losses and best epoch
    z: np.ndarray                 # (N, latent) encodings of the training observations
    train: Rollouts               # the joint model's training sequences (z and the rewards are theirs)
    test: Rollouts                # its test sequences
    reward_obtained: Obtained | None = None   # where the reward model came from (None: fitted here)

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
        """:func:`relative_readout` of its model, fitted on its training encodings ``z``."""
        return relative_readout(self.model, self.train, self.test, self.z)


def relative_readout(model, train: Rollouts, test: Rollouts, z_train: np.ndarray | None = None) -> np.ndarray:
    """Section 5.3's read-out of the physical state from a latent model's state: one RBF SVR per
    dimension of the observed state, fitted on the encodings of ``train`` (``z_train`` if given)
    and tested on ``test``; the test RMSE relative to each dimension's spread (0: read off
    exactly; 1: no better than the dimension's mean), (S,)."""
    flat = lambda states: states[:, :-1].reshape(-1, states.shape[-1])       # the states of o_0..o_{T-1}
    z_train = model.encode_rollouts(train).numpy() if z_train is None else z_train
    z_test = model.encode_rollouts(test).numpy()
    rmse = svr_regression_error(z_train, flat(train.states), z_test, flat(test.states), per_dimension=True)
    return rmse / flat(test.states).std(0)


def latent_agent(recipe: Recipe, device=None, reward_seed: int = 0) -> LatentAgent:
    """The joint model of ``recipe`` (``recipes.joint_recipe(env_id, budget, seed)``, or its GP
    refit, ``recipes.refit_recipe``) and the thesis's reward MLP fitted with seed ``reward_seed``
    on the encodings of its training sequences (``recipes.reward_recipe``: from the book's store
    at its budget, else the cache, else fitted now)."""
    if recipe.kind not in ("joint", "refit"):
        raise ValueError(f"latent_agent needs a joint model's recipe (recipes.joint_recipe or "
                         f"recipes.refit_recipe), got {recipe.name!r} of kind {recipe.kind!r}")
    joint = recipe if recipe.kind == "joint" else recipe.init_from
    got = get_model(recipe, device=device, progress=False)
    reward = get_model(reward_recipe(joint, reward_seed), device=device, progress=False)
    train, _, test = rollouts(joint.config["data"], progress=False)
    z = got.model.encode_rollouts(train).numpy()
    return LatentAgent(got, reward.model, reward.history, z, train, test, reward)


def on_policy_agent(agent: LatentAgent, env, budget: Budget, rounds: int | None = None,
                    seed: int = 1000, reward_seed: int = 0) -> tuple[LatentAgent, list[dict]]:
    """Chapter 6's on-policy rounds for a latent agent (beyond the thesis): ``rounds`` (default
    ``budget.on_policy_rounds``) MPC episodes, round k with seed ``seed + k`` (apart from the
    evaluation episodes' seeds 0, 1, ... of :func:`run_episodes`); after each, its transitions
    join the GP's evidence (the networks stay fixed), the GP's hyperparameters are refit on all
    of it (``budget.dynamics_iterations`` steps) and the reward MLP is fitted again on the
    training encodings and every episode's beliefs, actions and rewards.

    Returns the new agent (``agent`` is unchanged; its ``z`` and ``train`` stay the random data,
    so ``readout`` measures the same networks) and the rounds' episodes."""
    rounds = budget.on_policy_rounds if rounds is None else rounds
    model = copy.deepcopy(agent.model)
    fitted = {}

    def refit_reward(episodes):
        z = np.concatenate([agent.z] + [e["beliefs"] for e in episodes])
        actions = np.concatenate([agent.actions] + [e["actions"] for e in episodes])
        rewards = np.concatenate([agent.rewards] + [e["rewards"] for e in episodes])
        fitted["reward"], fitted["history"] = train_reward_model(z, actions, rewards, seed=reward_seed)
        return fitted["reward"]

    episodes = on_policy_mpc(env, model, agent.reward, rounds, budget.control_steps,
                             cem_config(budget, envs.system(env).env_id),
                             refit_iterations=budget.dynamics_iterations, refit_reward=refit_reward,
                             seed=seed, progress=False, propagation=BOOK_PROPAGATION)
    obtained = dataclasses.replace(agent.obtained, model=model)
    return dataclasses.replace(agent, obtained=obtained, reward=fitted["reward"],
                               reward_history=fitted["history"], reward_obtained=None), episodes
