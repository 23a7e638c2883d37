"""GP dynamics models: one GP per state dimension on inputs [s, a] (Sections 4.1, 4.2, 5.6).

The transition s_{t+1} = f(s_t, a_t) + eps of the state-space model (4.1.1) is learned with E
independent GPs, f_i ~ GP(proj_i, k_RBF^(i)): the prior mean of output i is state coordinate i
(the identity mean of Section 4.2, equivalent to PILCO's GP on state differences), so far from the
data the model predicts an unchanged state instead of s_{t+1} = 0.

Section 5.6's training: Adam with lr 0.1 on the per-point MLL, a Gamma(1, 5) prior on each
outputscale sigma_f^2 and Gamma(2, 0.5) on each lengthscale ((concentration, rate), see
``priors.gamma_log_prob``: means 0.2 and 4), the signal-to-noise penalty (5.4.1) and the noise
lower bound 1e-4.

Thesis: Sections 4.1, 4.2, 5.4, 5.6. Chapter: book/05_6_gp_dynamics_on_states.ipynb.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import nn

from .gp import GP, IdentityMean
from .posterior import MEAN_BLOCK
from .priors import LENGTHSCALE_PRIOR, OUTPUTSCALE_PRIOR, gamma_log_prob



def transitions(states, actions) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Stack rollouts into transitions: states (n, T + 1, S), actions (n, T, A) ->
    S (n T, S), A (n T, A), S' (n T, S) as float64 tensors (Section 4.2's matrices)."""
    states = torch.as_tensor(np.asarray(states), dtype=torch.float64)
    actions = torch.as_tensor(np.asarray(actions), dtype=torch.float64)
    if states.dim() != 3 or actions.dim() != 3 or states.shape[:2] != (actions.shape[0], actions.shape[1] + 1):
        raise ValueError(f"states must be (n, T + 1, S) and actions (n, T, A); got "
                         f"{tuple(states.shape)} and {tuple(actions.shape)}")
    S, A = states.shape[-1], actions.shape[-1]
    return (states[:, :-1].reshape(-1, S), actions.reshape(-1, A), states[:, 1:].reshape(-1, S))


class GPDynamics(nn.Module):
    """s_{t+1} ~ N(mean, var) from [s_t, a_t], one identity-mean GP per state dimension.

    Args:
        state_dim: S. action_dim: A.
        outputscale_prior, lengthscale_prior: Gamma (concentration, rate) or None.
        snr_penalty: use Eq. (5.4.1) in ``fit``. noise_bound: lower bound on sigma_n^2.
        dtype: of the GP linear algebra (float64; float32 shows the instabilities of Section 5.4).
        gp_factory: what makes the GP from the first evidence, called as
            ``gp_factory(x, y, mean=..., noise_bound=..., dtype=...)`` (default ``GP``, the exact
            GP; ``sparse_gp.SparseGP.factory(M)`` for M inducing inputs). Training, prediction
            and moment matching read only its ``fit``, ``posterior()`` and hyperparameters.
    """

    def __init__(self, state_dim: int, action_dim: int, outputscale_prior=OUTPUTSCALE_PRIOR,
                 lengthscale_prior=LENGTHSCALE_PRIOR, snr_penalty: bool = True,
                 noise_bound: float = 1e-4, dtype: torch.dtype = torch.float64,
                 gp_factory: Callable[..., GP] | None = None):
        super().__init__()
        if state_dim < 1 or action_dim < 1:
            raise ValueError(f"state_dim and action_dim must be >= 1, got {state_dim}, {action_dim}")
        if gp_factory is not None and not callable(gp_factory):
            raise ValueError(f"gp_factory must be callable like GP (or None for the exact GP), "
                             f"got {gp_factory!r}")
        self.state_dim, self.action_dim = state_dim, action_dim
        self.outputscale_prior, self.lengthscale_prior = outputscale_prior, lengthscale_prior
        self.snr_penalty, self.noise_bound, self.dtype = snr_penalty, noise_bound, dtype
        self.gp_factory = gp_factory or GP
        self.gp: GP | None = None

    def log_prior(self) -> torch.Tensor:
        """The log Gamma hyperpriors of this model (Section 5.6) at the GP's hyperparameters,
        summed (0 without priors); the latent objectives add it as this model's fit does."""
        gp = self.require_gp()
        out = gp.raw_noise.new_zeros(())
        if self.outputscale_prior is not None:
            out = out + gamma_log_prob(gp.outputscale, *self.outputscale_prior).sum()
        if self.lengthscale_prior is not None:
            out = out + gamma_log_prob(gp.lengthscale, *self.lengthscale_prior).sum()
        return out

    # ----- evidence ----------------------------------------------------------------------------
    def _inputs(self, states, actions) -> torch.Tensor:
        states = torch.as_tensor(states, dtype=torch.float64)
        actions = torch.as_tensor(actions, dtype=torch.float64, device=states.device)
        if states.dim() != 2 or states.shape[-1] != self.state_dim:
            raise ValueError(f"states must be (B, {self.state_dim}), got {tuple(states.shape)}")
        if actions.dim() != 2 or actions.shape != (states.shape[0], self.action_dim):
            raise ValueError(f"actions must be ({states.shape[0]}, {self.action_dim}), got "
                             f"{tuple(actions.shape)}")
        return torch.cat([states, actions], -1)                               # (B, S + A)

    def set_data(self, states, actions, next_states) -> None:
        """Replace the evidence with transitions (B, S), (B, A), (B, S), keeping the
        hyperparameters (Section 5.9); the first call creates the GPs."""
        x = self._inputs(states, actions)
        y = torch.as_tensor(next_states, dtype=torch.float64)
        if y.shape != (x.shape[0], self.state_dim):
            raise ValueError(f"next_states must be ({x.shape[0]}, {self.state_dim}), got {tuple(y.shape)}")
        if self.gp is None:
            self.gp = self.gp_factory(x, y, mean=IdentityMean(self.state_dim),
                                      noise_bound=self.noise_bound, dtype=self.dtype)
        else:
            self.gp.set_data(x, y)

    def extend_data(self, states, actions, next_states) -> None:
        """Append transitions to the evidence, keeping the hyperparameters."""
        self.require_gp()
        x = self._inputs(states, actions)
        y = torch.as_tensor(next_states, dtype=self.gp.train_y.dtype)
        self.gp.set_data(torch.cat([self.gp.train_x, x.to(self.gp.train_x.dtype)]),
                         torch.cat([self.gp.train_y, y]))

    def require_gp(self) -> GP:
        if self.gp is None:
            raise RuntimeError("the model has no evidence yet: call fit(...) or set_data(...) first")
        return self.gp

    # ----- training ------------------------------------------------------------------------------
    def fit(self, states, actions, next_states, iterations: int, lr: float = 0.1,
            validation: tuple | None = None, progress: bool = True) -> dict[str, np.ndarray]:
        """Fit the hyperparameters on transitions (N, S), (N, A), (N, S) (Section 5.6).

        ``validation``: optional (states, actions, next_states) whose one-step RMSE is recorded
        every iteration (``history["val_rmse"]``). Returns ``GP.fit``'s history, whose ``mll``
        is per GP, summed over the N points.
        """
        self.set_data(states, actions, next_states)
        callback = None
        if validation is not None:
            vx = self._inputs(validation[0], validation[1])
            vy = torch.as_tensor(validation[2], dtype=torch.float64)
            callback = lambda: {"val_rmse": (self.gp.predict_mean(vx) - vy).square().mean().sqrt().item()}
        return self.gp.fit(iterations, lr=lr, outputscale_prior=self.outputscale_prior,
                           lengthscale_prior=self.lengthscale_prior, snr_penalty=self.snr_penalty,
                           progress=progress, callback=callback)

    def refit(self, iterations: int, lr: float = 0.1, progress: bool = False) -> dict[str, np.ndarray]:
        """Re-estimate the hyperparameters on the current evidence with the exact MLL (Section
        5.6's training: Adam, the same priors and penalty), starting from their current values;
        the evidence is unchanged. After joint training (Section 5.7.2) the hyperparameters come
        from minibatch MLLs (the subset-of-data term III of Eq. 4.4.19 on B points), which is
        biased (chapter 4.3); a refit on the N evidence points is the exact objective (beyond the
        thesis). Returns ``GP.fit``'s history."""
        gp = self.require_gp()
        if not (isinstance(iterations, int) and iterations >= 1):
            raise ValueError(f"iterations must be a positive integer, got {iterations!r}")
        S = self.state_dim
        x, y = gp.train_x.detach().clone(), gp.train_y.detach().clone()
        return self.fit(x[:, :S], x[:, S:], y, iterations=iterations, lr=lr, progress=progress)

    # ----- prediction ----------------------------------------------------------------------------
    def belief(self, observed_states, frames=None) -> torch.Tensor:
        """The model's state at T time points: the observed states (T, S) themselves, float64
        (``frames`` are for the latent models, which encode them; see ``control.mpc_episode``)."""
        return torch.as_tensor(np.asarray(observed_states), dtype=torch.float64)

    def predict(self, states, actions) -> tuple[torch.Tensor, torch.Tensor]:
        """p(s_{t+1} | s_t, a_t) of Section 4.2: mean (B, S) and variance (B, S), noise included."""
        return self.require_gp().predict(self._inputs(states, actions), noise=True)

    def predict_mean(self, states, actions, dtype: torch.dtype | None = None,
                     block: int = MEAN_BLOCK, *, fused: bool | None = None) -> torch.Tensor:
        """The mean of p(s_{t+1} | s_t, a_t) only, for planning: (B, S) (fast, cached solves, no
        gradients; use ``predict`` for a differentiable prediction). ``dtype``, ``block``,
        ``fused``: see ``Posterior.predict_mean``."""
        gp = self.require_gp()
        with torch.no_grad():
            return gp.predict_mean(self._inputs(states, actions), dtype=dtype, block=block, fused=fused)

    def one_step_rmse(self, states, actions, next_states, per_dimension: bool = False):
        """Root mean squared error of the predicted mean over points and state dimensions (a
        float), or with ``per_dimension`` over points only (an (S,) numpy array)."""
        target = torch.as_tensor(next_states, dtype=torch.float64)
        predicted = self.predict_mean(states, actions)                      # (B, S)
        if target.shape != predicted.shape:
            raise ValueError(f"next_states must be {tuple(predicted.shape)} like the predictions "
                             f"for these states and actions, got shape {tuple(target.shape)}")
        if per_dimension:
            return (predicted - target).square().mean(0).sqrt().detach().numpy()
        return (predicted - target).square().mean().sqrt().item()
