"""What an episode asks: its world, where it starts (seeded), its goals and extra readout.

    hover      open 4 x 4 x 3.5 m box; start within +-start_radius of the goal (1.5 m up), with
               random velocity, tilt and body rates; hold the goal for the time limit
    waypoints  open 6 x 6 x 4.5 m box; start at rest near the origin; visit `waypoints` random
               goals in turn (each within goal_radius counts, then the next one is the goal)
    maze       a map (shipped name, file or World): start at its start (jittered), reach its
               goal without touching anything; observes the occupancy around the vehicle

Randomness comes only from the generator passed to `sample` (the env's np_random).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.planning.occupancy import build_occupancy
from quadsim.sim import open_world
from quadsim.world import World, load_world

HOVER_GOAL = (0.0, 0.0, 1.5)


@dataclass(frozen=True)
class Start:
    """An episode's initial state and goals: position (3,) m, velocity (3,) m/s world,
    quaternion (4,) [w, x, y, z], angular_velocity (3,) rad/s body; goals (K, 3) m in order."""

    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    angular_velocity: np.ndarray
    goals: np.ndarray


def _tilted(rng: np.random.Generator, max_tilt: float) -> np.ndarray:
    """A random attitude: yaw uniform, roll and pitch uniform in +-max_tilt rad."""
    from quadsim.control.rotation import quaternion_from_euler

    roll, pitch = rng.uniform(-max_tilt, max_tilt, 2)
    return np.array(quaternion_from_euler(roll, pitch, rng.uniform(-np.pi, np.pi)))


class Task:
    """world: the scene flown; time_limit: s before truncation; goal_radius: m within which a
    goal counts as reached (waypoints); final_goal_ends: reaching the last goal terminates."""

    name = "task"
    time_limit = 10.0
    goal_radius = 0.2
    final_goal_ends = False
    readout_size = 0

    def __init__(self, world: World):
        self.world = world

    def sample(self, rng: np.random.Generator) -> Start:
        raise NotImplementedError

    def readout_arrays(self) -> tuple:
        """What quadsim.envs.kernel.observe reads the extra observation from: (occupied (X, Y, Z)
        float32, origin (3,) m, resolution (3,) m, shape (3,), radius, offsets (R, 3)); none here."""
        return (np.zeros((0, 0, 0), dtype=np.float32), np.zeros(3), np.ones(3), np.zeros(3, dtype=np.int64), 0,
                np.zeros((0, 3), dtype=np.int64))


class Hover(Task):
    name = "hover"
    time_limit = 5.0

    def __init__(self, start_radius: float = 0.5, max_speed: float = 0.5, max_tilt: float = 0.3,
                 max_body_rate: float = 1.0):
        super().__init__(open_world(center=HOVER_GOAL, half_size=2.0))
        self.start_radius, self.max_speed, self.max_tilt, self.max_body_rate = \
            start_radius, max_speed, max_tilt, max_body_rate

    def sample(self, rng):
        goal = np.array(HOVER_GOAL)
        return Start(goal + rng.uniform(-self.start_radius, self.start_radius, 3),
                     rng.uniform(-self.max_speed, self.max_speed, 3), _tilted(rng, self.max_tilt),
                     rng.uniform(-self.max_body_rate, self.max_body_rate, 3), goal[None])


class Waypoints(Task):
    name = "waypoints"
    time_limit = 15.0
    final_goal_ends = True

    def __init__(self, waypoints: int = 3, reach: float = 2.0):
        super().__init__(open_world(center=HOVER_GOAL, half_size=3.0))
        self.waypoints, self.reach = int(waypoints), float(reach)

    def sample(self, rng):
        goals = np.column_stack([rng.uniform(-self.reach, self.reach, (self.waypoints, 2)),
                                 rng.uniform(0.8, 2.2, self.waypoints)])
        start = np.array(HOVER_GOAL) + rng.uniform(-0.1, 0.1, 3)
        return Start(start, np.zeros(3), _tilted(rng, 0.0), np.zeros(3), goals)


class Maze(Task):
    """readout: the occupancy of the (2 r + 1)^3 voxels of the map's grid around the vehicle's
    voxel (blocks not inflated; 1 occupied or outside the bounds, 0 free), x fastest."""

    name = "maze"
    time_limit = 20.0
    goal_radius = 0.25
    final_goal_ends = True

    def __init__(self, map: str | World = "map1", readout_radius: int = 2, start_jitter: float = 0.05):
        world = map if isinstance(map, World) else load_world(map)
        if world.start is None or world.goal is None:
            raise ValueError(f"{world.name}: a maze needs a map with a start and a goal")
        super().__init__(world)
        grid = build_occupancy(world, margin=0.0)
        r = self.radius = int(readout_radius)
        self.occupied = np.pad(grid.occupied, r, constant_values=True).astype(np.float32)
        self.origin, self.resolution = grid.origin, grid.resolution
        self.shape = np.array(grid.shape)
        k = np.arange(-r, r + 1)
        dz, dy, dx = np.meshgrid(k, k, k, indexing="ij")
        self.offsets = np.stack([dx.ravel(), dy.ravel(), dz.ravel()], axis=1)  # x fastest
        self.readout_size = len(self.offsets)
        self.start_jitter = float(start_jitter)

    def sample(self, rng):
        start = self.world.start + rng.uniform(-self.start_jitter, self.start_jitter, 3)
        return Start(start, np.zeros(3), _tilted(rng, 0.0), np.zeros(3), self.world.goal[None].copy())

    def readout_arrays(self):  # one voxel outside the grid: the padding, occupied
        return (self.occupied, np.broadcast_to(np.asarray(self.origin, dtype=float), (3,)).copy(),
                np.broadcast_to(np.asarray(self.resolution, dtype=float), (3,)).copy(), self.shape.astype(np.int64),
                self.radius, self.offsets.astype(np.int64))


TASKS = {"hover": Hover, "waypoints": Waypoints, "maze": Maze}
