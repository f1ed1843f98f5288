"""Pruning the dense A* path to waypoints.

Every pruner returns the positions it keeps as indices into the path (a float array, so a
repair can later insert points between two adjacent path points); `at(path, u)` turns them
into metres. The first and last path points (the exact start and goal) are always kept.

- `colinear`: the report's co-linear pruning, dropping a point that lies on the line between
  its neighbours, but at most `cap` in a row (the report's fix for over-long segments).
- `proximity`: the report's second pass, reducing each close grouping (a corner) to one point.
- `line_of_sight`: a shortcut, from each kept point to the farthest path point in a row that
  it sees through free voxels of the inflated grid (an exact voxel traversal).
"""

from __future__ import annotations

import numpy as np

from quadsim.planning.occupancy import OccupancyGrid

# Relative tolerance for "on the line" (cross product over the product of the lengths).
_COLINEAR_TOL = 1e-9
# Voxel-traversal pieces shorter than this fraction of a segment are corner touches, skipped.
_TOUCH = 1e-9


def at(path: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(len(u), 3) metres: points on the path polyline ((K, 3) m) at float indices `u`."""
    u = np.asarray(u, dtype=float)
    i = np.minimum(np.floor(u).astype(int), len(path) - 2) if len(path) > 1 else np.zeros(len(u), int)
    f = (u - i)[:, None]
    return path[i] * (1 - f) + path[np.minimum(i + 1, len(path) - 1)] * f


def colinear(path: np.ndarray, cap: int) -> np.ndarray:
    """Indices kept after dropping interior points on the line between their neighbours,
    at most `cap` successive ones (cap=0 keeps everything)."""
    a, b = path[1:-1] - path[:-2], path[2:] - path[1:-1]
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    scale = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    on_line = (cross <= _COLINEAR_TOL * scale) & ((a * b).sum(axis=1) > 0)
    keep = [0]
    run = 0
    for i, drop in enumerate(on_line.tolist(), start=1):
        if drop and run < cap:
            run += 1
        else:
            keep.append(i)
            run = 0
    keep.append(len(path) - 1)
    return np.array(keep, dtype=float)


def proximity(path: np.ndarray, u: np.ndarray, distance: float) -> np.ndarray:
    """Each run of kept points within `distance` (m) of the run's first point becomes one point:
    the start or the goal if the run holds one, else its middle member."""
    pts = at(path, u)
    last = len(u) - 1
    groups, current = [], [0]
    for i in range(1, len(u)):
        if np.linalg.norm(pts[i] - pts[current[0]]) < distance:
            current.append(i)
        else:
            groups.append(current)
            current = [i]
    groups.append(current)
    out = []
    for g in groups:
        if g[0] == 0:
            out.append(0)
        elif g[-1] == last:
            out.append(last)
        else:
            out.append(g[len(g) // 2])
    if out[-1] != last:  # the start's group swallowed everything: keep the goal too
        out.append(last)
    return u[np.array(out)]


def line_of_sight(path: np.ndarray, grid: OccupancyGrid, chunk: int = 32) -> np.ndarray:
    """Indices of a shortcut path: from each kept point, jump to the last path point before the
    first one it cannot see (segment through an occupied voxel). Candidates are tested `chunk`
    at a time as one vectorised traversal."""
    n = len(path)
    keep, i = [0], 0
    while i < n - 1:
        j = i + 1  # adjacent path points always see each other (A* moved between them)
        while j < n - 1:
            cand = np.arange(j + 1, min(j + 1 + chunk, n))
            clear = segments_clear(grid, np.repeat(path[i][None], len(cand), axis=0), path[cand])
            blocked = np.flatnonzero(~clear)
            if blocked.size:
                j = int(cand[blocked[0]]) - 1
                break
            j = int(cand[-1])
        keep.append(j)
        i = j
    return np.array(keep, dtype=float)


def segments_clear(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(S,) bool: the straight segment from a[s] to b[s] ((S, 3) m) passes only through free
    voxels (exact traversal: every voxel the segment enters, corner touches excepted)."""
    u0 = (a - grid.origin) / grid.resolution  # (S, 3) grid units
    u1 = (b - grid.origin) / grid.resolution
    d = u1 - u0
    f0, f1 = np.floor(u0), np.floor(u1)
    seg, ts = [np.arange(len(a)), np.arange(len(a))], [np.zeros(len(a)), np.ones(len(a))]
    for ax in range(3):
        count = np.abs(f1[:, ax] - f0[:, ax]).astype(np.int64)  # planes crossed on this axis
        if not count.any():
            continue
        s = np.repeat(np.arange(len(a)), count)
        step = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)  # 0..count-1
        up = d[s, ax] > 0
        plane = np.where(up, f0[s, ax] + 1 + step, f0[s, ax] - step)
        seg.append(s)
        ts.append((plane - u0[s, ax]) / d[s, ax])
    seg, ts = np.concatenate(seg), np.concatenate(ts)
    order = np.lexsort((ts, seg))
    seg, ts = seg[order], ts[order]
    same = seg[1:] == seg[:-1]
    piece = same & (ts[1:] - ts[:-1] > _TOUCH)
    s, tm = seg[:-1][piece], 0.5 * (ts[:-1][piece] + ts[1:][piece])
    occupied = grid.is_occupied(grid.origin + (u0[s] + tm[:, None] * d[s]) * grid.resolution)
    clear = np.ones(len(a), dtype=bool)
    clear[s[occupied]] = False
    return clear
