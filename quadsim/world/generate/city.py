"""A city: box buildings of random footprint and height on a grid of lots between streets."""

from __future__ import annotations

import numpy as np

KIND = "city"
DESCRIPTION = "random box buildings on a grid of lots between streets; start and goal at opposite corners"
DEFAULT_SIZE = (12.0, 12.0, 5.0)
OPTIONS = {"lot": (2.5, "lot pitch (a building plus a street), m"),
           "street": (1.0, "street width, m"),
           "density": (0.7, "chance that a lot holds a building"),
           "height": ((1.0, 4.5), "lowest and highest building, m")}


def draws(size, lot: float, street: float, density: float, height) -> float:
    """Lots of the city, each of which may hold a building."""
    return max(float(size[0]) - street, 0.0) // lot * (max(float(size[1]) - street, 0.0) // lot)


def build(rng: np.random.Generator, size: np.ndarray, margin: float, lot: float, street: float,
          density: float, height) -> dict:
    lx, ly, lz = size
    nx, ny = int((lx - street) // lot), int((ly - street) // lot)
    top = min(height[1], lz - 0.3)
    built = [(i, j) for i in range(nx) for j in range(ny) if rng.uniform() < density]
    if not built and nx * ny:  # a city has at least one building, however sparse
        built = [(int(rng.integers(nx)), int(rng.integers(ny)))]
    blocks = []
    for i, j in built:
        x0, y0 = street + i * lot, street + j * lot
        inset = rng.uniform(0, 0.25 * (lot - street), 4)
        shade = rng.uniform(0.45, 0.75)
        blocks.append({"extents": [x0 + inset[0], x0 + lot - street - inset[1], y0 + inset[2],
                                   y0 + lot - street - inset[3], 0, rng.uniform(min(height[0], top), top)],
                       "color": [shade, shade, shade + 0.05]})
    z = min(1.0, lz / 2)
    return {"bounds": {"extents": [0, lx, 0, ly, 0, lz]}, "blocks": blocks,
            "start": [street / 2, street / 2, z], "goal": [lx - street / 2, ly - street / 2, z]}
