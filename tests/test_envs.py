"""The Gymnasium environments: the checker on every env and action level, seeds, ends, the
observation against MuJoCo's own numbers, and the vector env against the single one."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from quadsim.envs import ACTION_LEVELS, ENV_IDS  # importing registers the environments
from quadsim.world import world_from_dict

pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")

WALL = world_from_dict({"bounds": {"extents": [0, 3, 0, 2, 0, 2]}, "blocks": [{"extents": [1.0, 1.2, 0, 2, 0, 2]}],
                        "start": [0.5, 1, 1], "goal": [2.5, 1, 1], "margin": 0.1, "resolution": 0.1})


@pytest.mark.parametrize("level", ACTION_LEVELS)
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env_passes_for_every_env_and_action_level(env_id, level):
    env = gym.make(env_id, action_level=level)
    check_env(env.unwrapped, skip_render_check=True)


def test_check_env_passes_with_quaternion_attitude():
    check_env(gym.make("quadsim/Hover-v0", attitude="quaternion").unwrapped, skip_render_check=True)


def _rollout(env, seed, steps=60):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(steps):
        obs, r, te, tr, info = env.step(rng.uniform(-0.2, 0.2, 4).astype(np.float32))
        out.append(np.append(obs, r))
        if te or tr:
            break
    return out


def test_episodes_are_reproducible_from_their_seed():
    a = _rollout(gym.make("quadsim/Waypoints-v0"), 3)
    b = _rollout(gym.make("quadsim/Waypoints-v0"), 3)
    c = _rollout(gym.make("quadsim/Waypoints-v0"), 4)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_a_collision_terminates_with_the_block_named():
    env = gym.make("quadsim/Maze-v0", map=WALL, action_level="thrust_attitude")
    env.reset(seed=0)
    tilt_forward = np.array([env.unwrapped.copies.actions.hover[0] + 0.02, 0.0, 0.3, 0.0], np.float32)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(tilt_forward)
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["status"] == "collision" and info["collided_with"] == "block_0"
    assert 0.9 < obs[0] + 2.5 < 1.0  # the vehicle's x (obs: position - goal) at the wall's face, less its arms
    assert reward < -5  # the crash penalty


def test_leaving_the_bounds_terminates_and_the_time_limit_truncates():
    env = gym.make("quadsim/Hover-v0", action_level="rotor_thrusts")
    env.reset(seed=0)
    for _ in range(200):
        *_, terminated, truncated, info = env.step(np.ones(4, np.float32))  # full thrust: up and out
        if terminated:
            break
    assert terminated and info["status"] == "out_of_bounds"
    env = gym.make("quadsim/Hover-v0", time_limit=0.05)
    env.reset(seed=0)
    ends = [env.step(env.unwrapped.copies.actions.hover)[2:4] for _ in range(5)]
    assert ends == [(False, False)] * 4 + [(False, True)]


def test_observation_is_the_state_relative_to_the_goal():
    env = gym.make("quadsim/Hover-v0")
    env.reset(seed=5)
    obs, _, _, _, info = env.step(np.array([0.1, 0.2, -0.1, 0.3], np.float32))
    copies = env.unwrapped.copies
    state = copies.state[0]
    d = mujoco.MjData(copies.model)
    mujoco.mj_setState(copies.model, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
    mujoco.mj_forward(copies.model, d)
    body = copies.vehicle.body_id
    np.testing.assert_allclose(obs[0:3], d.xpos[body] - np.array([0.0, 0.0, 1.5]), atol=1e-6)
    np.testing.assert_allclose(obs[3:12], d.xmat[body], atol=1e-6)
    np.testing.assert_allclose(obs[15:18], d.qvel[3:6], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(obs[18:22], [0.1, 0.2, -0.1, 0.3], atol=1e-7)
    assert info["time"] == pytest.approx(0.01)


def test_maze_readout_is_the_occupancy_around_the_vehicle():
    env = gym.make("quadsim/Maze-v0", map=WALL)
    obs, _ = env.reset(seed=0)
    cells = obs[-125:].reshape(5, 5, 5)  # z, y, x; the vehicle's voxel at the centre, x of 0.5 m
    assert cells[2, 2, 2] == 0
    # the wall starts at x = 1.0 m, five voxels of 0.1 m ahead: out of reach at radius 2
    assert not cells.any()
    env.unwrapped.copies.state[0, 1] = 0.85  # move the vehicle 0.15 m from the wall
    env.unwrapped.copies.observe_rows([0])
    cells = env.unwrapped.copies.observe()[0, -125:].reshape(5, 5, 5)
    assert cells[:, :, 4].all() and not cells[:, :, :3].any()


@pytest.mark.parametrize("env_id", ["quadsim/Hover-v0", "quadsim/Maze-v0"])
def test_vector_env_transitions_equal_the_single_envs(env_id):
    n, seed, steps = 4, 11, 250
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make(env_id) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    single_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(1)
    ended, episodes = [False] * n, 0
    for _ in range(steps):
        actions = rng.uniform(-0.3, 0.3, (n, 4)).astype(np.float32)
        actions[:, 0] += singles[0].unwrapped.copies.actions.hover[0]
        obs, reward, terminated, truncated, infos = vec.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:  # NEXT_STEP auto-reset: this step resets copy i
                o, r, te, tr = env.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, info = env.step(actions[i])
                assert infos["status"][i] == info["status"]
            np.testing.assert_array_equal(obs[i], o)
            assert (reward[i], terminated[i], truncated[i]) == (r, te, tr)
            ended[i] = te or tr
            episodes += te or tr
    assert episodes >= n  # the auto-reset was exercised


def test_bad_arguments_are_one_clear_error():
    from quadsim.errors import QuadsimError

    with pytest.raises(QuadsimError, match="action level 'wrench': pass one of ctbr"):
        gym.make("quadsim/Hover-v0", action_level="wrench")
    with pytest.raises(QuadsimError, match="attitude 'euler'"):
        gym.make("quadsim/Hover-v0", attitude="euler")


def test_the_reference_environment_example_runs():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "gym.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    scope = {}
    exec(compile(code, "docs/gym.md", "exec"), scope)
    assert scope["obs"].shape == scope["env"].observation_space.shape and scope["vec"].num_envs == 64


@pytest.mark.parametrize("level", ACTION_LEVELS)
def test_compiled_step_equals_the_python_one(level):
    pytest.importorskip("numba")
    from quadsim.sim import SimConfig

    runs = []
    for engine in ("python", "numba"):
        vec = gym.make_vec("quadsim/Hover-v0", num_envs=3, vectorization_mode="vector_entry_point",
                           action_level=level, config=SimConfig(engine=engine))
        assert vec.copies.native == (engine == "numba")
        obs, _ = vec.reset(seed=2)
        rng, out = np.random.default_rng(3), [obs]
        for _ in range(150):
            obs, reward, terminated, truncated, infos = vec.step(rng.uniform(-0.4, 0.4, (3, 4)).astype(np.float32)
                                                                 + vec.copies.actions.hover)
            out += [obs, reward, terminated, infos["status"]]
        runs.append(out)
    # thrust + attitude: control.inner normalises the quaternion with ** 0.5, whose last bit
    # differs between CPython's pow and numba's
    tol = 1e-9 if level == "thrust_attitude" else 0.0
    for a, b in zip(*runs):
        if a.dtype == object:
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(a, b, rtol=tol, atol=tol)


@pytest.mark.parametrize("level", ["ctbr", "thrust_attitude"])
def test_the_kernels_inner_loops_are_the_loops(level):
    from quadsim.control.actuation import Actuation
    from quadsim.control.protocol import CTBR, ThrustAttitude
    from quadsim.control.se3 import Gains
    from quadsim.control.rotation import quaternion_from_euler
    from quadsim.envs.kernel import LEVEL_CODES, kernel_constants, rotor_thrusts

    vehicle = gym.make("quadsim/Hover-v0").unwrapped.copies.vehicle
    actuation, rng = Actuation(vehicle, Gains()), np.random.default_rng(0)
    consts = kernel_constants(vehicle, Gains())
    for _ in range(50):
        state = np.zeros(18)
        q = rng.normal(size=4)
        state[4:8], state[11:14] = q / np.linalg.norm(q), rng.uniform(-5, 5, 3)
        cmd = np.array([rng.uniform(0, 0.6), *rng.uniform(-1, 1, 3)])
        view = type("S", (), {"angular_velocity": state[11:14], "quaternion": state[4:8]})
        command = CTBR(cmd[0], tuple(cmd[1:])) if level == "ctbr" else \
            ThrustAttitude(cmd[0], quaternion_from_euler(*cmd[1:]))
        expected = actuation(command, view)[4:8]
        np.testing.assert_allclose(rotor_thrusts(LEVEL_CODES[level], consts, cmd, state), expected,
                                   rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("level", ["ctbr", "thrust_attitude"])
def test_at_100_hz_physics_the_inner_loops_are_stable_and_track(level):
    """One physics step an agent step, as RotorPy's environment: the report's gains would ring
    up (quadsim.envs.core.LOW_RATE_GAINS); these settle a 1 rad/s start and track a step."""
    from quadsim.envs.actions import MAX_BODY_RATE, MAX_TILT

    env = gym.make("quadsim/Hover-v0", physics_rate=100, action_level=level, start_radius=0.0, max_speed=0.0,
                   max_tilt=0.0, max_body_rate=1.0)
    copies = env.unwrapped.copies
    assert (copies.repeat, copies.substeps, copies.model.opt.timestep) == (1, 1, 0.01)
    env.reset(seed=1)
    action, rolls, rates = copies.actions.hover.copy(), [], []
    for k in range(70):
        command = 1.0 if level == "ctbr" else 0.2  # rad/s or rad, from 0.3 s on
        action[1] = command / (MAX_BODY_RATE if level == "ctbr" else MAX_TILT) if k >= 30 else 0.0
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated
        rates.append(copies.state[0, 11])
        rolls.append(np.arctan2(obs[10], obs[11]))  # R[2, 1], R[2, 2]
    assert np.abs(copies.state[0, 11:14]).max() < 5.0
    settled = np.array(rates if level == "ctbr" else rolls)[50:70]  # 0.2-0.4 s after the step
    assert abs(settled.mean() - command) < 0.03 * command and settled.std() < 0.05 * command
    before = np.array(rates if level == "ctbr" else rolls)[20:30]  # the start's 1 rad/s damped out
    assert np.abs(before).max() < 0.05


def test_physics_rate_is_checked():
    from quadsim.errors import QuadsimError

    with pytest.raises(QuadsimError, match="physics_rate -5: pass a rate in Hz > 0"):
        gym.make("quadsim/Hover-v0", physics_rate=-5)
    with pytest.raises(QuadsimError, match="agent_rate 100 Hz must divide the control rate 250 Hz"):
        gym.make("quadsim/Hover-v0", physics_rate=250)
