"""The joint latent model with a sparse GP (chapter 6.1): the SVGP bound on minibatches of all the
transitions against the thesis's subset-of-data MLL, beside each other.

Two Pendulum joint models of the same seed (the first joint seed), warm start, networks, prediction
term, epochs and data: the book's (term III of Eq. (4.4.19) is the exact MLL of each minibatch; the
GP's evidence a random subset of ``gp_evidence`` transitions; ``recipes.joint_recipe``) and the
sparse one (III the SVGP bound with ``recipes.SPARSE_INDUCING`` inducing inputs, scaled to all the
transitions; its posterior the collapsed optimum on all of them; ``recipes.sparse_joint_recipe``).
For each, from the store: Fig. 5.20's image error 1 to 10 steps ahead on the test sequences, the
read-out of the physical state from the latent state (Section 5.3, relative), the training time,
and Table 5.4's swing-up return over ``control_episodes`` episodes with its reward model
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
from lgp_minimal.swing_up import THESIS, agent_row, row_key
from lgp_minimal.trained_models import get_model

HORIZON = 10                                   # Fig. 5.20's prediction steps


def agents(budget) -> list[tuple[str, str, object]]:
    seed = budget.joint_seeds[0]
    return [(f"joint model, subset of data, seed {seed}", "the book's joint model: exact MLL of each minibatch",
             joint_recipe(PENDULUM, budget, seed)),
            (f"joint model, sparse GP, seed {seed}", "beyond the thesis: the SVGP bound on all transitions",
             sparse_joint_recipe(PENDULUM, budget, seed))]


def agent_study(budget, device=None, cache=None, report=None) -> list[dict]:
    env = gymnasium.make(PENDULUM)
    rows = []
    for agent, role, recipe in agents(budget):
        def compute():
            row = agent_row(agent, role, recipe, THESIS, env, budget, device, 0)
            got = get_model(recipe, device=device, progress=False)
            test = rollouts(recipe.config["data"], progress=False)[2]         # the test sequences
            errors = latent_multistep_errors(got.model, test, min(HORIZON, test.length))
            row["data"].update({"image_sse": [float(v) for v in errors["image_sse"]],
                                "train_seconds": got.seconds, "model_key": recipe.key,
                                "inducing": recipe.config.get("inducing", 0),
                                "evidence": recipe.config["evidence"]})
            return row
        key = artefact_key({"study": "sparse_joint", "row": row_key(agent, recipe, budget)})
        rows.append(cached_row(cache, key, compute))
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
