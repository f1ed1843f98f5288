"""A user planner: an A* of its own on a coarse grid, shortcut to straight lines.

    quadsim fly map1 --planner examples/user_planner.py:straight_lines
    quadsim sweep map1 map2 --speeds 1,2,4 --planner default,examples/user_planner.py:straight_lines

quadsim calls `straight_lines(world, start, goal, speed)` and times the waypoints it returns,
solves the minimum-snap trajectory through them and slows it to what the vehicle can fly.
Only the World's public fields are used: bounds (`lower`, `upper`), `margin` and
`distance_to_blocks`.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np

CELL = 0.2  # m, this planner's own grid
SLACK = 0.03  # m beyond the margin that cell centres and straight segments keep
STEPS = [(d, CELL * float(np.linalg.norm(d))) for d in itertools.product((-1, 0, 1), repeat=3) if any(d)]


def straight_lines(world, start, goal, speed):
    """(N, 3) waypoints from start to goal, each straight segment at least margin + SLACK from
    every block. `speed` (m/s) is not needed: quadsim does the timing."""
    clearance = world.margin + SLACK
    shape = [int(n) for n in np.maximum(np.floor((world.upper - world.lower) / CELL), 1)]
    axes = [world.lower[a] + (np.arange(shape[a]) + 0.5) * CELL for a in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.all((centres >= world.lower + world.margin) & (centres <= world.upper - world.margin), axis=1)
    free = (inside & (world.distance_to_blocks(centres) > clearance)).reshape(*shape)

    def centre(cell):
        return world.lower + (np.asarray(cell) + 0.5) * CELL

    def cell_of(point):
        return tuple(int(i) for i in np.clip(np.floor((point - world.lower) / CELL).astype(int), 0, np.array(shape) - 1))

    first, last = cell_of(start), cell_of(goal)
    free[first] = free[last] = True
    free = free.tolist()  # nested lists: indexing them is fast in a Python loop
    came_from, cost = {first: None}, {first: 0.0}
    queue = [(0.0, first)]
    while queue:
        _, cell = heapq.heappop(queue)
        if cell == last:
            break
        x, y, z = cell
        for (dx, dy, dz), length in STEPS:
            i, j, k = x + dx, y + dy, z + dz
            if not (0 <= i < shape[0] and 0 <= j < shape[1] and 0 <= k < shape[2]) or not free[i][j][k]:
                continue
            new_cost = cost[cell] + length
            if new_cost < cost.get((i, j, k), np.inf):
                cost[(i, j, k)], came_from[(i, j, k)] = new_cost, cell
                heuristic = CELL * ((i - last[0]) ** 2 + (j - last[1]) ** 2 + (k - last[2]) ** 2) ** 0.5
                heapq.heappush(queue, (new_cost + heuristic, (i, j, k)))
    if last not in came_from:
        raise RuntimeError("straight_lines: no path on its grid")
    cells = [last]
    while came_from[cells[-1]] is not None:
        cells.append(came_from[cells[-1]])
    points = [np.asarray(start, dtype=float)] + [centre(c) for c in reversed(cells[1:-1])] + \
        [np.asarray(goal, dtype=float)]
    return _shortcut(points, world)


def _shortcut(points, world):
    """Keep a point only where the straight line from the last kept one would pass too near."""
    def clear(a, b):
        s = np.linspace(0.0, 1.0, max(int(np.linalg.norm(b - a) / 0.02), 2))[:, None]
        return np.all(world.distance_to_blocks(a + s * (b - a)) > world.margin + SLACK)

    kept = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not clear(points[i], points[j]):
            j -= 1
        kept.append(points[j])
        i = j
    return np.array(kept)
