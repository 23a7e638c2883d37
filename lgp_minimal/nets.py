"""The convolutional encoder and decoder of Fig. 5.3 (Ha and Schmidhuber, 2018), for two-frame
observations (Section 5.5).

Input: o = [i_t, i_{t-1}], (B, 6, 64, 64) in [0, 1]. The encoder is four convolutions with kernel
4 and stride 2 (64 -> 31 -> 14 -> 6 -> 2 pixels) and ReLU, then linear heads for the mean and the
log-variance of q(s | o) (Eq. 3.2.16). The decoder maps a latent to a 1 x 1 feature map and
upsamples with transposed convolutions of kernels 5, 5, 6, 6 and stride 2 (1 -> 5 -> 13 -> 30 ->
64 pixels), a sigmoid at the end, so outputs are Bernoulli means for the binary cross-entropy of
Eq. (3.2.5).

``width`` scales every channel count: 32 is the thesis's network (channels 32/64/128/256, a
1024-feature bottleneck); the smaller budgets use narrower networks (``Budget.ae_width``; halving
the width quarters the multiply-adds), so that a chapter trains in minutes on a laptop.
"""
from __future__ import annotations

import torch
from torch import nn

from .linalg import all_finite

IMAGE_SHAPE = (6, 64, 64)


def check_observations(obs: torch.Tensor, name: str = "observations") -> torch.Tensor:
    """A (B, 6, 64, 64) float tensor without NaN or inf, else ValueError naming ``name``."""
    obs = torch.as_tensor(obs)
    if obs.ndim != 4 or tuple(obs.shape[1:]) != IMAGE_SHAPE:
        raise ValueError(f"{name} must have shape (B, 6, 64, 64) (two RGB frames, channels first, "
                         f"as Rollouts.observation_batch returns), got {tuple(obs.shape)}")
    if not torch.is_floating_point(obs):
        raise ValueError(f"{name} must be float in [0, 1], got dtype {obs.dtype}; divide uint8 "
                         "frames by 255")
    if not all_finite(obs):
        raise ValueError(f"{name} contain NaN or inf")
    return obs


def as_observations(obs, name: str = "observations") -> torch.Tensor:
    """``obs`` checked as pixels in [0, 1] and returned as float32 (B, 6, 64, 64), for the public
    entry points that take many observations at once (training, encoding, reconstructing).

    Unlike :func:`check_observations` (run on every batch inside the networks) it also tests the
    range: the binary cross-entropy of Eq. (5.5.1) needs targets in [0, 1], and raw 0..255 floats
    or standardised (negative) pixels would train without complaint to meaningless losses.
    """
    obs = check_observations(torch.as_tensor(obs), name)                  # uint8 refused here
    lo, hi = torch.aminmax(obs)
    if lo < 0 or hi > 1:
        hint = "divide 0..255 frames by 255" if hi > 1 else "undo the standardisation"
        raise ValueError(f"{name} must be pixels in [0, 1], got values from {lo.item():.4g} to "
                         f"{hi.item():.4g}; {hint} (Rollouts.observation_batch returns them so)")
    return obs.to(torch.float32)


def _check_sizes(latent_dim, width):
    if not (isinstance(latent_dim, int) and latent_dim >= 1):
        raise ValueError(f"latent_dim must be a positive integer, got {latent_dim!r}")
    if not (isinstance(width, int) and width >= 1):
        raise ValueError(f"width must be a positive integer (32 = the thesis's network), got {width!r}")


class Encoder(nn.Module):
    """o (B, 6, 64, 64) -> (mean, logvar), each (B, latent_dim); the mean alone when
    ``probabilistic=False`` (the Dirac encoder of Section 4.3)."""

    def __init__(self, latent_dim: int, probabilistic: bool = True, width: int = 32):
        super().__init__()
        _check_sizes(latent_dim, width)
        self.latent_dim, self.probabilistic, self.width = latent_dim, probabilistic, width
        c = [6, width, 2 * width, 4 * width, 8 * width]
        layers = []
        for cin, cout in zip(c[:-1], c[1:]):
            layers += [nn.Conv2d(cin, cout, kernel_size=4, stride=2), nn.ReLU()]
        self.features = nn.Sequential(*layers, nn.Flatten())
        n_features = 8 * width * 2 * 2                   # 1024 for the thesis's width 32
        self.mean = nn.Linear(n_features, latent_dim)
        self.logvar = nn.Linear(n_features, latent_dim) if probabilistic else None

    def forward(self, obs: torch.Tensor):
        h = self.features(check_observations(obs))
        if not self.probabilistic:
            return self.mean(h)
        return self.mean(h), self.logvar(h)


class Decoder(nn.Module):
    """s (B, latent_dim) -> o (B, 6, 64, 64) in (0, 1)."""

    def __init__(self, latent_dim: int, width: int = 32):
        super().__init__()
        _check_sizes(latent_dim, width)
        self.latent_dim, self.width = latent_dim, width
        n_features = 8 * width * 2 * 2                   # 1024 for width 32
        self.linear = nn.Linear(latent_dim, n_features)
        self.deconv = nn.Sequential(
            nn.ConvTranspose2d(n_features, 4 * width, kernel_size=5, stride=2), nn.ReLU(),
            nn.ConvTranspose2d(4 * width, 2 * width, kernel_size=5, stride=2), nn.ReLU(),
            nn.ConvTranspose2d(2 * width, width, kernel_size=6, stride=2), nn.ReLU(),
            nn.ConvTranspose2d(width, 6, kernel_size=6, stride=2), nn.Sigmoid())

    def logits(self, latents: torch.Tensor) -> torch.Tensor:
        """Pre-sigmoid outputs (B, 6, 64, 64): the numerically stable input of the BCE."""
        latents = torch.as_tensor(latents)
        if latents.ndim != 2 or latents.shape[1] != self.latent_dim:
            raise ValueError(f"latents must have shape (B, {self.latent_dim}), got {tuple(latents.shape)}")
        if not torch.isfinite(latents).all():
            raise ValueError("latents contain NaN or inf")
        h = self.linear(latents)[:, :, None, None]
        return self.deconv[:-1](h)

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(latents))


class RewardMLP(nn.Module):
    """The reward model of Sections 4.7.1 and 5.8: r(s, a) from an MLP on [s, a] with two hidden
    layers of ``hidden`` (100) ReLU units and a linear output; (B, S), (B, A) -> (B,).

    Beyond the thesis, :meth:`standardize` sets a fixed affine map on the input ([s, a] minus a
    shift, over a scale) and on the output (times a scale, plus a shift), so that the network
    itself sees and predicts unit-scale numbers; by default both maps are the identity."""

    def __init__(self, state_dim: int, action_dim: int, hidden: int = 100):
        super().__init__()
        for name, v in (("state_dim", state_dim), ("action_dim", action_dim), ("hidden", hidden)):
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        self.state_dim, self.action_dim = state_dim, action_dim
        self.net = nn.Sequential(nn.Linear(state_dim + action_dim, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        D = state_dim + action_dim
        self.register_buffer("in_shift", torch.zeros(D))
        self.register_buffer("in_scale", torch.ones(D))
        self.register_buffer("out_shift", torch.zeros(()))
        self.register_buffer("out_scale", torch.ones(()))

    def standardize(self, inputs: torch.Tensor, rewards: torch.Tensor) -> None:
        """Set the maps from data: inputs [s, a] (N, S + A) and rewards (N,) get zero mean and
        unit standard deviation (a constant column keeps scale 1)."""
        inputs, rewards = torch.as_tensor(inputs, dtype=torch.float32), torch.as_tensor(rewards, dtype=torch.float32)
        if inputs.ndim != 2 or inputs.shape[1] != len(self.in_shift) or rewards.shape != inputs.shape[:1]:
            raise ValueError(f"inputs (N, {len(self.in_shift)}) and rewards (N,) expected, got "
                             f"{tuple(inputs.shape)} and {tuple(rewards.shape)}")
        keep_positive = lambda std: torch.where(std > 0, std, torch.ones_like(std))
        self.in_shift.copy_(inputs.mean(0))
        self.in_scale.copy_(keep_positive(inputs.std(0)))
        self.out_shift.copy_(rewards.mean())
        self.out_scale.copy_(keep_positive(rewards.std()))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        states, actions = torch.as_tensor(states), torch.as_tensor(actions)
        if states.shape[-1] != self.state_dim or actions.shape[-1] != self.action_dim or \
                states.shape[:-1] != actions.shape[:-1]:
            raise ValueError(f"states (..., {self.state_dim}) and actions (..., {self.action_dim}) "
                             f"with the same leading shape expected, got {tuple(states.shape)} and "
                             f"{tuple(actions.shape)}")
        dtype = self.net[0].weight.dtype
        x = (torch.cat([states.to(dtype), actions.to(dtype)], -1) - self.in_shift) / self.in_scale
        return self.net(x).squeeze(-1) * self.out_scale + self.out_shift
