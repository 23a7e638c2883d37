"""Mistakes students and instructors make: each gives a clear error at the library's surface that
names the argument or the file and the fix, or the right result; never a silent wrong number.

Further cases live beside their modules (tests/test_gp.py, test_store.py, test_latent.py,
test_data.py); these are the ones that used to pass silently or crash deep inside torch."""
import os
import re
import stat
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

from lgp_minimal import GP
from lgp_minimal.autoencoders import Autoencoder, encode, train_autoencoder
from lgp_minimal.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint
from lgp_minimal.control import mpc_episode
from lgp_minimal.propagation import planned_return
from lgp_minimal.data import cache_dir, collect_rollouts
from lgp_minimal.dynamics import GPDynamics
from lgp_minimal import files
from lgp_minimal.files import NotWritableError
from lgp_minimal.gp import FitDivergedError
from lgp_minimal.linalg import NotPositiveDefiniteError
from lgp_minimal.kernels import rbf
from lgp_minimal.planning import CEMConfig, cem, expected_saturating_reward, sigma_point_expectation
from lgp_minimal.propagation import moment_matching
from lgp_minimal.results import DamagedRecordError, load_record, load_results, save_result
from lgp_minimal.true_dynamics import TrueDynamics, observed_reward

DT = torch.float64
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LGP_CACHE", str(tmp_path / "cache"))


def small_gp(seed=0, N=30, D=3, E=2):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(N, D, generator=g, dtype=DT)
    return GP(x, torch.sin(x[:, :E]) + 0.05 * torch.randn(N, E, generator=g, dtype=DT))


def read_only_parent(tmp_path) -> Path:
    """A folder that cannot be created (its parent is a file): unwritable even for root."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    return blocker / "cache"


# ----- 1. pixels outside [0, 1] ------------------------------------------------------------------
@pytest.mark.parametrize("make, match", [
    (lambda o: (o * 255).astype(np.uint8), "dtype torch.uint8; divide uint8 frames by 255"),
    (lambda o: o * 255, r"pixels in \[0, 1\].*divide 0..255 frames by 255"),
    (lambda o: o - 0.5, r"pixels in \[0, 1\].*from -0.5.*undo the standardisation"),
])
def test_autoencoders_refuse_frames_that_are_not_pixels_in_0_1(make, match):
    obs = np.random.default_rng(0).random((4, 6, 64, 64), dtype=np.float32)
    model = Autoencoder(2, width=4)
    with pytest.raises(ValueError, match="train_obs must .*" + match):
        train_autoencoder(model, make(obs), obs, epochs=1, batch_size=2, progress=False)
    with pytest.raises(ValueError, match="val_obs must"):
        train_autoencoder(model, obs, make(obs), epochs=1, batch_size=2, progress=False)
    with pytest.raises(ValueError, match="obs must"):
        encode(model, make(obs))
    # float64 pixels in range are fine and encode like float32 ones
    np.testing.assert_array_equal(encode(model, obs.astype(np.float64)), encode(model, obs))


# ----- 3. integer kernel inputs ------------------------------------------------------------------
def test_rbf_on_integer_inputs_keeps_the_hyperparameters():
    x = torch.arange(3)[:, None]
    K = rbf(x, x, 1.7, 2.5)
    assert K.is_floating_point()
    expected = 2.5 * torch.exp(-0.5 * (x - x.T).double() ** 2 / 1.7 ** 2)
    torch.testing.assert_close(K.double(), expected, rtol=1e-6, atol=0)
    K64 = rbf(x, x.clone(), torch.tensor([1.7], dtype=DT), torch.tensor(2.5, dtype=DT))
    assert K64.dtype == DT
    torch.testing.assert_close(K64, expected)


# ----- 6. covariances that are not covariances ---------------------------------------------------
@pytest.mark.parametrize("cov, match", [
    (torch.diag(torch.tensor([1, 1, -0.3], dtype=DT)), "must be positive semi-definite.*-0.3"),
    (torch.diag(torch.tensor([1, 1, -0.6], dtype=DT)), "must be positive semi-definite.*-0.6"),
    (torch.tensor([[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], dtype=DT), "must be symmetric"),
    (torch.full((3, 3), float("nan"), dtype=DT), "contains NaN or inf"),
])
def test_moment_matching_refuses_an_input_covariance_that_is_not_one(cov, match):
    with pytest.raises(ValueError, match=r"cov \(the input covariance\) " + match):
        moment_matching(small_gp(), torch.zeros(1, 3, dtype=DT), cov[None])


def test_moment_matching_accepts_singular_and_rounded_covariances():
    gp = small_gp()
    zero = torch.zeros(2, 3, 3, dtype=DT)                       # a known input: no variance at all
    mean, cov, _ = moment_matching(gp, torch.zeros(2, 3, dtype=DT), zero)
    torch.testing.assert_close(mean, gp.predict(torch.zeros(2, 3, dtype=DT))[0])
    v = torch.tensor([[1.0, 2.0, 0.5]], dtype=DT)
    rank_one = (v.T @ v)[None] * (1 + 1e-12 * torch.randn(1, 3, 3, dtype=DT))  # asymmetric by rounding
    assert torch.isfinite(moment_matching(gp, torch.zeros(1, 3, dtype=DT), rank_one)[1]).all()


def test_the_expected_reward_refuses_a_negative_covariance():
    S = 3
    args = torch.zeros(S, dtype=DT), torch.zeros(S, dtype=DT), torch.eye(S, dtype=DT)
    with pytest.raises(ValueError, match=r"cov \(the state covariance\) must be positive semi-definite"):
        expected_saturating_reward(args[0], -3 * torch.eye(S, dtype=DT), args[1], args[2])
    with pytest.raises(ValueError, match=r"weight \(W of the reward\) must be symmetric"):
        expected_saturating_reward(args[0], torch.eye(S, dtype=DT), args[1],
                                   torch.triu(torch.ones(S, S, dtype=DT)))
    with pytest.raises(ValueError, match="cov must be"):
        expected_saturating_reward(args[0], torch.eye(2, dtype=DT), args[1], args[2])
    with pytest.raises(ValueError, match="positive semi-definite"):
        sigma_point_expectation(lambda s: s.sum(-1), args[0], -torch.eye(S, dtype=DT))
    assert expected_saturating_reward(args[0], torch.zeros(S, S, dtype=DT), *args[1:]).item() == 1.0


# ----- 7. NaN in planning ------------------------------------------------------------------------
def test_cem_refuses_objectives_that_return_nan_or_inf():
    for bad in (float("nan"), float("inf")):
        def objective(a, bad=bad):
            r = -a.square().sum((1, 2))
            r[3] = bad
            return r
        with pytest.raises(ValueError, match=r"returned NaN or inf for 1 of 20 candidates"):
            cem(objective, CEMConfig(3, 2, 20, 5), 1, (-1, 1), seed=0)
    with pytest.raises(ValueError, match="20 of 20"):
        cem(lambda a: torch.full((20,), float("nan")), CEMConfig(3, 2, 20, 5), 1, (-1, 1), seed=0)


class NaNModel(TrueDynamics):
    def predict_mean(self, states, actions, dtype=None):
        return super().predict_mean(states, actions, dtype) * float("nan")


def test_planning_names_a_model_or_a_reward_that_yields_nan():
    env = gymnasium.make("lgp/Pendulum-v0")
    s0 = torch.tensor([1.0, 0.0, 0.0], dtype=DT)
    actions = torch.zeros(4, 3, 1, dtype=DT)
    with pytest.raises(ValueError, match="dynamics model NaNModel predicted NaN"):
        planned_return(NaNModel(env), observed_reward(env), s0, actions)
    with pytest.raises(ValueError, match="reward .*returned NaN"):
        planned_return(TrueDynamics(env), lambda s, a: s[..., 0] * float("nan"), s0, actions)
    with pytest.raises(ValueError, match="dynamics model NaNModel predicted NaN"):
        mpc_episode(env, NaNModel(env), observed_reward(env), 3, CEMConfig(3, 1, 8, 2), progress=False)


# ----- 8. the planners' fast path checks its inputs ---------------------------------------------
def test_predict_mean_checks_shapes_and_values_like_predict():
    gp = small_gp()
    x = torch.randn(5, 3, dtype=DT)
    with torch.no_grad():
        torch.testing.assert_close(gp.predict_mean(x), gp.predict(x)[0])
        with pytest.raises(ValueError, match=r"\(M, 3\).*got shape \(3,\).*x\[None\]"):
            gp.predict_mean(x[0])
        with pytest.raises(ValueError, match=r"got shape \(5, 4\)"):
            gp.predict_mean(torch.randn(5, 4, dtype=DT))
        with pytest.raises(ValueError, match="test_x contains NaN"):
            gp.predict_mean(torch.full((2, 3), float("nan"), dtype=DT))
        torch.testing.assert_close(gp.predict_mean(x.numpy()), gp.predict_mean(x))


def test_gp_dynamics_checks_states_actions_and_targets():
    rng = np.random.default_rng(0)
    s, a = rng.normal(size=(12, 3)), rng.normal(size=(12, 1))
    model = GPDynamics(3, 1)
    model.set_data(s, a, s + 0.1)
    with pytest.raises(ValueError, match=r"actions must be \(12, 1\)"):
        model.predict_mean(s, a[:5])
    with pytest.raises(ValueError, match=r"next_states must be \(12, 3\).*got shape \(12,\)"):
        model.one_step_rmse(s, a, s[:, 0])
    with pytest.raises(ValueError, match=r"next_states must be \(3, 3\)"):
        model.one_step_rmse(s[:3], a[:3], s[:3, :1])     # (B, 1) used to broadcast silently


# ----- 12. a learning rate that makes the fit diverge --------------------------------------------
@pytest.mark.parametrize("lr, match", [(30.0, "the loss rose from"), (1e6, "outputscale.*at iteration")])
def test_a_diverging_gp_fit_is_refused_and_the_hyperparameters_restored(lr, match):
    gp = small_gp()
    before = {k: v.clone() for k, v in gp.state_dict().items()}
    with pytest.raises(FitDivergedError, match=f"lr={re.escape(f'{lr:g}')}.*{match}.*smaller lr"):
        gp.fit(100, lr=lr, progress=False)
    for k, v in gp.state_dict().items():
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
    h = gp.fit(50, lr=0.1, progress=False)                  # the thesis's lr still works
    assert h["loss"][-1] < h["loss"][0]


def test_a_short_fit_from_converged_hyperparameters_is_not_divergence():
    from lgp_minimal.testing import random_gp
    gp = random_gp(0, N=60)
    gp.fit(3000, lr=0.1, progress=False)
    for k in (1, 2, 3, 5):                 # Adam's first steps wander a little from an optimum
        gp.fit(k, lr=0.1, progress=False)


def test_an_indefinite_kernel_during_a_fit_restores_the_hyperparameters():
    x = torch.linspace(0, 1, 200)[:, None]
    gp = GP(x, torch.sin(6 * x[:, 0]), noise_bound=0.0, noise=1e-3, dtype=torch.float32)
    before = {k: v.clone() for k, v in gp.state_dict().items()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(NotPositiveDefiniteError, match="GP.fit at iteration .*back at their values"):
            gp.fit(300, lr=0.5, progress=False)
    for k, v in gp.state_dict().items():
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)


# ----- 2, 4, 5, 10, 11. stored artefacts -----------------------------------------------------------
def test_a_checkpoint_with_flipped_bytes_is_refused_naming_it(tmp_path):
    path = tmp_path / "run.pt"
    save_checkpoint({"w": torch.arange(10000, dtype=torch.float32), "epoch": 3, "seed": 0}, path)
    assert load_checkpoint(path, {"seed": 0})["epoch"] == 3
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"run.pt is damaged \(its sha256 does not match.*delete it"):
        read_checkpoint(path)
    path.write_bytes(bytes(data[: len(data) // 3]))           # truncated
    with pytest.raises(ValueError, match="run.pt is damaged"):
        read_checkpoint(path)


def test_a_checkpoint_from_before_checksums_loads_with_one_warning_and_is_not_rewritten(tmp_path):
    path = tmp_path / "old.pt"
    torch.save({"epoch": 2, "seed": 0}, path)
    before = path.read_bytes()
    with pytest.warns(RuntimeWarning, match="old.pt has no checksum"):
        assert read_checkpoint(path)["epoch"] == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")                           # once per file and process
        with pytest.raises(ValueError, match="other settings"):
            load_checkpoint(path, {"seed": 1})
    assert path.read_bytes() == before                           # reading never writes
    other = tmp_path / "tensor.pt"
    torch.save(torch.arange(3), other)
    with pytest.raises(ValueError, match="not a training checkpoint"):
        read_checkpoint(other)


def test_a_read_only_cache_fails_before_the_work(tmp_path, monkeypatch):
    import lgp_minimal.data as data
    monkeypatch.setenv("LGP_CACHE", str(read_only_parent(tmp_path)))
    generate = data._generate
    monkeypatch.setattr(data, "_generate", lambda *a, **k: pytest.fail("generated before the check"))
    with pytest.raises(NotWritableError, match=r"cannot write the data cache in .*a-file/cache.*LGP_CACHE.*cache=False"):
        collect_rollouts("lgp/Pendulum-v0", 2, 3, seed=0, progress=False)
    obs = np.random.default_rng(0).random((4, 6, 64, 64), dtype=np.float32)
    with pytest.raises(NotWritableError, match="cannot write the training checkpoint"):
        train_autoencoder(Autoencoder(2, width=4), obs, obs, epochs=1, batch_size=2, progress=False,
                          checkpoint=read_only_parent(tmp_path / "x") / "ae.pt")
    monkeypatch.setattr(data, "_generate", generate)
    r = collect_rollouts("lgp/Pendulum-v0", 2, 3, seed=0, progress=False, cache=False)
    assert r.frames.shape[:2] == (2, 5)


def test_cache_folders_from_the_environment_expand_the_home_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("LGP_CACHE", "~/lgpcache")
    assert cache_dir() == tmp_path / "lgpcache"
    monkeypatch.setenv("LGP_CACHE", "$HOME/other")
    assert cache_dir() == tmp_path / "other"
    monkeypatch.setenv("LGP_CACHE", "$LGP_NO_SUCH_VARIABLE/cache")
    with pytest.raises(ValueError, match="LGP_CACHE=.*not set"):
        cache_dir()


def test_a_damaged_data_cache_is_generated_again_with_one_line(tmp_path):
    a = collect_rollouts("lgp/Pendulum-v0", 2, 3, seed=0, progress=False)
    (path,) = (tmp_path / "cache").glob("*.npz")
    path.write_bytes(path.read_bytes()[:200])
    with pytest.warns(UserWarning, match=f"data cache {path} is damaged.*generating it again"):
        b = collect_rollouts("lgp/Pendulum-v0", 2, 3, seed=0, progress=False)
    np.testing.assert_array_equal(a.frames, b.frames)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                     # replaced: the next read is clean
        collect_rollouts("lgp/Pendulum-v0", 2, 3, seed=0, progress=False)


FILL = """
import sys
from lgp_minimal.autoencoders import Autoencoder, train_autoencoder
from lgp_minimal.data import collect_rollouts
r = collect_rollouts("lgp/Pendulum-v0", 3, 6, seed=5, progress=False)
obs = r.observation_batch([0, 1, 2, 0], [0, 1, 2, 3])
h = train_autoencoder(Autoencoder(2, width=4), obs, obs, epochs=3, batch_size=2, progress=False,
                      checkpoint=sys.argv[1])
print(r.frames.sum(), h["best_epoch"])
"""


def test_two_processes_filling_the_same_cache_entry_and_checkpoint_both_succeed(tmp_path):
    env = {**os.environ, "LGP_CACHE": str(tmp_path / "shared"), "PYTHONPATH": str(ROOT)}
    ckpt = tmp_path / "shared" / "ae.pt"
    runs = [subprocess.Popen([sys.executable, "-c", FILL, str(ckpt)], env=env, cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    outputs = [run.communicate(timeout=240) for run in runs]
    for run, (out, err) in zip(runs, outputs):
        assert run.returncode == 0, err[-2000:]
    assert outputs[0][0].split()[0] == outputs[1][0].split()[0]      # the same data
    assert len(list((tmp_path / "shared").glob("*.npz"))) == 1
    assert not list((tmp_path / "shared").glob("*.tmp"))            # no temporary file left
    assert read_checkpoint(ckpt)["epoch"] == 3
    mode = 0o666 & ~files._UMASK                                   # as open() creates files
    assert all(stat.S_IMODE(p.stat().st_mode) == mode for p in (tmp_path / "shared").glob("*.*"))


# ----- 9. results files --------------------------------------------------------------------------
def test_a_damaged_results_file_is_named_and_does_not_stop_the_summary(tmp_path):
    save_result("04_3", [{"quantity": "q", "value": 1.0}], budget="ci", seed=0, wall_time_s=1.0,
                results_dir=tmp_path)
    save_result("05_5", [{"quantity": "q", "value": 2.0}], budget="ci", seed=0, wall_time_s=1.0,
                results_dir=tmp_path)
    assert not list(tmp_path.glob("*.tmp"))
    damaged = tmp_path / "05_5.json"
    damaged.write_text(damaged.read_text()[:40])
    with pytest.warns(RuntimeWarning, match="05_5.json is damaged.*run its chapter"):
        records = load_results(tmp_path)
    assert [r["chapter"] for r in records] == ["04_3"]
    with pytest.raises(DamagedRecordError, match="05_5.json is damaged"):
        load_record("05_5", tmp_path)
    (tmp_path / "06.json").write_text("[1, 2]")
    with pytest.raises(DamagedRecordError, match="06.json is not a record"):
        load_record("06", tmp_path)


def test_a_posterior_checks_its_inputs_like_the_gp():
    import numpy as np
    import torch

    from lgp_minimal import GP
    gp = GP(torch.randn(10, 3, dtype=torch.float64), torch.randn(10, dtype=torch.float64))
    post = gp.posterior()
    for predict in (post.predict_mean, lambda x: post.predict(x)[0]):
        with pytest.raises(ValueError, match=r"x_star must be \(M, 3\).*one input: x\[None\]"):
            predict(torch.zeros(3, dtype=torch.float64))
        with pytest.raises(ValueError, match=r"x_star must be \(M, 3\)"):
            predict(torch.zeros(4, 2, dtype=torch.float64))
        with pytest.raises(ValueError, match="NaN or inf"):
            predict(torch.full((2, 3), float("nan"), dtype=torch.float64))
        with pytest.raises(ValueError, match="real tensor"):
            predict(torch.zeros(2, 3, dtype=torch.bool))
        x = np.random.default_rng(0).normal(size=(4, 3))          # numpy is taken as it is
        assert torch.allclose(predict(x), gp.predict(torch.from_numpy(x))[0])


def test_retrain_values_it_does_not_understand_are_refused(monkeypatch):
    from lgp_minimal.trained_models import retrain_requested
    for value, meant in (("1", True), ("yes", True), ("0", False), ("", False), (" False ", False)):
        monkeypatch.setenv("LGP_RETRAIN", value)
        assert retrain_requested() is meant, value
    monkeypatch.setenv("LGP_RETRAIN", "ture")
    with pytest.raises(ValueError, match="LGP_RETRAIN='ture' is not understood"):
        retrain_requested()


def test_an_empty_only_is_a_usage_error(capsys):
    from lgp_minimal.__main__ import main
    for command in (["book", "--only", ""], ["models", "--only", " "]):
        with pytest.raises(SystemExit) as exit_:
            main(command)
        assert exit_.value.code == 2 and "--only needs non-empty names" in capsys.readouterr().err


def test_a_joint_config_names_each_field_it_cannot_use():
    from lgp_minimal.latent_training import JointConfig
    base = dict(epochs=2, batch_size=8, evidence=16, width=4)
    JointConfig(**base, lr=1e-3, gp_lr=(0.1, 0.01), turn_epoch=1.5, seed=3, probabilistic=True, objective="kl")
    for change, match in ((dict(lr=float("nan")), "lr must be"), (dict(lr=-1e-3), "lr must be"),
                          (dict(gp_lr=(0.1,)), "gp_lr must be two"), (dict(gp_lr=(0.1, float("inf"))), "gp_lr must be two"),
                          (dict(turn_epoch=-1), "turn_epoch must be"), (dict(seed=1.5), "seed must be"),
                          (dict(seed=-1), "seed must be"), (dict(probabilistic="yes"), "probabilistic must be"),
                          (dict(prediction="1"), "prediction must be")):
        with pytest.raises(ValueError, match=match):
            JointConfig(**base, **change)


def test_joint_training_refuses_an_empty_validation_set_before_training():
    from lgp_minimal.latent_training import JointConfig, train_joint
    from lgp_minimal.recipes import joint_data
    from lgp_minimal import get_budget
    train, val, _ = joint_data("lgp/Pendulum-v0", get_budget("ci"), progress=False)
    empty = train.split(0, train.n_rollouts)[0]
    with pytest.raises(ValueError, match="val holds no transitions"):
        train_joint("lgp/Pendulum-v0", train, empty, JointConfig(epochs=1, batch_size=8, evidence=16, width=4),
                    progress=False)


def test_the_store_check_names_a_missing_store_a_missing_file_and_a_folder_in_its_place(tmp_path):
    import json

    from lgp_minimal import store
    assert "does not exist" in store.verify(tmp_path / "nowhere")[0]
    (tmp_path / "file").write_text("x")
    assert "is not a folder" in store.verify(tmp_path / "file")[0]
    (tmp_path / "empty").mkdir()
    assert "has no manifest.json" in store.verify(tmp_path / "empty")[0]
    folder = tmp_path / "store"
    folder.mkdir()
    entries = {"k1": {"name": "gone", "file": "gone.pt", "sha256": "0" * 64},
               "k2": {"name": "dir", "file": "dir.pt", "sha256": "0" * 64}}
    (folder / "manifest.json").write_text(json.dumps({"notes": [], "models": entries}))
    (folder / "dir.pt").mkdir()
    problems = store.verify(folder)
    assert len(problems) == 2 and "missing" in problems[0] and "a folder, not a file" in problems[1]
