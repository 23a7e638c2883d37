"""Checkers of the latent-model exercises (Section 5.7,
exercises/05_7_learning_dynamics_from_visual_input_exercises.ipynb): the model's evidence,
``check_set_evidence``, and its image errors, ``check_image_errors``."""
from __future__ import annotations

import copy
from typing import Callable

import torch

from .compare import DT, call_student, compare
from .fixtures import images, tiny_latent_model


def check_set_evidence(student_set_evidence: Callable, n_cases: int = 3, seed: int = 22) -> None:
    """Check ``student_set_evidence(model, obs (N, 6, 64, 64), actions (N, A), next_obs) -> None``:
    the GP's evidence becomes the encoded transitions (s_t, a_t) -> s_{t+1}, hyperparameters kept."""
    g = torch.Generator().manual_seed(seed)
    for k in range(n_cases):
        model = tiny_latent_model(seed + k)
        hyper = {n: getattr(model.gp_dynamics.gp, n).detach().clone() for n in ("lengthscale", "outputscale", "noise")}
        N = int(torch.randint(5, 20, (1,), generator=g))
        obs, nxt = images(g, N, 6, 64, 64), images(g, N, 6, 64, 64)
        actions = torch.rand(N, 1, generator=g, dtype=DT) * 4 - 2
        reference = copy.deepcopy(model)
        reference.set_evidence(obs, actions, nxt)
        call_student(student_set_evidence, model, obs, actions, nxt)
        gp, ref = model.gp_dynamics.gp, reference.gp_dynamics.gp
        case = f"N={N} transitions"
        swapped = torch.cat([model.encode(nxt).to(DT), actions], -1)
        compare("the GP's training inputs [s_t, a_t]", gp.train_x, ref.train_x, case,
                diagnoses={"the inputs are the encodings of the next observations": swapped})
        compare("the GP's training targets s_{t+1}", gp.train_y, ref.train_y, case,
                diagnoses={"the targets are the encodings of o_t, not of o_{t+1}": model.encode(obs).to(DT)})
        for name, value in hyper.items():
            compare(f"the GP's {name} (it must not change)", getattr(gp, name).detach(), value, case)
    print(f"check_set_evidence: correct on {n_cases} random cases")


def check_image_errors(student_errors: Callable, n_cases: int = 3, seed: int = 23) -> None:
    """Check ``student_errors(model, obs0 (B, 6, 64, 64), actions (B, H, A), frames (B, H, 64, 64, 3))
    -> (H,)``: the image error of Section 5.7 at each horizon h, the predicted frame i_{t+h}
    (channels 0-2 of the decoded prediction) against the true frame, squared error summed over its
    64 x 64 x 3 values, averaged over the B sequences."""
    g = torch.Generator().manual_seed(seed)
    for k in range(n_cases):
        model = tiny_latent_model(seed + k)
        B, H = int(torch.randint(2, 5, (1,), generator=g)), int(torch.randint(2, 6, (1,), generator=g))
        obs0 = images(g, B, 6, 64, 64)
        actions = torch.rand(B, H, 1, generator=g, dtype=DT) * 4 - 2
        frames = images(g, B, H, 64, 64, 3)
        with torch.no_grad():
            _, decoded = model.predict_observations(obs0, actions)                 # (B, H, 6, 64, 64)
        first = decoded[:, :, :3].permute(0, 1, 3, 4, 2)                          # (B, H, 64, 64, 3)
        expected = (first - frames).pow(2).flatten(2).sum(-1).mean(0).to(DT)
        both = torch.cat([first, decoded[:, :, 3:].permute(0, 1, 3, 4, 2)], -1)
        got = call_student(student_errors, model, obs0, actions, frames)
        compare("the image errors over the horizon", torch.as_tensor(got), expected, f"B={B}, H={H}",
                rtol=1e-5, diagnoses={
                    "the previous frame i_{t+h-1} (channels 3-5) is compared instead of i_{t+h}":
                        (decoded[:, :, 3:].permute(0, 1, 3, 4, 2) - frames).pow(2).flatten(2).sum(-1).mean(0).to(DT),
                    "the error is a per-pixel mean instead of the sum over the frame":
                        (first - frames).pow(2).flatten(2).mean(-1).mean(0).to(DT),
                    "the channels are moved last with reshape, which scrambles the pixels; permute moves axes":
                        (decoded[:, :, :3].reshape(B, H, 64, 64, 3) - frames).pow(2).flatten(2).sum(-1).mean(0).to(DT),
                    "both frames of the observation are compared (6 channels)":
                        (both - torch.cat([frames, frames], -1)).pow(2).flatten(2).sum(-1).mean(0).to(DT)})
    print(f"check_image_errors: correct on {n_cases} random cases")
