"""Benchmark: one CEM action (Algorithm 1) through GP mean propagation, Section 5.8's planner.

J = 1000 candidates, H = 20, I = 10, K = 100 on the Pendulum GP dynamics model (3 states, 1
action) with N = 1000 evidence points, from the hanging start with the true reward. Measured in
one run, median of --repeats actions each:

- plain batched: every step through ``GP.predict`` (the posterior mean and variance with the
  solves and checks of the general path), as one would write it first;
- fast float64: ``GPDynamics.predict_mean`` (cached scaled inputs and alpha; per output GP one
  matmul, one exp2 and one matrix-vector product per step);
- fast float32, torch operations: the same in float32 (``fused=False``);
- fast float32, one pass: the library's default in float32 (what the ``cpu`` chapters use): the
  matmul, the exponential and the sum in one compiled loop (``gauss_transform``), which never
  writes K_* to memory.

With ``--candidates J`` above ``posterior.MEAN_BLOCK`` (1024), e.g. the thesis's J = 10000, the plain row
is left out (it takes minutes per action) and the float32 torch operations are timed twice: with
K_* in blocks of ``MEAN_BLOCK`` rows (the library's default) and formed at once (``block=J``).

The limit of the exact planner on this CPU: one action evaluates I x H x E x J x N kernel
exponentials (6 x 10^8 at the sizes above), so it takes at least that many exponentials' time.
The benchmark times float32 ``torch.exp2`` (torch's vectorised kernel; ``torch.exp`` beside it,
which an MKL build of torch hands to MKL: more than twice as slow on AMD processors) on 10^6
numbers in cache-sized blocks, prints that limit, and the one-pass float32 action's ratio to it
(and the torch operations' ratio, for comparison). The speed of a shared machine drifts between
seconds, so each float32 action is compared with the limit timed just before it (that many
exponentials, about as long as the action): the ratio printed is the median of these ratios.

Targets: the one-pass float32 planner at J = 1000 takes at most 2 s per action (so a 100-step MPC
episode of chapter 5.8 takes minutes, not hours), and at most 1.5 times the exponentials' limit.
Chapters 4.7 and 5.8 print their times and assert nothing on them.

    python benchmarks/cem_action.py [--repeats 5] [--candidates 1000]
"""
from __future__ import annotations

import argparse
import statistics
import time

import gymnasium
import torch

import lgp_minimal.envs  # noqa: F401
from lgp_minimal.posterior import MEAN_BLOCK, ONE_PASS
from lgp_minimal.propagation import planned_return
from lgp_minimal.data import collect_rollouts
from lgp_minimal.dynamics import GPDynamics, transitions
from lgp_minimal.planning import CEMConfig, cem
from lgp_minimal.true_dynamics import observed_reward

from limits import describe_machine, exponential_seconds

TARGET_S_PER_ACTION = 2.0              # fast float32 at J = 1000, H = 20, I = 10, N = 1000
TARGET_LIMIT_RATIO = 1.5               # ... and within this factor of the exponentials' limit (one pass)


class Plain:
    """Mean propagation through the general ``predict`` (mean and variance)."""

    def __init__(self, model):
        self.model = model

    def predict_mean(self, states, actions, dtype=None):
        with torch.no_grad():
            return self.model.predict(states, actions)[0]


class Fast:
    """Mean propagation through ``GPDynamics.predict_mean`` (the planners' path, input checks
    included) in ``dtype``: in one pass (``fused`` None, float32) or with torch operations on K_*
    in blocks of ``block`` rows (``fused=False``)."""

    def __init__(self, model, dtype, block, fused=None):
        self.model, self.dtype, self.block, self.fused = model, dtype, block, fused

    def predict_mean(self, states, actions, dtype=None):
        return self.model.predict_mean(states, actions, dtype=self.dtype, block=self.block,
                                       fused=self.fused)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--candidates", type=int, default=1000, help="J (thesis: 10000)")
    args = parser.parse_args()
    J, block = args.candidates, MEAN_BLOCK
    config = CEMConfig(horizon=20, iterations=10, candidates=J, elites=100)
    data = collect_rollouts("lgp/Pendulum-v0", 20, 50, seed=0, progress=False)   # 1000 transitions
    model = GPDynamics(3, 1)
    model.fit(*transitions(data.states, data.actions), iterations=50, progress=False)
    reward = observed_reward(gymnasium.make("lgp/Pendulum-v0"))
    s0 = torch.tensor([-1.0, 0.0, 0.0], dtype=torch.float64)
    N, E = model.gp.train_x.shape[0], 3
    print(describe_machine())
    print(f"N={N}, J={J}, H=20, I=10, K=100, torch threads {torch.get_num_threads()}, median of "
          f"{args.repeats} actions")
    per_million_exp2 = lambda b, out: torch.exp2(b, out=out)
    per_million = {name: exponential_seconds(fn) for name, fn in
                   (("torch.exp2", per_million_exp2),
                    ("torch.exp", lambda b, out: torch.exp(b, out=out)))}
    count = config.iterations * config.horizon * E * J * N
    limit = count / 1e6 * per_million["torch.exp2"]
    print(f"float32 exponentials of 10^6 numbers: torch.exp2 {1e3 * per_million['torch.exp2']:.2f} ms, "
          f"torch.exp {1e3 * per_million['torch.exp']:.2f} ms; one action needs {count:.1e} of them: "
          f"limit {limit:.3f} s per action")
    one_pass = "fast float32, one pass"
    rows = [("fast float64", Fast(model, torch.float64, block)),
            ("fast float32, torch operations", Fast(model, torch.float32, block, fused=False))]
    if J <= block:
        rows.insert(0, ("plain batched (GP.predict, float64)", Plain(model)))
    else:
        rows.append(("fast float32, torch operations, K_* at once",
                     Fast(model, torch.float32, J, fused=False)))
    if ONE_PASS:
        rows.append((one_pass, Fast(model, torch.float32, block)))
    else:
        print("numba is not installed: no one-pass row (pip install -r requirements.txt)")
    plans = {}
    exponentials = lambda: count / 1e6 * exponential_seconds(per_million_exp2, repeats=round(count / 1e6))
    for name, m in rows:
        m.predict_mean(s0.expand(J, 3), torch.zeros(J, 1, dtype=torch.float64))   # caches, numba's load
        times, ratios, limits = [], [], []
        for rep in range(args.repeats):
            # the float32 rows time the limit again just before each action: this machine's speed
            # drifts between seconds, and each action is compared with what the CPU did beside it
            limit_now = exponentials() if "float32" in name else None
            t0 = time.perf_counter()
            plans[name] = cem(lambda a: planned_return(m, reward, s0, a), config, 1, (-2.0, 2.0),
                              seed=rep)
            times.append(time.perf_counter() - t0)
            if limit_now is not None:
                ratios.append(times[-1] / limit_now)
                limits.append(limit_now)
        median = statistics.median(times)
        target = ""
        if ratios:
            ratio = statistics.median(ratios)
            target = (f"  {ratio:.2f} x the limit (median of the ratios to the limit timed beside each "
                      f"action; that limit's median {statistics.median(limits):.3f} s)")
        if name == one_pass:
            target += (f" (target <= {TARGET_LIMIT_RATIO:g}: "
                       f"{'met' if ratio <= TARGET_LIMIT_RATIO else 'NOT met'})")
            if J == 1000:
                target += (f"; target <= {TARGET_S_PER_ACTION:g} s: "
                           f"{'met' if median <= TARGET_S_PER_ACTION else 'NOT met'}")
        print(f"{name:45s} {median:7.3f} s per action{target}")
    first = list(plans.values())
    print(f"max |first action| difference between the plans (same seed): "
          f"{max((p[0] - first[0][0]).abs().item() for p in first):.2e}")


if __name__ == "__main__":
    main()
