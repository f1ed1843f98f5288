"""The simulated Crazyflie's trajectory memory with cflib's API on it (cflib.crazyflie.mem):
`cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0]` is a TrajectoryMemory whose `trajectory` list of
Poly4D pieces `write_data_sync()` writes, as lab scripts upload trajectories; the high-level
commander's define_trajectory then names pieces of it (quadsim.commander.crazyflie).
"""

from __future__ import annotations

import numpy as np

from quadsim.errors import QuadsimError
from quadsim.planning.export import CRAZYFLIE_MAX_PIECES

PIECE_BYTES = 132  # the firmware's poly4d: 4 x 8 float32 coefficients and a float32 duration


class MemoryElement:
    """cflib's memory types; the simulated Crazyflie has one memory, the trajectories'."""

    TYPE_TRAJ = 0x12


class Poly4D:
    """cflib's uncompressed trajectory piece: duration (s) and the 8 coefficients (lowest power
    first) of x, y, z (m) and yaw (rad)."""

    class Poly:
        def __init__(self, values=(0.0,) * 8):
            self.values = values

    def __init__(self, duration, x=None, y=None, z=None, yaw=None):
        self.duration = duration
        self.x, self.y, self.z, self.yaw = (p if p else self.Poly() for p in (x, y, z, yaw))

    def coefficients(self) -> np.ndarray:
        """(8, 4) coefficients of x, y, z and yaw, as the firmware stores them (float32)."""
        c = np.array([p.values for p in (self.x, self.y, self.z, self.yaw)], dtype=np.float32)
        if c.shape != (4, 8):
            raise QuadsimError(f"Poly4D: each of x, y, z and yaw needs 8 coefficients, got {c.shape[1:]}")
        return c.T.astype(float)


class TrajectoryMemory:
    """cflib's TrajectoryMemory on the simulated vehicle's memory (its `pieces`, a list of
    (duration s, (8, 4) coefficients))."""

    def __init__(self, pieces: list):
        self.id, self.type, self.size = 0, MemoryElement.TYPE_TRAJ, CRAZYFLIE_MAX_PIECES * PIECE_BYTES
        self.pieces = pieces
        self.trajectory: list[Poly4D] = []

    def write_data(self, write_finished_cb, write_failed_cb=None, start_addr: int = 0x00) -> int:
        """Write `trajectory` at byte start_addr (a whole number of pieces); the finished
        callback, or the failed one when it does not fit the memory, gets (self, start_addr).
        Returns the bytes written, as cflib's."""
        if any(not isinstance(p, Poly4D) for p in self.trajectory):
            raise QuadsimError("trajectory memory: only Poly4D pieces are simulated (not compressed ones)")
        if start_addr % PIECE_BYTES or start_addr < 0:
            raise QuadsimError(f"trajectory memory: start_addr {start_addr} must be a multiple of {PIECE_BYTES} "
                               "bytes (one Poly4D piece)")
        first = start_addr // PIECE_BYTES
        if first + len(self.trajectory) > CRAZYFLIE_MAX_PIECES:
            if write_failed_cb is not None:
                write_failed_cb(self, start_addr)
            return 0
        new = [(float(p.duration), p.coefficients()) for p in self.trajectory]
        zero = (0.0, np.zeros((8, 4)))
        self.pieces[:] = (self.pieces + [zero] * max(0, first - len(self.pieces)))[:first] + new + \
            self.pieces[first + len(new):]
        if write_finished_cb is not None:
            write_finished_cb(self, start_addr)
        return len(new) * PIECE_BYTES

    def write_data_sync(self, start_addr: int = 0x00) -> bool:
        done = []
        self.write_data(lambda *a: done.append(True), lambda *a: done.append(False), start_addr)
        return done == [True]


class Memory:
    """cflib's Memory: get_mems(type) of the simulated vehicle."""

    def __init__(self, pieces: list):
        self.trajectory_memory = TrajectoryMemory(pieces)

    def get_mems(self, type) -> tuple:
        return (self.trajectory_memory,) if type == MemoryElement.TYPE_TRAJ else ()
