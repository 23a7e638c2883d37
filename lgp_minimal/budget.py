"""Budgets: every size that differs between a test run, a laptop run and the thesis's run.

One frozen :class:`Budget` holds them all; chapters read it in their first code cell with
:func:`get_budget` and pass it (or its fields) explicitly into library calls. Nothing in the
library reads the environment on its own.

- ``ci``: every notebook executes in about a minute on 2 CPU cores (used by the tests).
- ``cpu``: thesis-like results on a 2-core laptop; each chapter within minutes (the default).
- ``full``: the thesis's own settings (Sections 5.5-5.8), meant for a GPU.

Where the networks train is not a size: :func:`get_device` reads ``$LGP_DEVICE`` (default
``cpu``) the same way, and chapters pass the device into the training calls.

Thesis: Sections 5.2, 5.5-5.8 (the ``full`` values are the thesis's).
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

from .paths import BUDGET_ENV_VAR, DEVICE_ENV_VAR

DEFAULT_BUDGET = "cpu"


@dataclass(frozen=True)
class Budget:
    """All run sizes of the book. Field groups follow the chapters that use them."""

    name: str
    # Chapter "Gaussian processes" (Section 3.3)
    gp_grid_points: int          # test inputs on [0, 10] for the 1-D figures (thesis: step 0.01)
    gp_fit_iterations: int       # Adam steps for hyperparameter optimisation (Figs. 3.6, 3.7)
    gp_mll_grid: int             # lengthscales on which the MLL terms are plotted (Section 3.3.5)
    # Chapter "Neural networks, autoencoders and VAEs" (Section 3.2): small demonstrations
    nn_regression_epochs: int    # epochs of the regression example (Section 3.2.4)
    nn_ae_rollouts: int          # Pendulum rollouts (x 30 steps) for the small AE / VAEs
    nn_ae_epochs: int
    # Environments and data (Section 5.2)
    train_rollouts: int          # rollouts for representation learning (Section 5.5)
    val_rollouts: int
    test_rollouts: int
    rollout_length: int
    # GP dynamics on physical states (Section 5.6): 15 x 75 at cpu and full (ci, a smoke test: 10 x 75)
    dynamics_rollouts: int
    dynamics_length: int
    dynamics_iterations: int
    # Representation learning (Section 5.5)
    ae_epochs: int
    ae_batch_size: int
    ae_width: int                # channel scale of the networks of Fig. 5.3 (32 = the thesis's)
    ae_seeds: tuple[int, ...]    # seeds per variant of Tables 5.1 / 5.2
    ae_motion_epochs: int        # epochs of the autoencoders with the motion term (beyond the thesis)
    # Joint latent GP training (Section 5.7.2)
    joint_sequences: int
    joint_transitions: int       # transitions per sequence
    joint_epochs: int
    gp_evidence: int             # transitions in the GP evidence
    joint_batch_size: int
    joint_seeds: tuple[int, ...]  # seeds of the joint model (the seed study of Figs. 5.22, 5.23)
    # Planning (Section 5.8, Algorithm 1)
    cem_horizon: int             # H
    cem_iterations: int          # I
    cem_candidates: int          # J
    cem_elites: int              # K
    control_steps: int           # MPC steps in the real environment (Table 5.4: 100)
    mm_planning_evidence: int    # GP evidence when CEM plans through moment matching (Section 4.6.2)
    mm_candidates: int           # J of the moment-matching planner (K = J / 10)
    mm_iterations: int           # I of the moment-matching planner
    control_episodes: int        # MPC episodes per model (Table 5.4: mean +- std)
    transfer_rollouts: int       # rollouts x 30 steps of new evidence in Section 5.9 (thesis: 30)
    on_policy_rounds: int        # plan-act-add-evidence rounds (Chapter 6): CartPole, the Pendulum latent agents
    # Repetitions
    seeds: tuple[int, ...]

    def replace(self, **changes) -> "Budget":
        """A copy with some fields changed (e.g. a student trying more iterations)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"Budget has no field(s) {sorted(unknown)}; "
                             f"fields are {[f.name for f in dataclasses.fields(self)]}")
        return dataclasses.replace(self, **changes)


BUDGETS: dict[str, Budget] = {
    "ci": Budget(
        name="ci",
        gp_grid_points=201, gp_fit_iterations=40, gp_mll_grid=25,
        nn_regression_epochs=60, nn_ae_rollouts=6, nn_ae_epochs=2,
        train_rollouts=8, val_rollouts=4, test_rollouts=4, rollout_length=30,
        dynamics_rollouts=10, dynamics_length=75, dynamics_iterations=20,
        ae_epochs=1, ae_batch_size=16, ae_width=4, ae_seeds=(0,), ae_motion_epochs=1,
        joint_sequences=8, joint_transitions=30, joint_epochs=2, gp_evidence=200,
        joint_batch_size=64, joint_seeds=(0,),
        cem_horizon=10, cem_iterations=3, cem_candidates=100, cem_elites=10, control_steps=10,
        mm_planning_evidence=100, mm_candidates=10, mm_iterations=2, control_episodes=1,
        transfer_rollouts=4, on_policy_rounds=1,
        seeds=(0,),
    ),
    "cpu": Budget(
        name="cpu",
        gp_grid_points=1001, gp_fit_iterations=300, gp_mll_grid=120,
        nn_regression_epochs=300, nn_ae_rollouts=30, nn_ae_epochs=50,
        train_rollouts=100, val_rollouts=20, test_rollouts=20, rollout_length=30,
        dynamics_rollouts=15, dynamics_length=75, dynamics_iterations=300,
        ae_epochs=20, ae_batch_size=16, ae_width=8, ae_seeds=(1, 2), ae_motion_epochs=300,
        # joint_epochs: with 150, chapter 5.7's Fig. 5.20 headline (the joint model's 10-step error
        # below the separate model's 1-step error) failed for seed 1; with 250 it holds for both.
        joint_sequences=100, joint_transitions=30, joint_epochs=250, gp_evidence=1000,
        joint_batch_size=256, joint_seeds=(1, 2, 3),
        cem_horizon=20, cem_iterations=10, cem_candidates=1000, cem_elites=100, control_steps=100,
        mm_planning_evidence=200, mm_candidates=100, mm_iterations=5, control_episodes=5,
        transfer_rollouts=30, on_policy_rounds=2,
        seeds=(1, 2, 3),
    ),
    "full": Budget(
        name="full",
        gp_grid_points=1001, gp_fit_iterations=500, gp_mll_grid=200,
        nn_regression_epochs=300, nn_ae_rollouts=60, nn_ae_epochs=100,
        train_rollouts=100, val_rollouts=50, test_rollouts=50, rollout_length=75,
        dynamics_rollouts=15, dynamics_length=75, dynamics_iterations=500,
        ae_epochs=2000, ae_batch_size=1024, ae_width=32, ae_seeds=(1, 2, 3),
        ae_motion_epochs=2000,
        joint_sequences=500, joint_transitions=30, joint_epochs=3000, gp_evidence=2000,
        joint_batch_size=512, joint_seeds=(1, 2, 3, 4, 5, 6, 7, 8),
        cem_horizon=20, cem_iterations=10, cem_candidates=10000, cem_elites=100,
        control_steps=100, mm_planning_evidence=1000, mm_candidates=1000, mm_iterations=10,
        control_episodes=5, transfer_rollouts=30, on_policy_rounds=8,
        seeds=(1, 2, 3, 4, 5),
    ),
}


def get_budget(name: str | None = None) -> Budget:
    """Return the named budget; ``None`` reads ``$LGP_BUDGET`` and falls back to ``cpu``.

    Raises ``ValueError`` listing the known names for anything else.
    """
    if name is None:
        name = os.environ.get(BUDGET_ENV_VAR, "").strip() or DEFAULT_BUDGET
    if not isinstance(name, str) or name not in BUDGETS:
        source = f" (from ${BUDGET_ENV_VAR})" if os.environ.get(BUDGET_ENV_VAR) == name else ""
        raise ValueError(f"unknown budget {name!r}{source}; choose one of "
                         f"{', '.join(BUDGETS)} (e.g. LGP_BUDGET=ci for a quick run)")
    return BUDGETS[name]


def get_device(name: str | None = None):
    """The torch device the chapters train their networks on: ``name``, or ``$LGP_DEVICE``, or
    the CPU. "cuda" (or "cuda:1", ...) needs a visible GPU; "mps" an Apple GPU.

    Training (``train_autoencoder``, ``train_joint``) runs there and hands its models back on the
    CPU, so everything after training (GP fits, planning, figures) stays on the CPU.
    Raises ``ValueError`` for a name torch does not know or a device this machine lacks.
    """
    import torch

    from_env = os.environ.get(DEVICE_ENV_VAR, "").strip()
    if name is None:
        name = from_env or "cpu"
    source = f" (from ${DEVICE_ENV_VAR})" if from_env and from_env == str(name) else ""
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"unknown device {name!r}{source}; use cpu, cuda, cuda:N or mps") from err
    available = {"cpu": lambda: True, "cuda": torch.cuda.is_available,
                 "mps": lambda: torch.backends.mps.is_available()}
    if device.type not in available:
        raise ValueError(f"device {name!r}{source} is not supported; use cpu, cuda, cuda:N or mps")
    if not available[device.type]():
        raise ValueError(f"device {name!r}{source} is not available on this machine (torch sees no "
                         f"such GPU); unset {DEVICE_ENV_VAR} or set it to cpu")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"device {name!r}{source}: this machine has {torch.cuda.device_count()} "
                         f"CUDA device(s), numbered from 0")
    return device
