"""Checker of the moment-matching exercise (Section 4.6.2,
exercises/04_6_sampling_trajectories_exercises.ipynb): ``check_mm_mean``."""
from __future__ import annotations

from typing import Callable

import torch

from ...gp import GP
from .compare import DT, call_student, compare


def check_mm_mean(student_mm_mean: Callable, n_cases: int = 10, seed: int = 7) -> None:
    """Check ``student_mm_mean(X (N, D), beta (N,), lengthscale (D,), outputscale (), m (D,),
    S (D, D)) -> ()``: the moment-matching predictive mean of one GP, Section 4.6.2."""
    from ...moment_matching import moment_matching

    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        N, D = (int(v) for v in torch.randint(2, 8, (2,), generator=g))
        X = torch.randn(N, D, generator=g, dtype=DT)
        gp = GP(X, torch.sin(X.sum(-1)), lengthscale=torch.rand(D, generator=g, dtype=DT) + 0.5,
                outputscale=torch.rand((), generator=g, dtype=DT) + 0.5, noise=0.05)
        m = 0.5 * torch.randn(D, generator=g, dtype=DT)
        A = 0.5 * torch.randn(D, D, generator=g, dtype=DT)
        S = A @ A.T + 0.05 * torch.eye(D, dtype=DT)
        with torch.no_grad():
            beta = gp.posterior().alpha[0]
            l, sf2 = gp.lengthscale[0], gp.outputscale[0]
            expected = moment_matching(gp, m[None], S[None])[0][0, 0]
            nu = X - m
            quad = (nu * torch.linalg.solve(S + torch.diag(l), nu.T).T).sum(-1)
            det = torch.det(S @ torch.diag(1 / l) + torch.eye(D, dtype=DT))
            wrong_lambda = sf2 * det ** -0.5 * (beta * torch.exp(-0.5 * quad)).sum()
            Lam = torch.diag(l**2)
            quad2 = (nu * torch.linalg.solve(S + Lam, nu.T).T).sum(-1)
            no_det = sf2 * (beta * torch.exp(-0.5 * quad2)).sum()
        got = call_student(student_mm_mean, X, beta, l, sf2, m, S)
        if isinstance(got, torch.Tensor) and got.numel() == 1:
            got = got.reshape(())
        compare("the moment-matching mean", got, expected, f"N={N} points in D={D} dimensions",
                rtol=1e-8, atol=1e-10,
                diagnoses={"Lambda = diag(l) instead of diag(l^2)": wrong_lambda,
                           "the factor |S Lambda^-1 + I|^(-1/2) is missing": no_det})
    print(f"check_mm_mean: correct on {n_cases} random Gaussian inputs")
