"""The compiled side of quadsim.sim.native: numba intrinsics that call MuJoCo's C functions by
address and read mjData fields, and the functions built on them. Module-level on purpose:
numba's disk cache keys a function by its source and globals, and these need both stable.

Imported only where numba is installed (quadsim.sim.native.available() says so).
"""

from __future__ import annotations

from llvmlite import ir
from numba import carray, types
from numba.core import cgutils
from numba.extending import intrinsic

from quadsim.sim.kernels import flight_step, split_constants
from quadsim.sim.termination import FLYING

_BYTE_POINTER = ir.IntType(8).as_pointer()


@intrinsic
def call_step(typingctx, fn, model, data):
    """call_step(fn, model, data): the C function void fn(const mjModel*, mjData*) at address
    fn (mj_step's), on the model and data at those addresses (all int64)."""

    def codegen(context, builder, signature, args):
        function_type = ir.FunctionType(ir.VoidType(), [_BYTE_POINTER, _BYTE_POINTER])
        function = builder.inttoptr(args[0], function_type.as_pointer())
        builder.call(function, [builder.inttoptr(args[1], _BYTE_POINTER), builder.inttoptr(args[2], _BYTE_POINTER)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def read_int32(typingctx, address):
    """The int32 at an int64 address (ncon: data + quadsim.sim.native.ncon_offset())."""

    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))

    return types.int32(types.int64), codegen


def probe(fn, model, data, ncon_at, n, qpos_at, qpos):
    """n steps of `data` by the mj_step at fn, then data's qpos (at address qpos_at) copied
    into the array qpos; returns ncon afterwards. It uses every intrinsic of this module, so
    that native.available() learns whether numba still compiles them."""
    out = unowned(qpos)
    for _ in range(n):
        call_step(fn, model, data)
    source = carray(doubles(qpos_at), out.shape[0])
    for k in range(out.shape[0]):
        out[k] = source[k]
    return read_int32(data + ncon_at)


@intrinsic
def unowned(typingctx, a):
    """The array a as a view that holds no reference (a null meminfo): numba then updates no
    reference count (an atomic add, ~10 ns) where inlined code binds or drops it, several times
    a control step. Valid while a is: only for arguments of the compiled call (the caller holds
    them), and the view and its slices never escape the call (not returned, not stored)."""
    if not isinstance(a, types.Array):
        return None

    def codegen(context, builder, signature, args):
        view = context.make_array(signature.args[0])(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return a(a), codegen


def fly(fn, model, data, ncon_at, substeps, consts, qpos, qvel, act, table, ctrl, log, k0, k1, at):
    """Control steps k0 <= k < k1 of a built-in se3 flight (quadsim.sim.kernels.flight_step on
    reference row table[k], log row log[k]), each followed by `substeps` mj_steps of `data`;
    qpos, qvel, act and ctrl are `data`'s own arrays. at[0] is kept equal to the rows written.
    Returns the termination code (FLYING: step k1 is reached and the flight goes on)."""
    consts, qpos, qvel, act = unowned(consts), unowned(qpos), unowned(qvel), unowned(act)
    table, ctrl, log = unowned(table), unowned(ctrl), unowned(log)
    c, mc, lim, integral = split_constants(consts)  # once a call, not once a step as kernels.single
    for k in range(k0, k1):
        code = flight_step(c, mc, lim, integral, k, read_int32(data + ncon_at), qpos, qvel, act, table, ctrl, log)
        if code != FLYING:
            return code
        at[0] = k + 1
        for _ in range(substeps):
            call_step(fn, model, data)
    return FLYING


@intrinsic
def doubles(typingctx, address):
    """The float64 pointer at an int64 address, for numba.carray(doubles(a), n): a view of an
    mjData array (data.qpos.ctypes.data, ...) in compiled code."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())

    return types.CPointer(types.float64)(types.int64), codegen
