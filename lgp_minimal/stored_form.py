"""The stored form of a trained model: what a file of the store (``models/``, ``store.save``) or of
the reader's cache of GP fits holds, and the GP it holds rebuilt.

A payload is a dict of tensors, numbers and strings: the recipe's key, name and kind, the
``state`` (weights; a GP's hyperparameters and its evidence) and the training ``history`` as
tensors, with its other entries (best epoch, snapshots, ...) as they are. Left out, so that the
files reproduce bit for bit and stay small: the epoch times (wall-clock; the manifest has the
training time) and a sparse GP's q(u), the collapsed optimum on its evidence, computed again on
loading. Which module's state a kind stores, and how it is loaded, is the kind's own
(``model_kinds.MODEL_KINDS``).
"""
from __future__ import annotations

import numpy as np
import torch

from .dynamics import GPDynamics
from .recipes import GP_FIT, Recipe
from .sparse_gp import SparseGP

UNSTORED = ("epoch_time_s",)      # wall-clock times: in the manifest, so that files reproduce
VARIATIONAL = ("gp.q_mean", "gp.q_sqrt")   # a sparse GP's q(u), recomputed on loading
_ENVELOPE = ("key", "name", "kind", "state", "history", "format")   # a payload's entries beside the history's


def payload(recipe: Recipe, stored: torch.nn.Module, history: dict) -> dict:
    """The stored form of ``stored`` (the module whose weights a recipe's file holds) and its
    history as tensors, without the epoch times."""
    arrays, extra = {}, {}
    for k, v in history.items():
        if k in UNSTORED:
            continue
        if k == "snapshots":
            extra["snapshots"] = {int(e): {n: t.clone() for n, t in s.items()} for e, s in v.items()}
        elif isinstance(v, np.ndarray):
            arrays[k] = torch.from_numpy(np.ascontiguousarray(v))
        else:
            extra[k] = v.item() if isinstance(v, np.generic) else v
    # a sparse GP's q(u) is the collapsed optimum on its evidence (``train_joint`` ends with it):
    # left out (M x M per output) and computed again on loading (:func:`load_state`)
    state = {k: v.detach().cpu().clone() for k, v in stored.state_dict().items()
             if not k.endswith(VARIATIONAL)}
    return {"key": recipe.key, "name": recipe.name, "kind": recipe.kind, "state": state,
            "history": arrays, **extra}


def stored_history(payload: dict) -> dict:
    """The training history of a payload: its tensors as arrays, with its other entries."""
    history = {k: v.numpy() for k, v in payload["history"].items()}
    history.update({k: v for k, v in payload.items() if k not in _ENVELOPE})
    return history


def load_state(model: torch.nn.Module, state: dict, gp: GPDynamics) -> None:
    """Load ``state`` into ``model``; where it leaves out the q(u) of ``gp``'s sparse GP, that is
    computed again (the collapsed optimum on the stored evidence)."""
    unstored = {k: v for k, v in model.state_dict().items() if k.endswith(VARIATIONAL) and k not in state}
    model.load_state_dict({**unstored, **state})
    if unstored:
        gp.gp.set_optimal_variational()


def gp_dynamics(c: dict, S: int, A: int, inducing: int = 0) -> GPDynamics:
    """The untrained GP dynamics of a configuration ``c`` (priors, penalty, noise bound; a sparse
    GP with ``inducing`` inputs if it is not 0) on ``S`` states and ``A`` actions."""
    return GPDynamics(S, A, outputscale_prior=tuple(c["outputscale_prior"]),
                      lengthscale_prior=tuple(c["lengthscale_prior"]), snr_penalty=c["snr_penalty"],
                      noise_bound=c["noise_bound"],
                      gp_factory=SparseGP.factory(inducing) if inducing else None)


def gp_from_state(c: dict, state: dict, prefix: str = "") -> GPDynamics:
    """The GP dynamics a stored ``state`` holds under ``prefix`` (its sizes, its evidence and, for
    a sparse GP, the number of inducing inputs read from it; the settings of ``c`` over Section
    5.6's ``GP_FIT``), with its evidence set and its hyperparameters still to be loaded."""
    x, y = state[prefix + "gp.train_x"], state[prefix + "gp.train_y"]
    S = y.shape[-1]
    Z = state.get(prefix + "gp.inducing_x")                 # a sparse GP's inducing inputs
    gp = gp_dynamics({**GP_FIT, **c}, S, x.shape[-1] - S, 0 if Z is None else Z.shape[0])
    gp.set_data(x[:, :S], x[:, S:], y)
    return gp
