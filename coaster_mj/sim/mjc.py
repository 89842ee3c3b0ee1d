"""MuJoCo's own C functions for the compiled step loop (ctypes, called from numba).

The loop gets the functions' addresses as plain integers and calls them through the numba
intrinsics ``call_*`` (a ctypes object as argument costs Python typing per call; as a global it
keeps the kernel from the disk cache). The ``mjData`` fields read by address (``nefc``, the
``efc_force`` pointer, ``time``) are found at import on a probe model, not assumed. The guards
:func:`position_fault` and :func:`stage_fault` return 0 or a fault code (>= :data:`FAULT_BASE`)
that :func:`describe_fault` words. MuJoCo outside :data:`SUPPORTED_MUJOCO` stops at import.
"""

from __future__ import annotations

import ctypes
import glob
import os
import re

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from coaster_mj.errors import CoasterError
from coaster_mj.jit import copy_into, njit

# [lowest, first unsupported) MuJoCo (major, minor) the compiled step's C calls and data layout are
# tested with (4.0.1, 4.1.0); pyproject.toml says the same (tests/test_sim_guards.py checks it).
SUPPORTED_MUJOCO = ((4, 0), (4, 2))


class UnsupportedMuJoCo(CoasterError, ImportError):
    """The installed MuJoCo is outside :data:`SUPPORTED_MUJOCO`."""


def supported_range() -> str:
    (a, b), (c, d) = SUPPORTED_MUJOCO
    return f"mujoco>={a}.{b},<{c}.{d}"


def check_version(version: str) -> None:
    """Refuse a MuJoCo outside SUPPORTED_MUJOCO: the kernel calls its C functions by address
    and reads its data by offset, which a new minor release may change (a wrong call would be
    a segfault or a silently wrong force, not an error)."""
    hit = re.match(r"(\d+)\.(\d+)", version)
    if hit is None or not SUPPORTED_MUJOCO[0] <= (int(hit[1]), int(hit[2])) < SUPPORTED_MUJOCO[1]:
        raise UnsupportedMuJoCo(f"MuJoCo {version} is not supported: coaster-mj's compiled simulation step "
                                f"is tested with {supported_range()} (pip install '{supported_range()}')")


check_version(mujoco.__version__)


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
MAXVAL = 1e10          # MuJoCo's mjMAXVAL: mj_checkPos/Vel/Acc call |x| > 1e10 (or NaN) bad

_VP = ir.IntType(8).as_pointer()


# -- MuJoCo's profiler timers: with mjcb_time unset MuJoCo 4 reads the clock at every timer start
# and stop inside mj_forward's stages. The ride reads no d.timer, so while it steps mjcb_time (MuJoCo's
# hook for the time source) returns 0: the timers read 0, the dynamics are unchanged bit for bit.
_ZERO_TIME = None       # (execution engine, ctypes function): kept alive while the process runs


def _zero_time():
    """A C function ``double f(void)`` returning 0 (mjfTime), compiled on first use by llvmlite."""
    global _ZERO_TIME
    if _ZERO_TIME is None:
        import llvmlite.binding as llvm

        llvm.initialize_native_target()
        llvm.initialize_native_asmprinter()
        mod = llvm.parse_assembly("define double @coaster_mj_zero_time() { ret double 0.0 }")
        engine = llvm.create_mcjit_compiler(mod, llvm.Target.from_default_triple().create_target_machine())
        engine.finalize_object()
        fn = ctypes.CFUNCTYPE(ctypes.c_double)(engine.get_function_address("coaster_mj_zero_time"))
        _ZERO_TIME = (engine, fn)
    return _ZERO_TIME[1]


class timers_off:
    """``with timers_off():`` MuJoCo's profiler timers off (mjcb_time -> 0), the previous
    callback restored after (mjcb_time is global: another thread's model reads 0 timers too)."""

    def __enter__(self):
        self._old = mujoco.get_mjcb_time()
        mujoco.set_mjcb_time(_zero_time())
        return self

    def __exit__(self, *exc):
        mujoco.set_mjcb_time(self._old)
        return False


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


@njit
def rk4_stage_state(integrate_pos, m, qpos, qvel, q0, v0, vel_prev, acc_prev, c):
    """The state an RK4 stage is evaluated at: q = q0 advanced by c along the previous stage's
    velocity (MuJoCo's ``mj_integratePos`` at address ``integrate_pos``, quaternions on their
    manifold) and v = v0 + c a_prev (Runge-Kutta 4, MuJoCo's ``mj_RungeKutta`` tableau)."""
    copy_into(qpos, q0)
    call_mppd(integrate_pos, m, qpos.ctypes.data, vel_prev.ctypes.data, c)
    for j in range(qvel.shape[0]):
        qvel[j] = v0[j] + c * acc_prev[j]


FWD_POSITION = _address(_LIB, "mj_fwdPosition")             # void (m, d)
FWD_VELOCITY = _address(_LIB, "mj_fwdVelocity")             # void (m, d)
ENERGY_POS = _address(_LIB, "mj_energyPos")                 # void (m, d)
ENERGY_VEL = _address(_LIB, "mj_energyVel")                 # void (m, d)
WARNING_NAMES = tuple(mujoco.mjtWarning(i).name for i in range(len(mujoco.MjData(mujoco.MjModel.from_xml_string(
    "<mujoco/>")).warning.number)))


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


@intrinsic
def load_i32(typingctx, addr):
    """The int32 at address addr (as int64)."""
    def codegen(context, builder, sig, args):
        p = builder.inttoptr(args[0], ir.IntType(32).as_pointer())
        return builder.sext(builder.load(p), ir.IntType(64))
    return types.int64(addr), codegen


@intrinsic
def load_i64(typingctx, addr):
    """The int64 (a pointer) at address addr."""
    def codegen(context, builder, sig, args):
        p = builder.inttoptr(args[0], ir.IntType(64).as_pointer())
        return builder.load(p)
    return types.int64(addr), codegen


# -- where nefc, efc_force and time live in mjData (found, not assumed) ------------------------
_PROBE = """<mujoco><worldbody><body name="b"><freejoint/><geom size="0.1"/></body></worldbody>
<equality><weld body1="b"/><connect body1="b" anchor="0 0 0"/></equality></mujoco>"""


def _hits(addr: int, start: int, dtype, value, end: int = 1 << 22, chunk: int = 256):
    """Offsets in [start, end) (bytes from addr, word-aligned) where value is stored as dtype,
    in order; read in page-aligned chunks, so a scan up to the struct's end never faults."""
    size = np.dtype(dtype).itemsize
    first = (addr + start) - (addr + start) % chunk
    for base in range(first, addr + end, chunk):
        words = np.frombuffer(ctypes.string_at(base, chunk), dtype=np.uint8)
        lead = (addr - base) % size                  # first byte of an aligned word in the chunk
        n = (chunk - lead) // size
        vals = words[lead:lead + n * size].view(dtype)
        for k in np.flatnonzero(vals == value):
            off = base + lead + int(k) * size - addr
            if start <= off < end:
                yield off


def _struct_end(d) -> int:
    """Bytes of mjData up to its last field, ``signature`` (mjdata.h of 4.0 and 4.1: a 64-bit
    hash the bindings read from the struct)."""
    for off in _hits(d._address, 0, np.uint64, np.uint64(d.signature)):
        return off + 8
    raise UnsupportedMuJoCo(f"mjData of MuJoCo {mujoco.__version__}: no signature field found "
                            f"(supported: {supported_range()})")


def _sentinel_offset(d, name: str, dtype, ctype, value, other, end: int) -> int | None:
    """Byte offset of the field ``name`` in mjData: ``value`` written to it through the
    bindings and found, confirmed by a second, different one."""
    setattr(d, name, value)
    for off in _hits(d._address, 0, dtype, value, end):
        setattr(d, name, other)
        ok = ctype.from_address(d._address + off).value == other
        setattr(d, name, value)
        if ok:
            return off
    return None


def _data_offsets() -> tuple[int, tuple[int, ...], int]:
    """Byte offsets of ``nefc`` and ``time`` in mjData and the candidate offsets of the
    ``efc_force`` pointer, found on a probe model and confirmed by a second value; every
    confirmed efc_force hit is kept (a neighbour may hold the same address on the probe),
    :func:`guard_of` takes the one holding the simulation's own efc_force."""
    m = mujoco.MjModel.from_xml_string(_PROBE)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    end = _struct_end(d)
    nefc = _sentinel_offset(d, "nefc", np.int32, ctypes.c_int32, 0x5EF1C0DE, 0x0C0A57E5, end)
    mujoco.mj_forward(m, d)                     # back to the probe's 9 rows
    time = _sentinel_offset(d, "time", np.float64, ctypes.c_double, 1234567.890625, 7654321.109375, end)
    d.time = 0.0
    efc = []
    if nefc is not None:
        for off in _hits(d._address, nefc, np.int64, d.efc_force.ctypes.data, end):
            if efc and off > efc[0] + 512:
                break
            d.eq_active[1] = 0                  # 6 rows: the efc arrays move in the arena
            mujoco.mj_forward(m, d)
            if d.nefc == 6 and ctypes.c_int64.from_address(d._address + off).value == d.efc_force.ctypes.data:
                efc.append(off)
            d.eq_active[1] = 1
            mujoco.mj_forward(m, d)
    if nefc is None or time is None or not efc:
        raise UnsupportedMuJoCo(f"mjData of MuJoCo {mujoco.__version__} has no nefc / efc_force / time where the "
                                f"compiled simulation step can find them (supported: {supported_range()})")
    return nefc, tuple(efc), time


NEFC_OFFSET, EFC_FORCE_OFFSETS, TIME_OFFSET = _data_offsets()


def data_views(d: mujoco.MjData) -> dict:
    """numpy views of the mjData header fields the loop reads and writes in place: ``time``
    (at :data:`TIME_OFFSET`, checked against the bindings) and the ``warnings`` counters."""
    time = np.ctypeslib.as_array((ctypes.c_double * 1).from_address(d._address + TIME_OFFSET))
    if float(time[0]) != d.time:
        raise UnsupportedMuJoCo(f"MuJoCo {mujoco.__version__}'s mjData layout differs from the probe model's "
                                f"(time; supported: {supported_range()})")
    return {"time": time, "warnings": d.warning.number}


# Fault kinds of position_fault / stage_fault, packed as kind << 32 | index (stage << 40):
# every fault code is >= FAULT_BASE, above the ride loop's own return codes.
(FAULT_NEFC, FAULT_EFC_MOVED, FAULT_WARNING, FAULT_QPOS, FAULT_QVEL, FAULT_QFRC_SMOOTH, FAULT_QACC_SMOOTH,
 FAULT_QACC, FAULT_EFC_POS, FAULT_DRIFT) = range(1, 11)
FAULT_BASE = 1 << 32
# What the guards check against: the addresses of mjData's nefc and efc_force fields, the row count
GUARD = np.dtype([("nefc_at", "i8"), ("efc_at", "i8"), ("nefc", "i8")])


def guard_of(d, nefc: int) -> np.ndarray:
    """The (1,) GUARD record of d (its nefc and efc_force fields' addresses, the expected row
    count); refuses data whose fields do not read back what the bindings say."""
    efc = [o for o in EFC_FORCE_OFFSETS
           if ctypes.c_int64.from_address(d._address + o).value == d.efc_force.ctypes.data]
    if ctypes.c_int32.from_address(d._address + NEFC_OFFSET).value != d.nefc or len(efc) != 1:
        raise UnsupportedMuJoCo(f"MuJoCo {mujoco.__version__}'s mjData layout differs from the probe model's "
                                f"(supported: {supported_range()})")
    return np.array([(d._address + NEFC_OFFSET, d._address + efc[0], nefc)], dtype=GUARD)


@njit
def _bad_at(x):
    """First index of a NaN or |x| > MAXVAL (MuJoCo's mju_isBad), or -1."""
    for k in range(x.shape[0]):
        if not abs(x[k]) <= MAXVAL:
            return k
    return -1


@njit
def _rows_fault(guard, efc, warn, warn0):
    """The rows' count and place, MuJoCo's warning counters against the placement's ``warn0``
    (they accumulate over the stages: a warning of any stage is seen)."""
    n = load_i32(guard.nefc_at)
    if n != guard.nefc:
        return (FAULT_NEFC << 32) | n
    if load_i64(guard.efc_at) != efc.ctypes.data:
        return FAULT_EFC_MOVED << 32
    for k in range(warn.shape[0]):
        if warn[k] != warn0[k]:
            return (FAULT_WARNING << 32) | k
    return 0


@njit
def _state_fault(guard, efc, warn, warn0, qpos, qvel):
    """The checks every stage shares: the rows (:func:`_rows_fault`), then NaN or huge qpos, qvel."""
    code = _rows_fault(guard, efc, warn, warn0)
    if code:
        return code
    for kind, x in ((FAULT_QPOS, qpos), (FAULT_QVEL, qvel)):
        k = _bad_at(x)
        if k >= 0:
            return (kind << 32) | k
    return 0


@njit
def position_fault(guard, efc, warn, warn0, qpos, qvel, efc_pos, max_drift):
    """0 if stage 1's position and velocity part is sound, else a fault code: the rows, NaN or
    huge qpos, qvel, NaN in ``efc_pos`` or a follower max_drift or more off its rail (index: the
    largest row). Run before the callbacks, so that they see a sound state."""
    code = _state_fault(guard, efc, warn, warn0, qpos, qvel)
    if code:
        return code
    worst, at = 0.0, 0
    for i in range(guard.nefc):
        a = abs(efc_pos[i])
        if not a == a:
            return (FAULT_EFC_POS << 32) | i
        if a > worst:
            worst, at = a, i
    return (FAULT_DRIFT << 32) | at if not worst < max_drift else 0


@njit
def stage_fault(guard, efc, warn, warn0, qpos, qvel, qfrc_smooth, qacc_smooth, qacc):
    """0 if the stage just computed is sound, else a fault code (kind << 32 | index): the rows,
    then qpos, qvel, qfrc_smooth, qacc_smooth, qacc as mj_checkPos/Vel/Acc check them (only
    mj_step calls those). The smooth terms catch a bad applied force where the solver returns a
    finite qacc (MuJoCo 4.1: qacc = 0 for a NaN qfrc_applied)."""
    code = _state_fault(guard, efc, warn, warn0, qpos, qvel)
    if code:
        return code
    for kind, x in ((FAULT_QFRC_SMOOTH, qfrc_smooth), (FAULT_QACC_SMOOTH, qacc_smooth), (FAULT_QACC, qacc)):
        k = _bad_at(x)
        if k >= 0:
            return (kind << 32) | k
    return 0


def fault_parts(code: int) -> tuple[int, int, int]:
    """(stage 0-3, kind FAULT_*, index) of a fault code."""
    return (code >> 40) & 0xFF, (code >> 32) & 0xFF, code & 0xFFFFFFFF


def _joint_of(m, kind: int, index: int) -> str:
    """Name of the joint holding qpos (kind FAULT_QPOS) or dof index."""
    if kind == FAULT_QPOS:
        j = int(np.searchsorted(m.jnt_qposadr, index, side="right")) - 1
    else:
        j = int(m.dof_jntid[index])
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"


def describe_fault(m, d, code: int, followers=None) -> str:
    """The words for a fault code; ``followers``: their names, two rail rows each (left, up), in
    row order (FAULT_DRIFT: the row only; engine.guard_error adds the drift and its limit)."""
    stage, kind, index = fault_parts(code)
    at = f"RK4 stage {stage + 1}"
    if kind == FAULT_NEFC:
        return (f"{index} constraint rows at {at} instead of the 16 rail rows (a contact, joint limit, "
                "friction loss or equality appeared within the step; the compiled step needs the same rows "
                "at all four stages)")
    if kind == FAULT_EFC_MOVED:
        return (f"MuJoCo moved efc_force in its arena at {at} (the compiled step reads it in place; "
                f"MuJoCo {mujoco.__version__}, supported {supported_range()})")
    if kind == FAULT_WARNING:
        name = WARNING_NAMES[index]
        return f"MuJoCo warning {name} at {at}: {mujoco.mju_warningText(index, d.warning[index].lastinfo)}"
    if kind in (FAULT_EFC_POS, FAULT_DRIFT):
        who = followers[index // 2] if followers is not None else f"#{index // 2}"
        row = f"rail row {index}: follower {who} along its {('left', 'up')[index % 2]} normal, at {at}"
        return row if kind == FAULT_DRIFT else f"NaN in the row violation (efc_pos) of {row}"
    what = {FAULT_QPOS: "position (qpos)", FAULT_QVEL: "velocity (qvel)",
            FAULT_QFRC_SMOOTH: "applied (a callback's), passive and bias force (qfrc_smooth)",
            FAULT_QACC_SMOOTH: "unconstrained acceleration (qacc_smooth)", FAULT_QACC: "acceleration (qacc)"}[kind]
    check = {FAULT_QPOS: " (MuJoCo's mjWARN_BADQPOS check)", FAULT_QVEL: " (MuJoCo's mjWARN_BADQVEL check)",
             FAULT_QACC: " (MuJoCo's mjWARN_BADQACC check)"}.get(kind, "")
    return f"NaN, Inf or huge value in the {what} of joint {_joint_of(m, kind, index)} at {at}{check}"
