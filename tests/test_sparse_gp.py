"""The sparse GP (SGPR's collapsed bound, SVGP's minibatch bound) against the exact GP, a dense
numpy transliteration of the bound and the predictive, Monte-Carlo moments, and the seam that
lets GP dynamics and the joint model use it."""
import copy
import math

import numpy as np
import pytest
import torch

from lgp_minimal import GP, IdentityMean
from lgp_minimal.dynamics import GPDynamics, transitions
from lgp_minimal.latent_training import JointConfig
from lgp_minimal.moment_matching import moment_matching
from lgp_minimal.sparse_gp import SparseGP, SparsePosterior, kmeans
from lgp_minimal.testing import assert_moments_match, random_belief, random_gp

DT = torch.float64


def data(seed=0, N=60, D=3, E=2):
    g = torch.Generator().manual_seed(seed)
    X = 2 * torch.randn(N, D, generator=g, dtype=DT)
    Y = torch.stack([torch.sin(X @ torch.randn(D, generator=g, dtype=DT)) for _ in range(E)], -1)
    Y = Y + 0.1 * torch.randn(N, E, generator=g, dtype=DT)
    hyper = dict(lengthscale=torch.rand(E, D, generator=g, dtype=DT) + 0.8,
                 outputscale=torch.rand(E, generator=g, dtype=DT) + 0.5,
                 noise=0.02 + 0.02 * torch.rand(E, generator=g, dtype=DT))
    return X, Y, hyper


def numpy_bound_and_mean(X, Y, Z, ls, sf2, sn2, jitter, x_star):
    """Titsias (2009) written densely: log N(y | 0, Q + s I) - tr(K - Q) / (2 s), and the
    predictive mean K_*u (K_uu + K_uf K_fu / s)^-1 K_uf y / s, for one output."""
    def k(a, b):
        d = (a[:, None, :] - b[None, :, :]) / ls
        return sf2 * np.exp(-0.5 * (d ** 2).sum(-1))
    Kuu = k(Z, Z) + jitter * sf2 * np.eye(len(Z))
    Kuf = k(Z, X)
    Q = Kuf.T @ np.linalg.solve(Kuu, Kuf)
    C = Q + sn2 * np.eye(len(X))
    sign, logdet = np.linalg.slogdet(C)
    assert sign > 0
    log_normal = -0.5 * (Y @ np.linalg.solve(C, Y) + logdet + len(X) * math.log(2 * math.pi))
    bound = log_normal - (len(X) * sf2 - np.trace(Q)) / (2 * sn2)
    Sigma = np.linalg.inv(Kuu + Kuf @ Kuf.T / sn2)
    mean = k(x_star, Z) @ Sigma @ Kuf @ Y / sn2
    return bound, mean


def test_bound_and_predictive_mean_equal_a_dense_numpy_transliteration():
    X, Y, hyper = data()
    sgp = SparseGP(X, Y, 12, **hyper)
    x_star = torch.randn(9, 3, dtype=DT)
    with torch.no_grad():
        bound = sgp.log_marginal_likelihood()
        mean = sgp.predict(x_star)[0]
    for e in range(2):
        ref_bound, ref_mean = numpy_bound_and_mean(
            X.numpy(), Y[:, e].numpy(), sgp.inducing_x.detach().numpy(), sgp.lengthscale[e].detach().numpy(),
            float(sgp.outputscale[e].detach()), float(sgp.noise[e].detach()), sgp.jitter, x_star.numpy())
        np.testing.assert_allclose(float(bound[e]), ref_bound, rtol=1e-9)
        np.testing.assert_allclose(mean[:, e].numpy(), ref_mean, rtol=1e-7, atol=1e-9)
    terms = sgp.bound_terms()
    assert set(terms) == {"data_fit", "complexity", "constant", "trace"}
    assert bool((terms["trace"] <= 0).all())              # tr(K - Q) >= 0: the bound is below


def test_with_the_data_as_inducing_inputs_it_is_the_exact_gp():
    X, Y, hyper = data(1, N=30)
    exact = GP(X, Y, mean=IdentityMean(2), **hyper)
    sparse = SparseGP(X, Y, X, mean=IdentityMean(2), jitter=0.0, **hyper)
    x_star = torch.randn(7, 3, dtype=DT)
    with torch.no_grad():
        torch.testing.assert_close(sparse.log_marginal_likelihood(), exact.log_marginal_likelihood(),
                                   rtol=1e-10, atol=1e-9)
        assert float(sparse.bound_terms()["trace"].abs().max()) < 1e-9
        for full in (False, True):
            for a, b in zip(sparse.predict(x_star, full_cov=full), exact.predict(x_star, full_cov=full)):
                torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-11)
        torch.testing.assert_close(sparse.predict_mean(x_star), exact.predict_mean(x_star), rtol=1e-9, atol=1e-11)
        m, cov = random_belief(0, 3, 3)
        for a, b in zip(moment_matching(sparse, m, cov), moment_matching(exact, m, cov)):
            torch.testing.assert_close(a, b, rtol=1e-8, atol=1e-10)


def test_the_bound_is_below_the_exact_mll_and_rises_with_m():
    X, Y, hyper = data(2, N=80)
    exact = float(GP(X, Y, **hyper).log_marginal_likelihood().sum().detach())
    bounds = [float(SparseGP(X, Y, X[:m], **hyper).log_marginal_likelihood().sum().detach()) for m in (5, 20, 80)]
    assert bounds[0] < bounds[1] < bounds[2] <= exact + 1e-6


def test_gradients_of_the_bound_by_finite_differences():
    X, Y, hyper = data(3, N=15, D=2, E=1)
    sgp = SparseGP(X, Y, 5, **hyper)
    params = [sgp.raw_lengthscale, sgp.raw_outputscale, sgp.raw_noise, sgp.inducing_x]
    values = [p.detach().clone() for p in params]

    def bound(*ps):
        with torch.no_grad():
            for p, v in zip(params, ps):
                p.copy_(v)
        return sgp.log_marginal_likelihood().sum()
    grads = torch.autograd.grad(bound(*values), params)
    for i, (p, g) in enumerate(zip(values, grads)):
        for j in range(min(3, p.numel())):
            h = 1e-6
            up = [v.clone() for v in values]; up[i].view(-1)[j] += h
            down = [v.clone() for v in values]; down[i].view(-1)[j] -= h
            fd = (float(bound(*up).detach()) - float(bound(*down).detach())) / (2 * h)
            assert abs(fd - float(g.view(-1)[j])) < 1e-5 * max(1.0, abs(fd)), (i, j, fd, float(g.view(-1)[j]))


def test_svgp_bound_at_the_optimal_q_is_the_collapsed_bound_and_minibatches_are_unbiased():
    X, Y, hyper = data(4, N=48)
    sgp = SparseGP(X, Y, 10, mean=IdentityMean(2), **hyper)
    with torch.no_grad():
        q_prior = sgp.elbo(X, Y, 48)                        # q(v) = N(0, I): below the optimum
        sgp.set_optimal_variational()
        full = sgp.elbo(X, Y, 48)
        torch.testing.assert_close(full, sgp.log_marginal_likelihood(), rtol=1e-10, atol=1e-8)
        assert bool((q_prior < full).all())
        batches = torch.stack([sgp.elbo(X[i:i + 12], Y[i:i + 12], 48) for i in range(0, 48, 12)])
        torch.testing.assert_close(batches.mean(0), full, rtol=1e-10, atol=1e-8)
        p_opt, p_q = sgp.posterior(), sgp.variational_posterior()
    assert isinstance(p_opt, SparsePosterior)
    with torch.no_grad():
        torch.testing.assert_close(sgp.variational_mean(X[:5]), p_q.predict(X[:5])[0], rtol=1e-9, atol=1e-11)
    torch.testing.assert_close(p_q.alpha, p_opt.alpha, rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(p_q.C, p_opt.C, rtol=1e-8, atol=1e-10)


def test_svgp_on_minibatches_climbs_towards_the_collapsed_bound():
    X, Y, hyper = data(5, N=64, D=2, E=1)
    sgp = SparseGP(X, Y, 8, **hyper)
    optimal = float(sgp.log_marginal_likelihood().detach())
    opt = torch.optim.Adam([sgp.q_mean, sgp.q_sqrt], lr=0.05)
    g = torch.Generator().manual_seed(0)
    first = float(sgp.elbo(X, Y, 64).detach())
    for _ in range(300):
        idx = torch.randperm(64, generator=g)[:16]
        loss = -sgp.elbo(X[idx], Y[idx], 64).sum()
        opt.zero_grad(); loss.backward(); opt.step()
    last = float(sgp.elbo(X, Y, 64).detach())
    assert first < last <= optimal + 1e-6
    assert optimal - last < 0.1 * (optimal - first)


@pytest.mark.parametrize("mean", [None, "identity"])
def test_sparse_moment_matching_agrees_with_monte_carlo(mean):
    gp = random_gp(7, N=50, D=3, E=2, mean=IdentityMean(2) if mean else None)
    sparse = SparseGP(gp.train_x, gp.train_y, 12, lengthscale=gp.lengthscale.detach(),
                      outputscale=gp.outputscale.detach(), noise=gp.noise.detach(), mean=gp.mean)
    m, cov = random_belief(1, 2, 3)
    assert_moments_match(moment_matching, sparse, m, cov)


def test_sparse_moment_matching_reads_only_m_inducing_inputs():
    gp = random_gp(8, N=200, D=2, E=1)
    sparse = SparseGP(gp.train_x, gp.train_y, 16)
    post = sparse.posterior()
    assert post.train_x.shape == (16, 2) and post.pair_weights.shape == (1, 1, 16 * 16)
    m, cov = random_belief(2, 1, 2)
    for a, b in zip(moment_matching(sparse, m, cov), moment_matching(post, m, cov)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_kmeans_is_seeded_and_finds_separated_clusters():
    g = torch.Generator().manual_seed(0)
    centres = torch.tensor([[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]], dtype=DT)
    X = torch.cat([c + 0.1 * torch.randn(30, 2, generator=g, dtype=DT) for c in centres])
    found = kmeans(X, 3, seed=1)
    assert torch.equal(found, kmeans(X, 3, seed=1))
    assert float(torch.cdist(centres, found).min(-1).values.max()) < 0.1


def test_gp_dynamics_takes_the_sparse_gp_from_its_factory():
    from lgp_minimal.data import collect_rollouts
    r = collect_rollouts("lgp/Pendulum-v0", 4, 30, seed=0, cache=False, progress=False)
    S, A, S2 = transitions(r.states, r.actions)
    exact = GPDynamics(3, 1)
    exact.fit(S, A, S2, iterations=20, progress=False)
    errors = []
    for M in (10, 60):                                     # of the N = 120 transitions
        model = GPDynamics(3, 1, gp_factory=SparseGP.factory(M))
        history = model.fit(S, A, S2, iterations=20, progress=False)
        assert isinstance(model.gp, SparseGP) and model.gp.n_inducing == M
        assert history["mll"][-1].sum() > history["mll"][0].sum()
        errors.append(model.one_step_rmse(S, A, S2))
    assert errors[1] < 0.5 * errors[0] and errors[1] < 1.2 * exact.one_step_rmse(S, A, S2)
    model.extend_data(S[:5], A[:5], S2[:5])                # the inducing inputs stay
    assert model.gp.n_inducing == 60 and model.gp.train_x.shape[0] == S.shape[0] + 5
    with pytest.raises(ValueError, match="gp_factory must be callable"):
        GPDynamics(3, 1, gp_factory=20)


@pytest.mark.parametrize("kwargs, match", [
    (dict(inducing=100), "need 1 <= M <= N"),
    (dict(inducing=0), "need 1 <= M <= N"),
    (dict(inducing=torch.zeros(4, 2, dtype=DT)), r"an \(M, 3\) tensor"),
    (dict(inducing=torch.full((4, 3), float("nan"), dtype=DT)), "NaN"),
    (dict(inducing=5, init="grid"), "init must be"),
    (dict(inducing=5, jitter=-1.0), "jitter must be"),
])
def test_bad_input_names_the_argument(kwargs, match):
    X, Y, _ = data(N=20)
    with pytest.raises(ValueError, match=match):
        SparseGP(X, Y, **kwargs)


def test_joint_config_refuses_a_bad_inducing_count_and_keeps_the_exact_keys():
    base = JointConfig(epochs=2, batch_size=8, evidence=50, width=4)
    assert "inducing" not in base.fields()
    assert base.replace(inducing=20).fields()["inducing"] == 20
    for bad, match in ((-1, "integer >= 0"), (2.5, "integer >= 0"), (True, "integer >= 0"),
                       (60, "must not exceed evidence")):
        with pytest.raises(ValueError, match=match):
            base.replace(inducing=bad)
    with pytest.raises(ValueError, match="MLL objective"):
        base.replace(inducing=10, objective="kl", probabilistic=True)
    assert base.replace(inducing=20, svgp_scale="batch").fields()["svgp_scale"] == "batch"
    assert "svgp_scale" not in base.replace(inducing=20).fields()
    with pytest.raises(ValueError, match="svgp_scale must be one of"):
        base.replace(inducing=20, svgp_scale="half")
    with pytest.raises(ValueError, match="set inducing > 0"):
        base.replace(svgp_scale="batch")


def test_the_joint_objective_takes_the_svgp_bound_and_its_weight():
    from lgp_minimal.latent_model import LatentGPDynamics
    from lgp_minimal.nets import Decoder, Encoder
    from lgp_minimal.objectives import mll_objective

    torch.manual_seed(0)
    J, A, B, T = 2, 1, 8, 40
    gpd = GPDynamics(J, A, gp_factory=SparseGP.factory(4))
    gpd.set_data(torch.randn(12, J), torch.randn(12, A), torch.randn(12, J))
    model = LatentGPDynamics(Encoder(J, probabilistic=False, width=4), Decoder(J, width=4), gpd)
    g = torch.Generator().manual_seed(0)
    obs, nxt, actions = torch.rand(B, 6, 64, 64, generator=g), torch.rand(B, 6, 64, 64, generator=g), torch.randn(B, A, generator=g)
    full = mll_objective(model, obs, actions, nxt, n_total=T)
    with torch.no_grad():
        s, s2 = model.encoder(obs), model.encoder(nxt)
        x = torch.cat([s, actions], -1)
        torch.testing.assert_close(full["mll"], gpd.gp.elbo(x, s2, T))              # term III
    batch = mll_objective(model, obs, actions, nxt, n_total=T, svgp_scale="batch")
    torch.testing.assert_close(batch["mll"], full["mll"] * B / T)
    batch["loss"].backward()
    for p in (gpd.gp.inducing_x, gpd.gp.q_mean, gpd.gp.q_sqrt, gpd.gp.raw_lengthscale,
              *model.encoder.parameters()):
        assert p.grad is not None and bool(torch.isfinite(p.grad).all())
    predicted = mll_objective(model, obs, actions, nxt, n_total=T, prediction=1.0)
    exact = copy.deepcopy(model)                        # the prediction term is the exact GP's, unchanged
    exact.gp_dynamics.gp = GP(gpd.gp.train_x, gpd.gp.train_y, mean=IdentityMean(J), noise_bound=1e-4)
    exact.gp_dynamics.gp.load_state_dict({k: v for k, v in gpd.gp.state_dict().items()
                                          if k in exact.gp_dynamics.gp.state_dict()})
    torch.testing.assert_close(mll_objective(exact, obs, actions, nxt, n_total=T, prediction=1.0)["prediction"],
                               predicted["prediction"])
    with pytest.raises(ValueError, match="svgp_scale must be"):
        mll_objective(model, obs, actions, nxt, n_total=T, svgp_scale="some")


def test_a_tiny_sparse_joint_run_trains_stores_and_reloads(tmp_path):
    from lgp_minimal.data import collect_rollouts
    from lgp_minimal.latent_training import train_joint

    train, val = collect_rollouts("lgp/Pendulum-v0", 6, 8, seed=3, cache=False, progress=False).split(4, 2)
    config = JointConfig(epochs=2, batch_size=16, evidence=32, width=4, inducing=6, svgp_scale="batch")
    model, history = train_joint("lgp/Pendulum-v0", train, val, config, progress=False,
                                 checkpoint=tmp_path / "sparse.pt")
    gp = model.gp_dynamics.gp
    assert isinstance(gp, SparseGP) and gp.n_inducing == 6 and gp.train_x.shape == (32, 4)
    assert np.all(np.isfinite(history["val_one_step"]))
    with torch.no_grad():                  # its q(u) is the collapsed optimum on the evidence
        torch.testing.assert_close(gp.variational_posterior().alpha, gp.posterior().alpha, rtol=1e-6, atol=1e-8)
    resumed, again = train_joint("lgp/Pendulum-v0", train, val, config, progress=False, checkpoint=tmp_path / "sparse.pt")
    np.testing.assert_array_equal(again["loss"], history["loss"])
    from lgp_minimal.trained_models import _gp_from_state
    state = {k: v.clone() for k, v in model.state_dict().items()}
    reloaded = _gp_from_state({}, state, "gp_dynamics.")
    reloaded.load_state_dict({k[len("gp_dynamics."):]: v for k, v in state.items() if k.startswith("gp_dynamics.")})
    x = torch.randn(5, 4, dtype=torch.float64)
    torch.testing.assert_close(reloaded.predict_mean(x[:, :3], x[:, 3:]), model.gp_dynamics.predict_mean(x[:, :3], x[:, 3:]),
                               rtol=0, atol=0)


def test_a_stored_sparse_joint_model_leaves_q_out_and_gets_it_back_exactly():
    from lgp_minimal.data import collect_rollouts
    from lgp_minimal.latent_training import train_joint
    from lgp_minimal.recipes import Recipe
    from lgp_minimal.trained_models import from_payload, to_payload

    train, val = collect_rollouts("lgp/Pendulum-v0", 6, 8, seed=4, cache=False, progress=False).split(4, 2)
    config = JointConfig(epochs=1, batch_size=16, evidence=32, width=4, inducing=6, svgp_scale="batch")
    model, history = train_joint("lgp/Pendulum-v0", train, val, config, progress=False)
    recipe = Recipe("tiny sparse joint model", "joint", {"env_id": "lgp/Pendulum-v0", **config.fields()})
    payload = to_payload(recipe, model, history)
    assert not any(k.endswith(("q_mean", "q_sqrt")) for k in payload["state"])    # M x M per output
    loaded, _ = from_payload(recipe, payload)
    for name in ("q_mean", "q_sqrt", "inducing_x"):
        assert torch.equal(getattr(loaded.gp_dynamics.gp, name), getattr(model.gp_dynamics.gp, name))
