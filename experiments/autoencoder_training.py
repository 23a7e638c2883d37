"""What longer or different training buys the autoencoders of Tables 5.1 and 5.2.

Table 5.1's AE (thesis: regression error 0.29) reads the state (cos theta, sin theta, theta_dot)
off three latents, and Fig. 5.4 shows the velocity separating between epochs 500 and 3000 of the
thesis's training (batch 1024, width 32, 100 rollouts of 75 steps, about 15 M observations seen
by epoch 2000). The book's stored AE (``autoencoder_recipe`` at the budget) differs from it in all
of these at once. This script changes one of them at a time, from the book's AE of the first seed,
and watches during training what the latents hold (``representation.latent_contents``):

- the read-out of the velocity, of the speed |theta_dot| and of the angle (relative RMSE: 1 means
  no better than the dimension's mean);
- the reconstruction error of each frame of o_t = [i_t, i_{t-1}], beside the error of drawing the
  previous frame at the current angle (``metrics.frame_errors``).

The Pendulum runs: the stored AE as it is; batch 64 for five times its epochs; batch 32 with a
learning rate of 3e-3; the thesis's width 32 (batch 64); the thesis's rollouts of 75 steps (batch
64); the stored settings for five times the epochs; and the same with the motion term of
``autoencoders`` (the squared error of the frame difference, weight lambda = 20 as the stored "AE +
motion term" and 100), which chapter 5.5 derives as the way out of the saddle point. Then the
same measures for the stored joint models of Section 5.7 (every joint seed), whose
encoder and decoder were trained with the GP dynamics (read on the same test observations).

Table 5.2 (CartPole) inverts the thesis's ordering at the book's budget: the AE reconstructs worse
than the VAE. The CartPole runs train the AE and the VAE with their stored recipes for three times
the epochs and record the reconstruction error beside that of the mean training image (a model
at that value draws the average scene and nothing that moves).

One seed (the first AE seed) per setting, looked at ten times during its training (once at a
budget of fewer than 20 epochs); each run resumes from its checkpoint in the cache when rerun, and
the weights of every look are kept there, so a rerun measures again without training again.

It writes ``experiments/results/autoencoder_training.json``, which chapter 5.5 renders.

    LGP_BUDGET=cpu python experiments/autoencoder_training.py [--results-dir DIR]
"""
from __future__ import annotations

import numpy as np
import torch

from lgp_minimal import get_device
from lgp_minimal.autoencoders import Autoencoder, train_autoencoder
from lgp_minimal.checkpoint import read_checkpoint, save_checkpoint
from lgp_minimal.data import cache_dir
from lgp_minimal.recipes import (CARTPOLE, PENDULUM, autoencoder_recipe, joint_recipe,
                                 representation_spec, rollouts)
from lgp_minimal.representation import (RepresentationData, autoencoder_contents, latent_contents,
                                         mean_image_error)
from lgp_minimal.results import run_experiment
from lgp_minimal.store import artefact_key
from lgp_minimal.trained_models import get_model


def settings(budget) -> list[tuple[str, str, str, dict]]:
    """(environment, variant, name, changes to the stored model's recipe) per training run."""
    E = budget.ae_epochs
    return [(PENDULUM, "AE", "batch 64, 5x the epochs", {"batch_size": 64, "epochs": 5 * E}),
            (PENDULUM, "AE", "batch 32, lr 3e-3, 3x the epochs", {"batch_size": 32, "lr": 3e-3, "epochs": 3 * E}),
            (PENDULUM, "AE", "width 32 (the thesis's), batch 64, 2x the epochs",
             {"width": 32, "batch_size": 64, "epochs": 2 * E}),
            (PENDULUM, "AE", "rollouts of 75 steps (the thesis's), batch 64, 2x the epochs",
             {"length": 75, "batch_size": 64, "epochs": 2 * E}),
            (PENDULUM, "AE", "5x the epochs", {"epochs": 5 * E}),
            (PENDULUM, "AE", "motion term (lambda 20), 5x the epochs", {"motion": 20.0, "epochs": 5 * E}),
            (PENDULUM, "AE", "motion term (lambda 100), 5x the epochs", {"motion": 100.0, "epochs": 5 * E}),
            (CARTPOLE, "AE", "3x the epochs", {"epochs": 3 * E}),
            (CARTPOLE, "VAE", "3x the epochs", {"epochs": 3 * E})]


def row(env: str, name: str, epoch, seen, found: dict, baseline: float) -> dict:
    r = found["readout"]
    angle = f"angle (cos, sin) {r[-3]:.2f}, {r[-2]:.2f}"
    seen_text = f"{seen} observations seen" if seen is not None else "trained on the joint sequences"
    note = (f"{seen_text}; speed {found['speed']:.2f}; {angle}; reconstruction "
            f"{found['reconstruction']:.1f} (mean image {baseline:.1f}; i_t {found['current']:.1f}, i_t-1 "
            f"{found['previous']:.1f}; i_t-1 drawn at the current angle: {found['motion']:.1f})")
    run = f"{env.split('/')[1].split('-')[0]} {name}"
    label = run + (f", epoch {epoch}" if epoch is not None else "")
    data = {"run": run, "epoch": epoch, "observations_seen": seen, "velocity": r[-1], "speed": found["speed"],
            "cos": r[-3], "sin": r[-2], "mean_image": baseline,
            **{k: found[k] for k in ("reconstruction", "current", "previous", "motion")}}
    return {"quantity": f"{label}: velocity read-out (relative)", "value": float(r[-1]), "note": note, "data": data}


def measure(budget) -> list[dict]:
    device = get_device()
    rows = []
    book_data = {env: RepresentationData(*rollouts(representation_spec(env, budget), progress=False))
                 for env in (PENDULUM, CARTPOLE)}
    baseline = {env: mean_image_error(d) for env, d in book_data.items()}

    def record(env, name, epoch, seen, found):
        rows.append(row(env, name, epoch, seen, found, baseline[env]))
        print(rows[-1]["quantity"], f"{rows[-1]['value']:.3f}", rows[-1]["note"], flush=True)

    for env, variant in ((PENDULUM, "AE"), (PENDULUM, "VAE"), (PENDULUM, "AE + motion term"), (CARTPOLE, "AE"),
                         (CARTPOLE, "VAE")):
        stored = autoencoder_recipe(env, variant, budget, budget.ae_seeds[0])
        c = stored.config
        record(env, f"{variant} of the book (width {c['width']}, batch {c['batch_size']}, {c['epochs']} epochs)",
               None, c["epochs"] * len(book_data[env].observations("train")),
               autoencoder_contents(get_model(stored, device=device, progress=False).model, book_data[env]))
    for env, variant, name, changes in settings(budget):
        c = autoencoder_recipe(env, variant, budget, budget.ae_seeds[0]).config
        run = {**c, **{k: v for k, v in changes.items() if k != "length"}}
        data = book_data[env]
        if "length" in changes:
            data = RepresentationData(*rollouts({**c["data"], "length": changes["length"]}, progress=False))
        # keyed without the epochs, so that a longer run continues a shorter one's checkpoint
        key = artefact_key({"run": {k: v for k, v in run.items() if k != "epochs"}, "length": changes.get("length")})
        path = cache_dir() / "experiments" / "autoencoder_training" / f"{key}.pt"
        train_obs, val_obs = data.observations("train"), data.observations("val")
        looks = max(1, min(10, budget.ae_epochs // 2))            # 10 at cpu, 1 at ci
        for epoch in np.linspace(0, run["epochs"], looks + 1).round().astype(int)[1:].tolist():
            # the weights at each look are kept, so that a rerun measures again without training
            weights = path.with_name(f"{path.stem}-epoch-{epoch}.pt")
            torch.manual_seed(run["seed"])                           # as trained_models.train does
            model = Autoencoder(run["latent_dim"], variational=run["variational"], beta=run["beta"],
                                width=run["width"], motion=run.get("motion", 0.0))
            if not weights.exists():
                train_autoencoder(model, train_obs, val_obs, epochs=epoch, batch_size=run["batch_size"],
                                  lr=run["lr"], seed=run["seed"], checkpoint=path, device=device, progress=False)
                save_checkpoint({"model": read_checkpoint(path)["model"]}, weights)
            model.load_state_dict(read_checkpoint(weights)["model"])
            found = autoencoder_contents(model.eval(), data)
            record(env, f"{variant}, {name}", epoch, epoch * len(train_obs), found)
    for seed in budget.joint_seeds:
        joint = get_model(joint_recipe(PENDULUM, budget, seed), device=device, progress=False).model
        data = book_data[PENDULUM]
        z_train, z_test = (joint.encode(data.observations(split)).numpy() for split in ("train", "test"))
        record(PENDULUM, f"joint model of Section 5.7, seed {seed} (trained with the GP dynamics)", None, None,
               latent_contents(z_train, z_test, data, joint.decode(z_test).numpy()))
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
