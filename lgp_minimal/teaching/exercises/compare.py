"""Comparison helpers of the exercise checkers: say what differs (shape, NaN, the worst entry, the
error size) and, for common slips, which mistake the answer matches; call the student's function on
copies of its inputs, so that the reference is computed on untouched data and a function that
changes its inputs in place is named."""
from __future__ import annotations

import inspect

import numpy as np
import torch

DT = torch.float64


class CheckFailed(AssertionError):
    """A failed exercise check: Jupyter shows its one-line message, not a traceback into the checker
    (whose reference code would give the answer away)."""

    def _render_traceback_(self):                     # IPython's hook for how an exception is shown
        return [f"\x1b[31mCheck failed:\x1b[0m {self}"]


def _copy(value):
    if isinstance(value, torch.Tensor):
        # a tensor the check differentiates through stays itself (torch refuses in-place changes
        # of a leaf that requires grad)
        return value if value.requires_grad else value.clone()
    if isinstance(value, np.ndarray):
        return value.copy()
    return value


def _unchanged(original, copy) -> bool:
    if isinstance(original, torch.Tensor):
        return original.shape == copy.shape and bool(torch.equal(original.detach(), copy.detach()))
    if isinstance(original, np.ndarray):
        return original.shape == copy.shape and bool(np.array_equal(original, copy, equal_nan=True))
    return True


def call_student(fn, *args):
    """``fn(*args)`` on copies of the tensor and array arguments. Raises :class:`CheckFailed` naming
    any argument the function changed in place; the caller's ``args`` stay as they were, for the
    reference."""
    copies = [_copy(a) for a in args]
    result = fn(*copies)
    try:
        names = list(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        names = []
    for i, (original, copy) in enumerate(zip(args, copies)):
        if not _unchanged(original, copy):
            name = names[i] if i < len(names) else f"argument {i + 1}"
            raise CheckFailed(f"your function changes its input `{name}` in place (for example "
                              f"`{name} -= ...` or `{name}[...] = ...`); leave the inputs as they are and "
                              f"compute on new tensors (`{name} - ...`, or `{name}.clone()` first)")
    return result


def _tensor(name: str, value) -> torch.Tensor:
    if value is None:
        raise CheckFailed(f"{name} is None: your function returns nothing; does it end with `return ...`?")
    if not isinstance(value, torch.Tensor):
        raise CheckFailed(f"{name} should be a torch.Tensor, got {type(value).__name__}")
    return value.to(DT)


def compare(what: str, got, expected: torch.Tensor, case: str, rtol=1e-6, atol=1e-8,
            diagnoses: dict[str, torch.Tensor] | None = None) -> float:
    """Raise an AssertionError that says what differs; return the max abs error otherwise."""
    got = _tensor(what, got)
    if got.shape != expected.shape:
        raise CheckFailed(f"{what} has shape {tuple(got.shape)}, expected {tuple(expected.shape)} "
                             f"for {case}")
    if not bool(torch.isfinite(got).all()):
        raise CheckFailed(f"{what} contains NaN or inf for {case}")
    err = (got - expected).abs()
    bad = err > atol + rtol * expected.abs()
    if bool(bad.any()):
        flat = int(torch.argmax(torch.where(bad, err, torch.zeros_like(err))))   # the worst entry
        idx = tuple(int(i) for i in np.unravel_index(flat, tuple(err.shape))) if err.dim() else ()
        where = f" at index {idx}" if idx else ""
        msg = (f"{what} differs from the library for {case}; the worst entry{where}: got "
               f"{got[idx].item():.6g}, expected {expected[idx].item():.6g} "
               f"({int(bad.sum())} of {bad.numel()} entries differ)")
        for explanation, variant in (diagnoses or {}).items():
            if variant.shape == got.shape and torch.allclose(got, variant, rtol=rtol, atol=atol):
                msg += f". It matches what you get if {explanation}"
                break
        raise CheckFailed(msg)
    return err.max().item()


def compare_grads(what: str, got_loss, expected_loss, wrt: dict, case: str, rtol=1e-6, atol=1e-8):
    """Compare d(sum of loss)/d(each tensor in wrt) for the student's and the library's loss."""
    names = list(wrt)
    if not (isinstance(got_loss, torch.Tensor) and got_loss.requires_grad):
        raise CheckFailed(f"{what} carries no gradient: compute it with torch operations on the "
                             "inputs (no .detach(), .item() or numpy)")
    g_got = torch.autograd.grad(got_loss.sum(), [wrt[n] for n in names], allow_unused=True)
    g_exp = torch.autograd.grad(expected_loss.sum(), [wrt[n] for n in names], allow_unused=True)
    for n, a, b in zip(names, g_got, g_exp):
        if a is None:
            raise CheckFailed(f"the gradient of {what} does not reach {n}")
        compare(f"the gradient of {what} with respect to {n}", a, b, case, rtol=rtol, atol=atol)
