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

and what the latent state holds: Section 5.3's read-out (``LatentAgent.readout``: one RBF
support-vector regressor per physical state dimension, fitted on the training encodings, tested on
the test sequences), as the RMSE relative to each dimension's spread (0: read off exactly; 1: no
better than its mean). It
writes everything to ``experiments/results/cartpole_balance.json``, which chapter 5.8 renders.

    LGP_BUDGET=cpu python experiments/cartpole_balance.py [--results-dir DIR]
"""
from __future__ import annotations

import copy

import gymnasium
import numpy as np
import torch

from lgp_minimal.envs import angle_normalize  # (importing envs registers the environments)
from lgp_minimal import get_device
from lgp_minimal.agents import BOOK_PROPAGATION, latent_agent
from lgp_minimal.control import mpc_episode, on_policy_mpc
from lgp_minimal.latent_training import ACTION_REPEAT
from lgp_minimal.recipes import cem_config, joint_recipe, physical_gp_recipe
from lgp_minimal.results import run_experiment
from lgp_minimal.trained_models import get_model
from lgp_minimal.true_dynamics import TrueDynamics, observed_reward

CARTPOLE = "lgp/CartPole-v0"
REPEAT = ACTION_REPEAT[CARTPOLE]
STATE_NAMES = ["x", "x_dot", "cos theta", "sin theta", "theta_dot"]


def steps_up(run: dict) -> int:
    """Model steps from the start until |theta| first reaches 0.5 rad (all of them if never)."""
    theta = angle_normalize(run["states"][1:, 2])
    down = np.flatnonzero(np.abs(theta) >= 0.5)
    return int(down[0]) if len(down) else len(theta)


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    device = get_device()
    T, env = budget.control_steps, gymnasium.make(CARTPOLE)
    true_reward = observed_reward(env)
    step_reward = lambda s, a: REPEAT * true_reward(s, a)     # one model step is 3 environment steps
    mpc = dict(propagation=BOOK_PROPAGATION, start="upright", action_repeat=REPEAT, progress=False)
    config = cem_config(budget)
    episode = lambda model, reward: mpc_episode(env, model, reward, T, config, seed=0, **mpc)
    runs = {"CEM on the simulator": episode(TrueDynamics(env, action_repeat=REPEAT), step_reward)}
    physical = get_model(physical_gp_recipe(CARTPOLE, budget, REPEAT), progress=False).model
    runs["physical GP, random data"] = episode(physical, step_reward)
    agent = latent_agent(joint_recipe(CARTPOLE, budget, budget.joint_seeds[0]), device=device)
    runs["latent GP (joint), random data"] = episode(agent.model, agent.reward)
    rounds = on_policy_mpc(env, copy.deepcopy(agent.model), agent.reward, rounds=budget.on_policy_rounds, steps=T,
                           config=config, refit_iterations=max(1, budget.dynamics_iterations // 3), seed=1,
                           **mpc)
    for k, run in enumerate(rounds):
        runs[f"latent GP, on-policy round {k + 1} (evidence {run['evidence']})"] = run
    rows = [{"quantity": f"{name}: steps with the pole up (of {T})", "value": steps_up(run),
             "note": f"return {run['return']:.1f} of at most {REPEAT * T}"} for name, run in runs.items()]
    for row in rows:
        print(row["quantity"], row["value"], row["note"], flush=True)

    relative = agent.readout()
    rows += [{"quantity": f"latent state: relative read-out RMSE of {name}", "value": float(v),
              "note": "SVR read-out (Section 5.3), test RMSE / std"} for name, v in zip(STATE_NAMES, relative)]
    print("relative read-out RMSE: " + ", ".join(f"{n} {v:.2f}" for n, v in zip(STATE_NAMES, relative)))
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
