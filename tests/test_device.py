"""Where the networks train: ``get_device`` ($LGP_DEVICE) and the ``device`` argument of the two
training loops (``train_autoencoder``, ``train_joint``).

On a machine without a GPU the CUDA tests are skipped (pytest reports them); on one with a GPU
(``pytest tests/test_device.py``) they train the same tiny models on the GPU and on the CPU and
compare them, and check that everything handed back (models, checkpoints, snapshots) is on the CPU.
"""
import numpy as np
import pytest
import torch

from lgp_minimal import get_device
from lgp_minimal.autoencoders import Autoencoder, reparametrize, train_autoencoder
from lgp_minimal.checkpoint import read_checkpoint
from lgp_minimal.data import collect_rollouts
from lgp_minimal.latent_training import JointConfig, train_joint

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
# cuDNN convolutions run in TF32 by default on recent GPUs (about 3 decimal digits per product), so
# after two epochs the GPU's validation losses agree with the CPU's to about a percent, not bitwise
GPU_RTOL = 2e-2
TINY = JointConfig(epochs=2, batch_size=16, evidence=20, width=4, seed=0)


@pytest.fixture(scope="module")
def sequences():
    return collect_rollouts("lgp/Pendulum-v0", 6, 8, seed=3, progress=False).split(4, 2)


@pytest.fixture(scope="module")
def observations(sequences):
    train, val = sequences
    return (torch.from_numpy(train.observations.reshape(-1, 6, 64, 64)),
            torch.from_numpy(val.observations.reshape(-1, 6, 64, 64)))


def _devices(tensors):
    return {t.device.type for t in tensors}


def test_get_device_reads_lgp_device_and_names_the_fix(monkeypatch):
    monkeypatch.delenv("LGP_DEVICE", raising=False)
    assert get_device() == torch.device("cpu") and get_device("cpu") == torch.device("cpu")
    monkeypatch.setenv("LGP_DEVICE", "cpu")
    assert get_device() == torch.device("cpu")
    monkeypatch.setenv("LGP_DEVICE", "gpu")
    with pytest.raises(ValueError, match=r"unknown device 'gpu' \(from \$LGP_DEVICE\); use cpu, cuda"):
        get_device()
    with pytest.raises(ValueError, match="not supported"):
        get_device("meta")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="not available on this machine.*unset LGP_DEVICE"):
            get_device("cuda")


def test_the_book_refuses_an_unavailable_device_before_running_a_chapter(capsys):
    from lgp_minimal.__main__ import main

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(SystemExit) as exit_info:
        main(["book", "--device", "cuda", "--only", "03_3", "--budget", "ci"])
    assert exit_info.value.code == 2
    assert "not available on this machine" in capsys.readouterr().err


def test_noise_comes_from_the_generator_wherever_the_mean_is():
    mean, logvar = torch.zeros(3, 2), torch.zeros(3, 2)
    a = reparametrize(mean, logvar, torch.Generator().manual_seed(5))
    b = reparametrize(mean, logvar, torch.Generator().manual_seed(5))
    assert torch.equal(a, b) and a.device == mean.device


def test_training_on_the_cpu_device_is_the_default(observations, sequences, tmp_path):
    obs_train, obs_val = observations
    weights = []
    for device in (None, "cpu"):
        torch.manual_seed(0)
        model = Autoencoder(3, variational=True, width=4)
        train_autoencoder(model, obs_train, obs_val, epochs=1, batch_size=8, seed=0, device=device,
                          checkpoint=tmp_path / f"ae-{device}.pt", progress=False)
        weights.append(model.state_dict())
    for k, v in weights[0].items():
        assert torch.equal(v, weights[1][k]), k
    train, val = sequences
    joint = [train_joint("lgp/Pendulum-v0", train, val, TINY, device=d, progress=False)[0]
             for d in (None, "cpu")]
    for k, v in joint[0].state_dict().items():
        assert torch.equal(v, joint[1].state_dict()[k]), k
    saved = read_checkpoint(tmp_path / "ae-cpu.pt")
    assert _devices(saved["model"].values()) == _devices(saved["best_model"].values()) == {"cpu"}


@needs_cuda
def test_autoencoders_train_on_cuda_like_on_the_cpu(observations, tmp_path):
    obs_train, obs_val = observations
    for variational in (False, True):
        runs = {}
        for device in ("cpu", "cuda"):
            torch.manual_seed(0)
            model = Autoencoder(3, variational=variational, width=4)
            h = train_autoencoder(model, obs_train, obs_val, epochs=2, batch_size=8, seed=0,
                                  device=device, snapshot_epochs=(1,),
                                  checkpoint=tmp_path / f"{variational}-{device}.pt", progress=False)
            assert _devices(model.parameters()) == {"cpu"}            # handed back on the CPU
            assert _devices(h["snapshots"][1].values()) == {"cpu"}
            runs[device] = h["val_loss"]
        np.testing.assert_allclose(runs["cuda"], runs["cpu"], rtol=GPU_RTOL)
        # a checkpoint written on the GPU resumes on the CPU
        torch.manual_seed(0)
        model = Autoencoder(3, variational=variational, width=4)
        h = train_autoencoder(model, obs_train, obs_val, epochs=3, batch_size=8, seed=0,
                              checkpoint=tmp_path / f"{variational}-cuda.pt", progress=False)
        assert len(h["val_loss"]) == 3 and np.isfinite(h["val_loss"]).all()


@needs_cuda
@pytest.mark.parametrize("objective, probabilistic, prediction", [("mll", False, 1.0), ("kl", True, 0.0)])
def test_joint_models_train_on_cuda_like_on_the_cpu(sequences, tmp_path, objective, probabilistic,
                                                    prediction):
    train, val = sequences
    config = TINY.replace(objective=objective, probabilistic=probabilistic, prediction=prediction)
    runs = {}
    for device in ("cpu", "cuda"):
        model, h = train_joint("lgp/Pendulum-v0", train, val, config, device=device,
                               checkpoint=tmp_path / f"{objective}-{device}.pt", progress=False)
        gp = model.gp_dynamics.gp
        assert _devices(list(model.parameters()) + [gp.train_x, gp.train_y]) == {"cpu"}
        s = model.encode(torch.from_numpy(val.observations[:, 0]))
        assert model.predict_mean(s, torch.zeros(len(s), 1)).device.type == "cpu"
        runs[device] = h["val_one_step"]
    np.testing.assert_allclose(runs["cuda"], runs["cpu"], rtol=GPU_RTOL)
    resumed, h = train_joint("lgp/Pendulum-v0", train, val, config.replace(epochs=3, turn_epoch=config.turn),
                             checkpoint=tmp_path / f"{objective}-cuda.pt", progress=False)
    assert len(h["val_one_step"]) == 3 and np.isfinite(h["val_one_step"]).all()
