"""The joint latent model with a sparse GP (chapter 6.1): the SVGP bound on minibatches of all the
transitions against the thesis's subset-of-data MLL, beside each other.

Two Pendulum joint models of the same seed (the first joint seed), warm start, networks,
prediction term, epochs and data, both in the store: the book's (term III of Eq. (4.4.19) is the
exact MLL of each minibatch; the GP's evidence a random subset of ``gp_evidence`` transitions;
``recipes.joint_recipe``) and the sparse one (III the SVGP bound with ``gp_evidence / 2`` inducing
inputs, at the weight of the thesis's III, B/T times the bound of all the transitions; the posterior
the collapsed optimum on all of them; ``recipes.sparse_joint_recipe``).
For each: Fig. 5.20's image error 1 to 10 steps ahead on the test sequences, the
read-out of the physical state from the latent state (Section 5.3, relative), the training time
and validation curve, the GP's noise and signal variances and the latent states' spread, and
Table 5.4's swing-up return over ``control_episodes`` episodes with its reward model
(``swing_up.agent_row``, CEM with the budget's sizes), with the median seconds per action.

Writes ``experiments/results/sparse_joint.json``, which chapter 6.1 renders. Each agent's row is
kept in the cache as it is finished; delete ``~/.cache/lgp/experiments/sparse_joint/`` after
changing the code.

    LGP_BUDGET=cpu python experiments/sparse_joint.py [--results-dir DIR]
"""
from __future__ import annotations

import gymnasium
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal import get_device
from lgp_minimal.data import cache_dir
from lgp_minimal.latent_training import latent_multistep_errors
from lgp_minimal.recipes import PENDULUM, joint_recipe, rollouts, sparse_joint_recipe
from lgp_minimal.results import cached_row, run_experiment
from lgp_minimal.store import artefact_key
from lgp_minimal.swing_up import THESIS, agent_row, judged_return, row_key
from lgp_minimal.trained_models import get_model

HORIZON = 10                                   # Fig. 5.20's prediction steps


SPARSE = "sparse GP"            # the method of the sparse agent's row (no thesis value beside it)


def agents(budget) -> list[tuple[str, str, object, str]]:
    """(agent, role, recipe, method) of the study's rows."""
    seed = budget.joint_seeds[0]
    return [(f"joint model, subset of data, seed {seed}", "the book's joint model: exact MLL of each minibatch",
             joint_recipe(PENDULUM, budget, seed), THESIS),
            (f"joint model, sparse GP, seed {seed}",
             "beyond the thesis: the SVGP bound on all transitions, at a minibatch's weight",
             sparse_joint_recipe(PENDULUM, budget, seed), SPARSE)]


def agent_study(budget, device=None, cache=None, report=None) -> list[dict]:
    env = gymnasium.make(PENDULUM)
    rows = []
    for agent, role, recipe, method in agents(budget):
        def compute():
            row = agent_row(agent, role, recipe, method, env, budget, device, 0)
            got = get_model(recipe, device=device, progress=False)
            train, _, test = rollouts(recipe.config["data"], progress=False)
            errors = latent_multistep_errors(got.model, test, min(HORIZON, test.length))
            gp = got.model.gp_dynamics.gp
            row["data"].update({"image_sse": [float(v) for v in errors["image_sse"]],
                                "train_seconds": got.seconds, "model_key": recipe.key,
                                "inducing": recipe.config.get("inducing", 0),
                                "evidence": recipe.config["evidence"],
                                "best_epoch": int(got.history["best_epoch"]),
                                "val_one_step": [float(v) for v in got.history["val_one_step"]],
                                "gp_noise": gp.noise.tolist(), "gp_outputscale": gp.outputscale.tolist(),
                                "latent_std": got.model.encode_rollouts(train).std(0).tolist()})
            return row
        key = artefact_key({"study": "sparse_joint", "row": row_key(agent, recipe, budget, method=method)})
        rows.append(judged_return(cached_row(cache, key, compute)))
        if report is not None:
            report(rows[-1])
    return rows


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    report = lambda row: print(row["quantity"], f"{row['value']:.2f}", row["note"], flush=True)
    return agent_study(budget, device=get_device(), cache=cache_dir() / "experiments" / "sparse_joint",
                       report=report)


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
