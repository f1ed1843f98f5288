"""A* on the 26-connected voxel grid, optimal, vectorised with numpy.

Edges join each free voxel to its 26 neighbours with their Euclidean length in metres (so
anisotropic resolutions are handled); optionally without corner cutting. A heap-based A* in
pure Python manages about 1e5 expansions a second (measured: 4 s for the 3.2e5 expansions of
a 2.4 M voxel forest), far too slow for large grids, so this is a label-correcting A* over a
bucket queue (delta-stepping on the A*-reduced costs): every open node whose f = g + h falls
in the lowest bucket (BUCKET_VOXELS voxels wide) is expanded at once, as array operations
over all its 26 neighbours. A node may be expanded more than once (its g can still drop after
it was expanded), which costs a few percent of extra expansions and keeps the search exact:
it stops only when no open node has f below the goal's g, which with an admissible heuristic
proves the goal's g optimal (to 1e-9 relative). The same forest takes 0.14-0.27 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from quadsim.errors import PlanningError
from quadsim.planning.occupancy import OccupancyGrid

HEURISTICS = ("octile", "euclidean")
# Bucket width in units of the smallest voxel edge, per heuristic. Wider buckets re-expand more
# nodes, narrower ones run more, smaller batches. On the 2.4 M voxel forest (benchmarks/
# bench_planning.py): octile 0.14 s at 1, 0.15-0.16 s at 0.25-0.5 and 2; Euclidean 0.26-0.27 s
# and 427k expansions at 0.25, 0.28-0.29 s at 0.35-0.5, 0.33 s and 579k at 1, 0.50 s at 2: its
# f values spread wider across a bucket. On the shipped maps 0.25 costs the Euclidean A* 2-8 ms
# more (at most 16 ms).
BUCKET_VOXELS = {"octile": 1.0, "euclidean": 0.25}
# Relative slack when comparing f values: ties between equal-cost paths differ by rounding only.
_TIE = 1e-9

_STEPS = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                   if dx or dy or dz])  # (26, 3)


def _step_index(step) -> int:
    return int(np.flatnonzero((_STEPS == step).all(axis=1))[0])


def _sub_steps(step: np.ndarray, nonzero: int) -> list[int]:
    """Indices of the steps that keep `nonzero` of `step`'s non-zero components."""
    out = []
    for keep in combinations(np.flatnonzero(step), nonzero):
        sub = np.zeros(3, dtype=int)
        sub[list(keep)] = step[list(keep)]
        out.append(_step_index(sub))
    return out


_NONZERO = np.abs(_STEPS).sum(axis=1)
_EDGE = np.flatnonzero(_NONZERO == 2)  # (12,) two-axis diagonals
_CORNER = np.flatnonzero(_NONZERO == 3)  # (8,) three-axis diagonals
_EDGE_FACES = np.array([_sub_steps(_STEPS[e], 1) for e in _EDGE])  # (12, 2)
_CORNER_EDGES = np.array([_sub_steps(_STEPS[c], 2) for c in _CORNER])  # (8, 3)


def _uncut(free: np.ndarray) -> np.ndarray:
    """(B, 26) bool: the step is allowed without corner cutting, from (B, 26) neighbour
    freedom: a two-axis diagonal needs both face neighbours it spans free, a three-axis
    diagonal needs its three two-axis diagonals allowed (which covers the faces)."""
    ok = free.copy()
    ok[:, _EDGE] &= free[:, _EDGE_FACES].all(axis=2)
    ok[:, _CORNER] &= ok[:, _CORNER_EDGES].all(axis=2)
    return ok


@dataclass(frozen=True, eq=False)
class GridPath:
    """A* result.

    points: (K, 3) world-frame metres: the start point, the centres of the voxels visited
        from the start's voxel to the goal's (inclusive), then the goal point; a point equal
        to its predecessor (a start at its voxel's centre) is dropped.
    voxels: (K - 2, 3) int indices of those voxels.
    cost: metres, the length of the voxel-centre chain (the quantity A* minimises).
    expansions: node expansions, re-expansions included (a measure of search effort).
    """

    points: np.ndarray
    voxels: np.ndarray
    cost: float
    expansions: int


def astar(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray,
          heuristic: str = "octile", corner_cutting: bool = True) -> GridPath:
    """Shortest 26-connected path between the voxels holding `start` and `goal` ((3,) metres).

    heuristic: "octile" (the exact obstacle-free lattice distance, so the tightest admissible
    one) or "euclidean" (the report's; same result, more expansions).
    corner_cutting: allow a diagonal step whose box holds an occupied voxel (plain
    26-connectivity, the report's). Such a step touches that voxel's edge or corner, so no
    smooth curve through the step's ends can stay in free voxels; without corner cutting a
    diagonal step needs every voxel of its 2 x 2 (x 2) box free, and the path keeps a gap.
    Both voxels must be free (the pipeline frees them; see `pipeline.plan`). Raises
    PlanningError when no path exists.
    """
    if heuristic not in HEURISTICS:
        raise ValueError(f"heuristic must be one of {HEURISTICS}, got {heuristic!r}")
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    nx, ny, nz = grid.shape
    si_vox, gi_vox = grid.index_of(start)[0], grid.index_of(goal)[0]
    for name, p, v in (("start", start, si_vox), ("goal", goal, gi_vox)):
        if grid.occupied[tuple(v)]:
            raise PlanningError(f"{name} {_fmt(p)} lies in an occupied voxel {v.tolist()}; "
                                f"A* needs its voxel free")

    # Pad by one occupied voxel so flat neighbour offsets never wrap around an edge.
    padded = np.ones((nx + 2, ny + 2, nz + 2), dtype=bool)
    padded[1:-1, 1:-1, 1:-1] = grid.occupied
    strides = np.array([(ny + 2) * (nz + 2), nz + 2, 1])
    offsets = _STEPS @ strides  # (26,)
    res = np.asarray(grid.resolution, dtype=float)
    lengths = np.sqrt(((_STEPS * res) ** 2).sum(axis=1))  # (26,) m
    s = int((si_vox + 1) @ strides)
    t = int((gi_vox + 1) @ strides)
    # Precomputed everywhere: one broadcast pass is cheaper than evaluating it per batch.
    hval = _heuristic(heuristic, padded.shape, gi_vox + 1, res).ravel()

    # g is -inf on occupied voxels, so "cand < g" also rejects them without a second lookup.
    g = np.where(padded.ravel(), -np.inf, np.inf)
    g[s] = 0.0
    parent = np.empty(g.size, dtype=np.int64)
    parent[s] = -1
    is_open = np.zeros(g.size, dtype=bool)
    is_open[s] = True
    stamp = np.empty(g.size, dtype=np.int64)
    width = BUCKET_VOXELS[heuristic] * float(res.min())
    buckets: dict[int, list[np.ndarray]] = {int(np.floor(hval[s] / width)): [np.array([s])]}
    expansions = 0

    def unique(a: np.ndarray) -> np.ndarray:
        """`a` without repeats (order not kept); O(n), unlike np.unique's sort or hash."""
        r = np.arange(a.size)
        stamp[a] = r
        return a[stamp[a] == r]

    while buckets:
        b = min(buckets)
        entries = buckets.pop(b)
        batch = entries[0] if len(entries) == 1 else np.concatenate(entries)
        batch = batch[is_open[batch]]
        f = g[batch] + hval[batch]
        # Stale entries (a node whose f dropped into an earlier bucket and was expanded there)
        # and nodes that cannot beat the goal's current g are dropped. The bucket of f must be
        # computed exactly as when pushing (floor(f / width); numpy's // can differ by one).
        keep = (np.floor(f / width) == b) & (f < g[t] * (1.0 - _TIE))
        batch = unique(batch[keep])
        if batch.size == 0:
            continue
        is_open[batch] = False
        expansions += batch.size
        nbr = (batch[:, None] + offsets).ravel()
        cand = (g[batch][:, None] + lengths).ravel()
        g_nbr = g[nbr]
        better = cand < g_nbr
        if not corner_cutting:
            better &= _uncut((g_nbr > -np.inf).reshape(-1, len(offsets))).ravel()
        hit = np.flatnonzero(better)
        if hit.size == 0:
            continue
        nbr, cand = nbr[hit], cand[hit]
        # Scatter-min: repeated assignment until no candidate beats the stored value; a node is
        # rarely reached from more than a few batch members, so this ends in 2-3 rounds.
        g[nbr] = cand
        lower = cand < g[nbr]
        while lower.any():
            g[nbr[lower]] = cand[lower]
            lower = cand < g[nbr]
        won = cand == g[nbr]
        nbr = nbr[won]
        parent[nbr] = batch[hit[won] // len(offsets)]
        nbr = unique(nbr)
        is_open[nbr] = True
        fn = g[nbr] + hval[nbr]
        alive = fn < g[t] * (1.0 - _TIE)
        nbr, key = nbr[alive], np.floor(fn[alive] / width).astype(np.int64)
        for k in np.unique(key).tolist():
            buckets.setdefault(k, []).append(nbr[key == k])

    if not np.isfinite(g[t]):
        raise PlanningError(
            f"no path from start {_fmt(start)} to goal {_fmt(goal)}: they are not connected "
            f"through free voxels at {_fmt(res)} m resolution with margin {grid.margin:g} m "
            f"(try a smaller margin or a finer resolution)")
    chain = [t]
    while chain[-1] != s:
        chain.append(int(parent[chain[-1]]))
    flat = np.array(chain[::-1])
    voxels = np.stack(np.unravel_index(flat, padded.shape), axis=1) - 1
    points = np.vstack([start, grid.center_of(voxels), goal])
    distinct = np.concatenate([[True], np.any(points[1:] != points[:-1], axis=1)])
    points = points[distinct]  # a start or goal exactly at its voxel centre appears once
    return GridPath(points=points, voxels=voxels, cost=float(g[t]), expansions=expansions)


def _heuristic(kind: str, shape: tuple[int, int, int], goal: np.ndarray,
               res: np.ndarray) -> np.ndarray:
    """(shape) admissible, consistent distance (m) from every voxel to the goal voxel.

    Octile: the shortest obstacle-free 26-connected path. With the voxel-count differences
    sorted n_lo <= n_mid <= n_hi, it takes n_lo triple-diagonal steps, n_mid - n_lo
    double-diagonal steps in the two busiest axes and n_hi - n_mid straight steps; by the
    concavity of sqrt, exchanging steps never beats this nested choice, for any resolution.
    """
    n = [np.abs(np.arange(shape[a]) - goal[a]).reshape([-1 if b == a else 1 for b in range(3)])
         for a in range(3)]  # per-axis voxel counts, broadcastable
    if kind == "euclidean":
        return np.sqrt((n[0] * res[0]) ** 2 + (n[1] * res[1]) ** 2 + (n[2] * res[2]) ** 2)
    if np.all(res == res[0]):
        # sqrt3 lo + sqrt2 (mid - lo) + (hi - mid) with mid = sum - lo - hi, written so that
        # only three full-grid temporaries are made (the rest is 2-D or in place).
        n = [a.astype(float) * res[0] for a in n]
        lo = np.minimum(np.minimum(n[0], n[1]), n[2])
        hi = np.maximum(np.maximum(n[0], n[1]), n[2])
        total = (n[0] + n[1]) + n[2]
        lo *= math.sqrt(3) - 2 * math.sqrt(2) + 1
        hi *= 2 - math.sqrt(2)
        total *= math.sqrt(2) - 1
        lo += hi
        lo += total
        return lo
    counts = np.stack(np.broadcast_arrays(*n), axis=-1).reshape(-1, 3)
    order = np.argsort(counts, axis=1)
    ns = np.take_along_axis(counts, order, axis=1).astype(float)
    r2 = res[order] ** 2
    h = (ns[:, 0] * np.sqrt(r2.sum(axis=1)) + (ns[:, 1] - ns[:, 0]) * np.sqrt(r2[:, 1] + r2[:, 2])
         + (ns[:, 2] - ns[:, 1]) * np.sqrt(r2[:, 2]))
    return h.reshape(shape)


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in np.asarray(v, dtype=float)) + "]"
