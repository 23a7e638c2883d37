"""Benchmark: exact moment matching for B Gaussian inputs, N = 1000, D = 4, E = 3 (Section 4.6.2).

Prints the median wall time of ``moment_matching`` over --repeats calls and the process's peak
resident memory, and checks one input against Monte-Carlo. The thesis's implementation took about
0.1 s and 0.9 GB for a single input on its GPU (Section 4.6.2). Target: at least 10 times faster
per input than that, i.e. at most 10 ms per input at B = N = 1000 (chapter 4.6 prints the time it
measures but asserts nothing on it). On a loaded machine, compare with ``--threads 1``: two
threads competing with other work can be slower than one.

The limit on this CPU: the second moments need, per input and per pair a <= c of the E outputs,
the N x N matrix Q_ac of PILCO's moment matching (Section 4.6.2; one exponential per entry) and its
weighted sum with Ky^-1's pair weights (one multiply-add per entry): B E (E + 1) / 2 N^2 float64
exponentials and as many multiply-adds, 6 x 10^9 of each at the defaults. The benchmark times
both on 10^6 numbers in cache (``limits.exponential_seconds``) and prints that limit and the
ratio of its own time to it: what no implementation of the same arithmetic can beat here.

    python benchmarks/moment_matching.py [--b 1000] [--n 1000] [--repeats 3] [--chunk 8]
"""
from __future__ import annotations

import argparse
import resource
import statistics
import time

import torch

from lgp_minimal import GP
from lgp_minimal.propagation import moment_matching

from limits import describe_machine, exponential_seconds

TARGET_S_PER_INPUT = 0.1 / 10          # 10x faster than the thesis's 0.1 s per input (Section 4.6.2)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--b", type=int, default=1000)
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunk", type=int, default=8)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    print(describe_machine())
    g = torch.Generator().manual_seed(0)
    N, D, E, B = args.n, 4, 3, args.b
    X = torch.randn(N, D, generator=g, dtype=torch.float64)
    Y = torch.stack([torch.sin(X @ torch.randn(D, generator=g, dtype=torch.float64)) for _ in range(E)], -1)
    gp = GP(X, Y, lengthscale=torch.rand(E, D, generator=g, dtype=torch.float64) + 1.0, noise=1e-3)
    mean = 0.5 * torch.randn(B, D, generator=g, dtype=torch.float64)
    A = 0.3 * torch.randn(B, D, D, generator=g, dtype=torch.float64)
    cov = A @ A.mT + 1e-3 * torch.eye(D, dtype=torch.float64)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        M, S, C = moment_matching(gp, mean, cov, chunk=args.chunk)
        times.append(time.perf_counter() - t0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"B={B} N={N} D={D} E={E} float64, chunk {args.chunk}, threads {torch.get_num_threads()}: "
          f"median {statistics.median(times):.2f} s over {args.repeats} (all: "
          f"{', '.join(f'{t:.2f}' for t in times)}); peak RSS {rss:.0f} MB (before: {rss0:.0f} MB)")
    weights = torch.rand(125, 1000, dtype=torch.float64)
    per_million = {"exp": exponential_seconds(lambda b, out: torch.exp(b, out=out), dtype=torch.float64),
                   "multiply-add": exponential_seconds(lambda b, out: torch.dot(b.view(-1), weights.view(-1)),
                                                       dtype=torch.float64)}
    count = B * E * (E + 1) // 2 * N * N
    limit = count / 1e6 * (per_million["exp"] + per_million["multiply-add"])
    print(f"float64 on 10^6 numbers in cache: exp {1e3 * per_million['exp']:.2f} ms, multiply-add "
          f"{1e3 * per_million['multiply-add']:.2f} ms; the second moments need {count:.1e} of each: "
          f"limit {limit:.2f} s; this run {statistics.median(times) / limit:.2f} x the limit")
    per_input = statistics.median(times) / B
    print(f"per input {per_input * 1000:.1f} ms; target <= {TARGET_S_PER_INPUT * 1000:.0f} ms "
          f"(10x the thesis's 0.1 s): {'met' if per_input <= TARGET_S_PER_INPUT else 'NOT met'}")
    x = mean[0] + (torch.linalg.cholesky(cov[0]) @ torch.randn(D, 200_000, generator=g, dtype=torch.float64)).T
    with torch.no_grad():
        mu, var = gp.predict(x)
    mc_cov = torch.cov(mu.T) + torch.diag(var.mean(0))
    print(f"input 0 against 200k Monte-Carlo samples: max |mean diff| {(M[0] - mu.mean(0)).abs().max():.1e}, "
          f"max |cov diff| {(S[0] - mc_cov).abs().max():.1e}")


if __name__ == "__main__":
    main()
