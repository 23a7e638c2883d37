"""The store of trained models: keys that change with every setting, files that reproduce bit for
bit, and stored files that are refused, never loaded, when damaged, swapped or listed wrongly."""
import json
import shutil

import numpy as np
import pytest
import torch

from lgp_minimal import get_budget, recipes, store, trained_models
from lgp_minimal.__main__ import main
from lgp_minimal.recipes import autoencoder_recipe, joint_recipe
from lgp_minimal.trained_models import get_model

MB = 1e6
STORE_LIMIT_MB = 45          # the store is plain files in git (three systems: 41.7 MB with the Acrobot's)


def tiny_budget():
    return get_budget("ci").replace(train_rollouts=3, val_rollouts=2, test_rollouts=2, rollout_length=10,
                                    ae_epochs=1, ae_width=4, joint_sequences=3, joint_transitions=8,
                                    joint_epochs=1, gp_evidence=16, joint_batch_size=16, dynamics_rollouts=3,
                                    dynamics_length=10, dynamics_iterations=3)


@pytest.fixture
def tmp_store(tmp_path, monkeypatch):
    monkeypatch.setenv("LGP_STORE", str(tmp_path / "store"))
    monkeypatch.setenv("LGP_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LGP_RETRAIN", raising=False)
    return tmp_path / "store"


def weights_equal(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_keys_are_canonical_and_change_with_every_setting():
    config = {"a": 1, "b": {"c": [1, 2], "d": 0.001}, "e": None, "f": "x"}
    assert store.artefact_key(config) == store.artefact_key({"f": "x", "e": None, "b": {"d": 0.001, "c": [1, 2]}, "a": 1})
    variants = [{**config, "a": 2}, {**config, "b": {"c": [2, 1], "d": 0.001}},
                {**config, "b": {"c": [1, 2], "d": 0.002}}, {**config, "e": 0}, {**config, "f": "y"},
                {**config, "g": 1}]
    keys = {store.artefact_key(v) for v in variants}
    assert len(keys) == len(variants) and store.artefact_key(config) not in keys
    with pytest.raises(ValueError):
        store.artefact_key({"a": float("nan")})


def test_a_recipe_key_follows_what_sets_the_weights_and_nothing_else():
    budget = get_budget("cpu")
    key = autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget, 1).key
    for change in (dict(ae_epochs=21), dict(ae_width=16), dict(ae_batch_size=32), dict(train_rollouts=99),
                   dict(val_rollouts=19), dict(rollout_length=31)):
        assert autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget.replace(**change), 1).key != key, change
    assert autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget, 2).key != key
    assert autoencoder_recipe("lgp/Pendulum-v0", "beta-VAE, beta=10", budget, 1).key != key
    assert autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget.replace(cem_candidates=7), 1).key == key
    joint = joint_recipe("lgp/Pendulum-v0", budget, 1)
    assert joint_recipe("lgp/Pendulum-v0", budget, 1, prediction=0.0).key != joint.key
    assert joint_recipe("lgp/Pendulum-v0", budget.replace(gp_evidence=999), 1).key != joint.key
    # the warm start is part of the key: another autoencoder recipe, another joint model
    assert joint_recipe("lgp/Pendulum-v0", budget.replace(ae_epochs=21), 1).key != joint.key
    assert joint.init_from == autoencoder_recipe("lgp/Pendulum-v0", "AE", budget, budget.ae_seeds[0])
    # a reward model follows its joint model and its own seed
    reward = recipes.reward_recipe(joint)
    assert recipes.reward_recipe(joint_recipe("lgp/Pendulum-v0", budget, 2)).key != reward.key
    assert recipes.reward_recipe(joint, seed=1).key != reward.key and "(seed 1)" in recipes.reward_recipe(joint, 1).name
    with pytest.raises(ValueError, match="joint model's recipe"):
        recipes.reward_recipe(recipes.refit_recipe("lgp/Pendulum-v0", budget, 1))
    with pytest.raises(ValueError, match="seed must be"):
        recipes.reward_recipe(joint, seed=-1)


def test_a_tiny_model_is_stored_reloaded_verified_and_reproduced_bit_for_bit(tmp_store, tmp_path, monkeypatch):
    budget = tiny_budget()
    for recipe in (autoencoder_recipe("lgp/Pendulum-v0", "AE", budget, budget.ae_seeds[0]),
                   joint_recipe("lgp/Pendulum-v0", budget, 0), recipes.refit_recipe("lgp/Pendulum-v0", budget, 0),
                   recipes.separate_recipe("lgp/Pendulum-v0", budget),
                   recipes.physical_gp_recipe("lgp/CartPole-v0", budget, action_repeat=3),
                   recipes.reward_recipe(joint_recipe("lgp/Pendulum-v0", budget, 0))):
        trained = get_model(recipe, progress=False)
        assert trained.source == "trained"
        if recipe.kind not in recipes.NETWORK_KINDS:                 # a GP fit is cached too
            assert get_model(recipe, progress=False).source == "cache"
        entry = trained_models.store_model(recipe, trained.model, trained.history, "ci", trained.seconds)
        assert entry["config"] == recipe.spec and entry["validation"]
        loaded = get_model(recipe, progress=False)
        assert loaded.source == "store" and weights_equal(loaded.model, trained.model)
        for k, v in trained.history.items():
            if isinstance(v, np.ndarray) and k != "epoch_time_s":
                np.testing.assert_array_equal(loaded.history[k], v, err_msg=k)
        if recipe.kind == "autoencoder":
            assert set(loaded.history["snapshots"]) == set(recipe.config["snapshot_epochs"]) == {1}
        elif recipe.kind == "reward":                             # the same reward everywhere
            z, a = torch.randn(4, 3), torch.randn(4, 1)
            assert torch.equal(loaded.model(z, a), trained.model(z, a))
            assert loaded.history["best_epoch"] == trained.history["best_epoch"] >= 1
        else:                                                     # the GP's evidence came with it
            S = 5 if recipe.kind == "physical_gp" else 3
            z, a = torch.randn(4, S, dtype=torch.float64), torch.randn(4, 1, dtype=torch.float64)
            assert torch.equal(loaded.model.predict_mean(z, a), trained.model.predict_mean(z, a))
        # retrained from scratch elsewhere, the stored file comes out identical, byte for byte
        monkeypatch.setenv("LGP_CACHE", str(tmp_path / f"cache-{recipe.kind}-again"))
        again = get_model(recipe, progress=False, use_store=False)
        assert again.source == "trained"
        other = trained_models.store_model(recipe, again.model, again.history, "ci", again.seconds,
                                    folder=tmp_path / "store-again")
        assert other["sha256"] == entry["sha256"]
    assert store.verify() == []


def test_damaged_swapped_or_missing_stored_files_are_refused_with_the_file_and_the_fix(tmp_store):
    budget = tiny_budget()
    ae_recipe = autoencoder_recipe("lgp/Pendulum-v0", "AE", budget, 0)
    vae_recipe = autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget, 0)
    for r in (ae_recipe, vae_recipe):
        got = get_model(r, progress=False)
        trained_models.store_model(r, got.model, got.history, "ci", got.seconds)
    manifest = store.read_manifest()
    path = tmp_store / manifest["models"][ae_recipe.key]["file"]
    good = path.read_bytes()

    data = bytearray(good)
    data[len(data) // 2] ^= 0xFF                              # one flipped byte
    path.write_bytes(bytes(data))
    with pytest.raises(store.StoreError, match=f"{path.name}.*damaged or was changed.*make models"):
        get_model(ae_recipe, progress=False)
    assert store.verify() and "damaged" in store.verify()[0]

    path.write_bytes(good[:1000])                             # truncated, with a matching hash
    entry = manifest["models"][ae_recipe.key]
    store.write_manifest({**manifest, "models": {**manifest["models"],
                                                  ae_recipe.key: {**entry, "sha256": store.file_sha256(path)}}})
    with pytest.raises(store.StoreError, match=f"{path.name} cannot be read"):
        get_model(ae_recipe, progress=False)

    vae_file = tmp_store / manifest["models"][vae_recipe.key]["file"]
    shutil.copy(vae_file, path)                               # another model's file, hash updated
    store.write_manifest({**manifest, "models": {**manifest["models"],
                                                  ae_recipe.key: {**entry, "sha256": store.file_sha256(path)}}})
    with pytest.raises(store.StoreError, match="holds another model"):
        get_model(ae_recipe, progress=False)

    path.unlink()
    with pytest.raises(store.StoreError, match="missing.*git checkout"):
        get_model(ae_recipe, progress=False)

    (tmp_store / "manifest.json").write_text("{not json")
    with pytest.raises(store.StoreError, match="manifest.json is not valid JSON"):
        get_model(ae_recipe, progress=False)


def test_a_damaged_cached_fit_is_fitted_again(tmp_store, tmp_path):
    recipe = recipes.physical_gp_recipe("lgp/Pendulum-v0", tiny_budget())
    first = get_model(recipe, progress=False)
    cached = tmp_path / "cache" / "fits" / f"{recipe.slug}.pt"
    cached.write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="cached fit of Pendulum GP on physical states.*fitting it again"):
        again = get_model(recipe, progress=False)
    assert again.source == "trained" and weights_equal(again.model, first.model)


def test_a_second_process_waits_for_the_one_training_a_model_and_loads_its_result(tmp_store, tmp_path):
    import subprocess
    import sys

    recipe = recipes.physical_gp_recipe("lgp/Pendulum-v0", tiny_budget())
    lock, released = tmp_path / "cache" / "locks" / f"{recipe.key}.lock", tmp_path / "released"
    # a process that holds the lock, as one fitting the model would, and marks when it lets go
    holder = subprocess.Popen([sys.executable, "-c", "import pathlib, sys, time; from lgp_minimal.files import exclusive\n"
                               "with exclusive(sys.argv[1]):\n    print('held', flush=True); time.sleep(2)\n"
                               "    pathlib.Path(sys.argv[2]).write_text('done')", str(lock), str(released)],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    first = get_model(recipe, progress=False)
    assert released.exists(), "get_model went on while another process held the model's lock"
    holder.wait()
    again = get_model(recipe, progress=False)
    assert first.source == "trained" and again.source == "cache" and weights_equal(again.model, first.model)


def test_a_stored_model_is_served_only_for_its_own_settings_and_not_when_retraining(tmp_store, monkeypatch):
    budget = tiny_budget()
    recipe = autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget, 0)
    got = get_model(recipe, progress=False)
    trained_models.store_model(recipe, got.model, got.history, "ci", got.seconds)
    assert get_model(recipe, progress=False).source == "store"
    other = get_model(autoencoder_recipe("lgp/Pendulum-v0", "beta-VAE, beta=10", budget, 0), progress=False)
    assert other.source == "trained" and other.model.beta == 10.0
    assert get_model(autoencoder_recipe("lgp/Pendulum-v0", "VAE", budget, 1), progress=False).source == "trained"
    monkeypatch.setenv("LGP_RETRAIN", "1")
    assert get_model(recipe, progress=False).source == "cache"       # this machine's own run


def test_recipe_configurations_are_plain_json():
    recipe = joint_recipe("lgp/Pendulum-v0", get_budget("ci"), 0)
    assert json.loads(json.dumps(recipe.config)) == recipe.config and recipe.config["gp_lr"] == [1e-5, 0.05]
    assert recipes.training_config(recipe).gp_lr == (1e-5, 0.05)
    with pytest.raises(ValueError, match="unknown recipe kind"):
        recipes.Recipe("x", "gan", {})


def test_the_books_store_holds_every_cpu_model_intact_and_fits_in_git():
    manifest = store.read_manifest()
    budget = get_budget(recipes.STORED_BUDGET)
    wanted = recipes.book_recipes(budget)
    missing = [r.name for r in wanted if r.key not in manifest["models"]]
    assert not missing, f"the store lacks {missing}; run `make models`"
    for r in wanted:
        entry = manifest["models"][r.key]
        assert entry["config"] == r.spec and entry["name"] == r.name and entry["budget"] == budget.name
        assert {"code", "machine", "device", "seconds", "date"} <= set(entry["trained"])
        assert entry["validation"] and entry["sha256"] and entry["file"].endswith(f"{r.key}.pt")
    assert store.verify() == []
    total = sum(e["bytes"] for e in manifest["models"].values())
    assert total < STORE_LIMIT_MB * MB, f"the store holds {total / MB:.1f} MB"
    assert any("identical bit for bit" in note for note in manifest["notes"])


def test_the_models_command_checks_the_store(tmp_store, capsys):
    assert main(["models", "--check", "--budget", "ci"]) == 1            # an empty store
    assert "not stored: Pendulum VAE, seed 0" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["models", "--budget", "ci", "--only", "no such model"])


def test_unserved_names_models_outside_the_recipes_and_unstored_cpu_models(tmp_store, monkeypatch):
    budget = get_budget("cpu")
    recipe = autoencoder_recipe("lgp/Pendulum-v0", "AE", budget, 1)
    fake = trained_models.Obtained(recipe, None, {}, "cache", 0.0)
    assert "not loaded from the store" in trained_models.unserved([fake], budget)[0]
    monkeypatch.setenv("LGP_RETRAIN", "1")
    assert trained_models.unserved([fake], budget) == []
    odd = trained_models.Obtained(autoencoder_recipe("lgp/Pendulum-v0", "AE", budget, 7), None, {}, "trained", 0.0)
    assert "not among recipes.book_recipes" in trained_models.unserved([odd], budget)[0]
    assert json.loads(json.dumps(recipe.spec)) == recipe.spec           # plain JSON
