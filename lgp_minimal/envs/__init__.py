"""The book's systems as gymnasium environments with 64 x 64 frames, and their registry.

Importing this package registers every system of :data:`SYSTEMS` with gymnasium:

- ``lgp/Pendulum-v0`` (:mod:`.pendulum`): gymnasium Pendulum-v1 (Sections 5.1, 5.2);
- ``lgp/CartPole-v0`` (:mod:`.cartpole`): gymnasium CartPole-v1 with a continuous force, walls and
  DM-Control's smooth reward (Sections 5.1, 5.2);
- ``lgp/Acrobot-v0`` (:mod:`.acrobot`): gymnasium Acrobot-v1 with a continuous torque and
  DM-Control's swing-up reward (beyond the thesis).

Each class declares its facts (ids, sizes, starts, the torch model of its physics and reward:
:class:`.frame_env.FrameEnv`); the rest of the library asks :func:`system` for them. A new system
is a subclass of ``FrameEnv`` in its own module, a renderer, and one :func:`register` call
(``docs/library.md``, "Adding a system").
"""
from __future__ import annotations

import gymnasium

from .acrobot import AcrobotEnv, acrobot_reward
from .cartpole import CartPoleEnv, cartpole_reward
from .frame_env import FrameEnv, angle_normalize
from .pendulum import PendulumEnv, pendulum_reward

SYSTEMS: dict[str, type[FrameEnv]] = {}          # env_id -> class, in the order registered

DECLARATIONS = ("env_id", "state_size", "observed_size", "latent_dim", "action_repeat", "starts",
                "task_start", "joint_autoencoder")


def register(cls: type[FrameEnv]) -> type[FrameEnv]:
    """Add a system: check its declarations, register ``cls.env_id`` with gymnasium (so that
    ``gymnasium.make(cls.env_id, **kwargs)`` makes it) and with :data:`SYSTEMS`. Registering the
    same class again, or a class of the same module and name (its cell run again), replaces it;
    another class under a registered id is refused."""
    if not (isinstance(cls, type) and issubclass(cls, FrameEnv)):
        raise TypeError(f"register needs a subclass of lgp_minimal.envs.FrameEnv, got {cls!r}")
    missing = [name for name in DECLARATIONS if not hasattr(cls, name)]
    if missing:
        raise ValueError(f"{cls.__name__} does not declare {missing}; every system sets "
                         f"{list(DECLARATIONS)} (lgp_minimal.envs.frame_env)")
    env_id = cls.env_id
    if not (isinstance(env_id, str) and env_id.startswith("lgp/") and env_id.endswith("-v0")):
        raise ValueError(f"{cls.__name__}.env_id must read 'lgp/<Name>-v0', got {env_id!r}")
    if cls.task_start not in cls.starts or not cls.starts:
        raise ValueError(f"{cls.__name__}.task_start {cls.task_start!r} must be one of its starts {cls.starts}")
    for name in ("state_size", "observed_size", "latent_dim", "action_repeat"):
        value = getattr(cls, name)
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{cls.__name__}.{name} must be a positive integer, got {value!r}")
    old = SYSTEMS.get(env_id, cls)
    if old is not cls and _name(old) != _name(cls):
        raise ValueError(f"{env_id!r} is already registered to {old.__name__}; give "
                         f"{cls.__name__} an env_id of its own")
    SYSTEMS[env_id] = cls                  # a class defined again (a notebook cell run twice) replaces itself
    if env_id in gymnasium.registry:
        gymnasium.registry[env_id].entry_point = cls
    else:
        gymnasium.register(id=env_id, entry_point=cls)
    return cls


def _name(cls) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def system(env) -> type[FrameEnv]:
    """The class of a registered system, from its id (``"lgp/Pendulum-v0"``) or an environment
    (``gymnasium.make(...)``, wrapped or not)."""
    if isinstance(env, str):
        if env not in SYSTEMS:
            raise ValueError(f"unknown env_id {env!r}; choose one of {list(SYSTEMS)} "
                             "(or register one: lgp_minimal.envs.register)")
        return SYSTEMS[env]
    return type(unwrap(env))


def unwrap(env) -> FrameEnv:
    """The book's environment inside ``env`` (gymnasium wrappers removed), or a TypeError."""
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, FrameEnv):
        raise TypeError(f"env must be one of the book's environments ({', '.join(SYSTEMS)}), "
                        f"got {type(base).__name__}")
    return base


for _cls in (PendulumEnv, CartPoleEnv, AcrobotEnv):
    register(_cls)

__all__ = ["SYSTEMS", "register", "system", "unwrap", "FrameEnv", "PendulumEnv", "CartPoleEnv",
           "AcrobotEnv", "angle_normalize", "pendulum_reward", "cartpole_reward", "acrobot_reward"]
