"""Profiles and per-episode randomisation in the Gymnasium environments: episodes reproduce
from their seed, a payload sinks a hovering vehicle by what Newton says, a steady wind drifts
it downwind, and what the environments do not model is one clear error."""

import gymnasium as gym
import numpy as np
import pytest

import quadsim.envs  # noqa: F401  (registers the environments)
from quadsim.errors import ProfileError

pytest.importorskip("numba")
pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
STILL = dict(start_radius=0.0, max_speed=0.0, max_tilt=0.0, max_body_rate=0.0)  # level, at rest, at the goal
RANDOM = {"payload.mass": (0.0, 0.005), "wind.steady.0": (-2.0, 2.0), "motors.thrust_scale.1": (0.9, 1.0),
          "motors.time_constant": (0.01, 0.02)}


def _episode(env, seed, steps=40):
    obs, info = env.reset(seed=seed)
    out, drawn = [obs], info["randomized"]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.copies.actions.hover)
        out.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return out, drawn


def test_check_env_passes_with_a_profile_and_randomisation():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make("quadsim/Waypoints-v0", profile="windy", randomize=RANDOM).unwrapped, skip_render_check=True)


def test_a_randomised_episode_reproduces_from_its_seed():
    env = gym.make("quadsim/Hover-v0", profile="windy", randomize=RANDOM)
    a, drawn_a = _episode(env, 7)
    b, drawn_b = _episode(env, 7)
    c, drawn_c = _episode(env, 8)
    assert drawn_a == drawn_b and set(drawn_a) == set(RANDOM) and drawn_a != drawn_c
    assert 0.0 <= drawn_a["payload.mass"] <= 0.005 and -2.0 <= drawn_a["wind.steady.0"] <= 2.0
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[-1], c[-1])
    # the vector env's copy i is the single env reset with seed + i, disturbances included
    vec = gym.make_vec("quadsim/Hover-v0", num_envs=2, vectorization_mode="vector_entry_point", profile="windy",
                       randomize=RANDOM)
    obs, _ = vec.reset(seed=6)
    for _ in range(40):
        obs, *_ = vec.step(np.tile(vec.copies.actions.hover, (2, 1)))
    np.testing.assert_array_equal(obs[1], a[-1][:-1])
    assert vec.copies.drawn[1] == drawn_a


def _height_change(randomize, steps, profile=None):
    env = gym.make("quadsim/Hover-v0", action_level="rotor_thrusts", profile=profile, randomize=randomize, **STILL)
    obs, info = env.reset(seed=3)
    z0 = obs[2]
    for _ in range(steps):
        obs, *_ = env.step(env.unwrapped.copies.actions.hover)  # each rotor a quarter of the vehicle's weight
    return obs[2] - z0, info["randomized"], env.unwrapped.copies


def test_a_heavier_payload_sinks_a_hover_thrust_episode_by_newtons_amount():
    steps, t = 30, 0.3
    dz, drawn, copies = _height_change({"payload.mass": (0.003, 0.006)}, steps)
    dz_without, _, _ = _height_change(None, steps)
    dm, m, g = drawn["payload.mass"], copies.vehicle.mass, -copies.model.opt.gravity[2]
    expected = -0.5 * dm * g / (m + dm) * t**2  # thrust m g holds m; m + dm falls at dm g / (m + dm)
    assert abs(dz_without) < 1e-4
    assert dz - dz_without == pytest.approx(expected, rel=0.02)


def test_weak_motors_sink_a_hover_thrust_episode():
    steps, t = 30, 0.3
    dz, _, copies = _height_change(None, steps, profile={"motors": {"thrust_scale": [0.95] * 4}})
    g, tau = -copies.model.opt.gravity[2], copies.model.actuator_dynprm[0, 0]
    # the thrust lags from the weight to 0.95 of it: a(t) = -0.05 g (1 - e^(-t / tau)), integrated twice
    expected = -0.05 * g * (t**2 / 2 - tau * t + tau**2 * (1 - np.exp(-t / tau)))
    assert dz == pytest.approx(expected, rel=0.02)


def test_a_steady_wind_drifts_a_hovering_vehicle_downwind():
    t, steps = 0.5, 50
    env = gym.make("quadsim/Hover-v0", profile={"aero": {"rotor_drag": True}}, **STILL,
                   randomize={"wind.steady.0": (1.0, 3.0), "wind.steady.1": (-3.0, -1.0)})
    obs, info = env.reset(seed=4)
    p0 = obs[0:3].copy()
    for _ in range(steps):
        obs, *_ = env.step(env.unwrapped.copies.actions.hover)  # hover thrust, zero body rates
    wind = np.array([info["randomized"]["wind.steady.0"], info["randomized"]["wind.steady.1"], 0.0])
    drift = obs[0:3] - p0
    horizontal = drift[:2] / np.linalg.norm(drift[:2])
    assert horizontal @ (wind[:2] / np.linalg.norm(wind[:2])) > 0.99
    # rotor drag at rest in the wind: 4 rotors of speed sqrt(T / k_f), each k_d omega |w| (physics.aero)
    v = env.unwrapped.copies.vehicle
    omega = np.sqrt(v.hover_thrust / v.k_thrust)
    a = 4 * 1.0251e-6 * omega * np.linalg.norm(wind) / v.mass
    assert np.linalg.norm(drift[:2]) == pytest.approx(0.5 * a * t**2, rel=0.15)


def test_mocap_noise_is_observation_noise():
    env = gym.make("quadsim/Hover-v0", profile={"mocap": {"position_noise": 0.01}}, **STILL)
    errors = []
    env.reset(seed=0)
    copies = env.unwrapped.copies
    for _ in range(200):
        obs, *_ = env.step(copies.actions.hover)
        errors.append(obs[0:3] - (copies.state[0, 1:4] - copies.goal[0]))
    assert np.std(errors) == pytest.approx(0.01, rel=0.15)


def test_what_the_environments_do_not_model_is_one_clear_error():
    with pytest.raises(ProfileError, match="do not model .*mocap.latency.*estimator.type"):
        gym.make("quadsim/Hover-v0", profile="lab")
    with pytest.raises(ProfileError, match=r"randomize\['battery.sag_rate'\]: the environments randomise only"):
        gym.make("quadsim/Hover-v0", randomize={"battery.sag_rate": (0.0, 0.1)})
    with pytest.raises(ProfileError, match=r"randomize\['payload.mass'\]: .*>= 0"):
        gym.make("quadsim/Hover-v0", randomize={"payload.mass": (-1.0, 0.1)})
    with pytest.raises(ProfileError, match="low <= high"):
        gym.make("quadsim/Hover-v0", randomize={"payload.mass": (0.1, 0.0)})


@pytest.mark.parametrize("without", ["engine python", "no compiled step here"])
def test_without_the_compiled_step_a_profile_and_randomisation_step_the_same(without, monkeypatch):
    """engine="python", or a machine where quadsim.sim.native.available() is False (no numba,
    another MuJoCo layout): the CPython step flies the profile's drag and gusts and each copy's
    drawn payload, lag and rotor scale as the compiled step does."""
    from quadsim.sim import SimConfig, native

    def run(config):
        vec = gym.make_vec("quadsim/Hover-v0", num_envs=3, vectorization_mode="vector_entry_point", profile="windy",
                           randomize=RANDOM, config=config)
        obs, _ = vec.reset(seed=5)
        rng, out = np.random.default_rng(1), [obs]
        for _ in range(80):
            action = rng.uniform(-0.5, 0.5, (3, 4)) + vec.copies.actions.hover
            obs, reward, terminated, truncated, infos = vec.step(action)
            out += [obs, reward, terminated, infos["status"]]
        return vec.copies.native, out, vec.copies.drawn

    compiled, expected, drawn = run(SimConfig())
    if without == "engine python":
        fallback, got, drawn_again = run(SimConfig(engine="python"))
    else:
        monkeypatch.setattr(native, "available", lambda: False)
        fallback, got, drawn_again = run(SimConfig())
    assert compiled and not fallback and drawn_again == drawn
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)
