"""Checkers of the GP-dynamics exercises (Sections 4.2, 4.6.1,
exercises/05_6_gp_dynamics_on_states_exercises.ipynb): ``check_dynamics_mean``,
``check_mean_propagation``."""
from __future__ import annotations

from typing import Callable

import torch

from ...gp import GP
from .compare import DT, call_student, compare


def check_dynamics_mean(student_mean: Callable, n_cases: int = 10, seed: int = 5) -> None:
    """Check ``student_mean(S, A, S_next, states, actions, lengthscale (E, D), outputscale (E,),
    noise (E,)) -> (B, E)``: the identity-mean posterior mean of Section 4.2."""
    from ...dynamics import GPDynamics

    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        N, B, E, Adim = (int(v) for v in torch.randint(2, 9, (4,), generator=g))
        Adim = 1 + Adim % 2
        S, A = torch.randn(N, E, generator=g, dtype=DT), torch.randn(N, Adim, generator=g, dtype=DT)
        S_next = S + 0.3 * torch.sin(S + A.sum(-1, keepdim=True))
        states, actions = torch.randn(B, E, generator=g, dtype=DT), torch.randn(B, Adim, generator=g, dtype=DT)
        hyp = dict(lengthscale=torch.rand(E, E + Adim, generator=g, dtype=DT) + 0.5,
                   outputscale=torch.rand(E, generator=g, dtype=DT) + 0.2,
                   noise=torch.rand(E, generator=g, dtype=DT) * 0.1 + 0.01)
        model = GPDynamics(E, Adim, noise_bound=0.0)
        model.set_data(S, A, S_next)
        model.gp.set_hyperparameters(**hyp)
        expected = model.predict_mean(states, actions)
        diagnoses = {"the identity mean is missing (that is a zero-mean GP on s_next)":
                     zero_mean_prediction(S, A, S_next, states, actions, hyp),
                     "the mean is added but the GP was fitted to S_next instead of S_next - S":
                     states + zero_mean_prediction(S, A, S_next, states, actions, hyp)}
        got = call_student(student_mean, S, A, S_next, states, actions, *hyp.values())
        compare("the predicted next-state mean", got, expected,
                f"N={N} transitions, B={B} queries, S={E} state and A={Adim} action dimensions",
                diagnoses=diagnoses)
    print(f"check_dynamics_mean: correct on {n_cases} random cases")


def zero_mean_prediction(S, A, S_next, states, actions, hyp):
    """The posterior mean of a zero-mean GP fitted to ``S_next`` (a slip ``check_dynamics_mean`` names)."""
    gp = GP(torch.cat([S, A], -1), S_next, noise_bound=0.0, **hyp)
    with torch.no_grad():
        return gp.predict(torch.cat([states, actions], -1))[0]


class _FunctionModel:
    """Wraps predict(states, actions) -> next states as a model for ``mean_propagation``."""

    def __init__(self, fn):
        self.fn = fn

    def predict_mean(self, states, actions, dtype=None):
        return self.fn(states, actions)


def check_mean_propagation(student_propagation: Callable, n_cases: int = 10, seed: int = 6) -> None:
    """Check ``student_propagation(predict, s0 (B, S), actions (B, H, A)) -> (B, H, S)``,
    where ``predict(states (B, S), actions (B, A))`` returns next states (B, S)."""
    from ...propagation import mean_propagation

    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        B, H, S = (int(v) for v in torch.randint(1, 7, (3,), generator=g))
        W = torch.randn(S + 1, S, generator=g, dtype=DT) * 0.5

        def predict(states, actions):
            return states + torch.tanh(torch.cat([states, actions], -1) @ W)

        s0 = torch.randn(B, S, generator=g, dtype=DT)
        actions = torch.randn(B, H, 1, generator=g, dtype=DT)
        expected = mean_propagation(_FunctionModel(predict), s0, actions)
        with_start = torch.cat([s0[:, None], expected[:, :-1]], 1)
        diagnoses = {"s0 is included as the first predicted state (return s_1 .. s_H)": with_start}
        if H > 1:
            diagnoses["every step starts again from s0 instead of the previous prediction"] = \
                torch.stack([predict(s0, actions[:, t]) for t in range(H)], 1)
        got = call_student(student_propagation, predict, s0, actions)
        compare("the propagated states", got, expected, f"B={B} sequences of H={H} steps, S={S}",
                diagnoses=diagnoses)
    print(f"check_mean_propagation: correct on {n_cases} random cases")
