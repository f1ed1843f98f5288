"""The environments' control step for the CTBR and rotor-thrust levels, compiled with numba
(the `fast` extra): every copy's rotor thrusts in one call, and every copy's termination
check in another, around the physics' rollout call.

They run the loop's own plain-float functions (quadsim.control.mixer.mix,
quadsim.sim.termination.termination); the body-rate law is written here a second time in
plain floats (quadsim.control.inner.InnerLoops holds it as a method), and
tests/test_envs.py checks the two give the same thrusts on random states and commands.
"""

from __future__ import annotations

import functools

import numpy as np

from quadsim.control.mixer import mix, mixer_constants
from quadsim.sim.termination import termination

CTBR_LEVEL, ROTORS_LEVEL = 0, 1


def rate_moments(jx, jy, jz, kwx, kwy, kwz, wx, wy, wz, px, py, pz):
    """M = J (-K_w (w - w_cmd)) + w x J w (body N m), as InnerLoops for a CTBR command."""
    hx, hy, hz = jx * wx, jy * wy, jz * wz
    return (jx * (-kwx * (wx - px)) + (wy * hz - wz * hy),
            jy * (-kwy * (wy - py)) + (wz * hx - wx * hz),
            jz * (-kwz * (wz - pz)) + (wx * hy - wy * hx))


def kernel_constants(vehicle, gains) -> np.ndarray:
    """The mixer's constants (20), the inertia (3, kg m^2) and K_w (3, 1/s): what
    quadsim.control.actuation.Actuation(vehicle, gains) flies CTBR and rotor commands with."""
    return np.array([*mixer_constants(vehicle), *map(float, vehicle.inertia), *map(float, gains.k_rate)])


def actuate(level, consts, commands, alive, state, ctrl):
    """ctrl[j] = the rotor thrusts of copy alive[j]'s scaled command (quadsim.envs.actions)."""
    mc = consts[0:20]
    lo, hi = mc[16], mc[17]
    jx, jy, jz, kwx, kwy, kwz = consts[20], consts[21], consts[22], consts[23], consts[24], consts[25]
    for j in range(alive.shape[0]):
        i = alive[j]
        c = commands[i]
        if level == CTBR_LEVEL:
            mx, my, mz = rate_moments(jx, jy, jz, kwx, kwy, kwz, state[i, 11], state[i, 12], state[i, 13],
                                      c[1], c[2], c[3])
            f1, f2, f3, f4 = mix(mc, c[0], mx, my, mz)
        else:
            f1, f2, f3, f4 = (min(max(c[0], lo), hi), min(max(c[1], lo), hi), min(max(c[2], lo), hi),
                              min(max(c[3], lo), hi))
        ctrl[j, 0] = f1
        ctrl[j, 1] = f2
        ctrl[j, 2] = f3
        ctrl[j, 3] = f4


def terminate(lim, alive, contacts, state, codes):
    """codes[j] = termination(lim, 0, ...) of copy alive[j] (quadsim.sim.termination)."""
    for j in range(alive.shape[0]):
        i = alive[j]
        codes[j] = termination(lim, 0, contacts[i], state[i, 1:8], state[i, 8:14])


@functools.cache
def kernels():
    """(actuate, terminate) compiled."""
    from numba.extending import register_jitable

    from quadsim.control import mixer
    from quadsim.jit import compile_kernel
    from quadsim.sim import termination as term

    inlined = (rate_moments, mix, mixer._headroom, mixer._room, term.termination)
    for fn in inlined:
        register_jitable(fn)
    return compile_kernel(actuate, inlined), compile_kernel(terminate, inlined)
