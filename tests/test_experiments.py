"""The control agents (agents.py) and the experiments whose records chapter 5.8 renders."""
import re
import runpy
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal import get_budget
from lgp_minimal.agents import hold_angle, returns_summary, run_episodes
from lgp_minimal.recipes import cem_config
from lgp_minimal.results import EXPERIMENTS_DIR, experiment_markdown, load_record, save_result
from lgp_minimal.true_dynamics import TrueDynamics, observed_reward

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = sorted((ROOT / "experiments").glob("*.py"))


def test_run_episodes_uses_the_budget_and_seeds_each_episode():
    budget = get_budget("ci").replace(control_steps=3)
    env = gymnasium.make("lgp/Pendulum-v0")
    model, reward = TrueDynamics(env), observed_reward(env)
    runs = run_episodes(env, model, reward, budget, episodes=2)
    assert len(runs) == 2 and all(len(r["actions"]) == 3 for r in runs)
    again = run_episodes(env, model, reward, budget, episodes=1)
    assert again[0]["return"] == runs[0]["return"]            # episode 0 has seed 0 every time
    later = run_episodes(env, model, reward, budget, episodes=1, first_seed=1)
    assert later[0]["return"] == runs[1]["return"]            # first_seed moves the seeds along
    mean, std, returns = returns_summary(runs)
    assert mean == pytest.approx(returns.mean()) and std == pytest.approx(returns.std())
    fewer = run_episodes(env, model, reward, budget, episodes=1, config=cem_config(budget).replace(candidates=7, elites=2))
    assert fewer[0]["return"] != runs[0]["return"]            # the config reaches the planner
    assert cem_config(budget).candidates == budget.cem_candidates
    with pytest.raises(ValueError, match="episodes must be at least 1"):
        run_episodes(env, model, reward, budget, episodes=0)


def test_hold_angle_wraps_the_angle_around_upright():
    states = np.zeros((30, 2))
    states[:, 0] = 2 * np.pi + np.radians(10.0)               # ten degrees past upright, wrapped once
    assert hold_angle({"states": states}) == pytest.approx(10.0)


def test_experiment_markdown_says_how_to_produce_a_missing_record(tmp_path):
    assert "python experiments/nothing.py" in experiment_markdown("nothing", tmp_path)
    save_result("thing", [{"quantity": "q", "value": 1.5, "note": "n"}], budget="ci", seed=0,
                wall_time_s=60.0, results_dir=tmp_path, provenance={"machine": "m", "code": "c"})
    text = experiment_markdown("thing", tmp_path)
    assert "budget `ci`" in text and "1.0 min on m, c" in text and "| q | 1.5 | n |" in text
    assert "built on another processor" in text                   # m is not this build's machine
    from lgp_minimal.provenance import machine
    from lgp_minimal.results import build_differs, provenance
    assert build_differs(provenance("x.py", 0.0)) == ""
    other_threads = re.sub(r", \d+ torch threads", ", 7 torch threads", machine())
    assert build_differs({"machine": other_threads, "code": "an older commit"}) == ""   # threads and code: no note


def test_a_record_made_with_other_stored_models_than_the_stores_is_flagged(tmp_path):
    from lgp_minimal import store
    from lgp_minimal.results import stale_models
    key, entry = next(iter(store.read_manifest()["models"].items()))
    same = {"provenance": {"models": {key: {"name": entry["name"], "sha256": entry["sha256"]}}}}
    assert stale_models(same) == [] and stale_models({"provenance": {}}) == []
    changed = {"provenance": {"models": {key: {"name": entry["name"], "sha256": "0" * 64},
                                         "0" * 16: {"name": "a model the store dropped", "sha256": "1" * 64}}}}
    assert sorted(stale_models(changed)) == sorted([entry["name"], "a model the store dropped"])
    save_result("thing", [{"quantity": "q", "value": 1.5, "note": "n"}], budget="cpu", seed=0, wall_time_s=1.0,
                results_dir=tmp_path, provenance=changed["provenance"])
    text = experiment_markdown("thing", tmp_path)
    assert "made with stored models that have changed since" in text and "python experiments/thing.py" in text


def test_every_shipped_record_was_made_with_the_stored_models_the_book_serves():
    from lgp_minimal.results import stale_models
    stale = {s.stem: stale_models(load_record(s.stem, EXPERIMENTS_DIR)) for s in EXPERIMENTS}
    assert not {k: v for k, v in stale.items() if v}, f"rerun these experiments: {stale}"


def test_an_experiment_record_names_the_stored_models_it_was_served(monkeypatch):
    from lgp_minimal import trained_models
    from lgp_minimal.results import provenance
    monkeypatch.setattr(trained_models.store, "SERVED", {})
    recipe = next(r for r in trained_models_recipes() if r.kind == "physical_gp")
    got = trained_models.get_model(recipe, progress=False)
    assert got.source == "store"
    assert provenance("x.py", 0.0)["models"] == {recipe.key: {"name": recipe.name,
                                                              "sha256": trained_models.store.find(recipe.key)["sha256"]}}


def trained_models_recipes():
    from lgp_minimal.budget import get_budget
    from lgp_minimal.recipes import book_recipes
    return book_recipes(get_budget("cpu"))


@pytest.mark.parametrize("script", EXPERIMENTS, ids=lambda p: p.stem)
def test_an_experiment_runs_at_ci_and_writes_its_record(script, tmp_path, monkeypatch):
    # the script's command line, run in this process (no second start of Python and torch)
    monkeypatch.setenv("LGP_BUDGET", "ci")
    monkeypatch.setattr(sys, "argv", [str(script), "--results-dir", str(tmp_path)])
    runpy.run_path(str(script), run_name="__main__")
    record = load_record(script.stem, tmp_path)
    assert record["budget"] == "ci" and record["rows"]
    assert record["provenance"]["command"] == f"python experiments/{script.name}"
    assert all(np.isfinite(row["value"]) for row in record["rows"])


def test_the_shipped_experiment_records_are_the_cpu_budget_s_and_complete():
    for script in EXPERIMENTS:
        record = load_record(script.stem, EXPERIMENTS_DIR)
        assert record is not None, f"experiments/results/{script.stem}.json is missing: run {script.name}"
        assert record["budget"] == "cpu", record["budget"]
        assert all(np.isfinite(row["value"]) for row in record["rows"])
    assert {p.stem for p in EXPERIMENTS_DIR.glob("*.json")} == {p.stem for p in EXPERIMENTS}


def test_first_up_is_the_first_step_within_the_angle_of_upright():
    from lgp_minimal.swing_up import first_up
    states = np.zeros((5, 2))
    states[:, 0] = [np.pi, 1.0, 2 * np.pi + 0.4, 0.1, -0.1]   # 0.4 rad (23 degrees), wrapped once
    assert first_up({"states": states}) == 2
    assert first_up({"states": states}, degrees=10) == 3
    assert first_up({"states": states[:2]}) is None


def test_at_rest_observations_show_the_angle_in_two_identical_frames():
    from lgp_minimal.swing_up import at_rest_observations
    obs = at_rest_observations(gymnasium.make("lgp/Pendulum-v0"), [0.0, 90.0])
    assert obs.shape == (2, 6, 64, 64)
    assert np.array_equal(obs[:, :3], obs[:, 3:])              # i_t = i_t-1: zero velocity
    assert not np.array_equal(obs[0], obs[1])


def test_the_swing_up_study_returns_cached_rows_without_running_episodes(tmp_path, monkeypatch):
    import json

    from lgp_minimal import swing_up
    budget = get_budget("ci")
    agents = swing_up.study_agents(budget)
    assert [a for a, *_ in agents][:2] == ["CEM on the true dynamics", "GP dynamics on physical states"]
    assert len(agents) == 2 + len(swing_up.METHODS) * len(budget.joint_seeds)
    assert len({a for a, *_ in agents}) == len(agents)                        # one name per agent
    for i, (agent, _, recipe, method) in enumerate(agents):
        row = {"quantity": agent, "value": float(i), "data": {"agent": agent}}
        (tmp_path / f"{swing_up.row_key(agent, recipe, budget, method=method)}.json").write_text(json.dumps(row))

    def no_episodes(*args, **kwargs):
        raise AssertionError("a cached row was computed again")
    monkeypatch.setattr(swing_up, "run_episodes", no_episodes)
    rows = swing_up.swing_up_study(budget, cache=tmp_path)
    assert [r["value"] for r in rows] == [float(i) for i in range(len(agents))]
    assert [r["data"]["method"] for r in rows] == [m for *_, m in agents]
    thesis_only = swing_up.swing_up_study(budget, cache=tmp_path, methods=(swing_up.THESIS,))
    assert [r["data"]["agent"] for r in thesis_only] == [a for a, *_, m in agents if m in (None, swing_up.THESIS)]
    assert [r["value"] for r in swing_up.swing_up_study(budget, cache=tmp_path, only=[agents[1][0]])] == [1.0]
    with pytest.raises(ValueError, match="unknown methods"):
        swing_up.swing_up_study(budget, cache=tmp_path, methods=("bigger networks",))
    on_policy = [(a, r) for a, _, r, m in agents if m == swing_up.ON_POLICY][0]
    assert swing_up.row_key(*on_policy, budget, method=swing_up.ON_POLICY) != swing_up.row_key(
        *on_policy, budget.replace(on_policy_rounds=budget.on_policy_rounds + 1), method=swing_up.ON_POLICY)
    other = budget.replace(control_episodes=budget.control_episodes + 1)     # another study: other keys
    assert swing_up.row_key(agents[0][0], None, other) != swing_up.row_key(agents[0][0], None, budget)


def test_a_record_row_keeps_lists_of_numbers_in_its_data(tmp_path):
    save_result("lists", [{"quantity": "q", "value": 1, "data": {"returns": [1, 2.5], "first_up": [3, None],
                                                                 "cem": {"horizon": 20, "rounds": [{"round": 1}]}}}],
                budget="ci", seed=0, wall_time_s=1.0, results_dir=tmp_path)
    data = load_record("lists", tmp_path)["rows"][0]["data"]
    assert data == {"returns": [1.0, 2.5], "first_up": [3.0, None], "cem": {"horizon": 20.0, "rounds": [{"round": 1.0}]}}


def test_an_on_policy_agent_adds_its_episodes_to_the_evidence_and_the_reward_data(monkeypatch):
    from lgp_minimal import agents
    from lgp_minimal.recipes import physical_gp_recipe, refit_recipe
    budget = get_budget("ci").replace(control_steps=4, on_policy_rounds=2)
    env = gymnasium.make("lgp/Pendulum-v0")
    agent = agents.latent_agent(refit_recipe("lgp/Pendulum-v0", budget, budget.joint_seeds[0]))
    n0, N = agent.model.require_gp().train_x.shape[0], len(agent.z)
    sizes = []
    fit = agents.train_reward_model
    monkeypatch.setattr(agents, "train_reward_model", lambda s, a, r, **kw: sizes.append(len(s)) or fit(s, a, r, **kw))
    updated, episodes = agents.on_policy_agent(agent, env, budget, seed=7)
    assert [e["evidence"] for e in episodes] == [n0, n0 + 4]
    assert updated.model.require_gp().train_x.shape[0] == n0 + 8
    assert agent.model.require_gp().train_x.shape[0] == n0              # the given agent is unchanged
    assert sizes == [N + 4, N + 8] and updated.reward is not agent.reward   # refit after every round
    env.unwrapped.reset(seed=8, options={"start": "hanging"})
    np.testing.assert_array_equal(episodes[1]["states"][0], env.unwrapped.state)   # round k has seed 7 + k
    # the last evidence rows are the last episode's encoded transitions
    z = updated.model.belief(None, episodes[-1]["frames"])
    np.testing.assert_allclose(updated.model.require_gp().train_y[-4:].numpy(), z[1:].numpy(), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="joint model's recipe"):
        agents.latent_agent(physical_gp_recipe("lgp/Pendulum-v0", budget))


def test_a_record_keeps_what_its_verdict_reads_and_refuses_what_it_cannot_read(tmp_path):
    from lgp_minimal.results import verdict
    rows = [{"quantity": "q", "value": 1.0, "thesis": 2.0, "better": "lower",
             "criterion": {"text": "the rule", "met": True}, "method_change": "a change"}]
    save_result("rules", rows, budget="cpu", seed=0, wall_time_s=1.0, results_dir=tmp_path)
    row = load_record("rules", tmp_path)["rows"][0]
    assert row["better"] == "lower" and row["criterion"] == {"text": "the rule", "met": True}
    assert verdict(row, "cpu") == "reproduced (the rule); with a change"
    for bad, match in (({"better": "smaller"}, "'better'"), ({"criterion": {"text": "t", "met": "yes"}}, "'criterion'")):
        with pytest.raises(ValueError, match=match):
            save_result("rules", [{**rows[0], **bad}], budget="cpu", seed=0, wall_time_s=1.0, results_dir=tmp_path)


def test_transfer_updated_replaces_the_evidence_and_keeps_the_original(tmp_path):
    from lgp_minimal.dynamics import GPDynamics
    from lgp_minimal.transfer import new_rollouts, updated
    from lgp_minimal.results import cached_row

    budget = get_budget("ci")
    data = new_rollouts(budget, "mass 0.2")
    gp = GPDynamics(3, 1)                             # the Pendulum state (cos, sin, theta_dot)
    gp.set_data(np.zeros((3, 3)), np.zeros((3, 1)), np.ones((3, 3)))
    new = updated(gp, data)
    n = data.actions.shape[0] * data.actions.shape[1]
    assert new.gp.train_x.shape[0] == n and gp.gp.train_x.shape[0] == 3
    calls = []
    compute = lambda: calls.append(1) or {"quantity": "q", "value": 1.0}
    assert cached_row(tmp_path, "k", compute) == cached_row(tmp_path, "k", compute) and len(calls) == 1
    assert cached_row(None, "k", compute) and len(calls) == 2


def test_the_machine_without_threads_is_the_same_for_any_share_of_the_cores():
    from lgp_minimal import provenance
    here = provenance.machine()
    assert "torch threads" in here and "torch threads" not in provenance.without_threads(here)
    import re
    other_share = re.sub(r"\d+ torch threads", "7 torch threads", here)     # a count no test process has
    assert other_share != here and provenance.without_threads(other_share) == provenance.without_threads(here)
    assert provenance.cpu_model() in provenance.without_threads(here)


def test_a_record_repeats_here_only_with_this_machine_and_float32_mean(monkeypatch):
    from lgp_minimal import posterior, provenance
    here = provenance.machine()
    assert provenance.same_arithmetic({"machine": here, "float32_mean": provenance.float32_mean()})
    assert not provenance.same_arithmetic({"machine": here + " (another)", "float32_mean": provenance.float32_mean()})
    # rows from before the one-pass mean ran the torch operations: they repeat only where numba is missing
    monkeypatch.setattr(posterior, "ONE_PASS", True)
    assert provenance.float32_mean() == posterior.ONE_PASS_ARITHMETIC
    assert not provenance.same_arithmetic({"machine": here})
    # and rows of the first one-pass loop (another rounding) repeat with neither
    assert not provenance.same_arithmetic({"machine": here, "float32_mean": "one pass"})
    monkeypatch.setattr(posterior, "ONE_PASS", False)
    assert provenance.same_arithmetic({"machine": here})


def test_the_machine_names_its_vector_instructions_and_old_records_still_compare():
    import torch
    from lgp_minimal.provenance import machine, same_arithmetic
    from lgp_minimal.results import build_differs
    assert f"({torch.backends.cpu.get_cpu_capability()})" in machine()
    old = re.sub(r" \([^)]*\)", "", machine(), count=1)               # a record made before it said so
    assert build_differs({"machine": old}) == ""                      # the same processor, as far as it says
    assert not same_arithmetic({"machine": old})                      # but not known to round the same
    other = machine().replace(f"({torch.backends.cpu.get_cpu_capability()})", "(AVX1024)")
    assert build_differs({"machine": other}).startswith("on another processor")
