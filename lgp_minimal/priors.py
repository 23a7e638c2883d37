"""Hyperparameter priors and penalties for GP training.

- Gamma priors, Eq. (3.3.17), added to the MLL for a MAP estimate, Eq. (3.3.16);
- the signal-to-noise penalty of PILCO, Eq. (5.4.1), which keeps sigma_f / sigma_n in range.

Thesis: Sections 3.3.6, 5.4, 5.6.
"""
from __future__ import annotations

import math

import torch

# Section 5.6's hyperpriors of the GP dynamics models, (concentration, rate) of Eq. (3.3.17):
# sigma_f^2 ~ Gamma(1, 5) (mean 0.2) and every lengthscale ~ Gamma(2, 0.5) (mean 4, mode 2); the
# joint training of Section 5.7.2 uses the same.
OUTPUTSCALE_PRIOR = (1.0, 5.0)
LENGTHSCALE_PRIOR = (2.0, 0.5)


def gamma_log_prob(x: torch.Tensor, concentration: float, rate: float) -> torch.Tensor:
    """Log density of Gamma(alpha=concentration, beta=rate) at x > 0, Eq. (3.3.17).

    Eq. (3.3.17) is p(x) = beta^alpha / Gamma(alpha) x^(alpha-1) exp(-beta x). The thesis calls
    beta the "scale", but in this density beta multiplies x, so it is the *rate* (mean alpha/beta),
    which is also GPyTorch's GammaPrior(concentration, rate) that the thesis used. Fig. 3.7 agrees:
    Gamma(1, 100) "restricts lengthscales to very small values" (mean 0.01) and Gamma(50, 1)
    "overestimates" them (mean 50). So Section 5.6's priors mean: outputscale ~ Gamma(1, 5), an
    exponential with mean 0.2, and lengthscale ~ Gamma(2, 0.5), mean 4 and mode 2.
    """
    if concentration <= 0 or rate <= 0:
        raise ValueError(f"Gamma prior needs concentration > 0 and rate > 0, got "
                         f"({concentration}, {rate})")
    return (concentration * math.log(rate) - math.lgamma(concentration)
            + (concentration - 1.0) * torch.log(x) - rate * x)


def snr_penalty(outputscale: torch.Tensor, noise: torch.Tensor, max_ratio: float = 1000.0,
                power: int = 30) -> torch.Tensor:
    """Signal-to-noise penalty of Eq. (5.4.1), per output: (log(sigma_f / sigma_n) / log(max_ratio))^p.

    Near 0 while sigma_f / sigma_n stays within [1/max_ratio, max_ratio], steep outside.
    Takes the variances sigma_f^2 and sigma_n^2 (E,) and returns (E,).
    """
    log_ratio = 0.5 * (torch.log(outputscale) - torch.log(noise))   # log(sigma_f / sigma_n)
    return (log_ratio / math.log(max_ratio)) ** power
