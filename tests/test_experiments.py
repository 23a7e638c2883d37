"""The control agents (agents.py) and the experiments whose records chapter 5.8 renders."""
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
