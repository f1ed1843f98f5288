"""A forest: vertical trunks (cylinders) scattered at a density between a start and a goal."""

from __future__ import annotations

import numpy as np

KIND = "forest"
DESCRIPTION = "trunks (vertical cylinders) scattered at a density; start and goal at opposite ends"
DEFAULT_SIZE = (10.0, 8.0, 3.0)
OPTIONS = {"density": (0.15, "trunks per square metre of floor"),
           "radius": ((0.08, 0.25), "smallest and largest trunk radius, m")}
BARK = [0.45, 0.32, 0.2]
_KEEP_CLEAR = 0.3  # m of bare ground kept around the start and the goal, beyond the margin
_EXTRA_DRAWS = 100  # a forest whose every trunk fell by the start or goal draws on until one stands


def draws(size, density: float, radius) -> float:
    """Trunks the forest draws."""
    return density * float(size[0]) * float(size[1])


def build(rng: np.random.Generator, size: np.ndarray, margin: float, density: float, radius) -> dict:
    lx, ly, lz = size
    z = min(1.0, lz / 2)
    start, goal = np.array([0.6, ly / 2, z]), np.array([lx - 0.6, ly / 2, z])
    trunks = []
    draws = int(round(density * lx * ly))
    for i in range(draws + _EXTRA_DRAWS):
        if i >= draws and (trunks or not draws):  # draws past the count only for a forest left empty
            break
        r = rng.uniform(*radius)
        c = rng.uniform([0.0, 0.0], [lx, ly])
        if min(np.hypot(*(c - start[:2])), np.hypot(*(c - goal[:2]))) > r + margin + _KEEP_CLEAR:
            trunks.append({"type": "cylinder", "name": f"trunk_{len(trunks)}", "center": [*c, lz / 2],
                           "radius": r, "height": lz, "color": BARK})
    return {"bounds": {"extents": [0, lx, 0, ly, 0, lz]}, "shapes": trunks,
            "start": start.tolist(), "goal": goal.tolist()}
