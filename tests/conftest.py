import pytest
import torch


@pytest.fixture(autouse=True)
def seeded():
    """Every test starts from the same global torch seed, so no test depends on luck."""
    torch.manual_seed(0)
