"""Exact moment matching for GPs with RBF-ARD kernels and Gaussian inputs (Section 4.6.2).

For x ~ N(m, Sigma) and E independent GPs f_a, the predictive distribution of f(x) is not Gaussian;
moment matching returns its exact mean, covariance and the input-output covariance
(Quinonero-Candela et al. 2003; Deisenroth and Rasmussen 2011). With Lambda_a = diag(l_a^2),
beta_a = Ky_a^-1 (y_a - mu(X)) and nu_i = x_i - m:

    mean      mu_a = sum_i beta_ai q_ai,
              q_ai = sf2_a |Sigma Lambda_a^-1 + I|^(-1/2) exp(-1/2 nu_i^T (Sigma + Lambda_a)^-1 nu_i)
    in-out    cov[x, f_a] = Sigma (Sigma + Lambda_a)^-1 sum_i beta_ai q_ai nu_i
    2nd mom.  E[f_a f_b] = beta_a^T Q_ab beta_b,  Q_ab,ij = k_a(x_i, m) k_b(x_j, m) |R_ab|^(-1/2)
              exp(1/2 z_ij^T R_ab^-1 Sigma z_ij),  R_ab = Sigma (Lambda_a^-1 + Lambda_b^-1) + I,
              z_ij = Lambda_a^-1 nu_i + Lambda_b^-1 nu_j
    cov       S_ab = E[f_a f_b] - mu_a mu_b  (+ sf2_a - tr(Ky_a^-1 Q_aa) when a = b).

What makes it fast: T = R_ab^-1 Sigma is symmetric, so the exponent splits into a part of i, a
part of j and the bilinear a_i^T T b_j with a_i = Lambda_a^-1 nu_i, b_j = Lambda_b^-1 nu_j. Every
Q_ab is therefore one matmul of two (N, D + 2) feature matrices and one exp, and the weighted sum
sum_ij Q_ij W_ij (W = beta_a beta_b^T - [a = b] Ky_a^-1) one matrix-vector product over the
flattened Q. Nothing else is O(N^2). Inputs are processed in chunks to bound memory.

A mean function: zero, or the identity mean of Section 4.2 (f(x) = x_{:E} + g(x), g a zero-mean
GP on the differences); then mean, covariance and cross-covariance gain the terms of x_{:E}.

Thesis: Sections 4.6.2, 4.6.3, Chapter 6. Shapes: B inputs, N training points, D, E.
"""
from __future__ import annotations

import torch

from .gp import GP, IdentityMean
from .linalg import check_covariance
from .posterior import Posterior


BLOCK_ELEMENTS = 2**23          # N x N entries per chunk of inputs: 64 MB of float64


def moment_matching(gp: GP | Posterior, mean: torch.Tensor, cov: torch.Tensor, noise: bool = False,
                    chunk: int | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Exact predictive moments of f(x) for x ~ N(mean (B, D), cov (B, D, D)).

    Returns:

    | Symbol      | Shape      | Description                                                    |
    |-------------|------------|----------------------------------------------------------------|
    | mu          | (B, E)     | E[f(x)]                                                        |
    | S           | (B, E, E)  | cov[f(x)] of the latent f (plus sigma_n^2 on the diagonal with ``noise=True``) |
    | C           | (B, D, E)  | the input-output covariance cov[x, f(x)]                       |

    ``gp``: a GP (its ``posterior()`` is read) or a ``Posterior`` itself; only the posterior is
    read, so a sparse GP's (``sparse_gp``: the inducing inputs in place of X, its weights and
    variance matrix in place of alpha and Ky^-1, PILCO's sparse moment matching) works unchanged.
    ``cov`` must be symmetric positive semi-definite (else a ValueError). Differentiable in ``mean`` and ``cov`` (the GP's hyperparameters are held fixed).
    ``chunk`` inputs share one batched matmul of chunk x N x N entries (default: as many as fit
    in 2^23 entries, i.e. 8 at N = 1000 and 200 at N = 200).
    """
    if isinstance(gp, Posterior):
        post = gp
    else:
        with torch.no_grad():
            post = gp.posterior()
    if post.mean is not None and not isinstance(post.mean, IdentityMean):
        raise NotImplementedError("moment_matching supports a zero mean or IdentityMean only")
    X = post.train_x                                                          # (N, D)
    N, D = X.shape
    mean = torch.as_tensor(mean, dtype=X.dtype)
    cov = torch.as_tensor(cov, dtype=X.dtype)
    if mean.dim() != 2 or mean.shape[1] != D or cov.shape != (mean.shape[0], D, D):
        raise ValueError(f"mean must be (B, {D}) and cov (B, {D}, {D}); got {tuple(mean.shape)} "
                         f"and {tuple(cov.shape)}")
    if not bool(torch.isfinite(mean).all()):
        raise ValueError("mean contains NaN or inf")
    check_covariance(cov, "cov (the input covariance)")
    chunk = chunk or max(1, BLOCK_ELEMENTS // (N * N))
    beta, W = post.alpha, post.pair_weights                                   # (E, N), (E, E, N * N)
    ls2 = post.lengthscale.square()                                           # (E, D) Lambda
    sf2, sn2 = post.outputscale, post.noise                                   # (E,), (E,)
    E = ls2.shape[0]
    # Without gradients the N x N blocks go to one reused buffer: allocating fresh pages for every
    # block costs more than the matmul and the exp together.
    differentiable = torch.is_grad_enabled() and any(t.requires_grad for t in (mean, cov, X, beta))
    buffer = None if differentiable else X.new_empty(min(chunk, mean.shape[0]), N, N)
    outs = [_moments_chunk(X, beta, W, ls2, sf2, mean[s:s + chunk], cov[s:s + chunk], buffer)
            for s in range(0, mean.shape[0], chunk)]
    M, S, C = (torch.cat(parts) for parts in zip(*outs))
    if isinstance(post.mean, IdentityMean):
        # f = x_{:E} + g: E[f] = m_{:E} + E[g]; cov[x, f] = Sigma_{:, :E} + cov[x, g];
        # cov[f] = Sigma_{:E, :E} + cov[g] + cov[x_{:E}, g] + cov[x_{:E}, g]^T
        M = M + mean[:, :E]
        S = S + cov[:, :E, :E] + C[:, :E] + C[:, :E].mT
        C = C + cov[:, :, :E]
    if noise:
        S = S + torch.diag_embed(sn2.expand(S.shape[0], E))
    return M, 0.5 * (S + S.mT), C


def _moments_chunk(X, beta, W, ls2, sf2, m, Sigma, buffer=None):
    """Moments of the zero-mean GP for a chunk of inputs: m (b, D), Sigma (b, D, D).

    ``buffer`` (>= b, N, N), if given, receives the Q blocks (no autograd through it)."""
    b, D = m.shape
    E, N = beta.shape
    # nu_i = x_i - m
    nu = X[None] - m[:, None]                                                 # (b, N, D)
    eye = torch.eye(D, dtype=X.dtype)
    # ----- mean and input-output covariance
    # Sigma + Lambda_a and its Cholesky factor
    SL = Sigma[:, None] + torch.diag_embed(ls2)[None]                          # (b, E, D, D)
    Lc = torch.linalg.cholesky(SL)
    # (Sigma + Lambda_a)^-1 nu_i for every i, and the quadratic form nu_i^T (Sigma + Lambda_a)^-1 nu_i
    sol = torch.cholesky_solve(nu[:, None].mT.expand(b, E, D, N), Lc)          # (b, E, D, N)
    quad = (nu[:, None].mT * sol).sum(-2)                                      # (b, E, N)
    # log |Sigma Lambda_a^-1 + I| = log |Sigma + Lambda_a| - log |Lambda_a|
    logdet = 2 * torch.log(torch.diagonal(Lc, dim1=-2, dim2=-1)).sum(-1) - torch.log(ls2).sum(-1)
    # q_ai = sf2_a |Sigma Lambda_a^-1 + I|^(-1/2) exp(-1/2 nu_i^T (Sigma + Lambda_a)^-1 nu_i)
    q = sf2[:, None] * torch.exp(-0.5 * quad - 0.5 * logdet[..., None])         # (b, E, N)
    bq = beta * q                                                              # (b, E, N)
    # mu_a = sum_i beta_ai q_ai
    M = bq.sum(-1)                                                             # (b, E)
    # cov[x, f_a] = Sigma (Sigma + Lambda_a)^-1 sum_i beta_ai q_ai nu_i
    C = Sigma @ (sol @ bq.unsqueeze(-1)).squeeze(-1).mT                        # (b, D, E)
    # ----- second moments, pair by pair (a <= b)
    iLam = 1.0 / ls2                                                           # (E, D) Lambda^-1
    # log k_a(x_i, m) = log sf2_a - 1/2 nu_i^T Lambda_a^-1 nu_i
    log_k = torch.log(sf2)[:, None] - 0.5 * (nu[:, None] ** 2 * iLam[None, :, None]).sum(-1)  # (b, E, N)
    S = M.new_zeros(b, E, E)
    for a in range(E):
        for c in range(a, E):
            # R_ac = Sigma (Lambda_a^-1 + Lambda_c^-1) + I and T = R_ac^-1 Sigma (symmetric)
            R = Sigma * (iLam[a] + iLam[c])[None, None, :] + eye               # (b, D, D)
            T = torch.linalg.solve(R, Sigma)
            T = 0.5 * (T + T.mT)
            # z_ij = a_i + b_j with a_i = Lambda_a^-1 nu_i, b_j = Lambda_c^-1 nu_j, so
            # 1/2 z_ij^T T z_ij = 1/2 a_i^T T a_i + 1/2 b_j^T T b_j + a_i^T T b_j
            za, zc = nu * iLam[a], nu * iLam[c]                                # (b, N, D)
            zaT = za @ T                                                       # (b, N, D)
            # log Q_ac,ij = u_i + w_j + a_i^T T b_j, the part of i with -1/2 log |R_ac|
            u = log_k[:, a] + 0.5 * (zaT * za).sum(-1) - 0.5 * torch.logdet(R)[:, None]  # (b, N)
            w = log_k[:, c] + 0.5 * ((zc @ T) * zc).sum(-1)                    # (b, N)
            # [a_i^T T, u_i, 1] . [b_j, 1, w_j] = log Q_ac,ij: one matmul for all i, j
            left = torch.cat([zaT, u[..., None], torch.ones_like(u[..., None])], -1)
            right = torch.cat([zc, torch.ones_like(w[..., None]), w[..., None]], -1)
            if buffer is None:
                Q = torch.bmm(left, right.mT).exp_()                           # (b, N, N) Q_ac
            else:
                Q = torch.bmm(left, right.mT, out=buffer[:b]).exp_()
            # S_ac = sum_ij Q_ij W_ij - mu_a mu_c (+ sf2_a when a = c; W holds the - Ky^-1 term)
            weighted = Q.reshape(b, N * N) @ W[a, c]                           # (b,)
            value = weighted - M[:, a] * M[:, c] + (sf2[a] if a == c else 0.0)
            S[:, a, c] = value
            S[:, c, a] = value
    return M, S, C
