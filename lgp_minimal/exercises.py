"""Exercises: the check helpers of the exercise notebooks.

Check cells (tagged ``check`` in their metadata) call the ``check_*`` helpers below, which compare
the student's function with the library on random cases and say exactly what differs: a shape, a
counter-example, the size of the error, and for common slips the likely mistake. The student
versions of the notebooks are generated from solutions/ by :mod:`lgp_minimal.exercise_generation`
(re-exported here).

Exercise sets: Gaussian processes (Section 3.3): ``check_rbf``, ``check_posterior``, ``check_mll``;
environments and data (Sections 5.1, 5.2): ``check_stack_frames``, ``check_cartpole_reward``;
GP dynamics on states (Sections 4.2, 4.6.1): ``check_dynamics_mean``, ``check_mean_propagation``;
sampling trajectories (Section 4.6.2): ``check_mm_mean``; neural networks and VAEs (Section 3.2.7):
``check_reparametrize``, ``check_vae_loss``; latent GP dynamics (Sections 4.4.2, 5.7.2):
``check_sod_terms``, ``check_logistic_lr``; planning (Section 4.7): ``check_cem_refit``,
``check_mpc_loop``; the experiments of Chapter 5 (``exercises_experiments``):
``check_reconstruction_error``, ``check_svr_regression`` (5.5), ``check_set_evidence``,
``check_image_errors`` (5.7), ``check_reward_data``, ``check_latent_mpc_action`` (5.8),
``check_update_evidence``, ``check_plan_error`` (5.9).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from .data import stack_frames
from .envs import cartpole_reward
from .exercise_generation import generate_exercises, make_exercise, strip_solutions
from .exercise_compare import DT, CheckFailed, _compare, _tensor, call_student
from .exercises_latent import (check_logistic_lr, check_reparametrize, check_sod_terms,
                               check_vae_loss)
from .exercises_experiments import (check_image_errors, check_latent_mpc_action, check_plan_error,
                                   check_reconstruction_error, check_reward_data, check_set_evidence,
                                   check_svr_regression, check_update_evidence)
from .exercises_planning import check_cem_refit, check_mpc_loop
from .gp import GP
from .kernels import rbf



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


# ----- the Gaussian-process exercises ---------------------------------------------------------------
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
        worst = max(worst, _compare("rbf(x1, x2, lengthscale, outputscale)", call_student(student_rbf, *args),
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
        worst = max(worst, _compare("the posterior mean", result[0], mean[:, 0], case))
        worst = max(worst, _compare("the posterior variance", result[1], var[:, 0], case,
                                    diagnoses={"the noise sigma_n^2 is added (that is the variance of "
                                               "y_*, not of f_*)": var_y[:, 0]}))
    print(f"check_posterior: mean and variance correct on {n_cases} random cases "
          f"(max abs error {worst:.1e})")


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
        worst = max(worst, _compare("the marginal log-likelihood", got, expected, _describe(N, M, D),
                                    rtol=1e-8, atol=1e-10, diagnoses=diagnoses))
    print(f"check_mll: correct on {n_cases} random cases (max abs error {worst:.1e})")


# ----- the environment exercises ------------------------------------------------------------------
def _as_float_tensor(name, value):
    if isinstance(value, torch.Tensor):
        return value
    try:
        return torch.as_tensor(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        raise CheckFailed(f"{name} should be a numpy array, got {type(value).__name__}")


def check_stack_frames(student_stack: Callable, n_cases: int = 10, seed: int = 3) -> None:
    """Check ``student_stack(frames (T + 2, H, W, 3) uint8) -> (T + 1, 6, H, W)`` in [0, 1]."""
    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        T, H, W = (int(v) for v in rng.integers(1, 6, 3))
        frames = rng.integers(0, 256, (T + 2, H, W, 3), dtype=np.uint8)
        expected = torch.as_tensor(stack_frames(frames / 255.0), dtype=DT)
        f = frames / 255.0
        swapped = np.concatenate([np.moveaxis(f[:-1], -1, 1), np.moveaxis(f[1:], -1, 1)], 1)
        diagnoses = {"the frames are in the wrong order (o_t = [i_t, i_(t-1)]: the current frame first)":
                     torch.as_tensor(swapped),
                     "the frames are not scaled to [0, 1] (divide by 255)": expected * 255}
        got = call_student(student_stack, frames)
        _compare("stack_frames(frames)", _as_float_tensor("stack_frames(frames)", got), expected,
                 f"frames of shape {frames.shape}", rtol=1e-6, atol=1e-6, diagnoses=diagnoses)
    print(f"check_stack_frames: correct on {n_cases} random frame sequences")


def check_cartpole_reward(student_reward: Callable, n_cases: int = 200, seed: int = 4) -> None:
    """Check ``student_reward(x, theta, theta_dot, u)`` (numpy arrays) against the DM-Control reward."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([[0.0, 2.0, 0.0, 0.0, 0.0], rng.uniform(-2.2, 2.2, n_cases)])
    theta = np.concatenate([[0.0, 0.0, np.pi, 0.0, 0.0], rng.uniform(-4, 4, n_cases)])
    theta_dot = np.concatenate([[0.0, 0.0, 0.0, 5.0, 0.0], rng.uniform(-10, 10, n_cases)])
    u = np.concatenate([[0.0, 0.0, 0.0, 0.0, 1.0], rng.uniform(-1, 1, n_cases)])
    expected = torch.as_tensor(cartpole_reward(x, theta, theta_dot, u))
    up = (np.cos(theta) + 1) / 2
    rest = cartpole_reward(x, 0.0 * theta, theta_dot, u)
    diagnoses = {"upright is cos(theta) instead of (cos(theta) + 1) / 2":
                 torch.as_tensor(np.cos(theta) * rest),
                 "the control factor uses the force 10 u instead of u = force / 10":
                 torch.as_tensor(cartpole_reward(x, theta, theta_dot, 10 * u)),
                 "a factor is missing its (1 + ...) / 2 or (4 + ...) / 5 averaging":
                 torch.as_tensor(up * 0.1 ** ((x / 2) ** 2) * (1 - u**2) * 0.1 ** ((theta_dot / 5) ** 2))}
    got = call_student(student_reward, x, theta, theta_dot, u)
    _compare("cartpole_reward(x, theta, theta_dot, u)", _as_float_tensor("the reward", got), expected,
             f"{len(x)} states (the first five: at rest upright, x at the margin 2, hanging, "
             f"theta_dot at the margin 5, full control)", rtol=1e-7, atol=1e-10, diagnoses=diagnoses)
    print(f"check_cartpole_reward: correct on {len(x)} states")


# ----- the GP-dynamics exercises ---------------------------------------------------------------------
def check_dynamics_mean(student_mean: Callable, n_cases: int = 10, seed: int = 5) -> None:
    """Check ``student_mean(S, A, S_next, states, actions, lengthscale (E, D), outputscale (E,),
    noise (E,)) -> (B, E)``: the identity-mean posterior mean of Section 4.2."""
    from .dynamics import GPDynamics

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
                     _zero_mean_prediction(S, A, S_next, states, actions, hyp),
                     "the mean is added but the GP was fitted to S_next instead of S_next - S":
                     states + _zero_mean_prediction(S, A, S_next, states, actions, hyp)}
        got = call_student(student_mean, S, A, S_next, states, actions, *hyp.values())
        _compare("the predicted next-state mean", got, expected,
                 f"N={N} transitions, B={B} queries, S={E} state and A={Adim} action dimensions",
                 diagnoses=diagnoses)
    print(f"check_dynamics_mean: correct on {n_cases} random cases")


def _zero_mean_prediction(S, A, S_next, states, actions, hyp):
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
    from .propagation import mean_propagation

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
        _compare("the propagated states", got, expected, f"B={B} sequences of H={H} steps, S={S}",
                 diagnoses=diagnoses)
    print(f"check_mean_propagation: correct on {n_cases} random cases")


# ----- the moment-matching exercise ------------------------------------------------------------------
def check_mm_mean(student_mm_mean: Callable, n_cases: int = 10, seed: int = 7) -> None:
    """Check ``student_mm_mean(X (N, D), beta (N,), lengthscale (D,), outputscale (), m (D,),
    S (D, D)) -> ()``: the moment-matching predictive mean of one GP, Section 4.6.2."""
    from .moment_matching import moment_matching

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
        _compare("the moment-matching mean", got, expected, f"N={N} points in D={D} dimensions",
                 rtol=1e-8, atol=1e-10,
                 diagnoses={"Lambda = diag(l) instead of diag(l^2)": wrong_lambda,
                            "the factor |S Lambda^-1 + I|^(-1/2) is missing": no_det})
    print(f"check_mm_mean: correct on {n_cases} random Gaussian inputs")


__all__ = ["check_rbf", "check_posterior", "check_mll", "check_stack_frames", "check_cartpole_reward",
           "check_dynamics_mean", "check_mean_propagation", "check_mm_mean",
           "check_reparametrize", "check_vae_loss", "check_sod_terms", "check_logistic_lr",
           "check_cem_refit", "check_mpc_loop",
           "make_exercise", "generate_exercises", "strip_solutions"]
