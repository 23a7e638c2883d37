"""The reward model and model-predictive control (Sections 4.7.1, 4.7.3, 5.8).

``train_reward_model`` fits ``nets.RewardMLP`` with the mean squared error, Adam, 20 % of the data
held out for validation, and stops after ``patience`` (5) epochs without a better validation loss,
keeping the best epoch (Section 5.8). Beyond the thesis, ``standardize=True`` fits the network on
inputs and rewards standardised with the training part's mean and standard deviation (the maps
are part of the model, so it is called on raw states and actions as before); on the Pendulum's
latent states it fits the rewards more than twice as well (chapter 5.8).

``mpc_episode`` closes the loop in a real environment: at every step it forms the belief from what
the model may see (the physical state for a model on states, the encoding of the last two frames
for a latent model), plans an action sequence with CEM (Algorithm 1) on the model's predicted
return under mean propagation (Section 4.6.1) or, beyond the thesis, on the expected return under
moment matching (Section 4.6.2, ``propagation.expected_planned_return``), applies the first action, and
re-plans. ``on_policy_mpc`` is Chapter 6's proposal: repeat episodes, adding what each one
visited to the GP's evidence.
"""
from __future__ import annotations

import copy
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import envs
from .linalg import all_finite
from .nets import RewardMLP
from .planning import CEMConfig, cem
from .progress import tqdm
from .propagation import MeanPropagation, mean_propagation


def train_reward_model(states, actions, rewards, max_epochs: int = 500, batch_size: int = 256,
                       lr: float = 1e-3, val_fraction: float = 0.2, patience: int = 5, seed: int = 0,
                       hidden: int = 100, standardize: bool = False) -> tuple[RewardMLP, dict]:
    """Fit r(s, a) on points (N, S), (N, A), (N,). ``standardize``: see the module docstring
    (False is the thesis's model).

    Returns the model (its best epoch's weights) and its history (T = epochs run):

    | Key            | Shape | Description                                          |
    |----------------|-------|------------------------------------------------------|
    | ``train_loss`` | (T,)  | mean squared error on the training part, per epoch   |
    | ``val_loss``   | (T,)  | on the held-out part (the rewards' units squared)    |
    | ``best_epoch`` | int   | the epoch (1-based) whose weights the model holds    |
    """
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
    if standardize:
        model.standardize(torch.cat([S[tr], A[tr]], 1), R[tr])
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


def mpc_episode(env, model, reward, steps: int, config: CEMConfig, *, propagation=None,
                start: str | None = None, seed: int = 0, action_repeat: int = 1,
                action_noise: float = 0.0, progress: bool = True) -> dict:
    """Closed-loop control (Section 4.7.3): re-plan with CEM at every step, apply the first action.

    Args:
        env: an ``lgp`` environment (``gymnasium.make(...)``); it is reset with ``start`` (a start
            name or a physical state; default its class's ``task_start``: hanging for the
            Pendulum, CartPole and Acrobot).
        model: in its own state space, with ``predict_mean(states, actions, dtype=None)`` and
            ``belief(observed_states (T, S), frames (T + 1, H, W, 3)) -> (T, S)``, which says what
            the model's state is: ``GPDynamics`` and ``true_dynamics.TrueDynamics`` take the
            observed state, ``LatentGPDynamics`` encodes the last two frames.
        reward: callable (states (..., S), actions (..., A)) -> (...,) in the model's space (the
            true reward, ``true_dynamics.observed_reward``, or a ``RewardMLP``).
        steps: model steps; each applies the action ``action_repeat`` times in the environment
            (the model's time step: 3 for the CartPole models of Section 5.7.2) and sums the rewards.
        config: the CEM sizes. propagation: how a plan is scored, ``MeanPropagation()`` (the
            default) or ``MomentMatching(belief_cov)``: anything with
            ``returns(model, reward, belief (S,), actions (J, H, A)) -> (J,)``.
        seed: of the start's noise and of step t's CEM samples (seed * 100003 + t).
        action_noise: exploration (beyond the thesis, for collecting data with the agent, as
            PlaNet does): Gaussian noise of this standard deviation, as a fraction of the action
            bound, added to each planned action before it is clipped and applied (0: none).
        progress: show a progress bar over the steps.
    Returns:
        a dict:

        | Key             | Shape             | Description                                        |
        |-----------------|-------------------|----------------------------------------------------|
        | ``states``      | (steps + 1, P)    | the physical states visited                        |
        | ``goal_angle``  | (steps + 1,)      | their degrees from the goal (``env.goal_angle``)   |
        | ``frames``      | (steps + 2, H, W, 3) | the frames seen (frame 0 is i_{-1})             |
        | ``actions``     | (steps, A)        | the actions applied                                |
        | ``rewards``     | (steps,)          | the environment's rewards (summed over repeats)    |
        | ``return``      | float             | their sum                                          |
        | ``beliefs``     | (steps, S)        | the model's state at each step                     |
        | ``plans``       | (steps, H, S)     | the predicted trajectory of each chosen plan       |
        | ``plan_time_s`` | (steps,)          | seconds to choose each action                      |
    """
    if not isinstance(config, CEMConfig):
        raise TypeError(f"config must be a CEMConfig, got {type(config).__name__}")
    propagation = MeanPropagation() if propagation is None else propagation
    if not callable(getattr(propagation, "returns", None)):
        raise TypeError(f"propagation must have returns(model, reward, belief, actions) (e.g. "
                        f"MeanPropagation() or MomentMatching()), got {propagation!r}")
    if not (isinstance(action_repeat, int) and action_repeat >= 1) or steps < 1:
        raise ValueError(f"steps and action_repeat must be integers >= 1, got {steps}, {action_repeat}")
    if not (isinstance(action_noise, (int, float)) and np.isfinite(action_noise) and action_noise >= 0):
        raise ValueError(f"action_noise must be a number >= 0 (a fraction of the action bound), got {action_noise!r}")
    noise = np.random.default_rng([seed, 7919]) if action_noise else None      # exploration's own stream
    base = envs.unwrap(env)
    start = base.task_start if start is None else start
    low, high = float(base.action_space.low[0]), float(base.action_space.high[0])
    A = base.action_space.shape[0]
    base.reset(seed=seed, options={"start": start} if isinstance(start, str) else {"state": start})
    frames = [base.render_states(base.state[None])[0]] * 2                  # i_{-1} = i_0 at rest
    out = {k: [] for k in ("actions", "rewards", "beliefs", "plans", "plan_time_s")}
    states = [base.state.copy()]
    for t in tqdm(range(steps), desc="MPC", disable=not progress, leave=False):
        t0 = time.perf_counter()
        belief = torch.as_tensor(model.belief(base.observe(base.state)[None], np.stack(frames[-2:])),
                                 dtype=torch.float64)[0]                    # (S,)
        if not all_finite(belief):
            raise ValueError(f"the belief at step {t} ({type(model).__name__}.belief) is NaN or "
                             "inf; the model cannot plan from it")
        warm = None
        if config.warm_start and t > 0:              # the last plan shifted by one step
            warm = torch.cat([plan[1:], plan[-1:]], 0)
        plan = cem(lambda a: propagation.returns(model, reward, belief, a), config, A, (low, high),
                   seed=seed * 100003 + t, initial_mean=warm)
        with torch.no_grad():
            predicted = mean_propagation(model, belief[None], plan[None])[0]
        action = plan[0].numpy().astype(np.float32)
        if action_noise:
            action = np.clip(action + action_noise * high * noise.standard_normal(A), low, high).astype(np.float32)
        r = 0.0
        for _ in range(action_repeat):
            r += base.step(action)[1]
        out["plan_time_s"].append(time.perf_counter() - t0)
        states.append(base.state.copy())
        frames.append(base.render_states(base.state[None])[0])
        for k, v in (("actions", action), ("rewards", float(r)), ("beliefs", belief.numpy()),
                     ("plans", predicted.numpy())):
            out[k].append(v)
    result = {k: np.asarray(v) for k, v in out.items()}
    result["states"] = np.asarray(states)
    result["goal_angle"] = base.goal_angle(result["states"])
    result["frames"] = np.asarray(frames)
    result["return"] = float(result["rewards"].sum())
    return result


def observed_transitions(env, model, episode: dict):
    """The transitions an episode of :func:`mpc_episode` visited, in the model's state space
    (``model.belief`` of its states and frames): states (T, S), actions (T, A), next states
    (T, S), float64."""
    s = torch.as_tensor(model.belief(env.unwrapped.observe(episode["states"]), episode["frames"]),
                        dtype=torch.float64)                                # (T + 1, S)
    a = torch.as_tensor(episode["actions"], dtype=torch.float64)
    return s[:-1], a, s[1:]


def on_policy_mpc(env, model, reward, rounds: int, steps: int, config: CEMConfig, *,
                  refit_iterations: int = 0, refit_reward=None, seed: int = 0, progress: bool = True,
                  **mpc_kwargs) -> list[dict]:
    """Chapter 6's on-policy data collection: plan and act with MPC, add the executed transitions
    to the GP's evidence, optionally refit the hyperparameters on all evidence, repeat.

    ``model`` (a ``GPDynamics``, or a ``LatentGPDynamics`` whose networks stay fixed) is changed
    in place. ``refit_reward``: optional, called after each round with the episodes so far; it
    returns the reward the next round plans with (e.g. a reward model refit on them). Round k
    uses seed ``seed + k``. ``mpc_kwargs`` go to :func:`mpc_episode`. Returns its episodes in
    order; each has ``evidence`` (the GP's evidence size while it was planned).
    """
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    if refit_reward is not None and not callable(refit_reward):
        raise TypeError(f"refit_reward must be a function (episodes) -> reward, got {refit_reward!r}")
    episodes = []
    for k in tqdm(range(rounds), desc="on-policy rounds", disable=not progress, leave=False):
        episode = mpc_episode(env, model, reward, steps, config, seed=seed + k, progress=progress,
                              **mpc_kwargs)
        episode["evidence"] = int(model.require_gp().train_x.shape[0])
        episodes.append(episode)
        model.extend_data(*observed_transitions(env, model, episode))
        if refit_iterations:
            model.refit(refit_iterations)
        if refit_reward is not None:
            reward = refit_reward(episodes)
    return episodes
