import pytest
import torch


@pytest.fixture(autouse=True)
def seeded():
    """Every test starts from the same global torch seed, so no test depends on luck."""
    torch.manual_seed(0)


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def pytest_configure(config):
    config.addinivalue_line("markers", "needs_solutions: needs the instructor's solutions/ (absent in a student release)")


def pytest_collection_modifyitems(config, items):
    """In a student release (no solutions/) the tests that read the solutions skip, saying why."""
    if (ROOT / "solutions").is_dir():
        return
    skip = pytest.mark.skip(reason="a student release: the instructor's solutions/ are not in it")
    for item in items:
        if "needs_solutions" in item.keywords:
            item.add_marker(skip)
