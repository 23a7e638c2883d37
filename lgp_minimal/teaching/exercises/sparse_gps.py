"""Checkers of the sparse-GP exercises (chapter 6.1, exercises/06_1_sparse_gps_exercises.ipynb): the
trace term of the collapsed bound, ``check_trace_term``, and the inducing-point predictive mean,
``check_sparse_mean``, each against ``sparse_gp.SparseGP`` (without its jitter) on random cases."""
from __future__ import annotations

from typing import Callable

import torch

from ...kernels import rbf
from ...sparse_gp import SparseGP
from .compare import DT, call_student, compare


def _case(g: torch.Generator):
    """Random data X (N, D), y (N,), inducing inputs Z (M, D) and hyperparameters of one GP."""
    N, M, D = int(torch.randint(12, 30, (1,), generator=g)), int(torch.randint(3, 8, (1,), generator=g)), 2
    X = 2 * torch.randn(N, D, generator=g, dtype=DT)
    y = torch.sin(X.sum(-1)) + 0.1 * torch.randn(N, generator=g, dtype=DT)
    Z = X[torch.randperm(N, generator=g)[:M]] + 0.1 * torch.randn(M, D, generator=g, dtype=DT)
    lengthscale = torch.rand(D, generator=g, dtype=DT) + 0.8
    outputscale = torch.rand((), generator=g, dtype=DT) + 0.5
    noise = 0.02 + 0.1 * torch.rand((), generator=g, dtype=DT)
    return X, y, Z, lengthscale, outputscale, noise


def _reference(X, y, Z, lengthscale, outputscale, noise) -> SparseGP:
    return SparseGP(X, y, Z, lengthscale=lengthscale, outputscale=outputscale, noise=noise, jitter=0.0)


def check_trace_term(student_trace_term: Callable, n_cases: int = 10, seed: int = 61) -> None:
    """Check ``student_trace_term(X (N, D), Z (M, D), lengthscale (D,), outputscale (), noise ()) -> ()``:
    -tr(K_ff - Q_ff) / (2 sigma^2) with Q_ff = K_fu K_uu^-1 K_uf, the collapsed bound's last term."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        X, y, Z, l, sf2, sn2 = _case(g)
        with torch.no_grad():
            expected = _reference(X, y, Z, l, sf2, sn2).bound_terms()["trace"][0]
            Kuf = rbf(Z, X, l, sf2)
            trQ = torch.trace(Kuf.T @ torch.linalg.solve(rbf(Z, Z, l, sf2), Kuf))
            trK = X.shape[0] * sf2
        got = call_student(student_trace_term, X, Z, l, sf2, sn2)
        if isinstance(got, torch.Tensor) and got.numel() == 1:
            got = got.reshape(())
        compare("the trace term", got, expected, f"N={X.shape[0]} points, M={Z.shape[0]} inducing inputs",
                rtol=1e-7, atol=1e-9,
                diagnoses={"the sign is flipped: the term is subtracted, -tr(K - Q) / (2 sigma^2)":
                               (trK - trQ) / (2 * sn2),
                           "it is divided by 2 sigma instead of 2 sigma^2 (noise is the variance)":
                               -(trK - trQ) / (2 * sn2.sqrt()),
                           "the factor 1/2 is missing": -(trK - trQ) / sn2,
                           "tr(K_ff) is left out: only tr(Q_ff) / (2 sigma^2) remains": trQ / (2 * sn2),
                           "Q_ff is left out: tr(K_ff) is N sigma_f^2, Q_ff removes what u explains":
                               -trK / (2 * sn2)})
    print(f"check_trace_term: correct on {n_cases} random cases")


def check_sparse_mean(student_sparse_mean: Callable, n_cases: int = 10, seed: int = 62) -> None:
    """Check ``student_sparse_mean(X (N, D), y (N,), Z (M, D), x_star (P, D), lengthscale (D,),
    outputscale (), noise ()) -> (P,)``: the collapsed bound's predictive mean
    k(x_*, Z) Sigma K_uf y / sigma^2, Sigma = (K_uu + K_uf K_fu / sigma^2)^-1 (zero prior mean)."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        X, y, Z, l, sf2, sn2 = _case(g)
        x_star = 2 * torch.randn(7, X.shape[1], generator=g, dtype=DT)
        with torch.no_grad():
            expected = _reference(X, y, Z, l, sf2, sn2).predict(x_star)[0][:, 0]
            Kuu, Kuf, Ksu = rbf(Z, Z, l, sf2), rbf(Z, X, l, sf2), rbf(x_star, Z, l, sf2)
            no_sigma_inside = Ksu @ torch.linalg.solve(Kuu + Kuf @ Kuf.T, Kuf @ y) / sn2
            kuu_only = Ksu @ torch.linalg.solve(Kuu, Kuf @ y) / sn2
            no_sigma_outside = Ksu @ torch.linalg.solve(Kuu + Kuf @ Kuf.T / sn2, Kuf @ y)
        got = call_student(student_sparse_mean, X, y, Z, x_star, l, sf2, sn2)
        compare("the predictive mean", got, expected,
                f"N={X.shape[0]} points, M={Z.shape[0]} inducing inputs, 7 test inputs", rtol=1e-7, atol=1e-9,
                diagnoses={"Sigma = (K_uu + K_uf K_fu)^-1: the data term needs its 1 / sigma^2":
                               no_sigma_inside,
                           "K_uu^-1 takes the place of Sigma: the data's information about u is missing":
                               kuu_only,
                           "the factor 1 / sigma^2 in front of K_uf y is missing": no_sigma_outside})
    print(f"check_sparse_mean: correct on {n_cases} random cases")
