"""A perfect maze: walls on a grid of square cells, one path between any two cells."""

from __future__ import annotations

import numpy as np

from quadsim.errors import QuadsimError

KIND = "maze"
DESCRIPTION = "a perfect maze (random depth-first) of floor-to-ceiling walls on a grid of cells"
DEFAULT_SIZE = (8.0, 8.0, 2.0)
OPTIONS = {"cell": (1.0, "cell size (corridor width plus a wall), m"),
           "wall": (0.1, "wall thickness, m")}
WALL = [0.6, 0.62, 0.7]


def draws(size, cell: float, wall: float) -> float:
    """Cells of the maze (each adds up to two walls)."""
    return (float(size[0]) // cell) * (float(size[1]) // cell)


def build(rng: np.random.Generator, size: np.ndarray, margin: float, cell: float, wall: float) -> dict:
    nx, ny, lz = int(size[0] // cell), int(size[1] // cell), size[2]
    if nx < 2 or ny < 2:
        raise QuadsimError(f"--size {size[0]:g} {size[1]:g} holds fewer than 2 x 2 cells of {cell:g} m; "
                           f"use a larger size or a smaller --cell")
    open_walls = _carve(rng, nx, ny)
    lx, ly = nx * cell, ny * cell
    blocks = []
    for i in range(nx):
        for j in range(ny):
            if i + 1 < nx and ((i, j), (i + 1, j)) not in open_walls:  # the wall east of (i, j)
                x = (i + 1) * cell
                blocks.append([x - wall / 2, x + wall / 2, max(j * cell - wall / 2, 0), min((j + 1) * cell + wall / 2, ly)])
            if j + 1 < ny and ((i, j), (i, j + 1)) not in open_walls:  # the wall north of (i, j)
                y = (j + 1) * cell
                blocks.append([max(i * cell - wall / 2, 0), min((i + 1) * cell + wall / 2, lx), y - wall / 2, y + wall / 2])
    return {"bounds": {"extents": [0, lx, 0, ly, 0, lz]},
            "blocks": [{"extents": [*b, 0, lz], "color": WALL} for b in blocks],
            "start": [cell / 2, cell / 2, lz / 2], "goal": [lx - cell / 2, ly - cell / 2, lz / 2]}


def _carve(rng: np.random.Generator, nx: int, ny: int) -> set:
    """The walls a randomised depth-first search knocks down, as (cell, east-or-north neighbour)."""
    seen = np.zeros((nx, ny), dtype=bool)
    seen[0, 0] = True
    stack, opened = [(0, 0)], set()
    while stack:
        i, j = stack[-1]
        nexts = [(a, b) for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))
                 if 0 <= a < nx and 0 <= b < ny and not seen[a, b]]
        if not nexts:
            stack.pop()
            continue
        a, b = nexts[rng.integers(len(nexts))]
        seen[a, b] = True
        opened.add(tuple(sorted([(i, j), (a, b)])))
        stack.append((a, b))
    return opened
