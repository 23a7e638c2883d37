"""Comparison helpers of the exercise checkers: say what differs (shape, NaN, the first wrong entry,
the error size) and, for common slips, which mistake the answer matches."""
from __future__ import annotations

import torch

DT = torch.float64


def _tensor(name: str, value) -> torch.Tensor:
    if not isinstance(value, torch.Tensor):
        raise AssertionError(f"{name} should be a torch.Tensor, got {type(value).__name__}")
    return value.to(DT)


def _compare(what: str, got, expected: torch.Tensor, case: str, rtol=1e-6, atol=1e-8,
             diagnoses: dict[str, torch.Tensor] | None = None) -> float:
    """Raise an AssertionError that says what differs; return the max abs error otherwise."""
    got = _tensor(what, got)
    if got.shape != expected.shape:
        raise AssertionError(f"{what} has shape {tuple(got.shape)}, expected {tuple(expected.shape)} "
                             f"for {case}")
    if not bool(torch.isfinite(got).all()):
        raise AssertionError(f"{what} contains NaN or inf for {case}")
    err = (got - expected).abs()
    bad = err > atol + rtol * expected.abs()
    if bool(bad.any()):
        idx = tuple(int(i) for i in torch.nonzero(bad)[0])
        where = f" at index {idx}" if idx else ""
        msg = (f"{what} differs from the library for {case}{where}: got {got[idx].item():.6g}, "
               f"expected {expected[idx].item():.6g} (max abs error {err.max().item():.3g})")
        for explanation, variant in (diagnoses or {}).items():
            if variant.shape == got.shape and torch.allclose(got, variant, rtol=rtol, atol=atol):
                msg += f". It matches what you get if {explanation}"
                break
        raise AssertionError(msg)
    return err.max().item()


def _compare_grads(what: str, got_loss, expected_loss, wrt: dict, case: str, rtol=1e-6, atol=1e-8):
    """Compare d(sum of loss)/d(each tensor in wrt) for the student's and the library's loss."""
    names = list(wrt)
    if not (isinstance(got_loss, torch.Tensor) and got_loss.requires_grad):
        raise AssertionError(f"{what} carries no gradient: compute it with torch operations on the "
                             "inputs (no .detach(), .item() or numpy)")
    g_got = torch.autograd.grad(got_loss.sum(), [wrt[n] for n in names], allow_unused=True)
    g_exp = torch.autograd.grad(expected_loss.sum(), [wrt[n] for n in names], allow_unused=True)
    for n, a, b in zip(names, g_got, g_exp):
        if a is None:
            raise AssertionError(f"the gradient of {what} does not reach {n}")
        _compare(f"the gradient of {what} with respect to {n}", a, b, case, rtol=rtol, atol=atol)
