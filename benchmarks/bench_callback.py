"""Prototype, measured: quadsim's numba flight kernel run inside MuJoCo's own stepping (issue 17).

    python benchmarks/bench_callback.py              # 10 s circle, least and median of 9

The built-in se3's flight kernel (quadsim.sim.kernels.single_kernel: termination, control
law, mixer, log row) called from a numba cfunc installed as MuJoCo's control callback
(`mujoco.set_mjcb_control(cfunc.ctypes)`), the flight flown by `mj_step(nstep=500)` calls,
against the per-step loop of Simulator._fly_numba (one kernel call and one mj_step a step),
and a bare `mj_step(nstep)` call as the floor; prints whether the two logs are bit-identical.
Not used by quadsim: the prototype bakes this flight's array addresses into the callback,
passes ncon = 0 (the open world has no contacts), and lets MuJoCo step past the step where
termination fired (it stops acting); benchmarks/README.md lists what the library needs.
"""
import math
import os
import time

import mujoco
import numpy as np
from numba import carray, cfunc, types
from numba.extending import intrinsic
from quadsim.control.se3 import controller_constants
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.sim.kernels import kernel_constants, single_kernel
from quadsim.trajectory import Circle


def _pointer(to):
    """An intrinsic: an int64 address as a pointer to `to`, for numba.carray."""

    def make(typingctx, addr):
        sig = types.CPointer(to)(types.int64)
        return sig, lambda context, builder, sig, args: builder.inttoptr(args[0], context.get_value_type(sig.return_type))

    return intrinsic(make)


f64p, i64p = _pointer(types.float64), _pointer(types.int64)


def least_and_median(fn, repeats: int, steps: int) -> str:
    ts = []
    for _ in range(repeats):
        c = time.process_time()
        fn()
        ts.append(time.process_time() - c)
    return f"least CPU {min(ts) / steps * 1e6:.2f} us a step, median {sorted(ts)[len(ts) // 2] / steps * 1e6:.2f}"


def main(repeats: int = 9) -> None:
    os.sched_setaffinity(0, {0})
    circle = Circle((0.0, 0.0, 1.5), 1.0, 1.5, laps=10 * 1.5 / (2 * math.pi))
    sim = Simulator(open_world(), SimConfig(engine="numba"))
    model = sim.model
    _, table = sim.reference_table(circle)
    lim = sim.limits(table, circle, True)
    kernel = single_kernel()

    def setup():
        data = mujoco.MjData(model)
        sim.start_hovering(model, data, table)
        consts = kernel_constants(controller_constants(sim.vehicle, sim.config.gains, sim.config.control_dt),
                                  sim.mixer.constants, lim)
        return data, consts, np.empty((len(table), sim.row.columns))

    def per_step():  # Simulator._fly_numba's loop
        data, consts, log = setup()
        for k in range(len(table) + 1):
            code = kernel(consts, k, data.ncon, data.qpos, data.qvel, data.act, table, data.ctrl, log)
            if code:
                return k, code, log
            mujoco.mj_step(model, data)

    data, consts, log = setup()  # the callback's arrays: their addresses are baked into its code
    ctx = np.zeros(2, dtype=np.int64)  # the step reached, the termination code
    qa, va, aa, ca = (a.ctypes.data for a in (data.qpos, data.qvel, data.act, data.ctrl))
    ka, ta, la, xa = (a.ctypes.data for a in (consts, table, log, ctx))
    nq, nv, na, nc, rows, tcols, lcols = model.nq, model.nv, model.na, len(consts), *table.shape, log.shape[1]

    @cfunc(types.void(types.voidptr, types.voidptr))
    def control(m, d):
        c = carray(i64p(xa), 2)
        if c[1] != 0:
            return
        k = c[0]
        code = kernel(carray(f64p(ka), nc), k, 0, carray(f64p(qa), nq), carray(f64p(va), nv), carray(f64p(aa), na),
                      carray(f64p(ta), (rows, tcols)), carray(f64p(ca), 4), carray(f64p(la), (rows, lcols)))
        if code:
            c[1] = code
        else:
            c[0] = k + 1

    def in_mujoco():
        d0, c0, _ = setup()
        mujoco.mj_copyData(data, model, d0)
        consts[:] = c0
        ctx[:] = 0
        mujoco.set_mjcb_control(control.ctypes)
        try:
            while ctx[1] == 0:
                mujoco.mj_step(model, data, nstep=500)
        finally:
            mujoco.set_mjcb_control(None)
        return int(ctx[0]), int(ctx[1]), log

    def bare():
        d = mujoco.MjData(model)
        sim.start_hovering(model, d, table)
        mujoco.mj_step(model, d, nstep=k1)

    k1, code1, log1 = per_step()
    k2, code2, log2 = in_mujoco()
    print(f"per-step loop: {k1} steps, code {code1}; in mj_step's callback: {k2} steps, code {code2}; logs "
          f"bit-identical: {k1 == k2 and np.array_equal(log1[:k1], log2[:k2])}")
    print(f"{'per-step loop':28s} {least_and_median(per_step, repeats, k1)}")
    print(f"{'callback, nstep=500 calls':28s} {least_and_median(in_mujoco, repeats, k1)}")
    print(f"{'bare mj_step(nstep) floor':28s} {least_and_median(bare, repeats, k1)}")


if __name__ == "__main__":
    main()
