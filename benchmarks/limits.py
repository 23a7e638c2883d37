"""What a benchmark compares its time with: this CPU's own speed at the operation the computation
cannot do without, timed in the same run (shared by the benchmark scripts of this folder).

``exponential_seconds`` times an exponential on 10^6 numbers kept in cache; a benchmark multiplies
it by how many exponentials its computation needs, which gives the time no implementation of the
same arithmetic can beat on this machine, and prints its own time's ratio to that limit.
``describe_machine`` is the line each benchmark opens with: the CPU, its cores, torch's threads,
the BLAS and the vector instructions torch uses.
"""
from __future__ import annotations

import statistics
import time

import torch

from lgp_minimal.provenance import machine


def exponential_seconds(fn, repeats: int = 20, dtype: torch.dtype = torch.float32) -> float:
    """Median seconds of ``fn(block, out)`` on 10^6 numbers of ``dtype``, as 8 in-place blocks of
    125 x 1000 (the size of the K_* blocks of one GP at J = 1000 stays in cache the same way)."""
    blocks = [torch.randn(125, 1000, dtype=dtype) - 3.0 for _ in range(8)]      # log k values: mostly below 0
    out = torch.empty(125, 1000, dtype=dtype)
    fn(blocks[0], out)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for b in blocks:
            fn(b, out)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def describe_machine() -> str:
    """This machine, its BLAS and torch's vector instructions, in one line."""
    blas = next((part.split("=")[1] for part in torch.__config__.show().replace(",", " ").split()
                 if part.startswith("BLAS_INFO=")), "unknown")
    return f"{machine()}; BLAS {blas}; CPU capability {torch.backends.cpu.get_cpu_capability()}"
