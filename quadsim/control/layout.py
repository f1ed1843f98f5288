"""The flat layouts a controller reads, named once: the state MuJoCo keeps, the reference row,
and the order of the constant tuples the plain-float se3 law and mixer unpack.

Hot code reads these as plain tuples and arrays (names cost a lookup a step); everything that
packs or reads one imports its positions from here, and tests/test_sim_layer.py checks that the
kernels unpack their constants in the order named here. The log row is named in
quadsim.sim.flightlog, the termination limits in quadsim.sim.termination.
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

# The constant tuples, in the order the kernels unpack them (x y z triples in order).
SE3_CONSTANTS = ("m", "grav", "jx", "jy", "jz", "kpx", "kpy", "kpz", "kdx", "kdy", "kdz", "kix", "kiy", "kiz",
                 "krx", "kry", "krz", "kwx", "kwy", "kwz", "f_max", "dt", "integral_on")
MIXER_CONSTANTS = ("a0", "a1", "a2", "a3", "b0", "b1", "b2", "b3", "c0", "c1", "c2", "c3",
                   "d0", "d1", "d2", "d3", "lo", "hi", "u1_min", "u1_max")


def pack(names: tuple[str, ...], **values: float) -> tuple[float, ...]:
    """The constants `values` as the tuple a kernel unpacks, in the order of `names`."""
    if set(values) != set(names):
        raise ValueError(f"constants {sorted(set(values) ^ set(names))} missing or unknown")
    return tuple(float(values[n]) for n in names)
