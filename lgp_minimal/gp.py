"""Exact Gaussian process regression: E independent GPs on shared inputs.

- Marginal log-likelihood, Eq. (3.3.13), with an analytic gradient (``mll.ExactMLL``: no autograd
  through the Cholesky factorisation, which is what makes it fast).
- Posterior mean and (co)variance, Eq. (3.3.11), with a deterministic mean function (Section 4.2).
- Gamma hyperpriors, Eqs. (3.3.16)-(3.3.17), the signal-to-noise penalty, Eq. (5.4.1) (both in
  ``priors``), and a noise lower bound (Sections 5.4, 5.6).
- The fitted state as a frozen ``posterior.Posterior`` (``GP.posterior()``: inputs,
  hyperparameters, mean function, Cholesky factor, alpha) that every prediction reads, with a fast
  batched posterior mean (``predict_mean``) for planners that query thousands of inputs.

Conventions: ``lengthscale`` (E, D), ``outputscale`` = sigma_f^2 (E,), ``noise`` = sigma_n^2 (E,),
each stored through a softplus (``noise = noise_bound + softplus(raw)``). GP linear algebra is
float64 by default. Shapes: N training points, M test points, D input and E output dimensions.

Reuse: without gradients (under ``torch.no_grad()``) the posterior is computed once and reused
until the data (``set_data``) or a hyperparameter (any in-place update, e.g. an optimiser step)
changes; with gradients, ``posterior()`` and ``predict`` build a differentiable graph.

Thesis: Section 3.3 (Eqs. 3.3.11-3.3.17), Section 4.2, Section 5.4 (Eq. 5.4.1), Section 5.6.
Chapters: book/03_3_gaussian_processes.ipynb, book/05_6_gp_dynamics_on_states.ipynb.
"""
from __future__ import annotations

import numbers
from typing import Callable

import numpy as np
import torch
from torch import nn

from .linalg import NotPositiveDefiniteError, sample_mvn
from .mll import ExactMLL, mll_forward
from .posterior import MEAN_BLOCK, Posterior, mean_at, posterior
from .priors import gamma_log_prob
from .priors import snr_penalty as _snr_penalty  # GP.fit has a boolean argument of this name
from .progress import tqdm

def inverse_softplus(x: torch.Tensor) -> torch.Tensor:
    """softplus^-1(x) = x + log(1 - exp(-x)), stable for small and large x > 0."""
    return x + torch.log(-torch.expm1(-x))


DIVERGED_RISE = 0.05        # GP.fit: a final loss this much above the start (relative) is divergence


def _is_count(value) -> bool:
    """An integer (Python's or numpy's), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


class FitDivergedError(ValueError):
    """``GP.fit`` made the hyperparameters worse or non-finite (usually: lr too large)."""


class IdentityMean(nn.Module):
    """Prior mean of output e is input coordinate e: mu(x) = x[..., :E] (Section 4.2)."""

    def __init__(self, n_outputs: int):
        super().__init__()
        self.n_outputs = n_outputs

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] < self.n_outputs:
            raise ValueError(f"IdentityMean({self.n_outputs}) needs inputs with at least "
                             f"{self.n_outputs} dimensions, got D={x.shape[-1]}")
        return x[..., : self.n_outputs]                                  # (..., N, E)


def _as_data(name: str, value, dtype, device, ndim: int) -> torch.Tensor:
    t = torch.as_tensor(value)
    if not (t.is_floating_point() or t.dtype in (torch.int32, torch.int64)):
        raise ValueError(f"{name} must be a real tensor, got dtype {t.dtype}")
    t = t.to(dtype=dtype, device=device)
    if t.dim() != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name} contains NaN or inf; clean the data before building the GP")
    return t


def _as_hyper(name: str, value, shape, dtype, device, lower: float = 0.0) -> torch.Tensor:
    t = torch.as_tensor(value, dtype=dtype, device=device)
    try:
        t = t.expand(shape).clone()
    except RuntimeError:
        raise ValueError(f"{name} must broadcast to {tuple(shape)}, got shape {tuple(t.shape)}")
    if not bool((t > lower).all()):
        bound = "positive" if lower == 0 else f"above the noise lower bound {lower:g}"
        raise ValueError(f"{name} must be {bound}, got {t.flatten().tolist()}")
    return t


class GP(nn.Module):
    """E independent exact GPs with RBF-ARD kernels, sharing inputs ``train_x``.

    Args:
        train_x: (N, D) inputs. train_y: (N, E) targets ((N,) means E = 1).
        lengthscale: (E, D), (D,) or a float (default 1). outputscale: (E,) or float (default 1).
        noise: (E,) or float (default 0.1, or 2 x noise_bound if that is larger).
        mean: None (zero mean) or a callable (..., N, D) -> (..., N, E), e.g. IdentityMean(E).
        noise_bound: lower bound on sigma_n^2 (default 1e-4, Sections 5.4 and 5.6); 0 allowed.
        dtype: float64 by default.
    """

    def __init__(self, train_x, train_y, lengthscale=None, outputscale=None, noise=None,
                 mean: Callable[[torch.Tensor], torch.Tensor] | None = None,
                 noise_bound: float = 1e-4, dtype: torch.dtype = torch.float64):
        super().__init__()
        if noise_bound < 0:
            raise ValueError(f"noise_bound must be >= 0, got {noise_bound}")
        self.noise_bound = float(noise_bound)
        self.mean = mean
        self._data_version = 0
        self._posterior = None      # (state key, Posterior), see posterior()
        x, y = self._check_data(train_x, train_y, dtype, getattr(train_x, "device", None))
        E, D = y.shape[-1], x.shape[-1]
        self.register_buffer("train_x", x)
        self.register_buffer("train_y", y)
        self.raw_lengthscale = nn.Parameter(torch.zeros(E, D, dtype=dtype, device=x.device))
        self.raw_outputscale = nn.Parameter(torch.zeros(E, dtype=dtype, device=x.device))
        self.raw_noise = nn.Parameter(torch.zeros(E, dtype=dtype, device=x.device))
        self.set_hyperparameters(
            lengthscale=1.0 if lengthscale is None else lengthscale,
            outputscale=1.0 if outputscale is None else outputscale,
            noise=max(0.1, 2 * self.noise_bound) if noise is None else noise)

    # ----- data and hyperparameters -------------------------------------------------------
    def _check_data(self, train_x, train_y, dtype, device):
        x = _as_data("train_x", train_x, dtype, device, ndim=2)
        y = torch.as_tensor(train_y)
        y = _as_data("train_y", y[:, None] if y.dim() == 1 else y, dtype, x.device, ndim=2)
        if x.shape[0] != y.shape[0]:
            raise ValueError(f"train_x has N={x.shape[0]} points but train_y has N={y.shape[0]}")
        if x.shape[0] == 0:
            raise ValueError("train_x is empty; a GP needs at least one training point")
        return x, y

    def set_data(self, train_x, train_y) -> None:
        """Replace the evidence, keeping the hyperparameters (e.g. Section 5.9's transfer)."""
        x, y = self._check_data(train_x, train_y, self.train_x.dtype, self.train_x.device)
        if x.shape[-1] != self.train_x.shape[-1] or y.shape[-1] != self.train_y.shape[-1]:
            raise ValueError(f"new data must keep D={self.train_x.shape[-1]} and "
                             f"E={self.train_y.shape[-1]}, got D={x.shape[-1]}, E={y.shape[-1]}")
        self.train_x, self.train_y = x, y
        self._data_version += 1

    @torch.no_grad()
    def set_hyperparameters(self, lengthscale=None, outputscale=None, noise=None) -> None:
        """Set any of lengthscale (E, D), outputscale (E,), noise (E,); floats broadcast."""
        E, D = self.raw_lengthscale.shape
        kw = dict(dtype=self.raw_noise.dtype, device=self.raw_noise.device)
        if lengthscale is not None:
            self.raw_lengthscale.copy_(inverse_softplus(_as_hyper("lengthscale", lengthscale, (E, D), **kw)))
        if outputscale is not None:
            self.raw_outputscale.copy_(inverse_softplus(_as_hyper("outputscale", outputscale, (E,), **kw)))
        if noise is not None:
            t = _as_hyper("noise", noise, (E,), lower=self.noise_bound, **kw)
            self.raw_noise.copy_(inverse_softplus(t - self.noise_bound))

    @property
    def lengthscale(self) -> torch.Tensor:
        """(E, D) lengthscales l."""
        return nn.functional.softplus(self.raw_lengthscale)

    @property
    def outputscale(self) -> torch.Tensor:
        """(E,) signal variances sigma_f^2."""
        return nn.functional.softplus(self.raw_outputscale)

    @property
    def noise(self) -> torch.Tensor:
        """(E,) noise variances sigma_n^2 >= noise_bound."""
        return self.noise_bound + nn.functional.softplus(self.raw_noise)

    @property
    def n_outputs(self) -> int:
        return self.train_y.shape[-1]

    def prior_mean(self, x: torch.Tensor) -> torch.Tensor:
        """mu(x): (M, D) -> (M, E); zero without a mean function."""
        return mean_at(self.mean, x, self.n_outputs)

    def _residuals(self) -> torch.Tensor:
        return (self.train_y - self.prior_mean(self.train_x)).mT          # (E, N) y - mu

    # ----- marginal likelihood --------------------------------------------------------------
    def log_marginal_likelihood(self) -> torch.Tensor:
        """Eq. (3.3.13) for each output, summed over the N points (not divided by N): (E,).

        The factorisation it computes is kept as the ``posterior()`` of these hyperparameters.
        """
        keep = []
        mll = ExactMLL.apply(self.train_x, self._residuals(), self.lengthscale,
                             self.outputscale, self.noise, keep)
        with torch.no_grad():
            self._posterior = (self._state_key(), Posterior(
                self.train_x, self.lengthscale, self.outputscale, self.noise, self.mean,
                keep[0].detach(), keep[1].detach()))
        return mll

    def mll_per_point(self) -> torch.Tensor:
        """Eq. (3.3.13) divided by N, GPyTorch's convention (Table 5.3): (E,)."""
        return self.log_marginal_likelihood() / self.train_x.shape[0]

    def mll_terms(self) -> dict[str, torch.Tensor]:
        """The three terms of Eq. (3.3.13), each (E,): data_fit, complexity, constant."""
        data_fit, complexity, constant, *_ = mll_forward(
            self.train_x, self._residuals(), self.lengthscale, self.outputscale, self.noise)
        return {"data_fit": data_fit, "complexity": complexity, "constant": constant}

    # ----- posterior -------------------------------------------------------------------------
    def _needs_graph(self) -> bool:
        return torch.is_grad_enabled() and (
            any(p.requires_grad for p in self.parameters())
            or self.train_x.requires_grad or self.train_y.requires_grad)

    def _state_key(self):
        """Changes whenever the data or a hyperparameter changes (in place, e.g. an optimiser
        step or ``train_y.add_(1)``, bumps the tensor's version counter)."""
        return (self._data_version, self.train_x.data_ptr(), self.train_y.data_ptr(),
                self.train_x._version, self.train_y._version,
                tuple((p.data_ptr(), p._version) for p in self.parameters()))

    def posterior(self) -> Posterior:
        """The fitted state every prediction reads (Eq. 3.3.11): a frozen :class:`Posterior`.

        Without gradients (under ``torch.no_grad()``) it is computed once and reused until the
        data or a hyperparameter changes; otherwise it is built afresh, differentiable in the
        hyperparameters and the data."""
        if self._needs_graph():
            return self._new_posterior()
        key = self._state_key()
        if self._posterior is None or self._posterior[0] != key:
            with torch.no_grad():
                self._posterior = (key, self._new_posterior())
        return self._posterior[1]

    def _new_posterior(self) -> Posterior:
        """The posterior of the current data and hyperparameters, computed now (Eq. 3.3.11)."""
        return posterior(self.train_x, self.train_y, self.lengthscale, self.outputscale,
                         self.noise, self.mean)

    def predict(self, test_x, full_cov: bool = False, noise: bool = False):
        """Posterior of the latent f at ``test_x`` (M, D), Eq. (3.3.11) with the mean function
        (``Posterior.predict``, which checks the input).

        Returns:
            mean (M, E) and variance (M, E); with ``full_cov=True`` mean (M, E) and
            covariance (E, M, M). ``noise=True`` adds sigma_n^2 (the predictive of y).
        """
        return self.posterior().predict(test_x, full_cov=full_cov, noise=noise, name="test_x")

    def predict_mean(self, test_x: torch.Tensor, dtype: torch.dtype | None = None,
                     block: int = MEAN_BLOCK, *, fused: bool | None = None) -> torch.Tensor:
        """Posterior mean only, Eq. (3.3.11), fast for large batches: (M, D) -> (M, E)
        (``Posterior.predict_mean``, which checks the input as ``predict`` does at the cost of
        one sum; ``block`` and ``fused`` are its). Without gradients only; with them it falls
        back to ``predict``."""
        if self._needs_graph() or (torch.is_tensor(test_x) and test_x.requires_grad):
            if fused:
                raise ValueError("fused=True computes without gradients: call predict_mean under "
                                 "torch.no_grad(), or pass fused=None for a differentiable mean")
            return self.predict(test_x)[0]
        return self.posterior().predict_mean(test_x, dtype=dtype, block=block, fused=fused,
                                             name="test_x")

    def sample_posterior(self, test_x, n_samples: int, generator: torch.Generator | None = None,
                         noise: bool = False) -> torch.Tensor:
        """Joint samples of f (or y with ``noise=True``) at test_x (M, D): (S, M, E)."""
        mean, cov = self.predict(test_x, full_cov=True, noise=noise)      # (M, E), (E, M, M)
        return sample_mvn(mean.mT, cov, n_samples, generator=generator).mT  # (S, M, E)

    # ----- hyperparameter optimisation --------------------------------------------------------
    def fit(self, iterations: int, lr: float = 0.1, outputscale_prior: tuple | None = None,
            lengthscale_prior: tuple | None = None, snr_penalty: bool = False,
            progress: bool = True, callback: Callable[[], dict] | None = None
            ) -> dict[str, np.ndarray]:
        """Maximise the MLL with Adam, Eqs. (3.3.14)/(3.3.16).

        loss = -(sum_e MLL_e + log p(theta)) / N + sum_e penalty_e, i.e. GPyTorch's per-point
        ExactMarginalLogLikelihood (priors included, divided by N) that the thesis optimised,
        plus the signal-to-noise penalty of Eq. (5.4.1) when ``snr_penalty``.

        Args:
            iterations: Adam steps. lr: learning rate (thesis: 0.1, Section 5.6).
            outputscale_prior / lengthscale_prior: (concentration, rate) of a Gamma prior on
                sigma_f^2 / on every lengthscale (see ``gamma_log_prob``), or None.
            snr_penalty: add Eq. (5.4.1). progress: show a tqdm bar.
            callback: called (without gradients) at every recorded iteration; the values of the
                dict it returns are recorded under their keys (e.g. a validation RMSE).
        Returns:
            history, numpy arrays with one row per iteration (before its step) and the final
            values as the last row (T = iterations + 1):

            | Key             | Shape     | Description                                         |
            |-----------------|-----------|-----------------------------------------------------|
            | ``mll``         | (T, E)    | Eq. (3.3.13) of each GP, summed over the N points   |
            | ``loss``        | (T,)      | the minimised loss (see above)                      |
            | ``lengthscale`` | (T, E, D) | the hyperparameters                                 |
            | ``outputscale`` | (T, E)    |                                                     |
            | ``noise``       | (T, E)    |                                                     |
            | (callback keys) | (T, ...)  | what ``callback`` returned                          |

        Raises:
            FitDivergedError: the loss became NaN, or ended more than ``DIVERGED_RISE`` (relative,
                at least that much absolute) above where it started; the hyperparameters are
                restored (usually ``lr`` is too large). A small rise is Adam's first steps from a
                start that is already optimal, and is kept.
            NotPositiveDefiniteError: K + sigma_n^2 I became indefinite during the fit (the
                hyperparameters are restored).
        """
        if not (_is_count(iterations) and iterations >= 1) or not (np.isfinite(lr) and lr > 0):
            raise ValueError(f"need an integer iterations >= 1 and a finite lr > 0, got "
                             f"{iterations!r}, {lr!r}")
        N = self.train_x.shape[0]
        before = {k: v.detach().clone() for k, v in self.state_dict().items()}
        optimizer = torch.optim.Adam(self.parameters(), lr=lr)
        rows = {k: [] for k in ("mll", "loss", "lengthscale", "outputscale", "noise")}
        bar = tqdm(range(iterations + 1), desc="GP fit", disable=not progress, leave=False)
        for it in bar:
            try:
                loss, mll = self._fit_loss(outputscale_prior, lengthscale_prior, snr_penalty)
            except NotPositiveDefiniteError as err:
                if it == 0:
                    raise
                self.load_state_dict(before)
                raise NotPositiveDefiniteError(f"{err} (GP.fit at iteration {it} with lr={lr:g}; "
                                               "the hyperparameters are back at their values before "
                                               "the fit: a smaller lr, a higher noise_bound or "
                                               "float64 may help)") from err
            except ValueError as err:            # e.g. a hyperparameter that became NaN
                if it == 0:
                    raise
                self._diverged(before, lr, f"{err} at iteration {it}")
            if not bool(torch.isfinite(loss)):
                if it == 0:
                    raise ValueError(f"the loss at the starting hyperparameters is {loss.item()}; "
                                     "check the data and the priors")
                self._diverged(before, lr, f"the loss is {loss.item()} at iteration {it}")
            for key, value in (("mll", mll), ("loss", loss), ("lengthscale", self.lengthscale),
                               ("outputscale", self.outputscale), ("noise", self.noise)):
                rows[key].append(value.detach().cpu().numpy().copy())
            if callback is not None:
                with torch.no_grad():
                    for key, value in callback().items():
                        rows.setdefault(key, []).append(np.asarray(value))
            if it == iterations:
                break                                   # last row: the final hyperparameters
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            bar.set_postfix(mll_per_point=f"{mll.sum().item() / N:.3f}")
        start, end = float(rows["loss"][0]), float(rows["loss"][-1])
        if end > start + DIVERGED_RISE * max(1.0, abs(start)):
            self._diverged(before, lr, f"the loss rose from {start:.4g} to {end:.4g} over {iterations} "
                                       "iterations")
        return {k: np.stack(v) for k, v in rows.items()}

    def _fit_loss(self, outputscale_prior, lengthscale_prior, snr_penalty):
        """The loss that ``fit`` minimises, and the MLL of each GP (E,)."""
        mll = self.log_marginal_likelihood()                              # (E,)
        log_prior = mll.new_zeros(())
        if outputscale_prior is not None:
            log_prior = log_prior + gamma_log_prob(self.outputscale, *outputscale_prior).sum()
        if lengthscale_prior is not None:
            log_prior = log_prior + gamma_log_prob(self.lengthscale, *lengthscale_prior).sum()
        loss = -(mll.sum() + log_prior) / self.train_x.shape[0]
        if snr_penalty:
            loss = loss + _snr_penalty(self.outputscale, self.noise).sum()
        return loss, mll

    def _diverged(self, before: dict, lr: float, reason: str):
        self.load_state_dict(before)
        hint = "Use a smaller lr" + (" (Section 5.6 uses 0.1)" if lr > 0.1 else "")
        raise FitDivergedError(f"GP.fit diverged with lr={lr:g} ({reason}); the hyperparameters "
                               f"are back at their values before the fit. {hint}")
