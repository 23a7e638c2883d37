"""CartPole balancing, where the thesis failed (Section 5.8), with the agents in turn.

From the upright start, for ``control_steps`` model steps of action repeat 3 (the CartPole models'
time step, Section 5.7.2), this script counts how many steps the pole stays up (|theta| < 0.5 rad
from the start on) for

1. CEM on the simulator at the models' time step (can it be done at these sizes at all?);
2. the physical GP fitted on 15 x 75 random transitions (``physical_gp_recipe``);
3. the joint latent model of Section 5.7 (first joint seed) with a reward MLP on its latents;
4. the same latent model with on-policy data (Chapter 6): plan and act, add the episode's encoded
   transitions to the GP's evidence, refit the GP's hyperparameters (the networks stay fixed),
   for ``on_policy_rounds`` rounds;
5. the levers that might put the velocities into the latent state, one joint model each, trained
   like the first (same seed, warm start, prediction term, evidence and gradient steps) with one
   change (``lever_recipes``), each with its own reward MLP, from random data and after the on-policy
   rounds:
   - "motion term": the motion term of chapter 5.5 (lambda = ``MOTION_WEIGHT``) added to the
     reconstruction of the joint objective, the remedy that put the velocity into the Pendulum AE;
   - "500 sequences": the thesis's 500 training sequences instead of ``joint_sequences``, for a
     fifth of the epochs (the same number of gradient steps; its validation and test sequences
     are drawn anew with the larger set);
   - both together, with the motion term's weight scaled to the joint objective's Gaussian
     likelihood (``JOINT_MOTION_WEIGHT``, derived there), after the first lever's lambda = 20
     had blurred the angle (its read-out worse than without the term);

and what each latent state holds: Section 5.3's read-out (``LatentAgent.readout``: one RBF
support-vector regressor per physical state dimension, fitted on the training encodings, tested on
the test sequences), as the RMSE relative to each dimension's spread (0: read off exactly; 1: no
better than its mean). It
writes everything to ``experiments/results/cartpole_balance.json``, which chapter 5.8 renders.

    LGP_BUDGET=cpu python experiments/cartpole_balance.py [--results-dir DIR]

The levers' joint models train on first use and are then read from the cache (at ``cpu`` 26-44
min each with one torch thread on a 2-core AMD EPYC that ran other work beside them; resumable
from their checkpoints in the cache).
"""
from __future__ import annotations

import copy

import gymnasium
import torch

from lgp_minimal import get_device
from lgp_minimal.agents import BOOK_PROPAGATION, latent_agent, steps_up
from lgp_minimal.control import mpc_episode, on_policy_mpc
from lgp_minimal import envs
from lgp_minimal.recipes import MOTION_WEIGHT, Recipe, cem_config, joint_recipe, physical_gp_recipe
from lgp_minimal.results import run_experiment
from lgp_minimal.trained_models import get_model
from lgp_minimal.true_dynamics import TrueDynamics, observed_reward

CARTPOLE = "lgp/CartPole-v0"
REPEAT = envs.system(CARTPOLE).action_repeat
STATE_NAMES = ["x", "x_dot", "cos theta", "sin theta", "theta_dot"]
THESIS_SEQUENCES = 500                               # the thesis's training sequences (Section 5.7.2)
# The AE's lambda scaled to the joint objective's Gaussian likelihood. Per pixel and per logit l of
# the decoder (x = sigmoid(l)), the AE's BCE has the gradient x - o and its motion term
# 2 lambda dx x(1 - x) (dx: the error of the frame difference); the joint objective's
# 1/2 (o - x)^2 has (x - o) x(1 - x) and its motion term the same 2 lambda dx x(1 - x). The ratio
# of the two is 2 lambda x(1 - x) in the AE and 2 lambda in the joint model, so the AE's balance
# at a mid-grey pixel (x(1 - x) = 1/4) is lambda / 4 in the joint objective.
JOINT_MOTION_WEIGHT = MOTION_WEIGHT / 4


def lever_recipes(budget) -> dict[str, Recipe]:
    """The joint models of the levers: the first joint recipe with one change each. The sequences'
    lever has the thesis's 500 (``cpu``: 5 times its 100; ``ci``, a smoke test, 5 times its own)."""
    base = joint_recipe(CARTPOLE, budget, budget.joint_seeds[0])
    data = base.config["data"]
    n = min(THESIS_SEQUENCES, 5 * data["split"][0])
    scale = n / data["split"][0]
    more = {**data, "split": [n, *data["split"][1:]]}
    sequences = {"data": more, "epochs": max(1, round(base.config["epochs"] / scale))}
    changes = {"motion term": {"motion": MOTION_WEIGHT}, f"{n} sequences": sequences,
               f"motion term (lambda {JOINT_MOTION_WEIGHT:g}) and {n} sequences":
                   {"motion": JOINT_MOTION_WEIGHT, **sequences}}
    return {lever: Recipe(f"{base.name}, {lever}", "joint", {**base.config, **change}, base.init_from)
            for lever, change in changes.items()}


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    device = get_device()
    T, env = budget.control_steps, gymnasium.make(CARTPOLE)
    true_reward = observed_reward(env)
    step_reward = lambda s, a: REPEAT * true_reward(s, a)     # one model step is 3 environment steps
    mpc = dict(propagation=BOOK_PROPAGATION, start="upright", action_repeat=REPEAT, progress=False)
    config = cem_config(budget)
    episode = lambda model, reward: mpc_episode(env, model, reward, T, config, seed=0, **mpc)
    runs = {("CEM on the simulator", "reference"): episode(TrueDynamics(env, action_repeat=REPEAT), step_reward)}
    physical = get_model(physical_gp_recipe(CARTPOLE, budget, REPEAT), progress=False).model
    runs[("physical GP, random data", "random data")] = episode(physical, step_reward)
    rows = []

    def report(new_runs, model=None):
        new = [{"quantity": f"{name}: steps with the pole up (of {T})", "value": steps_up(run),
                "note": f"return {run['return']:.1f} of at most {REPEAT * T}",
                "data": {"model": model or name.split(",")[0], "stage": stage, "return": float(run["return"])}}
               for (name, stage), run in new_runs.items()]
        for row in new:
            print(row["quantity"], row["value"], row["note"], flush=True)
        rows.extend(new)

    report(runs)
    agents = {"": joint_recipe(CARTPOLE, budget, budget.joint_seeds[0])}
    agents.update({f", {lever}": recipe for lever, recipe in lever_recipes(budget).items()})
    for label, recipe in agents.items():
        agent = latent_agent(recipe, device=device)
        model = f"latent GP{label}" if label else "latent GP"
        runs = {(f"latent GP (joint{label}), random data", "random data"): episode(agent.model, agent.reward)}
        rounds = on_policy_mpc(env, copy.deepcopy(agent.model), agent.reward, rounds=budget.on_policy_rounds,
                               steps=T, config=config, refit_iterations=max(1, budget.dynamics_iterations // 3),
                               seed=1, **mpc)
        for k, run in enumerate(rounds):
            runs[(f"latent GP{label}, on-policy round {k + 1} (evidence {run['evidence']})",
                  f"on-policy round {k + 1}")] = run
        report(runs, model)
        relative = agent.readout()
        state = f"latent state{label}" if label else "latent state"
        rows.extend({"quantity": f"{state}: relative read-out RMSE of {name}", "value": float(v),
                     "note": "SVR read-out (Section 5.3), test RMSE / std",
                     "data": {"model": model, "stage": "read-out", "dimension": name}}
                    for name, v in zip(STATE_NAMES, relative))
        print(f"{state}: relative read-out RMSE " + ", ".join(f"{n} {v:.2f}" for n, v in zip(STATE_NAMES, relative)),
              flush=True)
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
