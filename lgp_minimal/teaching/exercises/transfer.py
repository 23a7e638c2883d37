"""Checkers of the transfer exercises (Section 5.9, exercises/05_9_transfer_exercises.ipynb): transfer
by new evidence, ``check_update_evidence``, and the plan error, ``check_plan_error``."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ...dynamics import GPDynamics, transitions
from ...metrics import plan_error
from .compare import DT, CheckFailed, call_student, compare


def check_update_evidence(student_update: Callable, seed: int = 26) -> None:
    """Check ``student_update(model: GPDynamics, rollouts) -> None``: the evidence replaced by the
    transitions of ``rollouts`` (of the changed system), the hyperparameters kept (Section 5.9)."""
    from ...data import collect_rollouts

    old = collect_rollouts("lgp/Pendulum-v0", 3, 10, seed=seed, cache=False, progress=False)
    new = collect_rollouts("lgp/Pendulum-v0", 2, 10, seed=seed + 1, cache=False, progress=False, mass=0.2)
    model = GPDynamics(3, 1)
    model.fit(*transitions(old.states, old.actions), iterations=5, progress=False)
    hyper = {n: getattr(model.gp, n).detach().clone() for n in ("lengthscale", "outputscale", "noise")}
    call_student(student_update, model, new)
    S, A, S2 = transitions(new.states, new.actions)
    case = "2 new rollouts of 10 steps with mass 0.2"
    if model.gp.train_x.shape[0] == S.shape[0] + 3 * 10:
        raise CheckFailed("the new transitions were added to the old ones; Section 5.9 replaces the evidence")
    compare("the GP's inputs [s_t, a_t]", model.gp.train_x, torch.cat([S, A], -1).to(DT), case)
    compare("the GP's targets s_{t+1}", model.gp.train_y, S2.to(DT), case)
    for name, value in hyper.items():
        compare(f"the {name} (new evidence, same hyperparameters: no refit)", getattr(model.gp, name).detach(),
                value, case)
    print("check_update_evidence: new evidence, same hyperparameters")


def check_plan_error(student_plan_error: Callable, n_cases: int = 10, seed: int = 27) -> None:
    """Check ``student_plan_error(plans (T, H, S), beliefs (T, S), k) -> float``: how far the states a
    plan predicted for its first k steps are from the states then reached (Section 5.9)."""
    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        T, H, S = int(rng.integers(4, 12)), 6, 3
        k = int(rng.integers(1, H))
        plans, beliefs = rng.normal(size=(T, H, S)), rng.normal(size=(T, S))
        expected = plan_error(plans, beliefs, k)
        shifted = float(np.mean([np.linalg.norm(plans[t][j] - beliefs[t + j]) for t in range(T) for j in range(k)
                                 if t + j < T]))
        squared = float(np.mean([np.sum((plans[t][j] - beliefs[t + j + 1]) ** 2) for t in range(T)
                                 for j in range(k) if t + j + 1 < T]))
        got = float(call_student(student_plan_error, plans, beliefs, k))
        compare("the plan error", torch.tensor(got, dtype=DT), torch.tensor(expected, dtype=DT),
                f"T={T} steps, k={k}", rtol=1e-9,
                diagnoses={"plan_t[j] is compared with belief_{t+j}: the plan's first state is the "
                           "next one, s_{t+1}": torch.tensor(shifted, dtype=DT),
                           "the squared distance is averaged instead of the distance": torch.tensor(squared, dtype=DT)})
    print(f"check_plan_error: correct on {n_cases} random cases")
