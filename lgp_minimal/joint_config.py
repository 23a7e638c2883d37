"""The settings of a joint training run (Section 5.7.2): :class:`JointConfig`, validated when it is
made, and the names of the objectives it can train with.

``latent_training.train_joint`` trains with it; ``recipes.joint_config`` makes the book's at a
budget. Its options beyond the thesis (the prediction and motion terms, a sparse GP, the k-step
and reward terms of the thesis's Chapter 6) are off by default and then left out of
:meth:`JointConfig.fields`, so the settings (and keys) of every model trained without them stay
what they were.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .objectives import kl_objective, mll_objective

GP_LR = (1e-5, 0.05)                                               # eta0, eta* of Eq. (5.7.1)
OBJECTIVES = {"mll": mll_objective, "kl": kl_objective}
SVGP_SCALES = ("all", "batch")                                     # JointConfig.svgp_scale


@dataclass(frozen=True)
class JointConfig:
    """Every setting of a joint training run besides its data and its warm start (Section 5.7.2;
    the thesis: 3000 epochs, batch 512, 2000 evidence transitions, width 32).

    epochs, batch_size: over minibatches of transitions. evidence: transitions in the GP's
    evidence. width: channel scale of the networks (``nets``). seed: initialisation, evidence
    subset, minibatch order and noise. objective: "mll" (Eq. 4.4.15, the thesis's) or "kl"
    (Eq. 4.4.6; needs ``probabilistic``). probabilistic: Gaussian encoder instead of the Dirac one.
    prediction: weight of the one-step prediction term of ``objectives.mll_objective`` (0: the
    thesis's objective). turn_epoch: E of Eq. (5.7.1) (None: a third of ``epochs``, as the
    thesis's 1000 of 3000). lr: Adam's for the networks; gp_lr: (eta0, eta*) of Eq. (5.7.1).
    motion: weight lambda of the motion term on the reconstruction (``objectives.mll_objective``;
    beyond the thesis; 0: left out, and left out of :meth:`fields`, so the settings of every model
    trained without it keep their keys).
    inducing: M inducing inputs of a sparse GP (``sparse_gp.SparseGP``, beyond the thesis) trained
    with the SVGP bound on the minibatches in place of the subset-of-data MLL; after every epoch
    its inducing inputs go to k-means centres of the encoded ``evidence`` transitions (give it all
    of them) and q(u) to the collapsed optimum there, which is its posterior. 0: the exact GP (and
    left out of :meth:`fields`, like ``motion``). svgp_scale: the SVGP bound's weight in the objective:
    "all" (the bound of all T transitions, T/B times a minibatch's sum; left out of :meth:`fields`)
    or "batch" (B/T of it: the weight the thesis's term III has, the MLL of one minibatch).

    Two terms of the thesis's Chapter 6 proposals, each off by default (and then left out of
    :meth:`fields`, so every earlier model keeps its key):
    multistep: k, the steps of the multi-step term (``objectives.multistep_log_likelihood``: the
    model's own mean propagation k steps ahead from the encoding, scored on the decoded images
    and the encodings it should reach) on ``batch_size // 4`` windows of k steps per minibatch;
    0: left out. multistep_weight: its weight. reward: weight of the reward term, a reward MLP
    (``nets.RewardMLP``, 100 hidden units, the model's ``reward_model``) trained with the rest on
    the sequences' rewards, its gradient reaching the encoder; 0: left out (the reward is fitted
    afterwards, Section 5.8).
    """

    epochs: int
    batch_size: int
    evidence: int
    width: int
    seed: int = 0
    objective: str = "mll"
    probabilistic: bool = False
    prediction: float = 0.0
    turn_epoch: float | None = None
    lr: float = 1e-3
    gp_lr: tuple[float, float] = GP_LR
    motion: float = 0.0
    inducing: int = 0
    svgp_scale: str = "all"
    multistep: int = 0
    multistep_weight: float = 1.0
    reward: float = 0.0

    def __post_init__(self):
        for name in ("epochs", "batch_size", "evidence", "width"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"JointConfig.{name} must be a positive integer, got {value!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {list(OBJECTIVES)}, got {self.objective!r}")
        if self.prediction and self.objective != "mll":
            raise ValueError("the prediction term is part of the MLL objective; use objective='mll'")
        if self.objective == "kl" and not self.probabilistic:
            raise ValueError("the KL objective needs probabilistic=True (Section 4.4.1)")
        positive = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0):
            raise ValueError(f"JointConfig.seed must be a non-negative integer, got {self.seed!r}")
        if not isinstance(self.probabilistic, bool):
            raise ValueError(f"JointConfig.probabilistic must be True or False, got {self.probabilistic!r}")
        if not (isinstance(self.prediction, (int, float)) and not isinstance(self.prediction, bool)
                and np.isfinite(self.prediction) and self.prediction >= 0):
            raise ValueError(f"prediction must be a number >= 0, got {self.prediction!r}")
        if not (isinstance(self.motion, (int, float)) and not isinstance(self.motion, bool)
                and np.isfinite(self.motion) and self.motion >= 0):
            raise ValueError(f"JointConfig.motion must be a finite number >= 0 (0: no motion term), "
                             f"got {self.motion!r}")
        if self.motion and self.objective != "mll":
            raise ValueError("the motion term is part of the MLL objective; use objective='mll'")
        if not (isinstance(self.inducing, int) and not isinstance(self.inducing, bool) and self.inducing >= 0):
            raise ValueError(f"JointConfig.inducing must be an integer >= 0 (M inducing inputs; 0: the "
                             f"exact GP), got {self.inducing!r}")
        if self.inducing and self.objective != "mll":
            raise ValueError("a sparse GP (inducing > 0) trains with the MLL objective; use objective='mll'")
        if self.inducing > self.evidence:
            raise ValueError(f"JointConfig.inducing ({self.inducing}) must not exceed evidence "
                             f"({self.evidence}): the inducing inputs start at k-means centres of it")
        if self.svgp_scale not in SVGP_SCALES:
            raise ValueError(f"JointConfig.svgp_scale must be one of {SVGP_SCALES}, got {self.svgp_scale!r}")
        if self.svgp_scale != "all" and not self.inducing:
            raise ValueError("svgp_scale weighs the sparse GP's SVGP bound; set inducing > 0 as well")
        if not positive(self.lr):
            raise ValueError(f"JointConfig.lr must be a finite number > 0 (Adam's step size), got {self.lr!r}")
        if not (isinstance(self.gp_lr, (tuple, list)) and len(self.gp_lr) == 2 and all(positive(v) for v in self.gp_lr)):
            raise ValueError(f"JointConfig.gp_lr must be two finite numbers > 0, (eta0, eta*) of Eq. (5.7.1), "
                             f"got {self.gp_lr!r}")
        if not (isinstance(self.multistep, int) and not isinstance(self.multistep, bool) and self.multistep >= 0):
            raise ValueError(f"JointConfig.multistep must be an integer >= 0 (k steps of the multi-step "
                             f"term; 0: left out), got {self.multistep!r}")
        if not positive(self.multistep_weight):
            raise ValueError(f"JointConfig.multistep_weight must be a finite number > 0, got {self.multistep_weight!r}")
        if not (isinstance(self.reward, (int, float)) and not isinstance(self.reward, bool)
                and np.isfinite(self.reward) and self.reward >= 0):
            raise ValueError(f"JointConfig.reward must be a finite number >= 0 (the reward term's weight; "
                             f"0: left out), got {self.reward!r}")
        if (self.multistep or self.reward) and (self.objective != "mll" or self.inducing):
            raise ValueError("the multi-step and reward terms are part of the exact GP's MLL objective; "
                             "use objective='mll' and inducing=0")
        if self.multistep and self.batch_size < 8:
            raise ValueError(f"the multi-step term draws batch_size // 4 windows; batch_size must be >= 8, "
                             f"got {self.batch_size}")
        if self.turn_epoch is not None and not positive(self.turn_epoch):
            raise ValueError(f"JointConfig.turn_epoch must be a number > 0 (E of Eq. (5.7.1)) or None, "
                             f"got {self.turn_epoch!r}")

    @property
    def turn(self) -> float:
        """E of Eq. (5.7.1) as used: ``turn_epoch``, or a third of the epochs (at least 1)."""
        return self.turn_epoch if self.turn_epoch is not None else max(1.0, self.epochs / 3)

    def replace(self, **changes) -> "JointConfig":
        return dataclasses.replace(self, **changes)

    def fields(self) -> dict:
        """The settings as a dict (``dataclasses.asdict``), ``motion``, ``inducing``, ``svgp_scale``
        and the Chapter 6 terms only where they are not their defaults."""
        out = dataclasses.asdict(self)
        for name in ("motion", "inducing", "multistep", "reward"):
            if not out[name]:
                del out[name]
        for name, default in (("svgp_scale", "all"), ("multistep_weight", 1.0)):
            if out[name] == default:
                del out[name]
        return out
