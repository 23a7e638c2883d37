"""Where the library keeps its files, and every environment variable it reads.

``REPO_ROOT`` is the folder the package sits in: in a checkout of the repository, the one that
holds ``models/`` (the store), ``experiments/results/`` (the experiments' records), ``results/``
(the chapters' records) and ``build/``. A user's own files go to the cache (``data.cache_dir``).

``ENVIRONMENT`` lists the variables; each is read by the function named there when it is called,
never when a module is imported, so a notebook that sets one (``os.environ[...] = ...``) before
its first call gets what it set.
"""
from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]

BUDGET_ENV_VAR = "LGP_BUDGET"
DEVICE_ENV_VAR = "LGP_DEVICE"
CACHE_ENV_VAR = "LGP_CACHE"
STORE_ENV_VAR = "LGP_STORE"
RESULTS_ENV_VAR = "LGP_RESULTS_DIR"
RETRAIN_ENV_VAR = "LGP_RETRAIN"
PROGRESS_ENV_VAR = "LGP_PROGRESS"

ENVIRONMENT = {        # variable: what it sets (default), and the function that reads it
    BUDGET_ENV_VAR: "the sizes: ci, cpu or full (cpu); budget.get_budget",
    DEVICE_ENV_VAR: "where networks train: cpu, cuda, cuda:N or mps (cpu); budget.get_device",
    CACHE_ENV_VAR: "the data, fits and checkpoints a reader makes ($XDG_CACHE_HOME/lgp or ~/.cache/lgp); data.cache_dir",
    STORE_ENV_VAR: "the stored trained models (REPO_ROOT/models); store.store_dir",
    RESULTS_ENV_VAR: "the chapters' result records (REPO_ROOT/results); results.default_results_dir",
    RETRAIN_ENV_VAR: "1: train every model again instead of loading it (unset); trained_models.retrain_requested",
    PROGRESS_ENV_VAR: "text: progress bars as text lines, for built pages (a widget in Jupyter); progress.tqdm",
}
