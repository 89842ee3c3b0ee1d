"""The ride's step loop compiled: many RK4 steps with the ride physics per call (issue 19).

One call of :func:`ride_steps` runs up to ``n_max`` steps of :class:`coaster_mj.sim.engine.Simulation`
with the ride callback of :class:`coaster_mj.sim.forces.RideForces`, all inside numba: the rail
re-anchoring, stage 1 (``mj_fwdPosition``, ``mj_fwdVelocity``), the step guards (those of
``Simulation.step``: :func:`~coaster_mj.sim.mjc.position_fault` here, :func:`~coaster_mj.sim.mjc.stage_fault`
after every stage in ``rk4_step``), the ride state, the wheel forces, rolling and bearing
friction, drag, the section controllers and the gondola hold
(:func:`~coaster_mj.sim.control.control_update`), the work integrals, a compiled user callback,
``mj_forwardSkip`` and stages 2-4 (:func:`~coaster_mj.sim.engine.rk4_step`), the loads of the
output steps and the rows of timeseries.parquet / bodies.parquet written into the writers'
buffers. It returns to Python when the ride is done, a writer's buffer is full, n_max steps
are done, a guard or a stall stops the ride (the code names which; Python raises the
message) or, with ``split``, after the forces of a step (Python callbacks then run, and the
next call resumes with the rest of that step: the slower path of ``Simulation.add_callback``).

Every formula is the one the Python-stepped ride used (same kernels, same order of the
floating-point operations), so the results are the same to the last bit (checked on the full
cycle, tests/test_ride_fast.py). Why: the Python glue around the kernels cost more than MuJoCo's
RK4 (ride step 126 us against 52 us for ``mj_step``, issue 19).
"""

from __future__ import annotations

import contextlib
import gc
from typing import NamedTuple

import mujoco
import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.jit import njit
from coaster_mj.sim import mjc
from coaster_mj.sim.control import (
    C_CUR,
    C_DONE,
    C_F,
    C_SPEED_I,
    C_T,
    C_VREF,
    K_LEN,
    K_MASS,
    K_S0,
    control_update,
    section_at,
)
from coaster_mj.sim.drag import DragTable, drag_forces
from coaster_mj.sim.engine import guard_error, rk4_step
from coaster_mj.sim.friction import (
    WHEEL_TYPES,
    bearing_vector,
    lubrication_vector,
    pivot_moment_scalar,
    wheel_bearing_coeffs,
)
from coaster_mj.sim.kinematics import StepLoads
from coaster_mj.sim.ride_kernels import (
    add_wind_forces,
    air_velocity,
    apply_forces,
    beam_row,
    friction_stats,
    held_work,
    max_drift,
    norm3,
    point_velocities,
    relative_flow,
    ride_state,
    wheel_forces,
    wind_work,
)
from coaster_mj.vehicle.rails import place_anchors

# return codes (the guards' fault codes, >= mjc.FAULT_BASE, are passed through as they are)
DONE_STEPS, RIDE_DONE, BUFFER_FULL, SPLIT = 0, -1, -2, -3
STALL_BASE = 50                      # 50 + 4 (car - 1) + control.STALL_* code

# integer settings / counters (iv: fixed, ic: counters in place)
(I_BEAM, I_ROOT, I_DOF_BASE, I_Q_PIVOT, I_DOF_PIVOT, I_SITE_PIVOT, I_REANCHOR, I_NFORCE, I_NOUT, I_FRICTION,
 I_DRAG, I_WRITER, I_BODIES, I_J_PIVOT, I_CLOSED, I_USER_CB, I_LOADS_EVERY, I_WIND, I_ROW0) = range(19)
N_IV = 19
(K_SINCE, K_STEPS, K_APPLIED, K_K, K_WARM, K_ROW, K_BODY_ROW, K_FORCE_LOADS, K_PREV_CTL, K_HELD, K_HAS_LOADS,
 K_LOADS_STEPS) = range(12)
N_IC = 12
# float settings (fv) and ride state (rs)
(F_DT, F_MAX_DRIFT, F_LENGTH, F_S_OFFSET, F_GONDOLA_H, F_INV_VREG, F_OMEGA_REG, F_N_PIVOT, F_NB, F_GUIDE_N,
 F_RAIL_H, F_RAIL_L, F_KMIN, F_HEAD_WIND, F_K_PIVOT, F_TRAIN_MASS) = range(16)
N_FV = 16
(R_S_PREV, R_LAPS, R_W_ROLL, R_W_BEAR, R_W_DRAG, R_W_CTRL, R_PF0, R_PF1, R_PF2, R_PW0, R_PW1, R_PW2, R_PT, R_POM,
 R_HOM, R_HT, R_M, R_TBR, R_DG, R_DC, R_CG, R_CC, R_VMAX, R_DRIFT, R_PL_R, R_PL_A, R_LP0, R_LP1, R_LP2,
 R_LOADS_T, R_S, R_V, R_TH, R_OM) = range(34)
N_RS = 34
# row column slots (cols)
(O_T, O_S, O_V, O_TH, O_OM, O_DG, O_DC, O_F, O_TQ, O_VREF, O_SEC, O_MBR, O_EMECH, O_EKIN, O_WR, O_WB, O_WD, O_WC,
 O_DRIFT, O_BEAM_FX, O_BEAM_FY, O_BEAM_FZ, O_BEAM_WX, O_BEAM_WY, O_BEAM_WZ) = range(25)


# -- the kernels' arguments: NamedTuples of arrays, built once per ride (RideLoop) and passed
# to the compiled functions as one struct each (numba: no per-field cost in compiled code)
class RideViews(NamedTuple):
    """MuJoCo's function addresses and the mjData / mjModel views the ride reads and writes
    (valid for the data's lifetime), beside the engine's :class:`~coaster_mj.sim.engine.StepArrays`."""

    fwd_position: int           # mj_fwdPosition
    fwd_velocity: int           # mj_fwdVelocity
    energy_pos: int             # mj_energyPos
    energy_vel: int             # mj_energyVel
    time: np.ndarray            # (1,) view of d.time (mjc.data_views)
    efc: np.ndarray             # efc_force (its 16 rail rows)
    efc_pos: np.ndarray
    xfrc: np.ndarray            # xfrc_applied
    qfrc: np.ndarray            # qfrc_applied
    site_xpos: np.ndarray
    xipos: np.ndarray
    xmat: np.ndarray
    cvel: np.ndarray
    subtree_com: np.ndarray
    energy: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray
    mocap_pos: np.ndarray
    eq_data: np.ndarray         # model.eq_data: the rows' length targets


class RailArrays(NamedTuple):
    """The anchor re-placement's arrays (:class:`coaster_mj.vehicle.rails.RailAnchors`, place_anchors)."""

    c: np.ndarray               # rail spline coefficients
    rail: np.ndarray            # rail of each follower
    site: np.ndarray            # follower sites
    s: np.ndarray               # follower s (in place)
    ds: np.ndarray              # last advance of s (warm start)
    len0: np.ndarray
    point: np.ndarray
    normals: np.ndarray
    sign: np.ndarray


class RideArrays(NamedTuple):
    """The ride physics' settings, state and scratch (RideForces' arrays, shared in place)."""

    iv: np.ndarray              # integer settings (I_*)
    ic: np.ndarray              # integer counters (K_*)
    fv: np.ndarray              # float settings (F_*)
    rs: np.ndarray              # float ride state (R_*)
    fs_anchor: np.ndarray       # follower s at the last re-anchoring
    csite: np.ndarray           # wheel contact sites
    pbody: np.ndarray           # body whose velocity each force point has
    pbody_force: np.ndarray     # body each point force acts on
    hold: np.ndarray            # its row among holder_ids
    holder_ids: np.ndarray
    P: np.ndarray               # force points (world)
    vel: np.ndarray             # their velocities
    vel_ref: np.ndarray         # ... at the last refresh
    st: np.ndarray              # ride_state (11,)
    Gm: np.ndarray              # wheel assignment matrix
    mu1: np.ndarray
    A: np.ndarray               # bearing coefficients per wheel
    B: np.ndarray
    brgs: np.ndarray            # bearing vectors per wheel type
    radius: np.ndarray
    lub: np.ndarray
    tidx: np.ndarray            # wheel type index
    pivot_brg: np.ndarray
    N: np.ndarray               # wheel loads
    mu: np.ndarray
    Frr: np.ndarray
    Fbr: np.ndarray
    c_rr: np.ndarray
    c_br: np.ndarray
    AFT: np.ndarray             # held wrench per holder body
    is_run: np.ndarray
    is_guide: np.ndarray
    pair: np.ndarray
    fstats: np.ndarray
    cs: np.ndarray              # controller state (control.C_*)
    sec: np.ndarray             # section table
    kctl: np.ndarray            # controller gains
    drag: DragTable
    k_bearing: np.ndarray       # operating factors (issue 18)
    wind: np.ndarray
    w_air: np.ndarray           # air velocity of the held drag
    beam_x: np.ndarray          # a row's beam columns (6,)
    slide_q: np.ndarray         # prismatic followers' qpos addresses
    slide_lo: np.ndarray
    slide_hi: np.ndarray


class RowArrays(NamedTuple):
    """The writers' row buffers and where each value goes (timeseries / bodies.parquet)."""

    rows: np.ndarray
    cols: np.ndarray            # O_* -> column
    col_n: np.ndarray
    col_frr: np.ndarray
    col_fbr: np.ndarray
    load_cols: np.ndarray       # loads columns ...
    load_src: np.ndarray        # ... and their place in the step's flat loads
    flat: np.ndarray            # the flat loads array behind LoadOut
    body_rows: np.ndarray
    pose_ids: np.ndarray
    col_slide: np.ndarray


@njit
def ride_steps(n_max, resume, split, k, las, los, dv, rails, cars, rows, user_params):
    """Up to n_max ride steps (see the module docstring); returns a code (DONE_STEPS, RIDE_DONE,
    BUFFER_FULL, SPLIT, a guard code, STALL_BASE + 4 car + stall code). ``resume``: the previous
    call returned SPLIT, the step goes on after its forces. ``k``: the engine's StepArrays;
    ``las``, ``los``: per car the loads' LoadArrays and LoadOut; ``dv``: RideViews; ``rails``:
    RailArrays; ``cars``, ``rows``: per car its RideArrays and RowArrays (a train: the lead car
    first; its arrays carry the engine's counters); ``user_params``: the compiled callback's
    parameters."""
    lead = cars[0]
    iv, ic, fv = lead.iv, lead.ic, lead.fv
    dt = fv[F_DT]
    nc = len(cars)
    for _ in range(n_max):
        if not resume:
            # --- engine: re-anchor the rails, clear the last step's forces, stage 1 ---
            if ic[K_SINCE] >= iv[I_REANCHOR]:
                place_anchors(rails.c, fv[F_RAIL_H], fv[F_RAIL_L], iv[I_CLOSED] != 0, rails.rail, dv.site_xpos,
                              rails.site, rails.s, rails.ds, ic[K_WARM] != 0, 1, fv[F_KMIN], rails.len0,
                              rails.point, rails.normals, rails.sign, dv.mocap_pos, dv.eq_data)
                ic[K_WARM] = 1
                ic[K_SINCE] = 0
            ic[K_SINCE] += 1
            if ic[K_APPLIED]:
                dv.xfrc.fill(0.0)
                dv.qfrc.fill(0.0)
                ic[K_APPLIED] = 0
            mjc.call_md(dv.fwd_position, k.m, k.d)
            mjc.call_md(dv.fwd_velocity, k.m, k.d)
            code = mjc.position_fault(k.guard, dv.efc, k.warn, k.warn0, k.qpos, k.qvel, dv.efc_pos, fv[F_MAX_DRIFT])
            if code != 0:
                return code
            if nc > 1:
                share_control_mass(cars)
            for c in range(nc):
                code = ride_forces(k, dv, cars[c], rows[c], dv.time[0], dt)
                if code != 0:
                    return code + 4 * c
            if nc > 1:
                share_section_force(cars)
            for c in range(nc):
                apply_ride_forces(k, dv, cars[c], rows[c], dv.time[0])
            ic[K_APPLIED] = 1
            if split:
                return SPLIT
        resume = False
        if iv[I_USER_CB] != 0:
            mjc.call_dpppp(iv[I_USER_CB], dv.time[0], lead.st.ctypes.data, dv.xfrc.ctypes.data,
                           dv.qfrc.ctypes.data, user_params.ctypes.data)
        # --- engine: the acceleration stage, stages 2-4, the update, the loads ---
        mjc.call_mdii(k.forward_skip, k.m, k.d, mjc.STAGE_VEL, 0)
        le = iv[I_LOADS_EVERY]
        want = le > 0 and ic[K_STEPS] % le == 0
        for c in range(nc):
            want = want or cars[c].ic[K_FORCE_LOADS] != 0
        t0 = dv.time[0]
        code = rk4_step(k, dv.efc, want, las, los)
        if code != 0:
            return code
        dv.time[0] = t0 + dt
        full = False
        if want:
            for c in range(nc):
                full = commit_loads(k, dv, cars[c], rows[c], los[c], t0) or full
        ic[K_STEPS] += 1
        done = True
        for c in range(nc):
            done = done and cars[c].cs[C_DONE] != 0.0
        if done:
            return RIDE_DONE
        if full:
            return BUFFER_FULL
    return DONE_STEPS


@njit
def share_control_mass(cars):
    """A train: the controller of a section (drive tyres, chain, brake fins, station tyres)
    commands the train's acceleration, and the cars in that section share its force equally:
    each car's control mass (control.K_MASS) is the train's mass over the number of cars in its
    section (by the car's s of the last step). Why: each car's loop tuned for its own mass alone
    would see a plant four times heavier and wind its integral up (measured: a 4-car train
    stopped on the brake). The force limits scale with it (a chain dog pulls the whole train)."""
    nc = len(cars)
    idx = np.empty(nc, np.int64)
    for c in range(nc):
        r = cars[c]
        s = r.rs[R_S_PREV]
        if np.isnan(s):
            s = r.kctl[K_S0]
        idx[c] = section_at(r.sec, r.kctl[K_LEN], s)
    for c in range(nc):
        n = 0
        for j in range(nc):
            if idx[j] == idx[c]:
                n += 1
        cars[c].kctl[K_MASS] = cars[c].fv[F_TRAIN_MASS] / n


@njit
def share_section_force(cars):
    """A train: the first car in a section (the front one: cars are in train order) runs that
    section's controller for the train; the other cars in it apply the same force (the
    section's force shared equally, share_control_mass) and carry its integral, so that the
    next car in line takes over without a jump. Each car's gondola hold stays its own."""
    nc = len(cars)
    for c in range(1, nc):
        r = cars[c]
        i = int(r.cs[C_CUR])
        for j in range(c):
            lead = cars[j].cs
            if int(lead[C_CUR]) == i:
                r.cs[C_F] = lead[C_F]
                r.cs[C_VREF] = lead[C_VREF]
                r.cs[C_SPEED_I] = lead[C_SPEED_I]
                break


@njit
def commit_loads(k, dv, r, w, lo, t0):
    """A car's loads of the step just done: the pivot load for its bearing and, if its row was
    staged, the row's loads (its drawbar forces among them; the row is then complete). True when a
    writer's buffer is full."""
    iv, ic, rs = r.iv, r.ic, r.rs
    rs[R_LP0] = lo.joint[iv[I_J_PIVOT], 0, 0]
    rs[R_LP1] = lo.joint[iv[I_J_PIVOT], 0, 1]
    rs[R_LP2] = lo.joint[iv[I_J_PIVOT], 0, 2]
    rs[R_LOADS_T] = t0
    ic[K_HAS_LOADS] = 1
    ic[K_LOADS_STEPS] += 1
    full = False
    if ic[K_FORCE_LOADS] != 0 and iv[I_WRITER] != 0:     # the staged row's loads: commit it
        row = ic[K_ROW]
        for j in range(len(w.load_cols)):
            w.rows[row, w.load_cols[j]] = w.flat[w.load_src[j]]
        ic[K_ROW] = row + 1
        full = ic[K_ROW] == w.rows.shape[0] or ic[K_BODY_ROW] == w.body_rows.shape[0]
    ic[K_FORCE_LOADS] = 0
    return full


@njit
def ride_forces(k, dv, r, w, t, dt):
    """One step of the ride callback (forces.py, :meth:`RideForces.__call__`, items 1-5 of its
    docstring), on the start-of-step state after stage 1. Returns 0 or STALL_BASE + code."""
    iv, ic, fv, rs = r.iv, r.ic, r.fv, r.rs
    vel, vel_ref, st, cs = r.vel, r.vel_ref, r.st, r.cs
    L = fv[F_LENGTH]
    closed = iv[I_CLOSED] != 0
    in_wind = iv[I_WIND] != 0 and iv[I_DRAG] != 0
    ride_state(r.fs_anchor, L, closed, fv[F_S_OFFSET], dv.xmat, k.qpos, k.qvel, dv.cvel, dv.xipos, dv.subtree_com,
               iv[I_BEAM], iv[I_ROOT], iv[I_DOF_BASE], iv[I_Q_PIVOT], iv[I_DOF_PIVOT], st)
    s_raw, v, th, om, g_t = st[0], st[1], st[2], st[3], st[4]
    vc0, vc1, vc2 = st[5], st[6], st[7]
    # unwrap s over laps (RideForces.unwrap)
    if closed and not np.isnan(rs[R_S_PREV]) and s_raw - rs[R_S_PREV] < -0.5 * L:
        rs[R_LAPS] += 1.0
    rs[R_S_PREV] = s_raw
    s = s_raw + rs[R_LAPS] * L
    if ic[K_PREV_CTL]:       # work of last step's control force and gondola torque
        rs[R_W_CTRL] += 0.5 * dt * (rs[R_PF0] * (rs[R_PW0] + vc0) + rs[R_PF1] * (rs[R_PW1] + vc1)
                                    + rs[R_PF2] * (rs[R_PW2] + vc2) + rs[R_PT] * (rs[R_POM] + om))
    kk = ic[K_K]
    if kk % iv[I_NFORCE] == 0:
        point_velocities(dv.site_xpos, dv.xipos, dv.cvel, dv.subtree_com, dv.xmat, r.csite, iv[I_SITE_PIVOT],
                         fv[F_GONDOLA_H], iv[I_BEAM], iv[I_ROOT], r.pbody, r.P, vel)
        if ic[K_HELD]:       # work of the forces held since the last refresh (trapezoid)
            w_rr, w_br, w_dr = held_work(vel_ref, vel, r.c_rr, r.c_br, rs[R_CG], rs[R_CC])
            h = 0.5 * (t - rs[R_HT])
            rs[R_W_ROLL] += h * w_rr
            rs[R_W_BEAR] += h * (w_br + rs[R_TBR] * (rs[R_HOM] + om))
            rs[R_W_DRAG] += h * w_dr
            if in_wind:      # the held drag is c (v_ref - w): its -c w part's work
                rs[R_W_DRAG] -= h * wind_work(r.w_air, vel_ref, vel, len(r.N), rs[R_CG], rs[R_CC])
        f0 = iv[I_ROW0] // 2          # the car's 8 followers
        refresh_forces(r, dv, k.ff[f0:f0 + 8], v, th, om)
        for i in range(vel.shape[0]):
            for a in range(3):
                vel_ref[i, a] = vel[i, a]
        rs[R_HOM], rs[R_HT] = om, t
        ic[K_HELD] = 1
    # motion control (the forces go in after every car's control: apply_ride_forces)
    code = control_update(cs, r.sec, r.kctl, t, dt, s, v, g_t, th, om)
    if code:
        return STALL_BASE + code
    rs[R_S], rs[R_V], rs[R_TH], rs[R_OM] = s, v, th, om
    return 0


@njit
def apply_ride_forces(k, dv, r, w, t):
    """The rest of a car's step (after every car's control): the held point forces, the control
    force and the pivot torque into MuJoCo's applied forces, the row at output steps."""
    iv, ic, rs, cs = r.iv, r.ic, r.rs, r.cs
    s, v, th, om = rs[R_S], rs[R_V], rs[R_TH], rs[R_OM]
    st = r.st
    vc0, vc1, vc2, x0, x1, x2 = st[5], st[6], st[7], st[8], st[9], st[10]
    kk = ic[K_K]
    force, torque = cs[C_F], cs[C_T]
    apply_forces(dv.xfrc, dv.qfrc, r.holder_ids, r.AFT, iv[I_BEAM], force, x0, x1, x2, iv[I_DOF_PIVOT],
                 torque + rs[R_TBR])
    rs[R_PF0], rs[R_PF1], rs[R_PF2] = force * x0, force * x1, force * x2
    rs[R_PW0], rs[R_PW1], rs[R_PW2] = vc0, vc1, vc2
    rs[R_PT], rs[R_POM] = torque, om
    ic[K_PREV_CTL] = 1
    if kk % iv[I_NOUT] == 0:
        stage_row(k, dv, r, w, t, s, v, th, om, force, torque)
    if abs(v) > rs[R_VMAX]:
        rs[R_VMAX] = abs(v)
    ic[K_K] = kk + 1


@njit
def refresh_forces(r, dv, ff, v, th, om):
    """Friction and drag of this step from the previous step's loads (RideForces._update_forces),
    with the operating factors: the bearing multipliers (per wheel and of the pivot) and the
    drag on the air-relative velocity in wind (RideForces._drag_in_wind, _add_wind_forces)."""
    iv, ic, fv, rs = r.iv, r.ic, r.fv, r.rs
    A, B, N, vel, dr = r.A, r.B, r.N, r.vel, r.drag
    friction = iv[I_FRICTION] != 0
    if friction:
        wheel_bearing_coeffs(v, r.brgs, r.radius, r.lub, fv[F_NB], r.tidx, A, B)
        for i in range(len(A)):          # x * 1.0 == x: the default ride is unchanged
            A[i] *= r.k_bearing[i]
            B[i] *= r.k_bearing[i]
        if ic[K_HAS_LOADS]:
            rs[R_PL_R] = norm3(rs[R_LP0], rs[R_LP1], 0.0, 2)
            rs[R_PL_A] = abs(rs[R_LP2])
        rs[R_M] = pivot_moment_scalar(rs[R_PL_R], rs[R_PL_A], om, r.pivot_brg, r.lub, fv[F_N_PIVOT]) * fv[F_K_PIVOT]
        rs[R_TBR] = -rs[R_M] * np.tanh(om / fv[F_OMEGA_REG])
    else:
        rs[R_M] = rs[R_TBR] = 0.0
    in_wind = iv[I_WIND] != 0 and iv[I_DRAG] != 0
    if in_wind:
        air_velocity(dv.xmat, iv[I_BEAM], r.wind, fv[F_HEAD_WIND], r.w_air)
        sg, sc, yaw = relative_flow(vel, len(N), dv.xmat, iv[I_BEAM], r.w_air)
        rs[R_DG], rs[R_DC] = drag_forces(dr.x0, dr.c0, dr.x90, dr.c90, dr.xa, dr.ca, dr.rho, dr.cd_chassis,
                                         dr.area_chassis, sg, th - yaw, sc)
        rs[R_CG], rs[R_CC] = -rs[R_DG] / max(sg, 1e-12), -rs[R_DC] / max(sc, 1e-12)
    elif iv[I_DRAG] != 0:
        nw = len(N)
        sg = norm3(vel[nw, 0], vel[nw, 1], vel[nw, 2], 3)
        sc = norm3(vel[nw + 1, 0], vel[nw + 1, 1], vel[nw + 1, 2], 3)
        rs[R_DG], rs[R_DC] = drag_forces(dr.x0, dr.c0, dr.x90, dr.c90, dr.xa, dr.ca, dr.rho, dr.cd_chassis,
                                         dr.area_chassis, sg, th, sc)
        rs[R_CG], rs[R_CC] = -rs[R_DG] / max(sg, 1e-12), -rs[R_DC] / max(sc, 1e-12)
    else:
        rs[R_DG] = rs[R_DC] = rs[R_CG] = rs[R_CC] = 0.0
    wheel_forces(r.Gm, ff, vel, r.P, dv.xipos, r.pbody_force, r.hold, r.mu1, A, B, fv[F_INV_VREG], friction,
                 rs[R_CG], rs[R_CC], N, r.mu, r.Frr, r.Fbr, r.c_rr, r.c_br, r.AFT)
    if in_wind:
        add_wind_forces(r.AFT, r.hold, r.pbody_force, r.P, dv.xipos, len(N), rs[R_CG], rs[R_CC], r.w_air)


@njit
def stage_row(k, dv, r, w, t, s, v, th, om, force, torque):
    """An output row at this step's start (RideForces._stage_row); its loads columns follow
    after the step's RK4 stages (the loads of this step)."""
    iv, ic, rs, cs, sec = r.iv, r.ic, r.rs, r.cs, r.sec
    N, qpos, slide_q, cols = r.N, k.qpos, r.slide_q, w.cols
    mjc.call_md(dv.energy_pos, k.m, k.d)
    mjc.call_md(dv.energy_vel, k.m, k.d)
    drift = max_drift(dv.efc_pos[iv[I_ROW0]:iv[I_ROW0] + 16])
    rs[R_DRIFT] = max(rs[R_DRIFT], drift)
    friction_stats(N, r.mu, r.mu1, r.is_run, r.is_guide, r.pair, r.fv[F_GUIDE_N], r.fstats)
    for j in range(len(slide_q)):    # the prismatic followers' travel range over the rows
        q = qpos[slide_q[j]]
        r.slide_lo[j] = min(r.slide_lo[j], q)
        r.slide_hi[j] = max(r.slide_hi[j], q)
    ic[K_FORCE_LOADS] = 1            # the pivot load for the bearing, and the row's loads
    if iv[I_WRITER] == 0:
        return
    row = w.rows[ic[K_ROW]]
    row.fill(np.nan)
    row[cols[O_T]], row[cols[O_S]], row[cols[O_V]] = t, s, v
    row[cols[O_TH]], row[cols[O_OM]] = th, om
    for i in range(len(N)):
        row[w.col_n[i]], row[w.col_frr[i]], row[w.col_fbr[i]] = N[i], r.Frr[i], r.Fbr[i]
    row[cols[O_DG]], row[cols[O_DC]] = rs[R_DG], rs[R_DC]
    row[cols[O_F]], row[cols[O_TQ]], row[cols[O_VREF]] = force, torque, cs[C_VREF]
    beam_x = r.beam_x
    beam_row(dv.xmat, dv.cvel, iv[I_BEAM], rs[R_CC], r.vel_ref, len(N), r.w_air, force, beam_x)
    for a in range(6):
        row[cols[O_BEAM_FX + a]] = beam_x[a]
    for j in range(len(slide_q)):
        row[w.col_slide[j]] = qpos[slide_q[j]]
    cur = int(cs[0])
    row[cols[O_SEC]] = sec[cur, 0] if cur >= 0 else -1.0
    row[cols[O_MBR]] = rs[R_M]
    energy = dv.energy
    row[cols[O_EMECH]] = energy[0] + energy[1]
    row[cols[O_EKIN]] = energy[1]
    row[cols[O_WR]], row[cols[O_WB]] = rs[R_W_ROLL], rs[R_W_BEAR]
    row[cols[O_WD]], row[cols[O_WC]] = rs[R_W_DRAG], rs[R_W_CTRL]
    row[cols[O_DRIFT]] = drift
    if iv[I_BODIES] != 0:
        pr = w.body_rows[ic[K_BODY_ROW]]
        pr[0] = t
        pose_ids, xpos, xquat = w.pose_ids, dv.xpos, dv.xquat
        n = len(pose_ids)
        for i in range(n):
            for a in range(3):
                pr[1 + 3 * i + a] = xpos[pose_ids[i], a]
            for a in range(4):
                pr[1 + 3 * n + 4 * i + a] = xquat[pose_ids[i], a]
        ic[K_BODY_ROW] += 1


@contextlib.contextmanager
def gc_paused():
    """Python's cycle collector off inside, as it was after. Why: the ride loop makes little
    cyclic garbage, but the collector still ran 94 times in config 1's full cycle (0.07-0.08 s),
    one of them a full collection walking the process's 159 000 objects (numba, MuJoCo, SciPy;
    54-67 ms); paused, none runs (measured with gc.callbacks, 2026-12-18)."""
    on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if on:
            gc.enable()


class RideLoop:
    """Runs a ride (:class:`coaster_mj.sim.forces.RideForces` ``cb`` on Simulation ``sim``; a
    train: one RideForces per car, the lead car's first) in :func:`ride_steps`: compiled for
    many steps per call, or one step per call with the Python callbacks of
    ``sim.add_callback`` between the forces and the acceleration stage."""

    CHUNK = 500          # steps per call at most (progress messages every 0.5 s of ride)

    def __init__(self, sim, cb):
        self.sim = sim
        self.cbs = list(cb) if isinstance(cb, (list, tuple)) else [cb]
        self.cb = self.cbs[0]
        d, m = sim.data, sim.model
        an = sim.anchors
        self.user_params = np.zeros(1)
        vw = sim.views
        self.views = RideViews(mjc.FWD_POSITION, mjc.FWD_VELOCITY, mjc.ENERGY_POS, mjc.ENERGY_VEL, vw["time"],
                               d.efc_force, d.efc_pos, d.xfrc_applied, d.qfrc_applied, d.site_xpos, d.xipos, d.xmat,
                               d.cvel, d.subtree_com, d.energy, d.xpos, d.xquat, d.mocap_pos, m.eq_data)
        self.rails = RailArrays(an.rails._c, an.rail, an.site, an.s, an._ds, an.len0, an.point, an.normals, an.sign)
        cars = [self._car_arrays(c) for c in self.cbs]
        self.iv, self.ic, self.fv, self.rs = cars[0][:4]
        self.ride = tuple(c[4] for c in cars)
        self.rows = tuple(self._row_arrays(c, c.extractor) for c in self.cbs)
        self.loads = (tuple(c.extractor.args for c in self.cbs), tuple(c.extractor.out for c in self.cbs))

    def _car_arrays(self, cb):
        sim = self.sim
        p, opt = cb.p, cb.opt
        fp = p.friction
        an = sim.anchors
        iv = np.zeros(N_IV, dtype=np.int64)
        iv[[I_BEAM, I_ROOT, I_DOF_BASE, I_Q_PIVOT, I_DOF_PIVOT, I_SITE_PIVOT, I_REANCHOR, I_NFORCE, I_NOUT]] = (
            cb.b_beam, cb.root, cb._dof_base, cb._q_pivot, cb.dof_pivot, cb.site_pivot, sim.reanchor_every,
            cb.n_force, cb.n_out)
        iv[[I_FRICTION, I_DRAG, I_WRITER, I_BODIES, I_J_PIVOT, I_CLOSED, I_LOADS_EVERY]] = (
            bool(opt.friction), bool(opt.drag), cb.writer is not None, cb.body_writer is not None, cb.j_pivot,
            bool(an.rails.closed), sim.loads_every)
        iv[I_WIND] = cb.has_wind
        iv[I_ROW0] = cb.row0
        ic = np.zeros(N_IC, dtype=np.int64)
        fv = np.zeros(N_FV)
        fv[:] = (sim.dt, sim.max_drift, cb.L, cb.s_offset, cb.gondola_h, cb.inv_vreg, fp.omega_reg,
                 fp.bearings_at_pivot, fp.bearings_per_wheel, cb.guide_contact, an.rails.h, an.rails.length, an._kmin,
                 float(opt.head_wind), cb.k_pivot, cb.train_mass)
        rs = np.zeros(N_RS)
        rs[R_S_PREV] = np.nan
        rs[R_LAPS] = cb.laps          # a train's car starting behind the lap's end: -1
        rs[R_PL_R], rs[R_PL_A] = cb.pivot_load
        return iv, ic, fv, rs, self._ride_arrays(cb, fp, iv, ic, fv, rs)

    def _ride_arrays(self, cb, fp, iv, ic, fv, rs) -> RideArrays:
        brgs = np.array([bearing_vector(fp.wheel_bearing[t]) for t in WHEEL_TYPES])
        radius = np.array([fp.wheel_radius[t] for t in WHEEL_TYPES])
        nw = len(cb.N)
        return RideArrays(iv, ic, fv, rs, cb.fs, cb.csite.astype(np.intp),
                          cb.pbody.astype(np.intp), cb.pbody_force.astype(np.intp), cb.hold,
                          cb.holder_ids.astype(np.intp), cb.P, cb.vel, cb.vel_ref, cb.state, cb.G, cb.fm.mu1,
                          np.zeros(nw), np.zeros(nw), brgs, radius, lubrication_vector(fp.lubrication),
                          cb.fm._tidx.astype(np.intp), bearing_vector(fp.pivot_bearing), cb.N, cb.mu, cb.Frr,
                          cb.Fbr, cb.c_rr, cb.c_br, cb.AFT, cb.is_run, cb.is_guide, cb.pair.astype(np.intp),
                          cb.fstats, cb.ctl.state, cb.ctl.table, cb.ctl.k, cb.p.drag.kernel_args(), cb.k_bearing,
                          cb.wind, np.zeros(3), np.zeros(6), np.array([q for _, q in cb.slide_q], dtype=np.intp),
                          # the slide ranges update RideForces' own arrays (summary: prismatic_travel_pp_m)
                          cb.slide_lo, cb.slide_hi)

    @staticmethod
    def _row_arrays(cb, ext) -> RowArrays:
        w = cb.writer
        units = w.index if w is not None else {}
        names = ("t", "s", "v", "gondola_angle", "gondola_rate", "drag_gondola", "drag_chassis", "ctrl_F", "ctrl_T",
                 "v_ref", "section", "pivot_Mbr", "E_mech", "E_kin", "W_rolling", "W_bearing", "W_drag", "W_control",
                 "follower_drift", "beam_ext_Fx", "beam_ext_Fy", "beam_ext_Fz", "beam_wx", "beam_wy", "beam_wz")
        cols = np.array([units.get(n, 0) for n in names], dtype=np.intp)
        none = np.zeros(0, dtype=np.intp)
        if w is not None:
            col_n, col_frr, col_fbr = cb.col_N, cb.col_Frr, cb.col_Fbr
            load_cols, load_src = cb.load_cols, cb.load_src
            col_slide = np.array([units[name] for name, _ in cb.slide_q], dtype=np.intp)
            rows = w.buf
        else:
            col_n = col_frr = col_fbr = load_cols = load_src = col_slide = none
            rows = np.zeros((1, 1))
        bw = cb.body_writer
        body_rows = bw.buf if bw is not None else np.zeros((1, 1))
        ip = [np.asarray(a, np.intp) for a in (col_n, col_frr, col_fbr, load_cols, load_src)]
        return RowArrays(rows, cols, *ip, ext.flat, body_rows, cb.pose_ids.astype(np.intp), col_slide)

    def _call(self, n, resume, split):
        sim = self.sim
        ucb = sim.compiled_callback
        self.iv[I_USER_CB] = ucb[0] if ucb else 0
        params = ucb[1] if ucb else self.user_params
        return ride_steps(n, resume, split, sim.kernel, *self.loads, self.views, self.rails, self.ride, self.rows,
                          params)

    def run(self, t_stop: float) -> None:
        """Step until t >= t_stop or the ride is done (Simulation.run's count of steps)."""
        sim, cb, ic = self.sim, self.cb, self.ic
        if sim._fresh:
            mujoco.mj_kinematics(sim.model, sim.data)
            sim._fresh = False
            sim._since = sim.reanchor_every
        ic[K_SINCE], ic[K_STEPS], ic[K_APPLIED], ic[K_WARM] = (sim._since, sim.steps, sim._applied,
                                                               sim.anchors._warm)
        for c, r in zip(self.cbs, self.ride, strict=True):
            r.ic[K_ROW] = c.writer.n if c.writer is not None else 0
            r.ic[K_BODY_ROW] = c.body_writer.n if c.body_writer is not None else 0
        left = max(int(round((t_stop - sim.t) / sim.dt)), 0)
        split = bool(sim.callbacks)
        code = DONE_STEPS
        # While it steps: MuJoCo's profiler timers off (mjc.timers_off: 5-8 % of mj_step in
        # clock_gettime) and Python's cycle collector paused (gc_paused).
        with mjc.timers_off(), gc_paused():
            try:
                while left > 0:
                    s0 = ic[K_STEPS]
                    code = self._call(1 if split else min(left, self.CHUNK), False, split)
                    if code == SPLIT:
                        self._sync()
                        for fn in sim.callbacks:
                            fn(sim._ctx)
                        code = self._call(1, True, False)
                    left -= ic[K_STEPS] - s0
                    self._sync()
                    if code > 0:
                        if STALL_BASE <= code < mjc.FAULT_BASE:
                            car, stall = divmod(int(code) - STALL_BASE, 4)
                            c = self.cbs[car]
                            msg = c.ctl.stall_message(stall, sim.t, self.s_unwrapped(car))
                            raise CoasterError(msg if len(self.cbs) == 1 else f"car {car + 1} of the train: {msg}")
                        raise guard_error(int(code), sim)
                    if cb.opt.progress is not None:
                        cb.opt.progress(sim.t, self.s_unwrapped() % cb.L if cb.closed else self.s_unwrapped())
                    if code == RIDE_DONE:
                        break
            finally:
                self._sync()

    def s_unwrapped(self, car: int = 0) -> float:
        rs = self.ride[car].rs
        return float(rs[R_S_PREV] + rs[R_LAPS] * self.cb.L) if not np.isnan(rs[R_S_PREV]) else 0.0

    def _sync(self) -> None:
        """Counters and results back into the Python objects (writers, Simulation, RideForces)."""
        sim, ic = self.sim, self.ic
        sim._since, sim._applied = int(ic[K_SINCE]), bool(ic[K_APPLIED])
        sim.steps = int(ic[K_STEPS])
        sim.anchors._warm = bool(ic[K_WARM])
        for cb, r in zip(self.cbs, self.ride, strict=True):
            self._sync_car(cb, r.ic, r.rs)

    def _sync_car(self, cb, ic, rs) -> None:
        sim = self.sim
        for w, k in ((cb.writer, K_ROW), (cb.body_writer, K_BODY_ROW)):
            if w is not None:
                w.rows += int(ic[k]) - w.n
                w.n = int(ic[k])
                if w.n == len(w.buf):
                    w.flush()
                ic[k] = w.n
        if ic[K_LOADS_STEPS] and cb.car == 0:
            # the last loads (their own copy: the kernel goes on in ext.out); follower forces: of
            # the last step (the same step on the one-step path of Python callbacks)
            ext = sim.extractor
            sim.last = StepLoads(float(rs[R_LOADS_T]), sim.follower_forces.copy(), ext.flat.copy(), ext)
        ic[K_LOADS_STEPS] = 0
        W = cb.W
        W["rolling"], W["bearing"], W["drag"], W["control"] = (float(rs[R_W_ROLL]), float(rs[R_W_BEAR]),
                                                               float(rs[R_W_DRAG]), float(rs[R_W_CTRL]))
        cb.v_max, cb.drift_max = float(rs[R_VMAX]), float(rs[R_DRIFT])
        cb.M, cb.T_br, cb.Dg, cb.Dc = float(rs[R_M]), float(rs[R_TBR]), float(rs[R_DG]), float(rs[R_DC])
        cb.laps = int(rs[R_LAPS])
        cb.s_prev = None if np.isnan(rs[R_S_PREV]) else float(rs[R_S_PREV])
        cb.k = int(ic[K_K])
        cb.done = bool(cb.ctl.state[C_DONE])
        cb.pending = None
