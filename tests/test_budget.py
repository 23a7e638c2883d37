import dataclasses

import pytest

from lgp_minimal.budget import BUDGETS, Budget, get_budget


def test_named_budgets_exist_and_are_frozen():
    for name in ("ci", "cpu", "full"):
        b = get_budget(name)
        assert isinstance(b, Budget) and b.name == name
        with pytest.raises(dataclasses.FrozenInstanceError):
            b.gp_fit_iterations = 1


def test_default_reads_environment(monkeypatch):
    monkeypatch.delenv("LGP_BUDGET", raising=False)
    assert get_budget().name == "cpu"
    monkeypatch.setenv("LGP_BUDGET", "ci")
    assert get_budget().name == "ci"


def test_unknown_budget_lists_the_choices(monkeypatch):
    with pytest.raises(ValueError, match="ci, cpu, full"):
        get_budget("huge")
    monkeypatch.setenv("LGP_BUDGET", "gpu")
    with pytest.raises(ValueError, match="LGP_BUDGET"):
        get_budget()


def test_budgets_grow_from_ci_to_full():
    ci, cpu, full = BUDGETS["ci"], BUDGETS["cpu"], BUDGETS["full"]
    for f in dataclasses.fields(Budget):
        if f.type in ("int", int):
            assert getattr(ci, f.name) <= getattr(cpu, f.name) <= getattr(full, f.name) or \
                f.name in ("rollout_length",), f.name
    # the thesis's own settings at full budget (Sections 5.5-5.8)
    assert (full.ae_epochs, full.ae_batch_size, full.gp_evidence) == (2000, 1024, 2000)
    assert (full.cem_horizon, full.cem_iterations, full.cem_candidates, full.cem_elites) == \
        (20, 10, 10000, 100)
    # Section 5.6: 15 rollouts of length 75 wherever numbers are shown (ci, a smoke test, fits 10)
    assert all((b.dynamics_rollouts, b.dynamics_length) == (15, 75) for n, b in BUDGETS.items() if n != "ci")
    assert (BUDGETS["ci"].dynamics_rollouts, BUDGETS["ci"].dynamics_length) == (10, 75)


def test_replace_checks_field_names():
    b = get_budget("ci").replace(gp_fit_iterations=7)
    assert b.gp_fit_iterations == 7 and b.name == "ci"
    with pytest.raises(ValueError, match="no field"):
        get_budget("ci").replace(iterations=7)
