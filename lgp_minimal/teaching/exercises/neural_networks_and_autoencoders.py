"""Checkers of the VAE exercises (Section 3.2.7,
exercises/03_2_neural_networks_and_autoencoders_exercises.ipynb): the reparametrisation trick,
``check_reparametrize``, and the VAE loss, ``check_vae_loss``, values and gradients."""
from __future__ import annotations

from typing import Callable

import torch

from .compare import DT, call_student, compare, compare_grads


def check_reparametrize(student_reparametrize: Callable, n_cases: int = 10, seed: int = 8) -> None:
    """Check ``student_reparametrize(mean (B, S), logvar (B, S), eps (B, S)) -> z (B, S)``, the
    reparametrisation trick of Eq. (3.2.17), values and gradients."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        B, S = (int(v) for v in torch.randint(1, 6, (2,), generator=g))
        mean = torch.randn(B, S, generator=g, dtype=DT).requires_grad_()
        logvar = torch.randn(B, S, generator=g, dtype=DT).requires_grad_()
        eps = torch.randn(B, S, generator=g, dtype=DT)
        expected = mean + torch.exp(0.5 * logvar) * eps
        got = call_student(student_reparametrize, mean, logvar, eps)
        case = f"B={B}, S={S}"
        with torch.no_grad():
            diagnoses = {"the variance exp(logvar) scales eps instead of the standard deviation":
                         mean + logvar.exp() * eps,
                         "logvar is used as the standard deviation": mean + logvar * eps,
                         "eps is drawn anew instead of using the eps passed in": expected + 1e9}
        compare("z", got.detach() if isinstance(got, torch.Tensor) else got, expected.detach(),
                case, diagnoses=diagnoses)
        compare_grads("z", got, expected, {"mean": mean, "logvar": logvar}, case)
    print(f"check_reparametrize: values and gradients correct on {n_cases} random cases")


def check_vae_loss(student_vae_loss: Callable, n_cases: int = 6, seed: int = 9) -> None:
    """Check ``student_vae_loss(obs (B, 6, 64, 64), decoder, mean, logvar, eps, beta) -> (B,)``:
    BCE(obs, decoder(z)) summed over pixels + beta * KL(q || N(0, I)), z = mean + sigma * eps
    (Eqs. 3.2.17, 3.2.18), values and gradients (to mean, logvar and the decoder's weights)."""
    from ...autoencoders import bce, gaussian_kl
    from ...nets import Decoder

    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        B, S = int(torch.randint(1, 4, (1,), generator=g)), int(torch.randint(2, 6, (1,), generator=g))
        beta = float([0.0, 0.1, 1.0, 10.0][int(torch.randint(0, 4, (1,), generator=g))])
        torch.manual_seed(int(torch.randint(0, 10**6, (1,), generator=g)))
        decoder = Decoder(S, width=4).double()
        obs = torch.rand(B, 6, 64, 64, generator=g, dtype=DT)
        mean = torch.randn(B, S, generator=g, dtype=DT).requires_grad_()
        logvar = (0.5 * torch.randn(B, S, generator=g, dtype=DT)).requires_grad_()
        eps = torch.randn(B, S, generator=g, dtype=DT)
        z = mean + torch.exp(0.5 * logvar) * eps
        rec, kl = bce(decoder.logits(z), obs), gaussian_kl(mean, logvar)
        expected = rec + beta * kl
        got = call_student(student_vae_loss, obs, decoder, mean, logvar, eps, beta)
        case = f"B={B}, S={S}, beta={beta:g}"
        with torch.no_grad():
            diagnoses = {"the KL has the wrong sign": rec - beta * kl,
                         "the KL misses its factor 1/2": rec + 2 * beta * kl,
                         "beta multiplies the reconstruction instead of the KL": beta * rec + kl,
                         "the BCE is averaged over pixels instead of summed": rec / obs[0].numel() + beta * kl,
                         "z = mean is used (no sampling)": bce(decoder.logits(mean), obs) + beta * kl,
                         "the ELBO is returned instead of the loss (the sign)": -expected}
        compare("the VAE loss", got.detach() if isinstance(got, torch.Tensor) else got,
                expected.detach(), case, rtol=1e-6, atol=1e-6, diagnoses=diagnoses)
        weight = decoder.linear.weight
        compare_grads("the VAE loss", got, expected,
                      {"mean": mean, "logvar": logvar, "the decoder's first weight": weight}, case,
                      rtol=1e-5, atol=1e-6)
    print(f"check_vae_loss: values and gradients correct on {n_cases} random cases")
