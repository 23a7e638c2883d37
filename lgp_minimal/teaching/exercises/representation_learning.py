"""Checkers of the representation-learning exercises (Section 5.5,
exercises/05_5_representation_learning_exercises.ipynb): the metrics of Section 5.3,
``check_reconstruction_error``, ``check_svr_regression``, and the frame errors that tell a latent
space without the velocity, ``check_frame_errors``."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ...metrics import frame_errors, reconstruction_error, svr_regression_error
from .compare import DT, CheckFailed, call_student, compare
from .fixtures import images


def check_reconstruction_error(student_error: Callable, n_cases: int = 10, seed: int = 20) -> None:
    """Check ``student_error(reconstructions (B, 6, 64, 64), observations (B, 6, 64, 64)) -> float``:
    the squared error summed over the 6 x 64 x 64 values of an observation, averaged over the B
    observations (Section 5.3, the scale of Tables 5.1 and 5.2)."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        B = int(torch.randint(2, 6, (1,), generator=g))
        rec, obs = images(g, B, 6, 64, 64), images(g, B, 6, 64, 64)
        per_obs = (rec - obs).pow(2).flatten(1).sum(-1)
        expected = per_obs.mean().to(DT)
        got = call_student(student_error, rec, obs)
        got = torch.as_tensor(float(got), dtype=DT)
        compare("the reconstruction error", got, expected, f"a batch of B={B} observations", rtol=1e-5,
                diagnoses={"the squared error is averaged over the pixels too (a per-pixel mean; the "
                           "thesis sums over the 6 x 64 x 64 values)": (rec - obs).pow(2).mean().to(DT),
                           "the errors are summed over the batch instead of averaged": per_obs.sum().to(DT),
                           "the square root is taken (an RMSE, not the squared error)": per_obs.sqrt().mean().to(DT)})
    print(f"check_reconstruction_error: correct on {n_cases} random batches")


def check_svr_regression(student_regression: Callable, n_cases: int = 3, seed: int = 21) -> None:
    """Check ``student_regression(train_latents (N, S), train_states (N, P), test_latents (M, S),
    test_states (M, P)) -> float`` against ``metrics.svr_regression_error``: one RBF SVR per state
    dimension on standardised latents, the RMSE over test points and dimensions."""
    from sklearn.svm import SVR

    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        N, M, S, P = 80, 40, 3, 3
        scale = rng.uniform(5, 50, size=S)                      # learned latents have any scale
        z, zt = rng.normal(size=(N, S)) * scale, rng.normal(size=(M, S)) * scale
        W = rng.normal(size=(S, P))
        s, st = np.tanh(z / scale @ W), np.tanh(zt / scale @ W)
        expected = svr_regression_error(z, s, zt, st, max_train=None)
        got = float(call_student(student_regression, z, s, zt, st))
        raw = np.stack([SVR().fit(z, s[:, d]).predict(zt) for d in range(P)], 1)
        per_dim = svr_regression_error(z, s, zt, st, max_train=None, per_dimension=True)
        compare("the regression error", torch.tensor(got, dtype=DT), torch.tensor(expected, dtype=DT),
                f"N={N} train and M={M} test points, S={S} latent and P={P} state dimensions", rtol=1e-6,
                diagnoses={"the latents are not standardised with the train statistics first (their "
                           "scale is arbitrary)": torch.tensor(np.sqrt(((raw - st) ** 2).mean()), dtype=DT),
                           "the RMSEs of the dimensions are averaged instead of one RMSE over all "
                           "points and dimensions": torch.tensor(per_dim.mean(), dtype=DT)})
    print(f"check_svr_regression: correct on {n_cases} random cases")


def check_frame_errors(student_frame_errors: Callable, n_cases: int = 5, seed: int = 22) -> None:
    """Check ``student_frame_errors(reconstructions (B, 6, 64, 64), observations (B, 6, 64, 64))``
    -> dict with ``current``, ``previous`` and ``motion`` (floats) against ``metrics.frame_errors``:
    the reconstruction error of i_t (channels 0-2) and of i_{t-1} (channels 3-5), each summed over
    the frame's pixels and averaged over the batch, and the same error between the observed i_t and
    i_{t-1}."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        B = int(torch.randint(2, 6, (1,), generator=g))
        rec, obs = images(g, B, 6, 64, 64), images(g, B, 6, 64, 64)
        expected = frame_errors(rec.numpy(), obs.numpy())
        got = call_student(student_frame_errors, rec, obs)
        if not isinstance(got, dict) or set(got) != {"current", "previous", "motion"}:
            raise CheckFailed("return a dict with exactly the keys 'current', 'previous' and 'motion', got "
                              + (f"the keys {sorted(got)}" if isinstance(got, dict) else type(got).__name__))
        sse = lambda a, b: reconstruction_error(a.numpy(), b.numpy())
        slips = {"current": {"the frames are swapped (i_t is channels 0-2 of o_t = [i_t, i_t-1])":
                             sse(rec[:, 3:], obs[:, 3:]),
                             "the error is averaged over the pixels instead of summed":
                             float((rec[:, :3] - obs[:, :3]).pow(2).mean())},
                 "previous": {"the frames are swapped (i_t-1 is channels 3-5)": sse(rec[:, :3], obs[:, :3]),
                              "the error is averaged over the pixels instead of summed":
                              float((rec[:, 3:] - obs[:, 3:]).pow(2).mean())},
                 "motion": {"the motion is measured between the reconstructed frames, not the observed ones":
                            sse(rec[:, 3:], rec[:, :3]),
                            "the motion is measured between a reconstruction and an observation":
                            sse(rec[:, 3:], obs[:, :3])}}
        for key in ("current", "previous", "motion"):
            compare(f"frame_errors['{key}']", torch.tensor(float(got[key]), dtype=DT),
                    torch.tensor(expected[key], dtype=DT), f"a batch of B={B} observations", rtol=1e-5,
                    diagnoses={k: torch.tensor(v, dtype=DT) for k, v in slips[key].items()})
    print(f"check_frame_errors: correct on {n_cases} random batches")
