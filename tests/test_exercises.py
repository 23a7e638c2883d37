"""The exercise mechanism: the generator, and the checkers against right and wrong answers."""
import math

import nbformat
import pytest
import torch

from lgp_minimal.exercises import (check_mll, check_posterior, check_rbf, generate_exercises,
                                   make_exercise, strip_solutions)
from lgp_minimal.kernels import rbf


def test_strip_solutions_keeps_hints_and_indentation():
    src = ("def f(x):\n    ### BEGIN SOLUTION\n    # Hint: square it.\n    y = x * x\n"
           "    return y\n    ### END SOLUTION\n\nprint('after')")
    out = strip_solutions(src)
    assert "y = x * x" not in out and "# Hint: square it." in out
    assert '    raise NotImplementedError("complete this exercise")' in out
    assert out.endswith("print('after')")
    assert strip_solutions("a\n### BEGIN SOLUTION\nsecret\n### END SOLUTION", markdown=True) == \
        "a\n*Your answer here.*"


@pytest.mark.parametrize("src", ["### BEGIN SOLUTION\nx", "x\n### END SOLUTION",
                                 "### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION"])
def test_unbalanced_markers_raise(src):
    with pytest.raises(ValueError, match="SOLUTION"):
        strip_solutions(src)


def _solution_nb():
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("### BEGIN SOLUTION\nx = 1\n### END SOLUTION")
    cell.outputs = [nbformat.v4.new_output("stream", text="hi")]
    cell.execution_count = 3
    nb.cells = [cell]
    return nb


def test_make_exercise_clears_outputs():
    ex = make_exercise(_solution_nb())
    assert ex.cells[0].outputs == [] and ex.cells[0].execution_count is None
    assert "x = 1" not in ex.cells[0].source


def test_generate_and_check_staleness(tmp_path):
    sol, exe = tmp_path / "solutions", tmp_path / "exercises"
    sol.mkdir()
    nbformat.write(_solution_nb(), sol / "a.ipynb")
    assert generate_exercises(sol, exe, check=True) == [exe / "a.ipynb"]     # missing
    assert not exe.exists()                                                 # check writes nothing
    generate_exercises(sol, exe)
    assert generate_exercises(sol, exe, check=True) == []
    (exe / "a.ipynb").write_text((exe / "a.ipynb").read_text().replace("YOUR CODE", "MY CODE"))
    assert generate_exercises(sol, exe, check=True) == [exe / "a.ipynb"]     # edited by hand
    generate_exercises(sol, exe)
    (exe / "orphan.ipynb").write_text("{}")
    assert generate_exercises(sol, exe, check=True) == [exe / "orphan.ipynb"]


# ----- checkers --------------------------------------------------------------------------------
def good_rbf(x1, x2, lengthscale, outputscale):
    return rbf(x1, x2, lengthscale, outputscale)


def good_posterior(x, y, xs, l, s, n):
    K = good_rbf(x, x, l, s) + n * torch.eye(len(x), dtype=x.dtype)
    L = torch.linalg.cholesky(K)
    Ks = good_rbf(x, xs, l, s)
    V = torch.linalg.solve_triangular(L, Ks, upper=False)
    return Ks.T @ torch.cholesky_solve(y[:, None], L)[:, 0], s - (V**2).sum(0)


def good_mll(x, y, l, s, n):
    K = good_rbf(x, x, l, s) + n * torch.eye(len(x), dtype=x.dtype)
    return torch.distributions.MultivariateNormal(torch.zeros_like(y), K).log_prob(y)


def test_checkers_accept_correct_answers(capsys):
    check_rbf(good_rbf)
    check_posterior(good_posterior)
    check_mll(good_mll)
    assert capsys.readouterr().out.count("correct") == 3


@pytest.mark.parametrize("bad, match", [
    (lambda x1, x2, l, s: s * torch.exp(-0.5 * (((x1[:, None] - x2[None]) / l) ** 2).sum(-1) / l.mean()),
     "rbf.*differs"),
    (lambda x1, x2, l, s: s * torch.exp(-0.5 * ((x1[:, None] - x2[None]) ** 2 / l).sum(-1)),
     "lengthscale is not squared"),
    (lambda x1, x2, l, s: s * torch.exp(-(((x1[:, None] - x2[None]) / l) ** 2).sum(-1)),
     "factor 1/2"),
    (lambda x1, x2, l, s: good_rbf(x1, x2, l, s).T, "shape"),
    (lambda x1, x2, l, s: good_rbf(x1, x2, l, s).numpy(), "torch.Tensor"),
])
def test_check_rbf_explains_mistakes(bad, match):
    with pytest.raises(AssertionError, match=match):
        check_rbf(bad)


def test_check_posterior_explains_mistakes():
    with pytest.raises(AssertionError, match="noise sigma_n\\^2 is added"):
        check_posterior(lambda *a: (good_posterior(*a)[0], good_posterior(*a)[1] + a[5]))
    with pytest.raises(AssertionError, match="posterior mean differs"):
        check_posterior(lambda *a: (0.9 * good_posterior(*a)[0], good_posterior(*a)[1]))
    with pytest.raises(AssertionError, match="tuple"):
        check_posterior(lambda *a: good_posterior(*a)[0])


@pytest.mark.parametrize("bad, match", [
    (lambda *a: good_mll(*a) + 0.5 * len(a[0]) * math.log(2 * math.pi), "constant"),
    (lambda *a: good_mll(*a) / len(a[0]), "divided by N"),
    (lambda *a: -good_mll(*a), "sign is flipped"),
    (lambda *a: good_mll(*a) + 1.0, "marginal log-likelihood differs"),
])
def test_check_mll_explains_mistakes(bad, match):
    with pytest.raises(AssertionError, match=match):
        check_mll(bad)


def test_not_implemented_propagates():
    def todo(*args):
        raise NotImplementedError
    with pytest.raises(NotImplementedError):
        check_rbf(todo)


def test_environment_checkers_accept_the_library_and_explain_mistakes():
    import numpy as np

    from lgp_minimal.data import stack_frames
    from lgp_minimal.envs import cartpole_reward
    from lgp_minimal.exercises import check_cartpole_reward, check_stack_frames
    check_stack_frames(lambda f: stack_frames(f / 255.0))
    check_cartpole_reward(cartpole_reward)
    with pytest.raises(AssertionError, match="wrong order"):
        check_stack_frames(lambda f: stack_frames(f / 255.0)[:, [3, 4, 5, 0, 1, 2]])
    with pytest.raises(AssertionError, match="not scaled"):
        check_stack_frames(lambda f: stack_frames(f.astype(float)))
    with pytest.raises(AssertionError, match="shape"):
        check_stack_frames(lambda f: np.moveaxis(stack_frames(f / 255.0), 1, -1))
    with pytest.raises(AssertionError, match=r"upright is cos\(theta\)"):
        check_cartpole_reward(lambda x, th, thd, u: np.cos(th) * cartpole_reward(x, 0 * th, thd, u))
    with pytest.raises(AssertionError, match="force 10 u"):
        check_cartpole_reward(lambda x, th, thd, u: cartpole_reward(x, th, thd, 10 * u))
    with pytest.raises(AssertionError, match="differs"):
        check_cartpole_reward(lambda x, th, thd, u: cartpole_reward(x, th, 0 * thd, u))


def test_dynamics_checkers_accept_the_library_and_explain_mistakes():
    import torch

    from lgp_minimal.dynamics import GPDynamics
    from lgp_minimal.exercises import _zero_mean_prediction, check_dynamics_mean, check_mean_propagation
    from lgp_minimal.propagation import mean_propagation

    def library_mean(S, A, S_next, states, actions, lengthscale, outputscale, noise):
        model = GPDynamics(S.shape[1], A.shape[1], noise_bound=0.0)
        model.set_data(S, A, S_next)
        model.gp.set_hyperparameters(lengthscale=lengthscale, outputscale=outputscale, noise=noise)
        return model.predict_mean(states, actions)

    class Wrap:
        def __init__(self, fn):
            self.predict_mean = lambda s, a, dtype=None: fn(s, a)

    check_dynamics_mean(library_mean)
    check_mean_propagation(lambda predict, s0, actions: mean_propagation(Wrap(predict), s0, actions))
    zero_mean = lambda S, A, S2, s, a, l, o, n: _zero_mean_prediction(
        S, A, S2, s, a, dict(lengthscale=l, outputscale=o, noise=n))
    with pytest.raises(AssertionError, match="identity mean is missing"):
        check_dynamics_mean(zero_mean)
    with pytest.raises(AssertionError, match="s0 is included"):
        check_mean_propagation(lambda p, s0, a: torch.cat(
            [s0[:, None], mean_propagation(Wrap(p), s0, a)[:, :-1]], 1))
    with pytest.raises(AssertionError, match="shape"):
        check_mean_propagation(lambda p, s0, a: mean_propagation(Wrap(p), s0, a).transpose(0, 1))



def test_mm_checker_accepts_the_library_and_explains_mistakes():
    import torch

    from lgp_minimal.exercises import check_mm_mean

    def closed(X, beta, l, sf2, m, S, lam=lambda l: l**2, det=True):
        Lam = torch.diag(lam(l))
        nu = X - m
        quad = (nu * torch.linalg.solve(S + Lam, nu.T).T).sum(-1)
        scale = torch.det(S @ torch.linalg.inv(Lam) + torch.eye(len(m), dtype=X.dtype)) ** -0.5 if det else 1.0
        return sf2 * scale * (beta * torch.exp(-0.5 * quad)).sum()

    check_mm_mean(closed)
    with pytest.raises(AssertionError, match=r"diag\(l\) instead"):
        check_mm_mean(lambda *a: closed(*a, lam=lambda l: l))
    with pytest.raises(AssertionError, match="factor"):
        check_mm_mean(lambda *a: closed(*a, det=False))


def test_vae_checkers_accept_the_library_and_explain_mistakes():
    import torch.nn.functional as F

    from lgp_minimal.autoencoders import gaussian_kl
    from lgp_minimal.exercises import check_reparametrize, check_vae_loss

    check_reparametrize(lambda m, lv, eps: m + torch.exp(0.5 * lv) * eps)
    with pytest.raises(AssertionError, match="variance exp\\(logvar\\)"):
        check_reparametrize(lambda m, lv, eps: m + torch.exp(lv) * eps)
    with pytest.raises(AssertionError, match="no gradient"):
        check_reparametrize(lambda m, lv, eps: (m + torch.exp(0.5 * lv) * eps).detach())

    def loss(obs, dec, m, lv, eps, beta, kl_sign=1.0, reduce="sum"):
        z = m + torch.exp(0.5 * lv) * eps
        rec = F.binary_cross_entropy(dec(z), obs, reduction="none").flatten(1)
        rec = rec.sum(-1) if reduce == "sum" else rec.mean(-1)
        return rec + kl_sign * beta * gaussian_kl(m, lv)

    check_vae_loss(loss)
    with pytest.raises(AssertionError, match="wrong sign"):
        check_vae_loss(lambda *a: loss(*a, kl_sign=-1.0))
    with pytest.raises(AssertionError, match="averaged over pixels"):
        check_vae_loss(lambda *a: loss(*a, reduce="mean"))


def test_latent_checkers_accept_the_library_and_explain_mistakes():
    from lgp_minimal.exercises import check_logistic_lr, check_sod_terms
    from lgp_minimal.objectives import (batch_mll, gaussian_entropy, gaussian_log_likelihood,
                                        logistic_lr)

    def terms(next_obs, decoded, logvar, s, a, s2, gp, T, scale_mll=False):
        B = len(next_obs)
        rec = T / B * gaussian_log_likelihood(next_obs, decoded).sum()
        ent = T / B * gaussian_entropy(logvar).sum() if logvar is not None else 0.0
        mll = batch_mll(gp, s, a, s2).sum()
        return rec, ent, mll * (T / B if scale_mll else 1)

    check_sod_terms(terms)
    with pytest.raises(AssertionError, match="III is scaled"):
        check_sod_terms(lambda *args: terms(*args, scale_mll=True))
    check_logistic_lr(logistic_lr)
    with pytest.raises(AssertionError, match="exponent"):
        def no_eta_star(t, eta0, eta_star, E):
            k = math.log(eta_star / eta0 - 1) / (E * eta_star)
            return eta_star * eta0 / (eta0 + (eta_star - eta0) * math.exp(-k * t))
        check_logistic_lr(no_eta_star)


def test_planning_checkers_accept_the_library_and_explain_mistakes():
    import numpy as np

    from lgp_minimal.exercises import check_cem_refit, check_mpc_loop
    from lgp_minimal.planning import cem_refit

    check_cem_refit(cem_refit)
    with pytest.raises(AssertionError, match="1 / \\(K - 1\\)"):
        check_cem_refit(lambda a, r, K: (cem_refit(a, r, K)[0], a[torch.topk(r, K).indices].std(0)))
    with pytest.raises(AssertionError, match="lowest returns"):
        check_cem_refit(lambda a, r, K: cem_refit(a, -r, K))

    def loop(env, plan, steps, which=0, replan=True):
        base = env.unwrapped
        base.reset(seed=0, options={"start": "hanging"})
        states, actions, rewards = [base.state.copy()], [], []
        first = None
        for t in range(steps):
            if replan or first is None:
                first = plan(torch.as_tensor(base.observe(base.state), dtype=torch.float64), t)
            a = first[which if replan else t].numpy().astype(np.float32)
            rewards.append(base.step(a)[1])
            actions.append(a)
            states.append(base.state.copy())
        return np.array(states), np.array(actions), np.array(rewards)

    check_mpc_loop(loop)
    with pytest.raises(AssertionError, match="open-loop"):
        check_mpc_loop(lambda e, p, s: loop(e, p, min(s, 6), replan=False))
    with pytest.raises(AssertionError, match="last action"):
        check_mpc_loop(lambda e, p, s: loop(e, p, s, which=-1))
