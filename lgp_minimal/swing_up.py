"""Table 5.4's study (Section 5.8): every agent's swing-ups, summarised, and a diagnosis per seed.

``swing_up_study(budget)`` runs ``control_episodes`` MPC episodes (``agents.run_episodes``) with
the simulator, Section 5.6's GP on physical states and the latent agent of every joint seed, the
thesis's and two beyond it (:data:`METHODS`: the GP refit on its evidence, and the refit agent
after on-policy rounds), and returns one record row per agent (``results.save_result``'s
format): its mean return beside the thesis's Table 5.4, and in ``data`` the return, the first
step within 30 degrees of upright and the angle it holds (``agents.hold_angle``) of every
episode, the median seconds per action and the machine that ran them.
A latent agent's row also carries ``diagnose``: what its latent state holds of the velocity, its
10-step image error, and where its reward model peaks for the pendulum at rest.

Chapter 5.8 renders these rows from the record ``experiments/results/swing_up_returns.json``
(made once by ``experiments/swing_up_returns.py``) when it is of the chapter's budget, and
otherwise computes them itself with the same function; it runs one episode live.

``system_study(env_id, budget)`` runs the same rows for any registered system (the simulator, its
GP on physical states and its joint model's latent agent; ``experiments/acrobot.py``, chapter 6.2).
"""
from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import torch

from . import envs
from .agents import LatentAgent, first_up, hold_angle, latent_agent, on_policy_agent, returns_summary, run_episodes
from .budget import Budget
from .data import stack_frames
from .latent_training import latent_multistep_errors
from .provenance import float32_mean, machine
from .recipes import PENDULUM, cem_config, joint_recipe, physical_gp_recipe, refit_recipe
from .results import cached_row
from .store import artefact_key
from .trained_models import get_model
from .true_dynamics import TrueDynamics, observed_reward

THESIS_RETURNS = {"physical": -335.68, "latent": -348.91}   # Table 5.4, 100 steps
AT_REST_DEGREES = np.arange(-40, 40.1, 2.5)   # where the reward models are read at rest


def at_rest_observations(env, degrees=AT_REST_DEGREES) -> torch.Tensor:
    """Observations (len(degrees), 6, H, W) of the pendulum (or the system's goal posture,
    ``rest_states``) at rest at ``degrees`` from upright: two identical frames, so that a model
    sees the angle and zero velocity."""
    still = env.unwrapped.render_states(env.unwrapped.rest_states(degrees))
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


THESIS, REFIT, ON_POLICY = "the thesis's method", "GP refit", "GP refit and on-policy rounds"
METHODS = (THESIS, REFIT, ON_POLICY)   # the latent agents of the study, per joint seed


def _row(agent: str, role: str, seed, data: dict, thesis, table: str = "Table 5.4") -> dict:
    note = (f"{role}; std {data['std']:.2f} over {len(data['returns'])} episodes "
            f"({', '.join(f'{r:.1f}' for r in data['returns'])})")
    return {"quantity": f"{table}, {agent}: return (mean over the episodes)", "value": data["mean"],
            "thesis": thesis, "note": note, "data": {"agent": agent, "role": role, "seed": seed, **data}}


def judged_return(row: dict) -> dict:
    """An agent's row (computed or read from a cache written before rows carried it) with the
    direction its verdict reads: a higher return is better."""
    row["better"] = "higher"
    return row


def agent_row(agent: str, role: str, recipe, method: str, env, budget: Budget, device,
              reward_seed: int, table: str = "Table 5.4", thesis_returns: dict | None = THESIS_RETURNS) -> dict:
    """The row of one agent (as :func:`study_agents` lists them: ``recipe`` None for the simulator,
    a physical GP's or a joint or refit recipe): its ``budget.control_episodes`` episodes run and
    summarised (a latent agent's with its diagnosis), with the machine that ran them (float32
    planning may round differently on another). ``method``: :data:`ON_POLICY` adds the on-policy
    rounds; :data:`THESIS` puts the thesis's return (``thesis_returns``; None: no thesis number)
    beside a latent agent's. The simulator and the episodes step ``env`` at its system's
    ``action_repeat`` per model step. ``table``: the quantity's prefix."""
    latent, extra = None, {}
    repeat = envs.system(env).action_repeat
    if recipe is None:
        model, reward = TrueDynamics(env, repeat), observed_reward(env)
    elif recipe.kind == "physical_gp":
        model, reward = get_model(recipe, device=device, progress=False).model, observed_reward(env)
    else:
        latent = latent_agent(recipe, device=device, reward_seed=reward_seed)
        if method == ON_POLICY:
            latent, rounds = on_policy_agent(latent, env, budget, reward_seed=reward_seed)
            extra = {"round_returns": [float(r["return"]) for r in rounds],
                     "round_first_up": [first_up(r) for r in rounds],
                     "evidence": int(latent.model.require_gp().train_x.shape[0])}
        model, reward = latent.model, latent.reward
    runs = run_episodes(env, model, reward, budget, action_repeat=repeat)
    data = {**summarise(runs), "machine": machine(), "float32_mean": float32_mean(), **extra}
    thesis_returns = thesis_returns or {}
    if latent is None:
        thesis, seed = (None if recipe is None else thesis_returns.get("physical")), None
    else:
        data.update(diagnose(latent, env))
        thesis = thesis_returns.get("latent") if method == THESIS else None
        seed = recipe.config["seed"] if recipe.kind == "joint" else recipe.init_from.config["seed"]
    return _row(agent, role, seed, {"method": method, **data}, thesis, table)


def study_agents(budget: Budget) -> list[tuple[str, str, object, str]]:
    """(agent, role, recipe or None, method) of the study's rows: the simulator, the physical GP,
    and per joint seed the latent agent of each of :data:`METHODS`: the thesis's (Table 5.4), the
    same with its GP's hyperparameters refit on its evidence (``recipes.refit_recipe``), and the
    refit agent after ``budget.on_policy_rounds`` on-policy rounds (``agents.on_policy_agent``).
    The references' method is ``None``."""
    refs = [("CEM on the true dynamics", "reference: the simulator", None, None),
            ("GP dynamics on physical states", "reference: the true state", physical_gp_recipe(PENDULUM, budget), None)]
    latent = []
    for s in budget.joint_seeds:
        name = f"GP dynamics on visual observations, seed {s}"
        latent += [(name, "the thesis's method", joint_recipe(PENDULUM, budget, s), THESIS),
                   (f"{name}, GP refit", "beyond the thesis: the GP refit on its evidence",
                    refit_recipe(PENDULUM, budget, s), REFIT),
                   (f"{name}, GP refit, {budget.on_policy_rounds} on-policy round"
                    + ("s" if budget.on_policy_rounds != 1 else ""),
                    "beyond the thesis: the refit agent's own episodes added to its evidence and reward data",
                    refit_recipe(PENDULUM, budget, s), ON_POLICY)]
    return refs + latent


def row_key(agent: str, recipe, budget: Budget, reward_seed: int = 0, method: str | None = None,
            env_id: str = PENDULUM) -> str:
    """The cache key of an agent's row: its name and recipe, the CEM sizes (with ``env_id``'s
    planner options), the episodes' number and length, the reward model's seed, and for the
    on-policy agent its rounds and refit steps."""
    spec = {"agent": agent, "recipe": None if recipe is None else recipe.key,
            "cem": cem_config(budget, env_id).fields(), "steps": budget.control_steps,
            "episodes": budget.control_episodes, "reward_seed": reward_seed}
    if method == ON_POLICY:
        spec["on_policy"] = {"rounds": budget.on_policy_rounds, "refit": budget.dynamics_iterations}
    return artefact_key(spec)


def swing_up_study(budget: Budget, device=None, cache: str | Path | None = None, reward_seed: int = 0,
                   report=None, methods=METHODS, only=None) -> list[dict]:
    """One row per agent of :func:`study_agents` (see the module's docstring).

    cache: a folder where each agent's row is kept as it is finished (a rerun, e.g. after an
        interruption or with one more seed, computes only the agents it lacks). A row is keyed by
        the agent's recipe, the CEM sizes, the episodes' number and length and ``reward_seed``;
        delete the folder after changing the code to compute them all again.
    report: called with each finished row (e.g. ``print``).
    methods: the latent agents' methods to run (default all of :data:`METHODS`).
    only: if given, the names of the agents to run (e.g. one process per core, each filling the
        cache with its share); the others are left out of the rows.
    """
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f"unknown methods {sorted(unknown)}; the study's are {METHODS}")
    env = gymnasium.make(PENDULUM)
    rows = []
    for agent, role, recipe, method in study_agents(budget):
        if (method is not None and method not in methods) or (only is not None and agent not in only):
            continue
        key = row_key(agent, recipe, budget, reward_seed, method)
        row = judged_return(cached_row(cache, key, lambda: agent_row(agent, role, recipe, method, env, budget,
                                                                      device, reward_seed)))
        row["data"].setdefault("method", method)
        rows.append(row)
        if report is not None:
            report(row)
    return rows


def system_agents(env_id: str, budget: Budget) -> list[tuple[str, str, object, str | None]]:
    """(agent, role, recipe or None, method) of a system's study (:func:`system_study`): the
    simulator, the GP on physical states at the system's action repeat, and the latent agent of
    the first joint seed (the book's joint model with its reward MLP, ``recipes.system_recipes``)."""
    seed = budget.joint_seeds[0]
    return [("CEM on the true dynamics", "reference: the simulator", None, None),
            ("GP dynamics on physical states", "reference: the true state",
             physical_gp_recipe(env_id, budget, envs.system(env_id).action_repeat), None),
            (f"GP dynamics on visual observations, seed {seed}", "the book's joint model",
             joint_recipe(env_id, budget, seed), THESIS)]


def system_study(env_id: str, budget: Budget, device=None, cache: str | Path | None = None,
                 report=None) -> list[dict]:
    """The control study of any registered system (the course project's template; beyond the
    thesis): one row per agent of :func:`system_agents`, each ``budget.control_episodes`` MPC
    episodes from the system's ``task_start``, summarised as :func:`swing_up_study`'s rows are
    (returns, first step within 30 degrees of the goal posture, angle held, seconds per action;
    the latent agent with its read-out of the physical state, 10-step image error and reward
    model). ``cache``: a folder keeping each finished row (one folder per system)."""
    env = gymnasium.make(env_id)
    table = env_id.split("/")[-1].split("-")[0]
    rows = []
    for agent, role, recipe, method in system_agents(env_id, budget):
        key = row_key(f"{env_id} {agent}", recipe, budget, env_id=env_id)
        row = judged_return(cached_row(cache, key, lambda: agent_row(agent, role, recipe, method, env, budget,
                                                                      device, 0, table=table, thesis_returns=None)))
        rows.append(row)
        if report is not None:
            report(row)
    return rows
