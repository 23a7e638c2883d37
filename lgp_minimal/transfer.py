"""Section 5.9's study: transfer to changed physics by giving a GP dynamics model new evidence.

For each change of :data:`CHANGES` (a pole of mass 0.2 instead of 1, an inverted torque) and each
model (Section 5.6's GP on physical states; the joint latent model of Section 5.7 with its reward
MLP, for the seeds of :func:`transfer_seeds`), ``transfer_study(budget)`` runs one MPC episode of
``control_steps`` steps from the hanging start in the changed Pendulum with the model

* **unchanged**: as trained on the standard Pendulum, and
* **updated**: the same networks and hyperparameters, with the GP's evidence replaced by the
  transitions of ``transfer_rollouts`` random rollouts x 30 steps of the changed Pendulum (the
  latent model encodes their frames with its unchanged encoder).

One record row per episode (``results.save_result``'s format): its return, and in ``data`` its
*plan error* (``metrics.plan_error``: how far the states each plan predicted for the next
:data:`PLAN_STEPS` steps are from those then reached), the states, actions and beliefs of every
step, every :data:`PLAN_STRIDE`-th plan (what Figs. 5.28 and 5.29 draw) and the machine that ran it
(float32 planning may round differently on another).

Chapter 5.9 renders these rows from ``experiments/results/transfer.json`` (made once by
``experiments/transfer.py``) when the record is of the chapter's budget, and otherwise computes
them itself with the same function; it runs one episode live.
"""
from __future__ import annotations

import copy
from pathlib import Path

import gymnasium
import numpy as np
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)

from . import metrics
from .agents import BOOK_PROPAGATION, latent_agent
from .budget import Budget
from .control import mpc_episode
from .data import Rollouts, collect_rollouts
from .dynamics import transitions
from .provenance import float32_mean, machine
from .recipes import PENDULUM, cem_config, joint_recipe, physical_gp_recipe
from .results import cached_row
from .store import artefact_key
from .trained_models import get_model
from .true_dynamics import observed_reward

CHANGES = {"mass 0.2": {"mass": 0.2}, "inverted torque": {"invert_actions": True}}   # Section 5.9
VARIANTS = ("unchanged", "updated")
NEW_DATA_SEED = 4000          # the changed Pendulums' random rollouts
NEW_DATA_LENGTH = 30          # steps per rollout (thesis: 30 x 30)
PLAN_STEPS = 5                # k of the plan error
PLAN_STRIDE = 10              # every 10th plan is kept for the figures
EPISODE_SEED = 0
PHYSICAL = "physical GP"


def transfer_seeds(budget: Budget) -> tuple[int, ...]:
    """The joint seeds of the study: the first two (two show how far the seeds of one recipe
    differ; each costs four episodes, and chapter 5.8 runs every seed)."""
    return tuple(budget.joint_seeds[:2])


def latent_name(seed: int) -> str:
    return f"latent GP, seed {seed}"


def agent_names(budget: Budget) -> list[str]:
    return [PHYSICAL] + [latent_name(s) for s in transfer_seeds(budget)]


def _seed_of(agent: str, budget: Budget) -> int:
    """The joint seed of a latent agent of the study."""
    seed = next((s for s in transfer_seeds(budget) if latent_name(s) == agent), None)
    if seed is None:
        raise ValueError(f"unknown agent {agent!r}; the study's are {agent_names(budget)}")
    return seed


def new_rollouts(budget: Budget, change: str) -> Rollouts:
    """The changed Pendulum's random rollouts that become the updated model's evidence."""
    return collect_rollouts(PENDULUM, budget.transfer_rollouts, NEW_DATA_LENGTH, seed=NEW_DATA_SEED,
                            progress=False, **CHANGES[change])


def updated(model, data: Rollouts):
    """A copy of ``model`` whose GP's evidence is ``data``'s transitions (hyperparameters and
    networks kept): states for a GP on physical states, encoded observations for a latent model."""
    new = copy.deepcopy(model)
    if hasattr(new, "set_evidence"):
        o = torch.from_numpy(data.observations)                              # (n, T + 1, 6, H, W)
        new.set_evidence(o[:, :-1].reshape(-1, *o.shape[2:]), data.actions.reshape(-1, data.actions.shape[-1]),
                         o[:, 1:].reshape(-1, *o.shape[2:]))
    else:
        new.set_data(*transitions(data.states, data.actions))
    return new


def agent_models(agent: str, budget: Budget, device=None, reward_seed: int = 0):
    """(model, reward, obtained) of a study agent: the model trained on the standard Pendulum, the
    reward it plans with and the trained models it was obtained from (``trained_models.Obtained``)."""
    if agent == PHYSICAL:
        got = get_model(physical_gp_recipe(PENDULUM, budget), device=device, progress=False)
        return got.model, observed_reward(gymnasium.make(PENDULUM)), [got]
    la = latent_agent(joint_recipe(PENDULUM, budget, _seed_of(agent, budget)), device=device,
                      reward_seed=reward_seed)
    return la.model, la.reward, [la.obtained, la.reward_obtained]


def episode(model, reward, change: str, budget: Budget) -> dict:
    """One MPC episode of ``control_steps`` steps from the hanging start in the changed Pendulum."""
    env = gymnasium.make(PENDULUM, **CHANGES[change])
    return mpc_episode(env, model, reward, budget.control_steps, cem_config(budget),
                       propagation=BOOK_PROPAGATION, progress=False, seed=EPISODE_SEED)


def variant_episode(model, reward, change: str, variant: str, budget: Budget) -> dict:
    """The row data (:func:`episode_data`) of one episode of ``model`` in the changed Pendulum,
    as trained ("unchanged") or with the changed system's evidence ("updated")."""
    m = updated(model, new_rollouts(budget, change)) if variant == "updated" else model
    return episode_data(episode(m, reward, change, budget))


def episode_data(run: dict) -> dict:
    """What a row keeps of an episode (plain lists)."""
    return {"return": float(run["return"]),
            "plan_error": metrics.plan_error(run["plans"], run["beliefs"], PLAN_STEPS),
            "states": np.asarray(run["states"]).tolist(), "actions": np.asarray(run["actions"]).tolist(),
            "beliefs": np.asarray(run["beliefs"]).tolist(),
            "plans_shown": np.asarray(run["plans"])[::PLAN_STRIDE].tolist(),
            "plan_time_median_s": float(np.median(run["plan_time_s"])), "machine": machine(),
            "float32_mean": float32_mean()}


def row(agent: str, change: str, variant: str, data: dict, budget: Budget) -> dict:
    return {"quantity": f"Section 5.9, {agent}, {change}, {variant}: return over {budget.control_steps} steps",
            "value": data["return"],
            "note": f"plan error {data['plan_error']:.3f}; new evidence {budget.transfer_rollouts} x {NEW_DATA_LENGTH}",
            "data": {"agent": agent, "change": change, "variant": variant, **data}}


def row_key(agent: str, change: str, variant: str, budget: Budget, reward_seed: int) -> str:
    """The cache key of an episode's row: the agent's recipes, the change and variant, the CEM
    sizes, the episode's length, the new evidence and the reward model's seed."""
    recipe = (physical_gp_recipe(PENDULUM, budget) if agent == PHYSICAL else
              joint_recipe(PENDULUM, budget, _seed_of(agent, budget)))
    return artefact_key({"agent": agent, "recipe": recipe.key, "change": CHANGES[change], "variant": variant,
                         "cem": cem_config(budget).fields(), "steps": budget.control_steps,
                         "evidence": [budget.transfer_rollouts, NEW_DATA_LENGTH, NEW_DATA_SEED],
                         "reward_seed": reward_seed, "plan_steps": PLAN_STEPS})


def transfer_study(budget: Budget, device=None, cache: str | Path | None = None, reward_seed: int = 0,
                   report=None) -> list[dict]:
    """One row per agent, change and variant (see the module's docstring), in that order.

    cache: a folder where each episode's row is kept as it is finished (a rerun computes only
        what it lacks); delete it after changing the code. report: called with each row.
    """
    rows = []
    for agent in agent_names(budget):
        loaded = []                                   # the models, loaded on the first episode that needs them

        def models():
            if not loaded:
                loaded.extend(agent_models(agent, budget, device, reward_seed)[:2])
            return loaded

        for change in CHANGES:
            for variant in VARIANTS:
                def compute():
                    return row(agent, change, variant, variant_episode(*models(), change, variant, budget), budget)

                key = row_key(agent, change, variant, budget, reward_seed)
                rows.append(cached_row(cache, key, compute))
                if report is not None:
                    report(rows[-1])
    return rows
