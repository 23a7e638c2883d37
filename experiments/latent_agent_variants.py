"""Two changes to the latent agent of Table 5.4, run as the chapter runs the agent itself.

Chapter 5.8's latent agent plans with the joint model of Section 5.7 and the thesis's reward MLP.
For each joint seed this script runs ``control_episodes`` swing-ups (seeds 0, 1, ...) with

1. the thesis's agent (as in the chapter's Table 5.4);
2. the same agent with its GP's hyperparameters refit on its evidence after the joint training
   (chapter 5.7's last section: a lower image error; does it plan better?);
3. the same agent with the reward MLP fitted on standardised inputs and rewards
   (``train_reward_model(..., standardize=True)``: a closer fit; does it plan better?),

and writes the returns, and where each agent holds the pendulum, to
``experiments/results/latent_agent_variants.json``, which chapter 5.8 renders.

    LGP_BUDGET=cpu python experiments/latent_agent_variants.py [--results-dir DIR]
"""
from __future__ import annotations


import gymnasium
import numpy as np
import torch

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal import get_device
from lgp_minimal.agents import hold_angle, latent_agent, returns_summary, run_episodes
from lgp_minimal.control import train_reward_model
from lgp_minimal.recipes import joint_recipe, refit_recipe
from lgp_minimal.results import run_experiment
from lgp_minimal.trained_models import get_model

PENDULUM = "lgp/Pendulum-v0"


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    device = get_device()
    env = gymnasium.make(PENDULUM)
    rows = []
    for seed in budget.joint_seeds:
        agent = latent_agent(joint_recipe(PENDULUM, budget, seed), device=device)
        refit = get_model(refit_recipe(PENDULUM, budget, seed), progress=False).model
        std_reward, std_history = train_reward_model(agent.z, agent.actions, agent.rewards, seed=0,
                                                     standardize=True)
        std_val = float(std_history["val_loss"][std_history["best_epoch"] - 1])
        variants = [("the thesis's agent", agent.model, agent.reward, f"reward validation MSE {agent.reward_val:.3f}"),
                    ("GP refit on its evidence", refit, agent.reward, "same networks, evidence and reward model"),
                    ("standardised reward model", agent.model, std_reward, f"reward validation MSE {std_val:.3f}")]
        for name, model, reward, note in variants:
            runs = run_episodes(env, model, reward, budget)
            mean, std, returns = returns_summary(runs)
            holds = [hold_angle(run) for run in runs]
            rows.append({"quantity": f"seed {seed}, {name}: return", "value": mean,
                         "note": f"std {std:.2f} over {len(runs)} episodes ({', '.join(f'{r:.1f}' for r in returns)}); {note}"})
            rows.append({"quantity": f"seed {seed}, {name}: degrees from upright where it holds", "value": float(np.mean(holds)),
                         "note": "mean of the episodes' last 20 steps"})
            print(rows[-2]["quantity"], f"{mean:.2f} +- {std:.2f}", f"held at {np.mean(holds):.1f} deg", flush=True)
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
