"""The report's wish: a tunnel of hula hoops along a winding centre line.

Each hoop faces along the line (its normal is the line's tangent). With walls (the default)
each hoop is held in a thin wall across the hall whose square hole just clears the hoop, so
the only way from start to goal is through every hoop: the corners between hoop and hole are
narrower than the drone's margin. Without walls the hoops stand free and a planner may go round.
"""

from __future__ import annotations

import numpy as np

KIND = "hoops"
DESCRIPTION = "a tunnel of hoops along a winding line, each held in a wall (the report's hula hoops)"
DEFAULT_SIZE = (12.0, 4.0, 3.0)
OPTIONS = {"hoops": (6, "number of hoops"),
           "radius": (0.5, "hoop radius to the tube's centre line, m"),
           "thickness": (0.05, "tube diameter, m"),
           "bend": (0.6, "largest sideways offset of the tunnel from straight, m (half that vertically)"),
           "walls": (True, "hold each hoop in a wall so the path must pass through it (else free-standing)")}
HOOP = [1.0, 0.45, 0.1]
PANEL = [0.75, 0.78, 0.82]
PANEL_THICKNESS = 0.04  # m
_HOLE_GAP = 0.01  # m between a hoop and its wall's hole


def build(rng: np.random.Generator, size: np.ndarray, margin: float, hoops: int, radius: float,
          thickness: float, bend: float, walls: bool) -> dict:
    lx, ly, lz = size
    outer = radius + thickness / 2 + _HOLE_GAP
    amp = np.array([min(bend, ly / 2 - outer), min(bend / 2, lz / 2 - outer)]) * rng.uniform(-1, 1, 2)
    freq, phase = rng.choice([0.5, 1.0, 1.5], 2), rng.uniform(0, 2 * np.pi, 2)
    mid = np.array([ly / 2, lz / 2])

    def line(s):  # s in [0, 1] -> (y, z) and d(y, z)/dx
        arg = 2 * np.pi * freq * s + phase
        return mid + amp * (np.sin(arg) - np.sin(phase)), amp * 2 * np.pi * freq * np.cos(arg) / lx

    shapes, blocks = [], []
    for k in range(int(hoops)):
        s = (k + 1) / (hoops + 1)
        (y, z), slope = line(s)
        normal = np.array([1.0, *slope]) / np.linalg.norm([1.0, *slope])
        shapes.append({"type": "hoop", "name": f"hoop_{k}", "center": [s * lx, y, z], "radius": radius,
                       "thickness": thickness, "normal": normal.tolist(), "color": HOOP})
        if walls:
            half = radius * np.sqrt(1 - normal[1:] ** 2) + thickness / 2 + _HOLE_GAP  # the hoop's y, z reach
            # The hole, clipped to the bounds: a wall piece stays inside them.
            (y0, z0), (y1, z1) = np.clip((y, z) - half, 0, (ly, lz)), np.clip((y, z) + half, 0, (ly, lz))
            x = [s * lx - PANEL_THICKNESS / 2, s * lx + PANEL_THICKNESS / 2]
            pieces = ([0, y0, 0, lz], [y1, ly, 0, lz], [y0, y1, 0, z0], [y0, y1, z1, lz])
            blocks += [{"extents": [*x, *p], "color": PANEL} for p in pieces if p[0] < p[1] and p[2] < p[3]]
    (y_start, z_start), _ = line(0.0)
    (y_goal, z_goal), _ = line(1.0)
    return {"bounds": {"extents": [0, lx, 0, ly, 0, lz]}, "blocks": blocks, "shapes": shapes,
            "start": [0.6, y_start, z_start], "goal": [lx - 0.6, y_goal, z_goal]}
