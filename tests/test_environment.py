"""The environment variables the library reads: all in one table (``paths.ENVIRONMENT``), each read
when a function asks for it and never when a module is imported; the repository's folders from
one root."""
import ast
import re
from pathlib import Path

import pytest

from lgp_minimal import paths

PACKAGE = Path(paths.__file__).parent
SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_every_variable_the_library_names_is_in_the_table():
    named = {m for p in SOURCES for m in re.findall(r"""["'](LGP_[A-Z_]+)["']""", p.read_text())}
    assert named <= set(paths.ENVIRONMENT), sorted(named - set(paths.ENVIRONMENT))
    assert all(text.strip() for text in paths.ENVIRONMENT.values())


def _reads_environment(node) -> bool:
    for sub in ast.walk(node):
        if isinstance(sub, ast.Attribute) and sub.attr in ("environ", "getenv") and getattr(sub.value, "id", "") == "os":
            return True
        if isinstance(sub, ast.Call) and getattr(sub.func, "id", "") == "env_path":
            return True
    return False


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_no_module_reads_the_environment_when_imported(path):
    tree = ast.parse(path.read_text())
    at_import = [n for n in tree.body if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    assert not [n.lineno for n in at_import if _reads_environment(n)], "read the variable inside a function"


def test_the_progress_bars_follow_the_variable_when_it_is_set(monkeypatch):
    from tqdm.std import tqdm as text_bar
    from lgp_minimal.progress import tqdm
    monkeypatch.setenv(paths.PROGRESS_ENV_VAR, "text")
    bar = tqdm(total=1, disable=True)
    assert type(bar) is text_bar
    bar.close()


def test_the_folders_beside_the_package_come_from_one_root():
    from lgp_minimal.results import EXPERIMENTS_DIR
    assert (paths.REPO_ROOT / "lgp_minimal" / "paths.py").is_file()
    assert EXPERIMENTS_DIR == paths.REPO_ROOT / "experiments" / "results"
    computed = [p for p in SOURCES if re.search(r"parents\[\d\]|\.parent\.parent", p.read_text()) and p.name != "paths.py"]
    assert not computed, [p.name for p in computed]


@pytest.mark.parametrize("name", ["results", "provenance", "paths", "files", "store"])
def test_the_artefact_modules_import_nothing_of_the_training_stack(name):
    training = {"trained_models", "latent_training", "model_kinds", "training_scheme", "autoencoders", "agents",
                "control", "swing_up", "transfer", "objectives", "recipes", "dynamics", "latent_model"}
    tree = ast.parse((PACKAGE / f"{name}.py").read_text())
    imported = {node.module.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.level == 1
                 and node.module is None for alias in node.names}
    assert not imported & training, sorted(imported & training)
