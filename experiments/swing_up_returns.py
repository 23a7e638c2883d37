"""Table 5.4 over every joint seed: the swing-up returns of each agent, and what each latent seed holds.

Chapter 5.8 compares three agents that differ only in the model they plan with (CEM-MPC with mean
propagation, float32): the simulator, Section 5.6's GP on physical states, and the latent agent
(the joint model of Section 5.7 and the thesis's reward MLP) of every joint seed, and beyond the
thesis the same agent with its GP refit on its evidence, and the refit agent after
``on_policy_rounds`` swing-ups of its own added to its evidence and its reward model's data
(``lgp_minimal.agents.on_policy_agent``). Each runs
``control_episodes`` swing-ups from the hanging start (episode e with seed e). Per agent the
record holds the returns, the first step within 30 degrees of upright and the angle held over the
last 20 steps of every episode, and the median seconds per action; per latent seed also the
read-out of the physical state from its latent state, its 10-step image error, its reward model's
validation error and where that model peaks for the pendulum at rest
(``lgp_minimal.swing_up.swing_up_study``).

It writes ``experiments/results/swing_up_returns.json``, which chapter 5.8 renders at the same
budget (it runs one episode live). Each agent's row is kept in the cache as it is finished, so an
interrupted run, or a rerun with another seed, computes only what it lacks; delete
``~/.cache/lgp/experiments/swing_up_returns/`` after changing the code.

    LGP_BUDGET=cpu python experiments/swing_up_returns.py [--results-dir DIR]
"""
from __future__ import annotations

import torch

from lgp_minimal import get_device
from lgp_minimal.data import cache_dir
from lgp_minimal.results import run_experiment
from lgp_minimal.swing_up import swing_up_study


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    report = lambda row: print(row["quantity"], f"{row['value']:.2f}", row["note"], flush=True)
    return swing_up_study(budget, device=get_device(), cache=cache_dir() / "experiments" / "swing_up_returns",
                          report=report)


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
