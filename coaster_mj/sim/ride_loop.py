"""The ride's step loop, compiled: the one implementation of a simulation step.

:func:`ride_steps` runs up to ``n_max`` steps inside numba: rail re-anchoring (thesis §2.3),
stage 1 and its guard, every car's forces (thesis §2.4-2.6), a compiled user callback, RK4
stages 2-4 with the loads (:func:`rk4_step`; compliant wheels: ``contact_loop.contact_step``)
and the output rows. Without cars it is the bare Simulation step. It returns to Python when
the ride is done, a buffer is full, a guard or a stall stops it, or (``split``) after the
forces, for the Python callbacks. State and settings are named records.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from coaster_mj.jit import copy_into, njit
from coaster_mj.sim import mjc
from coaster_mj.sim.contact_loop import contact_step
from coaster_mj.sim.control import control_update, section_at
from coaster_mj.sim.drag import drag_forces
from coaster_mj.sim.flex_ride import flex_after_step, flex_forces, flex_on
from coaster_mj.sim.friction import pivot_moment_scalar, wheel_bearing_coeffs
from coaster_mj.sim.kinematics import accumulate_stage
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
    unwrap_s,
    wheel_forces,
    wind_work,
)
from coaster_mj.vehicle.rails import place_anchors

ROWS_PER_CAR = 16        # rail rows per car: 8 followers (2 per bogie, thesis §2.3.1) x (lateral, up)
FOLLOWERS_PER_CAR = 8

# return codes (the guards' fault codes, >= mjc.FAULT_BASE, are passed through as they are)
DONE_STEPS, RIDE_DONE, BUFFER_FULL, SPLIT = 0, -1, -2, -3
STALL_BASE = 50                      # 50 + 4 (car - 1) + control.STALL_* code

_W = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)     # RK4 weights
_C = (0.0, 0.5, 0.5, 1.0)                            # RK4 stage offsets

# The engine's settings and counters (one per Simulation).
ENGINE = np.dtype([
    ("dt", "f8"), ("max_drift", "f8"),                       # time step, the drift guard's limit
    ("rail_h", "f8"), ("rail_length", "f8"), ("kmin", "f8"),  # the rail splines' knot step, length, curvature floor
    ("closed", "i8"), ("reanchor_every", "i8"), ("loads_every", "i8"),
    ("user_cb", "i8"),                                       # address of the compiled user callback (0: none)
    ("since", "i8"),                                         # steps since the last re-anchoring
    ("steps", "i8"), ("applied", "i8"), ("warm", "i8"),      # steps done; forces applied; warm rail projection
    ("force_loads", "i8"),                                   # the next step computes its loads
    ("loads_steps", "i8"), ("loads_t", "f8"),                # steps with loads since the last sync; the last one's t
    # the beam's state for a compiled callback of a bare simulation (ride_state's arguments)
    ("beam", "i8"), ("root", "i8"), ("dof_base", "i8"), ("q_pivot", "i8"), ("dof_pivot", "i8"),
    ("length", "f8"), ("s_offset", "f8"),
])

# What the ride reads every step (ride_kernels.ride_state), also the compiled callback's state.
RIDE_STATE = np.dtype([("s", "f8"), ("v", "f8"), ("theta", "f8"), ("omega", "f8"), ("g_t", "f8"),
                       ("v_com", "f8", 3), ("x_axis", "f8", 3)])

# One car's settings and ride state.
CAR = np.dtype([
    # settings: body, joint, site ids; intervals; switches
    ("beam", "i8"), ("root", "i8"), ("dof_base", "i8"), ("q_pivot", "i8"), ("dof_pivot", "i8"), ("site_pivot", "i8"),
    ("j_pivot", "i8"),                   # the pivot among the loads' joints
    ("row0", "i8"), ("follower0", "i8"),  # its first rail row and first follower
    ("n_force", "i8"), ("n_out", "i8"),  # steps between force refreshes, between rows
    ("friction", "i8"), ("drag", "i8"), ("wind", "i8"), ("writer", "i8"), ("bodies", "i8"),
    ("length", "f8"), ("s_offset", "f8"), ("gondola_h", "f8"), ("inv_vreg", "f8"), ("omega_reg", "f8"),
    ("bearings_at_pivot", "f8"), ("bearings_per_wheel", "f8"), ("guide_contact", "f8"), ("head_wind", "f8"),
    ("k_pivot", "f8"), ("train_mass", "f8"),
    # counters
    ("step", "i8"), ("row", "i8"), ("body_row", "i8"), ("force_loads", "i8"), ("prev_ctl", "i8"),
    ("held", "i8"), ("has_loads", "i8"),
    # unwrapped s: last raw s (nan: none yet) and laps; the work integrals [J]
    ("s_prev", "f8"), ("laps", "f8"),
    ("w_rolling", "f8"), ("w_bearing", "f8"), ("w_drag", "f8"), ("w_control", "f8"),
    # last step's control force (world), beam CoM velocity, torque and spin rate (the control work)
    ("prev_force", "f8", 3), ("prev_vcom", "f8", 3), ("prev_torque", "f8"), ("prev_omega", "f8"),
    ("held_omega", "f8"), ("held_t", "f8"),   # spin rate and time at the last force refresh
    ("m_pivot", "f8"), ("t_pivot", "f8"),      # pivot bearing moment, its torque on the spin
    ("drag_gondola", "f8"), ("drag_chassis", "f8"), ("c_gondola", "f8"), ("c_chassis", "f8"),
    ("v_max", "f8"), ("drift_max", "f8"),
    ("pivot_radial", "f8"), ("pivot_axial", "f8"), ("pivot_load", "f8", 3),  # the pivot load the bearing uses
    ("s", "f8"), ("v", "f8"), ("theta", "f8"), ("omega", "f8"),             # this step's (s unwrapped)
])

# The timeseries.parquet columns of the per-step values (their place in a row).
COLUMNS = np.dtype([(n, "i8") for n in (
    "t", "s", "v", "gondola_angle", "gondola_rate", "drag_gondola", "drag_chassis", "ctrl_F", "ctrl_T", "v_ref",
    "section", "pivot_Mbr", "E_mech", "E_kin", "W_rolling", "W_bearing", "W_drag", "W_control", "follower_drift")]
    + [("beam", "i8", 6)])
BEAM_COLUMNS = ("beam_ext_Fx", "beam_ext_Fy", "beam_ext_Fz", "beam_wx", "beam_wy", "beam_wz")


class LoopViews(NamedTuple):
    """MuJoCo's function addresses, the mjData / mjModel views the loop reads and writes, the
    engine's record and the compiled callback's state."""

    engine: np.ndarray          # (1,) ENGINE
    cb_state: np.ndarray        # (1,) RIDE_STATE of a bare simulation's compiled callback
    fwd_position: int           # mj_fwdPosition
    fwd_velocity: int           # mj_fwdVelocity
    energy_pos: int             # mj_energyPos
    energy_vel: int             # mj_energyVel
    time: np.ndarray            # (1,) view of d.time (mjc.data_views)
    efc: np.ndarray             # efc_force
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
    """One car's ride: its record (:data:`CAR`), the force points (its wheel contacts, then the
    gondola's spin-axis point and the beam CoM, where the drag acts) and the laws' arrays."""

    car: np.ndarray             # (1,) CAR
    state: np.ndarray           # (1,) RIDE_STATE of this step
    fs_anchor: np.ndarray       # follower s at the last re-anchoring
    csite: np.ndarray           # wheel contact sites
    pbody: np.ndarray           # body whose velocity each force point has
    pbody_force: np.ndarray     # body each point force acts on
    hold: np.ndarray            # its row among holder_ids
    holder_ids: np.ndarray
    P: np.ndarray               # force points (world)
    vel: np.ndarray             # their velocities
    vel_ref: np.ndarray         # ... at the last refresh
    Gm: np.ndarray              # wheel assignment matrix (eq. J.3-J.5)
    mu1: np.ndarray
    A: np.ndarray               # bearing coefficients per wheel
    B: np.ndarray
    brgs: np.ndarray            # (3,) friction.BEARING: the bearing of each wheel type
    radius: np.ndarray
    lub: np.ndarray             # (1,) friction.LUBRICANT
    tidx: np.ndarray            # wheel type index
    pivot_brg: np.ndarray       # (1,) friction.BEARING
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
    fstats: np.ndarray          # (1,) ride_kernels.FRICTION_STATS
    ctl: np.ndarray             # (1,) controller state (control.CONTROL)
    sec: np.ndarray             # sections (control.SECTION)
    gains: np.ndarray           # (1,) controller settings (control.GAINS)
    drag: tuple                 # DragTable
    k_bearing: np.ndarray       # bearing multipliers per wheel (operating factors)
    wind: np.ndarray
    w_air: np.ndarray           # air velocity of the held drag
    beam_x: np.ndarray          # a row's beam columns (6,)
    slide_q: np.ndarray         # prismatic followers' qpos addresses
    slide_lo: np.ndarray
    slide_hi: np.ndarray
    flex: tuple                 # flex_ride.FlexArrays: the flexible beam (switched off: rigid)


class RowArrays(NamedTuple):
    """The writers' row buffers and where each value goes (timeseries / bodies.parquet)."""

    rows: np.ndarray
    cols: np.ndarray            # (1,) COLUMNS
    col_n: np.ndarray
    col_frr: np.ndarray
    col_fbr: np.ndarray
    load_cols: np.ndarray       # loads columns ...
    load_src: np.ndarray        # ... and their place in the step's flat loads
    flat: np.ndarray            # the flat loads array behind LoadOut
    body_rows: np.ndarray
    pose_ids: np.ndarray
    pos_cols: np.ndarray        # (bodies, 3) bodies.parquet columns of each body's position ...
    quat_cols: np.ndarray       # (bodies, 4) ... and orientation
    col_slide: np.ndarray


@njit
def ride_steps(n_max, resume, split, k, las, los, dv, rails, cars, rows, user_params, contact=None):
    """Up to n_max steps; returns DONE_STEPS, RIDE_DONE, BUFFER_FULL, SPLIT, a guard code or
    STALL_BASE + 4 car + stall code. ``resume``: go on after the forces of a step that returned
    SPLIT. ``k``: StepArrays; ``las``, ``los``: per car LoadArrays, LoadOut; ``dv``: LoopViews;
    ``cars``, ``rows``: per car RideArrays, RowArrays (lead car first) or None; ``contact``: a
    compliant car's contact_loop.ContactArrays or None (the rail rows)."""
    e = dv.engine[0]
    dt = e.dt
    flex = False
    if cars is not None:
        flex = flex_on(cars)
    for _ in range(n_max):
        if not resume:
            # --- re-anchor the rails, clear the last step's forces, stage 1 ---
            if e.since >= e.reanchor_every:
                place_anchors(rails.c, e.rail_h, e.rail_length, e.closed != 0, rails.rail, dv.site_xpos,
                              rails.site, rails.s, rails.ds, e.warm != 0, 1, e.kmin, rails.len0,
                              rails.point, rails.normals, rails.sign, dv.mocap_pos, dv.eq_data)
                e.warm = 1
                e.since = 0
            e.since += 1
            if e.applied:
                dv.xfrc.fill(0.0)
                dv.qfrc.fill(0.0)
                e.applied = 0
            mjc.call_md(dv.fwd_position, k.m, k.d)
            mjc.call_md(dv.fwd_velocity, k.m, k.d)
            code = mjc.position_fault(k.guard[0], dv.efc, k.warn, k.warn0, k.qpos, k.qvel, dv.efc_pos, e.max_drift)
            if code != 0:
                return code
            if cars is not None:
                nc = len(cars)
                if nc > 1:
                    share_control_mass(cars)
                for c in range(nc):
                    code = ride_forces(k, dv, cars[c], dv.time[0], dt)
                    if code != 0:
                        return code + 4 * c
                if nc > 1:
                    share_section_force(cars)
                for c in range(nc):
                    apply_ride_forces(k, dv, cars[c], rows[c], dv.time[0])
                if flex:
                    flex_forces(cars, dv.xmat, dv.xfrc)
                e.applied = 1
            if split:
                return SPLIT
        resume = False
        if e.user_cb != 0:
            if cars is not None:
                st = cars[0].state
            else:
                st = dv.cb_state
                ride_state(rails.s, e.length, e.closed != 0, e.s_offset, dv.xmat, k.qpos, k.qvel, dv.cvel, dv.xipos,
                           dv.subtree_com, e.beam, e.root, e.dof_base, e.q_pivot, e.dof_pivot, st[0])
            mjc.call_dpppp(e.user_cb, dv.time[0], st.ctypes.data, dv.xfrc.ctypes.data, dv.qfrc.ctypes.data,
                           user_params.ctypes.data)
            e.applied = 1
        # --- the acceleration stage, stages 2-4, the update, the loads ---
        if contact is None:
            mjc.call_mdii(k.forward_skip, k.m, k.d, mjc.STAGE_VEL, 0)
        le = e.loads_every
        want = (le > 0 and e.steps % le == 0) or e.force_loads != 0
        if cars is not None:
            for c in range(len(cars)):
                want = want or cars[c].car[0].force_loads != 0
        t0 = dv.time[0]
        if contact is None:
            code = rk4_step(k, dv.efc, want, las, los)
        else:
            code = contact_step(k, dv, contact, want, las, los)
        if code != 0:
            return code
        dv.time[0] = t0 + dt
        if flex:
            flex_after_step(cars, k, las, dv.efc, t0)
        full = False
        if want:
            e.loads_steps += 1
            e.loads_t = t0
            e.force_loads = 0
            if cars is not None:
                for c in range(len(cars)):
                    full = commit_loads(cars[c], rows[c], los[c]) or full
        e.steps += 1
        if cars is not None:
            done = True
            for c in range(len(cars)):
                done = done and cars[c].ctl[0].done != 0.0
            if done:
                return RIDE_DONE
        if full:
            return BUFFER_FULL
    return DONE_STEPS


@njit
def rk4_step(k, efc, loads, las, los):
    """Stages 2-4 of the classical RK4 step and its update, stage 1 being in mjData already.

    Stage i starts from q0 (+) c_i dt vel[i-1], v0 + c_i dt acc[i-1] (``mj_integratePos``), as
    MuJoCo's own RK4; the step applies the (1, 2, 2, 1)/6 means of the stage velocities,
    accelerations and row forces (docs/physics.md §2). Follower reaction: -sign f along the rail
    normal. ``loads``: every stage's loads into ``los`` (:func:`accumulate_stage`). A stage fault
    (:func:`mjc.stage_fault`) puts (q0, v0) back and returns the code, stage in bits 40-47."""
    m, d, dt = k.m, k.d, k.dt
    qpos, qvel, qacc, q0, v0, acc, vel, efcs, vsum = k.qpos, k.qvel, k.qacc, k.q0, k.v0, k.acc, k.vel, k.efcs, k.vsum
    nv = qvel.shape[0]
    nr = efcs.shape[1]
    copy_into(q0, qpos)
    copy_into(v0, qvel)
    for i in range(4):
        if i > 0:
            mjc.rk4_stage_state(k.integrate_pos, m, qpos, qvel, q0, v0, vel[i - 1], acc[i - 1], _C[i] * dt)
            mjc.call_mdii(k.forward_skip, m, d, mjc.STAGE_NONE, 0)
        fault = mjc.stage_fault(k.guard[0], efc, k.warn, k.warn0, qpos, qvel, k.qfrc_smooth, k.qacc_smooth, qacc)
        if fault:
            copy_into(qpos, q0)
            copy_into(qvel, v0)
            return fault | (i << 40)
        copy_into(vel[i], qvel)
        copy_into(acc[i], qacc)
        copy_into(efcs[i], efc)
        if loads:
            mjc.call_md(k.rne_post_constraint, m, d)
            for c in range(len(las)):
                accumulate_stage(_W[i], i == 0, efc, las[c], los[c])
    for j in range(nv):
        vsum[j] = _W[0] * vel[0, j] + _W[1] * vel[1, j] + _W[2] * vel[2, j] + _W[3] * vel[3, j]
    copy_into(qpos, q0)
    mjc.call_mppd(k.integrate_pos, m, qpos.ctypes.data, vsum.ctypes.data, dt)
    for j in range(nv):
        qvel[j] = v0[j] + dt * (_W[0] * acc[0, j] + _W[1] * acc[1, j] + _W[2] * acc[2, j] + _W[3] * acc[3, j])
    ff, sign, fc = k.ff, k.sign, k.fc
    nf = 2 * ff.shape[0]              # rows (lateral, up) of every follower, then the drawbars
    for j in range(nr):
        f = _W[0] * efcs[0, j] + _W[1] * efcs[1, j] + _W[2] * efcs[2, j] + _W[3] * efcs[3, j]
        if j < nf:
            ff[j // 2, j % 2] = -f * sign[j // 2, j % 2]
        else:
            fc[j - nf] = f
    return 0


@njit
def share_control_mass(cars):
    """A train: a section's controller (drive tyres, chain, brake fins, station tyres) commands
    the train's acceleration and the cars in it share its force equally: each car's control
    mass is the train's mass over the cars in its section (by its s of the last step), else a
    loop tuned for one car would see a plant several times heavier and wind its integral up.
    The force limits scale with it (a chain dog pulls the whole train)."""
    nc = len(cars)
    idx = np.empty(nc, np.int64)
    for c in range(nc):
        r = cars[c]
        s = r.car[0].s_prev
        if np.isnan(s):
            s = r.gains[0].s0
        idx[c] = section_at(r.sec, r.gains[0].length, s)
    for c in range(nc):
        n = 0
        for j in range(nc):
            if idx[j] == idx[c]:
                n += 1
        cars[c].gains[0].mass = cars[c].car[0].train_mass / n


@njit
def share_section_force(cars):
    """A train: the first car in a section (cars are in train order) runs its controller; the
    others in it apply the same force (share_control_mass) and carry its integral, so that the
    next car in line takes over without a jump. Each car's gondola hold stays its own."""
    nc = len(cars)
    for c in range(1, nc):
        cs = cars[c].ctl[0]
        for j in range(c):
            lead = cars[j].ctl[0]
            if int(lead.cur) == int(cs.cur):
                cs.force = lead.force
                cs.v_ref = lead.v_ref
                cs.speed_i = lead.speed_i
                break


@njit
def commit_loads(r, w, lo):
    """A car's loads of the step just done: the pivot load for its bearing and, if its row was
    staged, the row's loads (the row is then complete). True when a writer's buffer is full."""
    p = r.car[0]
    for a in range(3):
        p.pivot_load[a] = lo.joint[p.j_pivot, 0, a]
    p.has_loads = 1
    full = False
    if p.force_loads != 0 and p.writer != 0:     # the staged row's loads: commit it
        row = p.row
        for j in range(len(w.load_cols)):
            w.rows[row, w.load_cols[j]] = w.flat[w.load_src[j]]
        p.row = row + 1
        full = p.row == w.rows.shape[0] or p.body_row == w.body_rows.shape[0]
    p.force_loads = 0
    return full


@njit
def ride_forces(k, dv, r, t, dt):
    """A car's step after stage 1: its ride state, the work of the last step's control force and
    of the held forces, friction and drag refreshed every ``n_force`` steps, the motion control.
    Returns 0 or STALL_BASE + code."""
    p, st, cs = r.car[0], r.state[0], r.ctl[0]
    vel, vel_ref = r.vel, r.vel_ref
    in_wind = p.wind != 0 and p.drag != 0
    ride_state(r.fs_anchor, p.length, dv.engine[0].closed != 0, p.s_offset, dv.xmat, k.qpos, k.qvel, dv.cvel,
               dv.xipos, dv.subtree_com, p.beam, p.root, p.dof_base, p.q_pivot, p.dof_pivot, st)
    v, th, om, vc = st.v, st.theta, st.omega, st.v_com
    s, p.laps = unwrap_s(st.s, p.s_prev, p.laps, p.length, dv.engine[0].closed != 0)
    p.s_prev = st.s
    if p.prev_ctl:           # work of last step's control force and gondola torque (trapezoid)
        pf, pw = p.prev_force, p.prev_vcom
        p.w_control += 0.5 * dt * (pf[0] * (pw[0] + vc[0]) + pf[1] * (pw[1] + vc[1]) + pf[2] * (pw[2] + vc[2])
                                   + p.prev_torque * (p.prev_omega + om))
    if p.step % p.n_force == 0:
        point_velocities(dv.site_xpos, dv.xipos, dv.cvel, dv.subtree_com, dv.xmat, r.csite, p.site_pivot,
                         p.gondola_h, p.beam, p.root, r.pbody, r.P, vel)
        if p.held:           # work of the forces held since the last refresh (trapezoid)
            w_rr, w_br, w_dr = held_work(vel_ref, vel, r.c_rr, r.c_br, p.c_gondola, p.c_chassis)
            h = 0.5 * (t - p.held_t)
            p.w_rolling += h * w_rr
            p.w_bearing += h * (w_br + p.t_pivot * (p.held_omega + om))
            p.w_drag += h * w_dr
            if in_wind:      # the held drag is c (v_ref - w): its -c w part's work
                p.w_drag -= h * wind_work(r.w_air, vel_ref, vel, len(r.N), p.c_gondola, p.c_chassis)
        refresh_forces(r, dv, k.ff[p.follower0:p.follower0 + FOLLOWERS_PER_CAR], v, th, om)
        for i in range(vel.shape[0]):
            for a in range(3):
                vel_ref[i, a] = vel[i, a]
        p.held_omega, p.held_t = om, t
        p.held = 1
    # motion control (the forces go in after every car's control: apply_ride_forces)
    code = control_update(cs, r.sec, r.gains[0], t, dt, s, v, st.g_t, th, om)
    if code:
        return STALL_BASE + code
    p.s, p.v, p.theta, p.omega = s, v, th, om
    return 0


@njit
def apply_ride_forces(k, dv, r, w, t):
    """The rest of a car's step (after every car's control): the held point forces, the control
    force and the pivot torque into MuJoCo's applied forces, the row at output steps."""
    p, st, cs = r.car[0], r.state[0], r.ctl[0]
    vc, x = st.v_com, st.x_axis
    kk = p.step
    force, torque = cs.force, cs.torque
    apply_forces(dv.xfrc, dv.qfrc, r.holder_ids, r.AFT, p.beam, force, x[0], x[1], x[2], p.dof_pivot,
                 torque + p.t_pivot)
    for a in range(3):
        p.prev_force[a] = force * x[a]
        p.prev_vcom[a] = vc[a]
    p.prev_torque, p.prev_omega = torque, p.omega
    p.prev_ctl = 1
    if kk % p.n_out == 0:
        stage_row(k, dv, r, w, t, force, torque)
    if abs(p.v) > p.v_max:
        p.v_max = abs(p.v)
    p.step = kk + 1


@njit
def refresh_forces(r, dv, ff, v, th, om):
    """Friction and drag of this step from the previous step's loads, with the operating factors:
    the wheels' bearing coefficients at speed v and the pivot's moment (eq. 2.5, App. F), the drag
    on the air-relative velocity (eq. 2.6, §2.5), the wheel loads and resistances (eq. J.3-J.5,
    2.3-2.5) and every point force's wrench (ride_kernels.wheel_forces)."""
    p = r.car[0]
    A, B, N, vel, dr = r.A, r.B, r.N, r.vel, r.drag
    gond, chas = len(N), len(N) + 1         # the drag points among the force points
    friction = p.friction != 0
    if friction:
        wheel_bearing_coeffs(v, r.brgs, r.radius, r.lub[0], p.bearings_per_wheel, r.tidx, A, B)
        for i in range(len(A)):          # x * 1.0 == x: the default ride is unchanged
            A[i] *= r.k_bearing[i]
            B[i] *= r.k_bearing[i]
        if p.has_loads:
            p.pivot_radial = norm3(p.pivot_load[0], p.pivot_load[1], 0.0, 2)
            p.pivot_axial = abs(p.pivot_load[2])
        p.m_pivot = pivot_moment_scalar(p.pivot_radial, p.pivot_axial, om, r.pivot_brg[0], r.lub[0],
                                        p.bearings_at_pivot) * p.k_pivot
        p.t_pivot = -p.m_pivot * np.tanh(om / p.omega_reg)
    else:
        p.m_pivot = p.t_pivot = 0.0
    in_wind = p.wind != 0 and p.drag != 0
    if in_wind:
        air_velocity(dv.xmat, p.beam, r.wind, p.head_wind, r.w_air)
        sg, sc, yaw = relative_flow(vel, len(N), dv.xmat, p.beam, r.w_air)
    else:                                   # still air: th - 0.0 == th
        sg = norm3(vel[gond, 0], vel[gond, 1], vel[gond, 2], 3)
        sc = norm3(vel[chas, 0], vel[chas, 1], vel[chas, 2], 3)
        yaw = 0.0
    if p.drag != 0:
        p.drag_gondola, p.drag_chassis = drag_forces(dr.x0, dr.c0, dr.x90, dr.c90, dr.xa, dr.ca, dr.rho,
                                                     dr.cd_chassis, dr.area_chassis, sg, th - yaw, sc)
        p.c_gondola, p.c_chassis = -p.drag_gondola / max(sg, 1e-12), -p.drag_chassis / max(sc, 1e-12)
    else:
        p.drag_gondola = p.drag_chassis = p.c_gondola = p.c_chassis = 0.0
    wheel_forces(r.Gm, ff, vel, r.P, dv.xipos, r.pbody_force, r.hold, r.mu1, A, B, p.inv_vreg, friction,
                 p.c_gondola, p.c_chassis, N, r.mu, r.Frr, r.Fbr, r.c_rr, r.c_br, r.AFT)
    if in_wind:
        add_wind_forces(r.AFT, r.hold, r.pbody_force, r.P, dv.xipos, len(N), p.c_gondola, p.c_chassis, r.w_air)


@njit
def stage_row(k, dv, r, w, t, force, torque):
    """An output row at this step's start; its loads columns follow after the step's RK4 stages
    (the loads of this step, :func:`commit_loads`)."""
    p, cs, sec = r.car[0], r.ctl[0], r.sec
    N, qpos, slide_q, cols = r.N, k.qpos, r.slide_q, w.cols[0]
    mjc.call_md(dv.energy_pos, k.m, k.d)
    mjc.call_md(dv.energy_vel, k.m, k.d)
    drift = max_drift(dv.efc_pos[p.row0:p.row0 + ROWS_PER_CAR])
    p.drift_max = max(p.drift_max, drift)
    friction_stats(N, r.mu, r.mu1, r.is_run, r.is_guide, r.pair, p.guide_contact, r.fstats[0])
    for j in range(len(slide_q)):    # the prismatic followers' travel range over the rows
        q = qpos[slide_q[j]]
        r.slide_lo[j] = min(r.slide_lo[j], q)
        r.slide_hi[j] = max(r.slide_hi[j], q)
    p.force_loads = 1                # the pivot load for the bearing, and the row's loads
    if p.writer == 0:
        return
    row = w.rows[p.row]
    row.fill(np.nan)
    row[cols.t], row[cols.s], row[cols.v] = t, p.s, p.v
    row[cols.gondola_angle], row[cols.gondola_rate] = p.theta, p.omega
    for i in range(len(N)):
        row[w.col_n[i]], row[w.col_frr[i]], row[w.col_fbr[i]] = N[i], r.Frr[i], r.Fbr[i]
    row[cols.drag_gondola], row[cols.drag_chassis] = p.drag_gondola, p.drag_chassis
    row[cols.ctrl_F], row[cols.ctrl_T], row[cols.v_ref] = force, torque, cs.v_ref
    beam_x = r.beam_x
    beam_row(dv.xmat, dv.cvel, p.beam, p.c_chassis, r.vel_ref, len(N), r.w_air, force, beam_x)
    for a in range(6):
        row[cols.beam[a]] = beam_x[a]
    for j in range(len(slide_q)):
        row[w.col_slide[j]] = qpos[slide_q[j]]
    cur = int(cs.cur)
    row[cols.section] = sec[cur].type if cur >= 0 else -1.0
    row[cols.pivot_Mbr] = p.m_pivot
    energy = dv.energy                # (potential, kinetic)
    row[cols.E_mech] = energy[0] + energy[1]
    row[cols.E_kin] = energy[1]
    row[cols.W_rolling], row[cols.W_bearing] = p.w_rolling, p.w_bearing
    row[cols.W_drag], row[cols.W_control] = p.w_drag, p.w_control
    row[cols.follower_drift] = drift
    if p.bodies != 0:
        pr = w.body_rows[p.body_row]
        pr[0] = t
        xpos, xquat = dv.xpos, dv.xquat
        for i in range(len(w.pose_ids)):
            b = w.pose_ids[i]
            for a in range(3):
                pr[w.pos_cols[i, a]] = xpos[b, a]
            for a in range(4):
                pr[w.quat_cols[i, a]] = xquat[b, a]
        p.body_row += 1
