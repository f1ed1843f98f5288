"""Scene compiler and vehicle physics against MuJoCo: the model does what its comments claim."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from quadsim.sim import open_world
from quadsim.world import World, load_world, shipped_maps
from quadsim.world.scene import block_name, compile_scene
from quadsim.world.vehicle import vehicle_from_model


@pytest.mark.parametrize("path", shipped_maps(), ids=lambda p: p.stem)
def test_shipped_map_compiles_to_valid_scene(path, tmp_path, run_cli):
    world = load_world(path)
    out = tmp_path / "scene.xml"
    code, _, err = run_cli("compile", path, "-o", out)
    assert code == 0, err
    model = mujoco.MjModel.from_xml_path(str(out))  # self-contained: loads from the file alone
    boxes = [i for i in range(model.ngeom)
             if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX and model.geom_bodyid[i] == 0]
    assert len(boxes) == len(world.blocks)
    for i, block in enumerate(world.blocks):
        g = model.geom(block_name(i))
        assert np.allclose(g.pos, (block[0::2] + block[1::2]) / 2)
        assert np.allclose(g.size, (block[1::2] - block[0::2]) / 2)
    assert model.nu == 4 and model.nnumeric >= 4
    assert model.camera("overview") is not None and model.camera("chase") is not None
    assert np.allclose(model.body("quad").pos, world.start)


def test_contact_bits_make_every_vehicle_contact_a_crash():
    model = compile_scene(load_world("map1"))
    quad = model.body("quad").id
    for i in range(model.ngeom):
        for j in range(i + 1, model.ngeom):
            collide = bool(model.geom_contype[i] & model.geom_conaffinity[j]) or \
                bool(model.geom_contype[j] & model.geom_conaffinity[i])
            one_is_quad = (model.geom_bodyid[i] == quad) != (model.geom_bodyid[j] == quad)
            markers = {"start_marker", "goal_marker", "quad_nose"}
            if model.geom(i).name in markers or model.geom(j).name in markers:
                assert not collide
            else:
                assert collide == one_is_quad, (model.geom(i).name, model.geom(j).name)


@pytest.fixture(scope="module")
def hover_model():
    return compile_scene(open_world())


def _fly_open_loop(model, thrusts, seconds):
    vehicle = vehicle_from_model(model)
    data = mujoco.MjData(model)
    data.qpos[0:3] = [0, 0, 1.5]
    data.act[:] = vehicle.hover_thrust
    data.ctrl[:] = thrusts
    mujoco.mj_forward(model, data)
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)
    return data, vehicle


def test_vehicle_parameters_come_from_the_model(hover_model):
    v = vehicle_from_model(hover_model)
    assert math.isclose(v.mass, 0.030)
    assert np.allclose(v.inertia, [1.43e-5, 1.43e-5, 2.86e-5])
    assert np.allclose(np.linalg.norm(v.rotor_positions[:, :2], axis=1), 0.046, atol=1e-4)
    assert np.allclose(v.thrust_max, 2.3e-8 * 2500**2)
    assert np.allclose(np.abs(v.yaw_torque_per_newton), 7.8e-11 / 2.3e-8, rtol=1e-3)
    # Same-spin rotors sit on a diagonal.
    signs = np.sign(v.yaw_torque_per_newton)
    assert signs[0] == signs[2] and signs[1] == signs[3] and signs[0] != signs[1]
    assert 1.9 < v.thrust_max.sum() / v.weight < 2.0  # thrust-to-weight ~1.95


def test_hover_at_weight_over_four_drifts_under_1mm(hover_model):
    v = vehicle_from_model(hover_model)
    data, _ = _fly_open_loop(hover_model, [v.hover_thrust] * 4, 5.0)
    assert np.linalg.norm(data.qpos[0:3] - [0, 0, 1.5]) < 1e-3


def test_diagonal_pair_yaws_as_its_signs_predict(hover_model):
    v = vehicle_from_model(hover_model)
    for pair in ((0, 2), (1, 3)):
        f = np.full(4, v.hover_thrust)
        f[list(pair)] *= 1.05
        data, _ = _fly_open_loop(hover_model, f, 0.3)
        predicted = np.sign(v.yaw_torque_per_newton[pair[0]])
        assert np.sign(data.qvel[5]) == predicted and abs(data.qvel[5]) > 0.1
        assert abs(data.qvel[3]) < 1e-6 and abs(data.qvel[4]) < 1e-6  # no roll or pitch


def test_left_rotors_roll_right_side_down_front_rotors_pitch_nose_up(hover_model):
    v = vehicle_from_model(hover_model)
    left = v.rotor_positions[:, 1] > 0
    front = v.rotor_positions[:, 0] > 0
    f = np.full(4, v.hover_thrust)
    f[left] *= 1.02
    data, _ = _fly_open_loop(hover_model, f, 0.1)
    assert data.qvel[3] > 0.1  # positive roll about body x: left side up
    f = np.full(4, v.hover_thrust)
    f[front] *= 1.02
    data, _ = _fly_open_loop(hover_model, f, 0.1)
    assert data.qvel[4] < -0.1  # negative pitch about body y: nose up


def test_command_beyond_rotor_limit_is_clipped(hover_model):
    v = vehicle_from_model(hover_model)
    data, _ = _fly_open_loop(hover_model, [1.0] * 4, 0.5)
    assert np.all(data.actuator_force <= v.thrust_max + 1e-12)
    assert np.allclose(data.act, v.thrust_max, rtol=1e-3)  # after 0.5 s = 33 time constants
    assert np.all(np.isfinite(data.qpos))


def test_motor_lag_is_first_order(hover_model):
    v = vehicle_from_model(hover_model)
    target = v.thrust_max[0]
    tau = v.motor_time_constant[0]
    seconds = 10 * hover_model.opt.timestep
    data, _ = _fly_open_loop(hover_model, [target] * 4, seconds)
    expected = target + (v.hover_thrust - target) * math.exp(-seconds / tau)
    assert np.allclose(data.act, expected, rtol=1e-3)


def test_a_maps_obstacles_are_static_world_geoms_that_the_step_skips_and_the_vehicle_never_sleeps():
    """The scene's blocks and shapes are built in a body the compiler fuses into the world (adding
    them to the world directly was quadratic in MjSpec), and sleeping is on so that MuJoCo skips
    the static geoms each step; the vehicle, and a profile's payload, keep their bodies."""
    from quadsim.physics.actuation import PAYLOAD_BODY
    from quadsim.profiles import load_profile
    from quadsim.sim.profiled import profiled_model

    world = load_world("arch")  # blocks and a mesh's convex pieces
    model = compile_scene(world)
    blocks = [model.geom(block_name(i)).id for i in range(len(world.blocks))]
    pieces = [g for g in range(model.ngeom) if model.geom(g).name.startswith(world.shapes[0].name)]
    assert model.nbody == 2 and set(model.geom_bodyid[blocks + pieces]) == {0}
    assert model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
    quad = model.body("quad").id
    assert model.tree_sleep_policy[model.body_treeid[quad]] == mujoco.mjtSleepPolicy.mjSLEEP_NEVER
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.array_equal(data.geom_xpos[blocks], model.geom_pos[blocks])  # the static poses are set
    loaded = profiled_model(world, None, load_profile({"payload": {"mass": 0.004}}))
    assert loaded.body(PAYLOAD_BODY).mass[0] == 0.004  # not fused into the vehicle: envs set it by name


def test_a_scene_of_many_blocks_grows_no_faster_than_mujocos_own_spec():
    """Going from 4,000 to 20,000 blocks, the scene's build time grows by at most 1.5 times as
    much as MuJoCo's own: 20,000 bare geoms added to one body of an MjSpec, timed the same way.
    (MuJoCo 4.2's MjSpec adds in linear time, 4.0's re-lists every element on each add; geoms
    added to the world body itself re-listed every element on both, 25 times for 5 times the
    blocks, which the scene avoids with a static body fused into the world.) Each timed twice,
    the smaller kept."""
    import time

    import mujoco

    from quadsim.world.scene import build_spec

    def best_of_two(build) -> float:
        best = math.inf
        for _ in range(2):
            t = time.perf_counter()
            build()
            best = min(best, time.perf_counter() - t)
        return best

    def scene(n: int) -> float:
        rng = np.random.default_rng(n)
        lo = rng.uniform(0, 49, (n, 3))
        world = World(bounds=np.array([0, 50, 0, 50, 0, 50.0]), colors=np.zeros((n, 3)), start=None, goal=None,
                      blocks=np.column_stack([lo[:, 0], lo[:, 0] + 0.2, lo[:, 1], lo[:, 1] + 0.2, lo[:, 2],
                                              lo[:, 2] + 0.2]), resolution=np.ones(3), margin=0.0)
        return best_of_two(lambda: build_spec(world))

    def bare(n: int) -> float:
        def build():
            body = mujoco.MjSpec().worldbody.add_body(name="b")
            for i in range(n):
                body.add_geom(name=f"g{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.1])
        return best_of_two(build)

    assert scene(20_000) / scene(4_000) < 1.5 * max(bare(20_000) / bare(4_000), 5.0)
