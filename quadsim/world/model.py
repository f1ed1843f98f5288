"""The World: an axis-aligned map of boxes and shapes, and distance queries on it.

A World is validated once, at the boundary (quadsim.world.schema); everything downstream
trusts it.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_RESOLUTION = 0.2  # m, the report's voxel size
DEFAULT_MARGIN = 0.175  # m, the report's safety margin
DEFAULT_COLOR = [0.55, 0.55, 0.6]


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

        Exact, and equal bit for bit to the minimum over every block: with many blocks, each
        point's nearest block is looked for only among the blocks that can beat the one whose
        centre is nearest (see _BlockIndex), in memory bounded by a chunk of points."""
        points = np.atleast_2d(points)
        if len(self.blocks) == 0:
            return np.full(len(points), np.inf)
        if len(self.blocks) <= _INDEXED_FROM:
            return self.block_distances(points).min(axis=1)
        return self._block_index.nearest(points)

    @functools.cached_property
    def _block_index(self) -> "_BlockIndex":
        return _BlockIndex(self.blocks[:, 0::2], self.blocks[:, 1::2])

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


_INDEXED_FROM = 64  # blocks from which distance_to_blocks looks a point's nearest block up in _BlockIndex
_CHUNK = 4096  # points looked up at once


class _BlockIndex:
    """Boxes (B, 3) lo-hi, their centres in k-d trees, for exact nearest-box distances.

    A point's distance to the box whose centre is nearest bounds its distance d to the nearest
    box from above; a box nearer than that has its centre within d + its half diagonal. The
    boxes go in groups whose half diagonals differ at most twofold, so that one large box does
    not widen the search among the small ones, and each group is searched within d + its
    largest half diagonal: every box that can be the nearest is measured, the rest are not."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray):
        from scipy.spatial import cKDTree

        self.lo, self.hi = lo, hi
        centre, half = (lo + hi) / 2, np.linalg.norm(hi - lo, axis=1) / 2
        self.tree = cKDTree(centre)
        order = np.argsort(half, kind="stable")
        scale = np.floor(np.log2(np.maximum(half[order], 1e-6)))  # groups of half diagonals within 2x
        cuts = np.flatnonzero(np.diff(scale)) + 1
        self.groups = [(cKDTree(centre[ids]), ids, float(half[ids].max())) for ids in np.split(order, cuts)]

    def nearest(self, points: np.ndarray) -> np.ndarray:
        out = np.empty(len(points))
        for i in range(0, len(points), _CHUNK):
            p = points[i:i + _CHUNK]
            _, seed = self.tree.query(p)
            best = _pair_distances(p, self.lo[seed], self.hi[seed])
            for tree, ids, reach in self.groups:
                found = tree.query_ball_point(p, (best + reach) * (1 + 1e-9) + 1e-12, return_sorted=False)
                counts = np.fromiter(map(len, found), dtype=np.intp, count=len(found))
                if not counts.any():
                    continue
                boxes = ids[np.fromiter(itertools.chain.from_iterable(found), dtype=np.intp, count=counts.sum())]
                rows = np.repeat(np.arange(len(p)), counts)
                d = _pair_distances(p[rows], self.lo[boxes], self.hi[boxes])
                hit = counts > 0
                best[hit] = np.minimum(best[hit], np.minimum.reduceat(d, (np.cumsum(counts) - counts)[hit]))
            out[i:i + _CHUNK] = best
        return out


def _pair_distances(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(M,) distance from each of (M, 3) points to its own (M, 3) lo-hi box: _box_distances'
    arithmetic, element for element, so the two agree bit for bit."""
    d = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    return np.sqrt((d * d).sum(-1))


def _box_distances(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, B) Euclidean distance from (N, 3) points to the (B, 3) lo-hi boxes (0 inside)."""
    d = np.maximum(np.maximum(lo[None] - points[:, None], points[:, None] - hi[None]), 0.0)
    return np.sqrt((d * d).sum(-1))


def require_world(world, caller: str) -> None:
    """TypeError unless `world` is a World, saying how to get one (`fly("map1")` is a slip)."""
    if not isinstance(world, World):
        hint = f"load_world({world!r})" if isinstance(world, (str, Path)) else "load_world(path) or world_from_dict(data)"
        raise TypeError(f"{caller}() takes a World; got {type(world).__name__}: pass {hint}")
