"""Crazyflie polynomial trajectory CSV (uav_trajectories / crazyswarm format), write and read.

One row per piece: `Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7`, the
duration in seconds and, per axis, coefficients in ascending powers of the seconds since the
piece began (metres, radians). crazyswarm's `uav_trajectory.Trajectory.loadcsv` reads it and
`uploadTrajectory` sends it to the firmware's high-level commander, whose trajectory memory
(4 KiB) holds at most `CRAZYFLIE_MAX_PIECES` pieces.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from quadsim.atomic import FileKind, open_input
from quadsim.errors import QuadsimError
from quadsim.planning.polynomial import N_COEFFS, PiecewisePolynomial

AXES = ("x", "y", "z", "yaw")
HEADER = ",".join(["Duration"] + [f"{a}^{k}" for a in AXES for k in range(N_COEFFS)])
CRAZYFLIE_MAX_PIECES = 31  # firmware: 4096 bytes / 132 bytes per poly4d piece
CRAZYFLIE_CSV = FileKind("a Crazyflie trajectory CSV", magic=HEADER.encode())  # what --export replaces


def crazyflie_csv(trajectory: PiecewisePolynomial) -> str:
    """The CSV text of `trajectory`, with round-trip (17 significant digit) precision."""
    rows = np.column_stack([trajectory.durations,
                            trajectory.coefficients.transpose(0, 2, 1).reshape(trajectory.pieces, -1)])
    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", fmt="%.17g", header=HEADER, comments="")
    return buf.getvalue()


def load_crazyflie_csv(path: str | Path) -> PiecewisePolynomial:
    """Read a Crazyflie CSV back into a trajectory. Raises QuadsimError naming the file and
    what is wrong (missing file, wrong column count, non-positive duration)."""
    path = Path(path)
    try:
        with open_input(path) as f:
            text = f.read().decode()
    except (OSError, UnicodeDecodeError) as e:
        raise QuadsimError(f"{path}: cannot read the trajectory CSV ({e})") from None
    lines = text.splitlines()
    if not lines or lines[0].replace(" ", "") != HEADER:
        raise QuadsimError(f"{path}: the first line must be the header '{HEADER}'")
    try:
        rows = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)
    except ValueError as e:
        raise QuadsimError(f"{path}: not a table of numbers ({e})") from None
    width = 1 + len(AXES) * N_COEFFS
    if rows.shape[0] == 0 or rows.shape[1] != width:
        raise QuadsimError(f"{path}: expected rows of {width} numbers, got shape {rows.shape}")
    if not np.all(np.isfinite(rows)) or np.any(rows[:, 0] <= 0):
        raise QuadsimError(f"{path}: durations must be positive and all numbers finite")
    coefficients = rows[:, 1:].reshape(len(rows), len(AXES), N_COEFFS).transpose(0, 2, 1)
    return PiecewisePolynomial(durations=rows[:, 0].copy(), coefficients=coefficients.copy())
