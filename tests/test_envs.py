"""The environments against gymnasium's own Pendulum-v1, CartPole-v1 and Acrobot-v1, their frames,
and the registry of systems."""
import os

import gymnasium
import numpy as np
import pytest
from PIL import Image

import lgp_minimal.envs  # noqa: F401  (registers the environments)
from lgp_minimal.envs import acrobot_reward, cartpole_reward, pendulum_reward

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def area_downsample(frame, size=64):
    return np.asarray(Image.fromarray(frame).resize((size, size), Image.BOX)).astype(float)


@pytest.mark.parametrize("mass, invert", [(1.0, False), (2.0, False), (0.2, False), (1.0, True)])
def test_pendulum_equals_gymnasium_step_for_step(mass, invert):
    ours = gymnasium.make("lgp/Pendulum-v0", mass=mass, invert_actions=invert)
    ref = gymnasium.make("Pendulum-v1")
    ours.reset(seed=3)
    ref.reset(seed=3)
    ref.unwrapped.m = mass
    ref.unwrapped.state = ours.unwrapped.state.copy()
    rng = np.random.default_rng(0)
    for _ in range(300):                                   # covers the +-8 velocity clip
        a = rng.uniform(-2.5, 2.5, (1,))                  # also beyond the torque limit
        o1, r1, term, trunc, _ = ours.step(a)
        o2, r2, *_ = ref.step(-a if invert else a)
        # gymnasium keeps float32 actions in float32 arithmetic; ours is float64 throughout
        np.testing.assert_allclose(ours.unwrapped.state, ref.unwrapped.state, rtol=0, atol=1e-5)
        np.testing.assert_allclose(o1, o2, atol=1e-5)
        assert abs(r1 - r2) < 1e-4 and not term and not trunc
        ref.unwrapped.state = ours.unwrapped.state.copy()  # no drift of the float32 rounding


def test_pendulum_friction_slows_the_swing():
    free = gymnasium.make("lgp/Pendulum-v0").unwrapped
    damped = gymnasium.make("lgp/Pendulum-v0", friction=0.5).unwrapped
    for env in (free, damped):
        env.reset(options={"state": [1.0, 0.0]})
        for _ in range(200):
            env.step([0.0])
    # energy above hanging at rest: rotational (I = m l^2 / 3) plus potential of the centre of mass
    energy = [env.state[1] ** 2 / 6 + 5.0 * (np.cos(env.state[0]) + 1) for env in (free, damped)]
    assert energy[1] < 0.1 * energy[0]


@pytest.mark.parametrize("masspole, invert", [(0.1, False), (0.5, False), (0.1, True)])
def test_cartpole_equals_gymnasium_inside_the_walls(masspole, invert):
    ours = gymnasium.make("lgp/CartPole-v0", masspole=masspole, invert_actions=invert)
    ref = gymnasium.make("CartPole-v1").unwrapped
    ref.masspole, ref.total_mass = masspole, masspole + ref.masscart
    ref.polemass_length = masspole * ref.length
    ours.reset(seed=5)
    ref.reset(seed=5)
    ref.state = ours.unwrapped.state.copy()
    rng = np.random.default_rng(1)
    for _ in range(150):
        f = float(rng.uniform(-10, 10))
        _, r, term, trunc, _ = ours.step(np.array([f]))
        applied = -f if invert else f
        ref.force_mag = abs(applied)                       # a discrete action with that magnitude
        ref.steps_beyond_terminated = None
        ref.step(1 if applied > 0 else 0)
        if abs(ours.unwrapped.state[0]) >= 2.2:
            break
        np.testing.assert_allclose(ours.unwrapped.state, ref.state, rtol=1e-12, atol=1e-12)
        assert not term and not trunc                     # no termination, even fallen over
        ref.state = ours.unwrapped.state.copy()


def test_cartpole_without_walls_is_cartpole_v1_everywhere():
    ours = gymnasium.make("lgp/CartPole-v0", x_limit=None).unwrapped
    ref = gymnasium.make("CartPole-v1").unwrapped
    ours.reset(options={"state": [2.1, 3.0, 0.1, 0.0]})
    ref.reset(seed=0)
    ref.state = ours.state.copy()
    for _ in range(30):
        ours.step([10.0])
        ref.steps_beyond_terminated = None
        ref.step(1)
    assert ours.state[0] > 3 and np.allclose(ours.state, ref.state, rtol=1e-12, atol=1e-12)


def test_cartpole_wall_stops_the_cart():
    env = gymnasium.make("lgp/CartPole-v0").unwrapped
    env.reset(options={"state": [2.15, 5.0, 0.0, 0.0]})
    env.step([10.0])                                       # 2.15 + 0.02 * 5 would be 2.25
    assert env.state[0] == 2.2 and env.state[1] == 0.0
    for _ in range(20):
        env.step([10.0])                                   # pushing into the wall
        assert env.state[0] <= 2.2


@pytest.mark.parametrize("start, seed", [("hanging", 3), ("uniform", 4)])
def test_acrobot_equals_gymnasium_for_its_three_torques(start, seed):
    ours = gymnasium.make("lgp/Acrobot-v0")
    ref = gymnasium.make("Acrobot-v1").unwrapped
    ours.reset(seed=seed, options={"start": start})
    ref.reset(seed=seed)
    ref.state = ours.unwrapped.state.copy()
    rng = np.random.default_rng(seed)
    for _ in range(400):                                   # reaches the velocity clips and wraps
        k = int(rng.integers(3))
        o1, r1, term, trunc, _ = ours.step(np.array([k - 1.0], np.float32))
        o2, *_ = ref.step(k)                               # Acrobot-v1's torques: -1, 0, 1
        np.testing.assert_array_equal(ours.unwrapped.state, ref.state)   # the same arithmetic
        np.testing.assert_array_equal(o1, o2)
        assert not term and not trunc and 0.0 <= r1 <= 1.0


def test_acrobot_torque_is_continuous_and_bounded():
    env = gymnasium.make("lgp/Acrobot-v0").unwrapped
    ends = []
    for u in (0.5, 2.0, 5.0):
        env.reset(options={"state": [0.1, 0.2, 0.0, 0.0]})
        env.step([u])
        ends.append(env.state.copy())
    assert not np.allclose(ends[0], ends[1])               # a torque between Acrobot-v1's
    np.testing.assert_array_equal(ends[1], ends[2])        # clipped at the bound of 2
    assert env.action_space.high[0] == 2.0


def test_acrobot_reward_is_the_tolerance_of_the_tip_distance():
    assert acrobot_reward(np.pi, 0.0) == 1.0                           # both links up: on target
    assert acrobot_reward(np.pi, 0.15) == 1.0                          # within the radius 0.2
    np.testing.assert_allclose(acrobot_reward(0.0, 0.0), 0.1 ** ((3.8 / 2) ** 2))     # hanging, d = 4
    np.testing.assert_allclose(acrobot_reward(np.pi, np.pi), 0.1 ** ((1.8 / 2) ** 2))  # folded, d = 2
    np.testing.assert_allclose(acrobot_reward(np.pi / 2, 0.0), 0.1 ** (((8 ** 0.5 - 0.2) / 2) ** 2))
    env = gymnasium.make("lgp/Acrobot-v0").unwrapped
    env.reset(options={"state": [2.5, 0.3, 1.0, -1.0]})
    _, r, *_ = env.step([1.0])
    assert r == pytest.approx(acrobot_reward(2.5, 0.3))                # the state before the step
    angles = env.goal_angle(np.array([[np.pi, 0, 0, 0], [np.pi, np.pi / 2, 0, 0], [0, 0, 0, 0]]))
    np.testing.assert_allclose(np.abs(angles), [0, 90, 180])


def test_acrobot_frames_match_gymnasium_drawing():
    ours = gymnasium.make("lgp/Acrobot-v0").unwrapped
    ref = gymnasium.make("Acrobot-v1", render_mode="rgb_array").unwrapped
    ref.reset(seed=0)
    for th1, th2 in [(0.0, 0.0), (0.3, 0.5), (2.0, -1.0), (np.pi, 0.1), (-1.2, 2.5)]:
        ref.state = np.array([th1, th2, 0.0, 0.0])
        reference = area_downsample(ref.render())
        mine = ours.render_states(np.array([[th1, th2, 0.0, 0.0]]))[0].astype(float)
        assert np.abs(reference - mine).mean() < 1.0
        assert (np.abs(reference - mine) > 64).mean() < 0.01


def test_registry_declares_every_system_and_refuses_clashes():
    envs = lgp_minimal.envs
    assert list(envs.SYSTEMS)[:3] == ["lgp/Pendulum-v0", "lgp/CartPole-v0", "lgp/Acrobot-v0"]
    for env_id, cls in envs.SYSTEMS.items():
        env = gymnasium.make(env_id)
        assert envs.system(env) is cls and envs.system(env_id) is cls
        obs, _ = env.reset(seed=0)
        assert obs.shape == (cls.observed_size,) and env.unwrapped.state.shape == (cls.state_size,)
        np.testing.assert_allclose(cls.observe(cls.unobserve(obs)), obs, atol=1e-6)
        assert cls.task_start in cls.starts
    with pytest.raises(ValueError, match="unknown env_id 'lgp/Nothing-v0'.*Acrobot"):
        envs.system("lgp/Nothing-v0")
    with pytest.raises(ValueError, match="already registered"):
        envs.register(type("Clash", (envs.AcrobotEnv,), {}))          # inherits Acrobot's env_id
    with pytest.raises(ValueError, match="env_id must read"):
        envs.register(type("Bad", (envs.AcrobotEnv,), {"env_id": "Acrobot2"}))
    with pytest.raises(TypeError, match="subclass"):
        envs.register(dict)


def test_rewards_equal_their_formulas():
    th, thd, u = np.array([0.0, np.pi, 7.0]), np.array([0.0, 8.0, -3.0]), np.array([0.0, 2.0, -1.0])
    np.testing.assert_allclose(pendulum_reward(th, thd, u),
                               -(np.array([0, np.pi, 7 - 2 * np.pi]) ** 2 + 0.1 * thd**2 + 0.001 * u**2))
    assert pendulum_reward(np.pi, 8.0, 2.0) == pytest.approx(-16.2736, abs=1e-3)   # the worst step
    # DM-Control: every factor is 1 upright, centred, at rest and without control
    assert cartpole_reward(0.0, 0.0, 0.0, 0.0) == 1.0
    assert cartpole_reward(0.0, np.pi, 0.0, 0.0) == 0.0
    np.testing.assert_allclose(cartpole_reward(2.0, 0.0, 0.0, 0.0), (1 + 0.1) / 2)  # value 0.1 at the margin
    np.testing.assert_allclose(cartpole_reward(0.0, 0.0, 5.0, 0.0), (1 + 0.1) / 2)
    np.testing.assert_allclose(cartpole_reward(0.0, 0.0, 0.0, 1.0), 0.8)
    np.testing.assert_allclose(cartpole_reward(0.0, 0.0, 0.0, 0.5), (4 + 0.75) / 5)
    np.testing.assert_allclose(cartpole_reward(0.0, np.pi / 2, 0.0, 0.0), 0.5)
    env = gymnasium.make("lgp/CartPole-v0").unwrapped
    env.reset(options={"state": [0.3, 0.1, 0.2, -0.4]})
    _, r, *_ = env.step([4.0])
    assert r == pytest.approx(cartpole_reward(0.3, 0.2, -0.4, 0.4))              # state before the step


def test_pendulum_frames_match_gymnasium_drawing_without_arrow():
    ours = gymnasium.make("lgp/Pendulum-v0", render_mode="rgb_array").unwrapped
    ref = gymnasium.make("Pendulum-v1", render_mode="rgb_array").unwrapped
    ref.reset(seed=0)
    for th in np.linspace(0, 2 * np.pi, 9):
        ref.state, ref.last_u = np.array([th, 0.0]), None          # None: gymnasium skips the arrow
        reference = area_downsample(ref.render())
        mine = ours.render_states(np.array([[th, 0.0]]))[0].astype(float)
        assert np.abs(reference - mine).mean() < 1.0               # out of 255
        assert (np.abs(reference - mine) > 64).mean() < 0.005      # a few edge pixels at most


def test_cartpole_frames_match_gymnasium_drawing():
    ours = gymnasium.make("lgp/CartPole-v0", render_mode="rgb_array", pole_width=0.08).unwrapped
    ref = gymnasium.make("CartPole-v1", render_mode="rgb_array").unwrapped
    ref.reset(seed=0)
    for x, th in [(0.0, 0.0), (1.0, 0.5), (-1.5, -1.0), (0.5, 1.3)]:
        ref.state = np.array([x, 0.0, th, 0.0])
        canvas = np.full((600, 600, 3), 255, np.uint8)             # our square canvas: gymnasium's
        canvas[:400] = ref.render()                                # 600x400 plus 200 rows below
        reference = area_downsample(canvas)
        mine = ours.render_states(np.array([[x, 0.0, th, 0.0]]))[0].astype(float)
        assert np.abs(reference - mine).mean() < 1.5
        assert (np.abs(reference - mine) > 64).mean() < 0.005


def test_frames_do_not_depend_on_the_last_action_and_have_the_right_shape():
    for env_id, n in (("lgp/Pendulum-v0", 2), ("lgp/CartPole-v0", 4), ("lgp/Acrobot-v0", 4)):
        frames = []
        for a in (-1.0, 1.0):
            env = gymnasium.make(env_id, render_mode="rgb_array")
            env.reset(seed=0)
            state = env.unwrapped.state.copy()
            env.step([a])
            env.unwrapped.state = state
            frames.append(env.render())
        assert frames[0].shape == (64, 64, 3) and frames[0].dtype == np.uint8
        assert np.array_equal(frames[0], frames[1])
    big = gymnasium.make("lgp/Pendulum-v0", render_mode="rgb_array", frame_size=96)
    big.reset(seed=0)
    assert big.render().shape == (96, 96, 3)


def test_wider_pole_is_visible():
    env = gymnasium.make("lgp/CartPole-v0").unwrapped
    frame = env.render_states(np.array([[0.0, 0.0, 0.0, 0.0]]))[0].astype(int)
    pole_pixels = (np.abs(frame - [202, 152, 101]).sum(-1) < 60).sum()
    assert pole_pixels >= 20


def test_starts_and_observations():
    p = gymnasium.make("lgp/Pendulum-v0")
    obs, _ = p.reset(seed=1, options={"start": "hanging"})
    assert abs(p.unwrapped.state[0] - np.pi) <= 0.05 and abs(obs[2]) <= 0.05
    np.testing.assert_allclose(obs[:2], [np.cos(p.unwrapped.state[0]), np.sin(p.unwrapped.state[0])], atol=1e-6)
    thetas = [p.reset(seed=s)[0] for s in range(200)]
    assert max(abs(o[2]) for o in thetas) > 6                  # uniform over [-8, 8]
    c = gymnasium.make("lgp/CartPole-v0")
    obs, _ = c.reset(seed=2)
    assert obs.shape == (5,) and np.all(np.abs(c.unwrapped.state) <= 0.05)
    c.reset(seed=2, options={"start": "hanging"})
    assert abs(c.unwrapped.state[2] - np.pi) <= 0.05
    assert c.action_space.shape == (1,) and c.action_space.high[0] == 10


@pytest.mark.parametrize("make, match", [
    (lambda: gymnasium.make("lgp/Pendulum-v0").unwrapped.step([float("nan")]), "finite"),
    (lambda: gymnasium.make("lgp/Pendulum-v0", mass=0.0), "mass must be a positive"),
    (lambda: gymnasium.make("lgp/Pendulum-v0", friction=-1.0), "friction"),
    (lambda: lgp_minimal.envs.CartPoleEnv(render_mode="human"), "render_mode"),
    (lambda: gymnasium.make("lgp/CartPole-v0").reset(options={"start": "sideways"}), "unknown start"),
    (lambda: gymnasium.make("lgp/CartPole-v0").reset(options={"state": [0, 0]}), "4 finite numbers"),
    (lambda: gymnasium.make("lgp/CartPole-v0").unwrapped.step([1.0, 2.0]), "single number"),
    (lambda: gymnasium.make("lgp/Acrobot-v0", mass_2=-1.0), "mass_2 must be a positive"),
    (lambda: gymnasium.make("lgp/Acrobot-v0").reset(options={"state": [0, 0, 0]}), "4 finite numbers"),
])
def test_bad_arguments(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_cell_run_twice_replaces_its_system_and_the_library_follows_the_registry():
    import torch

    from lgp_minimal.data import collect_rollouts
    from lgp_minimal.recipes import book_recipes, joint_spec
    from lgp_minimal.budget import get_budget
    from lgp_minimal.true_dynamics import TrueDynamics
    envs = lgp_minimal.envs

    def define():
        class LightAcrobot(envs.AcrobotEnv):
            env_id, link_mass_2 = "lgp/TestLightAcrobot-v0", 0.5
            action_repeat = 2
        return envs.register(LightAcrobot)

    first, second = define(), define()                           # the same cell, run twice
    try:
        assert envs.SYSTEMS["lgp/TestLightAcrobot-v0"] is second is not first
        assert type(gymnasium.make("lgp/TestLightAcrobot-v0").unwrapped) is second
        # what the library asks of it comes from its class: data, recipes, the simulator model
        assert joint_spec("lgp/TestLightAcrobot-v0", get_budget("ci"))["action_repeat"] == 2
        names = [r.name for r in book_recipes(get_budget("ci")) if "TestLightAcrobot" in r.name]
        assert len(names) == 4 and any("joint model" in n for n in names)
        r = collect_rollouts("lgp/TestLightAcrobot-v0", 2, 5, seed=0, cache=False, progress=False)
        assert r.frames.shape == (2, 7, 64, 64, 3) and r.states.shape == (2, 6, 6)
        model = TrueDynamics(gymnasium.make("lgp/TestLightAcrobot-v0"))
        assert model.predict_mean(torch.as_tensor(r.states[:, 0], dtype=torch.float64),
                                  torch.zeros(2, 1, dtype=torch.float64)).shape == (2, 6)
    finally:
        envs.SYSTEMS.pop("lgp/TestLightAcrobot-v0")


def test_every_system_declares_its_goal_and_rest_postures():
    for env_id, cls in lgp_minimal.envs.SYSTEMS.items():
        env = gymnasium.make(env_id).unwrapped
        rest = env.rest_states(np.array([0.0, 30.0, -90.0]))
        assert rest.shape == (3, cls.state_size)
        np.testing.assert_allclose(env.goal_angle(rest), [0.0, 30.0, -90.0], atol=1e-9)
        env.reset(seed=0, options={"start": cls.task_start})
        assert abs(float(env.goal_angle(env.state))) > 170          # every task starts hanging


def test_no_library_module_outside_the_environments_branches_on_a_system():
    import pathlib
    import re

    root = pathlib.Path(lgp_minimal.envs.__file__).parents[1]
    classes = "|".join(cls.__name__ for cls in lgp_minimal.envs.SYSTEMS.values())
    branch = re.compile(rf"isinstance\([^)]*\b({classes})\b|[=!]=\s*(PENDULUM|CARTPOLE|\"lgp/)|"
                        rf"(PENDULUM|CARTPOLE|\"lgp/[A-Za-z]+-v0\")\s*[=!]=|\{{\s*\"lgp/[A-Za-z]+-v0\"\s*:")
    found = []
    for path in root.rglob("*.py"):
        if "envs" in path.relative_to(root).parts:
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if branch.search(line) and "THESIS_TABLES" not in line:
                found.append(f"{path.relative_to(root)}:{number}: {line.strip()}")
    assert not found, "\n".join(found)
