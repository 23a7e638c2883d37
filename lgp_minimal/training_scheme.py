"""A training scheme that includes the task: rounds of training the whole latent model and
collecting episodes with the current agent (beyond the thesis: its Chapter 6's proposal of "a
different training scheme which includes the considered task, such as the schemes used in PILCO
or PlaNet", with data collected "following the current best policy").

The thesis trains once, on random rollouts (Section 5.7.2), and plans afterwards (Section 5.8).
PILCO alternates: learn the model on all data so far, improve the policy on it, run the policy
and add what it saw; PlaNet does the same with a planner for a policy. ``task_including_training``
follows that loop for the latent GP dynamics model:

    round 0:  train the joint model on the random sequences (or start from a trained one) and
              its reward (fitted on its encodings, or trained jointly: ``JointConfig.reward``)
    round r:  1. collect ``episodes`` MPC episodes with the current model and reward, from the
                 task's start, with exploration noise (``SchemeConfig.exploration``);
              2. add them to the training sequences (cut into sequences of the same length);
              3. train the whole model on all the sequences, warm-started from the last one
                 (``latent_training.train_joint(init_from=model)``: networks, GP
                 hyperparameters, reward model), for ``epochs`` epochs;
              4. fit the reward MLP again on the encodings of all the sequences (unless it is
                 trained jointly).

Nothing in it depends on the system: the episodes' start is the system's ``task_start`` (its
registry entry, ``envs.system``) and their action repeat the one the random sequences were
collected at (so every transition in the data spans one model time step). Each round keeps its
episodes and its training checkpoint in ``folder``, so an interrupted run resumes where it stopped.
"""
from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium
import numpy as np

from . import envs
from .checkpoint import state_fingerprint
from .control import mpc_episode, train_reward_model
from .data import Rollouts, concatenate, episode_sequences
from .files import atomic_write
from .latent_model import LatentGPDynamics
from .joint_config import JointConfig
from .latent_training import train_joint
from .planning import CEMConfig
from .progress import tqdm

EPISODE_KEYS = ("frames", "states", "actions", "rewards", "plan_time_s")   # what a round keeps of its episodes
ID_STRIDE = 100_000                                           # rollout ids of round r from r * ID_STRIDE


@dataclass(frozen=True)
class SchemeConfig:
    """The loop's settings (the model's own are a ``JointConfig``).

    rounds: rounds of collecting and training after round 0. episodes: MPC episodes per round.
    steps: model steps per episode. epochs: joint epochs per round (warm-started). exploration:
    standard deviation of the Gaussian action noise while collecting, a fraction of the action
    bound (PlaNet: 0.3). start: the episodes' start (None: the system's ``task_start``).
    """

    rounds: int
    episodes: int = 1
    steps: int = 100
    epochs: int = 50
    exploration: float = 0.3
    start: str | None = None

    def __post_init__(self):
        for name in ("rounds", "episodes", "steps", "epochs"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= (0 if name == "rounds" else 1)):
                low = 0 if name == "rounds" else 1
                raise ValueError(f"SchemeConfig.{name} must be an integer >= {low}, got {value!r}")
        if not (isinstance(self.exploration, (int, float)) and np.isfinite(self.exploration) and self.exploration >= 0):
            raise ValueError(f"SchemeConfig.exploration must be a number >= 0 (a fraction of the action "
                             f"bound), got {self.exploration!r}")

    def fields(self) -> dict:
        return asdict(self)


def fit_reward(model: LatentGPDynamics, data: Rollouts, seed: int = 0):
    """The reward the agent plans with: the jointly trained ``model.reward_model``, else Section
    5.8's reward MLP fitted on the encodings of ``data``, its actions and its rewards."""
    if model.reward_model is not None:
        return model.reward_model.eval()
    z = model.encode_rollouts(data).numpy()
    A = data.actions.shape[-1]
    return train_reward_model(z, data.actions.reshape(-1, A), data.rewards.reshape(-1), seed=seed)[0]


def _save_episodes(path: Path, episodes: list[dict], settings: str) -> None:
    arrays = {f"{k}_{e}": np.asarray(run[k]) for e, run in enumerate(episodes) for k in EPISODE_KEYS}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, settings=np.array(settings), **arrays)
    atomic_write(path, buffer.getvalue())


def _load_episodes(path: Path, count: int, settings: str) -> list[dict]:
    """A round's episodes kept by an earlier run, refused if that run had other settings or
    another agent (they would not be what this run collects)."""
    with np.load(path) as f:
        if "settings" not in f.files or str(f["settings"]) != settings:
            raise ValueError(f"{path} holds episodes collected with other settings or by another agent; "
                             f"delete it (or give another folder) to collect them again")
        return [{k: f[f"{k}_{e}"] for k in EPISODE_KEYS if f"{k}_{e}" in f.files} for e in range(count)]


def task_including_training(env_id: str, train: Rollouts, val: Rollouts, joint: JointConfig,
                            scheme: SchemeConfig, cem: CEMConfig, *, first: LatentGPDynamics | None = None,
                            init_from=None, folder: str | Path | None = None, propagation=None,
                            device=None, progress: bool = True) -> dict:
    """The loop of the module's docstring.

    Args:
        env_id: a registered system. train, val: its random sequences (``recipes.joint_data``);
            the agent's episodes join ``train``, ``val`` stays the random validation sequences.
            The episodes repeat each action as ``train`` was collected (its ``config``'s
            ``action_repeat``; the system's where ``train`` does not say).
        joint: the model's settings for round 0; rounds 1.. use them with ``scheme.epochs``.
        scheme: the loop's settings. cem: the planner's sizes (``recipes.cem_config(budget)``).
        first: a trained joint model to start from instead of training round 0 (e.g. the book's
            stored one, whose settings must be ``joint``'s); init_from: round 0's warm start.
        folder: where each round keeps its episodes and checkpoint (None: nothing kept).
        propagation: how plans are scored (``control.mpc_episode``'s; default mean propagation).
    Returns a dict: ``model`` and ``reward`` (the last round's agent), ``data`` (all training
    sequences), ``rounds`` (per round: the episodes' returns, the sequences, the seconds of
    planning the episodes and of the training's epochs, as measured when they ran, also for a
    round read back, and the training's best epoch) and ``episodes`` (per round, what was
    collected).
    """
    if not isinstance(scheme, SchemeConfig):
        raise TypeError(f"scheme must be a SchemeConfig, got {type(scheme).__name__}")
    if not isinstance(joint, JointConfig):
        raise TypeError(f"joint must be a JointConfig, got {type(joint).__name__}")
    if scheme.rounds and scheme.steps < train.length:
        raise ValueError(f"SchemeConfig.steps ({scheme.steps}) must be at least the sequences' length "
                         f"({train.length}): each episode joins the data as sequences of that length")
    system = envs.system(env_id)
    repeat = int(train.config.get("action_repeat", system.action_repeat))    # the data's model time step
    folder = None if folder is None else Path(folder)
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    checkpoint = lambda name: None if folder is None else folder / name
    if first is None:
        model, history = train_joint(env_id, train, val, joint, init_from=init_from, device=device,
                                     checkpoint=checkpoint("round-0.pt"), progress=progress)
        best, seconds = int(history["best_epoch"]), float(np.sum(history["epoch_time_s"]))
    else:
        model, best, seconds = first, None, 0.0
    reward = fit_reward(model, train, joint.seed)
    rounds = [{"round": 0, "sequences": int(train.n_rollouts), "returns": [], "collect_s": 0.0,
               "train_s": seconds, "best_epoch": best}]
    episodes_by_round = [[]]
    data = train
    env = gymnasium.make(env_id)
    start = system.task_start if scheme.start is None else scheme.start
    for r in tqdm(range(1, scheme.rounds + 1), desc="rounds", disable=not progress, leave=False):
        path = checkpoint(f"round-{r}-episodes.npz")
        settings = json.dumps({"scheme": scheme.fields(), "cem": cem.fields(), "round": r, "env_id": env_id,
                               "model": state_fingerprint(model), "reward": state_fingerprint(reward)},
                              sort_keys=True)
        if path is not None and path.is_file():
            episodes = _load_episodes(path, scheme.episodes, settings)
        else:
            episodes = [mpc_episode(env, model, reward, scheme.steps, cem, propagation=propagation,
                                    start=start, seed=1000 * r + e, action_repeat=repeat,
                                    action_noise=scheme.exploration, progress=False)
                        for e in range(scheme.episodes)]
            if path is not None:
                _save_episodes(path, episodes, settings)
        collect_s = float(sum(np.sum(e.get("plan_time_s", 0.0)) for e in episodes))  # planning, also when read back
        data = concatenate(data, episode_sequences(env_id, episodes, train.length, train, r * ID_STRIDE))
        model, history = train_joint(env_id, data, val, joint.replace(epochs=scheme.epochs), init_from=model,
                                     checkpoint=checkpoint(f"round-{r}.pt"), device=device, progress=progress)
        reward = fit_reward(model, data, joint.seed)
        rounds.append({"round": r, "sequences": int(data.n_rollouts),
                       "returns": [float(np.sum(e["rewards"])) for e in episodes], "collect_s": collect_s,
                       "train_s": float(np.sum(history["epoch_time_s"])), "best_epoch": int(history["best_epoch"])})
        episodes_by_round.append(episodes)
        if folder is not None:
            atomic_write(folder / "rounds.json", json.dumps(rounds, indent=1).encode())
    return {"model": model, "reward": reward, "data": data, "rounds": rounds, "episodes": episodes_by_round}
