"""lgp_minimal: the reference library of the lgp textbook companion (Bosch, 2019).

The modules, by what they are (docs/library.md has one line per module, docs/chapters.md the
chapter map):

- numerics: ``kernels``, ``linalg``, ``mll``, ``priors``, ``gp`` (exact GPs), ``posterior``
  (their frozen fitted state), ``moment_matching``, ``propagation``, ``nets``, ``autoencoders``,
  ``objectives``, ``metrics``;
- models: ``dynamics`` (GP dynamics on states), ``latent_model`` (encoder, latent GP dynamics,
  decoder), ``joint_config``, ``latent_training``, ``representation``, ``true_dynamics``;
- planning: ``planning`` (CEM), ``control`` (reward model, MPC), ``agents``, ``swing_up`` and
  ``transfer`` (the studies of Sections 5.8 and 5.9, and of any registered system),
  ``training_scheme`` (the task-including loop of Chapter 6);
- world: ``envs`` (the systems and their registry), ``rendering``, ``data``;
- artefacts: ``budget``, ``recipes`` (a budget's models and settings), ``trained_models``,
  ``model_kinds`` (how each kind of recipe trains and loads), ``stored_form``, ``store``,
  ``checkpoint``, ``files``, ``paths`` (the repository's folders and every environment variable
  read), ``results``, ``provenance``, ``progress``;
- ``testing``: shared test helpers, for the tests and for extending the library;
- ``teaching``: the book build, the offline site, the chapters' figure helpers, the exercises and
  grading; no module above imports it (only the CLI, ``__main__``).

Importing has no side effects.
"""
from .budget import Budget, get_budget, get_device
from .gp import GP, IdentityMean
from .kernels import rbf

__all__ = ["Budget", "get_budget", "get_device", "GP", "IdentityMean", "rbf"]
__version__ = "0.1.0"
