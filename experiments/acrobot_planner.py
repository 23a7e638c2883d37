"""What the CEM planner needs to swing the Acrobot up on its own simulator (chapter 6.2).

Before anything learned is judged on the Acrobot, the planner must solve it with the true
dynamics. With the book's CEM sizes (Algorithm 1: H = 20, I = 10, J = 1000, K = 100 at ``cpu``,
every plan started anew at N(0, I)) it brings the tip near upright in few episodes. This script
plans on the simulator (``true_dynamics.TrueDynamics``, the true reward) from the hanging start,
``control_episodes`` episodes of ``control_steps`` steps each (episode e with seed e), with the
book's sizes and one change at a time, then the changes together:

- "warm start": each step's f_0 starts at the previous plan shifted by one step
  (``CEMConfig.warm_start``);
- "f_0 at the torque bound": f_0's standard deviation is the torque bound 2 instead of 1
  (``CEMConfig.initial_std``), so that the first candidates span the actions the arm needs;
- "horizon 30": H = 30 (6 s ahead at the Acrobot's 0.2 s step instead of 4 s);
- "20 iterations": I = 20.

The Acrobot's registry entry declares the setting it plans with (``AcrobotEnv.planner``, read by
``recipes.cem_config(budget, env_id)``); since that choice was made on these episodes, a last row
runs it on as many new ones (seeds ``NEW_SEEDS`` on).

For each setting it records the return (the DM-Control swing-up reward, at most 1 per step), how
many episodes bring the tip within 30 degrees of upright (``agents.first_up``, both links), how
many hold it there (at least 15 of the last 20 steps within 30 degrees) and the seconds per
action. Writes ``experiments/results/acrobot_planner.json``, which chapter 6.2 renders; each
setting's row is kept in ``~/.cache/lgp/experiments/acrobot_planner/`` as it is finished.

    LGP_BUDGET=cpu python experiments/acrobot_planner.py [--results-dir DIR]
"""
from __future__ import annotations

import gymnasium
import numpy as np
import torch

from lgp_minimal import envs
from lgp_minimal.agents import BOOK_PROPAGATION, first_up, goal_angles, run_episodes, returns_summary
from lgp_minimal.data import cache_dir
from lgp_minimal.recipes import cem_config
from lgp_minimal.results import cached_row, run_experiment
from lgp_minimal.store import artefact_key
from lgp_minimal.true_dynamics import TrueDynamics, observed_reward

ACROBOT = "lgp/Acrobot-v0"
UP_DEGREES = 30.0                  # within this of upright counts as up (agents.first_up)
HOLD_LAST, HOLD_MIN = 20, 15       # held: at least HOLD_MIN of the last HOLD_LAST steps up
BOUND = envs.system(ACROBOT).max_torque
NEW_SEEDS = 100                    # the declared planner's confirmation episodes: seeds 100, 101, ...


def settings(budget) -> dict[str, dict]:
    """The planner settings compared: the book's sizes, each change alone, and together."""
    warm, wide = {"warm_start": True}, {"initial_std": BOUND}
    both = {**warm, **wide}
    return {"the book's CEM": {}, "warm start": warm, "f_0 at the torque bound": wide,
            f"horizon {budget.cem_horizon + 10}": {"horizon": budget.cem_horizon + 10},
            f"{2 * budget.cem_iterations} iterations": {"iterations": 2 * budget.cem_iterations},
            "warm start, f_0 at the bound": both,
            f"warm start, f_0 at the bound, horizon {budget.cem_horizon + 10}":
                {**both, "horizon": budget.cem_horizon + 10},
            f"warm start, f_0 at the bound, {2 * budget.cem_iterations} iterations":
                {**both, "iterations": 2 * budget.cem_iterations}}


def held(run: dict) -> bool:
    """Whether an episode holds the tip up: at least HOLD_MIN of its last HOLD_LAST steps within
    UP_DEGREES of upright."""
    last = np.abs(goal_angles(run)[-HOLD_LAST:])
    return int((last < UP_DEGREES).sum()) >= HOLD_MIN


def setting_row(name: str, config, env, budget, first_seed: int = 0) -> dict:
    runs = run_episodes(env, TrueDynamics(env), observed_reward(env), budget, config=config,
                        propagation=BOOK_PROPAGATION, first_seed=first_seed)
    mean, std, returns = returns_summary(runs)
    ups = [first_up(run, UP_DEGREES) for run in runs]
    holds = [held(run) for run in runs]
    seconds = float(np.median(np.concatenate([run["plan_time_s"] for run in runs])))
    return {"quantity": f"Acrobot on its simulator, {name}: episodes that hold the tip up (of {len(runs)})",
            "value": int(sum(holds)), "thesis": None,
            "note": f"brought up in {sum(u is not None for u in ups)}; return {mean:.2f} +- {std:.2f} "
                    f"of at most {budget.control_steps}; {seconds:.2f} s per action",
            "data": {"setting": name, "cem": config.fields(), "first_seed": first_seed, "returns": returns.tolist(),
                     "return": mean, "return_std": std, "first_up": ups, "held": holds,
                     "up_steps": [int((np.abs(goal_angles(run)) < UP_DEGREES).sum()) for run in runs],
                     "seconds_per_action": seconds}}


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    env = gymnasium.make(ACROBOT)
    cache = cache_dir() / "experiments" / "acrobot_planner"
    rows = []
    declared = f"the Acrobot's planner (AcrobotEnv.planner), new episodes (seeds {NEW_SEEDS} on)"
    runs = [(name, cem_config(budget).replace(**changes), 0) for name, changes in settings(budget).items()]
    runs.append((declared, cem_config(budget, ACROBOT), NEW_SEEDS))
    for name, config, first_seed in runs:
        spec = {"setting": name, "cem": config.fields(), "steps": budget.control_steps,
                "episodes": budget.control_episodes}
        key = artefact_key({**spec, "first_seed": first_seed} if first_seed else spec)
        row = cached_row(cache, key, lambda: setting_row(name, config, env, budget, first_seed))
        print(row["quantity"], row["value"], row["note"], flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
