"""How many threads a chapter's kernel gets, from what the rest of the machine is doing.

torch's OpenMP threads spin while they wait for each other. On a machine whose cores other
processes are using, two threads on two busy cores wait far longer than one thread computes: a
Pendulum GP fit took 4.5 times its idle time with torch's default 2 threads beside two busy
processes, and 1.6 times with 1 thread (AMD EPYC, 2 cores). So before each chapter the book build
measures, over a short window while it is itself idle, how many cores the other processes keep
busy (Linux's ``/proc/stat``), and gives the kernel only the cores left (at least one). An idle
machine keeps torch's default, and so does an ``OMP_NUM_THREADS`` the user set.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

STAT = Path("/proc/stat")
BUSY_THRESHOLD = 0.5          # cores kept busy by others before the kernel gets fewer threads


def _cpu_times(stat: Path = STAT) -> tuple[int, int] | None:
    """(busy, total) jiffies of all CPUs since boot, or None where there is no /proc/stat."""
    try:
        fields = [int(v) for v in stat.read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)       # idle + iowait
    return sum(fields) - idle, sum(fields)


def busy_cores(window_s: float = 1.0, stat: Path = STAT) -> float | None:
    """How many cores the machine's processes kept busy during the next ``window_s`` seconds
    (None where it cannot be read: not Linux)."""
    before = _cpu_times(stat)
    time.sleep(window_s)
    after = _cpu_times(stat)
    if before is None or after is None or after[1] <= before[1]:
        return None
    return (os.cpu_count() or 1) * (after[0] - before[0]) / (after[1] - before[1])


def kernel_threads(default: int | None = None, measure=busy_cores) -> int | None:
    """The threads a chapter's kernel should get when torch would use ``default`` (None: this
    process's ``torch.get_num_threads()``) and ``measure()`` cores are kept busy by others: None
    (torch's default) where the user set ``OMP_NUM_THREADS`` (then nothing is measured), on an idle
    machine or an unknown load; else the cores left, at least 1."""
    if os.environ.get("OMP_NUM_THREADS"):
        return None
    busy = measure()
    if busy is None or busy < BUSY_THRESHOLD:
        return None
    if default is None:
        import torch

        default = torch.get_num_threads()
    return max(1, min(default, round(default - busy)))
