"""MuJoCo's own stepping called from compiled code, so that a whole flight (or every copy of
a vector environment) runs in one numba call with no Python between its steps.

numba calls `mj_step` through its C address in the libmujoco that the mujoco package loaded,
on the raw mjModel*/mjData* of the Python objects (`address`: the bindings' private `_address`,
the one private attribute of mujoco that quadsim reads); the addresses are arguments
of the compiled functions, never constants in them, so the machine code caches on disk like
the other kernels. The contact count (mjData.ncon), the only field of mjData a flight reads
that the Python bindings expose as no array, is read at its byte offset in the struct, found
once per process by a probe: a small model is put in five states with known contact counts,
rising and falling (so that the high-water mark maxuse_con, which equals the count after a
reset, cannot pass for it), and the one int32 slot after the solver statistics that holds
each count is the offset. When the probe finds no single slot (another MuJoCo layout), the
bindings have no `_address`, the library cannot be opened, or numba cannot compile the probe
(its internals that quadsim.sim.native_jit uses changed), `available()` is False and callers
keep the per-step loop: the same flights, slower. The compiled functions themselves are in
quadsim.sim.native_jit (which imports numba).

A MuJoCo *error* (mju_error, not a warning) inside a compiled call cannot become a Python
exception: it would abort the process. mj_step raises none for a valid model and data; its
warnings (an unstable state is reset) behave exactly as in Python.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os

import mujoco
import numpy as np

_PROBE_BODIES = 4
_SCANNED = 1024  # bytes of mjData after solver_fwdinv searched for ncon (mujoco 4.0.1: its byte 296)


def address(struct: mujoco.MjModel | mujoco.MjData) -> int | None:
    """The C address of an MjModel's mjModel or an MjData's mjData, or None where the bindings
    do not expose it (`_address` is private: a release may drop or rename it)."""
    value = getattr(struct, "_address", None)
    return value if isinstance(value, int) and value > 0 else None


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The libmujoco the mujoco package loaded (opening it again returns the same handle)."""
    folder = os.path.dirname(mujoco.__file__)
    paths = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")) + glob.glob(os.path.join(folder, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(folder, "mujoco.dll")))
    try:
        return ctypes.CDLL(paths[0]) if paths else None
    except OSError:  # not loadable by path here: the per-step loop flies instead
        return None


def _probe_model() -> mujoco.MjModel:
    """A plane and _PROBE_BODIES free boxes: lowering i of them onto the plane gives 4 i contacts
    (a corner each) in i islands, so neither the island count nor a high-water mark equals it."""
    bodies = "".join(f"<body pos='{i} 0 1'><freejoint/><geom type='box' size='0.1 0.1 0.1'/></body>"
                     for i in range(_PROBE_BODIES))
    return mujoco.MjModel.from_xml_string(
        f"<mujoco><worldbody><geom type='plane' size='10 10 0.1'/>{bodies}</worldbody></mujoco>")


@functools.cache
def ncon_offset() -> int | None:
    """The byte offset of ncon in mjData, or None when no single int32 slot matches."""
    model = _probe_model()
    data = mujoco.MjData(model)
    # The scan starts where the last field before the sizes ends (solver_fwdinv, which the
    # bindings expose as a view into the struct; the diagnostics and then ncon follow it),
    # and stays well inside the struct.
    fwdinv, at = getattr(data, "solver_fwdinv", None), address(data)
    if not isinstance(fwdinv, np.ndarray) or at is None:
        return None
    start = fwdinv.ctypes.data + fwdinv.nbytes - at
    candidates = None
    # Counts that go down as well as up, with no reset between them: mjData's high-water marks
    # (maxuse_con: 12, 12, 12, 16, 16) then differ from the count itself (12, 4, 0, 16, 8).
    for touching in ((0, 1, 2), (3,), (), (0, 1, 2, 3), (1, 3)):
        for i in range(_PROBE_BODIES):
            data.qpos[7 * i + 2] = 0.09 if i in touching else 1.0
        mujoco.mj_forward(model, data)
        if data.ncon != 4 * len(touching):
            return None
        words = np.frombuffer(ctypes.string_at(at + start, _SCANNED), dtype=np.int32)
        hits = {start + int(i) * 4 for i in np.flatnonzero(words == data.ncon)}
        candidates = hits if candidates is None else candidates & hits
    return candidates.pop() if candidates and len(candidates) == 1 else None


@functools.cache
def mj_step_address() -> int | None:
    """The C address of mj_step in the loaded libmujoco, or None without the library or the symbol."""
    function = getattr(_library(), "mj_step", None)  # ctypes raises AttributeError for a missing symbol
    return None if function is None else ctypes.cast(function, ctypes.c_void_p).value


@functools.cache
def available() -> bool:
    """Whether compiled code can step MuJoCo here: numba, mj_step's address and ncon's offset,
    and one compiled step of the probe equal to the bindings' mj_step."""
    from quadsim.sim.jit import numba_available

    if not numba_available() or mj_step_address() is None or ncon_offset() is None:
        return False
    model = _probe_model()
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    a.qpos[2] = b.qpos[2] = 0.09
    mujoco.mj_step(model, a, nstep=3)
    if address(model) is None:
        return False
    qpos = np.zeros(model.nq)
    try:
        ncon = _probe_kernel()(mj_step_address(), address(model), address(b), ncon_offset(), 3, b.qpos.ctypes.data,
                               qpos)
    except Exception:  # numba's internals moved (an import, typing or lowering error): the per-step loop flies
        return False
    return bool(ncon == a.ncon and np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)
                and np.array_equal(qpos, a.qpos))


@functools.cache
def _probe_kernel():
    from quadsim.sim import native_jit
    from quadsim.sim.jit import compile_kernel

    return compile_kernel(native_jit.probe)


@functools.cache
def flight_kernel():
    """quadsim.sim.native_jit.fly compiled, with the flight step it inlines."""
    from quadsim.sim import kernels, native_jit

    return kernels.compile_with_flight_step(native_jit.fly)
