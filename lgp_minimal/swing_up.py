"""Table 5.4's study (Section 5.8): every agent's swing-ups, summarised, and a diagnosis per seed.

``swing_up_study(budget)`` runs ``control_episodes`` MPC episodes (``agents.run_episodes``) with
the simulator, Section 5.6's GP on physical states and the latent agent of every joint seed, and
returns one record row per agent (``results.save_result``'s format): its mean return beside the
thesis's Table 5.4, and in ``data`` the return, the first step within 30 degrees of upright and
the angle it holds (``agents.hold_angle``) of every episode, the median seconds per action and
the machine that ran them.
A latent agent's row also carries ``diagnose``: what its latent state holds of the velocity, its
10-step image error, and where its reward model peaks for the pendulum at rest.

Chapter 5.8 renders these rows from the record ``experiments/results/swing_up_returns.json``
(made once by ``experiments/swing_up_returns.py``) when it is of the chapter's budget, and
otherwise computes them itself with the same function; it runs one episode live.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium
import numpy as np
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)

from .agents import LatentAgent, hold_angle, latent_agent, returns_summary, run_episodes
from .budget import Budget
from .data import stack_frames
from .envs import angle_normalize
from .files import atomic_write
from .latent_training import latent_multistep_errors
from .recipes import PENDULUM, cem_config, joint_recipe, physical_gp_recipe
from .store import artefact_key
from .trained_models import get_model, machine
from .true_dynamics import TrueDynamics, observed_reward

THESIS_RETURNS = {"physical": -335.68, "latent": -348.91}   # Table 5.4, 100 steps
AT_REST_DEGREES = np.arange(-40, 40.1, 2.5)   # where the reward models are read at rest


def first_up(run: dict, degrees: float = 30.0) -> int | None:
    """The first step at which an episode's pendulum is within ``degrees`` of upright (None if never)."""
    near = np.flatnonzero(np.abs(np.degrees(angle_normalize(run["states"][:, 0]))) < degrees)
    return int(near[0]) if len(near) else None


def at_rest_observations(env, degrees=AT_REST_DEGREES) -> torch.Tensor:
    """Observations (len(degrees), 6, H, W) of the pendulum at rest at ``degrees`` from upright:
    two identical frames, so that a model sees the angle and zero velocity."""
    angles = np.radians(np.asarray(degrees, dtype=float))
    still = env.unwrapped.render_states(np.stack([angles, np.zeros_like(angles)], -1))
    return torch.from_numpy(stack_frames(np.stack([still, still], 1).astype(np.float32) / 255.0)[:, -1])


def reward_at_rest(agent: LatentAgent, env, degrees=AT_REST_DEGREES, reward=None) -> np.ndarray:
    """A latent agent's reward model (or ``reward``) at a = 0 on the encodings of the pendulum at
    rest at ``degrees`` from upright, (len(degrees),)."""
    reward = agent.reward if reward is None else reward
    with torch.no_grad():
        z = agent.model.encode(at_rest_observations(env, degrees))
        return reward(z, torch.zeros(len(z), 1)).numpy()


def diagnose(agent: LatentAgent, env) -> dict:
    """What might make a latent agent trail: ``readout`` (the relative read-out error of each
    physical dimension, ``LatentAgent.readout``), ``image_10`` (the joint model's image error 10
    steps ahead on its test sequences, Fig. 5.20's measure), ``reward_peak`` (degrees from upright
    where its reward model peaks at rest; the true reward's peak is 0) and ``reward_val`` (the
    reward model's validation MSE)."""
    horizon = min(10, agent.test.length)
    return {"readout": [float(v) for v in agent.readout()],
            "image_10": float(latent_multistep_errors(agent.model, agent.test, horizon)["image_sse"][-1]),
            "reward_peak": float(AT_REST_DEGREES[np.argmax(reward_at_rest(agent, env))]),
            "reward_val": agent.reward_val}


def summarise(runs: list[dict]) -> dict:
    """The numbers of a row's ``data`` for episodes of one agent."""
    mean, std, returns = returns_summary(runs)
    return {"mean": mean, "std": std, "returns": [float(r) for r in returns],
            "first_up": [first_up(run) for run in runs], "holds": [hold_angle(run) for run in runs],
            "plan_time_median_s": float(np.median(np.concatenate([run["plan_time_s"] for run in runs])))}


def _row(agent: str, role: str, seed, data: dict, thesis) -> dict:
    note = (f"{role}; std {data['std']:.2f} over {len(data['returns'])} episodes "
            f"({', '.join(f'{r:.1f}' for r in data['returns'])})")
    return {"quantity": f"Table 5.4, {agent}: return (mean over the episodes)", "value": data["mean"],
            "thesis": thesis, "note": note, "data": {"agent": agent, "role": role, "seed": seed, **data}}


def _study_row(agent: str, role: str, recipe, env, budget: Budget, device, reward_seed: int) -> dict:
    """The row of one agent of :func:`study_agents`: its episodes run and summarised (a latent
    agent's with its diagnosis), with the machine that ran them (float32 planning may round
    differently on another)."""
    latent = None
    if recipe is None:
        model, reward = TrueDynamics(env), observed_reward(env)
    elif recipe.kind == "physical_gp":
        model, reward = get_model(recipe, device=device, progress=False).model, observed_reward(env)
    else:
        latent = latent_agent(recipe, device=device, reward_seed=reward_seed)
        model, reward = latent.model, latent.reward
    data = {**summarise(run_episodes(env, model, reward, budget)), "machine": machine()}
    if latent is None:
        thesis, seed = (None if recipe is None else THESIS_RETURNS["physical"]), None
    else:
        data.update(diagnose(latent, env))
        thesis, seed = THESIS_RETURNS["latent"], recipe.config["seed"]
    return _row(agent, role, seed, data, thesis)


def study_agents(budget: Budget) -> list[tuple[str, str, object]]:
    """(agent, role, recipe or None) of Table 5.4's rows: the simulator, the physical GP, and the
    latent agent of every joint seed."""
    return ([("CEM on the true dynamics", "reference: the simulator", None),
             ("GP dynamics on physical states", "reference: the true state", physical_gp_recipe(PENDULUM, budget))]
            + [(f"GP dynamics on visual observations, seed {s}", "the thesis's method", joint_recipe(PENDULUM, budget, s))
               for s in budget.joint_seeds])


def row_key(agent: str, recipe, budget: Budget, reward_seed: int = 0) -> str:
    """The cache key of an agent's row: its name and recipe, the CEM sizes, the episodes' number
    and length, and the reward model's seed."""
    return artefact_key({"agent": agent, "recipe": None if recipe is None else recipe.key,
                         "cem": dataclasses.asdict(cem_config(budget)), "steps": budget.control_steps,
                         "episodes": budget.control_episodes, "reward_seed": reward_seed})


def swing_up_study(budget: Budget, device=None, cache: str | Path | None = None, reward_seed: int = 0,
                   report=None) -> list[dict]:
    """One row per agent of :func:`study_agents` (see the module's docstring).

    cache: a folder where each agent's row is kept as it is finished (a rerun, e.g. after an
        interruption or with one more seed, computes only the agents it lacks). A row is keyed by
        the agent's recipe, the CEM sizes, the episodes' number and length and ``reward_seed``;
        delete the folder after changing the code to compute them all again.
    report: called with each finished row (e.g. ``print``).
    """
    env = gymnasium.make(PENDULUM)
    rows = []
    for agent, role, recipe in study_agents(budget):
        path = None if cache is None else Path(cache) / f"{row_key(agent, recipe, budget, reward_seed)}.json"
        if path is not None and path.is_file():
            row = json.loads(path.read_text())
        else:
            row = _study_row(agent, role, recipe, env, budget, device, reward_seed)
            if path is not None:
                atomic_write(path, json.dumps(row).encode())
        rows.append(row)
        if report is not None:
            report(row)
    return rows
