"""Sparse variational GPs: M inducing inputs in place of the N training points (the thesis's
Chapter 6: "GP approximations combined with stochastic variational inference").

E independent GPs (RBF-ARD, as ``gp.GP``) share M inducing inputs Z (M, D), with u = f(Z). With
K_uu = K(Z, Z) (plus a jitter), K_uf = K(Z, X), residuals r = y - mu(X) and sigma^2 = sigma_n^2:

- the collapsed bound of Titsias (2009), SGPR, for full-batch fits (``log_marginal_likelihood``):
      F = log N(r | 0, Q_ff + sigma^2 I) - tr(K_ff - Q_ff) / (2 sigma^2),   Q_ff = K_fu K_uu^-1 K_uf;
  with L L^T = K_uu, A = L^-1 K_uf / sigma, B = I + A A^T = L_B L_B^T and c = L_B^-1 A r / sigma:
      log N(.) = -N/2 log 2 pi - N/2 log sigma^2 - sum log diag L_B - r^T r / (2 sigma^2) + c^T c / 2
      (Woodbury and the determinant lemma on sigma^2 (I + A^T A)),
      tr(K_ff - Q_ff) / (2 sigma^2) = N sigma_f^2 / (2 sigma^2) - ||A||_F^2 / 2.
  Cost O(N M^2), no variational parameters: the optimal q(u) is known in closed form.
- the uncollapsed bound of Hensman et al. (2013), SVGP, for minibatches (``elbo``): with the whitened
  u = L v and q(v) = N(m, R R^T), for a batch of b of the N points,
      ELBO = N/b sum_i E_q[log N(r_i | f_i, sigma^2)] - KL(q(v) || N(0, I)),
      E_q[log N(r_i | f_i, sigma^2)] = -1/2 log 2 pi sigma^2 - ((r_i - a_i^T m)^2 + v_i) / (2 sigma^2),
      a_i = L^-1 k_u(x_i), v_i = sigma_f^2 - ||a_i||^2 + ||R^T a_i||^2,
      KL = 1/2 (||R||_F^2 + ||m||^2 - M - log |R R^T|).
  At q = the collapsed optimum (m = L_B^-T c, R R^T = B^-1) it equals F for b = N.

Both posteriors are a :class:`SparsePosterior`: the mean is K(x_*, Z) alpha_u with
alpha_u = L^-T m, the variance sigma_f^2 - k_*^T C k_* with C = L^-T (I - R R^T) L^-1 (the
collapsed optimum: K_uu^-1 - (K_uu + K_uf K_fu / sigma^2)^-1). These are the exact GP's alpha and
Ky^-1 with Z in place of X, so ``predict_mean``, the planners and moment matching (PILCO's sparse
moment matching) read them unchanged.

Thesis: Chapter 6 (future work); Sections 3.3, 4.4.3, 4.6.2. Chapter: book/06_1_sparse_gps.ipynb.
Shapes: N training points, b a batch, M inducing inputs, D inputs, E outputs.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch
from torch import nn

from .gp import GP, _is_count
from .kernels import rbf
from .linalg import safe_cholesky
from .mll import FIX_HINT, LOG_2PI
from .posterior import Posterior

JITTER = 1e-6                  # added to K_uu's diagonal, relative to sigma_f^2


def kmeans(x: torch.Tensor, k: int, iterations: int = 25, seed: int = 0) -> torch.Tensor:
    """k cluster centres of the rows of x (N, D) by Lloyd's algorithm from k-means++ seeds (each
    next seed a row drawn with probability proportional to its squared distance to the seeds so
    far; seeded, so the same data give the same centres); an empty cluster keeps its centre."""
    if not (_is_count(k) and 1 <= k <= x.shape[0]):
        raise ValueError(f"need 1 <= k <= N = {x.shape[0]} inducing inputs, got {k!r}")
    g = torch.Generator().manual_seed(seed)
    x = x.detach()
    chosen = [int(torch.randint(x.shape[0], (1,), generator=g))]
    d2 = (x - x[chosen[0]]).square().sum(-1)
    for _ in range(k - 1):
        weights = d2 if float(d2.sum()) > 0 else torch.ones_like(d2)
        chosen.append(int(torch.multinomial(weights, 1, generator=g)))
        d2 = torch.minimum(d2, (x - x[chosen[-1]]).square().sum(-1))
    centres = x[chosen].clone()
    for _ in range(iterations):
        label = torch.cdist(x, centres).argmin(-1)                           # (N,)
        sums = centres.new_zeros(k, x.shape[1]).index_add_(0, label, x)
        counts = torch.bincount(label, minlength=k).to(x.dtype)
        full = counts > 0
        centres[full] = sums[full] / counts[full, None]
    return centres


@dataclass(frozen=True, eq=False)
class SparsePosterior(Posterior):
    """The posterior of a sparse GP: a :class:`Posterior` whose ``train_x`` are the M inducing
    inputs Z and whose ``alpha`` are the weights alpha_u (E, M), with ``L`` the Cholesky factor of
    K_uu (E, M, M) and ``C`` (E, M, M) the matrix of the variance, sigma_f^2 - k_*^T C k_*."""

    C: torch.Tensor

    def _explained(self, Ks: torch.Tensor, full_cov: bool) -> torch.Tensor:
        CK = self.C @ Ks                                                     # (E, M, M_*)
        return Ks.mT @ CK if full_cov else (Ks * CK).sum(-2)

    def variance_weights(self) -> torch.Tensor:
        return self.C


def whitened_posterior(Z, L, m, P, lengthscale, outputscale, noise, mean) -> SparsePosterior:
    """The :class:`SparsePosterior` of q(v) = N(m (E, M), P (E, M, M)) on the whitened u = L v:
    alpha_u = L^-T m and C = L^-T (I - P) L^-1."""
    Linv = torch.linalg.solve_triangular(L, torch.eye(L.shape[-1], dtype=L.dtype).expand_as(L),
                                         upper=False)                         # (E, M, M) L^-1
    alpha = (Linv.mT @ m.unsqueeze(-1)).squeeze(-1)                          # (E, M)
    C = Linv.mT @ (torch.eye(L.shape[-1], dtype=L.dtype) - P) @ Linv
    return SparsePosterior(Z, lengthscale, outputscale, noise, mean, L, alpha, 0.5 * (C + C.mT))


class SparseGP(GP):
    """E GPs with RBF-ARD kernels and M shared inducing inputs: SGPR (collapsed) and SVGP.

    Args:
        train_x, train_y, lengthscale, outputscale, noise, mean, noise_bound, dtype: as ``GP``.
        inducing: M (the inducing inputs start at k-means centres of ``train_x``, or a random
            subset with ``init="random"``) or an (M, D) tensor of starting inducing inputs.
        seed: of the k-means start or the subset. jitter: added to K_uu's diagonal, times sigma_f^2.

    ``fit`` (``GP.fit``) maximises the collapsed bound over the hyperparameters and Z;
    ``elbo`` is the minibatch bound with the variational parameters ``q_mean`` (E, M) and
    ``q_sqrt`` (E, M, M, lower triangle used); ``posterior()`` is the collapsed optimum on the
    data, ``variational_posterior()`` q's; ``set_optimal_variational()`` sets q to that optimum.
    """

    def __init__(self, train_x, train_y, inducing, lengthscale=None, outputscale=None, noise=None,
                 mean=None, noise_bound: float = 1e-4, dtype: torch.dtype = torch.float64,
                 init: str = "kmeans", seed: int = 0, jitter: float = JITTER):
        super().__init__(train_x, train_y, lengthscale=lengthscale, outputscale=outputscale,
                         noise=noise, mean=mean, noise_bound=noise_bound, dtype=dtype)
        if not (isinstance(jitter, (int, float)) and math.isfinite(jitter) and jitter >= 0):
            raise ValueError(f"jitter must be a finite number >= 0, got {jitter!r}")
        self.jitter = float(jitter)
        X = self.train_x
        if _is_count(inducing):
            if not 1 <= inducing <= X.shape[0]:
                raise ValueError(f"inducing: need 1 <= M <= N = {X.shape[0]} inducing inputs, "
                                 f"got {inducing}; pass fewer, or an (M, D) tensor of inputs")
            if init == "kmeans":
                Z = kmeans(X, inducing, seed=seed)
            elif init == "random":
                Z = X[torch.randperm(X.shape[0], generator=torch.Generator().manual_seed(seed))[:inducing]]
            else:
                raise ValueError(f"init must be 'kmeans' or 'random', got {init!r}")
        else:
            Z = torch.as_tensor(inducing, dtype=dtype)
            if Z.dim() != 2 or Z.shape[1] != X.shape[1] or Z.shape[0] < 1:
                raise ValueError(f"inducing must be a count M or an (M, {X.shape[1]}) tensor, got "
                                 f"shape {tuple(Z.shape)}")
            if not bool(torch.isfinite(Z).all()):
                raise ValueError("inducing contains NaN or inf")
        E, M = self.n_outputs, Z.shape[0]
        self.inducing_x = nn.Parameter(Z.clone().to(X))
        self.q_mean = nn.Parameter(X.new_zeros(E, M))
        self.q_sqrt = nn.Parameter(torch.eye(M, dtype=X.dtype).repeat(E, 1, 1))

    @classmethod
    def factory(cls, inducing: int, **kwargs):
        """A GP factory for ``GPDynamics(gp_factory=...)``: builds a SparseGP with M = ``inducing``."""
        return functools.partial(cls, inducing=inducing, **kwargs)

    @property
    def n_inducing(self) -> int:
        return self.inducing_x.shape[0]

    # ----- the pieces both bounds share ---------------------------------------------------------
    def _kuu_factor(self) -> torch.Tensor:
        """L with L L^T = K_uu + jitter sigma_f^2 I: (E, M, M)."""
        Z = self.inducing_x
        Kuu = rbf(Z, Z, self.lengthscale, self.outputscale)
        Kuu = Kuu + (self.jitter * self.outputscale)[:, None, None] * torch.eye(Z.shape[0], dtype=Z.dtype)
        return safe_cholesky(Kuu, names=[f"GP output {e}" for e in range(self.n_outputs)],
                             hint="Move inducing inputs apart or raise the jitter (SparseGP(..., jitter=1e-4)).",
                             what="inducing kernel matrix K_uu")

    def _collapsed(self):
        """L (E, M, M), A = L^-1 K_uf / sigma (E, M, N), L_B (E, M, M), c (E, M), r (E, N)."""
        L = self._kuu_factor()
        sigma = self.noise.sqrt()[:, None, None]
        A = torch.linalg.solve_triangular(
            L, rbf(self.inducing_x, self.train_x, self.lengthscale, self.outputscale), upper=False) / sigma
        B = A @ A.mT
        B = B + torch.eye(B.shape[-1], dtype=B.dtype)
        LB = safe_cholesky(B, hint=FIX_HINT, what="I + A A^T of the collapsed bound")
        r = self._residuals()                                                # (E, N)
        c = torch.linalg.solve_triangular(LB, (A @ r.unsqueeze(-1)), upper=False).squeeze(-1) / sigma[..., 0]
        return L, A, LB, c, r

    # ----- the collapsed bound (SGPR) -------------------------------------------------------------
    def bound_terms(self) -> dict[str, torch.Tensor]:
        """The four terms of the collapsed bound, each (E,), summed over the N points: data_fit
        (-r^T r / (2 sigma^2) + c^T c / 2), complexity (-N/2 log sigma^2 - sum log diag L_B),
        constant (-N/2 log 2 pi) and trace (-tr(K_ff - Q_ff) / (2 sigma^2))."""
        L, A, LB, c, r = self._collapsed()
        N, s2 = r.shape[-1], self.noise
        return {"data_fit": -0.5 * r.square().sum(-1) / s2 + 0.5 * c.square().sum(-1),
                "complexity": -0.5 * N * torch.log(s2) - torch.log(LB.diagonal(dim1=-2, dim2=-1)).sum(-1),
                "constant": torch.full_like(s2, -0.5 * N * LOG_2PI),
                "trace": -0.5 * N * self.outputscale / s2 + 0.5 * A.square().sum((-2, -1))}

    def log_marginal_likelihood(self) -> torch.Tensor:
        """The collapsed bound F <= log p(y) of each output (E,), summed over the N points: what
        ``fit`` maximises in place of Eq. (3.3.13)."""
        return sum(self.bound_terms().values())

    def mll_terms(self) -> dict[str, torch.Tensor]:
        return self.bound_terms()

    def _optimal_q(self):
        """The collapsed bound's optimal q(v) given the data: L, its mean m = L_B^-T c (E, M) and
        covariance R R^T = B^-1 (E, M, M)."""
        L, _, LB, c, _ = self._collapsed()
        m = torch.linalg.solve_triangular(LB.mT, c.unsqueeze(-1), upper=True).squeeze(-1)
        return L, m, torch.cholesky_inverse(LB)

    def _new_posterior(self) -> SparsePosterior:
        """The posterior of the collapsed bound's optimal q(u) given the data."""
        L, m, P = self._optimal_q()
        return whitened_posterior(self._inducing_now(), L, m, P, self.lengthscale,
                                  self.outputscale, self.noise, self.mean)

    def _inducing_now(self) -> torch.Tensor:
        """Z as the posterior keeps it: the parameter itself with gradients, a detached view
        without (a frozen posterior, like the exact GP's training inputs)."""
        return self.inducing_x if torch.is_grad_enabled() else self.inducing_x.detach()

    # ----- the uncollapsed bound (SVGP) -----------------------------------------------------------
    def _q_factor(self) -> torch.Tensor:
        return torch.tril(self.q_sqrt)                                       # (E, M, M) R

    @torch.no_grad()
    def place_inducing(self, seed: int = 0) -> None:
        """Move the inducing inputs to k-means centres of the current training inputs (e.g. after
        an encoder has moved the latent states they summarise)."""
        self.inducing_x.copy_(kmeans(self.train_x, self.n_inducing, seed=seed))

    @torch.no_grad()
    def set_optimal_variational(self) -> None:
        """Set q(v) to the optimum of the collapsed bound on the current data (then ``elbo`` on
        all N points equals ``log_marginal_likelihood``)."""
        _, m, P = self._optimal_q()
        self.q_mean.copy_(m)
        self.q_sqrt.copy_(torch.linalg.cholesky(P))

    def elbo(self, x: torch.Tensor, y: torch.Tensor, n_total: int) -> torch.Tensor:
        """The SVGP bound of a batch x (b, D), y (b, E) drawn from N = ``n_total`` points, with
        this GP's mean function and hyperparameters, differentiable in everything: (E,)."""
        if not (_is_count(n_total) and n_total >= x.shape[0]):
            raise ValueError(f"n_total must be an integer >= the batch size {x.shape[0]}, got {n_total!r}")
        x, y = x.to(self.train_x.dtype), y.to(self.train_x.dtype)
        L, R, m = self._kuu_factor(), self._q_factor(), self.q_mean
        a = torch.linalg.solve_triangular(L, rbf(self.inducing_x, x, self.lengthscale, self.outputscale),
                                          upper=False)                        # (E, M, b) L^-1 K_uf
        r = (y - self.prior_mean(x)).mT                                      # (E, b)
        mean = (a * m.unsqueeze(-1)).sum(-2)                                 # (E, b) a_i^T m
        var = self.outputscale[:, None] - a.square().sum(-2) + (R.mT @ a).square().sum(-2)
        s2 = self.noise[:, None]
        expected = -0.5 * (LOG_2PI + torch.log(s2)) - ((r - mean).square() + var) / (2 * s2)
        M = m.shape[-1]
        kl = 0.5 * (R.square().sum((-2, -1)) + m.square().sum(-1) - M
                    - 2 * torch.log(R.diagonal(dim1=-2, dim2=-1).abs()).sum(-1))
        return n_total / x.shape[0] * expected.sum(-1) - kl

    def variational_mean(self, x: torch.Tensor) -> torch.Tensor:
        """The mean of q(u)'s predictive at x (b, D), mu(x) + K(x, Z) L^-T m: (b, E), differentiable,
        without the O(M^3) variance matrix of :meth:`variational_posterior`."""
        x = x.to(self.train_x.dtype)
        L = self._kuu_factor()
        alpha = torch.linalg.solve_triangular(L.mT, self.q_mean.unsqueeze(-1), upper=True)   # (E, M, 1)
        Ks = rbf(self.inducing_x, x, self.lengthscale, self.outputscale)               # (E, M, b)
        return self.prior_mean(x) + (Ks * alpha).sum(-2).mT

    def variational_posterior(self) -> SparsePosterior:
        """The posterior of the current q(v) (differentiable)."""
        R = self._q_factor()
        return whitened_posterior(self._inducing_now(), self._kuu_factor(), self.q_mean, R @ R.mT,
                                  self.lengthscale, self.outputscale, self.noise, self.mean)
