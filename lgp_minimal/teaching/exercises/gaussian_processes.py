"""Checkers of the Gaussian-process exercises (Section 3.3,
exercises/03_3_gaussian_processes_exercises.ipynb): ``check_rbf``, ``check_posterior``, ``check_mll``,
each on random cases."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ...gp import GP
from ...kernels import rbf
from .compare import DT, CheckFailed, call_student, compare


def _cases(seed: int, n_cases: int):
    g = torch.Generator().manual_seed(seed)
    for k in range(n_cases):
        N, M, D = (int(v) for v in torch.randint(1, 9, (3,), generator=g))
        yield k, g, N, M, D, dict(
            x1=torch.randn(N, D, generator=g, dtype=DT) * 2,
            x2=torch.randn(M, D, generator=g, dtype=DT) * 2,
            lengthscale=torch.rand(D, generator=g, dtype=DT) * 2 + 0.3,
            outputscale=torch.rand((), generator=g, dtype=DT) * 2 + 0.2,
            noise=torch.rand((), generator=g, dtype=DT) * 0.3 + 0.01,
            y=torch.randn(N, generator=g, dtype=DT))


def _describe(N, M, D):
    return f"a case with N={N} training points, M={M} test points, D={D}"


def check_rbf(student_rbf: Callable, n_cases: int = 20, seed: int = 0) -> None:
    """Check ``student_rbf(x1 (N, D), x2 (M, D), lengthscale (D,), outputscale ()) -> (N, M)``."""
    worst = 0.0
    for _, _, N, M, D, c in _cases(seed, n_cases):
        args = (c["x1"], c["x2"], c["lengthscale"], c["outputscale"])
        expected = rbf(*args)
        d2 = ((c["x1"][:, None, :] - c["x2"][None, :, :]) ** 2)           # (N, M, D)
        l, s = c["lengthscale"], c["outputscale"]
        diagnoses = {
            "the lengthscale is not squared (Lambda^-1 instead of Lambda^-2)": s * torch.exp(-0.5 * (d2 / l).sum(-1)),
            "the factor 1/2 in the exponent is missing": s * torch.exp(-(d2 / l**2).sum(-1)),
            "the outputscale is squared (it already is sigma_f^2)": s**2 * torch.exp(-0.5 * (d2 / l**2).sum(-1)),
            "the outputscale is left out": torch.exp(-0.5 * (d2 / l**2).sum(-1)),
        }
        worst = max(worst, compare("rbf(x1, x2, lengthscale, outputscale)", call_student(student_rbf, *args),
                                   expected, _describe(N, M, D), rtol=1e-8, atol=1e-12,
                                   diagnoses=diagnoses))
    print(f"check_rbf: correct on {n_cases} random cases (max abs error {worst:.1e})")


def _library_gp(c) -> GP:
    return GP(c["x1"], c["y"], lengthscale=c["lengthscale"], outputscale=c["outputscale"],
              noise=c["noise"], noise_bound=0.0)


def check_posterior(student_posterior: Callable, n_cases: int = 20, seed: int = 1) -> None:
    """Check ``student_posterior(train_x, train_y, test_x, lengthscale, outputscale, noise)``.

    Expected: mean (M,) and variance (M,) of the latent f at test_x, Eq. (3.3.11) with zero mean.
    """
    worst = 0.0
    for _, _, N, M, D, c in _cases(seed, n_cases):
        result = call_student(student_posterior, c["x1"], c["y"], c["x2"], c["lengthscale"],
                              c["outputscale"], c["noise"])
        if not (isinstance(result, tuple) and len(result) == 2):
            raise CheckFailed("posterior(...) should return a tuple (mean, variance)")
        with torch.no_grad():
            mean, var = _library_gp(c).predict(c["x2"])
            _, var_y = _library_gp(c).predict(c["x2"], noise=True)
        case = _describe(N, M, D)
        noiseless_mean, noiseless_var = _posterior_without_noise(c)
        left_out = "sigma_n^2 is left out of K_y = K + sigma_n^2 I"
        worst = max(worst, compare("the posterior mean", result[0], mean[:, 0], case,
                                   diagnoses={left_out: noiseless_mean}))
        worst = max(worst, compare("the posterior variance", result[1], var[:, 0], case,
                                   diagnoses={"the noise sigma_n^2 is added (that is the variance of "
                                              "y_*, not of f_*)": var_y[:, 0], left_out: noiseless_var}))
    print(f"check_posterior: mean and variance correct on {n_cases} random cases "
          f"(max abs error {worst:.1e})")


def _posterior_without_noise(c) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. (3.3.11) with K in place of K + sigma_n^2 I (the slip), NaN where K is singular."""
    K = rbf(c["x1"], c["x1"], c["lengthscale"], c["outputscale"]) + 1e-10 * torch.eye(len(c["x1"]), dtype=DT)
    Ks = rbf(c["x2"], c["x1"], c["lengthscale"], c["outputscale"])
    try:
        L = torch.linalg.cholesky(K)
    except RuntimeError:
        nan = torch.full((len(c["x2"]),), float("nan"), dtype=DT)
        return nan, nan
    v = torch.cholesky_solve(Ks.T, L)                                       # K^-1 Ks^T
    return Ks @ torch.cholesky_solve(c["y"][:, None], L)[:, 0], c["outputscale"] - (Ks * v.T).sum(-1)


def _mll_without_noise(c) -> torch.Tensor:
    """Eq. (3.3.13) with K in place of K + sigma_n^2 I (the classic slip), or NaN where K is singular."""
    K = rbf(c["x1"], c["x1"], c["lengthscale"], c["outputscale"]) + 1e-12 * torch.eye(len(c["x1"]), dtype=DT)
    try:
        L = torch.linalg.cholesky(K)
    except RuntimeError:
        return torch.tensor(float("nan"), dtype=DT)
    alpha = torch.cholesky_solve(c["y"][:, None], L)[:, 0]
    return (-0.5 * c["y"] @ alpha - torch.log(torch.diagonal(L)).sum()
            - 0.5 * len(c["y"]) * np.log(2 * np.pi))


def check_mll(student_mll: Callable, n_cases: int = 20, seed: int = 2) -> None:
    """Check ``student_mll(train_x, train_y, lengthscale, outputscale, noise) -> ()``, Eq. (3.3.13)."""
    worst = 0.0
    for _, _, N, M, D, c in _cases(seed, n_cases):
        got = call_student(student_mll, c["x1"], c["y"], c["lengthscale"], c["outputscale"], c["noise"])
        if isinstance(got, torch.Tensor) and got.numel() == 1:
            got = got.reshape(())
        with torch.no_grad():
            terms = {k: v[0] for k, v in _library_gp(c).mll_terms().items()}
        expected = terms["data_fit"] + terms["complexity"] + terms["constant"]
        diagnoses = {
            "the constant -n/2 log(2 pi) is left out": terms["data_fit"] + terms["complexity"],
            "the log-determinant is not halved": terms["data_fit"] + 2 * terms["complexity"] + terms["constant"],
            "the data-fit term is not halved": 2 * terms["data_fit"] + terms["complexity"] + terms["constant"],
            "it is divided by N (that is the per-point MLL)": expected / N,
            "the sign is flipped (that is the negative MLL)": -expected,
            "the noise sigma_n^2 is left out of K_y = K + sigma_n^2 I": _mll_without_noise(c),
        }
        worst = max(worst, compare("the marginal log-likelihood", got, expected, _describe(N, M, D),
                                   rtol=1e-8, atol=1e-10, diagnoses=diagnoses))
    print(f"check_mll: correct on {n_cases} random cases (max abs error {worst:.1e})")
