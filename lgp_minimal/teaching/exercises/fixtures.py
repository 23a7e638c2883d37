"""Fixtures shared by the checkers of Chapter 5's exercises: random images and a small seeded latent
GP dynamics model (a random CNN encoder, or the fixed :class:`MotionEncoder`). Every case is small:
each check runs in seconds on a laptop CPU."""
from __future__ import annotations

import torch

from ...dynamics import GPDynamics
from ...latent_model import LatentGPDynamics
from ...nets import Decoder, Encoder
from .compare import DT


def images(g, *shape) -> torch.Tensor:
    """Random images in [0, 1) of ``shape`` (float32), drawn from the generator ``g``."""
    return torch.rand(*shape, generator=g)


class MotionEncoder(torch.nn.Module):
    """A fixed encoder for the checks that sees motion: fixed random projections of i_t - i_{t-1}
    (so that stacking the two frames in the wrong order flips the state)."""

    def __init__(self, latent_dim: int = 3):
        super().__init__()
        self.latent_dim = latent_dim
        g = torch.Generator().manual_seed(0)
        self.register_buffer("weights", torch.randn(latent_dim, 3, 64, 64, generator=g) / 64)

    def forward(self, obs):
        diff = obs[:, :3] - obs[:, 3:]                                   # (B, 3, 64, 64)
        return torch.einsum("bchw,jchw->bj", diff, self.weights)


def tiny_latent_model(seed: int = 0, latent_dim: int = 3, motion: bool = False) -> LatentGPDynamics:
    """A small latent GP dynamics model with random networks (width 4) and random evidence, for the
    checks: the same model for the same seed. ``motion``: the fixed :class:`MotionEncoder` instead of
    a random CNN."""
    torch.manual_seed(seed)
    encoder = MotionEncoder(latent_dim) if motion else Encoder(latent_dim, probabilistic=False, width=4)
    model = LatentGPDynamics(encoder, Decoder(latent_dim, width=4), GPDynamics(latent_dim, 1))
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(30, latent_dim, generator=g, dtype=DT)
    a = torch.rand(30, 1, generator=g, dtype=DT) * 4 - 2
    model.gp_dynamics.set_data(s, a, s + 0.1 * torch.randn(30, latent_dim, generator=g, dtype=DT))
    return model
