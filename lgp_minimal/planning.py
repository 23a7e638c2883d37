"""Planning with the cross-entropy method (Section 4.7.2, Algorithm 1), and rewards under a belief.

``cem`` follows Algorithm 1 line by line, batched over the J candidates: sample J action sequences
from a diagonal Gaussian (starting at N(0, I), clipped to the action bounds), score them with the
objective, refit mean and variance to the K best (Eq. 4.7.5), repeat I times, return the mean. Its
sizes travel as one ``CEMConfig``; ``trace=`` records every iteration (``CEMIteration``), which
is what chapter 4.7 draws.

``expected_saturating_reward`` is the closed-form expectation of PILCO's saturating reward
exp(-1/2 (s - s*)^T W (s - s*)) under a Gaussian state belief, which makes the expected return of
a moment-matched rollout (Section 4.6.2) an exact objective for CEM; ``sigma_point_expectation``
averages any reward (the true one, a learned one) over a Gaussian belief (the unscented transform).

Thesis: Sections 4.7.2, 4.7.3, Algorithm 1; Deisenroth and Rasmussen (2011) for the reward.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Callable

import torch

from .linalg import all_finite, check_covariance


@dataclass(frozen=True)
class CEMConfig:
    """The sizes of Algorithm 1 (Section 4.7.3). Section 5.8 plans with H = 20, I = 10,
    J = 10000, K = 100 (the ``full`` budget); ``recipes.cem_config`` gives a budget's.

    Two options beyond the thesis, off by default (Algorithm 1 starts every plan at N(0, I)):
    ``initial_std``: the standard deviation of f_0 (None: 1, the thesis's; a system whose actions
    span more than +-1 may want its bound); ``warm_start``: ``control.mpc_episode`` starts each
    step's f_0 at the previous step's plan shifted by one step (its last action repeated), as
    PETS and most MPC planners do, so the iterations refine a plan instead of finding it anew."""

    horizon: int          # H: steps of each action sequence
    iterations: int       # I: refits of the sampling distribution
    candidates: int       # J: action sequences sampled per iteration
    elites: int           # K <= J: the best ones the distribution is refitted to
    initial_std: float | None = None    # of f_0 (None: 1, Algorithm 1's)
    warm_start: bool = False            # f_0's mean at the previous plan, shifted (mpc_episode)

    def __post_init__(self):
        for name in ("horizon", "iterations", "candidates", "elites"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"CEMConfig.{name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.elites > self.candidates:
            raise ValueError(f"CEMConfig needs elites <= candidates, got elites={self.elites}, "
                             f"candidates={self.candidates}")
        std = self.initial_std
        if std is not None and not (isinstance(std, numbers.Real) and not isinstance(std, bool)
                                    and math.isfinite(std) and std > 0):
            raise ValueError(f"CEMConfig.initial_std must be a finite number > 0 (the standard "
                             f"deviation of f_0) or None (1, Algorithm 1's), got {std!r}")
        if not isinstance(self.warm_start, bool):
            raise ValueError(f"CEMConfig.warm_start must be True or False, got {self.warm_start!r}")

    def replace(self, **changes) -> "CEMConfig":
        return dataclasses.replace(self, **changes)

    def fields(self) -> dict:
        """The settings as a dict, the options only where they are not their defaults (so a key
        computed from the thesis's sizes stays what it was)."""
        out = dataclasses.asdict(self)
        for name, default in (("initial_std", None), ("warm_start", False)):
            if out[name] == default:
                del out[name]
        return out


@dataclass(frozen=True)
class CEMIteration:
    """One iteration of Algorithm 1 as ``cem(trace=...)`` records it.

    | Symbol          | Shape      | Description                                              |
    |-----------------|------------|----------------------------------------------------------|
    | ``sample_mean``, ``sample_std`` | (H, A) | f_{i-1}, the Gaussian the candidates came from |
    | ``candidates``  | (J, H, A)  | the sampled action sequences, clipped to the bounds      |
    | ``returns``     | (J,)       | their returns under the objective                        |
    | ``elites``      | (K,)       | indices of the K best candidates                         |
    | ``elite_mean``, ``elite_std`` | (H, A) | f_i, refitted to the elites (Eq. 4.7.5)      |
    """

    sample_mean: torch.Tensor
    sample_std: torch.Tensor
    candidates: torch.Tensor
    returns: torch.Tensor
    elites: torch.Tensor
    elite_mean: torch.Tensor
    elite_std: torch.Tensor

    @property
    def elite_return(self) -> float:
        """The mean return of the elites."""
        return self.returns[self.elites].mean().item()


def cem(objective: Callable[[torch.Tensor], torch.Tensor], config: CEMConfig, action_dim: int,
        action_bounds: tuple[float, float], seed: int | None = None,
        trace: list | None = None, initial_mean: torch.Tensor | None = None) -> torch.Tensor:
    """Algorithm 1: the cross-entropy method over action sequences.

    Args:
        objective: maps candidate sequences (J, H, A) to their returns (J,) (higher is better);
            NaN or infinite returns are refused (score an infeasible candidate with a finite
            penalty instead of -inf).
        config: the sizes H, I, J, K. action_dim: A. action_bounds: (low, high), candidates are
            clipped to it. seed: for the candidate samples.
        trace: if a list is given, one :class:`CEMIteration` is appended per iteration.
        initial_mean: (H, A), the mean of f_0 (None: 0, Algorithm 1's line 1; an MPC warm start
            passes the previous plan shifted by one step).
    Returns:
        the final mean action sequence (H, A).
    """
    if not isinstance(config, CEMConfig):
        raise TypeError(f"config must be a CEMConfig(horizon, iterations, candidates, elites), got "
                        f"{type(config).__name__}")
    low, high = action_bounds
    if not low < high:
        raise ValueError(f"action_bounds must be (low, high) with low < high, got {action_bounds}")
    H, J, K = config.horizon, config.candidates, config.elites
    g = torch.Generator().manual_seed(seed) if seed is not None else None
    # line 1: f_0 = N(0, I) (or N(initial_mean, initial_std^2 I), the options beyond the thesis)
    mean = torch.zeros(H, action_dim, dtype=torch.float64)
    if initial_mean is not None:
        initial_mean = torch.as_tensor(initial_mean, dtype=torch.float64)
        if initial_mean.shape != (H, action_dim) or not all_finite(initial_mean):
            raise ValueError(f"initial_mean must be {H} x {action_dim} finite actions (H, A), got "
                             f"shape {tuple(initial_mean.shape)}")
        mean = initial_mean.clone()
    std = torch.full((H, action_dim), 1.0 if config.initial_std is None else config.initial_std,
                     dtype=torch.float64)
    for _ in range(config.iterations):                                      # line 2
        # line 3: J candidates from f_{i-1}, clipped to the action bounds
        noise = torch.randn(J, H, action_dim, generator=g, dtype=torch.float64)
        actions = (mean + std * noise).clamp(low, high)                     # (J, H, A)
        returns = torch.as_tensor(objective(actions), dtype=torch.float64)  # line 4, (J,)
        if returns.shape != (J,):
            raise ValueError(f"objective must return ({J},) returns, got {tuple(returns.shape)}")
        if not all_finite(returns):
            bad = int((~torch.isfinite(returns)).sum())
            raise ValueError(f"the objective returned NaN or inf for {bad} of {J} candidates "
                             f"(first: {returns[~torch.isfinite(returns)][0].item()}); CEM cannot "
                             "rank them. Check the model's predictions and the reward for these "
                             "actions")
        best = _elite_indices(returns, K)                                   # line 5
        new_mean, new_std = _refit(actions[best])                           # lines 6-7
        if trace is not None:
            trace.append(CEMIteration(mean, std, actions, returns, best, new_mean, new_std))
        mean, std = new_mean, new_std
    return mean                                                             # line 9


def _elite_indices(returns: torch.Tensor, elites: int) -> torch.Tensor:
    """Indices of the ``elites`` highest returns (NaN counts as worst)."""
    return torch.topk(torch.nan_to_num(returns, nan=-torch.inf), elites).indices


def _refit(top: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. (4.7.5) for elites (K, H, A): their mean and standard deviation with 1 / K."""
    return top.mean(0), top.std(0, unbiased=False)


def cem_refit(actions: torch.Tensor, returns: torch.Tensor, elites: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Lines 5-7 of Algorithm 1: the K = ``elites`` candidates (J, H, A) with the highest
    ``returns`` (J,) (NaN counts as worst), and the Gaussian closest to them in cross entropy,
    Eq. (4.7.5): their mean and their standard deviation with 1 / K (not 1 / (K - 1)), (H, A) each."""
    return _refit(actions[_elite_indices(returns, elites)])


def expected_saturating_reward(mean: torch.Tensor, cov: torch.Tensor, target: torch.Tensor,
                               weight: torch.Tensor) -> torch.Tensor:
    """E[exp(-1/2 (s - s*)^T W (s - s*))] for s ~ N(mean (..., S), cov (..., S, S)).

    = |I + cov W|^(-1/2) exp(-1/2 (m - s*)^T W (I + cov W)^-1 (m - s*)), with W (S, S) symmetric
    positive semi-definite; equals the reward at the mean when cov = 0.
    """
    S = mean.shape[-1]
    if cov.shape != (*mean.shape, S):
        raise ValueError(f"cov must be {(*mean.shape, S)} for mean {tuple(mean.shape)}, got {tuple(cov.shape)}")
    check_covariance(cov, "cov (the state covariance)")
    check_covariance(torch.as_tensor(weight, dtype=mean.dtype), "weight (W of the reward)")
    eye = torch.eye(S, dtype=mean.dtype)
    A = eye + cov @ weight                                                  # (..., S, S)
    d = (mean - target).unsqueeze(-1)                                       # (..., S, 1)
    inner = (d.mT @ weight @ torch.linalg.solve(A, d)).squeeze(-1).squeeze(-1)
    return torch.exp(-0.5 * inner) / torch.sqrt(torch.linalg.det(A))


def sigma_point_expectation(fn, mean: torch.Tensor, cov: torch.Tensor) -> torch.Tensor:
    """E[fn(s)] for s ~ N(mean (..., S), cov (..., S, S)) with 2S symmetric sigma points.

    The points are mean +- sqrt(S) * c_i with c_i the columns of a square root of cov (from its
    eigen-decomposition; ``cov`` must be positive semi-definite, and eigenvalues below zero by
    rounding are clipped to 0), each of weight 1 / (2S): the
    unscented transform with kappa = 0, exact for polynomials of degree <= 3 in s (so for the
    quadratic Pendulum cost in the state encoding up to the angle's nonlinearity). ``fn`` maps
    states (2S, ..., S) to values (2S, ...); returns (...). With cov = 0 it is fn(mean).
    """
    S = mean.shape[-1]
    if cov.shape != (*mean.shape, S):
        raise ValueError(f"cov must be {(*mean.shape, S)} for mean {tuple(mean.shape)}, got {tuple(cov.shape)}")
    check_covariance(cov, "cov (the state covariance)")
    evals, evecs = torch.linalg.eigh(cov)
    root = evecs * evals.clamp(min=0.0).sqrt().unsqueeze(-2)               # (..., S, S), columns
    offsets = (S ** 0.5) * root.movedim(-1, 0)                              # (S, ..., S)
    points = torch.cat([mean + offsets, mean - offsets], 0)                 # (2S, ..., S)
    return torch.as_tensor(fn(points), dtype=mean.dtype).mean(0)
