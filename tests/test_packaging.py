"""The library as a package: a wheel built from the repository holds every module, and a
non-editable install of it imports the environments and registers them, away from the checkout."""
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    pytest.importorskip("setuptools")
    out, source = tmp_path_factory.mktemp("wheel"), tmp_path_factory.mktemp("source")
    shutil.copy(ROOT / "pyproject.toml", source)                   # built from a copy: no stale build/
    shutil.copytree(ROOT / "lgp_minimal", source / "lgp_minimal", ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(out)], check=True, cwd=out, capture_output=True)
    return next(out.glob("lgp_minimal-*.whl"))


def test_the_wheel_holds_every_module_of_the_library(wheel):
    packaged = {n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".py")}
    source = {p.relative_to(ROOT).as_posix() for p in (ROOT / "lgp_minimal").rglob("*.py")}
    assert source - packaged == set(), "modules missing from the wheel: list their package in pyproject.toml"


def test_an_installed_wheel_imports_and_registers_the_environments(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", str(wheel), "--no-deps", "-q", "--target", str(target)],
                   check=True, capture_output=True)
    code = ("import gymnasium, lgp_minimal, lgp_minimal.envs as envs; "
            "assert all(m.__file__.startswith(%r) for m in (lgp_minimal, envs)), envs.__file__; "
            "env = gymnasium.make('lgp/Acrobot-v0'); env.reset(seed=0); print(sorted(envs.SYSTEMS))" % str(target))
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert out.returncode == 0, out.stderr
    assert "lgp/CartPole-v0" in out.stdout
