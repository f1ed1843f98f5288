"""World + Crazyflie -> MuJoCo scene, built through MjSpec (never by pasting XML)."""

from __future__ import annotations

import functools
from pathlib import Path

import mujoco
import numpy as np

from quadsim.world import World
from quadsim.world import shapes as sh

VEHICLE_XML = Path(__file__).parents[1] / "assets" / "crazyflie.xml"
VEHICLE_BODY = "quad"
OBSTACLES_BODY = "obstacles"  # the static body a map's blocks and shapes are built in, fused into the world
WORLD_CONTYPE, WORLD_CONAFFINITY = 0, 1  # complements the quad's contype=1, conaffinity=0
FLOOR = "floor"
DEFAULT_START_HEIGHT = 1.0  # m, where the vehicle sits when a map has no start


@functools.cache
def vehicle_timestep(vehicle_xml: Path = VEHICLE_XML) -> float:
    """The physics timestep (s) the vehicle model sets, used when none is given."""
    return float(mujoco.MjSpec.from_file(str(vehicle_xml)).option.timestep)


def block_name(index: int) -> str:
    return f"block_{index}"


def geom_obstacle(geom_name: str) -> str:
    """The obstacle a scene geom belongs to: a shape compiled as several geoms (a hoop's ring of
    capsules, a mesh's convex pieces) names them `<shape name>/<k>`."""
    return geom_name.split("/", 1)[0]


def build_spec(world: World, start=None, timestep: float | None = None,
               vehicle_xml: Path = VEHICLE_XML) -> mujoco.MjSpec:
    """The scene for `world`: static boxes `block_<i>`, the shapes (see `_add_shape`), floor, non-colliding start and goal
    markers, lights, an overview and a chase camera, and the vehicle at `start` (default the
    map's start, else the middle of the floor plan at 1 m). `timestep` overrides physics dt (s).

    The blocks and shapes are built in a static body that the compiler fuses into the world
    (fusestatic): MjSpec re-lists the world's elements on every geom added to the world itself
    once it holds a body, which makes n blocks cost O(n^2) to add. Sleeping is enabled with the
    vehicle never asleep: MuJoCo then skips the static geoms in each step's kinematics, which
    otherwise cost every step in proportion to the map's obstacles; the vehicle's physics is the
    same."""
    spec = mujoco.MjSpec.from_file(str(vehicle_xml))
    spec.modelname = f"quadsim_{world.name}"
    spec.compiler.fusestatic = True
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.body(VEHICLE_BODY).sleep = mujoco.mjtSleepPolicy.mjSLEEP_NEVER
    if timestep is not None:
        spec.option.timestep = float(timestep)
    lo, hi = world.lower, world.upper
    centre, size = (lo + hi) / 2, hi - lo
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    spec.stat.extent = float(np.linalg.norm(size))
    spec.stat.center = centre.tolist()

    wb = spec.worldbody
    floor = wb.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE,
                        pos=[centre[0], centre[1], lo[2]], size=[size[0] / 2 + 1, size[1] / 2 + 1, 0.05],
                        rgba=[0.82, 0.84, 0.86, 1])
    _static(floor)
    obstacles = wb.add_body(name=OBSTACLES_BODY)
    for i, (ext, rgb) in enumerate(zip(world.blocks, world.colors)):
        b_lo, b_hi = ext[0::2], ext[1::2]
        g = obstacles.add_geom(name=block_name(i), type=mujoco.mjtGeom.mjGEOM_BOX,
                        pos=((b_lo + b_hi) / 2).tolist(), size=((b_hi - b_lo) / 2).tolist(),
                        rgba=[*rgb.tolist(), 1.0])
        _static(g)
    for shape in world.shapes:
        _add_shape(spec, shape)
    for name, point, rgba in (("start", world.start, [0.1, 0.8, 0.2, 0.6]),
                              ("goal", world.goal, [0.9, 0.2, 0.2, 0.6])):
        if point is not None:
            m = wb.add_geom(name=f"{name}_marker", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                            pos=point.tolist(), size=[0.05, 0, 0], rgba=rgba, group=1)
            m.contype = m.conaffinity = 0
    wb.add_light(name="sun", pos=[centre[0], centre[1], hi[2] + 5], dir=[0, 0, -1],
                 diffuse=[0.7, 0.7, 0.7], castshadow=False)
    wb.add_light(name="fill", pos=[lo[0], lo[1], hi[2] + 3], dir=[0.4, 0.4, -1],
                 diffuse=[0.3, 0.3, 0.3], castshadow=False)
    eye = centre + np.array([0.0, -1.2 * size[1] - 1.0, 1.2 * max(size[0], size[1])])
    wb.add_camera(name="overview", pos=eye.tolist(),
                  xyaxes=_look_at_xyaxes(eye, centre), fovy=50)

    if start is None:
        start = world.start if world.start is not None else np.array(
            [centre[0], centre[1], lo[2] + DEFAULT_START_HEIGHT])
    quad = spec.body(VEHICLE_BODY)
    quad.pos = np.asarray(start, dtype=float).tolist()
    chase = quad.add_camera(name="chase", pos=[-0.5, 0, 0.25], xyaxes=[0, -1, 0, 0.45, 0, 0.9])
    chase.mode = mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    return spec


def compile_scene(world: World, start=None, timestep: float | None = None) -> mujoco.MjModel:
    """The compiled MjModel of `build_spec(world, start, timestep)`."""
    return build_spec(world, start, timestep).compile()


def scene_xml(world: World, start=None, timestep: float | None = None) -> str:
    """A self-contained MJCF string of the scene (loads with `mujoco.MjModel.from_xml_string`)."""
    spec = build_spec(world, start, timestep)
    spec.compile()
    return spec.to_xml()


def _add_shape(spec: mujoco.MjSpec, shape: sh.Shape) -> None:
    """Static geoms for `shape`, named after it: a sphere, cylinder or capsule as that geom; a hoop
    as a ring of HOOP_SEGMENTS capsules `<name>/<k>` along its centre circle; a mesh as one
    colliding mesh geom per convex piece (`<name>/<k>`, drawn in group 3, hidden by default) under
    a non-colliding geom of the mesh itself that the viewer draws."""
    wb, rgba = spec.body(OBSTACLES_BODY), [*shape.color.tolist(), 1.0]
    geom = mujoco.mjtGeom
    if isinstance(shape, sh.Sphere):
        _static(wb.add_geom(name=shape.name, type=geom.mjGEOM_SPHERE, pos=shape.center.tolist(),
                            size=[shape.radius, 0, 0], rgba=rgba))
    elif isinstance(shape, sh.Cylinder):
        _static(wb.add_geom(name=shape.name, type=geom.mjGEOM_CYLINDER, pos=shape.center.tolist(),
                            quat=_quat_z_to(shape.axis), size=[shape.radius, shape.height / 2, 0],
                            rgba=rgba))
    elif isinstance(shape, sh.Capsule):
        _static(wb.add_geom(name=shape.name, type=geom.mjGEOM_CAPSULE,
                            fromto=[*shape.start.tolist(), *shape.end.tolist()],
                            size=[shape.radius, 0, 0], rgba=rgba))
    elif isinstance(shape, sh.Hoop):
        for k, (a, b) in enumerate(shape.ring_segments()):
            _static(wb.add_geom(name=f"{shape.name}/{k}", type=geom.mjGEOM_CAPSULE,
                                fromto=[*a.tolist(), *b.tolist()], size=[shape.thickness / 2, 0, 0],
                                rgba=rgba))
    else:
        spec.add_mesh(name=shape.name, uservert=shape.vertices.ravel().tolist(),
                      userface=shape.faces.ravel().tolist())
        visual = wb.add_geom(name=shape.name, type=geom.mjGEOM_MESH, meshname=shape.name, rgba=rgba)
        visual.contype = visual.conaffinity = 0
        for k, piece in enumerate(shape.convex_pieces()):
            spec.add_mesh(name=f"{shape.name}/{k}", uservert=piece.ravel().tolist())
            _static(wb.add_geom(name=f"{shape.name}/{k}", type=geom.mjGEOM_MESH,
                                meshname=f"{shape.name}/{k}", rgba=rgba, group=3))


def _quat_z_to(axis: np.ndarray) -> list[float]:
    """Quaternion [w, x, y, z] of the shortest rotation taking the z axis to unit `axis`."""
    w, (x, y, z) = 1.0 + axis[2], np.cross([0.0, 0.0, 1.0], axis)
    if w < 1e-12:  # axis = -z: half a turn about x
        return [0.0, 1.0, 0.0, 0.0]
    q = np.array([w, x, y, z])
    return (q / np.linalg.norm(q)).tolist()


def _static(geom) -> None:
    geom.contype, geom.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY


def _look_at_xyaxes(eye: np.ndarray, target: np.ndarray) -> list[float]:
    forward = target - eye
    forward /= np.linalg.norm(forward)
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, forward)
    return [*x.tolist(), *y.tolist()]
