"""The thesis's claims that need only the book's stored models (the `cpu` budget's) and seconds of
evaluation, checked in every test run: the chapters check them at `cpu`, where they take minutes
to train; here the stored models are loaded and evaluated on the data the chapters use.

- Table 5.1 (Pendulum): what the chapter's check asserts at `cpu`, and the part of the thesis's
  ordering the stored models reproduce, from their SVR regression and reconstruction errors; the
  AE with the motion term holds the velocity (every stored seed);
- Fig. 5.20: the joint model beats the separate one over the first 10 steps, and the headline (its
  10-step image error below the separate model's 1-step error) holds for every stored seed; the GP
  refit lowers the 10-step error;
- Table 5.3: the stored Pendulum GP on physical states predicts one step within twice the thesis's
  RMSE (the CartPole one, at action repeat 3, better than half of "no change").
"""
import numpy as np
import pytest

from lgp_minimal import get_budget
from lgp_minimal.data import collect_rollouts
from lgp_minimal.latent_training import latent_multistep_errors
from lgp_minimal.recipes import (CARTPOLE, PENDULUM, autoencoder_recipe, joint_data, joint_recipe,
                                 physical_gp_recipe, refit_recipe, representation_data, separate_recipe)
from lgp_minimal.representation import MOTION_VARIANTS, VARIANTS, autoencoder_contents, evaluate_variant
from lgp_minimal.trained_models import get_model

BUDGET = get_budget("cpu")
THESIS_RMSE = {PENDULUM: 0.007, CARTPOLE: 0.0013}          # Table 5.3, one-step RMSE on test


def stored(recipe):
    got = get_model(recipe, progress=False, use_store=True)
    assert got.source == "store", f"{recipe.name} is not in the book's store; run `make models`"
    return got.model


@pytest.fixture(scope="module")
def table_5_1():
    data = representation_data(PENDULUM, BUDGET, progress=False)
    results = {(name, seed): evaluate_variant(stored(autoencoder_recipe(PENDULUM, name, BUDGET, seed)), data)
               for name in VARIANTS for seed in BUDGET.ae_seeds}
    summary = {name: {k: np.mean([results[name, s][k] for s in BUDGET.ae_seeds], 0)
                      for k in ("reconstruction", "regression", "regression_per_dim")} for name in VARIANTS}
    return data, summary


def test_table_5_1_as_chapter_5_5_checks_it_at_the_cpu_budget(table_5_1):
    data, summary = table_5_1
    test = data.observations("test").numpy()
    mean_image = data.observations("train").numpy().mean(0)
    baseline = float(((mean_image - test) ** 2).reshape(len(test), -1).sum(-1).mean())
    spread = float(np.sqrt(((data.states("test") - data.states("train").mean(0)) ** 2).mean()))
    for name, v in summary.items():
        assert v["regression"] < 1.05 * spread, (name, v, spread)
    for name in ("AE", "beta-VAE, beta=0"):
        assert summary[name]["reconstruction"] < 0.8 * baseline, (name, summary[name], baseline)
    assert summary["beta-VAE, beta=100"]["reconstruction"] >= 0.99 * summary["VAE"]["reconstruction"]


def test_table_5_1_what_the_stored_models_reproduce(table_5_1):
    """At `cpu` no model reads the velocity off the frames yet (every regression error is about
    the velocity's spread), so the thesis's regression ordering is compared on the angle, (cos, sin):
    beta = 100 encodes it worst, as its Table 5.1 row (1.17) is the worst. The AE reconstructs best
    (Table 5.1: 22.00), within 10 % of the thesis's value."""
    _, summary = table_5_1
    rec = {k: float(v["reconstruction"]) for k, v in summary.items()}
    angle = {k: float(v["regression_per_dim"][:2].mean()) for k, v in summary.items()}
    assert min(rec, key=rec.get) == "AE", rec
    assert abs(rec["AE"] / 22.00 - 1) < 0.1, rec["AE"]
    assert max(angle, key=angle.get) == "beta-VAE, beta=100", angle


def test_table_5_1_the_motion_term_puts_the_velocity_into_the_latents(table_5_1):
    """Chapter 5.5's row beyond the thesis, for every stored seed: the velocity read-out RMSE within
    1 rad/s (the velocity's spread is about 4), the regression error within the thesis's VAE's
    (Table 5.1: 0.54; its AE: 0.29), the previous frame drawn where it was (below half the error of
    drawing it at the current angle), and the velocity read better than by the plain AE."""
    data, _ = table_5_1
    velocity_spread = float(data.states("test")[:, -1].std())
    for name in MOTION_VARIANTS:
        for seed in BUDGET.ae_seeds:
            model = stored(autoencoder_recipe(PENDULUM, name, BUDGET, seed))
            found = autoencoder_contents(model, data)
            plain = autoencoder_contents(stored(autoencoder_recipe(PENDULUM, "AE", BUDGET, seed)), data)
            regression = evaluate_variant(model, data)["regression"]
            assert found["readout"][-1] * velocity_spread < 1.0, (seed, found["readout"])
            assert regression < 0.54, (seed, regression)
            assert found["previous"] < 0.5 * found["motion"], (seed, found)
            assert found["readout"][-1] < plain["readout"][-1], (seed, found["readout"], plain["readout"])


def test_fig_5_20_the_joint_model_beats_the_separate_one_for_every_stored_seed():
    _, _, test = joint_data(PENDULUM, BUDGET, progress=False)
    H = min(30, BUDGET.joint_transitions)
    separate = latent_multistep_errors(stored(separate_recipe(PENDULUM, BUDGET)), test, H)["image_sse"]
    for seed in BUDGET.joint_seeds:
        joint = latent_multistep_errors(stored(joint_recipe(PENDULUM, BUDGET, seed)), test, H)["image_sse"]
        assert joint[9] < separate[0], f"seed {seed}: 10-step {joint[9]:.2f} vs separate 1-step {separate[0]:.2f}"
        assert (joint[:10] < separate[:10]).all(), (seed, joint[:10], separate[:10])
        refit = latent_multistep_errors(stored(refit_recipe(PENDULUM, BUDGET, seed)), test, H)["image_sse"]
        assert refit[9] < joint[9], f"seed {seed}: the refit's 10-step error {refit[9]:.2f} vs {joint[9]:.2f}"


@pytest.mark.parametrize("env_id, repeat", [(PENDULUM, 1), (CARTPOLE, 3), ("lgp/Acrobot-v0", 1)])
def test_table_5_3_the_stored_gp_on_physical_states_predicts_one_step(env_id, repeat):
    model = stored(physical_gp_recipe(env_id, BUDGET, repeat))
    test = collect_rollouts(env_id, 5, BUDGET.dynamics_length, seed=2001, action_repeat=repeat, progress=False)
    S, A = test.states[:, :-1].reshape(-1, test.states.shape[-1]), test.actions.reshape(-1, test.actions.shape[-1])
    rmse = model.one_step_rmse(S, A, test.states[:, 1:].reshape(S.shape))
    change = float(np.sqrt(((test.states[:, 1:] - test.states[:, :-1]) ** 2).mean()))
    if env_id not in THESIS_RMSE:       # a system beyond the thesis: well below "no change"
        assert rmse < 0.5 * change, (env_id, rmse, change)
    elif repeat == 1:                   # the thesis's Table 5.3 setting (no action repeat)
        assert rmse < 0.2 * change and rmse < 2 * THESIS_RMSE[env_id], (env_id, rmse, change)
    else:                               # three environment steps at once: at least twice "no change"
        assert rmse < 0.5 * change, (env_id, rmse, change)
