"""lgp_minimal: the reference library of the lgp textbook companion.

Gaussian processes (kernels, gp, linalg), budgets, exercises and the book build. Modules map to
thesis sections (Bosch, 2019); see docs/chapters.md for the chapter map. Importing has no side effects.
"""
from .budget import Budget, get_budget, get_device
from .gp import GP, IdentityMean
from .kernels import rbf

__all__ = ["Budget", "get_budget", "get_device", "GP", "IdentityMean", "rbf"]
__version__ = "0.1.0"
