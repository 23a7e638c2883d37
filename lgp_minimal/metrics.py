"""Evaluation metrics of Section 5.3.

Image errors are sums over pixels and channels per observation (the scale of the thesis's
Tables 5.1 and 5.2, about 22 for Pendulum frames), averaged over observations only where a
function says so.
"""
from __future__ import annotations

import numpy as np


def image_squared_error(predicted, target) -> np.ndarray:
    """Sum of squared pixel differences per image: (B, ...) x (B, ...) -> (B,). Values in [0, 1]."""
    predicted, target = np.asarray(predicted, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if predicted.shape != target.shape:
        raise ValueError(f"predicted {predicted.shape} and target {target.shape} differ in shape")
    return ((predicted - target) ** 2).reshape(len(predicted), -1).sum(-1)
