"""Walls across a hall, each with one rectangular window at a random place (like map3)."""

from __future__ import annotations

import numpy as np

KIND = "windows"
DESCRIPTION = "walls across the hall, each pierced by one window at a random height and side"
DEFAULT_SIZE = (10.0, 4.0, 3.0)
OPTIONS = {"walls": (4, "number of walls"),
           "opening": ((0.8, 0.8), "window width and height, m"),
           "thickness": (0.2, "wall thickness, m")}
WALL = [0.55, 0.55, 0.6]


def draws(size, walls: int, opening, thickness: float) -> float:
    """Blocks of the walls: four around each window."""
    return 4.0 * walls


def build(rng: np.random.Generator, size: np.ndarray, margin: float, walls: int, opening, thickness: float) -> dict:
    lx, ly, lz = size
    w, h = opening
    blocks = []
    for k in range(int(walls)):
        x = lx * (k + 1) / (walls + 1)
        y0 = rng.uniform(*_range(w, ly, margin)) - w / 2
        z0 = rng.uniform(*_range(h, lz, margin)) - h / 2
        x_ext = [x - thickness / 2, x + thickness / 2]
        pieces = ([0, y0, 0, lz], [y0 + w, ly, 0, lz], [y0, y0 + w, 0, z0], [y0, y0 + w, z0 + h, lz])
        blocks += [{"extents": [*x_ext, *p], "color": WALL} for p in pieces if p[0] < p[1] and p[2] < p[3]]
    return {"bounds": {"extents": [0, lx, 0, ly, 0, lz]}, "blocks": blocks,
            "start": [0.6, ly / 2, lz / 2], "goal": [lx - 0.6, ly / 2, lz / 2]}


def _range(opening: float, extent: float, margin: float) -> tuple[float, float]:
    """Where a window's centre may go: the whole opening inside the bounds shrunk by the margin."""
    lo, hi = opening / 2 + margin, extent - opening / 2 - margin
    return (lo, hi) if lo < hi else (extent / 2, extent / 2)
