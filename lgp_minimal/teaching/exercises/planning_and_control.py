"""Exercise checkers for planning and control (Section 4.7): the CEM refit of Eq. (4.7.5) and the
MPC loop of Section 4.7.3 (exercises/04_7_planning_and_control_exercises.ipynb)."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from .compare import DT, CheckFailed, call_student, compare


def check_cem_refit(student_refit: Callable, n_cases: int = 10, seed: int = 12) -> None:
    """Check ``student_refit(actions (J, H, A), returns (J,), K) -> (mean (H, A), std (H, A))``
    against ``planning.cem_refit`` (Eq. 4.7.5 on the K highest returns)."""
    from ...planning import cem_refit

    g = torch.Generator().manual_seed(seed)
    for _ in range(n_cases):
        J, H, A = int(torch.randint(5, 40, (1,), generator=g)), int(torch.randint(1, 6, (1,), generator=g)), \
            int(torch.randint(1, 3, (1,), generator=g))
        K = int(torch.randint(2, J, (1,), generator=g))
        actions = torch.randn(J, H, A, generator=g, dtype=DT)
        returns = torch.randn(J, generator=g, dtype=DT)
        mean, std = cem_refit(actions, returns, K)
        got = call_student(student_refit, actions, returns, K)
        if not (isinstance(got, (tuple, list)) and len(got) == 2):
            raise CheckFailed("return the new mean and standard deviation as a tuple (mean, std)")
        case = f"J={J}, H={H}, A={A}, K={K}"
        worst = actions[torch.topk(-returns, K).indices]
        top = actions[torch.topk(returns, K).indices]
        compare("the new mean", got[0], mean, case,
                diagnoses={"the K lowest returns are kept instead of the highest": worst.mean(0),
                           "all J candidates are averaged instead of the K elites": actions.mean(0),
                           "K - 1 elites are kept instead of K (an off-by-one)":
                               actions[torch.topk(returns, K - 1).indices].mean(0),
                           "K + 1 elites are kept instead of K (an off-by-one)":
                               actions[torch.topk(returns, min(K + 1, J)).indices].mean(0)})
        compare("the new standard deviation", got[1], std, case,
                diagnoses={"the unbiased 1 / (K - 1) estimate is used (Eq. 4.7.5 has 1 / K)": top.std(0),
                           "the variance is returned instead of the standard deviation": std**2,
                           "the K lowest returns are kept instead of the highest": worst.std(0, unbiased=False),
                           "all J candidates are used instead of the K elites": actions.std(0, unbiased=False)})
    print(f"check_cem_refit: mean and standard deviation correct on {n_cases} random cases")


def check_mpc_loop(student_loop: Callable, steps: int = 8) -> None:
    """Check ``student_loop(env, plan, steps) -> (states (steps + 1, 2), actions (steps, 1),
    rewards (steps,))`` on the Pendulum: reset to the hanging start with seed 0, then at every step
    t plan from the observed state, ``plan(belief (3,) float64 tensor, t) -> (H, 1)``, apply the
    first action and record the physical state and reward. Compared with ``control.mpc_episode``."""
    import gymnasium

    from ... import envs  # noqa: F401  (registers the environments)
    from ...control import mpc_episode
    from ...propagation import planned_return
    from ...planning import CEMConfig, cem
    from ...true_dynamics import TrueDynamics, observed_reward

    env = gymnasium.make("lgp/Pendulum-v0")
    model, reward = TrueDynamics(env), observed_reward(env)
    config = CEMConfig(horizon=6, iterations=2, candidates=60, elites=6)
    calls = []

    def plan(belief, t):
        belief = torch.as_tensor(belief, dtype=torch.float64).reshape(-1)
        if belief.shape != (3,):
            raise CheckFailed(f"plan expects the observed state (3,) [cos, sin, theta_dot], got shape "
                                 f"{tuple(belief.shape)}")
        result = cem(lambda a: planned_return(model, reward, belief, a), config, 1, (-2.0, 2.0),
                     seed=int(t))
        calls.append((belief.clone(), int(t), result.clone()))
        return result

    expected = mpc_episode(env, model, reward, steps, config, seed=0, progress=False)
    got = student_loop(env, plan, steps)
    if not (isinstance(got, (tuple, list)) and len(got) == 3):
        raise CheckFailed("return (states, actions, rewards)")
    states, actions, rewards = (np.asarray(v, dtype=np.float64) for v in got)
    if len(calls) == 1 and steps > 1:
        raise CheckFailed("plan was called once: that is open-loop control. MPC plans again from the "
                             "new observed state at every step and applies only the first action")
    if len(calls) != steps:
        raise CheckFailed(f"plan was called {len(calls)} times for {steps} steps; call it once per step")
    start = torch.as_tensor(env.unwrapped.observe(expected["states"][0]), dtype=torch.float64)
    if steps > 1 and all(torch.allclose(c[0], calls[0][0]) for c in calls) and \
            not torch.allclose(start, torch.as_tensor(env.unwrapped.observe(expected["states"][1]), dtype=torch.float64)):
        raise CheckFailed("every plan starts from the same belief: observe the environment's new state "
                             "(env.unwrapped.observe(env.unwrapped.state)) before planning each step")
    if [c[1] for c in calls] != list(range(steps)):
        raise CheckFailed(f"plan(belief, t) must be called with t = 0, 1, ..., {steps - 1}; got "
                             f"{[c[1] for c in calls]}")
    for name, g_, e_ in (("actions", actions, expected["actions"]), ("states", states, expected["states"]),
                         ("rewards", rewards, expected["rewards"])):
        if g_.shape != e_.shape:
            raise CheckFailed(f"{name} has shape {g_.shape}, expected {e_.shape}")
        if not np.allclose(g_, e_, rtol=1e-5, atol=1e-5):
            t = int(np.flatnonzero(~np.isclose(g_, e_, rtol=1e-5, atol=1e-5).reshape(len(g_), -1).all(-1))[0])
            hint = ""
            if name == "actions" and np.allclose(actions.reshape(-1), [c[2][-1, 0].item() for c in calls], atol=1e-5):
                hint = " They are the last action of each plan: apply the first one."
            raise CheckFailed(f"{name} differ from MPC's at index {t}: got {g_[t]}, expected {e_[t]}.{hint}")
    print(f"check_mpc_loop: the same states, actions and rewards as control.mpc_episode over {steps} steps")
