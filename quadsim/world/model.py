"""The World: an axis-aligned map of boxes and shapes, and distance queries on it.

A World is validated once, at the boundary (quadsim.world.schema); everything downstream
trusts it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_RESOLUTION = 0.2  # m, the report's voxel size
DEFAULT_MARGIN = 0.175  # m, the report's safety margin
DEFAULT_COLOR = [0.55, 0.55, 0.6]
# A* needs about 34 bytes a voxel (occupancy, costs, parents, open set); 1e8 voxels is ~3.4 GB.
MAX_VOXELS = 100_000_000


@dataclass(frozen=True, eq=False)
class World:
    """An axis-aligned box world.

    bounds: (6,) [xmin, xmax, ymin, ymax, zmin, zmax] metres.
    blocks: (N, 6) obstacle extents, same layout, metres.
    colors: (N, 3) RGB in [0, 1], one per block.
    shapes: the map's other obstacles (quadsim.world.shapes: cylinders, spheres, capsules, hoops,
        meshes), each with a unique name.
    start, goal: (3,) world-frame metres, or None (RotorPy worlds have none).
    resolution: (3,) voxel size per axis, metres.
    margin: safety distance kept from every block and from the bounds, metres.
    """

    bounds: np.ndarray
    blocks: np.ndarray
    colors: np.ndarray
    start: np.ndarray | None
    goal: np.ndarray | None
    resolution: np.ndarray
    margin: float
    name: str = "world"
    extras: dict = field(default_factory=dict)
    shapes: tuple = ()

    @property
    def lower(self) -> np.ndarray:
        return self.bounds[0::2]

    @property
    def upper(self) -> np.ndarray:
        return self.bounds[1::2]

    def grid_shape(self, resolution: np.ndarray | None = None) -> tuple[int, int, int]:
        """Voxels per axis that cover the bounds at `resolution` (default: the map's)."""
        res = self.resolution if resolution is None else np.broadcast_to(resolution, (3,))
        return tuple(int(n) for n in np.maximum(np.ceil((self.upper - self.lower) / res - 1e-9), 1))

    def block_distances(self, points: np.ndarray) -> np.ndarray:
        """(N, B) Euclidean distance from each of (N, 3) points to each block (0 inside)."""
        return _box_distances(np.atleast_2d(points), self.blocks[:, 0::2], self.blocks[:, 1::2])

    def distance_to_blocks(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance from each of (N, 3) points to the nearest block, metres (inf if none).

        Exact, and equal bit for bit to the minimum over every block: with many blocks, the
        points go in runs of _RUN (trajectory samples in order, so a run is local); a run
        takes the blocks no farther from its bounding box than the worst distance its
        _SEED nearest boxes give, which no other block can beat."""
        points = np.atleast_2d(points)
        if len(self.blocks) == 0:
            return np.full(len(points), np.inf)
        if len(self.blocks) <= _INDEXED_FROM:
            return self.block_distances(points).min(axis=1)
        out = np.empty(len(points))
        lo, hi = self.blocks[:, 0::2], self.blocks[:, 1::2]
        for i in range(0, len(points), _RUN):
            run = points[i:i + _RUN]
            box_gap = np.maximum(np.maximum(lo - run.max(axis=0), run.min(axis=0) - hi), 0.0)
            reach = np.sqrt((box_gap * box_gap).sum(-1))  # (B,) no point of the run is nearer a block
            seeds = np.argpartition(reach, _SEED)[:_SEED]
            worst = _box_distances(run, lo[seeds], hi[seeds]).min(axis=1).max()
            near = np.flatnonzero(reach <= worst)
            out[i:i + _RUN] = _box_distances(run, lo[near], hi[near]).min(axis=1)
        return out

    def obstacle_distances(self, points: np.ndarray) -> np.ndarray:
        """(N, B + S) distance from each of (N, 3) points to each block, then each shape (0 inside)."""
        points = np.atleast_2d(points)
        return np.column_stack([self.block_distances(points).reshape(len(points), -1),
                                *(s.distance(points) for s in self.shapes)])

    def distance_to_obstacles(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance from each of (N, 3) points to the nearest block or shape, m (inf if none)."""
        points = np.atleast_2d(points)
        d = self.distance_to_blocks(points)
        for shape in self.shapes:
            d = np.minimum(d, shape.distance(points))
        return d

    def obstacle_label(self, index: int) -> str:
        """Column `index` of `obstacle_distances` in words, for messages: "block 3", "hoop 'h'"."""
        n = len(self.blocks)
        return f"block {index}" if index < n else f"{self.shapes[index - n].type} '{self.shapes[index - n].name}'"


_INDEXED_FROM = 64  # blocks from which distance_to_blocks prunes them by runs of points
_RUN = 256  # points a run
_SEED = 8  # nearest boxes of a run that bound its search


def _box_distances(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, B) Euclidean distance from (N, 3) points to the (B, 3) lo-hi boxes (0 inside)."""
    d = np.maximum(np.maximum(lo[None] - points[:, None], points[:, None] - hi[None]), 0.0)
    return np.sqrt((d * d).sum(-1))


def require_world(world, caller: str) -> None:
    """TypeError unless `world` is a World, saying how to get one (`fly("map1")` is a slip)."""
    if not isinstance(world, World):
        hint = f"load_world({world!r})" if isinstance(world, (str, Path)) else "load_world(path) or world_from_dict(data)"
        raise TypeError(f"{caller}() takes a World; got {type(world).__name__}: pass {hint}")
