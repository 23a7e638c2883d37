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


def reconstruction_error(reconstructions, observations) -> float:
    """Image-space MSE of Section 5.3 as in Tables 5.1 and 5.2: the squared error summed over the
    6 x 64 x 64 values of an observation, averaged over observations.

    (A per-pixel mean would be 24576 times smaller; the thesis's values of about 22 for Pendulum
    and 4-6 for CartPole are on this per-observation scale.)
    """
    return float(image_squared_error(reconstructions, observations).mean())


def frame_errors(reconstructions, observations) -> dict[str, float]:
    """The reconstruction error of Section 5.3 split by frame of o_t = [i_t, i_{t-1}], and what
    the motion between the frames is worth: each averaged over observations (B, 6, H, W).

    ``current`` / ``previous``: the squared error of the reconstructed i_t / i_{t-1}, summed over
    its pixels; ``motion``: the squared difference of the observed i_t and i_{t-1}, i.e. the error
    of a reconstruction that draws the previous frame at the current angle. A model that holds no
    velocity draws both frames alike, a blurred rod between them, and has ``previous`` about equal
    to ``current``; one that holds it draws the previous frame where it was.
    """
    rec, obs = np.asarray(reconstructions, np.float64), np.asarray(observations, np.float64)
    if rec.shape != obs.shape or rec.ndim != 4 or rec.shape[1] != 6:
        raise ValueError(f"reconstructions and observations must both be (B, 6, H, W), got "
                         f"{rec.shape} and {obs.shape}")
    return {"current": reconstruction_error(rec[:, :3], obs[:, :3]),
            "previous": reconstruction_error(rec[:, 3:], obs[:, 3:]),
            "motion": reconstruction_error(obs[:, 3:], obs[:, :3])}


def svr_regression_error(train_latents, train_states, test_latents, test_states,
                         max_train: int | None = 3000, seed: int = 0, per_dimension: bool = False):
    """How well the true states can be read off the latents (Section 5.3).

    One RBF support-vector regressor per state dimension (scikit-learn's defaults: C = 1,
    epsilon = 0.1, gamma = "scale"), fitted on standardised train latents and evaluated on the test
    latents; returns the RMSE over test points and state dimensions, on the raw state encoding
    ((cos, sin, thdot) for Pendulum, (x, xdot, cos, sin, thdot) for CartPole, not normalised).
    Latents are standardised with the train statistics because learned latent spaces differ in
    scale from run to run and the kernel's width should not depend on that.

    ``max_train`` caps the training points (a random subset; SVR costs O(N^2)); None uses all.
    ``per_dimension=True`` returns the RMSE of each state dimension (S,) instead (which of angle
    and velocity the latents hold).
    """
    Z, S = np.asarray(train_latents, np.float64), np.asarray(train_states, np.float64)
    Zt, St = np.asarray(test_latents, np.float64), np.asarray(test_states, np.float64)
    for name, a in (("train_latents", Z), ("train_states", S), ("test_latents", Zt),
                    ("test_states", St)):
        if a.ndim != 2:
            raise ValueError(f"{name} must be 2-D (points, dimensions), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contain NaN or inf")
    if len(Z) != len(S) or len(Zt) != len(St) or Z.shape[1] != Zt.shape[1] or S.shape[1] != St.shape[1]:
        raise ValueError(f"shapes do not match: train latents {Z.shape}, states {S.shape}; "
                         f"test latents {Zt.shape}, states {St.shape}")
    if max_train is not None and len(Z) > max_train:
        keep = np.random.default_rng(seed).choice(len(Z), max_train, replace=False)
        Z, S = Z[keep], S[keep]
    from sklearn.preprocessing import StandardScaler   # here: scikit-learn takes a second to import,
    from sklearn.svm import SVR                        # which every chapter would pay otherwise

    scaler = StandardScaler().fit(Z)
    Z, Zt = scaler.transform(Z), scaler.transform(Zt)
    pred = np.stack([SVR(kernel="rbf").fit(Z, S[:, d]).predict(Zt) for d in range(S.shape[1])], 1)
    if per_dimension:
        return np.sqrt(((pred - St) ** 2).mean(0))
    return float(np.sqrt(((pred - St) ** 2).mean()))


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


def plan_error(plans, beliefs, k: int = 5) -> float:
    """How closely plans come true (Section 5.9): the mean over steps t and j < k of
    || plans[t][j] - beliefs[t + j + 1] || (plans (T, H, S): the states each step's plan predicted for
    the next H steps; beliefs (T, S): the states the agent was in), where the episode goes that far."""
    errs = [np.linalg.norm(plans[t][j] - beliefs[t + j + 1])
            for t in range(len(plans)) for j in range(k) if t + j + 1 < len(beliefs)]
    return float(np.mean(errs))
