"""The excitation flight: one short trajectory whose log identifies every parameter quadsim fit
looks for, as a Crazyflie polynomial CSV a real vehicle uploads and flies.

Each part is there for what it identifies (quadsim.fit.identify.MANOEUVRES):

    hover            the payload (thrust over mass), the centre of mass (the static moments)
    vertical steps   induced inflow (k_z: climbs and descents), the motor lag (thrust steps)
    lateral steps    the motor lag (quick attitude changes)
    a circle         rotor drag (k_d: speed in the rotor plane), parasitic drag at its speed

Every part starts and ends at rest, so the pieces join with no jump in any derivative; the
whole fits the firmware's trajectory memory (quadsim.planning.export.CRAZYFLIE_MAX_PIECES).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.planning.minsnap import minimum_snap
from quadsim.planning.polynomial import PiecewisePolynomial

HOVER = 3.0  # s at the start
STEP_UP = 0.4  # m, the vertical steps
STEP_SIDE = 0.3  # m, the lateral steps
STEP_TIME = (1.0, 0.7)  # s to move a vertical and a lateral step
HOLD = 0.5  # s still between steps
CIRCLE_RADIUS = 0.5  # m, at least
CIRCLE_SPEED = 1.5  # m/s round the circle, between its ends
CENTRIPETAL = 4.5  # m/s^2 at most: a faster circle is a wider one
CIRCLE_POINTS = 12  # waypoints round it (pieces)
SETTLE = 1.0  # s still at the end


@dataclass(frozen=True)
class Part:
    """A part of the excitation flight: its name, when it starts and ends (s), what it identifies."""

    name: str
    start: float
    end: float
    identifies: str


PURPOSES = {"hover": "payload mass, centre of mass",
            "vertical steps": "induced inflow k_z, motor time constant",
            "lateral steps": "motor time constant",
            "circle": "rotor drag k_d (and body drag at its speed)",
            "settle": "-"}


def excitation_trajectory(origin=(0.0, 0.0, 1.0), speed: float = CIRCLE_SPEED) -> tuple[PiecewisePolynomial,
                                                                                         list[Part]]:
    """(the trajectory, its parts) from hover at `origin` (m) and back, the circle flown at
    `speed` (m/s). The vehicle must hover at `origin` when it starts."""
    origin = np.asarray(origin, dtype=float)
    pieces: list[tuple[np.ndarray, np.ndarray]] = []  # (durations, coefficients) of each rest-to-rest part
    parts: list[Part] = []
    clock = [0.0]

    def rest_to_rest(name, points, durations):
        traj = minimum_snap(origin + np.asarray(points, float), np.asarray(durations, float))
        pieces.append((traj.durations, traj.coefficients))
        clock.append(clock[-1] + traj.duration)
        if parts and parts[-1].name == name:
            parts[-1] = Part(name, parts[-1].start, clock[-1], PURPOSES[name])
        else:
            parts.append(Part(name, clock[-2], clock[-1], PURPOSES[name]))

    def hold(name, seconds):
        rest_to_rest(name, [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [seconds])

    hold("hover", HOVER)
    for axis, size, move in ((2, STEP_UP, STEP_TIME[0]), (0, STEP_SIDE, STEP_TIME[1]), (1, STEP_SIDE, STEP_TIME[1])):
        name = "vertical steps" if axis == 2 else "lateral steps"
        out = np.zeros(3)
        out[axis] = size
        rest_to_rest(name, [np.zeros(3), out], [move])
        rest_to_rest(name, [out, out], [HOLD])
        rest_to_rest(name, [out, np.zeros(3)], [move])
        rest_to_rest(name, [np.zeros(3), np.zeros(3)], [HOLD])
    radius = max(CIRCLE_RADIUS, speed * speed / CENTRIPETAL)
    angles = np.linspace(0.0, 2 * math.pi, CIRCLE_POINTS + 1)
    ring = np.column_stack([radius * (1 - np.cos(angles)), radius * np.sin(angles), np.zeros_like(angles)])
    chord = 2 * radius * math.sin(math.pi / CIRCLE_POINTS)
    durations = np.full(CIRCLE_POINTS, chord / speed)
    durations[[0, -1]] *= 2.5  # from and to rest
    rest_to_rest("circle", ring, durations)
    hold("settle", SETTLE)
    return PiecewisePolynomial(durations=np.concatenate([d for d, _ in pieces]),
                               coefficients=np.concatenate([c for _, c in pieces])), parts
