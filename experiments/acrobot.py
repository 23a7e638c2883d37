"""The whole pipeline on the book's third system, the Acrobot from pixels (chapter 6.2).

``lgp/Acrobot-v0`` (``lgp_minimal.envs.acrobot``: gymnasium Acrobot-v1's equations with a
continuous torque, DM-Control's swing-up reward) goes through every step the book takes for the
Pendulum, with the same budget and code: random rollouts, its autoencoder and the book's joint
latent GP model (prediction term, warm start from the autoencoder) with the reward MLP, and a GP
on physical states (``recipes.system_recipes``, all in the store). Then the control study of
``lgp_minimal.swing_up.system_study``: ``control_episodes`` CEM-MPC episodes from hanging
(episode e with seed e) with the simulator, the physical GP and the latent agent, each with its
returns, first step within 30 degrees of upright (both links), angle held over the last 20 steps
and seconds per action; the latent agent with the read-out of each coordinate from its
latent state (Section 5.3, relative: 0 read off exactly, 1 no better than the mean; per coordinate
of the observed state: cos and sin of each angle, then the two velocities). A last row
holds the models' prediction errors on the joint model's test sequences: the joint model's image
error 1 to 10 steps ahead (Fig. 5.20's measure) and the physical GP's one-step RMSE per
observed coordinate, with their training times.

Writes ``experiments/results/acrobot.json``, which chapter 6.2 renders. Each agent's row is kept
in the cache as it is finished; delete ``~/.cache/lgp/experiments/acrobot/`` after changing the
code.

    LGP_BUDGET=cpu python experiments/acrobot.py [--results-dir DIR]
"""
from __future__ import annotations

import torch

from lgp_minimal import get_device
from lgp_minimal.data import cache_dir
from lgp_minimal.dynamics import transitions
from lgp_minimal.latent_training import latent_multistep_errors
from lgp_minimal.recipes import rollouts, system_recipes
from lgp_minimal.results import run_experiment
from lgp_minimal.swing_up import system_study
from lgp_minimal.trained_models import get_model

ACROBOT = "lgp/Acrobot-v0"
HORIZON = 10                                   # Fig. 5.20's prediction steps


def model_errors(budget, device=None) -> dict:
    """The row of the models' prediction errors on the joint model's test sequences."""
    _, joint, _, physical = system_recipes(ACROBOT, budget)
    latent = get_model(joint, device=device, progress=False)
    gp = get_model(physical, device=device, progress=False)
    _, _, test = rollouts(joint.config["data"], progress=False)
    image = latent_multistep_errors(latent.model, test, min(HORIZON, test.length))["image_sse"]
    s, a, s_next = transitions(test.states, test.actions)
    rmse = gp.model.one_step_rmse(s, a, s_next, per_dimension=True)
    return {"quantity": "Acrobot, joint model: image error 10 steps ahead (test sequences)",
            "value": float(image[-1]), "thesis": None,
            "note": f"1 step {image[0]:.1f}; the physical GP's one-step RMSE per coordinate "
                    + ", ".join(f"{v:.3f}" for v in rmse.tolist()),
            "data": {"image_sse": [float(v) for v in image], "physical_rmse": rmse.tolist(),
                     "joint_seconds": latent.seconds, "physical_seconds": gp.seconds,
                     "joint_key": joint.key, "physical_key": physical.key}}


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    report = lambda row: print(row["quantity"], f"{row['value']:.2f}", row["note"], flush=True)
    rows = system_study(ACROBOT, budget, device=get_device(), cache=cache_dir() / "experiments" / "acrobot",
                        report=report)
    rows.append(model_errors(budget, get_device()))
    report(rows[-1])
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
