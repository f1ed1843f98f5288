"""The environments' agent step as one compiled call over every copy (numba, quadsim.sim.native):
each copy's control steps (its action through quadsim.envs.kernel.rotor_thrusts, the profile's
drag as xfrc_applied, MuJoCo's mj_step by its C address on the copy's model, the termination
check on the step's contact count), then its reward and observation. Python is left only the
auto-reset and the infos. Built when quadsim.sim.native.available() (quadsim.envs.core runs
the same steps in CPython otherwise).

A copy's state row (mjSTATE_FULLPHYSICS) is the state of record: it is copied into one mjData
shared by all the copies before each copy's step and back after every physics step, as
mujoco.rollout does (one mjData a copy measured 2x slower at 256 copies: the caches cannot
hold 256 of them). With warm starts off (quadsim.envs.core), mj_step depends on nothing else
in mjData, so this is the CPython step's transition, bit for bit.
"""

from __future__ import annotations

import functools

from numba import carray

from quadsim.envs.kernel import ACT, aero_force, finish, observe, rotor_thrusts
from quadsim.sim.native_jit import call_step, doubles, read_int32, unowned
from quadsim.sim.termination import termination

# The shared mjData's addresses (an int64 array): the struct, qpos, qvel, act, ctrl and the body's xfrc_applied.
DATA_AT, QPOS_AT, QVEL_AT, ACT_AT, CTRL_AT, XFRC_AT = range(6)


def env_step(fn, ncon_at, models, ptrs, level, c, actions, gain, offset, alive, repeat, substeps,
             timestep, lim, state, pre, rotor_scale, drag_on, drag, wind, ended_at, codes, reward, done,
             task, weights, last_action, goals, n_goals, goal_index, goal, steps, matrix, noise,
             occupied, origin, resolution, shape, radius, offsets, out, scratch):
    """One agent step of the copies `alive`: fills codes (termination, 0 flying), ended_at
    (the control step a copy ended), reward, done (last goal reached) and out (observations).
    scratch: a (2, 4) array for the clipped action and the command. Every array is used as
    an unowned view (quadsim.sim.native_jit.unowned): the caller holds them for the call."""
    models, ptrs, c, actions, gain, offset = (unowned(models), unowned(ptrs), unowned(c), unowned(actions),
                                              unowned(gain), unowned(offset))
    alive, lim, state, pre, rotor_scale = unowned(alive), unowned(lim), unowned(state), unowned(pre), unowned(rotor_scale)
    drag, wind, ended_at, codes, reward = unowned(drag), unowned(wind), unowned(ended_at), unowned(codes), unowned(reward)
    done, task, weights, last_action = unowned(done), unowned(task), unowned(weights), unowned(last_action)
    goals, n_goals, goal_index, goal, steps = (unowned(goals), unowned(n_goals), unowned(goal_index), unowned(goal),
                                               unowned(steps))
    noise, occupied, origin, resolution = unowned(noise), unowned(occupied), unowned(origin), unowned(resolution)
    shape, offsets, out, scratch = unowned(shape), unowned(offsets), unowned(out), unowned(scratch)
    readout = (occupied, origin, resolution, shape, radius, offsets)
    a, cmd = scratch[0], scratch[1]
    nstate = state.shape[1]
    data, ncon = ptrs[DATA_AT], ptrs[DATA_AT] + ncon_at
    qpos, qvel = carray(doubles(ptrs[QPOS_AT]), 7), carray(doubles(ptrs[QVEL_AT]), 6)
    act, ctrl = carray(doubles(ptrs[ACT_AT]), 4), carray(doubles(ptrs[CTRL_AT]), 4)
    xfrc = carray(doubles(ptrs[XFRC_AT]), 6)
    for j in range(alive.shape[0]):
        i = alive[j]
        s = state[i]
        for k in range(4):
            a[k] = min(max(actions[i, k], -1.0), 1.0)
            cmd[k] = (a[k] + offset[k]) * gain[k]
        # Element by element: a slice assignment between arrays that may overlap copies
        # through a temporary (an allocation a physics step).
        for k in range(7):
            qpos[k] = s[1 + k]
        for k in range(6):
            qvel[k] = s[8 + k]
        for k in range(4):
            act[k] = s[ACT + k]
        code = 0
        for r in range(repeat):
            f = rotor_thrusts(level, c, cmd, s)
            for k in range(4):
                ctrl[k] = f[k] * rotor_scale[i, k]
            for _ in range(substeps):
                if drag_on:
                    xfrc[:] = aero_force(c, drag[i], wind[i, min(steps[i] * repeat + r, wind.shape[1] - 1)], s)
                for k in range(nstate):
                    pre[i, k] = s[k]
                call_step(fn, models[i], data)
                s[0] += timestep
                for k in range(7):
                    s[1 + k] = qpos[k]
                for k in range(6):
                    s[8 + k] = qvel[k]
                for k in range(4):
                    s[ACT + k] = act[k]
            code = termination(lim, 0, read_int32(ncon), s[1:8], s[8:14])
            if code:
                ended_at[i] = steps[i] * repeat + r + 1
                break
        codes[i] = code
        reward[i], done[i] = finish(i, code != 0, task, weights, s, a, last_action, goals, n_goals, goal_index,
                                    goal, steps, matrix, noise, readout, out)


def observe_rows(rows, state, goal, last_action, matrix, noise, steps, occupied, origin, resolution, shape,
                 radius, offsets, out):
    """out[i] = the observation of copy i for i in rows (after a reset)."""
    readout = (occupied, origin, resolution, shape, radius, offsets)
    for j in range(rows.shape[0]):
        i = rows[j]
        observe(i, state[i], goal, last_action, matrix, noise, steps[i], readout, out)


@functools.cache
def kernels():
    """(env_step, observe_rows) compiled."""
    from quadsim.control import inner, mixer, rotation
    from quadsim.envs import kernel
    from quadsim.physics import aero
    from quadsim.sim import native_jit
    from quadsim.sim import termination as term
    from quadsim.sim.jit import compile_kernel, register_inlined

    inlined = (kernel.inner_moments, kernel.rotor_thrusts, kernel.aero_force, kernel.finish, kernel.observe,
               inner.attitude_error, rotation.matrix_from_quaternion, rotation.unit_quaternion,
               rotation.quaternion_from_euler, aero.aero_wrench,
               mixer.mix, mixer._headroom, mixer._room, term.termination)
    register_inlined(inlined, inline=(mixer.mix,))
    # native_jit's intrinsics live in another file than the kernels: digested with them, an
    # edit there compiles afresh (numba's own cache watches the kernel's file only).
    digested = (*inlined, native_jit.call_step, native_jit.doubles, native_jit.read_int32, native_jit.unowned)
    return compile_kernel(env_step, digested), compile_kernel(observe_rows, digested)
