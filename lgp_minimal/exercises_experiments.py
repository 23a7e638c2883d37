"""Exercise checkers for the experiments of Chapter 5: the metrics of Section 5.3 on learned
representations (5.5), the latent model's evidence and image errors (5.7), the reward model's data
and one MPC step in latent space (5.8), and transfer by new evidence with the plan error (5.9).
Re-exported by ``lgp_minimal.exercises``. Every case is small and seeded: each check runs in
seconds on a laptop CPU."""
from __future__ import annotations

import copy
from typing import Callable

import numpy as np
import torch

from .control import planned_return
from .data import stack_frames
from .dynamics import GPDynamics, transitions
from .latent_model import LatentGPDynamics
from .exercise_compare import DT, CheckFailed, _compare, call_student
from .metrics import plan_error, svr_regression_error
from .nets import Decoder, Encoder, RewardMLP
from .planning import CEMConfig, cem


def _images(g, *shape) -> torch.Tensor:
    return torch.rand(*shape, generator=g)


# ----- Section 5.5: the metrics of Section 5.3 -------------------------------------------------------
def check_reconstruction_error(student_error: Callable, n_cases: int = 10, seed: int = 20) -> None:
    """Check ``student_error(reconstructions (B, 6, 64, 64), observations (B, 6, 64, 64)) -> float``:
    the squared error summed over the 6 x 64 x 64 values of an observation, averaged over the B
    observations (Section 5.3, the scale of Tables 5.1 and 5.2)."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        B = int(torch.randint(2, 6, (1,), generator=g))
        rec, obs = _images(g, B, 6, 64, 64), _images(g, B, 6, 64, 64)
        per_obs = (rec - obs).pow(2).flatten(1).sum(-1)
        expected = per_obs.mean().to(DT)
        got = call_student(student_error, rec, obs)
        got = torch.as_tensor(float(got), dtype=DT)
        _compare("the reconstruction error", got, expected, f"a batch of B={B} observations", rtol=1e-5,
                 diagnoses={"the squared error is averaged over the pixels too (a per-pixel mean; the "
                            "thesis sums over the 6 x 64 x 64 values)": (rec - obs).pow(2).mean().to(DT),
                            "the errors are summed over the batch instead of averaged": per_obs.sum().to(DT),
                            "the square root is taken (an RMSE, not the squared error)": per_obs.sqrt().mean().to(DT)})
    print(f"check_reconstruction_error: correct on {n_cases} random batches")


def check_svr_regression(student_regression: Callable, n_cases: int = 3, seed: int = 21) -> None:
    """Check ``student_regression(train_latents (N, J), train_states (N, S), test_latents (M, J),
    test_states (M, S)) -> float`` against ``metrics.svr_regression_error``: one RBF SVR per state
    dimension on standardised latents, the RMSE over test points and dimensions."""
    from sklearn.svm import SVR

    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        N, M, J, S = 80, 40, 3, 3
        scale = rng.uniform(5, 50, size=J)                      # learned latents have any scale
        z, zt = rng.normal(size=(N, J)) * scale, rng.normal(size=(M, J)) * scale
        W = rng.normal(size=(J, S))
        s, st = np.tanh(z / scale @ W), np.tanh(zt / scale @ W)
        expected = svr_regression_error(z, s, zt, st, max_train=None)
        got = float(call_student(student_regression, z, s, zt, st))
        raw = np.stack([SVR().fit(z, s[:, d]).predict(zt) for d in range(S)], 1)
        per_dim = svr_regression_error(z, s, zt, st, max_train=None, per_dimension=True)
        _compare("the regression error", torch.tensor(got, dtype=DT), torch.tensor(expected, dtype=DT),
                 f"N={N} train and M={M} test points, J={J} latent and S={S} state dimensions", rtol=1e-6,
                 diagnoses={"the latents are not standardised with the train statistics first (their "
                            "scale is arbitrary)": torch.tensor(np.sqrt(((raw - st) ** 2).mean()), dtype=DT),
                            "the RMSEs of the dimensions are averaged instead of one RMSE over all "
                            "points and dimensions": torch.tensor(per_dim.mean(), dtype=DT)})
    print(f"check_svr_regression: correct on {n_cases} random cases")


# ----- Section 5.7: the latent model's evidence and its image errors -------------------------------
class MotionEncoder(torch.nn.Module):
    """A fixed encoder for the checks that sees motion: fixed random projections of i_t - i_{t-1}
    (so that stacking the two frames in the wrong order flips the state)."""

    def __init__(self, latent_dim: int = 3):
        super().__init__()
        self.latent_dim = latent_dim
        g = torch.Generator().manual_seed(0)
        self.register_buffer("weights", torch.randn(latent_dim, 3, 64, 64, generator=g) / 64)

    def forward(self, obs):
        diff = obs[:, :3] - obs[:, 3:]                                   # (B, 3, 64, 64)
        return torch.einsum("bchw,jchw->bj", diff, self.weights)


def tiny_latent_model(seed: int = 0, latent_dim: int = 3, motion: bool = False) -> LatentGPDynamics:
    """A small latent GP dynamics model with random networks (width 4) and random evidence, for the
    checks: the same model for the same seed. ``motion``: the fixed :class:`MotionEncoder` instead of
    a random CNN."""
    torch.manual_seed(seed)
    encoder = MotionEncoder(latent_dim) if motion else Encoder(latent_dim, probabilistic=False, width=4)
    model = LatentGPDynamics(encoder, Decoder(latent_dim, width=4), GPDynamics(latent_dim, 1))
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(30, latent_dim, generator=g, dtype=DT)
    a = torch.rand(30, 1, generator=g, dtype=DT) * 4 - 2
    model.gp_dynamics.set_data(s, a, s + 0.1 * torch.randn(30, latent_dim, generator=g, dtype=DT))
    return model


def check_set_evidence(student_set_evidence: Callable, n_cases: int = 3, seed: int = 22) -> None:
    """Check ``student_set_evidence(model, obs (N, 6, 64, 64), actions (N, A), next_obs) -> None``:
    the GP's evidence becomes the encoded transitions (s_t, a_t) -> s_{t+1}, hyperparameters kept."""
    g = torch.Generator().manual_seed(seed)
    for k in range(n_cases):
        model = tiny_latent_model(seed + k)
        hyper = {n: getattr(model.gp_dynamics.gp, n).detach().clone() for n in ("lengthscale", "outputscale", "noise")}
        N = int(torch.randint(5, 20, (1,), generator=g))
        obs, nxt = _images(g, N, 6, 64, 64), _images(g, N, 6, 64, 64)
        actions = torch.rand(N, 1, generator=g, dtype=DT) * 4 - 2
        reference = copy.deepcopy(model)
        reference.set_evidence(obs, actions, nxt)
        call_student(student_set_evidence, model, obs, actions, nxt)
        gp, ref = model.gp_dynamics.gp, reference.gp_dynamics.gp
        case = f"N={N} transitions"
        swapped = torch.cat([model.encode(nxt).to(DT), actions], -1)
        _compare("the GP's training inputs [s_t, a_t]", gp.train_x, ref.train_x, case,
                 diagnoses={"the inputs are the encodings of the next observations": swapped})
        _compare("the GP's training targets s_{t+1}", gp.train_y, ref.train_y, case,
                 diagnoses={"the targets are the encodings of o_t, not of o_{t+1}": model.encode(obs).to(DT)})
        for name, value in hyper.items():
            _compare(f"the GP's {name} (it must not change)", getattr(gp, name).detach(), value, case)
    print(f"check_set_evidence: correct on {n_cases} random cases")


def check_image_errors(student_errors: Callable, n_cases: int = 3, seed: int = 23) -> None:
    """Check ``student_errors(model, obs0 (B, 6, 64, 64), actions (B, H, A), frames (B, H, 64, 64, 3))
    -> (H,)``: the image error of Section 5.7 at each horizon h, the predicted frame i_{t+h}
    (channels 0-2 of the decoded prediction) against the true frame, squared error summed over its
    64 x 64 x 3 values, averaged over the B sequences."""
    g = torch.Generator().manual_seed(seed)
    for k in range(n_cases):
        model = tiny_latent_model(seed + k)
        B, H = int(torch.randint(2, 5, (1,), generator=g)), int(torch.randint(2, 6, (1,), generator=g))
        obs0 = _images(g, B, 6, 64, 64)
        actions = torch.rand(B, H, 1, generator=g, dtype=DT) * 4 - 2
        frames = _images(g, B, H, 64, 64, 3)
        with torch.no_grad():
            _, decoded = model.predict_observations(obs0, actions)                 # (B, H, 6, 64, 64)
        first = decoded[:, :, :3].permute(0, 1, 3, 4, 2)                          # (B, H, 64, 64, 3)
        expected = (first - frames).pow(2).flatten(2).sum(-1).mean(0).to(DT)
        both = torch.cat([first, decoded[:, :, 3:].permute(0, 1, 3, 4, 2)], -1)
        got = call_student(student_errors, model, obs0, actions, frames)
        _compare("the image errors over the horizon", torch.as_tensor(got), expected, f"B={B}, H={H}",
                 rtol=1e-5, diagnoses={
                     "the previous frame i_{t+h-1} (channels 3-5) is compared instead of i_{t+h}":
                         (decoded[:, :, 3:].permute(0, 1, 3, 4, 2) - frames).pow(2).flatten(2).sum(-1).mean(0).to(DT),
                     "the error is a per-pixel mean instead of the sum over the frame":
                         (first - frames).pow(2).flatten(2).mean(-1).mean(0).to(DT),
                     "both frames of the observation are compared (6 channels)":
                         (both - torch.cat([frames, frames], -1)).pow(2).flatten(2).sum(-1).mean(0).to(DT)})
    print(f"check_image_errors: correct on {n_cases} random cases")


# ----- Section 5.8: the reward model's data and one MPC step in latent space -----------------------
def _tiny_rollouts(seed: int):
    from .data import collect_rollouts

    return collect_rollouts("lgp/Pendulum-v0", 2, 6, seed=seed, cache=False, progress=False)


def check_reward_data(student_data: Callable, seed: int = 24) -> None:
    """Check ``student_data(model, rollouts) -> (z (n T, S), actions (n T, A), rewards (n T,))``: the
    reward model's training data of Section 5.8, the encoding of the observation o_t at which each
    action a_t was taken and its reward r_t received."""
    model, rollouts = tiny_latent_model(seed), _tiny_rollouts(seed)
    got = call_student(student_data, model, rollouts)
    if not (isinstance(got, (tuple, list)) and len(got) == 3):
        raise CheckFailed("return (z, actions, rewards)")
    z, a, r = (torch.as_tensor(np.asarray(v), dtype=DT) for v in got)
    expected_z = model.encode_rollouts(rollouts).to(DT)
    obs = torch.as_tensor(rollouts.observations)[:, 1:]
    shifted = model.encode(obs.reshape(-1, *obs.shape[2:])).to(DT)
    case = f"{rollouts.n_rollouts} rollouts of {rollouts.actions.shape[1]} steps"
    _compare("z", z, expected_z, case, diagnoses={
        "z holds the encodings of o_{t+1}: the reward r_t belongs to the state s_t at which a_t was taken":
            shifted})
    _compare("the actions", a, torch.as_tensor(rollouts.actions.reshape(-1, rollouts.actions.shape[-1]), dtype=DT), case)
    _compare("the rewards", r, torch.as_tensor(rollouts.rewards.reshape(-1), dtype=DT), case)
    print("check_reward_data: z, actions and rewards aligned")


def check_latent_mpc_action(student_action: Callable, n_cases: int = 3, seed: int = 25) -> None:
    """Check ``student_action(model, reward, frames (2, 64, 64, 3) uint8 [i_{t-1}, i_t], config,
    seed) -> (A,)``: one step of Section 5.8's MPC in latent space, the first action of the CEM plan
    (sizes ``config``, a ``planning.CEMConfig``) from the encoding of o_t = [i_t, i_{t-1}]."""
    rollouts = _tiny_rollouts(seed)
    config = CEMConfig(horizon=5, iterations=2, candidates=20, elites=4)
    for k in range(n_cases):
        model = tiny_latent_model(seed + k, motion=True)
        torch.manual_seed(seed + k)
        reward = RewardMLP(3, 1)
        frames = rollouts.frames[k % 2, 3 + k:5 + k]                           # i_{t-1}, i_t (uint8)

        def first_action(pair):
            obs = torch.from_numpy(stack_frames(pair[None].astype(np.float32) / 255.0)[0, -1:])
            belief = model.encode(obs)[0].to(DT)
            plan = cem(lambda a: planned_return(model, reward, belief, a), config, 1, (-2.0, 2.0), seed=k)
            return plan[0]

        expected = first_action(frames)
        got = call_student(student_action, model, reward, frames, config, k)
        _compare("the action", torch.as_tensor(got, dtype=DT).reshape(-1), expected.to(DT), f"case {k + 1}",
                 rtol=1e-6, diagnoses={"the two frames are stacked in the wrong order (o_t is [i_t, i_{t-1}])":
                                       first_action(frames[::-1].copy()).to(DT)})
    print(f"check_latent_mpc_action: the first action of the plan on {n_cases} cases")


# ----- Section 5.9: transfer by new evidence, and the plan error -----------------------------------
def check_update_evidence(student_update: Callable, seed: int = 26) -> None:
    """Check ``student_update(model: GPDynamics, rollouts) -> None``: the evidence replaced by the
    transitions of ``rollouts`` (of the changed system), the hyperparameters kept (Section 5.9)."""
    from .data import collect_rollouts

    old = collect_rollouts("lgp/Pendulum-v0", 3, 10, seed=seed, cache=False, progress=False)
    new = collect_rollouts("lgp/Pendulum-v0", 2, 10, seed=seed + 1, cache=False, progress=False, mass=0.2)
    model = GPDynamics(3, 1)
    model.fit(*transitions(old.states, old.actions), iterations=5, progress=False)
    hyper = {n: getattr(model.gp, n).detach().clone() for n in ("lengthscale", "outputscale", "noise")}
    call_student(student_update, model, new)
    S, A, S2 = transitions(new.states, new.actions)
    case = "2 new rollouts of 10 steps with mass 0.2"
    if model.gp.train_x.shape[0] == S.shape[0] + 3 * 10:
        raise CheckFailed("the new transitions were added to the old ones; Section 5.9 replaces the evidence")
    _compare("the GP's inputs [s_t, a_t]", model.gp.train_x, torch.cat([S, A], -1).to(DT), case)
    _compare("the GP's targets s_{t+1}", model.gp.train_y, S2.to(DT), case)
    for name, value in hyper.items():
        _compare(f"the {name} (new evidence, same hyperparameters: no refit)", getattr(model.gp, name).detach(),
                 value, case)
    print("check_update_evidence: new evidence, same hyperparameters")


def check_plan_error(student_plan_error: Callable, n_cases: int = 10, seed: int = 27) -> None:
    """Check ``student_plan_error(plans (T, H, S), beliefs (T, S), k) -> float``: how far the states a
    plan predicted for its first k steps are from the states then reached (Section 5.9)."""
    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        T, H, S = int(rng.integers(4, 12)), 6, 3
        k = int(rng.integers(1, H))
        plans, beliefs = rng.normal(size=(T, H, S)), rng.normal(size=(T, S))
        expected = plan_error(plans, beliefs, k)
        shifted = float(np.mean([np.linalg.norm(plans[t][j] - beliefs[t + j]) for t in range(T) for j in range(k)
                                 if t + j < T]))
        squared = float(np.mean([np.sum((plans[t][j] - beliefs[t + j + 1]) ** 2) for t in range(T)
                                 for j in range(k) if t + j + 1 < T]))
        got = float(call_student(student_plan_error, plans, beliefs, k))
        _compare("the plan error", torch.tensor(got, dtype=DT), torch.tensor(expected, dtype=DT),
                 f"T={T} steps, k={k}", rtol=1e-9,
                 diagnoses={"plan_t[j] is compared with belief_{t+j}: the plan's first state is the "
                            "next one, s_{t+1}": torch.tensor(shifted, dtype=DT),
                            "the squared distance is averaged instead of the distance": torch.tensor(squared, dtype=DT)})
    print(f"check_plan_error: correct on {n_cases} random cases")
