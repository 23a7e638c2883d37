"""The exercise mechanism: the generator, and the checkers against right and wrong answers."""
import math
from pathlib import Path

import nbformat
import pytest
import torch

from lgp_minimal.kernels import rbf
from lgp_minimal.teaching.exercise_generation import generate_exercises, make_exercise, strip_solutions
from lgp_minimal.teaching.exercises import check_mll, check_posterior, check_rbf


@pytest.mark.parametrize("marker", ["## BEGIN SOLUTION", "#### END SOLUTION", "### begin solution", "# END SOLUTION"])
def test_a_solution_marker_written_wrongly_is_refused_instead_of_publishing_the_solution(marker):
    src = f"def f():\n    ### BEGIN SOLUTION\n    return 42\n    ### END SOLUTION\n".replace(
        "### BEGIN SOLUTION" if "BEGIN" in marker.upper() else "### END SOLUTION", marker)
    with pytest.raises(ValueError, match="would publish the solution"):
        strip_solutions(src)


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
    (exe / "orphan.ipynb").write_text("{}")
    assert generate_exercises(sol, exe, check=True) == [exe / "orphan.ipynb"]


def test_regeneration_never_loses_a_students_answers(tmp_path):
    from lgp_minimal.teaching.exercise_generation import exercise_status
    sol, exe = tmp_path / "solutions", tmp_path / "exercises"
    sol.mkdir()
    nbformat.write(_solution_nb(), sol / "a.ipynb")
    generate_exercises(sol, exe)
    answered = (exe / "a.ipynb").read_text().replace("# YOUR CODE HERE", "x = 42  # my answer")
    (exe / "a.ipynb").write_text(answered)
    assert exercise_status(sol, exe)[exe / "a.ipynb"] == "edited"
    assert generate_exercises(sol, exe) == [] and (exe / "a.ipynb").read_text() == answered   # left alone
    assert generate_exercises(sol, exe, force=True) == [exe / "a.ipynb"]
    backups = list((exe / ".backup").glob("a.*.ipynb"))
    assert len(backups) == 1 and backups[0].read_text() == answered                          # kept
    assert exercise_status(sol, exe)[exe / "a.ipynb"] == "up to date"
    # a blank that the solutions moved past is "out of date", and is rewritten without --force
    changed = _solution_nb()
    changed.cells[0].source = "# a new first line\n" + changed.cells[0].source
    nbformat.write(changed, sol / "a.ipynb")
    assert exercise_status(sol, exe)[exe / "a.ipynb"] == "out of date"
    assert generate_exercises(sol, exe) == [exe / "a.ipynb"]
    assert "# a new first line" in (exe / "a.ipynb").read_text()


def test_students_work_in_their_own_copies(tmp_path):
    from lgp_minimal.teaching.exercise_generation import start_exercise
    sol, exe, work = tmp_path / "solutions", tmp_path / "exercises", tmp_path / "work"
    sol.mkdir()
    nbformat.write(_solution_nb(), sol / "03_3_gp.ipynb")
    generate_exercises(sol, exe)
    copy = start_exercise("03_3", exe, work)
    assert copy == work / "03_3_gp.ipynb" and copy.read_text() == (exe / "03_3_gp.ipynb").read_text()
    copy.write_text(copy.read_text().replace("# YOUR CODE HERE", "x = 42"))
    with pytest.raises(FileExistsError, match="your work so far"):
        start_exercise("03_3", exe, work)
    assert "x = 42" in copy.read_text()
    with pytest.raises(ValueError, match="no exercise matches"):
        start_exercise("09_9", exe, work)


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


def test_a_function_that_returns_nothing_is_named_in_one_line():
    def forgot_return(x1, x2, l, s):
        s * torch.exp(-0.5 * (((x1[:, None] - x2[None]) / l) ** 2).sum(-1))
    with pytest.raises(AssertionError, match=r"is None: your function returns nothing; does it end with `return"):
        check_rbf(forgot_return)


def test_check_posterior_explains_mistakes():
    with pytest.raises(AssertionError, match="noise sigma_n\\^2 is added"):
        check_posterior(lambda *a: (good_posterior(*a)[0], good_posterior(*a)[1] + a[5]))
    with pytest.raises(AssertionError, match="posterior mean differs"):
        check_posterior(lambda *a: (0.9 * good_posterior(*a)[0], good_posterior(*a)[1]))
    with pytest.raises(AssertionError, match="tuple"):
        check_posterior(lambda *a: good_posterior(*a)[0])
    # K instead of K_y = K + sigma_n^2 I (with a jitter to keep it factorisable)
    with pytest.raises(AssertionError, match="sigma_n\\^2 is left out of K_y"):
        check_posterior(lambda x, y, xs, l, s, n: good_posterior(x, y, xs, l, s, 1e-10))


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
    from lgp_minimal.teaching.exercises import check_cartpole_reward, check_stack_frames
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
    from lgp_minimal.propagation import mean_propagation
    from lgp_minimal.teaching.exercises import check_dynamics_mean, check_mean_propagation
    from lgp_minimal.teaching.exercises.gp_dynamics_on_states import zero_mean_prediction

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
    zero_mean = lambda S, A, S2, s, a, l, o, n: zero_mean_prediction(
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

    from lgp_minimal.teaching.exercises import check_mm_mean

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
    minus_one = lambda X, beta, l, sf2, m, S: closed(X, beta, l, sf2, m, S) ** 1 * torch.det(
        S @ torch.diag(1 / l**2) + torch.eye(len(m), dtype=X.dtype)) ** -0.5
    with pytest.raises(AssertionError, match="exponent -1; it is -1/2"):
        check_mm_mean(minus_one)


def test_the_monte_carlo_check_judges_by_the_closed_form_not_by_the_answers_own_error():
    import torch

    from lgp_minimal.teaching.exercises import check_monte_carlo_mean

    def estimate(square_root=True, standard_error=True):
        def monte_carlo_mean(gp, m, S, n, generator):
            z = torch.randn(n, len(m), generator=generator, dtype=S.dtype)
            x = m + (z @ torch.linalg.cholesky(S).T if square_root else z @ S)
            with torch.no_grad():
                mu, _ = gp.predict(x)
            return mu[:, 0].mean(), mu[:, 0].std() / (n**0.5 if standard_error else 1)
        return monte_carlo_mean

    check_monte_carlo_mean(estimate())
    # both slips at once scored 2 of 2 when the tolerance came from the answer's own error
    with pytest.raises(AssertionError, match="covariance Sigma Sigma\\^T"):
        check_monte_carlo_mean(estimate(square_root=False, standard_error=False))
    with pytest.raises(AssertionError, match="samples' standard deviation, the standard error divides"):
        check_monte_carlo_mean(estimate(standard_error=False))
    with pytest.raises(AssertionError, match="two numbers"):
        check_monte_carlo_mean(lambda gp, m, S, n, generator: 0.25)


def test_vae_checkers_accept_the_library_and_explain_mistakes():
    import torch.nn.functional as F

    from lgp_minimal.autoencoders import gaussian_kl
    from lgp_minimal.teaching.exercises import check_reparametrize, check_vae_loss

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
    from lgp_minimal.teaching.exercises import check_logistic_lr, check_sod_terms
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

    from lgp_minimal.teaching.exercises import check_cem_refit, check_mpc_loop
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


def test_an_answer_that_changes_its_inputs_cannot_pass():
    """Centring y in place used to pass check_mll (the reference was computed afterwards on the same
    tensor); now the reference comes from untouched data and the mutation is named."""
    def centring_mll(x, y, l, s, noise):
        y -= y.mean()
        return good_mll(x, y, l, s, noise)

    with pytest.raises(AssertionError, match="changes its input `y` in place"):
        check_mll(centring_mll)

    def scaling_posterior(x, y, xs, l, s, noise):
        xs *= 1.0                                      # harmless, but writes into the caller's tensor
        x[0] = x[0] + 1.0
        return good_posterior(x, y, xs, l, s, noise)

    with pytest.raises(AssertionError, match="changes its input `x` in place"):
        check_posterior(scaling_posterior)


def test_classic_slips_are_named_and_the_worst_entry_reported():
    from lgp_minimal.teaching.exercises import check_cem_refit
    from lgp_minimal.planning import cem_refit

    def mll_without_noise(x, y, l, s, noise):
        return good_mll(x, y, l, s, 1e-12 * torch.ones_like(torch.as_tensor(noise)))

    with pytest.raises(AssertionError, match="noise sigma_n\\^2 is left out of K_y"):
        check_mll(mll_without_noise)
    with pytest.raises(AssertionError, match="K - 1 elites"):
        check_cem_refit(lambda a, r, K: cem_refit(a, r, K - 1))
    with pytest.raises(AssertionError, match="K \\+ 1 elites"):
        check_cem_refit(lambda a, r, K: cem_refit(a, r, K + 1))
    with pytest.raises(AssertionError, match="the worst entry at index \\(3, ") as failure:
        check_rbf(lambda x1, x2, l, s: good_rbf(x1, x2, l, s) + torch.tensor(  # largest error at row 3
            [[0.0], [0.1], [0.0], [0.5]] + [[0.0]] * 20, dtype=torch.float64)[:len(x1)].expand(-1, len(x2))
            if len(x1) > 3 else good_rbf(x1, x2, l, s))
    assert "entries differ" in str(failure.value)


def test_a_failed_check_shows_one_line_and_no_checker_code():
    from lgp_minimal.teaching.exercises.compare import CheckFailed
    from lgp_minimal.planning import cem_refit

    with pytest.raises(CheckFailed) as failure:
        from lgp_minimal.teaching.exercises import check_cem_refit
        check_cem_refit(lambda a, r, K: cem_refit(a, -r, K))
    shown = failure.value._render_traceback_()          # what Jupyter prints instead of a traceback
    assert len(shown) == 1 and "lowest returns" in shown[0] and "topk" not in shown[0]


def test_hints_come_in_two_levels():
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(
        "def f(x):\n    ### BEGIN SOLUTION\n    # Hint: think of the shape.\n    # Hint 2: Eq. (3.3.11), then\n"
        "    # Hint 2: torch.cholesky_solve.\n    return x\n    ### END SOLUTION")]
    ex = make_exercise(nb)
    assert "# Hint: think of the shape." in ex.cells[0].source and "Hint 2" not in ex.cells[0].source
    assert ex.cells[1].cell_type == "markdown" and "<details><summary>A second hint</summary>" in ex.cells[1].source
    assert "Eq. (3.3.11), then torch.cholesky_solve." in ex.cells[1].source and "return x" not in ex.cells[1].source


def test_chapter_5_checkers_accept_right_answers_and_name_the_slips():
    import numpy as np

    from lgp_minimal.propagation import planned_return
    from lgp_minimal.data import stack_frames
    from lgp_minimal.dynamics import transitions
    from lgp_minimal.metrics import plan_error as reference_plan_error
    from lgp_minimal.metrics import svr_regression_error
    from lgp_minimal.planning import cem
    from lgp_minimal.teaching.exercises import (check_image_errors, check_latent_mpc_action, check_plan_error,
                                                check_reconstruction_error, check_reward_data, check_set_evidence,
                                                check_svr_regression, check_update_evidence)

    # 5.5: the metrics of Section 5.3
    check_reconstruction_error(lambda r, o: float((r - o).pow(2).flatten(1).sum(-1).mean()))
    with pytest.raises(AssertionError, match="per-pixel mean"):
        check_reconstruction_error(lambda r, o: float((r - o).pow(2).mean()))
    check_svr_regression(lambda z, s, zt, st: svr_regression_error(z, s, zt, st, max_train=None))

    def unscaled(z, s, zt, st):
        from sklearn.svm import SVR
        pred = np.stack([SVR().fit(z, s[:, d]).predict(zt) for d in range(s.shape[1])], 1)
        return float(np.sqrt(((pred - st) ** 2).mean()))

    with pytest.raises(AssertionError, match="not standardised"):
        check_svr_regression(unscaled)
    from lgp_minimal.metrics import frame_errors
    from lgp_minimal.teaching.exercises import check_frame_errors

    check_frame_errors(lambda r, o: frame_errors(r.numpy(), o.numpy()))
    swap = lambda x: torch.cat([x[:, 3:], x[:, :3]], 1).numpy()                  # i_t-1 read as i_t
    swapped = lambda r, o: frame_errors(swap(r), swap(o))
    with pytest.raises(AssertionError, match="frames are swapped"):
        check_frame_errors(swapped)

    def between_reconstructions(r, o):
        out = frame_errors(r.numpy(), o.numpy())
        return {**out, "motion": float((r[:, 3:] - r[:, :3]).pow(2).flatten(1).sum(-1).mean())}
    with pytest.raises(AssertionError, match="between the reconstructed frames"):
        check_frame_errors(between_reconstructions)
    with pytest.raises(AssertionError, match="exactly the keys"):
        check_frame_errors(lambda r, o: (1.0, 2.0, 3.0))

    # 5.7: evidence and image errors
    check_set_evidence(lambda m, o, a, o2: m.gp_dynamics.set_data(m.encode(o), a, m.encode(o2)))
    with pytest.raises(AssertionError, match="encodings of the next observations"):
        check_set_evidence(lambda m, o, a, o2: m.gp_dynamics.set_data(m.encode(o2), a, m.encode(o2)))

    def errors(model, obs0, actions, frames, channels=slice(0, 3)):
        with torch.no_grad():
            _, decoded = model.predict_observations(obs0, actions)
        return (decoded[:, :, channels].permute(0, 1, 3, 4, 2) - frames).pow(2).flatten(2).sum(-1).mean(0)

    check_image_errors(errors)
    with pytest.raises(AssertionError, match="previous frame"):
        check_image_errors(lambda *a: errors(*a, channels=slice(3, 6)))

    def reshaped(model, obs0, actions, frames):
        with torch.no_grad():
            _, decoded = model.predict_observations(obs0, actions)
        B, H = decoded.shape[:2]
        return (decoded[:, :, :3].reshape(B, H, 64, 64, 3) - frames).pow(2).flatten(2).sum(-1).mean(0)
    with pytest.raises(AssertionError, match="reshape, which scrambles the pixels"):
        check_image_errors(reshaped)

    # 5.8: the reward model's data and one MPC step
    def data(model, rollouts, shift=0):
        obs = torch.as_tensor(rollouts.observations)[:, shift:rollouts.observations.shape[1] - 1 + shift]
        return (model.encode(obs.reshape(-1, *obs.shape[2:])), rollouts.actions.reshape(-1, 1),
                rollouts.rewards.reshape(-1))

    check_reward_data(data)
    with pytest.raises(AssertionError, match="encodings of o_\\{t\\+1\\}"):
        check_reward_data(lambda m, r: data(m, r, shift=1))

    def action(model, reward, frames, config, seed, order=slice(None)):
        obs = torch.from_numpy(stack_frames(frames[order][None].astype(np.float32) / 255.0)[0, -1:])
        belief = model.encode(obs)[0].to(torch.float64)
        return cem(lambda a: planned_return(model, reward, belief, a), config, 1, (-2.0, 2.0), seed=seed)[0]

    check_latent_mpc_action(action)
    with pytest.raises(AssertionError, match="wrong order"):
        check_latent_mpc_action(lambda *a: action(*a, order=slice(None, None, -1)))

    # 5.9: new evidence and the plan error
    check_update_evidence(lambda m, r: m.set_data(*transitions(r.states, r.actions)))
    with pytest.raises(AssertionError, match="added to the old ones"):
        check_update_evidence(lambda m, r: m.extend_data(*transitions(r.states, r.actions)))
    check_plan_error(reference_plan_error)
    with pytest.raises(AssertionError, match="belief_\\{t\\+j\\}"):
        check_plan_error(lambda p, b, k: float(np.mean([np.linalg.norm(p[t][j] - b[t + j])
                                                        for t in range(len(p)) for j in range(k) if t + j < len(b)])))

    def mutating(p, b, k):
        b[:] = 0.0
        return reference_plan_error(p, b, k)

    with pytest.raises(AssertionError, match="changes its input `b` in place"):
        check_plan_error(mutating)


@pytest.mark.needs_solutions
def test_a_truncated_notebook_is_named_and_the_others_are_regenerated(tmp_path, capsys):
    import shutil

    from lgp_minimal.__main__ import main
    sol, ex = tmp_path / "solutions", tmp_path / "exercises"
    sol.mkdir()
    ex.mkdir()
    ROOT = Path(__file__).resolve().parents[1]
    shutil.copy(ROOT / "solutions" / "04_7_planning_and_control_exercises.ipynb", sol)
    shutil.copy(ROOT / "solutions" / "03_3_gaussian_processes_exercises.ipynb", sol)
    (sol / "05_1_broken_exercises.ipynb").write_text('{"cells": [{"cell_type": "code", "sou')   # truncated
    (ex / "03_3_gaussian_processes_exercises.ipynb").write_text('{"cells": ')                # truncated
    code = main(["exercises", "--solutions-dir", str(sol), "--exercises-dir", str(ex)])
    out = capsys.readouterr().out
    assert code == 1 and (ex / "04_7_planning_and_control_exercises.ipynb").exists()
    assert "05_1_broken_exercises.ipynb: its solution notebook in solutions/ cannot be read" in out
    assert "03_3_gaussian_processes_exercises.ipynb: cannot be read" in out
    assert (ex / "03_3_gaussian_processes_exercises.ipynb").read_text() == '{"cells": '         # left as it is


def test_sparse_gp_checkers_accept_the_library_and_name_the_slips():
    import torch

    from lgp_minimal.kernels import rbf
    from lgp_minimal.teaching.exercises import check_sparse_mean, check_trace_term
    from lgp_minimal.teaching.exercises.compare import CheckFailed

    def trace_term(X, Z, l, sf2, sn2, root=False, half=0.5):
        Kuf = rbf(Z, X, l, sf2)
        trace_q = (Kuf * torch.linalg.solve(rbf(Z, Z, l, sf2), Kuf)).sum()
        return -half * (X.shape[0] * sf2 - trace_q) / (sn2.sqrt() if root else sn2)

    def sparse_mean(X, y, Z, xs, l, sf2, sn2, slip=None):
        Kuu, Kuf = rbf(Z, Z, l, sf2), rbf(Z, X, l, sf2)
        precision = Kuu if slip == "kuu" else Kuu + Kuf @ Kuf.T / (1.0 if slip == "inside" else sn2)
        return rbf(xs, Z, l, sf2) @ torch.linalg.solve(precision, Kuf @ y) / sn2

    check_trace_term(trace_term)
    check_sparse_mean(sparse_mean)
    for bad, match in ((lambda *a: trace_term(*a, root=True), "2 sigma instead of 2 sigma\\^2"),
                       (lambda *a: trace_term(*a, half=1.0), "the factor 1/2 is missing"),
                       (lambda *a: -trace_term(*a), "the sign is flipped")):
        with pytest.raises(CheckFailed, match=match):
            check_trace_term(bad)
    for slip, match in (("kuu", "K_uu\\^-1 takes the place of Sigma"), ("inside", "needs its 1 / sigma\\^2")):
        with pytest.raises(CheckFailed, match=match):
            check_sparse_mean(lambda *a, s=slip: sparse_mean(*a, slip=s))


def test_system_checkers_accept_a_registered_variant_and_name_the_slips():
    from lgp_minimal import envs
    from lgp_minimal.teaching.exercises import check_heavy_acrobot, check_tip_height_reward
    from lgp_minimal.teaching.exercises.compare import CheckFailed

    class HeavyAcrobotEnv(envs.AcrobotEnv):
        env_id, link_mass_2 = "lgp/TestHeavyAcrobot-v0", 2.0

    class FirstHeavy(envs.AcrobotEnv):
        env_id, link_mass_1 = "lgp/TestFirstHeavy-v0", 2.0

    class Unregistered(envs.AcrobotEnv):
        env_id, link_mass_2 = "lgp/TestUnregistered-v0", 2.0

    class SameId(envs.AcrobotEnv):
        link_mass_2 = 2.0

    envs.register(HeavyAcrobotEnv)
    envs.register(FirstHeavy)
    check_heavy_acrobot(HeavyAcrobotEnv)
    for bad, match in ((FirstHeavy, "the first link is the heavy one"), (Unregistered, "not in lgp_minimal.envs.SYSTEMS"),
                       (SameId, "still has the Acrobot's env_id"), (dict, "subclass of lgp_minimal.envs.AcrobotEnv")):
        with pytest.raises(CheckFailed, match=match):
            check_heavy_acrobot(bad)
    for name in ("lgp/TestHeavyAcrobot-v0", "lgp/TestFirstHeavy-v0"):    # leave the registry as it was
        envs.SYSTEMS.pop(name)

    def reward(states, actions, slip=None):
        c1, s1, c2, s2 = states[:, 0], states[:, 1], states[:, 2], states[:, 3]
        c12 = {"sign": c1 * c2 + s1 * s2, "absolute": c2}.get(slip, c1 * c2 - s1 * s2)
        y = -c1 - c12
        return y if slip == "unscaled" else (y + 2.0) / 4.0

    check_tip_height_reward(reward)
    for slip, match in (("sign", "the sign of the product of sines"), ("absolute", "relative to the first link"),
                        ("unscaled", "not shifted and scaled")):
        with pytest.raises(CheckFailed, match=match):
            check_tip_height_reward(lambda s, a, slip=slip: reward(s, a, slip))
