"""Propagating states through a learned dynamics model (Section 4.6).

- Mean propagation (4.6.1): feed the predicted mean back as the next input.
- Moment matching (4.6.2) and Monte-Carlo particles (Chapter 6), from ``moment_matching``.

Any model with ``predict_mean(states (B, S), actions (B, A)) -> (B, S)`` works (``GPDynamics``
and, in latent space, the latent models).

Thesis: Section 4.6.
"""
from __future__ import annotations

import torch

from .moment_matching import moment_matching, moment_matching_propagation, monte_carlo_propagation

__all__ = ["mean_propagation", "moment_matching", "moment_matching_propagation",
           "monte_carlo_propagation"]


def mean_propagation(model, s0, actions, dtype: torch.dtype | None = None) -> torch.Tensor:
    """Mean propagation, Section 4.6.1: s_{t+1} = E[f(s_t, a_t)], batched over B.

    Args:
        model: has ``predict_mean(states, actions, dtype=...)``.
        s0: (B, S) initial states. actions: (B, H, A) action sequences.
    Returns:
        (B, H, S): the predicted states s_1 .. s_H (s0 not included).
    """
    s = torch.as_tensor(s0, dtype=torch.float64)
    actions = torch.as_tensor(actions, dtype=torch.float64)
    if s.dim() != 2 or actions.dim() != 3 or actions.shape[0] != s.shape[0]:
        raise ValueError(f"s0 must be (B, S) and actions (B, H, A) with the same B; got "
                         f"{tuple(s.shape)} and {tuple(actions.shape)}")
    B, H, A = actions.shape
    out = []
    for t in range(H):
        s = model.predict_mean(s, actions[:, t], dtype=dtype)               # (B, S)
        out.append(s)
    return torch.stack(out, 1)                                              # (B, H, S)
