"""Networks of Fig. 5.3, the AE / VAE / beta-VAE objectives, their training and the Section 5.3
metrics for representations."""
import numpy as np
import pytest
import torch
from torch.distributions import Normal

from lgp_minimal.autoencoders import (Autoencoder, bce, encode, evaluate_loss, gaussian_kl,
                                      reconstruct, reparametrize, train_autoencoder)
from lgp_minimal.metrics import reconstruction_error, svr_regression_error
from lgp_minimal.nets import Decoder, Encoder


def blobs(n, seed=0):
    """Observations with a bright square whose position is the 'state' (n, 6, 64, 64)."""
    g = np.random.default_rng(seed)
    obs = np.full((n, 6, 64, 64), 0.05, np.float32)
    pos = g.integers(0, 48, size=(n, 2))
    for i, (r, c) in enumerate(pos):
        obs[i, :, r:r + 16, c:c + 16] = 0.95
    return torch.from_numpy(obs), pos.astype(float)


@pytest.mark.parametrize("width", [32, 16])
def test_network_shapes_and_ranges(width):
    x = torch.rand(5, 6, 64, 64)
    mean, logvar = Encoder(3, width=width)(x)
    assert mean.shape == logvar.shape == (5, 3)
    dirac = Encoder(5, probabilistic=False, width=width)(x)
    assert torch.is_tensor(dirac) and dirac.shape == (5, 5)
    dec = Decoder(3, width=width)
    out = dec(mean)
    assert out.shape == (5, 6, 64, 64) and bool(((out > 0) & (out < 1)).all())
    torch.testing.assert_close(torch.sigmoid(dec.logits(mean)), out)


def test_the_thesis_width_has_the_world_models_bottleneck():
    enc = Encoder(3)
    assert enc.mean.in_features == 1024 and Decoder(3).linear.out_features == 1024
    assert [m.out_channels for m in enc.features if isinstance(m, torch.nn.Conv2d)] == [32, 64, 128, 256]


def test_finite_check_finds_one_bad_value_and_accepts_an_overflowing_sum():
    from lgp_minimal.linalg import all_finite
    from lgp_minimal.nets import check_observations
    obs = torch.rand(3, 6, 64, 64)
    assert all_finite(obs)
    for bad in (float("nan"), float("inf"), -float("inf")):
        spoiled = obs.clone()
        spoiled[2, 5, 63, 0] = bad
        assert not all_finite(spoiled)
        with pytest.raises(ValueError, match="NaN or inf"):
            check_observations(spoiled, "obs")
    huge = torch.full((2, 6, 64, 64), 3e38)      # finite values whose float32 sum overflows
    assert not torch.isfinite(huge.sum()) and all_finite(huge)
    assert check_observations(huge) is huge


def test_bad_inputs_name_the_argument():
    with pytest.raises(ValueError, match=r"\(B, 6, 64, 64\)"):
        Encoder(3)(torch.rand(2, 3, 64, 64))
    with pytest.raises(ValueError, match="NaN"):
        Encoder(3)(torch.full((1, 6, 64, 64), float("nan")))
    with pytest.raises(ValueError, match="uint8"):
        Encoder(3)(torch.zeros((1, 6, 64, 64), dtype=torch.uint8))
    with pytest.raises(ValueError, match=r"\(B, 3\)"):
        Decoder(3)(torch.zeros(2, 4))
    with pytest.raises(ValueError, match="latent_dim"):
        Encoder(0)
    with pytest.raises(ValueError, match="beta"):
        Autoencoder(3, beta=-1.0)


def test_kl_matches_torch_distributions():
    mean, logvar = torch.randn(7, 4), torch.randn(7, 4)
    q, p = Normal(mean, (0.5 * logvar).exp()), Normal(torch.zeros(4), torch.ones(4))
    oracle = torch.distributions.kl_divergence(q, p).sum(-1)
    torch.testing.assert_close(gaussian_kl(mean, logvar), oracle)
    assert float(gaussian_kl(torch.zeros(1, 3), torch.zeros(1, 3))) == 0.0


def test_reparametrisation_samples_the_right_gaussian_and_passes_gradients():
    mean = torch.tensor([1.0, -2.0], requires_grad=True)
    logvar = torch.tensor([0.0, np.log(0.25)], dtype=torch.float32, requires_grad=True)
    z = reparametrize(mean.expand(200_000, 2), logvar.expand(200_000, 2),
                      torch.Generator().manual_seed(1))
    np.testing.assert_allclose(z.mean(0).detach(), [1.0, -2.0], atol=0.01)
    np.testing.assert_allclose(z.std(0).detach(), [1.0, 0.5], rtol=0.01)
    z.sum().backward()
    assert mean.grad is not None and logvar.grad is not None and bool((logvar.grad != 0).all())


def test_bce_is_the_summed_binary_cross_entropy():
    logits, target = torch.randn(3, 6, 64, 64), torch.rand(3, 6, 64, 64)
    p = torch.sigmoid(logits)
    hand = -(target * p.log() + (1 - target) * (1 - p).log()).flatten(1).sum(-1)
    torch.testing.assert_close(bce(logits, target), hand, rtol=1e-4, atol=1e-2)


def test_vae_loss_is_an_unbiased_single_sample_elbo():
    """Mean of the one-sample loss over many noise draws = a Monte-Carlo -ELBO from
    torch.distributions (Eq. 3.2.11: E_q[-log p(o | z)] + E_q[log q(z | o) - log p(z)])."""
    model = Autoencoder(3, variational=True, beta=1.0, width=4)
    obs = torch.rand(2, 6, 64, 64)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        ours = torch.stack([model.losses(obs, g)["loss"] for _ in range(400)]).mean(0)
        mean, logvar = model.encoder(obs)
        q = Normal(mean, (0.5 * logvar).exp())
        z = q.sample((400,))                                                   # (400, 2, 3)
        p_o = model.decoder(z.reshape(-1, 3)).reshape(400, 2, -1).clamp(1e-7, 1 - 1e-7)
        o = obs.reshape(1, 2, -1)
        log_lik = (o * p_o.log() + (1 - o) * (1 - p_o).log()).sum(-1)
        log_ratio = q.log_prob(z).sum(-1) - Normal(0.0, 1.0).log_prob(z).sum(-1)
        mc = (-log_lik + log_ratio).mean(0)
    torch.testing.assert_close(ours, mc, rtol=2e-3, atol=0.0)


def test_beta_weights_the_kl_and_the_ae_is_deterministic():
    obs = torch.rand(3, 6, 64, 64)
    for beta in (0.0, 0.1, 10.0):
        m = Autoencoder(3, beta=beta, width=4)
        t = m.losses(obs, torch.Generator().manual_seed(0))
        torch.testing.assert_close(t["loss"], t["reconstruction"] + beta * t["kl"])
    ae = Autoencoder(3, variational=False, width=4)
    a, b = ae.losses(obs)["loss"], ae.losses(obs)["loss"]
    torch.testing.assert_close(a, b)
    assert float(ae.losses(obs)["kl"].abs().sum()) == 0.0 and ae.name == "AE"


def test_motion_term_is_the_squared_error_of_the_frame_difference():
    """loss = BCE + beta KL + lambda ||(x_t - x_{t-1}) - (i_t - i_{t-1})||^2, computed by hand in
    numpy from the decoder's output; lambda = 0 is the thesis's loss, name and settings unchanged."""
    obs = torch.rand(3, 6, 64, 64)
    for variational in (False, True):
        torch.manual_seed(0)
        plain = Autoencoder(3, variational=variational, width=4)
        torch.manual_seed(0)
        moving = Autoencoder(3, variational=variational, width=4, motion=20.0)
        a = plain.losses(obs, torch.Generator().manual_seed(0))
        b = moving.losses(obs, torch.Generator().manual_seed(0))
        torch.testing.assert_close(a["reconstruction"], b["reconstruction"])
        x = moving.decoder(moving.encode(obs) if not variational else
                           reparametrize(*moving.encoder(obs), torch.Generator().manual_seed(0)))
        x, o = x.detach().numpy().astype(np.float64), obs.numpy().astype(np.float64)
        hand = (((x[:, :3] - x[:, 3:]) - (o[:, :3] - o[:, 3:])) ** 2).reshape(3, -1).sum(1)
        np.testing.assert_allclose(b["motion"].detach().numpy(), hand, rtol=1e-4)
        torch.testing.assert_close(b["loss"], a["loss"] + 20.0 * b["motion"])
        assert float(a["motion"].abs().sum()) == 0.0
        assert moving.name == plain.name + " + motion term"
        assert moving.settings == {**plain.settings, "name": moving.name, "motion": 20.0}
        assert "motion" not in plain.settings
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="motion must be a finite number >= 0"):
            Autoencoder(3, motion=bad)


def test_motion_term_recipes_keep_the_thesis_recipes_keys():
    from lgp_minimal.budget import get_budget
    from lgp_minimal.recipes import MOTION_WEIGHT, PENDULUM, autoencoder_recipe
    budget = get_budget("cpu")
    plain = autoencoder_recipe(PENDULUM, "AE", budget, 1)
    moving = autoencoder_recipe(PENDULUM, "AE + motion term", budget, 1)
    assert "motion" not in plain.config and moving.config["motion"] == MOTION_WEIGHT
    assert moving.config["epochs"] == budget.ae_motion_epochs and moving.key != plain.key
    assert plain.key == "54a574b39d1ce5a8"                # the stored model's, from before the term
    with pytest.raises(ValueError, match="unknown variant"):
        autoencoder_recipe(PENDULUM, "AE + motion", budget, 1)


def test_gradients_reach_encoder_and_decoder():
    m = Autoencoder(3, width=4)
    m.losses(torch.rand(2, 6, 64, 64))["loss"].mean().backward()
    for name, p in m.named_parameters():
        assert p.grad is not None and float(p.grad.abs().sum()) > 0, name


def test_training_lowers_the_loss_and_keeps_the_best_epoch():
    obs, _ = blobs(96)
    m = Autoencoder(2, variational=False, width=4)
    before = evaluate_loss(m, obs[64:])["loss"]
    h = train_autoencoder(m, obs[:64], obs[64:], epochs=6, batch_size=16, lr=3e-3, progress=False)
    assert h["val_loss"].shape == (6,) and h["train_loss"][-1] < h["train_loss"][0]
    assert h["best_val_loss"] < before
    assert h["best_epoch"] == int(np.argmin(h["val_loss"])) + 1
    np.testing.assert_allclose(evaluate_loss(m, obs[64:])["loss"], h["best_val_loss"], rtol=1e-5)
    assert encode(m, obs[:5]).shape == (5, 2) and reconstruct(m, obs[:5]).shape == (5, 6, 64, 64)


def test_checkpoint_resume_equals_an_uninterrupted_run(tmp_path):
    obs, _ = blobs(48)
    torch.manual_seed(3)
    a = Autoencoder(2, beta=0.5, width=4)
    b = Autoencoder(2, beta=0.5, width=4)
    b.load_state_dict(a.state_dict())
    kw = dict(batch_size=16, seed=7, progress=False)
    ha = train_autoencoder(a, obs[:32], obs[32:], epochs=4, snapshot_epochs=(2,), **kw)
    ckpt = tmp_path / "vae.pt"
    train_autoencoder(b, obs[:32], obs[32:], epochs=2, checkpoint=ckpt, snapshot_epochs=(2,), **kw)
    c = Autoencoder(2, beta=0.5, width=4)                        # a fresh process, say
    hc = train_autoencoder(c, obs[:32], obs[32:], epochs=4, checkpoint=ckpt, snapshot_epochs=(2,), **kw)
    for k, v in a.state_dict().items():
        torch.testing.assert_close(c.state_dict()[k], v, rtol=0, atol=0)
    np.testing.assert_array_equal(ha["val_loss"], hc["val_loss"])
    assert ha["best_epoch"] == hc["best_epoch"] and set(hc["snapshots"]) == {2}
    again = train_autoencoder(Autoencoder(2, beta=0.5, width=4), obs[:32], obs[32:], epochs=4,
                              checkpoint=ckpt, **kw)                 # complete: returns at once
    np.testing.assert_array_equal(again["val_loss"], ha["val_loss"])
    with pytest.raises(ValueError, match="other settings"):
        train_autoencoder(Autoencoder(2, beta=0.5, width=4), obs[:32], obs[32:], epochs=4,
                          checkpoint=ckpt, batch_size=8, seed=7, progress=False)


def test_training_arguments_are_checked():
    obs, _ = blobs(4)
    m = Autoencoder(2, width=4)
    with pytest.raises(ValueError, match="epochs"):
        train_autoencoder(m, obs, obs, epochs=0, batch_size=2)
    with pytest.raises(ValueError, match="lr"):
        train_autoencoder(m, obs, obs, epochs=1, batch_size=2, lr=-1.0)
    with pytest.raises(ValueError, match="val_obs"):
        train_autoencoder(m, obs, obs[:, :3], epochs=1, batch_size=2)


def test_reconstruction_error_is_the_per_observation_pixel_sum():
    a, b = np.zeros((2, 6, 64, 64)), np.zeros((2, 6, 64, 64))
    b[0, 0, :10, :10] = 0.5                                     # 100 pixels * 0.25 = 25
    assert reconstruction_error(a, b) == pytest.approx(12.5)


def test_svr_error_small_for_informative_latents_large_for_noise():
    g = np.random.default_rng(0)
    theta, thdot = g.uniform(-np.pi, np.pi, 1200), g.uniform(-3, 3, 1200)
    states = np.stack([np.cos(theta), np.sin(theta), thdot], 1)
    informative = np.stack([10 * np.cos(theta) + thdot, 10 * np.sin(theta), 0.1 * thdot], 1)
    noise = g.standard_normal((1200, 3))
    good = svr_regression_error(informative[:800], states[:800], informative[800:], states[800:])
    bad = svr_regression_error(noise[:800], states[:800], noise[800:], states[800:])
    assert good < 0.12 and bad > 0.9 * states[800:].std(0).mean()
    with pytest.raises(ValueError, match="NaN"):
        svr_regression_error(np.full((4, 3), np.nan), states[:4], noise[:4], states[:4])
    with pytest.raises(ValueError, match="shapes do not match"):
        svr_regression_error(noise[:5], states[:4], noise[:4], states[:4])


def test_representation_variants_train_cache_and_evaluate(tmp_path, monkeypatch):
    from lgp_minimal import get_budget
    from lgp_minimal.recipes import autoencoder_recipe, representation_data
    from lgp_minimal.trained_models import checkpoint_file, get_model
    from lgp_minimal.representation import VARIANTS, evaluate_variant

    monkeypatch.setenv("LGP_CACHE", str(tmp_path))
    monkeypatch.setenv("LGP_STORE", str(tmp_path / "empty-store"))
    budget = get_budget("ci").replace(train_rollouts=3, val_rollouts=2, test_rollouts=2,
                                      rollout_length=10, ae_epochs=1)
    data = representation_data("lgp/Pendulum-v0", budget, progress=False)
    assert data.observations("train").shape == (33, 6, 64, 64) and data.states("test").shape == (22, 3)
    recipe = autoencoder_recipe("lgp/Pendulum-v0", "AE", budget, seed=0)
    got = get_model(recipe, progress=False)
    path = checkpoint_file(recipe)
    assert got.source == "trained" and path.exists() and path.is_relative_to(tmp_path)
    assert not got.model.variational
    again = get_model(recipe, progress=False)
    assert again.source == "cache"
    for k, v in got.model.state_dict().items():
        torch.testing.assert_close(again.model.state_dict()[k], v, rtol=0, atol=0)   # reused, not retrained
    result = evaluate_variant(got.model, data)
    assert set(result) == {"reconstruction", "regression", "regression_per_dim"}
    assert result["regression_per_dim"].shape == (3,)
    assert list(VARIANTS)[-1] == "AE" and VARIANTS["beta-VAE, beta=100"] == (True, 100.0)
    with pytest.raises(ValueError, match="unknown variant"):
        autoencoder_recipe("lgp/Pendulum-v0", "VQ-VAE", budget, seed=0)


def test_an_autoencoder_checkpoint_is_refused_for_another_network_or_other_data(tmp_path):
    obs, _ = blobs(24)
    obs_train, obs_val = obs[:16], obs[16:]
    ckpt = tmp_path / "vae.pt"
    torch.manual_seed(0)
    train_autoencoder(Autoencoder(3, variational=True, beta=1.0, width=4), obs_train, obs_val, epochs=1,
                      batch_size=8, checkpoint=ckpt, progress=False)
    for model, data, what in ((Autoencoder(3, variational=True, beta=10.0, width=4), obs_train, "network"),
                              (Autoencoder(3, variational=False, width=4), obs_train, "network"),
                              (Autoencoder(3, variational=True, beta=1.0, width=8), obs_train, "network"),
                              (Autoencoder(3, variational=True, beta=1.0, width=4), obs_train[:-1], "data")):
        with pytest.raises(ValueError, match=f"other settings \\({what}\\)"):
            train_autoencoder(model, data, obs_val, epochs=1, batch_size=8, checkpoint=ckpt, progress=False)


def test_frame_errors_tell_a_previous_frame_drawn_at_the_current_angle():
    from lgp_minimal.metrics import frame_errors
    from lgp_minimal.rendering import render_pendulum

    theta = np.linspace(0.0, 2.0, 5)
    now, before = render_pendulum(theta), render_pendulum(theta - 0.3)          # rods 0.3 rad apart
    obs = np.concatenate([now, before], -1).transpose(0, 3, 1, 2) / 255.0       # (5, 6, 64, 64)
    exact = frame_errors(obs, obs)
    assert exact["current"] == exact["previous"] == 0.0
    blind = obs.copy()
    blind[:, 3:] = obs[:, :3]                                 # both frames drawn at the current angle
    got = frame_errors(blind, obs)
    assert got["current"] == 0.0
    assert got["previous"] == pytest.approx(got["motion"]) and got["motion"] > 10
    assert got["motion"] == pytest.approx(reconstruction_error(obs[:, 3:], obs[:, :3]))
    with pytest.raises(ValueError, match=r"\(B, 6, H, W\)"):
        frame_errors(obs[:, :3], obs[:, :3])


def test_latent_contents_separates_the_velocity_from_the_speed(tmp_path, monkeypatch):
    """Latents that hold (cos, sin, theta_dot) read the velocity off; latents that hold only its
    size |theta_dot| (what a decoder that blurs both frames alike can use) read the speed and not
    the velocity."""
    from lgp_minimal.data import collect_rollouts
    from lgp_minimal.representation import RepresentationData, latent_contents

    monkeypatch.setenv("LGP_CACHE", str(tmp_path))
    data = RepresentationData(*collect_rollouts("lgp/Pendulum-v0", 40, 20, seed=3, progress=False).split(30, 2, 8))
    s_train, s_test = data.states("train"), data.states("test")
    full = latent_contents(s_train, s_test, data)
    assert full["readout"].shape == (3,) and full["readout"].max() < 0.15 and full["speed"] < 0.35
    blind = lambda s: np.concatenate([s[:, :2], np.abs(s[:, 2:])], 1)
    speed_only = latent_contents(blind(s_train), blind(s_test), data)
    assert speed_only["readout"][2] > 0.8 and speed_only["speed"] < 0.35
    assert speed_only["readout"][:2].max() < 0.15
    with_frames = latent_contents(s_train, s_test, data, data.observations("test").numpy())
    assert with_frames["reconstruction"] == 0.0 and with_frames["current"] == 0.0
    assert with_frames["motion"] > 0
