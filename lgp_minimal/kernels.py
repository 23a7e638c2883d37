"""The RBF kernel with automatic relevance determination (ARD).

Thesis: Section 3.3.4, Eq. (3.3.12); Eq. (3.3.4) is the special case lengthscale = outputscale = 1.
Backend: torch, any float dtype (the GP uses float64).
"""
from __future__ import annotations

import torch


def log_rbf_features(x: torch.Tensor, lengthscale: torch.Tensor,
                     outputscale: torch.Tensor | None = None) -> torch.Tensor:
    """Features whose products are the log RBF kernel: log k(x_i, x'_j) = a_i . b_j.

    With z = x / l: log k_ij = log sigma_f^2 - |z_i|^2 / 2 - |z'_j|^2 / 2 + z_i . z'_j, so
    a_i = [z_i, log sigma_f^2 - |z_i|^2 / 2, 1] (``outputscale`` given, the left side) and
    b_j = [z'_j, 1, -|z'_j|^2 / 2] (``outputscale`` None, the right side).
    x: (..., N, D), lengthscale (..., D), outputscale (...) -> (..., N, D + 2). No checks.
    """
    z = x / lengthscale.unsqueeze(-2)                                     # (..., N, D)
    h = -0.5 * z.square().sum(-1, keepdim=True)                           # (..., N, 1)
    one = torch.ones_like(h)
    if outputscale is None:
        return torch.cat([z, one, h], -1)
    return torch.cat([z, h + torch.log(outputscale)[..., None, None], one], -1)


def rbf(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor,
        outputscale: torch.Tensor) -> torch.Tensor:
    """RBF-ARD kernel matrix, Eq. (3.3.12).

    k(x_i, x_j) = sigma_f^2 exp(-1/2 (x_i - x_j)^T Lambda^-2 (x_i - x_j)),  Lambda = diag(l).

    Args:
        x1: (..., N, D) inputs (integers are cast to the lengthscale's float dtype, or the
            default one).
        x2: (..., M, D) inputs (pass the same tensor as ``x1`` for K(X) = K(X, X)).
        lengthscale: (..., D) positive lengthscales l_i (a float or (D,) broadcasts).
        outputscale: (...) positive signal variance sigma_f^2 (a float broadcasts).
    Returns:
        K: (..., N, M).
    """
    x1 = torch.as_tensor(x1)
    if not torch.is_floating_point(x1):
        # integer inputs (torch.arange) would truncate the hyperparameters cast to their dtype:
        # compute in the float dtype of x2, else of the lengthscale, else the default one
        same_input = x2 is x1
        floats = [t for t in (x2, lengthscale) if torch.is_tensor(t) and t.is_floating_point()]
        x1 = x1.to(floats[0].dtype if floats else torch.get_default_dtype())
        x2 = x1 if same_input else x2
    x2 = x1 if x2 is x1 else torch.as_tensor(x2, dtype=x1.dtype, device=x1.device)
    lengthscale = torch.as_tensor(lengthscale, dtype=x1.dtype, device=x1.device)
    outputscale = torch.as_tensor(outputscale, dtype=x1.dtype, device=x1.device)
    if x1.dim() < 2 or x2.dim() < 2:
        raise ValueError(f"x1 and x2 must be (..., N, D) and (..., M, D); got shapes "
                         f"{tuple(x1.shape)} and {tuple(x2.shape)} (use x[:, None] for 1-D inputs)")
    if x1.shape[-1] != x2.shape[-1]:
        raise ValueError(f"x1 has D={x1.shape[-1]} input dimensions but x2 has D={x2.shape[-1]}")
    if lengthscale.dim() == 0:
        lengthscale = lengthscale.expand(x1.shape[-1])
    if lengthscale.shape[-1] != x1.shape[-1]:
        raise ValueError(f"lengthscale must be (..., D) with D={x1.shape[-1]}, got shape "
                         f"{tuple(lengthscale.shape)}")
    if not bool((lengthscale > 0).all()):
        raise ValueError("lengthscale must be positive (got a value <= 0 or NaN)")
    if not bool((outputscale > 0).all()):
        raise ValueError("outputscale (sigma_f^2) must be positive (got a value <= 0 or NaN)")
    # Eq. (3.3.12) as one matmul of log-kernel features and one exp
    same = x2 is x1
    a1 = log_rbf_features(x1, lengthscale, outputscale)                  # (..., N, D + 2)
    a2 = log_rbf_features(x2, lengthscale)                               # (..., M, D + 2)
    K = torch.matmul(a1, a2.mT).exp_()                                    # (..., N, M)
    if same:                                     # k(x, x) = sigma_f^2 exactly, not up to rounding
        diag = outputscale[..., None].expand(K.shape[:-1])
        if K.requires_grad:
            K = torch.diagonal_scatter(K, diag, dim1=-2, dim2=-1)
        else:
            K.diagonal(dim1=-2, dim2=-1).copy_(diag)
    return K
