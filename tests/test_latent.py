"""Latent GP dynamics from images: the objectives of Section 4.4, the schedule of Eq. (5.7.1), the
latent model and its training (Sections 4.5, 5.7)."""
import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal

from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import GPDynamics
from lgp_minimal.latent_model import LatentGPDynamics
from lgp_minimal.gp import GP, IdentityMean
from lgp_minimal.latent_training import JointConfig, latent_multistep_errors, train_joint
from lgp_minimal.nets import Decoder, Encoder
from lgp_minimal.objectives import (gaussian_entropy, gp_predictive, kl_objective, logistic_lr,
                                    mll_objective)


def tiny_model(probabilistic=False, J=2, A=1, B=6, seed=0):
    torch.manual_seed(seed)
    enc, dec = Encoder(J, probabilistic=probabilistic, width=4), Decoder(J, width=4)
    gpd = GPDynamics(J, A)
    gpd.set_data(torch.randn(5, J), torch.randn(5, A), torch.randn(5, J))
    gpd.gp.set_hyperparameters(lengthscale=1.3, outputscale=0.7, noise=0.05)
    model = LatentGPDynamics(enc, dec, gpd)
    g = torch.Generator().manual_seed(seed)
    obs, nxt = torch.rand(B, 6, 64, 64, generator=g), torch.rand(B, 6, 64, 64, generator=g)
    return model, obs, torch.randn(B, A, generator=g), nxt


def test_logistic_schedule_at_0_E_and_2E():
    eta0, eta_star, E = 1e-5, 0.05, 1000
    assert logistic_lr(0, eta0, eta_star, E) == pytest.approx(eta0)
    assert logistic_lr(E, eta0, eta_star, E) == pytest.approx(eta_star / 2)
    assert logistic_lr(2 * E, eta0, eta_star, E) == pytest.approx(eta_star - eta0)
    assert logistic_lr(10 * E, eta0, eta_star, E) == pytest.approx(eta_star, rel=1e-6)
    values = [logistic_lr(t, eta0, eta_star, E) for t in range(0, 3000, 50)]
    assert all(b > a for a, b in zip(values, values[1:]))                  # increasing
    with pytest.raises(ValueError, match="eta0"):
        logistic_lr(0, 0.1, 0.05, E)
    with pytest.raises(ValueError, match="turn_epoch"):
        logistic_lr(0, eta0, eta_star, 0)


def test_entropy_of_a_diagonal_gaussian_is_eq_4_4_16():
    logvar = torch.randn(4, 3)
    oracle = Normal(torch.zeros(4, 3), (0.5 * logvar).exp()).entropy().sum(-1)
    torch.testing.assert_close(gaussian_entropy(logvar), oracle)
    # Eq. (4.4.16): 1/2 log((2 pi e)^N) + 1/2 sum log sigma_i^2, by hand for one row
    hand = 0.5 * 3 * math.log(2 * math.pi * math.e) + 0.5 * float(logvar[0].sum())
    assert float(gaussian_entropy(logvar)[0]) == pytest.approx(hand, rel=1e-6)


def test_mll_objective_terms_by_hand_and_the_T_over_B_scaling():
    model, obs, actions, nxt = tiny_model()
    B, T = obs.shape[0], 60
    terms = model_terms = mll_objective(model, obs, actions, nxt, n_total=T)
    with torch.no_grad():
        s, s2 = model.encoder(obs), model.encoder(nxt)
        rec = T / B * (-0.5 * (nxt - model.decoder(s2)).square().sum())
        gp = model.gp_dynamics.gp
        ref = GP(torch.cat([s, actions], -1).double(), s2.double(), lengthscale=gp.lengthscale,
                 outputscale=gp.outputscale, noise=gp.noise, mean=IdentityMean(2))
        mll = ref.log_marginal_likelihood()
    torch.testing.assert_close(terms["reconstruction"], rec, rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(terms["mll"], mll, rtol=1e-6, atol=1e-6)
    assert float(terms["entropy"]) == 0.0                                  # Dirac encoder
    doubled = mll_objective(model, obs, actions, nxt, n_total=2 * T)
    torch.testing.assert_close(doubled["reconstruction"], 2 * model_terms["reconstruction"])
    torch.testing.assert_close(doubled["mll"], model_terms["mll"])          # III is not scaled


def test_mll_objective_entropy_for_the_probabilistic_encoder():
    model, obs, actions, nxt = tiny_model(probabilistic=True)
    g = torch.Generator().manual_seed(1)
    terms = mll_objective(model, obs, actions, nxt, n_total=12, generator=g)
    with torch.no_grad():
        _, logvar = model.encoder(nxt)
    torch.testing.assert_close(terms["entropy"], 12 / 6 * gaussian_entropy(logvar).sum())


@pytest.mark.parametrize("objective,probabilistic", [(mll_objective, False), (mll_objective, True),
                                                     (kl_objective, True)])
def test_gradients_reach_encoder_decoder_and_gp(objective, probabilistic):
    model, obs, actions, nxt = tiny_model(probabilistic=probabilistic)
    objective(model, obs, actions, nxt, n_total=30)["loss"].backward()
    for part in (model.encoder, model.decoder, model.gp_dynamics.gp):
        grads = [p.grad for p in part.parameters()]
        assert all(g is not None for g in grads), type(part).__name__
        assert sum(float(g.abs().sum()) for g in grads) > 0, type(part).__name__


def test_gp_predictive_matches_the_gp_class():
    model, *_ = tiny_model(J=3)
    gp = model.gp_dynamics.gp
    x, y, xs = torch.randn(20, 4, dtype=torch.float64), torch.randn(20, 3, dtype=torch.float64), \
        torch.randn(7, 4, dtype=torch.float64)
    mean, var = gp_predictive(gp, x, y, xs)
    ref = GP(x, y, lengthscale=gp.lengthscale, outputscale=gp.outputscale, noise=gp.noise,
             mean=IdentityMean(3))
    m_ref, v_ref = ref.predict(xs, noise=True)
    torch.testing.assert_close(mean.detach(), m_ref.detach())
    torch.testing.assert_close(var.detach(), v_ref.detach())


def test_objectives_reject_bad_batches():
    model, obs, actions, nxt = tiny_model()
    with pytest.raises(ValueError, match="n_total"):
        mll_objective(model, obs, actions, nxt, n_total=2)
    with pytest.raises(ValueError, match="actions"):
        mll_objective(model, obs, actions[:3], nxt, n_total=30)
    with pytest.raises(ValueError, match="probabilistic"):
        kl_objective(model, obs, actions, nxt, n_total=30)


@pytest.fixture(scope="module")
def tiny_sequences():
    r = collect_rollouts("lgp/Pendulum-v0", 6, 8, seed=3, cache=False, progress=False)
    return r.split(4, 2)


def test_a_tiny_joint_run_lowers_the_loss_and_resumes(tiny_sequences, tmp_path):
    train, val = tiny_sequences
    config = JointConfig(epochs=4, batch_size=16, evidence=20, width=4, seed=0)
    model, h = train_joint("lgp/Pendulum-v0", train, val, config, progress=False)
    assert h["loss"].shape == (4,) and h["loss"][-1] < h["loss"][0]
    assert h["best_epoch"] == int(np.argmin(h["val_one_step"])) + 1
    assert model.gp_dynamics.gp.train_x.shape == (20, 4)
    err = latent_multistep_errors(model, val, horizon=5)
    assert err["image_sse"].shape == err["latent_rmse"].shape == (5,)
    ckpt = tmp_path / "joint.pt"
    train_joint("lgp/Pendulum-v0", train, val, config.replace(epochs=2, turn_epoch=4 / 3), progress=False,
                checkpoint=ckpt)
    resumed, h2 = train_joint("lgp/Pendulum-v0", train, val, config, progress=False, checkpoint=ckpt)
    np.testing.assert_allclose(h2["loss"], h["loss"], rtol=1e-6)
    for k, v in model.state_dict().items():
        torch.testing.assert_close(resumed.state_dict()[k], v, rtol=1e-6, atol=1e-7)


def test_a_joint_checkpoint_is_refused_for_other_settings_data_or_warm_start(tiny_sequences, tmp_path):
    from lgp_minimal.autoencoders import Autoencoder

    train, val = tiny_sequences
    config = JointConfig(epochs=1, batch_size=16, evidence=20, width=4, seed=0, turn_epoch=1.0)
    ckpt = tmp_path / "joint.pt"
    train_joint("lgp/Pendulum-v0", train, val, config, progress=False, checkpoint=ckpt)
    other_data = collect_rollouts("lgp/Pendulum-v0", 6, 8, seed=4, cache=False, progress=False).split(4, 2)
    torch.manual_seed(0)
    warm = Autoencoder(3, variational=False, width=4)
    for kwargs, what in (({"config": config.replace(seed=1)}, "config"),
                         ({"config": config.replace(prediction=1.0)}, "config"),
                         ({"config": config.replace(motion=1.0)}, "config"),
                         ({"config": config.replace(turn_epoch=2.0)}, "config"),
                         ({"train": other_data[0]}, "data"),
                         ({"init_from": warm}, "init_from")):
        args = {"train": train, "val": val, "config": config, **kwargs}
        with pytest.raises(ValueError, match=f"other settings \\({what}\\)"):
            train_joint("lgp/Pendulum-v0", progress=False, checkpoint=ckpt, **args)
    with pytest.raises(ValueError, match="prediction term is part of the MLL"):
        config.replace(objective="kl", probabilistic=True, prediction=1.0)
    with pytest.raises(ValueError, match="JointConfig.epochs must be a positive integer"):
        config.replace(epochs=0)
    with pytest.raises(TypeError, match="config must be a JointConfig"):
        train_joint("lgp/Pendulum-v0", train, val, {"epochs": 1}, progress=False)
    ckpt.write_bytes(b"PK\x03\x04 not a checkpoint")
    with pytest.raises(ValueError, match="joint.pt is damaged or not a torch file.*delete it"):
        train_joint("lgp/Pendulum-v0", train, val, config, progress=False, checkpoint=ckpt)


def test_prediction_term_decodes_the_gp_prediction_of_the_second_half():
    model, obs, actions, nxt = tiny_model(B=8)
    T = 40
    plain = mll_objective(model, obs, actions, nxt, n_total=T)
    assert float(plain["prediction"]) == 0.0
    terms = mll_objective(model, obs, actions, nxt, n_total=T, prediction=0.5)
    with torch.no_grad():
        s, s2 = model.encoder(obs), model.encoder(nxt)
        x = torch.cat([s, actions], -1).double()
        mean, _ = gp_predictive(model.gp_dynamics.gp, x[:4], s2[:4].double(), x[4:])
        hand = T / 4 * (-0.5 * (nxt[4:] - model.decoder(mean.float())).square().sum())
    torch.testing.assert_close(terms["prediction"], hand, rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(terms["loss"] - plain["loss"], -0.5 * hand.double() / T, rtol=1e-4, atol=1e-6)
    terms["loss"].backward()
    assert all(p.grad is not None for p in model.encoder.parameters())


def test_motion_term_of_the_joint_objective_by_hand_and_the_keys_without_it():
    """-lambda T/B sum ||(x_t - x_{t-1}) - (i_t - i_{t-1})||^2 of the reconstruction x = dec(s_t),
    computed in numpy from the decoder's output; off, a joint recipe's settings (and key) are the
    ones it had before the term existed."""
    model, obs, actions, nxt = tiny_model(B=8)
    T = 40
    plain = mll_objective(model, obs, actions, nxt, n_total=T)
    terms = mll_objective(model, obs, actions, nxt, n_total=T, motion=20.0)
    with torch.no_grad():
        x = model.decoder(model.encoder(nxt)).numpy().astype(np.float64)
    o = nxt.numpy().astype(np.float64)
    hand = T / 8 * (((x[:, :3] - x[:, 3:]) - (o[:, :3] - o[:, 3:])) ** 2).sum()
    np.testing.assert_allclose(float(terms["motion"]), hand, rtol=1e-4)
    assert float(plain["motion"]) == 0.0
    torch.testing.assert_close(terms["reconstruction"], plain["reconstruction"])
    torch.testing.assert_close(terms["loss"] - plain["loss"], torch.tensor(20.0 * hand / T, dtype=torch.float64),
                               rtol=1e-4, atol=1e-6)
    terms["loss"].backward()
    assert all(p.grad is not None for p in model.decoder.parameters())

    from lgp_minimal.budget import get_budget
    from lgp_minimal.recipes import CARTPOLE, joint_recipe

    config = JointConfig(epochs=1, batch_size=16, evidence=20, width=4)
    assert "motion" not in config.fields() and config.replace(motion=5.0).fields()["motion"] == 5.0
    assert joint_recipe(CARTPOLE, get_budget("cpu"), 1).key == "c62e372e0ce5f577"   # the stored model's
    for bad in (-1.0, float("nan"), True):
        with pytest.raises(ValueError, match="JointConfig.motion must be a finite number >= 0"):
            config.replace(motion=bad)
    with pytest.raises(ValueError, match="motion term is part of the MLL"):
        config.replace(objective="kl", probabilistic=True, motion=1.0)


def test_encode_rollouts_encodes_the_observations_before_each_action(tiny_sequences):
    train, _ = tiny_sequences
    model = tiny_model()[0]
    z = model.encode_rollouts(train)
    n, T = train.actions.shape[:2]
    assert z.shape == (n * T, model.latent_dim)
    torch.testing.assert_close(z[T + 2], model.encode(torch.from_numpy(train.observations[1, 2][None]))[0])


def test_multistep_term_propagates_the_gp_mean_and_scores_images_and_encodings_by_hand():
    """Chapter 6's k-step term: s^_0 = enc(o_t), s^_j = m(s^_{j-1}, a), the decoded s^_j against
    o_{t+j} and the encodings against the GP predictive, each the mean over j of a sum scaled to T."""
    from lgp_minimal.objectives import multistep_log_likelihood

    model, obs, actions, nxt = tiny_model(B=8)
    T, W, k = 40, 3, 2
    g = torch.Generator().manual_seed(3)
    win_obs, win_act = torch.rand(W, k + 1, 6, 64, 64, generator=g), torch.randn(W, k, 1, generator=g)
    plain = mll_objective(model, obs, actions, nxt, n_total=T)
    terms = mll_objective(model, obs, actions, nxt, n_total=T, windows=(win_obs, win_act), multistep=0.5)
    gp = model.gp_dynamics.gp
    with torch.no_grad():
        x_ev = torch.cat([model.encoder(obs), actions], -1).double()
        y_ev = model.encoder(nxt).double()
        enc = model.encoder(win_obs.flatten(0, 1)).reshape(W, k + 1, -1).double()
        state, image, latent = enc[:, 0], 0.0, 0.0
        for j in range(k):
            mean, var = gp_predictive(gp, x_ev, y_ev, torch.cat([state, win_act[:, j].double()], -1))
            latent += Normal(mean, var.sqrt()).log_prob(enc[:, j + 1]).sum() + 0.5 * math.log(2 * math.pi) * mean.numel()
            image += -0.5 * (win_obs[:, j + 1] - model.decoder(mean.float())).square().sum()
            state = mean
    scale = T / (W * k)
    torch.testing.assert_close(terms["multistep_image"], scale * image.double(), rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(terms["multistep_latent"], scale * latent, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(terms["loss"] - plain["loss"], -0.5 * (scale * image.double() + scale * latent) / T,
                               rtol=1e-4, atol=1e-6)
    terms["loss"].backward()
    assert all(p.grad is not None for p in model.encoder.parameters())
    assert gp.raw_lengthscale.grad is not None and float(plain["multistep_image"]) == 0.0
    with pytest.raises(ValueError, match="multistep > 0 needs windows"):
        mll_objective(model, obs, actions, nxt, n_total=T, multistep=1.0)
    with pytest.raises(ValueError, match="actions \\(W, k, A\\)"):
        multistep_log_likelihood(model, x_ev, y_ev, win_obs, win_act[:, :1], T)


def test_reward_term_trains_the_reward_model_with_the_encoder():
    from lgp_minimal.nets import RewardMLP

    model, obs, actions, nxt = tiny_model(B=8)
    T = 40
    rewards = torch.linspace(0, 1, 8)
    with pytest.raises(ValueError, match="reward > 0 needs the batch's rewards and a model with a reward_model"):
        mll_objective(model, obs, actions, nxt, n_total=T, rewards=rewards, reward=2.0)
    torch.manual_seed(0)
    model.reward_model = RewardMLP(2, 1, 16)
    plain = mll_objective(model, obs, actions, nxt, n_total=T)
    terms = mll_objective(model, obs, actions, nxt, n_total=T, rewards=rewards, reward=2.0)
    with torch.no_grad():
        hand = T / 8 * -0.5 * (rewards - model.reward_model(model.encoder(obs), actions)).square().sum()
    torch.testing.assert_close(terms["reward"], hand)
    torch.testing.assert_close(terms["loss"] - plain["loss"], -2.0 * hand.double() / T, rtol=1e-5, atol=1e-7)
    terms["loss"].backward()
    assert all(p.grad is not None for p in model.encoder.parameters())
    assert all(p.grad is not None for p in model.reward_model.parameters())
    with pytest.raises(ValueError, match="reward model takes states of size 3"):
        LatentGPDynamics(model.encoder, model.decoder, model.gp_dynamics, RewardMLP(3, 1, 4))


def test_a_joint_run_with_both_chapter_6_terms_warm_starts_a_whole_model(tiny_sequences):
    train, val = tiny_sequences
    config = JointConfig(epochs=2, batch_size=16, evidence=20, width=4, seed=0, multistep=3, reward=1.0)
    assert config.fields()["multistep"] == 3 and "multistep" not in config.replace(multistep=0, reward=0.0).fields()
    assert "multistep_weight" not in config.fields() and "reward" not in JointConfig(1, 8, 4, 4).fields()
    model, h = train_joint("lgp/Pendulum-v0", train, val, config, progress=False)
    assert model.reward_model is not None and np.isfinite(h["loss"]).all()
    # a later round starts from the whole model: networks, reward model and GP hyperparameters
    again, _ = train_joint("lgp/Pendulum-v0", train, val, config.replace(epochs=1, gp_lr=(1e-12, 2e-12)),
                           init_from=model, progress=False)
    torch.testing.assert_close(again.require_gp().lengthscale, model.require_gp().lengthscale, rtol=1e-6, atol=0)
    for bad, match in (({"multistep": -1}, "multistep must be an integer >= 0"),
                       ({"reward": float("nan")}, "reward must be a finite number >= 0"),
                       ({"multistep": 2, "inducing": 4}, "part of the exact GP's MLL objective"),
                       ({"multistep_weight": 0.0}, "multistep_weight must be a finite number > 0")):
        with pytest.raises(ValueError, match=match):
            config.replace(**bad)
    with pytest.raises(ValueError, match="must not exceed the sequences' length"):
        train_joint("lgp/Pendulum-v0", train, val, config.replace(multistep=train.length + 1), progress=False)
