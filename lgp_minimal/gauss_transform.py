"""The posterior mean's kernel sum in one pass: the planners' float32 inner loop.

The mean of Eq. (3.3.11) at M inputs is, per output GP e, a discrete Gauss transform

    m_e(x_i) = sum_n alpha_en k_e(x_i, x_n),   log2 k_e(x_i, x_n) = a_ei . b_en,

with the features a, b of ``kernels.log_rbf_features`` (D + 2 numbers each; the training side
carries log2(e), so the dot product is the exponent of 2). A CEM action evaluates it for
I x H x E x J x N = 6 x 10^8 pairs (Section 5.8's planner), so its cost is the planner's.

In torch operations it takes three passes over an M x N block: a matmul of only D + 2 features,
``exp2`` and a matrix-vector product, each about as costly as the exponentials alone
(``Posterior.predict_mean(..., fused=False)``). :func:`gauss_transform` does it in one compiled
loop (numba): per row i and training point n it forms the exponent s = a_ei . b_en in a register
(the loop is compiled once per input size D, so the sum over the D + 2 features is unrolled),
takes 2^s with the polynomial below and adds alpha_en 2^s to the row's sum. Neither the M x N
block nor a row of exponents is ever written to memory; what the loop reads per element is the
D + 2 training features and alpha_en, from the cache. ``benchmarks/cem_action.py`` times both
against the exponentials alone.

2^s in float32, for s = log2 k (a multiply-add loop the compiler vectorises, where a call of the C
library's ``exp2f`` per number would not be):

- clamp s to [-126, 127], float32's normal exponents: below -126 the value 2^-126 = 1.2e-38
  stands for a smaller one, an absolute error below 1.2e-38 per term;
- split s = n + f with n = round(s) (to nearest, one instruction), |f| <= 1/2;
- 2^n is the float whose IEEE bits are (n + 127) << 23 (:func:`_pow2`);
- 2^f by its degree-6 Chebyshev interpolant on [-1/2, 1/2]. The interpolation error of a smooth
  g on [-1/2, 1/2] is at most max|g^(7)| (1/2)^7 / (7! 2^6) (the Chebyshev nodes' bound scaled to
  an interval of length 1); with g^(7)(f) = ln(2)^7 2^f that is sqrt(2) (ln 2 / 2)^7 / (5040 * 64)
  = 2.6e-9, below float32's rounding (6e-8). Horner's rule in float32 leaves about 2 ulps
  (``tests/test_gp.py`` measures it over [-126, 0]).

Float32 on the CPU only: the float64 planner and tensors on a GPU take torch's path.
numba is in the requirements. Importing this module imports numba (most of a second), so
``posterior`` imports it on the first float32 mean; where numba is not installed
(``posterior.ONE_PASS`` False) the torch operations run instead, with the same numbers up to
float32 rounding. numba caches the compiled loops on disk (``__pycache__``), so only the first
process after an install compiles them (a few seconds).

Thesis: Section 3.3 (Eq. 3.3.11), Section 5.8 (the planner). Shapes: E GPs, M inputs, N evidence,
F = D + 2 features.
"""
from __future__ import annotations

import numba
import numpy as np
import torch
from llvmlite import ir
from numba.extending import intrinsic

# 2^f on [-1/2, 1/2]: the degree-6 Chebyshev interpolant, in monomial form for Horner's rule
_COEFFICIENTS = np.polynomial.chebyshev.Chebyshev.interpolate(
    lambda f: 2.0 ** f, 6, domain=[-0.5, 0.5]).convert(kind=np.polynomial.Polynomial).coef
C0, C1, C2, C3, C4, C5, C6 = (np.float32(c) for c in _COEFFICIENTS)
LOWEST, HIGHEST, HALF, ZERO = np.float32(-126.0), np.float32(127.0), np.float32(0.5), np.float32(0.0)


@intrinsic
def _pow2(typingctx, n):
    """2^n for an integer-valued float32 n in [-126, 127]: the float32 whose bits are
    (n + 127) << 23 (exponent field n + 127, mantissa 0)."""
    if n != numba.types.float32:
        return None

    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        biased = builder.add(builder.fptosi(args[0], i32), ir.Constant(i32, 127))
        return builder.bitcast(builder.shl(biased, ir.Constant(i32, 23)), ir.FloatType())
    return numba.types.float32(numba.types.float32), codegen


@numba.njit(fastmath=True, inline="always", cache=True)
def _exp2(s):
    """2^s of a float32 s (the module's docstring derives it)."""
    s = min(max(s, LOWEST), HIGHEST)
    n = np.rint(s)                                   # one rounding instruction
    f = s - n
    p = C6 * f + C5
    p = p * f + C4
    p = p * f + C3
    p = p * f + C2
    p = p * f + C1
    p = p * f + C0
    return p * _pow2(n)


@numba.njit(fastmath=True, inline="always", cache=True)
def _row_sum(x, inverse_lengthscale, train, alpha, e, i, D):
    """sum_n alpha[e, n] 2^(a_ei . train[e, :, n]) for one row, where a_ei = [z, 1, -|z|^2 / 2]
    with z = x_i / l_e is the query's side of ``kernels.log_rbf_features``, formed here per row
    instead of as an (E, M, D + 2) tensor. ``D`` is a compile-time constant (the length of the
    drivers' ``dims`` tuple), so the compiler unrolls the sum over d and each exponent stays in a
    register: the N exponents are never written to memory."""
    t, a = train[e], alpha[e]
    half_square = ZERO
    for d in range(D):
        z = x[i, d] * inverse_lengthscale[e, d]
        half_square += HALF * z * z
    total = ZERO
    for n in range(a.shape[0]):
        s = (x[i, 0] * inverse_lengthscale[e, 0]) * t[0, n] + t[D, n]
        for d in range(1, D):                        # unrolled: D is known when compiling
            s += (x[i, d] * inverse_lengthscale[e, d]) * t[d, n]
        total += a[n] * _exp2(s - half_square * t[D + 1, n])
    return total


@numba.njit(parallel=True, fastmath=True, cache=True)
def _kernel_sums_parallel(x, inverse_lengthscale, train, alpha, out, dims):
    """out[e, i] = ``_row_sum`` of every row, the rows on numba's threads; ``dims`` is a tuple of
    D zeros, whose length numba compiles into the loop (one compiled loop per input size D)."""
    M, E = x.shape[0], alpha.shape[0]
    for r in numba.prange(E * M):
        out[r // M, r % M] = _row_sum(x, inverse_lengthscale, train, alpha, r // M, r % M, len(dims))


@numba.njit(fastmath=True, cache=True)
def _kernel_sums_serial(x, inverse_lengthscale, train, alpha, out, dims):
    """The same on this thread alone, without numba's thread pool: its OpenMP threads, once
    started, wait spinning beside torch's and other processes' threads (two test processes of
    one torch thread each on two cores ran four times slower with them)."""
    M, E = x.shape[0], alpha.shape[0]
    for r in range(E * M):
        out[r // M, r % M] = _row_sum(x, inverse_lengthscale, train, alpha, r // M, r % M, len(dims))


@numba.njit(fastmath=True, cache=True)
def _exp2_all(s, out):
    for i in range(s.shape[0]):
        out[i] = _exp2(s[i])


def gauss_transform(x: torch.Tensor, lengthscale: torch.Tensor, train: torch.Tensor,
                    alpha: torch.Tensor) -> torch.Tensor:
    """sum_n alpha[e, n] k_e(x_i, x_n) for float32 CPU tensors: inputs x (M, D), the GPs'
    lengthscale (E, D), the training side ``train`` (E, D + 2, N) of ``kernels.log_rbf_features``
    (with the outputscale) times log2(e), and alpha (E, N): (E, M), on torch's number of
    threads (one: no thread pool). No gradients, no input checks beyond dtypes and shapes
    (``Posterior.predict_mean`` checks the inputs)."""
    tensors = {"x": x, "lengthscale": lengthscale, "train": train, "alpha": alpha}
    for name, tensor in tensors.items():
        if tensor.dtype != torch.float32 or tensor.device.type != "cpu":
            raise ValueError(f"{name} must be a float32 CPU tensor, got {tensor.dtype} on {tensor.device}")
    (M, D), (E, N) = x.shape, alpha.shape
    if lengthscale.shape != (E, D) or train.shape != (E, D + 2, N):
        raise ValueError(f"shapes do not match: x {tuple(x.shape)} (M, D), lengthscale "
                         f"{tuple(lengthscale.shape)} (E, D), train {tuple(train.shape)} (E, D + 2, N), "
                         f"alpha {tuple(alpha.shape)} (E, N)")
    out = torch.empty(E, M)
    arrays = [t.detach().contiguous().numpy() for t in (x, lengthscale.detach().reciprocal(), train, alpha)]
    threads = min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS)
    if threads > 1:
        numba.set_num_threads(threads)
        _kernel_sums_parallel(*arrays, out.numpy(), (0,) * D)
    else:
        _kernel_sums_serial(*arrays, out.numpy(), (0,) * D)
    return out


def exp2_float32(s: np.ndarray) -> np.ndarray:
    """The loop's 2^s on a 1-d float32 array (what the tests check against float64)."""
    s = np.ascontiguousarray(s, dtype=np.float32)
    if s.ndim != 1:
        raise ValueError(f"s must be a 1-d array, got shape {s.shape}")
    out = np.empty_like(s)
    _exp2_all(s, out)
    return out
