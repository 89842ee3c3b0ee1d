"""MuJoCo's own C functions for the compiled RK4 kernel (ctypes, called from numba).

The simulation's RK4 driver (engine.py) runs its four stages in one numba kernel; the kernel
calls the same MuJoCo functions as the Python bindings do (``mj_forwardSkip``,
``mj_integratePos``, ``mj_rnePostConstraint``), from the ``libmujoco`` the bindings load, on
the model and data of the bindings' objects (``MjModel._address``, ``MjData._address``).
The kernel gets the functions' addresses as plain integers and calls them through the small
numba intrinsics below (``call_*``): a ctypes function object as an argument costs ~1 us of
Python typing per call and per function (two or more make numba's dispatcher fall back to
its slow path: 0.2 ms per call, measured), and one as a global keeps the kernel from being
cached on disk.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


def _library() -> ctypes.CDLL:
    here = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        hits = sorted(glob.glob(os.path.join(here, pattern)))
        if hits:
            return ctypes.CDLL(hits[0])
    raise ImportError(f"coaster-mj: MuJoCo's shared library not found beside the bindings in {here}")


def _address(lib, name) -> int:
    return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)


_LIB = _library()
if mujoco.mj_version() != _LIB.mj_version():       # the very library the bindings use
    raise ImportError(f"coaster-mj: libmujoco {_LIB.mj_version()} differs from the bindings' {mujoco.mj_version()}")
FORWARD_SKIP = _address(_LIB, "mj_forwardSkip")             # void (m, d, int skipstage, int skipsensor)
INTEGRATE_POS = _address(_LIB, "mj_integratePos")           # void (m, double* qpos, double* qvel, double dt)
RNE_POST_CONSTRAINT = _address(_LIB, "mj_rnePostConstraint")  # void (m, d)
STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)
STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)

_VP = ir.IntType(8).as_pointer()


@intrinsic
def call_md(typingctx, fn, m, d):
    """fn(m, d) for a C function void (void*, void*) at address fn."""
    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.VoidType(), [_VP, _VP])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], _VP), builder.inttoptr(args[2], _VP)])
        return context.get_dummy_value()
    return types.void(fn, m, d), codegen


@intrinsic
def call_mdii(typingctx, fn, m, d, i, j):
    """fn(m, d, i, j) for a C function void (void*, void*, int, int) at address fn."""
    def codegen(context, builder, sig, args):
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [_VP, _VP, i32, i32])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], _VP), builder.inttoptr(args[2], _VP),
                         builder.trunc(context.cast(builder, args[3], sig.args[3], types.int64), i32),
                         builder.trunc(context.cast(builder, args[4], sig.args[4], types.int64), i32)])
        return context.get_dummy_value()
    return types.void(fn, m, d, i, j), codegen


@intrinsic
def call_mppd(typingctx, fn, m, p, q, x):
    """fn(m, p, q, x) for a C function void (void*, double*, double*, double) at address fn."""
    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.VoidType(), [_VP, _VP, _VP, ir.DoubleType()])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], _VP), builder.inttoptr(args[2], _VP),
                         builder.inttoptr(args[3], _VP), context.cast(builder, args[4], sig.args[4], types.float64)])
        return context.get_dummy_value()
    return types.void(fn, m, p, q, x), codegen


FWD_POSITION = _address(_LIB, "mj_fwdPosition")             # void (m, d)
FWD_VELOCITY = _address(_LIB, "mj_fwdVelocity")             # void (m, d)
ENERGY_POS = _address(_LIB, "mj_energyPos")                 # void (m, d)
ENERGY_VEL = _address(_LIB, "mj_energyVel")                 # void (m, d)
WARNING_NAMES = tuple(mujoco.mjtWarning(i).name for i in range(len(mujoco.MjData(mujoco.MjModel.from_xml_string(
    "<mujoco/>")).warning.number)))


def data_views(d: mujoco.MjData) -> dict:
    """numpy views of mjData's header scalars the compiled loop reads and writes in place:
    ``time`` (1,) float64, ``nefc`` (1,) int32, ``warnings`` (mjNWARNING,) int32 (the counters
    ``warning[i].number``). The bindings expose ``warning`` and ``timer`` as views; ``nefc``
    follows ``timer[mjNTIMER]`` and ``ncon, ne, nf, nl`` in mjData (mjdata.h), ``time`` comes
    right before ``energy``. Checked against the bindings' values here."""
    import ctypes

    import numpy as np
    warn = d.warning.number
    tim = d.timer.duration
    a_nefc = tim.ctypes.data + len(tim) * tim.strides[0] + 4 * 4
    nefc = np.ctypeslib.as_array((ctypes.c_int32 * 1).from_address(a_nefc))
    time = np.ctypeslib.as_array((ctypes.c_double * 1).from_address(d.energy.ctypes.data - 8))
    if int(nefc[0]) != d.nefc or float(time[0]) != d.time:
        raise RuntimeError("coaster-mj: mjData layout differs from mjdata.h of MuJoCo "
                           f"{mujoco.__version__} (nefc/time not where expected)")
    return {"time": time, "nefc": nefc, "warnings": warn}


@intrinsic
def call_dpppp(typingctx, fn, t, a, b, c, p):
    """fn(t, a, b, c, p) for a C function void (double, double*, double*, double*, double*) at
    address fn: a compiled user callback of the ride loop (engine.Simulation.add_compiled_callback)."""
    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.VoidType(), [ir.DoubleType(), _VP, _VP, _VP, _VP])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [context.cast(builder, args[1], sig.args[1], types.float64)]
                     + [builder.inttoptr(x, _VP) for x in args[2:]])
        return context.get_dummy_value()
    return types.void(fn, t, a, b, c, p), codegen
