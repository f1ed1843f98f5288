"""The built-in controller's flight step, in plain float arithmetic that numba compiles:
termination checks, the SE(3) law, the mixer, the motor commands and the log row, in one call.

The compiled flight loop (quadsim.sim.native_jit.fly) and the per-step kernel
(`single_kernel`) call the same `flight_step`; the python engine runs the same termination,
law and mixer functions in CPython (quadsim.sim.loop). Constants travel as one array: the
se3 constants, the mixer's, the termination limits and the integral state, sliced apart here
(quadsim.layout names them).
"""

from __future__ import annotations

import functools

import numpy as np

from quadsim.control.mixer import mix
from quadsim.control.se3 import se3_wrench
from quadsim.jit import inline_when_compiled
from quadsim.layout import LIMITS, MIXER_CONSTANTS, QPOS, QVEL, SE3_CONSTANTS
from quadsim.sim.termination import FLYING, termination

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


@inline_when_compiled
def flight_step(consts, k, ncon, qpos, qvel, act, ref, ctrl, row):
    """End the flight (return its termination code) or fly control step k: write the rotor
    thrusts to ctrl and the log row (qpos, qvel, act, u1 Mx My Mz, rotor commands) to row."""
    code = termination(consts[MC_END:LIM_END], k, ncon, qpos, qvel)
    if code != FLYING:
        return code
    u1, mx, my, mz = se3_wrench(consts[0:C_END], consts[LIM_END:CONSTANTS], qpos, qvel, ref)
    f1, f2, f3, f4 = mix(consts[C_END:MC_END], u1, mx, my, mz)
    ctrl[0] = f1
    ctrl[1] = f2
    ctrl[2] = f3
    ctrl[3] = f4
    for i in range(QPOS):
        row[i] = qpos[i]
    for i in range(QVEL):
        row[QPOS + i] = qvel[i]
    j = QPOS + QVEL
    for i in range(act.shape[0]):
        row[j + i] = act[i]
    j += act.shape[0]
    row[j] = u1
    row[j + 1] = mx
    row[j + 2] = my
    row[j + 3] = mz
    row[j + 4] = f1
    row[j + 5] = f2
    row[j + 6] = f3
    row[j + 7] = f4
    return FLYING


def inlined_functions() -> tuple:
    """flight_step and every function it calls: compiled into the kernels (those marked
    quadsim.jit.inline_when_compiled inlined), and digested into their cache folder."""
    from quadsim.control import mixer
    from quadsim.sim import termination as term

    return (flight_step, se3_wrench, mix, mixer._headroom, mixer._room, term.termination)


def compile_with_flight_step(fn):
    """fn compiled by quadsim.jit.compile_kernel with inlined_functions() compiled in."""
    from quadsim.jit import compile_kernel, register_inlined

    register_inlined(inlined_functions())
    return compile_kernel(fn, inlined_functions())


def single(consts, k, ncon, qpos, qvel, act, table, ctrl, log):
    """flight_step on reference row table[k] and log row log[k] (the table needs no row k
    once the flight ends): the per-step engine, where quadsim.sim.native is not available."""
    if k >= table.shape[0]:  # the end of the reference: termination ends the flight
        return termination(consts[MC_END:LIM_END], k, ncon, qpos, qvel)
    return flight_step(consts, k, ncon, qpos, qvel, act, table[k], ctrl, log[k])


@functools.cache
def single_kernel():
    """single compiled: kernel(consts, k, ncon, qpos, qvel, act, table, ctrl, log) -> code."""
    return compile_with_flight_step(single)
