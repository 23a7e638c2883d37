"""Benchmark: one MLL-plus-gradient step of E independent exact GPs, lgp_minimal vs GPyTorch.

N = 2000, D = 4, E = 3, float64, CPU. GPyTorch 1.15.2 is run in the same process in its exact
Cholesky mode (max_cholesky_size above N) and in its default mode (CG / Lanczos for N > 800).
Prints the median of --repeats steps for each (interleaved) and the ratios. Not a timed test.

    pip install -r requirements-bench.txt
    python benchmarks/mll_step.py [--n 2000] [--repeats 7]
"""
from __future__ import annotations

import argparse
import statistics
import time

import torch

from lgp_minimal.gp import GP


def median_times(steps: dict, repeats: int) -> dict:
    """Median seconds per step, the methods interleaved so that machine noise hits all alike."""
    for step in steps.values():
        step()                                              # warm-up
    times = {name: [] for name in steps}
    for _ in range(repeats):
        for name, step in steps.items():
            t0 = time.perf_counter()
            step()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(t) for name, t in times.items()}


def print_times(steps: dict, ours: str, repeats: int) -> None:
    """The median milliseconds of each step (``median_times``) and its ratio to ``ours``."""
    results = median_times(steps, repeats)
    for name, t in results.items():
        print(f"{name:45s} {t * 1000:9.1f} ms   ratio lgp/this {results[ours] / t:5.2f}")


def lgp_step(x, y, E):
    gp = GP(x, y, lengthscale=torch.full((E, x.shape[1]), 1.5), outputscale=1.0, noise=0.05)

    def step():
        gp.zero_grad()
        gp.log_marginal_likelihood().sum().backward()
    return gp, step


def gpytorch_step(x, y, E, cholesky):
    import gpytorch

    class BatchGP(gpytorch.models.ExactGP):
        def __init__(self, train_x, train_y, likelihood):
            super().__init__(train_x, train_y, likelihood)
            batch = torch.Size([E])
            self.mean_module = gpytorch.means.ZeroMean(batch_shape=batch)
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=x.shape[1], batch_shape=batch),
                batch_shape=batch)

        def forward(self, inp):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(inp),
                                                             self.covar_module(inp))

    likelihood = gpytorch.likelihoods.GaussianLikelihood(batch_shape=torch.Size([E]))
    model = BatchGP(x.expand(E, *x.shape), y.mT.contiguous(), likelihood).double()
    model.covar_module.base_kernel.lengthscale = 1.5
    model.covar_module.outputscale = 1.0
    likelihood.noise = 0.05
    model.train(), likelihood.train()
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    size = 10**9 if cholesky else gpytorch.settings.max_cholesky_size.value()

    def step():
        model.zero_grad()
        with gpytorch.settings.max_cholesky_size(size):
            loss = -mll(model(*model.train_inputs), model.train_targets).sum()
        loss.backward()
    return model, step, mll


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--d", type=int, default=4)
    parser.add_argument("--e", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    torch.manual_seed(0)
    N, D, E = args.n, args.d, args.e
    x = torch.rand(N, D, dtype=torch.float64) * 4 - 2
    y = torch.stack([torch.sin(x.sum(-1) + e) for e in range(E)], -1) + 0.1 * torch.randn(N, E,
                                                                                           dtype=torch.float64)
    print(f"N={N} D={D} E={E} float64, torch threads={torch.get_num_threads()}, "
          f"median of {args.repeats} steps")
    gp, step = lgp_step(x, y, E)
    ours = "lgp_minimal (exact, analytic gradient)"
    steps = {ours: step}
    try:
        import gpytorch
        m_chol, step_chol, mll = gpytorch_step(x, y, E, cholesky=True)
        steps[f"gpytorch {gpytorch.__version__} Cholesky mode"] = step_chol
        _, step_cg, _ = gpytorch_step(x, y, E, cholesky=False)
        steps[f"gpytorch {gpytorch.__version__} default (CG) mode"] = step_cg
        # exactness: same MLL per point as GPyTorch's Cholesky mode
        with torch.no_grad(), gpytorch.settings.max_cholesky_size(10**9):
            ref = mll(m_chol(*m_chol.train_inputs), m_chol.train_targets)
        mine = gp.mll_per_point().detach()
        print(f"MLL per point: lgp {mine.numpy()}  gpytorch-cholesky {ref.numpy()}  "
              f"max rel diff {((mine - ref).abs() / ref.abs()).max().item():.1e}")
    except ImportError:
        print("gpytorch not installed: pip install -r requirements-bench.txt for the comparison")
    print_times(steps, ours, args.repeats)


if __name__ == "__main__":
    main()
