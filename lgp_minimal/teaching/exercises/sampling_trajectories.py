"""Checkers of the moment-matching exercises (Section 4.6.2,
exercises/04_6_sampling_trajectories_exercises.ipynb): ``check_mm_mean`` (the closed form) and
``check_monte_carlo_mean`` (the Monte-Carlo estimate and its standard error, judged against the
library's closed form and the standard error a correct estimate has, never against the answer's
own)."""
from __future__ import annotations

from typing import Callable

import math

import torch

from ...gp import GP
from .compare import DT, CheckFailed, call_student, compare


def check_mm_mean(student_mm_mean: Callable, n_cases: int = 10, seed: int = 7) -> None:
    """Check ``student_mm_mean(X (N, D), alpha (N,), lengthscale (D,), outputscale (), mu (D,),
    Sigma (D, D)) -> ()``: the moment-matching predictive mean of one GP, Section 4.6.2 (the
    input's mean and covariance are mu and Sigma, the GP's weights alpha, as in chapter 4.6)."""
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
            det_right = torch.det(S @ torch.linalg.inv(Lam) + torch.eye(D, dtype=DT))
            det_minus_one = sf2 * det_right ** -1.0 * (beta * torch.exp(-0.5 * quad2)).sum()
        got = call_student(student_mm_mean, X, beta, l, sf2, m, S)
        if isinstance(got, torch.Tensor) and got.numel() == 1:
            got = got.reshape(())
        compare("the moment-matching mean", got, expected, f"N={N} points in D={D} dimensions",
                rtol=1e-8, atol=1e-10,
                diagnoses={"Lambda = diag(l) instead of diag(l^2)": wrong_lambda,
                           "the factor |Sigma Lambda^-1 + I|^(-1/2) is missing": no_det,
                           "the determinant has the exponent -1; it is -1/2": det_minus_one})
    print(f"check_mm_mean: correct on {n_cases} random Gaussian inputs")


def exercise_gp(seed: int = 0) -> tuple[GP, torch.Tensor, torch.Tensor]:
    """The GP and Gaussian input of Exercise 2: noisy samples of sin(x1) cos(x2) on [-2, 2]^2 and
    x ~ N(mu, Sigma)."""
    gen = torch.Generator().manual_seed(seed)
    X = torch.rand(60, 2, generator=gen, dtype=DT) * 4 - 2
    y = torch.sin(X[:, 0]) * torch.cos(X[:, 1]) + 0.05 * torch.randn(60, generator=gen, dtype=DT)
    gp = GP(X, y, lengthscale=torch.tensor([0.8, 1.1]), outputscale=0.7, noise=0.01)
    return gp, torch.tensor([0.3, -0.2], dtype=DT), torch.tensor([[0.3, 0.1], [0.1, 0.2]], dtype=DT)


def check_monte_carlo_mean(student_monte_carlo_mean: Callable, n: int = 200_000, seed: int = 0) -> None:
    """Check ``student_monte_carlo_mean(gp, mu (D,), Sigma (D, D), n, generator) -> (estimate,
    standard error)``: the Monte-Carlo estimate of E[f(x)], x ~ N(mu, Sigma), of the GP's posterior
    mean. The estimate must lie within 4 standard errors of the closed form (the library's
    ``moment_matching``), where the standard error is the one a correct estimate of ``n`` samples
    has (the spread of the posterior mean under N(mu, Sigma), measured here, over sqrt(n)); the answer's
    own standard error must be that one within 20 %."""
    from ...moment_matching import moment_matching

    gp, m, S = exercise_gp(seed)
    with torch.no_grad():
        closed = float(moment_matching(gp, m[None], S[None])[0][0, 0])
        L = torch.linalg.cholesky(S)
        draws = m + (L @ torch.randn(len(m), 100_000, generator=torch.Generator().manual_seed(seed + 1), dtype=DT)).T
        spread = float(gp.predict(draws)[0][:, 0].std())
        covariance_S2 = float(moment_matching(gp, m[None], (S @ S.T)[None])[0][0, 0])
    se_ref = spread / math.sqrt(n)
    got = call_student(student_monte_carlo_mean, gp, m, S, n, torch.Generator().manual_seed(seed + 2))
    if not (isinstance(got, tuple) and len(got) == 2):
        raise CheckFailed(f"monte_carlo_mean should return two numbers, (estimate, standard error); got "
                          f"{type(got).__name__}")
    try:
        estimate, se = (float(v) for v in got)
    except (TypeError, ValueError, RuntimeError) as err:
        raise CheckFailed(f"monte_carlo_mean should return two numbers or scalar tensors, (estimate, standard "
                          f"error): {err}") from None
    if not (math.isfinite(estimate) and math.isfinite(se)):
        raise CheckFailed(f"monte_carlo_mean returned ({estimate}, {se}): NaN or inf")
    if abs(estimate - closed) > 4 * se_ref:
        hint = ""
        if abs(estimate - covariance_S2) < 4 * se_ref:
            hint = ("; it matches samples of covariance Sigma Sigma^T (mu + z @ Sigma): the noise needs a square "
                    "root of Sigma, e.g. its Cholesky factor L, mu + L z")
        raise CheckFailed(f"the estimate {estimate:.5f} is {abs(estimate - closed) / se_ref:.0f} standard errors "
                          f"from the closed form {closed:.5f} (a correct estimate of n = {n} samples is within 4){hint}")
    if abs(se - se_ref) > 0.2 * se_ref:
        hint = ("; it does not shrink with n like a standard error: that is the samples' standard deviation, "
                "the standard error divides it by sqrt(n)" if se > 0.2 * spread else
                " (the samples' standard deviation over sqrt(n))")
        raise CheckFailed(f"the standard error is {se:.3g}, expected about {se_ref:.3g} for n = {n}{hint}")
    print(f"check_monte_carlo_mean: estimate {estimate:.5f} +- {se:.5f}, closed form {closed:.5f}")
