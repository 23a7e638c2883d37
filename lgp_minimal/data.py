"""Random-interaction rollouts with two-frame image observations (Section 5.2), cached on disk.

``collect_rollouts`` applies uniformly random actions from the environment's start distribution
and records states, actions, rewards and frames. Frames are kept as uint8; the float observations
o_t = [i_t, i_{t-1}] (Section 4.3 with k = 2 frames) with Gaussian pixel noise (Section 5.2) are
built on access, so 500 rollouts x 30 steps take about 0.2 GB instead of 1.5 GB.

The frame before the first: each rollout starts one step earlier. The environment is reset (that
state follows the start distribution), one random action is applied, and the frame of the reset
state becomes i_{-1}; the recorded rollout starts at the state after that step. So every
observation, the first included, shows a real motion between its two frames.

Pixel noise is drawn per frame from a generator seeded by (seed, rollout, frame), so a frame has
the same noise in the two observations it appears in and on every access; noisy values are
clipped to [0, 1] (they are the targets of a binary cross-entropy later).

Cache: ``$LGP_CACHE`` or ``~/.cache/lgp`` (``$XDG_CACHE_HOME/lgp``), one .npz per configuration.
"""
from __future__ import annotations

import hashlib
import io
import json
import warnings
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import gymnasium
import numpy as np

from . import envs
from .files import atomic_write, ensure_writable, env_path
from .paths import CACHE_ENV_VAR
from .progress import tqdm

DATA_VERSION = 1                 # bump when the generation changes, to invalidate caches


CACHE_FIX = f"set ${CACHE_ENV_VAR} to a writable folder (or pass cache=False to keep nothing)"


def cache_dir() -> Path:
    """``$LGP_CACHE``, else ``$XDG_CACHE_HOME/lgp``, else ``~/.cache/lgp``: the data, the fitted
    GPs and the checkpoints of the networks a reader trains."""
    base = env_path("XDG_CACHE_HOME") or Path.home() / ".cache"
    return env_path(CACHE_ENV_VAR) or base / "lgp"


def stack_frames(frames: np.ndarray) -> np.ndarray:
    """Two-frame observations from frames (..., T + 2, H, W, 3) in [0, 1] (frame 0 is i_{-1}).

    Returns (..., T + 1, 6, H, W) float32: channels 0-2 are i_t, channels 3-5 are i_{t-1}.
    """
    f = np.moveaxis(np.asarray(frames, dtype=np.float32), -1, -3)        # (..., T + 2, 3, H, W)
    return np.concatenate([f[..., 1:, :, :, :], f[..., :-1, :, :, :]], axis=-3)


@dataclass(frozen=True)
class Rollouts:
    """n rollouts of ``length`` steps.

    Attributes (n rollouts, T = length, S observation-encoded state size, P physical state size):
        frames (n, T + 2, H, W, 3) uint8, frames[:, 0] is i_{-1};
        states (n, T + 1, S) float32, the encoding of Section 5.1 ((cos, sin, thdot) / (x, xdot,
        cos, sin, thdot)); physical_states (n, T + 1, P) float64 as in ``env.unwrapped.state``;
        actions (n, T, A) float32; rewards (n, T) float64, reward t of (state t, action t);
        rollout_ids (n,) the rollouts' indices in the collected set (they seed the pixel noise).
    """

    env_id: str
    frames: np.ndarray
    states: np.ndarray
    physical_states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    rollout_ids: np.ndarray
    seed: int
    pixel_noise: float = 0.01
    config: dict = field(default_factory=dict)

    @property
    def n_rollouts(self) -> int:
        return self.frames.shape[0]

    @property
    def length(self) -> int:
        return self.actions.shape[1]

    def _noisy_frames(self, i: int, frame_idx: np.ndarray) -> np.ndarray:
        """Frames of rollout i at frame_idx (k,) in [0, 1] with their pixel noise: (k, H, W, 3)."""
        f = self.frames[i, frame_idx].astype(np.float32) / 255.0
        if self.pixel_noise > 0:
            rid = int(self.rollout_ids[i])
            noise = np.stack([np.random.default_rng([self.seed, rid, int(j)]).standard_normal(
                f.shape[1:], dtype=np.float32) for j in frame_idx])
            f = np.clip(f + self.pixel_noise * noise, 0.0, 1.0)
        return f

    def observations_for(self, rollouts=None) -> np.ndarray:
        """Noisy two-frame observations of the given rollouts (all if None): (k, T + 1, 6, H, W)."""
        idx = range(self.n_rollouts) if rollouts is None else np.atleast_1d(rollouts)
        all_frames = np.arange(self.frames.shape[1])
        return np.stack([stack_frames(self._noisy_frames(int(i), all_frames)) for i in idx])

    @property
    def observations(self) -> np.ndarray:
        """All observations (n, T + 1, 6, H, W) float32. Large: prefer ``observation_batch``."""
        return self.observations_for(None)

    def observation_batch(self, rollout_idx, time_idx) -> np.ndarray:
        """Observations o_t for pairs (rollout_idx[b], time_idx[b]), t in 0..T: (B, 6, H, W)."""
        rollout_idx, time_idx = np.atleast_1d(rollout_idx), np.atleast_1d(time_idx)
        if rollout_idx.shape != time_idx.shape:
            raise ValueError("rollout_idx and time_idx must have the same shape")
        if time_idx.min(initial=0) < 0 or time_idx.max(initial=0) > self.length:
            raise ValueError(f"time_idx must lie in 0..{self.length}")
        out = [stack_frames(self._noisy_frames(int(i), np.array([t, t + 1])))[0]
               for i, t in zip(rollout_idx, time_idx)]
        return np.stack(out) if out else np.zeros((0, 6, *self.frames.shape[2:4]), np.float32)

    def subset(self, indices) -> "Rollouts":
        """The rollouts at ``indices`` (their pixel noise is unchanged)."""
        idx = np.atleast_1d(np.asarray(indices))
        return replace(self, frames=self.frames[idx], states=self.states[idx],
                       physical_states=self.physical_states[idx], actions=self.actions[idx],
                       rewards=self.rewards[idx], rollout_ids=self.rollout_ids[idx])

    def split(self, *counts: int) -> tuple["Rollouts", ...]:
        """Consecutive splits by rollout, e.g. ``train, val, test = r.split(100, 50, 50)``."""
        if any(c < 0 for c in counts) or sum(counts) > self.n_rollouts:
            raise ValueError(f"cannot split {self.n_rollouts} rollouts into {counts}")
        bounds = np.cumsum((0,) + counts)
        return tuple(self.subset(np.arange(a, b)) for a, b in zip(bounds[:-1], bounds[1:]))


def episode_sequences(env_id: str, episodes: list[dict], length: int, like: Rollouts,
                      first_id: int) -> Rollouts:
    """Episodes an agent collected (``control.mpc_episode``'s dicts: ``frames`` (T + 2, H, W, 3),
    ``states`` (T + 1, P) physical, ``actions`` (T, A), ``rewards`` (T,)) as sequences of ``length``
    steps beside the random ones: each episode cut into consecutive sequences (a remainder
    shorter than ``length`` is left out). They take the pixel noise of ``like`` (its seed and
    standard deviation) with rollout ids from ``first_id`` on, so that their noise differs from
    every other rollout's and :func:`concatenate` can join them."""
    _check_count("length", length)
    base = envs.system(env_id)
    cut = {k: [] for k in ("frames", "physical_states", "actions", "rewards")}
    for e in episodes:
        T = len(e["actions"])
        for a in range(0, T - length + 1, length):
            cut["frames"].append(e["frames"][a:a + length + 2])
            cut["physical_states"].append(e["states"][a:a + length + 1])
            cut["actions"].append(e["actions"][a:a + length])
            cut["rewards"].append(e["rewards"][a:a + length])
    if not cut["frames"]:
        raise ValueError(f"the episodes hold no sequence of {length} steps (lengths "
                         f"{[len(e['actions']) for e in episodes]})")
    arrays = {k: np.stack(v) for k, v in cut.items()}
    return Rollouts(env_id=env_id, frames=arrays["frames"].astype(np.uint8),
                    states=base.observe(arrays["physical_states"]),
                    physical_states=arrays["physical_states"].astype(np.float64),
                    actions=arrays["actions"].astype(np.float32), rewards=arrays["rewards"].astype(np.float64),
                    rollout_ids=first_id + np.arange(len(arrays["frames"])), seed=like.seed,
                    pixel_noise=like.pixel_noise)


def concatenate(*parts: Rollouts) -> Rollouts:
    """Rollouts of one system, length, noise seed and noise level joined, in order (e.g. random
    sequences and the agent's, :func:`episode_sequences`); their rollout ids must differ, as they
    seed each rollout's pixel noise. The result has no collection settings of its own
    (``config`` empty), so :func:`rollouts_fingerprint` hashes its frames."""
    if not parts:
        raise ValueError("concatenate needs at least one Rollouts")
    first = parts[0]
    for r in parts[1:]:
        if (r.env_id, r.length, r.seed, r.pixel_noise) != (first.env_id, first.length, first.seed, first.pixel_noise):
            raise ValueError(f"rollouts of {r.env_id} (length {r.length}, noise seed {r.seed}, noise "
                             f"{r.pixel_noise}) cannot join those of {first.env_id} (length {first.length}, "
                             f"noise seed {first.seed}, noise {first.pixel_noise})")
    ids = np.concatenate([r.rollout_ids for r in parts])
    if len(np.unique(ids)) != len(ids):
        raise ValueError("the rollouts share rollout ids (they seed the pixel noise); give the "
                         "added ones ids of their own (episode_sequences' first_id)")
    join = lambda name: np.concatenate([getattr(r, name) for r in parts])
    return Rollouts(env_id=first.env_id, frames=join("frames"), states=join("states"),
                    physical_states=join("physical_states"), actions=join("actions"),
                    rewards=join("rewards"), rollout_ids=ids, seed=first.seed, pixel_noise=first.pixel_noise)


def rollouts_fingerprint(*rollouts: Rollouts) -> str:
    """sha256 (16 hex digits) identifying rollouts: their collection settings, which rollouts of
    the collected set they are, their pixel noise and actions (and frames when they were not
    collected by ``collect_rollouts``). Checkpoints use it to refuse training on other data."""
    h = hashlib.sha256()
    for r in rollouts:
        h.update(json.dumps({"config": r.config, "seed": r.seed, "noise": r.pixel_noise,
                             "ids": np.asarray(r.rollout_ids).tolist()}, sort_keys=True,
                            default=str).encode())
        h.update(np.ascontiguousarray(r.actions).tobytes())
        if not r.config:
            h.update(np.ascontiguousarray(r.frames).tobytes())
    return h.hexdigest()[:16]


def _check_count(name, value):
    if not (isinstance(value, (int, np.integer)) and value >= 1):
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def collect_rollouts(env_id: str, n_rollouts: int, length: int, seed: int, action_repeat: int = 1,
                     pixel_noise: float = 0.01, cache: bool = True, start: str | None = None,
                     progress: bool = True, **env_kwargs) -> Rollouts:
    """Collect ``n_rollouts`` random-action rollouts of ``length`` steps (Section 5.2).

    Args:
        env_id: a registered system (``envs.SYSTEMS``: "lgp/Pendulum-v0", ...). seed: all randomness (resets, actions).
        action_repeat: each action is applied this many times and the rewards summed; the frames
            and states are recorded after each block (Section 5.7.2).
        pixel_noise: std of the Gaussian pixel noise of the observations (0.01, Section 5.2).
        cache: reuse / write the on-disk cache. start: the env's start option (default: its first).
        env_kwargs: passed to the environment (mass, invert_actions, frame_size, ...).
    """
    envs.system(env_id)                                              # a registered system, or its error
    _check_count("n_rollouts", n_rollouts)
    _check_count("length", length)
    _check_count("action_repeat", action_repeat)
    if not (np.isfinite(pixel_noise) and pixel_noise >= 0):
        raise ValueError(f"pixel_noise must be a number >= 0, got {pixel_noise!r}")
    config = dict(env_id=env_id, n_rollouts=int(n_rollouts), length=int(length), seed=int(seed),
                  action_repeat=int(action_repeat), start=start,
                  env_kwargs={k: env_kwargs[k] for k in sorted(env_kwargs)}, version=DATA_VERSION)
    key = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:20]
    path = cache_dir() / f"{env_id.split('/')[-1]}-{key}.npz"
    arrays = _read_cache(path) if cache and path.exists() else None
    if arrays is None:
        if cache:
            ensure_writable(path.parent, "the data cache", CACHE_FIX)
        arrays = _generate(env_id, n_rollouts, length, seed, action_repeat, start, progress, env_kwargs)
        if cache:
            buffer = io.BytesIO()
            np.savez_compressed(buffer, **arrays)
            atomic_write(path, buffer.getvalue())
    return Rollouts(env_id=env_id, seed=int(seed), pixel_noise=float(pixel_noise), config=config,
                    rollout_ids=np.arange(n_rollouts), **arrays)


def _read_cache(path: Path) -> dict | None:
    """The arrays of a cache file, or None (with a warning naming it) if it is damaged: the data
    are then generated again and the file replaced."""
    try:
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        warnings.warn(f"data cache {path} is damaged ({type(err).__name__}); generating it again")
        return None
    missing = {"frames", "states", "physical_states", "actions", "rewards"} - set(arrays)
    if missing:
        warnings.warn(f"data cache {path} lacks {sorted(missing)}; generating it again")
        return None
    return arrays


def _generate(env_id, n, length, seed, action_repeat, start, progress, env_kwargs) -> dict:
    env = gymnasium.make(env_id, **env_kwargs).unwrapped            # the physics, no wrappers
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    A, P = low.shape[0], env.state_size
    phys = np.empty((n, length + 2, P))                              # index 0: the state before
    actions = rng.uniform(low, high, size=(n, length + 1, A)).astype(np.float32)
    rewards = np.zeros((n, length))
    options = None if start is None else {"start": start}
    for i in tqdm(range(n), desc=f"{env_id} rollouts", disable=not progress, leave=False):
        env.reset(seed=int(rng.integers(2**31)), options=options)
        phys[i, 0] = env.state
        for t in range(length + 1):                                  # t = 0 is the warm-up step
            for _ in range(action_repeat):
                _, r, *_ = env.step(actions[i, t])
                if t > 0:
                    rewards[i, t - 1] += r
            phys[i, t + 1] = env.state
    frames = env.render_states(phys.reshape(-1, P)).reshape(n, length + 2, *([env.frame_size] * 2), 3)
    return dict(frames=frames, states=env.observe(phys[:, 1:]), physical_states=phys[:, 1:],
                actions=actions[:, 1:], rewards=rewards)
