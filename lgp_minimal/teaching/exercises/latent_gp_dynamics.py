"""Checkers of the latent GP exercises (exercises/04_3_latent_gp_dynamics_exercises.ipynb): the
subset-of-data terms of the MLL objective (Section 4.4.2), ``check_sod_terms``, and the logistic
learning-rate schedule (Eq. 5.7.1), ``check_logistic_lr``."""
from __future__ import annotations

import math
from typing import Callable

import torch

from ...gp import GP
from .compare import DT, CheckFailed, call_student, compare


def check_sod_terms(student_terms: Callable, n_cases: int = 6, seed: int = 10) -> None:
    """Check ``student_terms(next_obs (B, 6, 64, 64), decoded (B, 6, 64, 64), logvar (B, S) or None,
    states (B, S), actions (B, A), next_states (B, S), gp, n_total) -> (I, II, III)``: the three
    terms of Eq. (4.4.15) with the subset-of-data scaling of Eqs. (4.4.17)-(4.4.19)."""
    from ...objectives import batch_mll, gaussian_entropy, gaussian_log_likelihood

    g = torch.Generator().manual_seed(seed)
    for case_no in range(n_cases):
        B, S = int(torch.randint(3, 9, (1,), generator=g)), int(torch.randint(2, 5, (1,), generator=g))
        T = B * int(torch.randint(2, 20, (1,), generator=g))
        next_obs = torch.rand(B, 6, 64, 64, generator=g, dtype=DT)
        decoded = torch.rand(B, 6, 64, 64, generator=g, dtype=DT)
        logvar = None if case_no % 2 == 0 else torch.randn(B, S, generator=g, dtype=DT)
        s, a = torch.randn(B, S, generator=g, dtype=DT), torch.randn(B, 1, generator=g, dtype=DT)
        s2 = s + 0.3 * torch.randn(B, S, generator=g, dtype=DT)
        gp = GP(torch.cat([s, a], -1), s2, lengthscale=torch.rand(S, S + 1, generator=g, dtype=DT) + 0.5,
                outputscale=torch.rand(S, generator=g, dtype=DT) + 0.3, noise=0.05)
        with torch.no_grad():
            rec = T / B * gaussian_log_likelihood(next_obs, decoded).sum()
            ent = T / B * gaussian_entropy(logvar).sum() if logvar is not None else torch.zeros((), dtype=DT)
            mll = batch_mll(gp, s, a, s2).sum()
            zero_mean = GP(torch.cat([s, a], -1), s2, lengthscale=gp.lengthscale, outputscale=gp.outputscale,
                           noise=gp.noise).log_marginal_likelihood().sum()
        got = call_student(student_terms, next_obs, decoded, logvar, s, a, s2, gp, T)
        if not (isinstance(got, (tuple, list)) and len(got) == 3):
            raise CheckFailed("return the three terms (I, II, III) as a tuple")
        got = [torch.as_tensor(v, dtype=DT).detach().reshape(()) for v in got]
        case = f"B={B} of T={T} transitions, S={S}, {'probabilistic' if logvar is not None else 'Dirac'} encoder"
        compare("term I (reconstruction)", got[0], rec, case, rtol=1e-6, atol=1e-6,
                diagnoses={"the T / B factor is missing": rec * B / T,
                           "the factor 1/2 is missing": 2 * rec,
                           "the mean squared error is used instead of the sum": rec / next_obs[0].numel()})
        if logvar is not None:
            hand = T / B * (0.5 * S * math.log(2 * math.pi * math.e) + 0.25 * logvar.sum(-1)).sum()
            compare("term II (entropy)", got[1], ent, case, rtol=1e-6, atol=1e-6,
                    diagnoses={"the T / B factor is missing": ent * B / T,
                               "log sigma is used where Eq. (4.4.16) has log sigma^2": hand})
        else:
            compare("term II (entropy) of a Dirac encoder (leave it out: 0)", got[1], ent, case)
        compare("term III (GP MLL of the batch)", got[2], mll, case, rtol=1e-6, atol=1e-6,
                diagnoses={"III is scaled by T / B (it is not: Eq. 4.4.19)": mll * T / B,
                           "the GP has a zero mean instead of the identity mean": zero_mean})
    print(f"check_sod_terms: all three terms correct on {n_cases} random batches")


def check_logistic_lr(student_lr: Callable, seed: int = 11) -> None:
    """Check ``student_lr(t, eta0, eta_star, turn_epoch) -> float``, Eq. (5.7.1) with the k that
    puts eta*/2 at the turning epoch."""
    from ...objectives import logistic_lr

    for eta0, eta_star, E in ((1e-5, 0.05, 1000), (1e-4, 0.1, 50), (1e-3, 0.01, 7)):
        for t in (0, E / 2, E, 2 * E, 5 * E):
            expected = logistic_lr(t, eta0, eta_star, E)
            got = float(call_student(student_lr, t, eta0, eta_star, E))
            if not math.isclose(got, expected, rel_tol=1e-6):
                k = math.log(eta_star / eta0 - 1) / (E * eta_star)
                hint = ""
                if math.isclose(got, eta_star * eta0 / (eta0 + (eta_star - eta0) * math.exp(-k * t)), rel_tol=1e-6):
                    hint = " It matches exp(-k t): the exponent is -eta* k t."
                raise CheckFailed(f"eta({t:g}) for eta0={eta0:g}, eta*={eta_star:g}, E={E:g}: got "
                                     f"{got:.6g}, expected {expected:.6g} (eta(E) should be eta*/2 = "
                                     f"{eta_star / 2:g}).{hint}")
    print("check_logistic_lr: correct at 0, E/2, E, 2E and 5E for three schedules")
