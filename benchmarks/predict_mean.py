"""Benchmark: the planner's call, one batched GP-dynamics mean prediction.

N = 1000 evidence points, B = 1000 queries, D = 4 inputs (3 states + 1 action), E = 3 outputs,
as in the Pendulum planner (Section 5.8). Prints the median over --repeats calls of
``GPDynamics.predict_mean`` in float64 and float32 (in one compiled pass, the default, and with
torch operations, ``fused=False``), the full ``predict`` (mean and variance) for comparison, and
the largest float32-vs-float64 difference of both float32 paths.

    python benchmarks/predict_mean.py [--repeats 50]
"""
from __future__ import annotations

import argparse
import statistics
import time

import torch

from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import GPDynamics, transitions


def median_ms(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    data = collect_rollouts("lgp/Pendulum-v0", 20, 50, seed=0, progress=False)   # 1000 transitions
    S, A, S2 = transitions(data.states, data.actions)
    model = GPDynamics(3, 1)
    model.fit(S, A, S2, iterations=50, progress=False)
    g = torch.Generator().manual_seed(1)
    theta = torch.rand(1000, generator=g, dtype=torch.float64) * 6.3
    states = torch.stack([theta.cos(), theta.sin(), torch.rand(1000, generator=g, dtype=torch.float64) * 16 - 8], -1)
    actions = torch.rand(1000, 1, generator=g, dtype=torch.float64) * 4 - 2
    print(f"N={S.shape[0]} evidence points, B=1000 queries, D=4, E=3, "
          f"torch threads={torch.get_num_threads()}, median of {args.repeats}")
    ref = model.predict_mean(states, actions)
    for fused in (None, False):
        f32 = model.predict_mean(states, actions, dtype=torch.float32, fused=fused)
        print(f"max |float32 - float64| of the mean ({'one pass' if fused is None else 'torch operations'}): "
              f"{(f32 - ref).abs().max().item():.2e}")
    for name, fn in [("predict_mean float64", lambda: model.predict_mean(states, actions)),
                     ("predict_mean float32, one pass", lambda: model.predict_mean(states, actions, dtype=torch.float32)),
                     ("predict_mean float32, torch operations",
                      lambda: model.predict_mean(states, actions, dtype=torch.float32, fused=False)),
                     ("predict (mean and variance) float64", lambda: model.predict(states, actions))]:
        with torch.no_grad():
            print(f"{name:40s} {median_ms(fn, args.repeats):8.2f} ms")


if __name__ == "__main__":
    main()
