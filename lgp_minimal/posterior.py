"""The fitted state of a GP, Eq. (3.3.11): what every prediction reads.

``GP.posterior()`` returns a frozen :class:`Posterior` (training inputs, hyperparameters, mean
function, Cholesky factor and alpha = Ky^-1 (y - mu)); :func:`posterior` makes one for any
evidence, differentiably (the latent objectives take a batch as the evidence, Section 4.4).
``Posterior.predict`` is Eq. (3.3.11); ``Posterior.predict_mean`` is its mean alone, fast for the
planners' thousands of inputs; ``pair_weights`` are the weights of moment matching's second
moments (Section 4.6.2).

Thesis: Sections 3.3 (Eq. 3.3.11), 4.2, 4.6. Shapes: N training points, M test points, D, E.
"""
from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import torch

from .kernels import log_rbf_features, rbf
from .linalg import all_finite
from .mll import mll_forward

# Test points per block of K_* in ``Posterior.predict_mean``: up to this many there is one block
# (every ``cpu`` chapter plans with J = 1000 candidates); more go block by block through one reused
# buffer, which keeps K_* in cache instead of allocating E M N numbers per call
# (benchmarks/cem_action.py --candidates 10000 times both).
MEAN_BLOCK = 1024
LOG2_E = 1.0 / math.log(2.0)          # exp(a) = 2^(a log2(e))
# float32 means in one compiled pass (``gauss_transform``), where numba is installed, from this
# many kernel values (M N) per call: below it a call takes well under a millisecond either way,
# and the loop's first call in a process (numba's import and the load of its compiled code, about
# a second) would not pay for itself in a short program
ONE_PASS = importlib.util.find_spec("numba") is not None
ONE_PASS_MIN = 65536
# the name of the loop's float32 arithmetic, which records carry (``provenance.float32_mean``): a
# new name whenever a change of ``gauss_transform`` changes its rounding ("one pass" was the first
# loop, which kept each row's exponents in a buffer)
ONE_PASS_ARITHMETIC = "one pass, exponents in registers"



def mean_at(mean, x: torch.Tensor, n_outputs: int) -> torch.Tensor:
    """mu(x) of a mean function (None: zero): (M, D) -> (M, E), its shape checked."""
    if mean is None:
        return x.new_zeros(x.shape[0], n_outputs)
    mu = mean(x)
    if mu.shape != (x.shape[0], n_outputs):
        raise ValueError(f"mean function returned shape {tuple(mu.shape)}, expected "
                         f"{(x.shape[0], n_outputs)}")
    return mu


def checked_inputs(test_x, train_x: torch.Tensor, dtype: torch.dtype | None = None,
                   name: str = "test_x") -> torch.Tensor:
    """``test_x`` as an (M, D) tensor of ``dtype`` (default the training inputs') on the training
    inputs' device, D their input size; else a ValueError that says what is wrong (a (D,) point,
    another D, a complex or boolean tensor, NaN or inf). Numpy arrays and lists are taken."""
    x = torch.as_tensor(test_x)
    D = train_x.shape[-1]
    if x.dim() != 2 or x.shape[-1] != D:
        hint = " (one input: x[None])" if x.dim() == 1 and x.shape[0] == D else ""
        raise ValueError(f"{name} must be (M, {D}), the GP's D={D} input dimensions; got "
                         f"shape {tuple(x.shape)}{hint}")
    if not (x.is_floating_point() or x.dtype in (torch.int32, torch.int64)):
        raise ValueError(f"{name} must be a real tensor, got dtype {x.dtype}")
    x = x.to(dtype=dtype or train_x.dtype, device=train_x.device)
    if not all_finite(x):
        raise ValueError(f"{name} contains NaN or inf (in planning: a diverged rollout or a NaN action)")
    return x


@dataclass(frozen=True, eq=False)
class Posterior:
    """The fitted state of E GPs, Eq. (3.3.11): what every prediction reads, frozen.

    ``GP.posterior()`` returns one; it stays valid for the data and hyperparameters it was made
    from (the GP makes a new one when either changes). Its tensors are the GP's, not copies: do
    not edit them in place. Moment matching, the planners and the
    exercise checks read it instead of the GP's internals.

    | Symbol        | Shape      | Description                                            |
    |---------------|------------|--------------------------------------------------------|
    | ``train_x``   | (N, D)     | the training inputs X                                  |
    | ``lengthscale`` | (E, D)   | l, the RBF-ARD lengthscales                            |
    | ``outputscale`` | (E,)     | sigma_f^2                                              |
    | ``noise``     | (E,)       | sigma_n^2                                              |
    | ``mean``      | callable   | the prior mean function mu, or None (zero)             |
    | ``L``         | (E, N, N)  | lower Cholesky factor of Ky = K(X, X) + sigma_n^2 I    |
    | ``alpha``     | (E, N)     | Ky^-1 (y - mu(X))                                      |
    """

    train_x: torch.Tensor
    lengthscale: torch.Tensor
    outputscale: torch.Tensor
    noise: torch.Tensor
    mean: Callable[[torch.Tensor], torch.Tensor] | None
    L: torch.Tensor
    alpha: torch.Tensor

    @property
    def n_outputs(self) -> int:
        return self.alpha.shape[0]

    def prior_mean(self, x: torch.Tensor) -> torch.Tensor:
        """mu(x): (M, D) -> (M, E)."""
        return mean_at(self.mean, x, self.n_outputs)

    def predict(self, x_star: torch.Tensor, full_cov: bool = False, noise: bool = False, *,
                name: str = "x_star"):
        """Eq. (3.3.11) at x_star (M, D): mean (M, E) and variance (M, E), or with ``full_cov``
        mean (M, E) and covariance (E, M, M); ``noise=True`` adds sigma_n^2. The diagonal case
        never forms an M x M matrix. The input is checked (:func:`checked_inputs`; ``name`` is
        what its errors call it)."""
        x_star = checked_inputs(x_star, self.train_x, name=name)
        Ks = rbf(self.train_x, x_star, self.lengthscale, self.outputscale)   # (E, N, M) K_*
        # mean = mu_* + K_*^T Ky^-1 (y - mu)
        mean = self.prior_mean(x_star) + (Ks.mT @ self.alpha.unsqueeze(-1)).squeeze(-1).mT  # (M, E)
        if full_cov:
            # cov = K_** - K_*^T Ky^-1 K_*
            cov = rbf(x_star, x_star, self.lengthscale, self.outputscale) - self._explained(Ks, True)
            if noise:
                cov = cov + torch.diag_embed(self.noise[:, None].expand(-1, x_star.shape[0]))
            return mean, cov
        # diagonal only: var = sigma_f^2 - diag(K_*^T Ky^-1 K_*)
        var = (self.outputscale[:, None] - self._explained(Ks, False)).clamp_min(0.0)  # (E, M)
        if noise:
            var = var + self.noise[:, None]
        return mean, var.mT                                               # (M, E), (M, E)

    def _explained(self, Ks: torch.Tensor, full_cov: bool) -> torch.Tensor:
        """The variance the evidence explains, K_*^T Ky^-1 K_* (E, M, M), or its diagonal (E, M)
        without ``full_cov``: V^T V with V = L^-1 K_*, so no M x M matrix in the diagonal case."""
        V = torch.linalg.solve_triangular(self.L, Ks, upper=False)        # (E, N, M) L^-1 K_*
        return V.mT @ V if full_cov else V.square().sum(-2)

    def variance_weights(self) -> torch.Tensor:
        """The matrix C of var f(x_*) = sigma_f^2 - k_*^T C k_*: here Ky^-1, (E, N, N)."""
        return torch.cholesky_inverse(self.L)

    def predict_mean(self, x_star: torch.Tensor, dtype: torch.dtype | None = None,
                     block: int = MEAN_BLOCK, *, fused: bool | None = None,
                     name: str = "x_star") -> torch.Tensor:
        """The mean of Eq. (3.3.11) only, fast for the planners' thousands of inputs, no
        gradients: x_star (M, D) -> (M, E), computed in ``dtype`` (default the GP's).

        log k(x_*, x_n) is a dot product of features (``kernels.log_rbf_features``), so per
        output GP the M x N block of K_* is one matmul and one exponential, and K_*^T alpha one
        matrix-vector product, into one reused buffer of ``block`` rows (K_* stays in cache and
        no E M N numbers are allocated per call). Up to ``block`` inputs there is one block.

        The exponential is taken as 2^(log2(e) log k): the training features carry the factor
        log2(e) (computed once), and ``torch.exp2`` runs torch's own vectorised kernel on every
        x86 CPU, where ``torch.exp`` of an MKL build calls MKL's, which is more than twice as slow
        on AMD processors (``benchmarks/cem_action.py`` times both). The product rounds the
        exponent once more: a relative difference of a few float32 ulps times |log k|.

        ``fused``: in float32 on the CPU the three operations run as one loop that never writes
        the block to memory (``gauss_transform``; about twice as fast, the planners' path).
        None (default) takes it wherever it can run and M N reaches ``ONE_PASS_MIN``, False
        always the torch operations above, True insists on the loop (a ValueError where it cannot
        run). ``block`` is for the torch operations only."""
        if not (isinstance(block, int) and block >= 1):
            raise ValueError(f"block must be a positive integer (rows of K_* per block), got {block!r}")
        dtype = dtype or self.train_x.dtype
        one_pass = dtype == torch.float32 and self.train_x.device.type == "cpu" and ONE_PASS
        if fused and not one_pass:
            raise ValueError(f"fused=True needs float32 on the CPU with numba installed, here dtype "
                             f"{dtype} on {self.train_x.device}: pass fused=None or False")
        x = checked_inputs(x_star, self.train_x, dtype, name=name)       # one pass over (M, D)
        train_features, alpha, lengthscale = self._mean_terms(dtype)    # (E, D + 2, N), (E, N), (E, D)
        with torch.no_grad():
            if one_pass and (fused or (fused is None and len(x) * len(self.train_x) >= ONE_PASS_MIN)):
                from .gauss_transform import gauss_transform    # imports numba: only when used
                mean = gauss_transform(x, lengthscale, train_features, alpha)
            else:
                query = log_rbf_features(x, lengthscale)                       # (E, M, D + 2)
                E, M, N = query.shape[0], query.shape[1], train_features.shape[-1]
                mean = query.new_empty(E, M)
                buffer = query.new_empty(min(M, block), N)                     # K_* of one GP, one block
                for i in range(0, M, block):
                    K = buffer[:min(block, M - i)]
                    for e in range(E):  # one GP at a time: one matmul, exp and matrix-vector product
                        torch.mm(query[e, i:i + block], train_features[e], out=K).exp2_()
                        torch.mv(K, alpha[e], out=mean[e, i:i + block])
            return (self.prior_mean(x) + mean.mT).to(self.train_x.dtype)

    def _mean_terms(self, dtype: torch.dtype):
        """What ``predict_mean`` reads of the training side in ``dtype``, computed once per dtype:
        the training features times log2(e) (so that their products with the query's are log2 k),
        alpha and the lengthscales."""
        cache = self.__dict__.setdefault("_mean_terms_by_dtype", {})
        if dtype not in cache:
            with torch.no_grad():
                features = LOG2_E * log_rbf_features(self.train_x, self.lengthscale, self.outputscale)
                cache[dtype] = (features.to(dtype).mT.contiguous(),            # (E, D + 2, N)
                                self.alpha.to(dtype).contiguous(),             # (E, N)
                                self.lengthscale.detach().to(dtype))           # (E, D)
        return cache[dtype]

    @cached_property
    def pair_weights(self) -> torch.Tensor:
        """W_ab = alpha_a alpha_b^T - [a = b] C_a (C = Ky^-1, ``variance_weights``), flattened:
        (E, E, N * N), the weights of the second moments in moment matching (``moment_matching``)."""
        with torch.no_grad():
            Kinv = self.variance_weights()                                     # (E, N, N)
            beta = self.alpha
            W = beta[:, None, :, None] * beta[None, :, None, :]               # (E, E, N, N)
            idx = torch.arange(beta.shape[0])
            W[idx, idx] -= Kinv                                               # a = b: - Ky^-1 (C)
            return W.flatten(-2)


def posterior(train_x: torch.Tensor, train_y: torch.Tensor, lengthscale: torch.Tensor,
              outputscale: torch.Tensor, noise: torch.Tensor,
              mean: Callable[[torch.Tensor], torch.Tensor] | None = None) -> Posterior:
    """The posterior of E GPs with these hyperparameters given evidence train_x (N, D), train_y
    (N, E), differentiable in all of them (``GP.posterior`` for a GP's own data; the latent
    objectives take a batch as the evidence, Section 4.4). No input checks."""
    residuals = (train_y - mean_at(mean, train_x, train_y.shape[-1])).mT        # (E, N) y - mu
    L, alpha = mll_forward(train_x, residuals, lengthscale, outputscale, noise)[4:]
    return Posterior(train_x, lengthscale, outputscale, noise, mean, L, alpha)
