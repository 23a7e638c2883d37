"""Where a number or a model came from: this machine and this library's code, in words.

The store's manifest (``trained_models``), the experiment records (``results``) and the chapters'
model tables name the machine and the code that produced them with :func:`machine` and
:func:`code_version`; only the standard library, torch and git are needed for that.
"""
from __future__ import annotations

import os
import platform
import re
import subprocess

import torch


def cpu_model() -> str:
    """The processor's name (e.g. "AMD EPYC", "Intel(R) Xeon(R) ..."), or the architecture where
    the system does not say: torch's CPU kernels differ in speed between vendors, so a time
    means little without it."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """This machine in words (for the manifest, the experiment records and the chapters' model
    tables): the processor and the vector instructions torch's kernels use on it (one "AMD EPYC"
    may have AVX2 or AVX-512, and float32 sums round differently with each), its cores and
    torch's threads."""
    return (f"{cpu_model()} ({torch.backends.cpu.get_cpu_capability()}), {platform.machine()} "
            f"{platform.system()}, {os.cpu_count()} CPU cores, {torch.get_num_threads()} torch threads, "
            f"torch {torch.__version__}")


def without_threads(machine_text: str) -> str:
    """A ``machine()`` string without its torch thread count (one machine, whichever share of its
    cores a process had)."""
    return re.sub(r", \d+ torch threads", "", machine_text)


def same_processor(machine_text: str) -> bool:
    """Whether a ``machine()`` string names this machine's processor, whatever share of its cores
    (torch threads) it had. A string from before ``machine()`` named the vector instructions is
    compared by the processor's name alone."""
    theirs, ours = without_threads(machine_text), without_threads(machine())
    if " (" not in theirs.split(",")[0]:
        ours = re.sub(r" \([^)]*\)", "", ours, count=1)
    return theirs == ours


def float32_mean() -> str:
    """How this installation computes float32 GP means (``Posterior.predict_mean``): the one-pass
    loop's name (``posterior.ONE_PASS_ARITHMETIC``, ``gauss_transform``) or "torch operations"
    (numba missing). With ``machine()`` it decides whether float32 planning repeats a record's
    episodes to the digit."""
    from .posterior import ONE_PASS, ONE_PASS_ARITHMETIC
    return ONE_PASS_ARITHMETIC if ONE_PASS else "torch operations"


def same_arithmetic(data: dict) -> bool:
    """Whether a record's episodes (a row's ``data``, with its "machine" and "float32_mean") ran
    with this process's float32 arithmetic, so that rerunning one here repeats its numbers. Rows
    without "float32_mean" were made before the one-pass mean, with the torch operations."""
    return (data.get("machine") == machine()
            and data.get("float32_mean", "torch operations") == float32_mean())


def code_version() -> str:
    """The git commit of the library (with "+changes" if the tree differs from it), or its version."""
    from . import __version__

    from .paths import REPO_ROOT as root

    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "lgp_minimal"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
        return f"lgp_minimal {__version__}, commit {commit[:12]}" + (" +changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return f"lgp_minimal {__version__}"
