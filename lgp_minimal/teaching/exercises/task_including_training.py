"""Checkers of the task-including training exercises (chapter 6.3,
exercises/06_3_task_including_training_exercises.ipynb): the image part of the k-step term,
``check_multistep_image_term``, against ``objectives.multistep_log_likelihood`` on a small random
latent model, with the slips it is easy to make named."""
from __future__ import annotations

from typing import Callable

import torch

from ...objectives import gaussian_log_likelihood, gp_predictive, multistep_log_likelihood
from .compare import DT, CheckFailed, call_student, compare
from .fixtures import images, tiny_latent_model


def _variants(model, x_train, y_train, obs, actions, n_total) -> dict[str, torch.Tensor]:
    """The answers of common slips, for the diagnosis."""
    W, K1 = obs.shape[:2]
    k = K1 - 1
    gp = model.gp_dynamics.gp
    enc = model.encoder(obs.flatten(0, 1)).reshape(W, K1, -1).to(DT)
    own, forced, state = [], [], enc[:, 0]
    for j in range(k):
        mean, _ = gp_predictive(gp, x_train, y_train, torch.cat([state, actions[:, j].to(DT)], -1))
        own.append(mean)
        state = mean
        forced.append(gp_predictive(gp, x_train, y_train, torch.cat([enc[:, j], actions[:, j].to(DT)], -1))[0])

    def score(states, targets):
        decoded = model.decoder(torch.stack(states, 1).flatten(0, 1).float())
        return gaussian_log_likelihood(targets.flatten(0, 1), decoded).sum().to(DT)
    right = score(own, obs[:, 1:])
    return {"the sum over the k steps is not divided by k (the term is the mean over the steps, "
            "scaled by T / (W k))": n_total / W * right,
            "each step starts from the encoding of the true o_{t+j-1} (teacher forcing) instead of the "
            "model's own prediction s^_{j-1}": n_total / (W * k) * score(forced, obs[:, 1:]),
            "the prediction s^_j is scored against o_{t+j-1} instead of o_{t+j} (off by one step)":
                n_total / (W * k) * score(own, obs[:, :-1]),
            "the T / (W k) scaling is missing": right}


def check_multistep_image_term(student_term: Callable, n_cases: int = 4, seed: int = 63) -> None:
    """Check ``student_term(model, x_train (B, S + A), y_train (B, S), window_obs (W, k + 1, 6, 64, 64),
    window_actions (W, k, A), n_total) -> ()``: T / (W k) sum_w sum_j log N(o_{t+j}; dec(s^_j), I)
    with s^_0 = enc(o_t) and s^_j the GP's predictive mean at (s^_{j-1}, a_{t+j-1})."""
    g = torch.Generator().manual_seed(seed)
    for case in range(n_cases):
        model = tiny_latent_model(seed=case)
        S = model.latent_dim
        W, k = int(torch.randint(2, 5, (1,), generator=g)), int(torch.randint(2, 5, (1,), generator=g))
        B, n_total = 12, int(torch.randint(50, 200, (1,), generator=g))
        x_train = torch.cat([torch.randn(B, S, generator=g, dtype=DT), 4 * torch.rand(B, 1, generator=g, dtype=DT) - 2], -1)
        y_train = x_train[:, :S] + 0.1 * torch.randn(B, S, generator=g, dtype=DT)
        obs = images(g, W, k + 1, 6, 64, 64)
        actions = 4 * torch.rand(W, k, 1, generator=g) - 2
        with torch.no_grad():
            expected = multistep_log_likelihood(model, x_train, y_train, obs, actions, n_total)["image"].to(DT)
            variants = _variants(model, x_train, y_train, obs, actions, n_total)
            got = call_student(student_term, model, x_train, y_train, obs, actions, n_total)
        if isinstance(got, torch.Tensor) and got.numel() == 1:
            got = got.reshape(())
        elif isinstance(got, torch.Tensor):
            raise CheckFailed(f"the term should be one number (a 0-dimensional tensor), got shape {tuple(got.shape)}: "
                              "sum over the windows and the steps")
        compare("the k-step image term", got, expected, f"W={W} windows of k={k} steps, T={n_total}",
                rtol=1e-4, atol=1e-2, diagnoses=variants)
    print(f"check_multistep_image_term: correct on {n_cases} random cases")
