"""Sparse GPs on physical states (chapter 6.1): error against cost for subset-of-data and SGPR, and
planning through moment matching at the same cost per action.

1. Error against cost. On random Pendulum rollouts of ``dynamics_length`` steps, 4.5 times
   ``gp_evidence`` transitions (60 x 75 = 4500 at ``cpu``), Section 5.6's GP dynamics model is fitted (Adam 0.1, the
   priors and penalty, ``dynamics_iterations`` steps) four times as an exact GP on a random subset of
   n transitions (subset of data, SoD) and five times as a sparse GP on all of them with M inducing
   inputs (the collapsed bound, SGPR); each row records the fit's seconds and the one-step RMSE on
   10 further rollouts. n and M scale with ``gp_evidence``: n = 1/8 .. 1 times it, M = 2.5 .. 30 %.
2. Moment matching in the MPC loop (as ``moment_matching_control.py``: J = ``mm_candidates``,
   I = ``mm_iterations``, K = J / 10). One swing-up plans through a sparse GP with
   ``mm_planning_evidence`` inducing inputs fitted on all the physical GP's transitions; the same
   episode through an exact GP on a random subset of as many of them with the physical GP's
   hyperparameters is ``moment_matching_control.py``'s (chapter 5.8's). Side by side, from the
   hanging start, one CEM action of each, and of the exact GP on all its transitions (too slow for
   an episode), are timed.

Every fit and episode runs with the torch threads the machine gives. Writes
``experiments/results/sparse_gps.json``, which chapter 6.1 renders.

    LGP_BUDGET=cpu python experiments/sparse_gps.py [--results-dir DIR]
"""
from __future__ import annotations

import copy
import time

import gymnasium
import numpy as np
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal.control import mpc_episode
from lgp_minimal.propagation import MomentMatching
from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import GPDynamics, transitions
from lgp_minimal.planning import cem
from lgp_minimal.recipes import GP_FIT, PHYSICAL_DATA_SEED, moment_matching_cem_config, physical_gp_recipe
from lgp_minimal.results import run_experiment
from lgp_minimal.sparse_gp import SparseGP
from lgp_minimal.trained_models import get_model
from lgp_minimal.true_dynamics import observed_reward

PENDULUM = "lgp/Pendulum-v0"
SOD_SCALES = (0.125, 0.25, 0.5, 1.0)               # n / gp_evidence
INDUCING_SCALES = (0.025, 0.05, 0.1, 0.2, 0.3)     # M / gp_evidence
DATA_SCALE = 4.5                                   # transitions / gp_evidence (4500 at cpu)


def fit_row(method: str, size: int, data, test, budget) -> dict:
    S, A, S2 = data
    if method == "SoD":
        keep = torch.randperm(len(S), generator=torch.Generator().manual_seed(size))[:size]
        model, fit_data = GPDynamics(3, 1), (S[keep], A[keep], S2[keep])
    else:
        model, fit_data = GPDynamics(3, 1, gp_factory=SparseGP.factory(size)), (S, A, S2)
    t0 = time.perf_counter()
    history = model.fit(*fit_data, iterations=budget.dynamics_iterations, lr=GP_FIT["lr"], progress=False)
    seconds = time.perf_counter() - t0
    rmse = model.one_step_rmse(*test)
    label = f"n = {size} of {len(S)}" if method == "SoD" else f"M = {size}, all {len(S)}"
    row = {"quantity": f"{method} ({label}): one-step RMSE", "value": rmse,
           "note": f"fit {seconds:.1f} s, {budget.dynamics_iterations} Adam steps",
           "data": {"method": method, "size": size, "fit_s": seconds, "rmse": rmse,
                    "objective_per_point": float(history["mll"][-1].sum()) / len(fit_data[0])}}
    print(row["quantity"], f"{rmse:.4f}", row["note"], flush=True)
    return row


def planning_rows(budget) -> list[dict]:
    env = gymnasium.make(PENDULUM)
    reward = observed_reward(env)
    physical = get_model(physical_gp_recipe(PENDULUM, budget), progress=False).model
    data = collect_rollouts(PENDULUM, budget.dynamics_rollouts, budget.dynamics_length,
                            seed=PHYSICAL_DATA_SEED, progress=False)
    S, A, S2 = transitions(data.states, data.actions)
    n = budget.mm_planning_evidence
    keep = torch.randperm(len(S), generator=torch.Generator().manual_seed(0))[:n]
    subset = copy.deepcopy(physical)
    subset.set_data(S[keep], A[keep], S2[keep])
    sparse = GPDynamics(3, 1, gp_factory=SparseGP.factory(n))
    gp = physical.gp
    sparse.set_data(S, A, S2)
    sparse.gp.set_hyperparameters(gp.lengthscale.detach(), gp.outputscale.detach(), gp.noise.detach())
    t0 = time.perf_counter()
    sparse.fit(S, A, S2, iterations=budget.dynamics_iterations, lr=GP_FIT["lr"], progress=False)
    fit_s = time.perf_counter() - t0
    config = moment_matching_cem_config(budget)
    label = f"J={config.candidates}, I={config.iterations}, K={config.elites}"
    run = mpc_episode(env, sparse, reward, budget.control_steps, config, propagation=MomentMatching(),
                      seed=0, progress=False)
    rows = [{"quantity": f"moment matching, sparse GP: return over {budget.control_steps} steps",
             "value": run["return"],
             "note": f"{label}, M = {n}, all {len(S)}, fit {fit_s:.1f} s; "
                     f"{float(np.median(run['plan_time_s'])):.3f} s per action (median)",
             "data": {"model": "sparse GP", "return": run["return"],
                      "per_action_s": float(np.median(run["plan_time_s"]))}}]
    print(rows[-1]["quantity"], f"{run['return']:.2f}", rows[-1]["note"], flush=True)
    # one CEM action of each planner from the hanging start, side by side
    belief = torch.as_tensor(env.unwrapped.observe(np.array([np.pi, 0.0]))[None], dtype=torch.float64)[0]
    for name, model, size in (("exact GP, subset of data", subset, f"N = {n} of {len(S)}"),
                              ("sparse GP", sparse, f"M = {n}, all {len(S)}"),
                              ("exact GP, all data", physical, f"N = {len(S)}")):
        t0 = time.perf_counter()
        cem(lambda a: MomentMatching().returns(model, reward, belief, a), config, 1, (-2.0, 2.0), seed=0)
        seconds = time.perf_counter() - t0
        rows.append({"quantity": f"moment matching, {name}: seconds for one action", "value": seconds,
                     "note": f"{label}, {size}; from the hanging start",
                     "data": {"model": name, "one_action_s": seconds, "size": size}})
        print(rows[-1]["quantity"], f"{seconds:.2f}", flush=True)
    return rows


def study_data(budget):
    """The study's training and held-out transitions, each (S, A, S')."""
    n_rollouts = -(-round(DATA_SCALE * budget.gp_evidence) // budget.dynamics_length)     # ceil
    data = collect_rollouts(PENDULUM, n_rollouts, budget.dynamics_length, seed=4000, progress=False)
    test = collect_rollouts(PENDULUM, 10, budget.dynamics_length, seed=5000, progress=False)
    return transitions(data.states, data.actions), transitions(test.states, test.actions)


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    train, test = study_data(budget)
    GPDynamics(3, 1).fit(*(t[:50] for t in train), iterations=2, progress=False)   # warm-up, not timed
    rows = [fit_row("SoD", round(s * budget.gp_evidence), train, test, budget) for s in SOD_SCALES]
    rows += [fit_row("SGPR", round(s * budget.gp_evidence), train, test, budget) for s in INDUCING_SCALES]
    return rows + planning_rows(budget)


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
