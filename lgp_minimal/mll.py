"""The exact marginal log-likelihood of E independent GPs, Eq. (3.3.13), with an analytic gradient.

``ExactMLL`` is one custom autograd function: the forward pass factors K + sigma_n^2 I once, the
backward pass forms the gradient of every hyperparameter, the inputs and the targets from
Ky^-1 and alpha = Ky^-1 (y - mu) in closed form, instead of differentiating through the Cholesky
factorisation (benchmarks/mll_step.py times it against GPyTorch's Cholesky mode).

Thesis: Sections 3.3.5 (Eq. 3.3.13) and 5.4. Shapes: N points, D inputs, E outputs.
"""
from __future__ import annotations

import math

import torch
from torch.autograd.function import once_differentiable

from .kernels import rbf
from .linalg import safe_cholesky

LOG_2PI = math.log(2.0 * math.pi)
FIX_HINT = ("Raise the noise lower bound (GP(..., noise_bound=1e-3)) or fit with the "
            "signal-to-noise penalty (fit(..., snr_penalty=True), Eq. 5.4.1).")


def mll_forward(x, r, lengthscale, outputscale, noise):
    """Shared forward of Eq. (3.3.13). Returns the terms, Ky = K + sigma_n^2 I, L and alpha."""
    N = r.shape[-1]
    Ky = rbf(x, x, lengthscale, outputscale)                              # (E, N, N)
    Ky.diagonal(dim1=-2, dim2=-1).add_(noise.unsqueeze(-1))
    L = safe_cholesky(Ky, names=[f"GP output {e}" for e in range(r.shape[0])], hint=FIX_HINT,
                      what="kernel matrix K + sigma_n^2 I")
    alpha = torch.cholesky_solve(r.unsqueeze(-1), L).squeeze(-1)          # (E, N) = Ky^-1 (y - mu)
    data_fit = -0.5 * (r * alpha).sum(-1)                                 # -1/2 (y-mu)^T Ky^-1 (y-mu)
    complexity = -torch.log(L.diagonal(dim1=-2, dim2=-1)).sum(-1)         # -1/2 log |Ky|
    constant = torch.full_like(data_fit, -0.5 * N * LOG_2PI)              # -n/2 log 2 pi
    return data_fit, complexity, constant, Ky, L, alpha


class ExactMLL(torch.autograd.Function):
    """Eq. (3.3.13) for E GPs with the analytic gradient.

    With P = (alpha alpha^T - Ky^-1) o K (elementwise), dMLL/dK = 1/2 (alpha alpha^T - Ky^-1), so
    with M = P / 2, m = M 1 and X1 = [X, 1]:
    dMLL/dsigma_n^2 = 1/2 (alpha^T alpha - tr Ky^-1);  dMLL/dsigma_f^2 = 1^T m / sigma_f^2;
    dMLL/dl_d = sum_ij M_ij (x_id - x_jd)^2 / l_d^3 = (2 sum_i m_i x_id^2 - 2 x_d^T M x_d) / l_d^3
    (M is symmetric); dMLL/dx_id = -2 (x_id m_i - (M X)_id) / l_d^2; dMLL/d(y - mu) = -alpha.
    Everything comes from M X1 = 1/2 [alpha o (K (alpha o X1)) - (Ky^-1 o K) X1]: the rank-one part
    needs no N x N pass, and K = Ky - sigma_n^2 I is corrected on the diagonal. Only first
    derivatives (no double backward).
    """

    @staticmethod
    def forward(ctx, x, r, lengthscale, outputscale, noise, keep=None):
        # x (N, D), r (E, N), lengthscale (E, D), outputscale (E,), noise (E,)
        data_fit, complexity, constant, Ky, L, alpha = mll_forward(x, r, lengthscale,
                                                                    outputscale, noise)
        ctx.save_for_backward(x, lengthscale, outputscale, noise, Ky, L, alpha)
        if keep is not None:                      # hand the factorisation to the caller's cache
            keep.extend([L, alpha])
        # Eq. (3.3.13)
        return data_fit + complexity + constant                           # (E,)

    @staticmethod
    @once_differentiable
    def backward(ctx, g):                                                 # g (E,)
        x, lengthscale, outputscale, noise, Ky, L, alpha = ctx.saved_tensors
        N, D = x.shape
        X1 = torch.cat([x, x.new_ones(N, 1)], -1)                         # (N, D + 1)
        W = torch.cholesky_inverse(L)                                     # (E, N, N) Ky^-1
        W_diag = W.diagonal(dim1=-2, dim2=-1).clone()                     # (E, N)
        grad_noise = 0.5 * g * (alpha.square().sum(-1) - W_diag.sum(-1))  # (E,)
        aX = alpha.unsqueeze(-1) * X1                                     # (E, N, D + 1)
        rank_one = alpha.unsqueeze(-1) * (Ky @ aX - noise[:, None, None] * aX)  # (aa^T o K) X1
        inverse_part = W.mul_(Ky) @ X1 - (noise[:, None] * W_diag).unsqueeze(-1) * X1  # (Ky^-1 o K) X1
        MX1 = 0.5 * g[:, None, None] * (rank_one - inverse_part)          # (E, N, D + 1)
        MX, m = MX1[..., :D], MX1[..., D]                                 # (E, N, D), (E, N)
        grad_outputscale = m.sum(-1) / outputscale                        # (E,)
        S = 2.0 * (m @ x.square()) - 2.0 * (x * MX).sum(-2)               # (E, D)
        grad_lengthscale = S / lengthscale.pow(3)
        grad_x = None
        if ctx.needs_input_grad[0]:
            grad_x = (-2.0 * (m.unsqueeze(-1) * x - MX) / lengthscale.square().unsqueeze(-2)).sum(0)
        grad_r = -g[:, None] * alpha                                      # (E, N)
        return grad_x, grad_r, grad_lengthscale, grad_outputscale, grad_noise, None
