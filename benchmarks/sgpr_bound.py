"""Benchmark: one SGPR bound-plus-gradient step (Titsias's collapsed bound), lgp_minimal vs GPyTorch.

N = 10000, M = 300 inducing inputs, D = 4, E = 3 outputs, float64, CPU. lgp_minimal's ``SparseGP``
computes the E bounds in one batch; GPyTorch 1.15.2's SGPR (an ``ExactGP`` whose kernel is an
``InducingPointKernel``, with ``ExactMarginalLogLikelihood``, which adds the trace term) runs one
model per output, summed, with the same hyperparameters and inducing inputs. Prints the bounds per
point of both (they must agree), the median of --repeats steps of each (interleaved) and the ratio.
Not a timed test.

    pip install -r requirements-bench.txt
    python benchmarks/sgpr_bound.py [--n 10000] [--m 300] [--repeats 7]
"""
from __future__ import annotations

import argparse

import torch

from lgp_minimal.sparse_gp import SparseGP

from mll_step import print_times

LENGTHSCALE, OUTPUTSCALE, NOISE = 1.5, 1.0, 0.05


def lgp_step(x, y, Z):
    gp = SparseGP(x, y, Z, lengthscale=LENGTHSCALE, outputscale=OUTPUTSCALE, noise=NOISE)

    def step():
        gp.zero_grad()
        gp.log_marginal_likelihood().sum().backward()
    return gp, step


def gpytorch_step(x, y, Z):
    import gpytorch

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self, train_x, train_y, likelihood):
            super().__init__(train_x, train_y, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=x.shape[1]))
            self.covar_module = gpytorch.kernels.InducingPointKernel(base, inducing_points=Z.clone(),
                                                                     likelihood=likelihood)

        def forward(self, inp):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(inp), self.covar_module(inp))

    models, mlls = [], []
    for e in range(y.shape[1]):
        likelihood = gpytorch.likelihoods.GaussianLikelihood()
        model = SGPR(x, y[:, e].contiguous(), likelihood).double()
        model.covar_module.base_kernel.base_kernel.lengthscale = LENGTHSCALE
        model.covar_module.base_kernel.outputscale = OUTPUTSCALE
        likelihood.noise = NOISE
        model.train(), likelihood.train()
        models.append(model)
        mlls.append(gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model))

    def bounds():
        return torch.stack([mll(m(*m.train_inputs), m.train_targets) for m, mll in zip(models, mlls)])

    def step():
        for m in models:
            m.zero_grad()
        (-bounds().sum()).backward()
    return bounds, step


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000)
    parser.add_argument("--m", type=int, default=300)
    parser.add_argument("--d", type=int, default=4)
    parser.add_argument("--e", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    torch.manual_seed(0)
    N, M, D, E = args.n, args.m, args.d, args.e
    x = torch.rand(N, D, dtype=torch.float64) * 4 - 2
    y = torch.stack([torch.sin(x.sum(-1) + e) for e in range(E)], -1) + 0.1 * torch.randn(N, E, dtype=torch.float64)
    Z = x[torch.randperm(N)[:M]].clone()
    print(f"SGPR bound and gradient: N={N} M={M} D={D} E={E} float64, torch threads="
          f"{torch.get_num_threads()}, median of {args.repeats} steps")
    gp, step = lgp_step(x, y, Z)
    ours = "lgp_minimal SparseGP (E batched)"
    steps = {ours: step}
    try:
        import gpytorch
        bounds, step_gpytorch = gpytorch_step(x, y, Z)
        steps[f"gpytorch {gpytorch.__version__} SGPR (E models)"] = step_gpytorch
        with torch.no_grad():
            ref = bounds()
            # lgp_minimal adds 1e-6 sigma_f^2 to K_uu's diagonal (GPflow's default jitter), GPyTorch
            # far less: the bounds are compared without lgp_minimal's jitter
            exact = SparseGP(x, y, Z, lengthscale=LENGTHSCALE, outputscale=OUTPUTSCALE, noise=NOISE, jitter=0.0)
            mine = exact.log_marginal_likelihood() / N
            jittered = gp.log_marginal_likelihood() / N
        print(f"bound per point: lgp {mine.numpy()}  gpytorch {ref.numpy()}  "
              f"max rel diff {((mine - ref).abs() / ref.abs()).max().item():.1e} "
              f"(with lgp's jitter {((jittered - ref).abs() / ref.abs()).max().item():.1e})")
    except ImportError:
        print("gpytorch not installed: pip install -r requirements-bench.txt for the comparison")
    print_times(steps, ours, args.repeats)


if __name__ == "__main__":
    main()
