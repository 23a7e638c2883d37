"""Linear algebra for GPs: a Cholesky factorisation with bounded jitter escalation, Gaussian sampling.

Kernel matrices of noise-free data (Section 5.4) are often numerically indefinite. Instead of
failing deep inside torch, :func:`safe_cholesky` retries with a growing diagonal jitter, only on
the batch entries that failed, a bounded number of times, warns when it had to, and otherwise
raises :class:`NotPositiveDefiniteError` naming the entry and a fix.

Thesis: Sections 3.3.5 (Cholesky for the MLL) and 5.4 (numerical considerations).
"""
from __future__ import annotations

import warnings
from typing import Sequence

import torch


def all_finite(t: torch.Tensor) -> bool:
    """Whether every element of ``t`` is finite, in one summing pass where that decides it.

    A finite sum proves every element finite (a NaN or an inf anywhere makes the sum NaN or inf);
    only a sum that is not finite (a bad element, or finite values that overflow) needs the exact
    element-wise test. A sum reads ``t`` once and builds no boolean tensor of its size, so the
    networks' check of every batch and the planners' check of their test points cost little.
    """
    return bool(torch.isfinite(t.sum())) or bool(torch.isfinite(t).all())


class NotPositiveDefiniteError(ValueError):
    """A matrix stayed indefinite after the bounded jitter escalation."""


def safe_cholesky(A: torch.Tensor, *, max_tries: int = 5, initial_jitter: float = 1e-10,
                  names: Sequence[str] | None = None, hint: str = "",
                  what: str = "matrix") -> torch.Tensor:
    """Lower Cholesky factor of symmetric positive definite ``A`` (..., N, N).

    On failure, adds ``jitter * mean(diag(A))`` to the diagonal of the failed batch entries only,
    multiplying jitter by 10 up to ``max_tries`` times (1e-10 ... 1e-6 relative by default).

    Args:
        A: (..., N, N) symmetric matrices.
        max_tries: number of jitter escalations before giving up.
        initial_jitter: first jitter, relative to the mean diagonal.
        names: one label per batch entry (flattened), used in warnings and errors.
        hint: appended to the error message (what the caller can change).
        what: what the matrix is, for messages.
    Returns:
        L: (..., N, N) lower triangular with ``L @ L.mT == A + jitter I``.
    """
    if A.shape[-1] != A.shape[-2]:
        raise ValueError(f"{what} must be square, got shape {tuple(A.shape)}")
    L, info = torch.linalg.cholesky_ex(A)
    # NaN / inf in A reaches the diagonal of L, so the full O(N^2) check runs only on failure
    if not bool((info > 0).any()) and bool(torch.isfinite(L.diagonal(dim1=-2, dim2=-1)).all()):
        return L
    if not bool(torch.isfinite(A).all()):
        raise NotPositiveDefiniteError(
            f"{what} contains NaN or inf; the inputs or hyperparameters have diverged. {hint}".strip())
    N = A.shape[-1]
    eye = torch.eye(N, dtype=A.dtype, device=A.device)
    scale = A.diagonal(dim1=-2, dim2=-1).mean(-1).abs().clamp_min(torch.finfo(A.dtype).tiny)
    jitter = initial_jitter
    for _ in range(max_tries):
        failed = (info > 0).to(A.dtype)                            # (...,) 1 where it failed
        A = A + (failed * jitter * scale)[..., None, None] * eye  # jitter only the failed entries
        L, info = torch.linalg.cholesky_ex(A)
        if not bool((info > 0).any()):
            warnings.warn(f"{what} needed a diagonal jitter of {jitter:.0e} x mean(diag) to be "
                          f"positive definite", RuntimeWarning, stacklevel=2)
            return L
        jitter *= 10.0
    bad = torch.nonzero(info.reshape(-1) > 0).flatten().tolist()
    labels = [names[i] for i in bad] if names is not None else [f"batch entry {i}" for i in bad]
    raise NotPositiveDefiniteError(
        f"{what} is not positive definite for {', '.join(labels)}, even after adding a jitter of "
        f"{jitter / 10:.0e} x mean(diag). {hint}".strip())


def sample_mvn(mean: torch.Tensor, cov: torch.Tensor, n_samples: int, *,
               generator: torch.Generator | None = None, jitter: float = 1e-8) -> torch.Tensor:
    """Draw samples from N(mean, cov).

    Smooth kernels on dense grids (Fig. 3.4) give covariances that are singular to machine
    precision, so a fixed ``jitter`` (relative to the mean diagonal) is always added; it is far
    below what a plot can show.

    Args:
        mean: (..., M); cov: (..., M, M); n_samples: S.
    Returns:
        samples: (S, ..., M).
    """
    if mean.shape != cov.shape[:-1] or cov.shape[-1] != cov.shape[-2]:
        raise ValueError(f"mean (..., M) and cov (..., M, M) do not match: {tuple(mean.shape)} "
                         f"vs {tuple(cov.shape)}")
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1, got {n_samples}")
    M = mean.shape[-1]
    scale = cov.diagonal(dim1=-2, dim2=-1).mean(-1, keepdim=True)[..., None]
    L = safe_cholesky(cov + jitter * scale * torch.eye(M, dtype=cov.dtype, device=cov.device),
                      what="sampling covariance")
    eps = torch.randn((n_samples, *mean.shape), generator=generator, dtype=mean.dtype,
                      device=mean.device)                                  # (S, ..., M)
    return mean + (L @ eps.unsqueeze(-1)).squeeze(-1)                     # (S, ..., M)


def check_covariance(cov: torch.Tensor, name: str = "cov", rtol: float = 1e-6) -> None:
    """Raise ValueError naming ``name`` unless every (..., D, D) matrix in ``cov`` is finite,
    symmetric and positive semi-definite, each up to ``rtol`` times its largest absolute entry
    (at least 10^4 machine epsilons of ``cov``'s dtype).

    Moment matching and the expected reward read only the lower triangle of a covariance and take
    determinants of ``Sigma + Lambda``; an indefinite or asymmetric input would give a plausible
    mean and variance, or a NaN, instead of an error. Batched ``eigvalsh`` of the small D x D
    matrices costs microseconds per input.
    """
    cov = cov.detach()
    if not bool(torch.isfinite(cov).all()):
        raise ValueError(f"{name} contains NaN or inf")
    scale = cov.abs().amax(dim=(-2, -1)).clamp_min(torch.finfo(cov.dtype).tiny)        # (...)
    tol = max(rtol, 1e4 * torch.finfo(cov.dtype).eps)
    asym = (cov - cov.mT).abs().amax(dim=(-2, -1)) / scale
    if bool((asym > tol).any()):
        i = int(asym.reshape(-1).argmax())
        raise ValueError(f"{name} must be symmetric; entry {i} of the batch differs from its "
                         f"transpose by {asym.reshape(-1)[i].item():.2g} relative to its largest "
                         f"entry (pass 0.5 * (cov + cov.mT) if the asymmetry is rounding)")
    smallest = torch.linalg.eigvalsh(cov).amin(-1)                                     # (...)
    if bool((smallest < -tol * scale).any()):
        i = int((smallest / scale).reshape(-1).argmin())
        raise ValueError(f"{name} must be positive semi-definite; entry {i} of the batch has the "
                         f"eigenvalue {smallest.reshape(-1)[i].item():.3g} (a variance cannot be "
                         f"negative)")
