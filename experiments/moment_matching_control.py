"""Planning with moment matching (Section 4.6.2) in the MPC loop, against mean propagation.

The thesis propagated only the mean because moment matching was too slow for CEM (about 5.5 hours
per action at J = 10000 in its estimate). With ``moment_matching`` batched over candidates, CEM can
rank action sequences by their expected return under the propagated Gaussian belief (the reward
averaged over the belief with sigma points, ``propagation.expected_planned_return``). This script runs
one Pendulum swing-up with each propagation at the same reduced sizes (J = ``mm_candidates``,
I = ``mm_iterations``, K = J / 10, N = ``mm_planning_evidence`` evidence points: a random subset of
the physical GP's data with its hyperparameters) and writes the returns and the time per action to
``experiments/results/moment_matching_control.json``, which chapter 5.8 renders.

    LGP_BUDGET=cpu python experiments/moment_matching_control.py [--results-dir DIR]
"""
from __future__ import annotations

import copy

import gymnasium
import numpy as np
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal.control import mpc_episode
from lgp_minimal.propagation import MeanPropagation, MomentMatching
from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import transitions
from lgp_minimal.recipes import moment_matching_cem_config, physical_gp_recipe
from lgp_minimal.results import run_experiment
from lgp_minimal.trained_models import get_model
from lgp_minimal.true_dynamics import observed_reward

PENDULUM = "lgp/Pendulum-v0"


def measure(budget) -> list[dict]:
    env = gymnasium.make(PENDULUM)
    reward = observed_reward(env)
    physical = get_model(physical_gp_recipe(PENDULUM, budget), progress=False).model
    data = collect_rollouts(PENDULUM, budget.dynamics_rollouts, budget.dynamics_length, seed=2000, progress=False)
    S, A, S2 = transitions(data.states, data.actions)
    keep = torch.randperm(len(S), generator=torch.Generator().manual_seed(0))[:budget.mm_planning_evidence]
    small = copy.deepcopy(physical)
    small.set_data(S[keep], A[keep], S2[keep])
    config = moment_matching_cem_config(budget)
    label = f"J={config.candidates}, I={config.iterations}, K={config.elites}, N={len(keep)}"
    rows = []
    # both in float64, as moment matching computes
    for name, propagation in (("moment matching", MomentMatching()), ("mean", MeanPropagation())):
        run = mpc_episode(env, small, reward, budget.control_steps, config, propagation=propagation,
                          seed=0, progress=False)
        per_action = float(np.median(run["plan_time_s"]))
        rows.append({"quantity": f"{name} propagation: return over {budget.control_steps} steps",
                     "value": run["return"], "note": f"{label}; {per_action:.3f} s per action (median)"})
        print(rows[-1]["quantity"], f"{run['return']:.2f}", rows[-1]["note"], flush=True)
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
