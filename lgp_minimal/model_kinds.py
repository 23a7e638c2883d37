"""How each kind of recipe (``recipes.KINDS``) is trained, stored and loaded: one
:class:`ModelKind` per kind, collected in :data:`MODEL_KINDS`, so that adding a kind is adding
one class and its entry there.

``trained_models`` decides where a model comes from (the store, the cache, training now) and asks
the recipe's kind to train it (``ModelKind.train``), to say which of its modules the stored form
holds (``stored``; ``stored_form`` writes it), to rebuild it from that state (``load``) and to name
the validation figures of its manifest entry (``figures``). A kind that builds on another recipe
gets that recipe's model as ``base``, loaded by ``trained_models``.
"""
from __future__ import annotations

import copy
from pathlib import Path

import torch

from . import envs
from .autoencoders import Autoencoder, train_autoencoder
from .control import train_reward_model
from .dynamics import GPDynamics, transitions
from .latent_model import LatentGPDynamics
from .latent_training import REWARD_HIDDEN, new_latent_model, train_joint, train_separate
from .nets import RewardMLP
from .recipes import (GP_FIT, KINDS, NETWORK_KINDS, REWARD_FIT, Recipe, RepresentationData, rollouts,
                      training_config)
from .stored_form import gp_dynamics, gp_from_state, load_state


class ModelKind:
    """How the models of one recipe kind (one of ``recipes.KINDS``) are trained, stored and loaded.

    :data:`MODEL_KINDS` holds one instance per kind, so that a new kind is one more class and
    entry there. In the methods, ``base`` is the model of the recipe's ``init_from`` (a joint
    model's warm start, the autoencoder of a separate model, the joint model of a refit or of a
    reward model), or None where it has none."""

    kind: str
    stores_networks = True    # False: its stored form holds only the GP, the networks are its base's

    @property
    def network(self) -> bool:
        """Trained for minutes in epochs, with a checkpoint (``recipes.NETWORK_KINDS``); else
        fitted in seconds to minutes, and cached in the store's format."""
        return self.kind in NETWORK_KINDS

    def train(self, recipe: Recipe, base, checkpoint: Path | None, device, progress: bool):
        """The trained model and its history (a network resumes ``checkpoint``)."""
        raise NotImplementedError

    def stored(self, model: torch.nn.Module) -> torch.nn.Module:
        """The module whose weights the stored form holds (``stored_form.payload``)."""
        return model

    def load(self, recipe: Recipe, state: dict, base) -> torch.nn.Module:
        """The model of a stored ``state`` (the inverse of :meth:`stored`)."""
        raise NotImplementedError

    def figures(self, history: dict) -> dict:
        """The final validation numbers a manifest entry records."""
        raise NotImplementedError


def _at_best_epoch(history: dict, **figures: str) -> dict:
    """The best epoch and, at it, each figure (its manifest name = the history's entry)."""
    best = int(history["best_epoch"])
    return {"best_epoch": best, **{name: float(history[k][best - 1]) for name, k in figures.items()}}


class AutoencoderKind(ModelKind):
    """An autoencoder of Tables 5.1 / 5.2 (chapter 5.5), trained on its rollouts' frames."""

    kind = "autoencoder"

    def untrained(self, c: dict) -> Autoencoder:
        """The network of a config (the motion term only if it has one)."""
        return Autoencoder(c["latent_dim"], variational=c["variational"], beta=c["beta"], width=c["width"],
                           motion=c.get("motion", 0.0))

    def train(self, recipe, base, checkpoint, device, progress):
        c = recipe.config
        data = RepresentationData(*rollouts(c["data"], progress))
        torch.manual_seed(c["seed"])
        model = self.untrained(c)
        history = train_autoencoder(
            model, data.observations("train"), data.observations("val"), epochs=c["epochs"],
            batch_size=c["batch_size"], lr=c["lr"], seed=c["seed"],
            snapshot_epochs=tuple(c["snapshot_epochs"]), checkpoint=checkpoint, device=device,
            progress=progress)
        return model, history

    def load(self, recipe, state, base):
        model = self.untrained(recipe.config)
        model.load_state_dict(state)
        return model

    def figures(self, history):
        return _at_best_epoch(history, val_loss="val_loss", val_reconstruction="val_reconstruction")


class JointKind(ModelKind):
    """A joint model of Section 5.7.2 (encoder, latent GP dynamics and decoder trained together),
    warm-started from ``base``; a sparse one leaves its q(u) out of the stored form."""

    kind = "joint"

    def train(self, recipe, base, checkpoint, device, progress):
        c = recipe.config
        train_r, val_r, _ = rollouts(c["data"], progress)
        return train_joint(c["env_id"], train_r, val_r, training_config(recipe), init_from=base,
                           checkpoint=checkpoint, device=device, progress=progress)

    def load(self, recipe, state, base):
        c = recipe.config
        gp = gp_from_state({}, state, "gp_dynamics.")
        model = new_latent_model(c["env_id"], gp.action_dim, c["width"], c["probabilistic"],
                                 reward_hidden=REWARD_HIDDEN if c.get("reward") else 0)
        model.gp_dynamics = gp
        load_state(model, state, gp)
        return model

    def figures(self, history):
        return _at_best_epoch(history, val_one_step_frame_error="val_one_step")


class GPFitKind(ModelKind):
    """GP dynamics fitted on the MLL (Section 5.6); its figures are the fit's last."""

    def figures(self, history):
        out = {"final_mll_sum_over_gps": float(history["mll"][-1].sum()), "final_loss": float(history["loss"][-1])}
        if "val_rmse" in history:
            out["final_val_rmse"] = float(history["val_rmse"][-1])
        return out


class PhysicalGPKind(GPFitKind):
    """Section 5.6's GP dynamics on physical states, fitted on its rollouts (with ``validation``
    rollouts in the recipe, the one-step RMSE on them at every step)."""

    kind = "physical_gp"

    def train(self, recipe, base, checkpoint, device, progress):
        c = recipe.config
        (data,) = rollouts(c["data"], progress)
        held_out = rollouts(c["validation"], progress)[0] if "validation" in c else None   # chapter 5.6
        model = gp_dynamics(c, data.states.shape[-1], data.actions.shape[-1])
        history = model.fit(*transitions(data.states, data.actions), iterations=c["iterations"],
                            lr=c["lr"], progress=progress,
                            validation=None if held_out is None else transitions(held_out.states, held_out.actions))
        return model, history

    def load(self, recipe, state, base):
        model = gp_from_state(recipe.config, state)
        model.load_state_dict(state)
        return model


class GPOnNetworksKind(GPFitKind):
    """A GP fitted on the latents of its base's networks, with Section 5.6's settings; its stored
    form holds only the GP (the networks are the base recipe's, loaded with it)."""

    stores_networks = False

    def fit(self, recipe: Recipe, base, progress: bool) -> tuple[torch.nn.Module, dict]:
        """The model with its fitted GP, and the fit's history."""
        raise NotImplementedError

    def assemble(self, base, gp: GPDynamics) -> torch.nn.Module:
        """The model of the base's networks with the loaded ``gp``."""
        raise NotImplementedError

    def train(self, recipe, base, checkpoint, device, progress):
        c = recipe.config
        if any(c[k] != v for k, v in GP_FIT.items()):
            raise ValueError(f"{recipe.name}: {recipe.kind} models fit with Section 5.6's settings "
                             f"{GP_FIT}, not {({k: c[k] for k in GP_FIT})}")
        return self.fit(recipe, base, progress)

    def stored(self, model):
        return model.gp_dynamics

    def load(self, recipe, state, base):
        gp = gp_from_state(recipe.config, state)
        gp.load_state_dict(state)
        return self.assemble(base, gp)


class SeparateKind(GPOnNetworksKind):
    """Section 5.7.1's separate model: the frozen autoencoder ``base`` and a GP fitted on its
    latents of random rollouts."""

    kind = "separate"

    def fit(self, recipe, base, progress):
        c = recipe.config
        model, history, _ = train_separate(c["env_id"], base, c["iterations"], c["rollouts"], c["length"],
                                           seed=c["seed"], action_repeat=c["action_repeat"],
                                           progress=progress)
        return model, history

    def assemble(self, base, gp):
        return LatentGPDynamics(base.encoder, base.decoder, gp)


class RefitKind(GPOnNetworksKind):
    """The joint model ``base`` with its GP's hyperparameters refit on the exact MLL of its
    evidence (beyond the thesis)."""

    kind = "refit"

    def fit(self, recipe, base, progress):
        c = recipe.config
        model = copy.deepcopy(base)
        history = model.gp_dynamics.refit(c["iterations"], lr=c["lr"], progress=progress)
        return model, history

    def assemble(self, base, gp):
        model = copy.deepcopy(base)
        model.gp_dynamics = gp
        return model


class RewardKind(ModelKind):
    """Section 5.8's reward MLP, fitted on the joint model ``base``'s encodings of its training
    sequences, their actions and their rewards."""

    kind = "reward"

    def train(self, recipe, base, checkpoint, device, progress):
        c = recipe.config
        train_r = rollouts(recipe.init_from.config["data"], progress)[0]
        fit = {k: c[k] for k in REWARD_FIT}
        return train_reward_model(base.encode_rollouts(train_r).numpy(),
                                  train_r.actions.reshape(-1, train_r.actions.shape[-1]),
                                  train_r.rewards.reshape(-1), seed=c["seed"], **fit)

    def load(self, recipe, state, base):
        S = envs.system(recipe.init_from.config["env_id"]).latent_dim   # latent size; the rest is the action
        model = RewardMLP(S, state["net.0.weight"].shape[1] - S, recipe.config["hidden"])
        model.load_state_dict(state)
        return model

    def figures(self, history):
        return _at_best_epoch(history, val_mse="val_loss")


MODEL_KINDS: dict[str, ModelKind] = {k.kind: k for k in (
    AutoencoderKind(), JointKind(), PhysicalGPKind(), SeparateKind(), RefitKind(), RewardKind())}
if set(MODEL_KINDS) != set(KINDS):
    raise ImportError(f"model_kinds.MODEL_KINDS has the kinds {sorted(MODEL_KINDS)}, recipes.KINDS "
                      f"{sorted(KINDS)}: give every kind of recipe its ModelKind")


def kind_of(recipe: Recipe) -> ModelKind:
    """The :class:`ModelKind` of ``recipe``'s kind."""
    try:
        return MODEL_KINDS[recipe.kind]
    except KeyError:
        raise ValueError(f"unknown recipe kind {recipe.kind!r}") from None
