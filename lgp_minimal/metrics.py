"""Evaluation metrics of Section 5.3.

Image errors are sums over pixels and channels per observation (the scale of the thesis's
Tables 5.1 and 5.2, about 22 for Pendulum frames), averaged over observations only where a
function says so.
"""
from __future__ import annotations

import numpy as np
import torch

from .propagation import mean_propagation


def image_squared_error(predicted, target) -> np.ndarray:
    """Sum of squared pixel differences per image: (B, ...) x (B, ...) -> (B,). Values in [0, 1]."""
    predicted, target = np.asarray(predicted, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if predicted.shape != target.shape:
        raise ValueError(f"predicted {predicted.shape} and target {target.shape} differ in shape")
    return ((predicted - target) ** 2).reshape(len(predicted), -1).sum(-1)


def multistep_errors(model, states, actions, horizon: int, render=None) -> dict[str, np.ndarray]:
    """Errors over the prediction horizon (Section 5.3, Fig. 5.9), by mean propagation.

    From each rollout's true first state and its true actions, predict ``horizon`` steps.

    Args:
        model: has ``predict_mean(states, actions)`` (see ``propagation.mean_propagation``).
        states: (n, T + 1, S) true states; actions (n, T, A); horizon <= T.
        render: optional callable from states (B, S) to frames (B, H, W, 3) uint8 (e.g. the true
            renderer of the environment); then image errors are returned too.
    Returns:
        ``state_rmse`` (horizon,): RMSE over rollouts and state dimensions at steps 1..horizon;
        with ``render``: ``image_rmse`` (horizon,) (root mean over pixels and rollouts, frames in
        [0, 1]) and ``image_sse`` (horizon,) (sum over pixels, mean over rollouts).
    """
    states, actions = np.asarray(states), np.asarray(actions)
    if not 1 <= horizon <= actions.shape[1]:
        raise ValueError(f"horizon must be in 1..{actions.shape[1]}, got {horizon}")
    with torch.no_grad():
        predicted = mean_propagation(model, states[:, 0], actions[:, :horizon]).numpy()  # (n, H, S)
    truth = states[:, 1:horizon + 1]                                                  # (n, H, S)
    out = {"state_rmse": np.sqrt(((predicted - truth) ** 2).mean(axis=(0, 2)))}
    if render is not None:
        n, S = truth.shape[0], truth.shape[-1]
        f_pred = render(predicted.reshape(-1, S)).astype(np.float64) / 255.0
        f_true = render(truth.reshape(-1, S)).astype(np.float64) / 255.0
        sse = image_squared_error(f_pred, f_true).reshape(n, horizon)
        out["image_sse"] = sse.mean(0)
        out["image_rmse"] = np.sqrt(sse.mean(0) / f_pred[0].size)
    return out
