"""The exact GP against scikit-learn, finite differences and its own invariants."""
import dataclasses
import math

import numpy as np
import pytest
import torch
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from lgp_minimal.gp import GP, IdentityMean
from lgp_minimal.mll import ExactMLL
from lgp_minimal.priors import gamma_log_prob, snr_penalty
from lgp_minimal.linalg import NotPositiveDefiniteError

DT = torch.float64


def random_gp(seed, N=25, D=3, E=2, mean=None):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(N, D, generator=g, dtype=DT)
    y = torch.cat([torch.sin(x @ torch.randn(D, 1, generator=g, dtype=DT)) for _ in range(E)], -1)
    y = y + 0.1 * torch.randn(N, E, generator=g, dtype=DT)
    hyp = dict(lengthscale=torch.rand(E, D, generator=g, dtype=DT) * 2 + 0.2,
               outputscale=torch.rand(E, generator=g, dtype=DT) * 2 + 0.1,
               noise=torch.rand(E, generator=g, dtype=DT) * 0.2 + 1e-3)
    return GP(x, y, mean=mean, **hyp), x, y, hyp


def sklearn_gp(x, y, hyp, e):
    kernel = (ConstantKernel(hyp["outputscale"][e].item(), "fixed")
              * RBF(hyp["lengthscale"][e].numpy(), "fixed")
              + WhiteKernel(hyp["noise"][e].item(), "fixed"))
    return GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(x.numpy(), y[:, e].numpy())


@pytest.mark.parametrize("seed", range(5))
def test_mll_and_predictive_match_sklearn(seed):
    gp, x, y, hyp = random_gp(seed)
    x_star = torch.randn(11, x.shape[1], generator=torch.Generator().manual_seed(100 + seed), dtype=DT)
    mll = gp.log_marginal_likelihood().detach()
    with torch.no_grad():
        mean, var_y = gp.predict(x_star, noise=True)
        _, var_f = gp.predict(x_star)
        _, cov_f = gp.predict(x_star, full_cov=True)
    for e in range(y.shape[1]):
        sk = sklearn_gp(x, y, hyp, e)
        np.testing.assert_allclose(mll[e].item(), sk.log_marginal_likelihood_value_, rtol=1e-8)
        m_ref, std_ref = sk.predict(x_star.numpy(), return_std=True)
        np.testing.assert_allclose(mean[:, e].numpy(), m_ref, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(var_y[:, e].numpy(), std_ref**2, rtol=1e-8, atol=1e-12)
        # the latent f: sklearn's variance without the white noise on the test points
        np.testing.assert_allclose(var_f[:, e].numpy(), std_ref**2 - hyp["noise"][e].item(),
                                   rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(torch.diagonal(cov_f[e]).numpy(), var_f[:, e].numpy(),
                                   rtol=1e-10, atol=1e-13)


def test_full_covariance_matches_sklearn():
    gp, x, y, hyp = random_gp(7, E=1)
    x_star = torch.randn(6, x.shape[1], dtype=DT)
    with torch.no_grad():
        _, cov = gp.predict(x_star, full_cov=True, noise=True)
    _, cov_ref = sklearn_gp(x, y, hyp, 0).predict(x_star.numpy(), return_cov=True)
    np.testing.assert_allclose(cov[0].numpy(), cov_ref, rtol=1e-8, atol=1e-12)


def test_gradcheck_of_the_analytic_mll_gradient():
    g = torch.Generator().manual_seed(3)
    E, N, D = 2, 12, 3
    args = (torch.randn(N, D, generator=g, dtype=DT), torch.randn(E, N, generator=g, dtype=DT),
            torch.rand(E, D, generator=g, dtype=DT) + 0.5, torch.rand(E, generator=g, dtype=DT) + 0.5,
            torch.rand(E, generator=g, dtype=DT) * 0.3 + 0.05)
    assert torch.autograd.gradcheck(ExactMLL.apply, [a.clone().requires_grad_() for a in args])


def test_analytic_gradient_equals_autograd_through_cholesky():
    gp, x, y, _ = random_gp(4)
    mll = gp.log_marginal_likelihood().sum()
    grads = torch.autograd.grad(mll, list(gp.parameters()))
    # reference: autograd through torch's Cholesky on the same parametrisation
    from lgp_minimal.kernels import rbf
    Ky = rbf(x, x, gp.lengthscale, gp.outputscale) + torch.diag_embed(gp.noise[:, None].expand(2, 25))
    dist = torch.distributions.MultivariateNormal(torch.zeros_like(y.mT), covariance_matrix=Ky)
    ref = torch.autograd.grad(dist.log_prob(y.mT).sum(), list(gp.parameters()))
    for a, b in zip(grads, ref):
        torch.testing.assert_close(a, b, rtol=1e-8, atol=1e-10)


def test_gradient_flows_to_training_inputs_and_targets():
    gp, x, y, _ = random_gp(5)
    x = x.clone().requires_grad_()
    y = y.clone().requires_grad_()
    gp.set_data(x, y)
    gp.log_marginal_likelihood().sum().backward()
    assert x.grad is not None and y.grad is not None and x.grad.abs().sum() > 0


def test_mean_function_equals_zero_mean_gp_on_residuals():
    g = torch.Generator().manual_seed(1)
    x = torch.randn(20, 3, generator=g, dtype=DT)
    y = x[:, :2] + 0.1 * torch.sin(3 * x[:, 1:])
    hyp = dict(lengthscale=1.3, outputscale=0.4, noise=0.01)
    with_mean = GP(x, y, mean=IdentityMean(2), **hyp)
    on_residuals = GP(x, y - x[:, :2], **hyp)
    x_star = torch.randn(9, 3, generator=g, dtype=DT)
    with torch.no_grad():
        m1, v1 = with_mean.predict(x_star)
        m0, v0 = on_residuals.predict(x_star)
    torch.testing.assert_close(m1, m0 + x_star[:, :2], rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(v1, v0, rtol=1e-12, atol=1e-14)
    torch.testing.assert_close(with_mean.log_marginal_likelihood(),
                               on_residuals.log_marginal_likelihood(), rtol=1e-12, atol=1e-12)


def test_mll_terms_add_up():
    gp, *_ = random_gp(2)
    terms = gp.mll_terms()
    torch.testing.assert_close(sum(terms.values()), gp.log_marginal_likelihood())
    torch.testing.assert_close(terms["constant"], torch.full((2,), -0.5 * 25 * math.log(2 * math.pi),
                                                             dtype=DT))
    torch.testing.assert_close(gp.mll_per_point(), gp.log_marginal_likelihood() / 25)


def test_fit_raises_the_mll_and_records_history():
    gp, *_ = random_gp(0, N=40)
    gp.set_hyperparameters(lengthscale=5.0, outputscale=0.1, noise=0.5)
    before = gp.log_marginal_likelihood().sum().item()
    hist = gp.fit(60, lr=0.1, progress=False)
    after = gp.log_marginal_likelihood().sum().item()
    assert after > before + 5
    assert hist["mll"].shape == (61, 2) and hist["lengthscale"].shape == (61, 2, 3)
    np.testing.assert_allclose(hist["mll"][-1].sum(), after, rtol=1e-12)
    np.testing.assert_allclose(hist["noise"][-1], gp.noise.detach().numpy())


def test_fit_with_priors_and_penalty_respects_the_noise_bound():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(60, 2, generator=g, dtype=DT) * 4
    y = torch.sin(x).sum(-1, keepdim=True)                               # noise-free targets
    gp = GP(x, y, noise_bound=1e-4)
    gp.fit(150, lr=0.1, outputscale_prior=(1.0, 5.0), lengthscale_prior=(2.0, 0.5),
           snr_penalty=True, progress=False)
    assert gp.noise.item() >= 1e-4
    ratio = math.sqrt(gp.outputscale.item() / gp.noise.item())
    assert ratio < 1000 * 1.5                                            # Eq. (5.4.1) keeps it in range


def test_gamma_prior_is_rate_parametrised():
    x = torch.tensor([0.3, 1.0, 4.0], dtype=DT)
    ref = torch.distributions.Gamma(torch.tensor(2.0, dtype=DT), torch.tensor(0.5, dtype=DT)).log_prob(x)
    torch.testing.assert_close(gamma_log_prob(x, 2.0, 0.5), ref)
    with pytest.raises(ValueError, match="rate > 0"):
        gamma_log_prob(x, 2.0, 0.0)


def test_snr_penalty_shape():
    sf2 = torch.tensor([1.0, 1.0, 1.0], dtype=DT)
    sn2 = torch.tensor([1.0, 1e-6, 1e-7], dtype=DT)        # ratios sigma_f / sigma_n: 1, 1000, 3162
    p = snr_penalty(sf2, sn2)
    assert p[0] == 0 and abs(p[1].item() - 1.0) < 1e-12 and p[2] > 100


def test_the_posterior_is_reused_frozen_and_renewed_when_data_or_hyperparameters_change():
    gp, x, y, _ = random_gp(0)
    x_star = torch.randn(4, 3, dtype=DT)
    with torch.no_grad():
        m1, _ = gp.predict(x_star)
        post = gp.posterior()
        assert gp.posterior() is post                                     # reused
        with pytest.raises(dataclasses.FrozenInstanceError):
            post.alpha = post.alpha * 2
        torch.testing.assert_close(post.predict(x_star)[0], m1, rtol=0, atol=0)
        gp.set_hyperparameters(noise=0.3)
        assert gp.posterior() is not post                                 # hyperparameters changed
        m2, _ = gp.predict(x_star)
        gp.set_data(x[:10], y[:10])
        assert gp.posterior().train_x.shape == (10, 3)                     # data changed
        m3, _ = gp.predict(x_star)
    assert not torch.allclose(m1, m2) and not torch.allclose(m2, m3)
    # an optimiser step (in-place) renews it too
    before = gp.posterior()
    gp.fit(1, progress=False)
    with torch.no_grad():
        assert gp.posterior() is not before
        m4, _ = gp.predict(x_star)
    assert not torch.allclose(m3, m4)
    # with gradients the posterior is differentiable in the hyperparameters
    gp.posterior().predict(x_star)[0].sum().backward()
    assert gp.raw_lengthscale.grad is not None and torch.isfinite(gp.raw_lengthscale.grad).all()


def test_predict_mean_blocks_are_a_parameter():
    gp, _, _, _ = random_gp(4, N=50)
    x_star = torch.randn(300, 3, dtype=DT)
    with torch.no_grad():
        ref = gp.predict(x_star)[0]
        for block in (1, 7, 300, 5000):
            torch.testing.assert_close(gp.predict_mean(x_star, block=block), ref, rtol=1e-10, atol=1e-12)
        with pytest.raises(ValueError, match="block must be a positive integer"):
            gp.predict_mean(x_star, block=0)


def test_fast_mean_in_blocks_equals_the_posterior_mean():
    from lgp_minimal.posterior import MEAN_BLOCK
    gp, x, y, _ = random_gp(3, N=60)
    x_star = torch.randn(2 * MEAN_BLOCK + 37, 3, dtype=DT)          # two full blocks and a partial one
    with torch.no_grad():
        ref, _ = gp.predict(x_star)
        blocks = gp.predict_mean(x_star)
        one_block = gp.predict_mean(x_star[:MEAN_BLOCK])
        as_float32 = gp.predict_mean(x_star, dtype=torch.float32)
    assert blocks.shape == ref.shape and blocks.dtype == DT
    torch.testing.assert_close(blocks, ref, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(one_block, ref[:MEAN_BLOCK], rtol=1e-10, atol=1e-10)
    assert (as_float32 - ref).abs().max() < 1e-4


def test_the_one_pass_exponential_is_within_three_ulps_of_float64():
    from lgp_minimal import gauss_transform
    s = np.concatenate([np.linspace(-126.0, 0.0, 200001), np.linspace(-0.5, 0.5, 10001),
                        np.arange(-126, 1, dtype=np.float64)]).astype(np.float32)
    exact = np.exp2(s.astype(np.float64))
    relative = np.abs(gauss_transform.exp2_float32(s) / exact - 1.0)
    assert relative.max() < 3 * 2.0 ** -24, relative.max() / 2.0 ** -24
    # below float32's normal range the loop returns 2^-126 (an absolute error below 1.2e-38)
    tiny = gauss_transform.exp2_float32(np.array([-127.5, -300.0, -np.inf], np.float32))
    assert np.all(tiny == np.float32(2.0 ** -126))


def test_the_one_pass_mean_equals_the_torch_operations_in_float32():
    gp, _, _, _ = random_gp(5, N=300, D=4, E=3)
    x_star = torch.randn(1500, 4, dtype=DT) * 1.5                 # more rows than one block
    with torch.no_grad():
        ref = gp.predict(x_star)[0]
        one_pass = gp.predict_mean(x_star, dtype=torch.float32)
        operations = gp.predict_mean(x_star, dtype=torch.float32, fused=False)
        insisted = gp.predict_mean(x_star, dtype=torch.float32, fused=True)
    assert one_pass.dtype == DT and one_pass.shape == ref.shape
    scale = ref.abs().max()
    assert (one_pass - ref).abs().max() < 1e-5 * scale
    assert (one_pass - ref).abs().max() <= 2 * (operations - ref).abs().max() + 1e-6 * scale
    assert torch.equal(one_pass, insisted)
    # below ONE_PASS_MIN kernel values the default takes the torch operations (no numba to load)
    from lgp_minimal.posterior import ONE_PASS_MIN
    few = x_star[:ONE_PASS_MIN // 300 - 1]
    with torch.no_grad():
        assert torch.equal(gp.predict_mean(few, dtype=torch.float32),
                           gp.predict_mean(few, dtype=torch.float32, fused=False))
    # float64 has no one-pass loop, and the loop has no gradients: asking for either names the fix
    with torch.no_grad(), pytest.raises(ValueError, match="fused=True needs float32"):
        gp.predict_mean(x_star, fused=True)
    with pytest.raises(ValueError, match="fused=True computes without gradients"):
        gp.predict_mean(x_star, dtype=torch.float32, fused=True)


@pytest.mark.parametrize("D", [1, 6])
def test_the_one_pass_loop_compiled_for_each_input_size_is_the_mean(D):
    # the loop is compiled once per D with the sum over the D features unrolled: a one-input GP
    # (no terms after the first) and a CartPole-sized one (5 states, 1 action)
    gp, _, _, _ = random_gp(7, N=300, D=D, E=2)
    x_star = torch.randn(400, D, dtype=DT)
    with torch.no_grad():
        ref = gp.predict(x_star)[0]
        one_pass = gp.predict_mean(x_star, dtype=torch.float32, fused=True)
        operations = gp.predict_mean(x_star, dtype=torch.float32, fused=False)
    # float32's error grows with |alpha| (300 points on a line are ill-conditioned): the same
    # bound as the torch operations'
    assert (one_pass - ref).abs().max() <= 2 * (operations - ref).abs().max() + 1e-6 * ref.abs().max()


def test_the_one_pass_mean_follows_torch_threads():
    gp, _, _, _ = random_gp(6, N=200)
    x_star = torch.randn(400, 3, dtype=DT)
    threads = torch.get_num_threads()
    try:
        with torch.no_grad():
            torch.set_num_threads(1)
            one = gp.predict_mean(x_star, dtype=torch.float32)
            torch.set_num_threads(max(2, threads))
            several = gp.predict_mean(x_star, dtype=torch.float32)
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(one, several)      # rows are independent: the same numbers on any thread count


def test_predict_is_differentiable_when_grad_is_enabled():
    gp, *_ = random_gp(0)
    mean, var = gp.predict(torch.randn(3, 3, dtype=DT))
    (mean.sum() + var.sum()).backward()
    assert gp.raw_lengthscale.grad is not None


def test_noise_free_posterior_interpolates():
    x = torch.tensor([[1.0], [2.0], [4.0], [7.0]], dtype=DT)
    y = torch.tensor([-2.0, 0.0, 1.0, -1.0], dtype=DT)
    gp = GP(x, y, noise=1e-10, noise_bound=0.0)
    with torch.no_grad():
        m, v = gp.predict(x)
    torch.testing.assert_close(m[:, 0], y, atol=1e-6, rtol=0)
    assert float(v.max()) < 1e-6


@pytest.mark.parametrize("make, match", [
    (lambda x, y: GP(x, y[:-1]), "N=10 points but train_y has N=9"),
    (lambda x, y: GP(x[:, 0], y), "train_x must have 2 dimensions"),
    (lambda x, y: GP(torch.cat([x[:-1], torch.full((1, 2), float("nan"))]), y), "train_x contains NaN"),
    (lambda x, y: GP(x, y * float("inf")), "train_y contains NaN or inf"),
    (lambda x, y: GP(x, y, lengthscale=-1.0), "lengthscale must be positive"),
    (lambda x, y: GP(x, y, outputscale=torch.tensor([1.0, 0.0])), "outputscale must be positive"),
    (lambda x, y: GP(x, y, noise=1e-6), "noise must be above the noise lower bound"),
    (lambda x, y: GP(x, y, lengthscale=torch.ones(3, 2)), "lengthscale must broadcast"),
    (lambda x, y: GP(x, y, noise_bound=-1.0), "noise_bound"),
    (lambda x, y: GP(x, y).predict(torch.zeros(3, 5)), r"test_x must be \(M, 2\).*got shape \(3, 5\)"),
    (lambda x, y: GP(x, y).predict(torch.zeros(3)), r"test_x must be \(M, 2\)"),
    (lambda x, y: GP(x, y).predict(torch.zeros(2)), r"one input: x\[None\]"),
    (lambda x, y: GP(x, y).predict_mean(torch.zeros(3, 5)), r"test_x must be \(M, 2\)"),
    (lambda x, y: GP(x, y).predict_mean(torch.full((3, 2), float("nan"))), "test_x contains NaN"),
    (lambda x, y: GP(x, y).predict_mean(torch.zeros(2)), r"x\[None\]"),
    (lambda x, y: GP(x, y).set_data(x[:, :1], y), "keep D=2"),
    (lambda x, y: GP(x, y).fit(0), "iterations >= 1"),
    (lambda x, y: GP(x, y).fit(3, lr=float("nan")), "finite lr > 0"),
])
def test_bad_input_names_the_argument(make, match):
    x = torch.randn(10, 2, dtype=DT)
    y = torch.randn(10, 2, dtype=DT)
    with pytest.raises(ValueError, match=match):
        make(x, y)


def test_indefinite_kernel_error_names_the_output_and_the_fix():
    # float32, 200 nearly identical points, no noise: rounding beats the largest jitter
    x = torch.linspace(0, 1, 200)[:, None]
    gp = GP(x, torch.randn(200, 2), lengthscale=30.0, noise=1e-30, noise_bound=0.0,
            dtype=torch.float32)
    with pytest.raises(NotPositiveDefiniteError, match=r"GP output 0.*noise lower bound"):
        gp.log_marginal_likelihood()
    assert isinstance(NotPositiveDefiniteError("x"), ValueError)
