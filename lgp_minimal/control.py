"""The reward model and model-predictive control (Sections 4.7.1, 4.7.3, 5.8).

``train_reward_model`` fits ``nets.RewardMLP`` with the mean squared error, Adam, 20 % of the data
held out for validation, and stops after ``patience`` (5) epochs without a better validation loss,
keeping the best epoch (Section 5.8).

``mpc_episode`` closes the loop in a real environment: at every step it forms the belief from what
the model may see (the physical state for a model on states, the encoding of the last two frames
for a latent model), plans an action sequence with CEM (Algorithm 1) on the model's predicted
return under mean propagation (Section 4.6.1), applies the first action, and re-plans.
"""
from __future__ import annotations

import copy
import time

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from .data import stack_frames
from .nets import RewardMLP
from .planning import cem
from .propagation import mean_propagation


def train_reward_model(states, actions, rewards, max_epochs: int = 500, batch_size: int = 256,
                       lr: float = 1e-3, val_fraction: float = 0.2, patience: int = 5, seed: int = 0,
                       hidden: int = 100) -> tuple[RewardMLP, dict]:
    """Fit r(s, a) on points (N, S), (N, A), (N,). Returns the model (best epoch) and its history
    (``train_loss``, ``val_loss`` per epoch, ``best_epoch``)."""
    S = torch.as_tensor(np.asarray(states), dtype=torch.float32)
    A = torch.as_tensor(np.asarray(actions), dtype=torch.float32)
    R = torch.as_tensor(np.asarray(rewards), dtype=torch.float32).reshape(-1)
    if S.ndim != 2 or A.ndim != 2 or not (len(S) == len(A) == len(R)):
        raise ValueError(f"states (N, S), actions (N, A) and rewards (N,) expected, got "
                         f"{tuple(S.shape)}, {tuple(A.shape)}, {tuple(R.shape)}")
    if not (torch.isfinite(S).all() and torch.isfinite(A).all() and torch.isfinite(R).all()):
        raise ValueError("states, actions or rewards contain NaN or inf")
    if not 0 < val_fraction < 1 or len(S) < 5:
        raise ValueError(f"need 0 < val_fraction < 1 and at least 5 points, got {val_fraction}, {len(S)}")
    g = torch.Generator().manual_seed(seed)
    perm = torch.randperm(len(S), generator=g)
    n_val = max(1, int(round(val_fraction * len(S))))
    val, tr = perm[:n_val], perm[n_val:]
    torch.manual_seed(seed)
    model = RewardMLP(S.shape[1], A.shape[1], hidden)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    history = {"train_loss": [], "val_loss": []}
    best, best_state, best_epoch, waited = float("inf"), copy.deepcopy(model.state_dict()), 0, 0
    for epoch in range(max_epochs):
        model.train()
        total = 0.0
        for idx in tr[torch.randperm(len(tr), generator=g)].split(batch_size):
            loss = F.mse_loss(model(S[idx], A[idx]), R[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        with torch.no_grad():
            val_loss = float(F.mse_loss(model(S[val], A[val]), R[val]))
        history["train_loss"].append(total / len(tr))
        history["val_loss"].append(val_loss)
        if val_loss < best:
            best, best_state, best_epoch, waited = val_loss, copy.deepcopy(model.state_dict()), epoch + 1, 0
        else:
            waited += 1
            if waited >= patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    out = {k: np.asarray(v) for k, v in history.items()}
    out["best_epoch"] = best_epoch
    return model, out


def planned_return(model, reward, s0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Predicted return of action sequences (J, H, A) from the belief s0 (S,) under mean
    propagation: sum_t r(s_t, a_t) with s_0 = s0 and s_1.. predicted (rewards of the state before
    each step, as the environments compute them)."""
    J, H, _ = actions.shape
    start = s0.reshape(1, -1).expand(J, -1).to(torch.float64)
    with torch.no_grad():
        future = mean_propagation(model, start, actions)                    # (J, H, S)
        states = torch.cat([start[:, None], future[:, :-1]], 1)             # s_0 .. s_{H-1}
        return torch.as_tensor(reward(states, actions), dtype=torch.float64).sum(-1)


def mpc_episode(env, model, reward, steps: int, *, horizon: int, iterations: int, candidates: int,
                elites: int, latent: bool = False, start="hanging", seed: int = 0,
                progress: bool = True) -> dict:
    """Closed-loop control (Section 4.7.3): re-plan with CEM at every step.

    Args:
        env: an ``lgp`` environment (``gymnasium.make(...)``); it is reset with ``start``.
        model: ``predict_mean(states, actions)`` in its own state space: ``GPDynamics`` on the
            observed state encoding, or ``LatentGPDynamics`` with ``latent=True``.
        reward: callable (states (..., S), actions (..., A)) -> (...,) in the model's space (the
            true reward function or a ``RewardMLP``).
        steps: actions applied in the environment (Table 5.4: 100).
    Returns:
        ``states`` (steps + 1, P) physical states, ``actions`` (steps, A), ``rewards`` (steps,),
        ``return``, ``beliefs`` (steps, S) the model's states at each step, ``plans`` (steps, H, S)
        the predicted trajectories of the chosen plans, ``plan_time_s`` per step.
    """
    base = env.unwrapped
    low, high = float(base.action_space.low[0]), float(base.action_space.high[0])
    A = base.action_space.shape[0]
    base.reset(seed=seed, options={"start": start} if isinstance(start, str) else {"state": start})
    frames = [base.render_states(base.state[None])[0]] * 2                  # i_{-1} = i_0 at rest
    out = {k: [] for k in ("actions", "rewards", "beliefs", "plans", "plan_time_s")}
    states = [base.state.copy()]
    for t in tqdm(range(steps), desc="MPC", disable=not progress, leave=False):
        t0 = time.perf_counter()
        if latent:
            obs = stack_frames(np.stack(frames[-2:])[None].astype(np.float32) / 255.0)[0, -1:]
            belief = model.encode(torch.from_numpy(obs))[0].to(torch.float64)
        else:
            belief = torch.as_tensor(base.observe(base.state), dtype=torch.float64)
        plan = cem(lambda a: planned_return(model, reward, belief, a), horizon, A, (low, high),
                   iterations, candidates, elites, seed=seed * 100003 + t)
        with torch.no_grad():
            predicted = mean_propagation(model, belief[None], plan[None])[0]
        action = plan[0].numpy().astype(np.float32)
        _, r, *_ = base.step(action)
        out["plan_time_s"].append(time.perf_counter() - t0)
        states.append(base.state.copy())
        frames.append(base.render_states(base.state[None])[0])
        for k, v in (("actions", action), ("rewards", float(r)), ("beliefs", belief.numpy()),
                     ("plans", predicted.numpy())):
            out[k].append(v)
    result = {k: np.asarray(v) for k, v in out.items()}
    result["states"] = np.asarray(states)
    result["return"] = float(result["rewards"].sum())
    return result
