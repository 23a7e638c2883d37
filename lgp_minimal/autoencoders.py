"""Autoencoders, VAEs and beta-VAEs (Sections 3.2.6-3.2.8) and their training (Section 5.5).

Per observation o (6 x 64 x 64 values in [0, 1]) and latent size S:

- AE: z = mu(o) (no sampling), loss = BCE(o, dec(z)) summed over pixels (Eq. 3.2.5).
- VAE / beta-VAE: z = mu + sigma * eps, eps ~ N(0, I) (the reparametrisation trick of Eq. 3.2.17),
  loss = BCE(o, dec(z)) + beta * KL(q(z | o) || N(0, I)), the negative of Eq. (3.2.18) with the
  Bernoulli likelihood log p(o | z) = -BCE and one sample (L = 1). The KL is the closed form
  KL = -1/2 sum_j (1 + log sigma_j^2 - mu_j^2 - sigma_j^2), the first term of Eq. (3.2.17)
  negated. beta = 1 is the VAE; beta = 0 keeps the sampling but drops the prior.

Losses are sums over pixels (and latent dimensions) per observation, averaged over a batch.

Beyond the thesis, an optional **motion term** (``motion`` = lambda > 0): the squared error of the
frame difference, lambda * ||(x_t - x_{t-1}) - (i_t - i_{t-1})||^2 with x = dec(z) the reconstructed
frames, added to the loss. It still reads one observation at a time (no dynamics), and it is the
remedy chapter 5.5 derives for the saddle point at which the thesis's loss leaves the velocity out
of the latents: at a decoder that draws both frames alike, its gradient towards a latent that moves
the frames apart is that of the reconstruction times (1 + 2 lambda) (the pixels that differ between
the frames carry little of the BCE).

``train_autoencoder`` runs Adam over shuffled minibatches, evaluates the validation loss after
every epoch (with a fixed noise sample so epochs compare fairly), keeps the best epoch's weights
(model selection on validation data, Section 5.5), shows a progress bar, and writes a checkpoint
after every epoch from which an interrupted run resumes exactly (weights, Adam state, the shuffling
and sampling generator, history).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .checkpoint import checkpoint_path, cpu_state, load_checkpoint, save_checkpoint, tensor_fingerprint
from .nets import Decoder, Encoder, as_observations, check_observations
from .progress import tqdm


def reparametrize(mean: torch.Tensor, logvar: torch.Tensor, generator=None) -> torch.Tensor:
    """z = mean + exp(logvar / 2) * eps with eps ~ N(0, I) (Eq. 3.2.17); gradients reach both.
    eps is drawn on the generator's device (the training loops keep theirs on the CPU, so a run
    on a GPU draws the same noise as on the CPU) and moved to ``mean``'s."""
    device = generator.device if generator is not None else mean.device
    eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=device).to(mean.device)
    return mean + torch.exp(0.5 * logvar) * eps


def gaussian_kl(mean: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, diag exp(logvar)) || N(0, I)) per row: (B, S) -> (B,)."""
    return -0.5 * (1 + logvar - mean ** 2 - logvar.exp()).sum(-1)


def frame_difference(x: torch.Tensor) -> torch.Tensor:
    """i_t - i_{t-1} of two-frame observations: (B, 6, H, W) -> (B, 3, H, W)."""
    return x[:, :3] - x[:, 3:]


def motion_error(recon: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Squared error of the reconstructed frame difference summed over pixels, from the decoded
    observations (after the sigmoid): (B, 6, H, W) -> (B,)."""
    return (frame_difference(recon) - frame_difference(target)).pow(2).flatten(1).sum(-1)


def bce(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of Eq. (3.2.5) summed over pixels: (B, ...) -> (B,).

    Takes the decoder's pre-sigmoid logits (``Decoder.logits``) for numerical stability.
    """
    return F.binary_cross_entropy_with_logits(logits, target, reduction="none").flatten(1).sum(-1)


class Autoencoder(nn.Module):
    """Encoder and decoder of ``nets`` with one of the objectives above.

    Args:
        latent_dim: 3 for Pendulum, 5 for CartPole (Section 5.5).
        variational: False for the AE (deterministic encoder, z = mu).
        beta: weight of the KL term (Eq. 3.2.18); ignored for the AE.
        width: channel scale of the networks (32 = the thesis's).
        motion: weight lambda of the motion term (module docstring); 0 = the thesis's loss.
    """

    def __init__(self, latent_dim: int, variational: bool = True, beta: float = 1.0, width: int = 32,
                 motion: float = 0.0):
        super().__init__()
        if not (np.isfinite(beta) and beta >= 0):
            raise ValueError(f"beta must be a finite number >= 0 (1 = VAE), got {beta!r}")
        if not (np.isfinite(motion) and motion >= 0):
            raise ValueError(f"motion must be a finite number >= 0 (0 = the thesis's loss), got {motion!r}")
        self.variational, self.beta, self.motion = bool(variational), float(beta), float(motion)
        self.encoder = Encoder(latent_dim, probabilistic=self.variational, width=width)
        self.decoder = Decoder(latent_dim, width=width)

    @property
    def settings(self) -> dict:
        """What defines the network and its objective (a checkpoint must match it)."""
        out = {"name": self.name, "variational": self.variational, "beta": self.beta,
               "latent_dim": self.encoder.latent_dim, "width": self.encoder.width}
        return {**out, "motion": self.motion} if self.motion else out

    @property
    def name(self) -> str:
        if not self.variational:
            name = "AE"
        else:
            name = "VAE" if self.beta == 1.0 else f"beta-VAE, beta={self.beta:g}"
        return f"{name} + motion term" if self.motion else name

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """The latent state of each observation: the encoder's mean (B, S)."""
        out = self.encoder(obs)
        return out[0] if self.variational else out

    def reconstruct(self, obs: torch.Tensor) -> torch.Tensor:
        """dec(mu(o)) in [0, 1], (B, 6, 64, 64)."""
        return self.decoder(self.encode(obs))

    def losses(self, obs: torch.Tensor, generator=None) -> dict[str, torch.Tensor]:
        """Per-observation terms (B,): ``reconstruction`` (BCE), ``kl``, ``motion`` (the motion
        term's squared error, before its weight) and ``loss``."""
        obs = check_observations(obs)
        if self.variational:
            mean, logvar = self.encoder(obs)
            z = reparametrize(mean, logvar, generator)
            kl = gaussian_kl(mean, logvar)
        else:
            z = self.encoder(obs)
            kl = obs.new_zeros(len(obs))
        logits = self.decoder.logits(z)
        rec = bce(logits, obs)
        beta = self.beta if self.variational else 0.0
        loss = rec + beta * kl
        motion = obs.new_zeros(len(obs))
        if self.motion:
            motion = motion_error(torch.sigmoid(logits), obs)
            loss = loss + self.motion * motion
        return {"reconstruction": rec, "kl": kl, "motion": motion, "loss": loss}


def in_batches(fn, obs: torch.Tensor, batch_size: int) -> torch.Tensor:
    """fn applied to consecutive batches of ``obs`` without gradients, concatenated."""
    with torch.no_grad():
        return torch.cat([fn(obs[i:i + batch_size]) for i in range(0, len(obs), batch_size)])


def encode(model: Autoencoder, obs, batch_size: int = 256) -> np.ndarray:
    """Latent means of many observations (N, 6, 64, 64) -> (N, S) numpy, in batches, no grad."""
    model.eval()
    return in_batches(model.encode, as_observations(obs, "obs"), batch_size).numpy()


def reconstruct(model: Autoencoder, obs, batch_size: int = 256) -> np.ndarray:
    """Reconstructions dec(mu(o)) of many observations, (N, 6, 64, 64) numpy."""
    model.eval()
    return in_batches(model.reconstruct, as_observations(obs, "obs"), batch_size).numpy()


def evaluate_loss(model: Autoencoder, obs, batch_size: int = 256, seed: int = 0) -> dict[str, float]:
    """Mean loss terms over ``obs`` with a fixed noise seed (comparable between epochs)."""
    model.eval()
    obs = as_observations(obs, "obs")
    g = torch.Generator().manual_seed(seed)
    sums = {"loss": 0.0, "reconstruction": 0.0, "kl": 0.0, "motion": 0.0}
    with torch.no_grad():
        for i in range(0, len(obs), batch_size):
            for k, v in model.losses(obs[i:i + batch_size], g).items():
                sums[k] += float(v.sum())
    return {k: v / len(obs) for k, v in sums.items()}


def _check_training_args(train_obs, val_obs, epochs, batch_size, lr):
    if not (isinstance(epochs, int) and epochs >= 1):
        raise ValueError(f"epochs must be a positive integer, got {epochs!r}")
    if not (isinstance(batch_size, int) and batch_size >= 1):
        raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
    if not (np.isfinite(lr) and lr > 0):
        raise ValueError(f"lr must be a positive number, got {lr!r}")
    train_obs = as_observations(train_obs, "train_obs")
    val_obs = as_observations(val_obs, "val_obs")
    if len(train_obs) == 0 or len(val_obs) == 0:
        raise ValueError("train_obs and val_obs must each hold at least one observation")
    return train_obs, val_obs


def checkpoint_settings(model: Autoencoder, train_obs, val_obs, seed: int, batch_size: int,
                        lr: float) -> dict:
    """What a checkpoint of ``train_autoencoder`` must have been written with to be resumed."""
    return {"seed": seed, "batch_size": batch_size, "lr": lr, "network": model.settings,
            "data": tensor_fingerprint(torch.as_tensor(train_obs), torch.as_tensor(val_obs))}


def train_autoencoder(model: Autoencoder, train_obs, val_obs, *, epochs: int, batch_size: int,
                      lr: float = 1e-3, seed: int = 0, checkpoint: str | Path | None = None,
                      snapshot_epochs=(), device=None, progress: bool = True) -> dict:
    """Train ``model`` in place with Adam; at the end it holds the best validation epoch's weights.

    Args:
        train_obs, val_obs: (N, 6, 64, 64) float observations in [0, 1].
        epochs, batch_size, lr: Section 5.5 uses 2000, 1024, 1e-3.
        seed: seeds the minibatch order and the reparametrisation noise.
        checkpoint: file written after every epoch; if it exists, training resumes from it (a run
            that was complete returns at once; one with more ``epochs`` continues it). It is
            refused (ValueError) if it was written for another network, objective, seed, batch
            size, learning rate or other observations. Delete it to retrain.
        snapshot_epochs: epochs (1-based) after which the encoder's weights are kept, e.g. for
            plotting the latent space during training (Figs. 5.4, 5.5).
        device: where to train (e.g. ``lgp_minimal.get_device()``; None: the CPU). The model and the
            observations are moved there for training; the model ends on the CPU, and the
            checkpoint and snapshots hold CPU tensors.
    Returns:
        history, a dict (E = epochs; losses are per observation, Eq. 3.2.5 / 3.2.16):

        | Key                     | Shape  | Description                                       |
        |-------------------------|--------|---------------------------------------------------|
        | ``train_loss``          | (E,)   | the training loss (reconstruction + beta KL)      |
        | ``train_reconstruction``| (E,)   | its binary cross-entropy part                     |
        | ``train_kl``            | (E,)   | its KL part (0 for an AE)                         |
        | ``val_loss``            | (E,)   | the validation loss, fixed noise seed             |
        | ``val_reconstruction``  | (E,)   | its binary cross-entropy part                     |
        | ``epoch_time_s``        | (E,)   | seconds per epoch                                 |
        | ``best_epoch``          | int    | the epoch (1-based) whose weights the model holds |
        | ``best_val_loss``       | float  | its validation loss                               |
        | ``snapshots``           | dict   | {epoch: encoder state dict} for ``snapshot_epochs``|
    """
    train_obs, val_obs = _check_training_args(train_obs, val_obs, epochs, batch_size, lr)
    device = torch.device("cpu" if device is None else device)
    model.to(device)
    train_obs, val_obs = train_obs.to(device), val_obs.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    keys = ("train_loss", "train_reconstruction", "train_kl", "val_loss", "val_reconstruction",
            "epoch_time_s")
    state = {"epoch": 0, "history": {k: [] for k in keys}, "best_val_loss": float("inf"),
             "best_epoch": 0, "best_model": cpu_state(model), "snapshots": {}}
    path = checkpoint_path(checkpoint)
    settings = {} if path is None else checkpoint_settings(model, train_obs, val_obs, seed, batch_size, lr)
    if path is not None and path.exists():
        saved = load_checkpoint(path, settings)
        model.load_state_dict(saved["model"])
        optimizer.load_state_dict(saved["optimizer"])
        generator.set_state(saved["generator"])
        state = {k: saved[k] for k in state}
    bar = tqdm(range(state["epoch"], epochs), desc=f"{model.name}", disable=not progress,
               initial=state["epoch"], total=epochs, leave=False)
    for epoch in bar:
        t0 = time.perf_counter()
        model.train()
        sums = np.zeros(3)
        for idx in torch.randperm(len(train_obs), generator=generator).split(batch_size):
            terms = model.losses(train_obs[idx], generator)
            loss = terms["loss"].mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            sums += [float(terms[k].detach().sum()) for k in ("loss", "reconstruction", "kl")]
        val = evaluate_loss(model, val_obs, seed=seed)
        h = state["history"]
        for k, v in zip(keys[:3], sums / len(train_obs)):
            h[k].append(float(v))
        h["val_loss"].append(val["loss"])
        h["val_reconstruction"].append(val["reconstruction"])
        if not np.isfinite(val["loss"]):
            raise FloatingPointError(f"validation loss is {val['loss']} after epoch {epoch + 1}; "
                                     "lower lr or check the observations")
        if val["loss"] < state["best_val_loss"]:
            state.update(best_val_loss=val["loss"], best_epoch=epoch + 1, best_model=cpu_state(model))
        if epoch + 1 in snapshot_epochs:
            state["snapshots"][epoch + 1] = cpu_state(model.encoder)
        h["epoch_time_s"].append(time.perf_counter() - t0)
        state["epoch"] = epoch + 1
        bar.set_postfix(train=f"{h['train_loss'][-1]:.1f}", val=f"{val['loss']:.1f}",
                        best=state["best_epoch"])
        if path is not None:
            save_checkpoint({**state, **settings, "model": cpu_state(model),
                             "optimizer": optimizer.state_dict(), "generator": generator.get_state()},
                            path)
    model.to("cpu")
    model.load_state_dict(state["best_model"])
    model.eval()
    history = {k: np.asarray(v) for k, v in state["history"].items()}
    history.update(best_epoch=state["best_epoch"], best_val_loss=state["best_val_loss"],
                   snapshots=state["snapshots"])
    return history
