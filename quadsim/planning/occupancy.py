"""Voxel occupancy of a World: obstacles (blocks and shapes) inflated by the margin, bounds shrunk by it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.errors import MapError
from quadsim.world.model import MAX_VOXELS, World
from quadsim.world.shapes import grid_window as _window


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """occupied: (nx, ny, nz) bool, True where a voxel centre lies within `margin` of an obstacle
    (a block or a shape) or to the bounds. Voxel (i, j, k) has its centre at origin + (index + 0.5) * resolution."""

    occupied: np.ndarray
    origin: np.ndarray  # (3,) metres, the bounds' lower corner
    resolution: np.ndarray  # (3,) metres
    margin: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.occupied.shape

    def index_of(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) int voxel indices of (N, 3) metre points, clipped to the grid."""
        idx = np.floor((np.atleast_2d(points) - self.origin) / self.resolution).astype(np.int64)
        return np.clip(idx, 0, np.array(self.shape) - 1)

    def center_of(self, index: np.ndarray) -> np.ndarray:
        """(N, 3) metre centres of (N, 3) voxel indices."""
        return self.origin + (np.asarray(index) + 0.5) * self.resolution

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: each metre point falls in an occupied voxel (or outside the grid)."""
        points = np.atleast_2d(points)
        raw = np.floor((points - self.origin) / self.resolution).astype(np.int64)
        outside = np.any((raw < 0) | (raw >= np.array(self.shape)), axis=1)
        idx = np.clip(raw, 0, np.array(self.shape) - 1)
        return outside | self.occupied[idx[:, 0], idx[:, 1], idx[:, 2]]

    @property
    def free_fraction(self) -> float:
        return float(1.0 - self.occupied.mean())


def build_occupancy(world: World, resolution=None, margin: float | None = None) -> OccupancyGrid:
    """Rasterise `world` at `resolution` (m, scalar or 3-vector; default the map's) with blocks
    inflated by `margin` (m, Euclidean; default the map's). Refuses grids beyond MAX_VOXELS."""
    res = world.resolution if resolution is None else np.broadcast_to(
        np.asarray(resolution, dtype=float), (3,)).copy()
    margin = world.margin if margin is None else float(margin)
    shape = world.grid_shape(res)
    if math.prod(shape) > MAX_VOXELS:
        raise MapError(
            f"{world.name}: a {shape[0]} x {shape[1]} x {shape[2]} grid ({math.prod(shape):.3g} voxels) "
            f"would not fit in memory (limit {MAX_VOXELS:.0e}); use a coarser resolution")
    origin = world.lower.copy()
    axes = [origin[a] + (np.arange(shape[a]) + 0.5) * res[a] for a in range(3)]
    # Bounds shrunk by the margin.
    inside = [(ax >= world.lower[a] + margin) & (ax <= world.upper[a] - margin) for a, ax in enumerate(axes)]
    occupied = ~(inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :])
    _mark_blocks(occupied, axes, world.blocks, margin)
    for shape in world.shapes:
        lo, hi = shape.bounding_box()
        sl = _window(axes, lo - margin, hi + margin)
        if sl is not None:
            occupied[sl] |= shape.voxels_within([axes[a][sl[a]] for a in range(3)], margin)
    return OccupancyGrid(occupied=occupied, origin=origin, resolution=res, margin=margin)


_BLOCK_CHUNK = 1 << 21  # voxels of block windows tested at once (about 50 MB of temporaries)


def _mark_blocks(occupied: np.ndarray, axes: list[np.ndarray], blocks: np.ndarray, margin: float) -> None:
    """Mark in `occupied` the voxel centres (grid `axes`, m) within `margin` (m, Euclidean) of
    the (B, 6) blocks. Each block tests the window of centres within margin of its box (what
    grid_window gives it); blocks whose windows have the same shape are tested together, so a map
    of many blocks costs a few numpy calls per window shape, not per block."""
    if len(blocks) == 0:
        return
    lo, hi = blocks[:, 0::2], blocks[:, 1::2]
    first = np.stack([np.searchsorted(axes[a], lo[:, a] - margin, side="left") for a in range(3)], axis=1)
    count = np.stack([np.searchsorted(axes[a], hi[:, a] + margin, side="right") for a in range(3)], axis=1) - first
    seen = np.all(count > 0, axis=1)
    windows, group = np.unique(count[seen], axis=0, return_inverse=True)
    blocks_seen, first_seen = np.flatnonzero(seen), first[seen]
    for g, shape in enumerate(windows):
        members = blocks_seen[group.ravel() == g]
        starts = first_seen[group.ravel() == g]
        step = max(1, _BLOCK_CHUNK // int(np.prod(shape)))
        for i in range(0, len(members), step):
            b, s = members[i:i + step], starts[i:i + step]
            index, d2 = [], []
            for a in range(3):
                idx = s[:, a, None] + np.arange(shape[a])  # (n, window) voxel indices on axis a
                c = axes[a][idx]
                d = np.maximum(np.maximum(lo[b, a, None] - c, c - hi[b, a, None]), 0.0)
                index.append(idx)
                d2.append(d * d)
            near = d2[0][:, :, None, None] + d2[1][:, None, :, None] + d2[2][:, None, None, :] <= margin * margin
            n, i_, j_, k_ = np.nonzero(near)
            occupied[index[0][n, i_], index[1][n, j_], index[2][n, k_]] = True
