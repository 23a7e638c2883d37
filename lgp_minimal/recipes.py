"""The book's recipes: which trained models the chapters use at a budget, and every setting that
makes each one what it is.

A recipe is one model of the book, e.g. the Pendulum AE of seed 1 in Table 5.1 at the ``cpu``
budget: every setting that changes its weights or hyperparameters (how its data are collected,
the network, the objective, the optimiser, epochs and seeds, and the recipe it starts from) as a
JSON configuration, named by its key (``store.artefact_key``). Six kinds:

- "autoencoder": a row of Table 5.1 / 5.2 (``autoencoders.train_autoencoder``, Section 5.5);
- "joint": a joint latent GP model of Section 5.7.2 (``latent_training.train_joint``);
- "physical_gp": a GP dynamics model on physical states (``GPDynamics.fit``, Section 5.6);
- "separate": the two-stage model of Section 5.7.1 (``latent_training.train_separate``);
- "refit": a joint model's GP hyperparameters refit on its evidence (``GPDynamics.refit``);
- "reward": Section 5.8's reward MLP on the encodings of a joint model's training sequences
  (``control.train_reward_model``), the latent agent's reward.

:func:`book_recipes` lists every model the chapters request at a budget; ``trained_models``
returns the model of a recipe (from the store that ships with the book, the reader's cache, or
training now). This is the only module that turns a ``Budget`` into settings: the training loops
and the planner take small configurations (``train_autoencoder``'s arguments,
``latent_training.JointConfig``, ``planning.CEMConfig`` from :func:`cem_config`).
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

from . import envs, store
from .budget import Budget
from .data import DATA_VERSION, Rollouts, collect_rollouts
from .joint_config import JointConfig
from .planning import CEMConfig
from .training_scheme import SchemeConfig
from .priors import LENGTHSCALE_PRIOR, OUTPUTSCALE_PRIOR
from .representation import MOTION_VARIANTS, VARIANTS, RepresentationData

MODEL_VERSION = 1            # bump when the training code changes the weights a recipe produces
STORED_BUDGET = "cpu"        # the budget whose models ship in the store
PENDULUM, CARTPOLE = "lgp/Pendulum-v0", "lgp/CartPole-v0"
THESIS_SYSTEMS = (PENDULUM, CARTPOLE)     # the thesis's two; every other registered system gets system_recipes
SNAPSHOT_SYSTEMS = (PENDULUM,)           # Figs. 5.4 / 5.5 show the Pendulum's latent spaces during training
BOOK_PREDICTION = 1.0        # the weight of the one-step prediction term in the book's joint model
SNAPSHOT_VARIANTS = ("AE", "VAE", "AE + motion term")    # Figs. 5.4 / 5.5: latent spaces during training
MOTION_WEIGHT = 20.0                 # lambda of the motion term (experiments/autoencoder_training.py)
PIXEL_NOISE = 0.01                   # Section 5.2
PHYSICAL_DATA_SEED = 2000            # the random rollouts every chapter fits its physical-state GP on
STATES_DATA_SEEDS = (1, 2)           # chapter 5.6's rollouts: training and held-out
GP_FIT = {"lr": 0.1, "outputscale_prior": list(OUTPUTSCALE_PRIOR),      # Section 5.6's fit
          "lengthscale_prior": list(LENGTHSCALE_PRIOR), "snr_penalty": True, "noise_bound": 1e-4}


# ----- data ----------------------------------------------------------------------------------------
def representation_spec(env_id: str, budget: Budget, seed: int = 0) -> dict:
    """How the rollouts of Section 5.5 are collected (train / validation / test rollouts)."""
    return {"env_id": env_id, "split": [budget.train_rollouts, budget.val_rollouts, budget.test_rollouts],
            "length": budget.rollout_length, "seed": seed, "action_repeat": 1,
            "pixel_noise": PIXEL_NOISE, "data_version": DATA_VERSION}


def joint_spec(env_id: str, budget: Budget, seed: int = 0) -> dict:
    """How the sequences of Section 5.7.2 are collected (train / validation / test sequences)."""
    return {"env_id": env_id, "split": [budget.joint_sequences, budget.val_rollouts, budget.test_rollouts],
            "length": budget.joint_transitions, "seed": seed, "action_repeat": envs.system(env_id).action_repeat,
            "pixel_noise": PIXEL_NOISE, "data_version": DATA_VERSION}


def physical_spec(env_id: str, budget: Budget, action_repeat: int = 1) -> dict:
    """The random rollouts a physical-state GP is fitted on (Section 5.6: 15 x 75)."""
    return {"env_id": env_id, "split": [budget.dynamics_rollouts], "length": budget.dynamics_length,
            "seed": PHYSICAL_DATA_SEED, "action_repeat": action_repeat, "pixel_noise": PIXEL_NOISE,
            "data_version": DATA_VERSION}


def rollouts(spec: dict, progress: bool = True) -> tuple[Rollouts, ...]:
    """The splits a data spec describes (collected once, then read from the data cache)."""
    if spec["data_version"] != DATA_VERSION:
        raise ValueError(f"data spec of version {spec['data_version']}, the library generates "
                         f"version {DATA_VERSION}")
    r = collect_rollouts(spec["env_id"], sum(spec["split"]), spec["length"], seed=spec["seed"],
                         action_repeat=spec["action_repeat"], pixel_noise=spec["pixel_noise"],
                         progress=progress, **spec.get("env_kwargs", {}))
    return r.split(*spec["split"])


def representation_data(env_id: str, budget: Budget, seed: int = 0,
                        progress: bool = True) -> RepresentationData:
    """The train / validation / test rollouts of Section 5.5 at ``budget``."""
    return RepresentationData(*rollouts(representation_spec(env_id, budget, seed), progress))


def joint_data(env_id: str, budget: Budget, seed: int = 0,
               progress: bool = True) -> tuple[Rollouts, Rollouts, Rollouts]:
    """The train / validation / test sequences of Section 5.7.2 at ``budget``."""
    return rollouts(joint_spec(env_id, budget, seed), progress)


# ----- recipes -----------------------------------------------------------------------------------
KINDS = ("autoencoder", "joint", "physical_gp", "separate", "refit", "reward")
NETWORK_KINDS = ("autoencoder", "joint")      # trained for minutes in epochs, with checkpoints


@dataclass(frozen=True, eq=False)
class Recipe:
    """One trained model of the book. ``kind``: one of :data:`KINDS`; ``config``: everything that
    sets its weights (JSON); ``init_from``: the recipe it starts from or builds on, if any (the
    warm start of a joint model, the autoencoder of a separate model, the joint model of a refit)."""

    name: str
    kind: str
    config: dict = field(repr=False)
    init_from: "Recipe | None" = field(default=None, repr=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown recipe kind {self.kind!r}; kinds are {KINDS}")
        # plain JSON values (tuples become lists), as the manifest stores them
        object.__setattr__(self, "config", json.loads(store.canonical_json(self.config)))

    @property
    def spec(self) -> dict:
        """The configuration the key is computed from (with the warm start's key)."""
        return {"kind": self.kind, "config": self.config, "version": MODEL_VERSION,
                "init_from": None if self.init_from is None else self.init_from.key}

    @property
    def key(self) -> str:
        return store.artefact_key(self.spec)

    @property
    def slug(self) -> str:
        """A file name: the name in lower case with dashes, and the key."""
        return f"{re.sub(r'[^a-z0-9]+', '-', self.name.lower()).strip('-')}-{self.key}"

    def __eq__(self, other):
        return isinstance(other, Recipe) and other.key == self.key

    def __hash__(self):
        return hash(self.key)


def _env_name(env_id: str) -> str:
    return env_id.split("/")[-1].split("-")[0]


def _check_env(env_id: str):
    envs.system(env_id)                     # a registered system, or the error naming them


def autoencoder_recipe(env_id: str, variant: str, budget: Budget, seed: int) -> Recipe:
    """A row of Table 5.1 / 5.2: ``variant`` (a key of ``representation.VARIANTS``) trained with Adam
    (lr 1e-3) on the rollouts of :func:`representation_spec`, model selection on validation loss.
    A key of ``representation.MOTION_VARIANTS`` adds the motion term (weight ``MOTION_WEIGHT``) and
    trains for ``budget.ae_motion_epochs``. The Pendulum AE and VAE of the first seed keep snapshots
    of their encoder (Figs. 5.4, 5.5), and so does the AE with the motion term."""
    _check_env(env_id)
    if variant not in VARIANTS and variant not in MOTION_VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {list(VARIANTS) + list(MOTION_VARIANTS)}")
    variational, beta = {**VARIANTS, **MOTION_VARIANTS}[variant]
    E = budget.ae_motion_epochs if variant in MOTION_VARIANTS else budget.ae_epochs
    snapshots = []
    if env_id in SNAPSHOT_SYSTEMS and variant in SNAPSHOT_VARIANTS and seed == budget.ae_seeds[0]:
        snapshots = sorted({max(1, E // 10), max(1, E // 3), E})
    config = {"env_id": env_id, "variant": variant, "variational": variational, "beta": float(beta),
              "latent_dim": envs.system(env_id).latent_dim, "width": budget.ae_width, "epochs": E,
              "batch_size": budget.ae_batch_size, "lr": 1e-3, "seed": seed,
              "snapshot_epochs": snapshots, "data": representation_spec(env_id, budget)}
    if variant in MOTION_VARIANTS:                  # absent otherwise: the thesis's recipes keep their keys
        config["motion"] = MOTION_WEIGHT
    return Recipe(f"{_env_name(env_id)} {variant}, seed {seed}", "autoencoder", config)


def cem_config(budget: Budget, env_id: str | None = None) -> CEMConfig:
    """The CEM sizes of Section 4.7.3 (H, I, J, K) that the book's MPC plans with at ``budget``;
    with ``env_id``, also the planner options its system declares (``FrameEnv.planner``: none for
    the thesis's two systems)."""
    config = CEMConfig(horizon=budget.cem_horizon, iterations=budget.cem_iterations,
                       candidates=budget.cem_candidates, elites=budget.cem_elites)
    if env_id is None:
        return config
    system = envs.system(env_id)
    try:
        return config.replace(**system.planner)
    except TypeError as err:
        raise ValueError(f"{system.__name__}.planner {system.planner!r} names no CEMConfig option "
                         f"({err}); its keys must be fields of lgp_minimal.planning.CEMConfig") from None


SCHEME_EXPLORATION = 0.3             # PlaNet's action noise while collecting (Hafner et al., 2019)


def scheme_config(budget: Budget, start: str | None = None) -> SchemeConfig:
    """The task-including loop's settings at ``budget`` (``training_scheme``, beyond the thesis):
    twice ``on_policy_rounds`` rounds of one episode of ``control_steps`` steps (at least one
    sequence long) with PlaNet's exploration noise, each followed by a 25th of ``joint_epochs``
    epochs (at least 1). ``start``: the episodes' start (None: the system's task start)."""
    return SchemeConfig(rounds=2 * budget.on_policy_rounds, episodes=1,
                        steps=max(budget.control_steps, budget.joint_transitions),
                        epochs=max(1, budget.joint_epochs // 25), exploration=SCHEME_EXPLORATION, start=start)


def moment_matching_cem_config(budget: Budget) -> CEMConfig:
    """Smaller CEM sizes for planning through moment matching (Section 4.6.2), whose every
    candidate costs a closed-form moment computation per step: J = ``mm_candidates``,
    I = ``mm_iterations``, K = J / 10."""
    return cem_config(budget).replace(iterations=budget.mm_iterations,
                                      candidates=budget.mm_candidates,
                                      elites=max(1, budget.mm_candidates // 10))


def joint_config(budget: Budget, seed: int, **changes) -> JointConfig:
    """The joint training settings of Section 5.7.2 at ``budget`` (the thesis's MLL objective)."""
    return JointConfig(epochs=budget.joint_epochs, batch_size=budget.joint_batch_size,
                       evidence=budget.gp_evidence, width=budget.ae_width, seed=seed, **changes)


def joint_recipe(env_id: str, budget: Budget, seed: int, prediction: float = BOOK_PREDICTION) -> Recipe:
    """The joint model of chapter 5.7 (and 5.8, 5.9): the MLL objective (Eq. 4.4.15) with the
    one-step prediction term of weight ``prediction`` (0: the thesis's objective), warm-started
    from the Section 5.5 AE (Pendulum) or VAE (CartPole) of the budget's first seed, on the
    sequences of :func:`joint_spec`."""
    _check_env(env_id)
    config = {"env_id": env_id, "data": joint_spec(env_id, budget),
              **joint_config(budget, seed, prediction=float(prediction)).fields()}
    warm = autoencoder_recipe(env_id, envs.system(env_id).joint_autoencoder, budget, budget.ae_seeds[0])
    term = "with the prediction term" if prediction else "thesis objective"
    return Recipe(f"{_env_name(env_id)} joint model ({term}), seed {seed}", "joint", config, warm)




def sparse_joint_recipe(env_id: str, budget: Budget, seed: int, svgp_scale: str = "batch",
                        inducing: int | None = None) -> Recipe:
    """The book's joint model of ``seed`` (:func:`joint_recipe`: the prediction term, the warm start,
    the sequences) with a sparse GP in place of the subset-of-data MLL (beyond the thesis, its
    Chapter 6's first proposal): M inducing inputs, the SVGP bound on every minibatch, and all
    training transitions as the evidence of its collapsed posterior. ``svgp_scale``: the bound's weight, "all" (the bound of all
    the transitions) or "batch" (B/T of it, the weight the subset-of-data term has;
    ``latent_training.JointConfig``). ``inducing``: M, by default half of ``gp_evidence``: half as
    many kernel centres as the book's model has evidence transitions, so its predictions cost half."""
    book = joint_recipe(env_id, budget, seed)
    N = budget.joint_sequences * budget.joint_transitions
    M = budget.gp_evidence // 2 if inducing is None else inducing
    changes = {"evidence": N, "inducing": M, "svgp_scale": svgp_scale}
    sparse = training_config(book).replace(**changes)                # validated as the training will
    config = {"env_id": env_id, "data": book.config["data"], **sparse.fields()}
    weight = "" if svgp_scale == "batch" else ", at the full bound's weight"
    return Recipe(f"{_env_name(env_id)} joint model (sparse GP, M = {M}{weight}), seed {seed}", "joint",
                  config, book.init_from)


def training_config(recipe: Recipe) -> JointConfig:
    """The ``JointConfig`` of a joint recipe (its configuration without the data and environment)."""
    if recipe.kind != "joint":
        raise ValueError(f"{recipe.name} is a {recipe.kind} recipe, not a joint one")
    fields = {k: v for k, v in recipe.config.items() if k not in ("env_id", "data")}
    return JointConfig(**{**fields, "gp_lr": tuple(fields["gp_lr"])})


def _repeat(action_repeat: int) -> str:
    return f", action repeat {action_repeat}" if action_repeat > 1 else ""


def physical_gp_recipe(env_id: str, budget: Budget, action_repeat: int = 1) -> Recipe:
    """Section 5.6's GP dynamics model on physical states, fitted on :func:`physical_spec`'s
    rollouts (Adam, lr 0.1, ``dynamics_iterations`` steps, the priors, penalty and noise bound)."""
    _check_env(env_id)
    config = {"env_id": env_id, "data": physical_spec(env_id, budget, action_repeat),
              "iterations": budget.dynamics_iterations, **GP_FIT}
    return Recipe(f"{_env_name(env_id)} GP on physical states{_repeat(action_repeat)}", "physical_gp", config)


STATES_NOISE_BOUNDS = (1e-4, 1e-6)   # chapter 5.6's Table 5.3: the thesis's bound, and float64's lower one


def states_gp_recipe(env_id: str, budget: Budget, noise_bound: float = GP_FIT["noise_bound"]) -> Recipe:
    """Chapter 5.6's GP dynamics on physical states: Section 5.6's fit on ``dynamics_rollouts``
    random rollouts of ``dynamics_length`` steps of the system with its ``states_kwargs`` (the
    thesis's unbounded CartPole track), with the one-step RMSE on as many held-out rollouts
    recorded at every step (Fig. 5.7; ``config["validation"]``). ``noise_bound``: the
    thesis's 1e-4, or Table 5.3's float64 variant 1e-6."""
    _check_env(env_id)
    kwargs = envs.system(env_id).states_kwargs
    data, validation = ({**physical_spec(env_id, budget), "seed": seed, **({"env_kwargs": kwargs} if kwargs else {})}
                        for seed in STATES_DATA_SEEDS)
    config = {"env_id": env_id, "data": data, "validation": validation, "iterations": budget.dynamics_iterations,
              **GP_FIT, "noise_bound": noise_bound}
    bound = "" if noise_bound == GP_FIT["noise_bound"] else f", noise bound {noise_bound:g}"
    return Recipe(f"{_env_name(env_id)} GP on physical states with validation{bound}", "physical_gp", config)


def separate_recipe(env_id: str, budget: Budget, action_repeat: int = 1) -> Recipe:
    """Section 5.7.1's separate model: the AE (Pendulum) or VAE (CartPole) of the first seed,
    frozen, with a GP fitted on its latents of ``dynamics_rollouts`` x ``dynamics_length`` random
    rollouts at ``action_repeat`` (``latent_training.train_separate``)."""
    _check_env(env_id)
    variant = envs.system(env_id).joint_autoencoder
    config = {"env_id": env_id, "iterations": budget.dynamics_iterations,
              "rollouts": budget.dynamics_rollouts, "length": budget.dynamics_length, "seed": 0,
              "action_repeat": action_repeat, "data_version": DATA_VERSION, **GP_FIT}
    warm = autoencoder_recipe(env_id, variant, budget, budget.ae_seeds[0])
    return Recipe(f"{_env_name(env_id)} separate model ({variant}){_repeat(action_repeat)}", "separate",
                  config, warm)


def refit_recipe(env_id: str, budget: Budget, seed: int) -> Recipe:
    """The book's joint model of ``seed`` with its GP's hyperparameters refit on the exact MLL of
    its evidence (``GPDynamics.refit``, ``dynamics_iterations`` steps; beyond the thesis)."""
    joint = joint_recipe(env_id, budget, seed)
    config = {"iterations": budget.dynamics_iterations, **GP_FIT}
    return Recipe(f"{joint.name}, GP refit", "refit", config, joint)


REWARD_FIT = {"hidden": 100, "max_epochs": 500, "batch_size": 256, "lr": 1e-3, "val_fraction": 0.2,
              "patience": 5, "standardize": False}     # Section 5.8's reward model (train_reward_model)


def reward_recipe(joint: Recipe, seed: int = 0) -> Recipe:
    """The thesis's reward MLP (Section 5.8) of the latent agent planning with ``joint`` (a joint
    recipe; its GP refit shares its encoder, so also its reward model): fitted with seed ``seed``
    on the encodings of the joint model's training sequences, their actions and their rewards.
    Stored with the book, so that every machine plans with the same reward model."""
    if joint.kind != "joint":
        raise ValueError(f"reward_recipe needs a joint model's recipe (recipes.joint_recipe), got "
                         f"{joint.name!r} of kind {joint.kind!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    name = f"{joint.name}, reward model" + (f" (seed {seed})" if seed else "")
    return Recipe(name, "reward", {"seed": seed, **REWARD_FIT}, joint)


def book_recipes(budget: Budget) -> list[Recipe]:
    """Every trained model the chapters request at ``budget``: the 2 x 6 x seeds autoencoders of
    chapter 5.5 (Tables 5.1, 5.2) and its Pendulum AE with the motion term; the joint models of
    chapter 5.7 (the thesis's objective for the
    first seed, the book's for every seed on Pendulum, the first seed on CartPole), which chapters
    5.8 and 5.9 reuse, with their GP refit (Pendulum) and the latent agents' reward models (every
    Pendulum seed, the first on CartPole); chapter 6.1's sparse joint model of the first Pendulum
    seed and its reward model; the separate models of 5.7; and the GPs on
    physical states of 4.7, 5.7, 5.8 and 5.9, and chapter 5.6's with their validation curves, at both
    of its noise bounds."""
    out = [autoencoder_recipe(env, v, budget, s) for env in THESIS_SYSTEMS for v in VARIANTS for s in budget.ae_seeds]
    out += [autoencoder_recipe(PENDULUM, v, budget, s) for v in MOTION_VARIANTS for s in budget.ae_seeds]
    first = budget.joint_seeds[0]
    out.append(joint_recipe(PENDULUM, budget, first, prediction=0.0))
    out += [joint_recipe(PENDULUM, budget, s) for s in budget.joint_seeds]
    out.append(joint_recipe(CARTPOLE, budget, first))
    out += [refit_recipe(PENDULUM, budget, s) for s in budget.joint_seeds]
    out += [reward_recipe(joint_recipe(PENDULUM, budget, s)) for s in budget.joint_seeds]
    out.append(reward_recipe(joint_recipe(CARTPOLE, budget, first)))
    sparse = sparse_joint_recipe(PENDULUM, budget, first)
    out += [sparse, reward_recipe(sparse)]
    out += [separate_recipe(PENDULUM, budget), separate_recipe(CARTPOLE, budget),
            separate_recipe(CARTPOLE, budget, envs.system(CARTPOLE).action_repeat)]
    out += [physical_gp_recipe(PENDULUM, budget),
            physical_gp_recipe(CARTPOLE, budget, envs.system(CARTPOLE).action_repeat)]
    out += [states_gp_recipe(env, budget, bound) for env in THESIS_SYSTEMS for bound in STATES_NOISE_BOUNDS]
    for env_id in envs.SYSTEMS:
        if env_id not in THESIS_SYSTEMS:
            out += system_recipes(env_id, budget)
    return out


def system_recipes(env_id: str, budget: Budget) -> list[Recipe]:
    """The pipeline on a system beyond the thesis's two (``envs.register``): its autoencoder of
    the first seed (the ``joint_autoencoder`` variant of its class), its joint model with the
    book's prediction term (first joint seed) and that model's reward MLP, and its GP on physical
    states at its action repeat. :func:`book_recipes` lists them for every such registered system."""
    first = budget.joint_seeds[0]
    joint = joint_recipe(env_id, budget, first)
    return [joint.init_from, joint, reward_recipe(joint),
            physical_gp_recipe(env_id, budget, envs.system(env_id).action_repeat)]
