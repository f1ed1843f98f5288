"""The built-in controller's flight step, in plain float arithmetic that numba compiles:
termination checks, the SE(3) law, the mixer, the motor commands and the log row, in one call.

The compiled flight loop (quadsim.sim.native_jit.fly) and the per-step kernel
(`single_kernel`) call the same `flight_step`; the python engine runs the same termination,
law and mixer functions in CPython (quadsim.sim.loop). Constants travel as one array: the
se3 constants, the mixer's, the termination limits and the integral state, sliced apart here
(quadsim.control.layout names them).
"""

from __future__ import annotations

import functools

import numpy as np

from quadsim.control.layout import MIXER_CONSTANTS, QPOS, QVEL, SE3_CONSTANTS
from quadsim.control.mixer import mix
from quadsim.control.se3 import se3_wrench
from quadsim.sim.termination import FLYING, LIMITS, termination

C_END = len(SE3_CONSTANTS)
MC_END = C_END + len(MIXER_CONSTANTS)
LIM_END = MC_END + len(LIMITS)
CONSTANTS = LIM_END + 3  # then the integral of the position error (3,), updated in place


def kernel_constants(c, mc, lim) -> np.ndarray:
    """The (CONSTANTS,) array the kernels read: se3 constants c, mixer constants mc, limits
    lim (quadsim.sim.termination.limits), and a zero integral."""
    consts = np.zeros(CONSTANTS)
    consts[0:C_END], consts[C_END:MC_END], consts[MC_END:LIM_END] = c, mc, lim
    return consts


def split_constants(consts):
    """(c, mc, lim, integral): consts' se3 constants, mixer constants, limits and integral,
    split once a compiled call. The limits as a tuple: termination stays a call (inlined, numba
    warns on its SSA), and a call on tuples updates no reference counts."""
    lim = consts[MC_END:LIM_END]
    return (consts[0:C_END], consts[C_END:MC_END],
            (lim[0], lim[1], lim[2], lim[3], lim[4], lim[5], lim[6], lim[7], lim[8], lim[9], lim[10], lim[11],
             lim[12], lim[13], lim[14]),
            consts[LIM_END:CONSTANTS])


def flight_step(c, mc, lim, integral, k, ncon, qpos, qvel, act, table, ctrl, log):
    """End the flight (return its termination code) or fly control step k on reference row
    table[k]: write the rotor thrusts to ctrl and log row k (qpos, qvel, act, u1 Mx My Mz, rotor
    commands). Termination comes first and ends every flight by k = len(table) (its k_end), so
    no row past the table is read. Rows are read and written by index: a row view would update
    a reference count twice a step (~0.1 us for the step's views)."""
    q = (qpos[0], qpos[1], qpos[2], qpos[3], qpos[4], qpos[5], qpos[6])
    v = (qvel[0], qvel[1], qvel[2], qvel[3], qvel[4], qvel[5])
    code = termination(lim, k, ncon, q, v)
    if code != FLYING:
        return code
    ref = (table[k, 0], table[k, 1], table[k, 2], table[k, 3], table[k, 4], table[k, 5], table[k, 6], table[k, 7],
           table[k, 8], table[k, 9], table[k, 10], table[k, 11], table[k, 12], table[k, 13], table[k, 14],
           table[k, 15], table[k, 16])
    u1, mx, my, mz = se3_wrench(c, integral, q, v, ref)
    f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
    ctrl[0] = f1
    ctrl[1] = f2
    ctrl[2] = f3
    ctrl[3] = f4
    for i in range(QPOS):
        log[k, i] = q[i]
    for i in range(QVEL):
        log[k, QPOS + i] = v[i]
    j = QPOS + QVEL
    for i in range(act.shape[0]):
        log[k, j + i] = act[i]
    j += act.shape[0]
    log[k, j] = u1
    log[k, j + 1] = mx
    log[k, j + 2] = my
    log[k, j + 3] = mz
    log[k, j + 4] = f1
    log[k, j + 5] = f2
    log[k, j + 6] = f3
    log[k, j + 7] = f4
    return FLYING


# The functions of inlined_functions() that take arrays, inlined into their callers
# (quadsim.sim.jit.register_inlined); the rest are float-only calls.
INLINED = (split_constants, flight_step, se3_wrench, mix)


def inlined_functions() -> tuple:
    """flight_step and every function it calls: compiled into the kernels (INLINED inlined),
    and digested into their cache folder."""
    from quadsim.control import mixer, rotation
    from quadsim.sim import termination as term

    return (*INLINED, rotation.matrix_from_quaternion, mixer._headroom, mixer._room, term.termination)


def compile_with_flight_step(fn):
    """fn compiled by quadsim.sim.jit.compile_kernel with inlined_functions() compiled in."""
    from quadsim.sim.jit import compile_kernel, register_inlined

    register_inlined(inlined_functions(), inline=INLINED)
    return compile_kernel(fn, inlined_functions())


def single(consts, k, ncon, qpos, qvel, act, table, ctrl, log):
    """flight_step at step k: the per-step engine, where quadsim.sim.native is not available."""
    c, mc, lim, integral = split_constants(consts)
    return flight_step(c, mc, lim, integral, k, ncon, qpos, qvel, act, table, ctrl, log)


@functools.cache
def single_kernel():
    """single compiled: kernel(consts, k, ncon, qpos, qvel, act, table, ctrl, log) -> code."""
    return compile_with_flight_step(single)
