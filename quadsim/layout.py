"""Every flat layout the loop shares, named once: the state MuJoCo keeps, the reference row,
the log row, and the order of the constant tuples the plain-float kernels unpack.

Hot code reads these as plain tuples and arrays (names cost a lookup a step); everything that
packs or reads one imports its positions from here, and tests/test_layout.py checks that the
kernels unpack their constants in the order named here.
"""

from __future__ import annotations

# MuJoCo's free joint: qpos = position (3, world m), quaternion (4, w x y z, body to world);
# qvel = velocity (3, world m/s), angular velocity (3, body rad/s).
QPOS, QVEL = 7, 6
POSITION, QUATERNION = slice(0, 3), slice(3, 7)
VELOCITY, ANGULAR_VELOCITY = slice(0, 3), slice(3, 6)

# A reference row: the trajectory at one control step (world frame, SI).
REF_POSITION, REF_VELOCITY, REF_ACCELERATION = slice(0, 3), slice(3, 6), slice(6, 9)
REF_JERK, REF_SNAP = slice(9, 12), slice(12, 15)
REF_YAW, REF_YAW_RATE = 15, 16
REF_COLUMNS = 17

# The command part of a log row: collective thrust u1 (N), body moments (N m), then the
# thrust sent to each rotor (N).
COMMAND = ("thrust", "mx", "my", "mz")


class LogRow:
    """Column positions of one log row for a vehicle with `nu` rotors: qpos, qvel, the
    rotors' delivered thrusts (MuJoCo's act), the command (COMMAND), the rotor commands."""

    def __init__(self, nu: int):
        self.nu = nu
        self.qpos = slice(0, QPOS)
        self.qvel = slice(QPOS, QPOS + QVEL)
        self.act = slice(QPOS + QVEL, QPOS + QVEL + nu)
        start = self.act.stop
        self.command = slice(start, start + len(COMMAND))
        self.rotor_commands = slice(self.command.stop, self.command.stop + nu)
        self.columns = self.rotor_commands.stop
        self.state = slice(0, self.act.stop)  # qpos, qvel, act: what is copied from MuJoCo


# The constant tuples, in the order the kernels unpack them (x y z triples in order).
SE3_CONSTANTS = ("m", "grav", "jx", "jy", "jz", "kpx", "kpy", "kpz", "kdx", "kdy", "kdz", "kix", "kiy", "kiz",
                 "krx", "kry", "krz", "kwx", "kwy", "kwz", "f_max", "dt", "integral_on")
MIXER_CONSTANTS = ("a0", "a1", "a2", "a3", "b0", "b1", "b2", "b3", "c0", "c1", "c2", "c3",
                   "d0", "d1", "d2", "d3", "lo", "hi", "u1_min", "u1_max")
LIMITS = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi", "v2max", "w2max", "gx", "gy", "gz", "tol2", "slow2",
          "k_goal", "k_end")


def pack(names: tuple[str, ...], **values: float) -> tuple[float, ...]:
    """The constants `values` as the tuple a kernel unpacks, in the order of `names`."""
    if set(values) != set(names):
        raise ValueError(f"constants {sorted(set(values) ^ set(names))} missing or unknown")
    return tuple(float(values[n]) for n in names)
