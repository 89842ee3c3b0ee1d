"""The ride's step loop compiled: many RK4 steps with the ride physics per call (issue 19).

One call of :func:`ride_steps` runs up to ``n_max`` steps of :class:`coaster_mj.sim.engine.Simulation`
with the ride callback of :class:`coaster_mj.sim.ride.RideForces`, all inside numba: the rail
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

import numpy as np

from coaster_mj.jit import njit
from coaster_mj.sim import mjc
from coaster_mj.sim.control import C_DONE, C_F, C_T, C_VREF, control_update
from coaster_mj.sim.drag import drag_forces
from coaster_mj.sim.engine import rk4_step
from coaster_mj.sim.friction import pivot_moment_scalar, wheel_bearing_coeffs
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
STALL_BASE = 50                      # 50 + control.STALL_* code

# integer settings / counters (iv: fixed, ic: counters in place)
(I_BEAM, I_ROOT, I_DOF_BASE, I_Q_PIVOT, I_DOF_PIVOT, I_SITE_PIVOT, I_REANCHOR, I_NFORCE, I_NOUT, I_FRICTION,
 I_DRAG, I_WRITER, I_BODIES, I_J_PIVOT, I_CLOSED, I_USER_CB, I_LOADS_EVERY, I_WIND) = range(18)
N_IV = 18
(K_SINCE, K_STEPS, K_APPLIED, K_K, K_WARM, K_ROW, K_BODY_ROW, K_FORCE_LOADS, K_PREV_CTL, K_HELD, K_HAS_LOADS,
 K_LOADS_STEPS) = range(12)
N_IC = 12
# float settings (fv) and ride state (rs)
(F_DT, F_MAX_DRIFT, F_LENGTH, F_S_OFFSET, F_GONDOLA_H, F_INV_VREG, F_OMEGA_REG, F_N_PIVOT, F_NB, F_GUIDE_N,
 F_RAIL_H, F_RAIL_L, F_KMIN, F_HEAD_WIND, F_K_PIVOT) = range(15)
N_FV = 15
(R_S_PREV, R_LAPS, R_W_ROLL, R_W_BEAR, R_W_DRAG, R_W_CTRL, R_PF0, R_PF1, R_PF2, R_PW0, R_PW1, R_PW2, R_PT, R_POM,
 R_HOM, R_HT, R_M, R_TBR, R_DG, R_DC, R_CG, R_CC, R_VMAX, R_DRIFT, R_PL_R, R_PL_A, R_LP0, R_LP1, R_LP2,
 R_LOADS_T) = range(30)
N_RS = 30
# row column slots (cols)
(O_T, O_S, O_V, O_TH, O_OM, O_DG, O_DC, O_F, O_TQ, O_VREF, O_SEC, O_MBR, O_EMECH, O_EKIN, O_WR, O_WB, O_WD, O_WC,
 O_DRIFT, O_BEAM_FX, O_BEAM_FY, O_BEAM_FZ, O_BEAM_WX, O_BEAM_WY, O_BEAM_WZ) = range(25)


@njit
def ride_steps(n_max, resume, split, fns, m, d, views_time,
               # guards (mjc.guard_of, the warning counters and their values at the placement)
               guard, warnings, warn0, qfrc_smooth, qacc_smooth,
               # engine arrays
               qpos, qvel, qacc, efc, efc_pos, xfrc, qfrc, site_xpos, xipos, xmat, cvel, subtree_com, energy,
               xpos, xquat, mocap_pos, eq_data, q0, v0, acc, vel4, efcs, vsum, ff,
               # rails
               rail_c, rail_rail, rail_site, rail_s, rail_ds, rail_len0, rail_point, rail_normals, rail_sign,
               # loads (LoadExtractor.args and .out, and the flat array behind .out)
               cacc, cfrc, x_ximat, site_xmat, l_beam, l_tree, l_jc, l_jp, l_rot, l_rot_mass, l_sel, l_ib, l_sites,
               l_followers, l_q_rear, l_inertia, l_gravity, out_j, out_spec, out_al, out_pmp, out_beam, out_fw,
               out_theta, flat,
               # ride
               iv, ic, fv, rs, fs_anchor, csite, pbody, pbody_force, hold, holder_ids, P, pvel, pvel_ref, st,
               Gm, mu1, A, B, brgs, radius, lub, tidx, pivot_brg, N, mu, Frr, Fbr, c_rr, c_br, AFT,
               is_run, is_guide, pair, fstats, cs, sec, kctl, drag_x0, drag_c0, drag_x90, drag_c90, drag_xa,
               drag_ca, rho, cd_ch, area_ch,
               # rows
               rows, cols, col_n, col_frr, col_fbr, load_cols, load_src, body_rows, pose_ids,
               # operating factors (issue 18), the beam's and the sliders' row columns (issue 14)
               k_bearing, wind, w_air, beam_x, slide_q, slide_lo, slide_hi, col_slide, user_params):
    """Up to n_max ride steps (see the module docstring); returns a code (DONE_STEPS, RIDE_DONE,
    BUFFER_FULL, SPLIT, a guard code, STALL_BASE + stall code). ``resume``: the previous call
    returned SPLIT, the step goes on after its forces."""
    dt = fv[F_DT]
    for _ in range(n_max):
        if not resume:
            # --- engine: re-anchor the rails, clear the last step's forces, stage 1 ---
            if ic[K_SINCE] >= iv[I_REANCHOR]:
                place_anchors(rail_c, fv[F_RAIL_H], fv[F_RAIL_L], iv[I_CLOSED] != 0, rail_rail, site_xpos,
                              rail_site, rail_s, rail_ds, ic[K_WARM] != 0, 1, fv[F_KMIN], rail_len0, rail_point,
                              rail_normals, rail_sign, mocap_pos, eq_data)
                ic[K_WARM] = 1
                ic[K_SINCE] = 0
            ic[K_SINCE] += 1
            if ic[K_APPLIED]:
                xfrc.fill(0.0)
                qfrc.fill(0.0)
                ic[K_APPLIED] = 0
            mjc.call_md(fns[0], m, d)
            mjc.call_md(fns[1], m, d)
            code = mjc.position_fault(guard, efc, warnings, warn0, qpos, qvel, efc_pos, fv[F_MAX_DRIFT])
            if code != 0:
                return code
            code = ride_forces(fns, m, d, views_time[0], dt, iv, ic, fv, rs, fs_anchor, qpos, qvel, xfrc, qfrc,
                               site_xpos, xipos, xmat, cvel, subtree_com, energy, efc_pos, xpos, xquat, ff,
                               csite, pbody, pbody_force, hold, holder_ids, P, pvel, pvel_ref, st, Gm, mu1, A, B,
                               brgs, radius, lub, tidx, pivot_brg, N, mu, Frr, Fbr, c_rr, c_br, AFT, is_run,
                               is_guide, pair, fstats, cs, sec, kctl, drag_x0, drag_c0, drag_x90, drag_c90,
                               drag_xa, drag_ca, rho, cd_ch, area_ch, rows, cols, col_n, col_frr, col_fbr,
                               body_rows, pose_ids, k_bearing, wind, w_air, beam_x, slide_q, slide_lo, slide_hi,
                               col_slide)
            if code != 0:
                return code
            ic[K_APPLIED] = 1
            if split:
                return SPLIT
        resume = False
        if iv[I_USER_CB] != 0:
            mjc.call_dpppp(iv[I_USER_CB], views_time[0], st.ctypes.data, xfrc.ctypes.data, qfrc.ctypes.data,
                           user_params.ctypes.data)
        # --- engine: the acceleration stage, stages 2-4, the update, the loads ---
        mjc.call_mdii(fns[2], m, d, mjc.STAGE_VEL, 0)
        le = iv[I_LOADS_EVERY]
        want = ic[K_FORCE_LOADS] != 0 or (le > 0 and ic[K_STEPS] % le == 0)
        t0 = views_time[0]
        code = rk4_step(fns[2], fns[3], fns[4], m, d, dt, qpos, qvel, qacc, efc, q0, v0, acc, vel4, efcs, vsum,
                        rail_sign, ff, want, guard, warnings, warn0, qfrc_smooth, qacc_smooth, cacc, cfrc, cvel,
                        xipos, xpos, xmat, x_ximat, subtree_com, site_xpos, site_xmat, qpos, mocap_pos, xfrc,
                        l_beam, l_tree, l_jc, l_jp, l_rot, l_rot_mass, l_sel, l_ib, l_sites, l_followers, l_q_rear,
                        l_inertia, l_gravity, out_j, out_spec, out_al, out_pmp, out_beam, out_fw, out_theta)
        if code != 0:
            return code
        views_time[0] = t0 + dt
        full = False
        if want:
            rs[R_LP0] = out_j[iv[I_J_PIVOT], 0, 0]
            rs[R_LP1] = out_j[iv[I_J_PIVOT], 0, 1]
            rs[R_LP2] = out_j[iv[I_J_PIVOT], 0, 2]
            rs[R_LOADS_T] = t0
            ic[K_HAS_LOADS] = 1
            ic[K_LOADS_STEPS] += 1
            if ic[K_FORCE_LOADS] != 0 and iv[I_WRITER] != 0:     # the staged row's loads: commit it
                r = ic[K_ROW]
                for j in range(len(load_cols)):
                    rows[r, load_cols[j]] = flat[load_src[j]]
                ic[K_ROW] = r + 1
                full = ic[K_ROW] == rows.shape[0] or ic[K_BODY_ROW] == body_rows.shape[0]
            ic[K_FORCE_LOADS] = 0
        ic[K_STEPS] += 1
        if cs[C_DONE] != 0.0:
            return RIDE_DONE
        if full:
            return BUFFER_FULL
    return DONE_STEPS


@njit
def ride_forces(fns, m, d, t, dt, iv, ic, fv, rs, fs_anchor, qpos, qvel, xfrc, qfrc, site_xpos, xipos, xmat, cvel,
                subtree_com, energy, efc_pos, xpos, xquat, ff, csite, pbody, pbody_force, hold, holder_ids, P, vel,
                vel_ref, st, Gm, mu1, A, B, brgs, radius, lub, tidx, pivot_brg, N, mu, Frr, Fbr, c_rr, c_br, AFT,
                is_run, is_guide, pair, fstats, cs, sec, kctl, drag_x0, drag_c0, drag_x90, drag_c90, drag_xa,
                drag_ca, rho, cd_ch, area_ch, rows, cols, col_n, col_frr, col_fbr, body_rows, pose_ids, k_bearing,
                wind, w_air, beam_x, slide_q, slide_lo, slide_hi, col_slide):
    """One step of the ride callback (ride.py, :meth:`RideForces.__call__`, items 1-5 of its
    docstring), on the start-of-step state after stage 1. Returns 0 or STALL_BASE + code."""
    L = fv[F_LENGTH]
    closed = iv[I_CLOSED] != 0
    in_wind = iv[I_WIND] != 0 and iv[I_DRAG] != 0
    ride_state(fs_anchor, L, closed, fv[F_S_OFFSET], xmat, qpos, qvel, cvel, xipos, subtree_com, iv[I_BEAM],
               iv[I_ROOT], iv[I_DOF_BASE], iv[I_Q_PIVOT], iv[I_DOF_PIVOT], st)
    s_raw, v, th, om, g_t = st[0], st[1], st[2], st[3], st[4]
    vc0, vc1, vc2, x0, x1, x2 = st[5], st[6], st[7], st[8], st[9], st[10]
    # unwrap s over laps (RideForces.unwrap)
    if closed and not np.isnan(rs[R_S_PREV]) and s_raw - rs[R_S_PREV] < -0.5 * L:
        rs[R_LAPS] += 1.0
    rs[R_S_PREV] = s_raw
    s = s_raw + rs[R_LAPS] * L
    if ic[K_PREV_CTL]:       # work of last step's control force and gondola torque
        rs[R_W_CTRL] += 0.5 * dt * (rs[R_PF0] * (rs[R_PW0] + vc0) + rs[R_PF1] * (rs[R_PW1] + vc1)
                                    + rs[R_PF2] * (rs[R_PW2] + vc2) + rs[R_PT] * (rs[R_POM] + om))
    k = ic[K_K]
    if k % iv[I_NFORCE] == 0:
        point_velocities(site_xpos, xipos, cvel, subtree_com, xmat, csite, iv[I_SITE_PIVOT], fv[F_GONDOLA_H],
                         iv[I_BEAM], iv[I_ROOT], pbody, P, vel)
        if ic[K_HELD]:       # work of the forces held since the last refresh (trapezoid)
            w_rr, w_br, w_dr = held_work(vel_ref, vel, c_rr, c_br, rs[R_CG], rs[R_CC])
            h = 0.5 * (t - rs[R_HT])
            rs[R_W_ROLL] += h * w_rr
            rs[R_W_BEAR] += h * (w_br + rs[R_TBR] * (rs[R_HOM] + om))
            rs[R_W_DRAG] += h * w_dr
            if in_wind:      # the held drag is c (v_ref - w): its -c w part's work
                rs[R_W_DRAG] -= h * wind_work(w_air, vel_ref, vel, len(N), rs[R_CG], rs[R_CC])
        refresh_forces(iv, ic, fv, rs, v, th, om, ff, vel, P, xipos, pbody_force, hold, Gm, mu1, A, B, brgs,
                       radius, lub, tidx, pivot_brg, N, mu, Frr, Fbr, c_rr, c_br, AFT, drag_x0, drag_c0, drag_x90,
                       drag_c90, drag_xa, drag_ca, rho, cd_ch, area_ch, xmat, k_bearing, wind, w_air)
        for i in range(vel.shape[0]):
            for a in range(3):
                vel_ref[i, a] = vel[i, a]
        rs[R_HOM], rs[R_HT] = om, t
        ic[K_HELD] = 1
    # motion control; then the held point forces, the control force and the pivot torque
    code = control_update(cs, sec, kctl, t, dt, s, v, g_t, th, om)
    if code:
        return STALL_BASE + code
    force, torque = cs[C_F], cs[C_T]
    apply_forces(xfrc, qfrc, holder_ids, AFT, iv[I_BEAM], force, x0, x1, x2, iv[I_DOF_PIVOT], torque + rs[R_TBR])
    rs[R_PF0], rs[R_PF1], rs[R_PF2] = force * x0, force * x1, force * x2
    rs[R_PW0], rs[R_PW1], rs[R_PW2] = vc0, vc1, vc2
    rs[R_PT], rs[R_POM] = torque, om
    ic[K_PREV_CTL] = 1
    if k % iv[I_NOUT] == 0:
        stage_row(fns, m, d, t, s, v, th, om, force, torque, iv, ic, rs, energy, efc_pos, xpos, xquat, N, mu,
                  Frr, Fbr, mu1, is_run, is_guide, pair, fv[F_GUIDE_N], fstats, cs, sec, rows, cols, col_n, col_frr,
                  col_fbr, body_rows, pose_ids, qpos, xmat, cvel, vel_ref, w_air, beam_x, slide_q, slide_lo,
                  slide_hi, col_slide)
    if abs(v) > rs[R_VMAX]:
        rs[R_VMAX] = abs(v)
    ic[K_K] = k + 1
    return 0


@njit
def refresh_forces(iv, ic, fv, rs, v, th, om, ff, vel, P, xipos, pbody_force, hold, Gm, mu1, A, B, brgs, radius,
                   lub, tidx, pivot_brg, N, mu, Frr, Fbr, c_rr, c_br, AFT, drag_x0, drag_c0, drag_x90, drag_c90,
                   drag_xa, drag_ca, rho, cd_ch, area_ch, xmat, k_bearing, wind, w_air):
    """Friction and drag of this step from the previous step's loads (RideForces._update_forces),
    with the operating factors: the bearing multipliers (per wheel and of the pivot) and the
    drag on the air-relative velocity in wind (RideForces._drag_in_wind, _add_wind_forces)."""
    friction = iv[I_FRICTION] != 0
    if friction:
        wheel_bearing_coeffs(v, brgs, radius, lub, fv[F_NB], tidx, A, B)
        for i in range(len(A)):          # x * 1.0 == x: the default ride is unchanged
            A[i] *= k_bearing[i]
            B[i] *= k_bearing[i]
        if ic[K_HAS_LOADS]:
            rs[R_PL_R] = norm3(rs[R_LP0], rs[R_LP1], 0.0, 2)
            rs[R_PL_A] = abs(rs[R_LP2])
        rs[R_M] = pivot_moment_scalar(rs[R_PL_R], rs[R_PL_A], om, pivot_brg, lub, fv[F_N_PIVOT]) * fv[F_K_PIVOT]
        rs[R_TBR] = -rs[R_M] * np.tanh(om / fv[F_OMEGA_REG])
    else:
        rs[R_M] = rs[R_TBR] = 0.0
    in_wind = iv[I_WIND] != 0 and iv[I_DRAG] != 0
    if in_wind:
        air_velocity(xmat, iv[I_BEAM], wind, fv[F_HEAD_WIND], w_air)
        sg, sc, yaw = relative_flow(vel, len(N), xmat, iv[I_BEAM], w_air)
        rs[R_DG], rs[R_DC] = drag_forces(drag_x0, drag_c0, drag_x90, drag_c90, drag_xa, drag_ca, rho, cd_ch, area_ch,
                                         sg, th - yaw, sc)
        rs[R_CG], rs[R_CC] = -rs[R_DG] / max(sg, 1e-12), -rs[R_DC] / max(sc, 1e-12)
    elif iv[I_DRAG] != 0:
        nw = len(N)
        sg = norm3(vel[nw, 0], vel[nw, 1], vel[nw, 2], 3)
        sc = norm3(vel[nw + 1, 0], vel[nw + 1, 1], vel[nw + 1, 2], 3)
        rs[R_DG], rs[R_DC] = drag_forces(drag_x0, drag_c0, drag_x90, drag_c90, drag_xa, drag_ca, rho, cd_ch, area_ch,
                                         sg, th, sc)
        rs[R_CG], rs[R_CC] = -rs[R_DG] / max(sg, 1e-12), -rs[R_DC] / max(sc, 1e-12)
    else:
        rs[R_DG] = rs[R_DC] = rs[R_CG] = rs[R_CC] = 0.0
    wheel_forces(Gm, ff, vel, P, xipos, pbody_force, hold, mu1, A, B, fv[F_INV_VREG], friction, rs[R_CG], rs[R_CC],
                 N, mu, Frr, Fbr, c_rr, c_br, AFT)
    if in_wind:
        add_wind_forces(AFT, hold, pbody_force, P, xipos, len(N), rs[R_CG], rs[R_CC], w_air)


@njit
def stage_row(fns, m, d, t, s, v, th, om, force, torque, iv, ic, rs, energy, efc_pos, xpos, xquat, N, mu, Frr, Fbr,
              mu1, is_run, is_guide, pair, guide_n, fstats, cs, sec, rows, cols, col_n, col_frr, col_fbr, body_rows,
              pose_ids, qpos, xmat, cvel, vel_ref, w_air, beam_x, slide_q, slide_lo, slide_hi, col_slide):
    """An output row at this step's start (RideForces._stage_row); its loads columns follow
    after the step's RK4 stages (the loads of this step)."""
    mjc.call_md(fns[5], m, d)
    mjc.call_md(fns[6], m, d)
    drift = max_drift(efc_pos)
    rs[R_DRIFT] = max(rs[R_DRIFT], drift)
    friction_stats(N, mu, mu1, is_run, is_guide, pair, guide_n, fstats)
    for j in range(len(slide_q)):    # the prismatic followers' travel range over the rows
        q = qpos[slide_q[j]]
        slide_lo[j] = min(slide_lo[j], q)
        slide_hi[j] = max(slide_hi[j], q)
    ic[K_FORCE_LOADS] = 1            # the pivot load for the bearing, and the row's loads
    if iv[I_WRITER] == 0:
        return
    row = rows[ic[K_ROW]]
    row.fill(np.nan)
    row[cols[O_T]], row[cols[O_S]], row[cols[O_V]] = t, s, v
    row[cols[O_TH]], row[cols[O_OM]] = th, om
    for w in range(len(N)):
        row[col_n[w]], row[col_frr[w]], row[col_fbr[w]] = N[w], Frr[w], Fbr[w]
    row[cols[O_DG]], row[cols[O_DC]] = rs[R_DG], rs[R_DC]
    row[cols[O_F]], row[cols[O_TQ]], row[cols[O_VREF]] = force, torque, cs[C_VREF]
    beam_row(xmat, cvel, iv[I_BEAM], rs[R_CC], vel_ref, len(N), w_air, force, beam_x)
    for a in range(6):
        row[cols[O_BEAM_FX + a]] = beam_x[a]
    for j in range(len(slide_q)):
        row[col_slide[j]] = qpos[slide_q[j]]
    cur = int(cs[0])
    row[cols[O_SEC]] = sec[cur, 0] if cur >= 0 else -1.0
    row[cols[O_MBR]] = rs[R_M]
    row[cols[O_EMECH]] = energy[0] + energy[1]
    row[cols[O_EKIN]] = energy[1]
    row[cols[O_WR]], row[cols[O_WB]] = rs[R_W_ROLL], rs[R_W_BEAR]
    row[cols[O_WD]], row[cols[O_WC]] = rs[R_W_DRAG], rs[R_W_CTRL]
    row[cols[O_DRIFT]] = drift
    if iv[I_BODIES] != 0:
        pr = body_rows[ic[K_BODY_ROW]]
        pr[0] = t
        n = len(pose_ids)
        for i in range(n):
            for a in range(3):
                pr[1 + 3 * i + a] = xpos[pose_ids[i], a]
            for a in range(4):
                pr[1 + 3 * n + 4 * i + a] = xquat[pose_ids[i], a]
        ic[K_BODY_ROW] += 1


class RideLoop:
    """Runs a ride (:class:`coaster_mj.sim.ride.RideForces` ``cb`` on Simulation ``sim``) in
    :func:`ride_steps`: compiled for many steps per call, or one step per call with the Python
    callbacks of ``sim.add_callback`` between the forces and the acceleration stage."""

    CHUNK = 500          # steps per call at most (progress messages every 0.5 s of ride)

    def __init__(self, sim, cb):
        from coaster_mj.sim.friction import WHEEL_TYPES, bearing_vector, lubrication_vector
        self.sim, self.cb = sim, cb
        m, d = sim.model, sim.data
        p, opt = cb.p, cb.opt
        fp = p.friction
        an = sim.anchors
        ext = sim.extractor
        iv = np.zeros(N_IV, dtype=np.int64)
        iv[[I_BEAM, I_ROOT, I_DOF_BASE, I_Q_PIVOT, I_DOF_PIVOT, I_SITE_PIVOT, I_REANCHOR, I_NFORCE, I_NOUT]] = (
            cb.b_beam, cb.root, cb._dof_base, cb._q_pivot, cb.dof_pivot, cb.site_pivot, sim.reanchor_every,
            cb.n_force, cb.n_out)
        iv[[I_FRICTION, I_DRAG, I_WRITER, I_BODIES, I_J_PIVOT, I_CLOSED, I_LOADS_EVERY]] = (
            bool(opt.friction), bool(opt.drag), cb.writer is not None, cb.body_writer is not None, cb.j_pivot,
            bool(an.rails.closed), sim.loads_every)
        iv[I_WIND] = cb.has_wind
        self.iv = iv
        self.ic = np.zeros(N_IC, dtype=np.int64)
        fv = np.zeros(N_FV)
        fv[:] = (sim.dt, sim.max_drift, cb.L, cb.s_offset, cb.gondola_h, cb.inv_vreg, fp.omega_reg,
                 fp.bearings_at_pivot, fp.bearings_per_wheel, cb.guide_contact, an.rails.h, an.rails.length, an._kmin,
                 float(opt.head_wind), cb.k_pivot)
        self.fv = fv
        rs = np.zeros(N_RS)
        rs[R_S_PREV] = np.nan
        rs[R_PL_R], rs[R_PL_A] = cb.pivot_load
        self.rs = rs
        w = cb.writer
        units = w.index if w is not None else {}
        names = ("t", "s", "v", "gondola_angle", "gondola_rate", "drag_gondola", "drag_chassis", "ctrl_F", "ctrl_T",
                 "v_ref", "section", "pivot_Mbr", "E_mech", "E_kin", "W_rolling", "W_bearing", "W_drag", "W_control",
                 "follower_drift", "beam_ext_Fx", "beam_ext_Fy", "beam_ext_Fz", "beam_wx", "beam_wy", "beam_wz")
        cols = np.array([units.get(n, 0) for n in names], dtype=np.intp)
        if w is not None:
            col_n, col_frr, col_fbr = cb.col_N, cb.col_Frr, cb.col_Fbr
            load_cols, load_src = cb.load_cols, cb.load_src
            col_slide = np.array([units[name] for name, _ in cb.slide_q], dtype=np.intp)
            rows = w.buf
        else:
            col_n = col_frr = col_fbr = load_cols = load_src = col_slide = np.zeros(0, dtype=np.intp)
            rows = np.zeros((1, 1))
        bw = cb.body_writer
        body_rows = bw.buf if bw is not None else np.zeros((1, 1))
        drag = p.drag.kernel_args()
        brgs = np.array([bearing_vector(fp.wheel_bearing[t]) for t in WHEEL_TYPES])
        radius = np.array([fp.wheel_radius[t] for t in WHEEL_TYPES])
        self.fns = np.array([mjc.FWD_POSITION, mjc.FWD_VELOCITY, mjc.FORWARD_SKIP, mjc.INTEGRATE_POS,
                             mjc.RNE_POST_CONSTRAINT, mjc.ENERGY_POS, mjc.ENERGY_VEL], dtype=np.int64)
        a = ext.args
        vw = sim.views
        self.head = (vw["time"], sim._guard, vw["warnings"], sim.warn0, d.qfrc_smooth, d.qacc_smooth)
        self.engine = (d.qpos, d.qvel, d.qacc, d.efc_force, d.efc_pos, d.xfrc_applied, d.qfrc_applied, d.site_xpos,
                       d.xipos, d.xmat, d.cvel, d.subtree_com, d.energy, d.xpos, d.xquat, d.mocap_pos, m.eq_data,
                       sim._q0, sim._v0, sim._acc, sim._vel, sim._efc, sim._vsum, sim.follower_forces)
        self.rails = (an.rails._c, an.rail, an.site, an.s, an._ds, an.len0, an.point, an.normals, an.sign)
        self.loads = (a[0], a[1], a[6], a[9], *a[13:26], *ext.out, ext.flat)
        self.A = np.zeros(len(cb.N))
        self.B = np.zeros(len(cb.N))
        self.ride = (iv, self.ic, fv, rs, an.s, cb.csite.astype(np.intp), cb.pbody.astype(np.intp),
                     cb.pbody_force.astype(np.intp), cb.hold, cb.holder_ids.astype(np.intp), cb.P, cb.vel,
                     cb.vel_ref, cb.state, cb.G, cb.fm.mu1, self.A, self.B, brgs, radius,
                     lubrication_vector(fp.lubrication), cb.fm._tidx.astype(np.intp), bearing_vector(fp.pivot_bearing),
                     cb.N, cb.mu, cb.Frr, cb.Fbr, cb.c_rr, cb.c_br, cb.AFT, cb.is_run, cb.is_guide,
                     cb.pair.astype(np.intp), cb.fstats, cb.ctl.state, cb.ctl.table, cb.ctl.k, *drag)
        self.user_params = np.zeros(1)
        self.out = (rows, cols, np.asarray(col_n, np.intp), np.asarray(col_frr, np.intp),
                    np.asarray(col_fbr, np.intp), np.asarray(load_cols, np.intp), np.asarray(load_src, np.intp),
                    body_rows, cb.pose_ids.astype(np.intp),
                    # the slide ranges update RideForces' own arrays (summary: prismatic_travel_pp_m)
                    cb.k_bearing, cb.wind, np.zeros(3), np.zeros(6),
                    np.array([q for _, q in cb.slide_q], dtype=np.intp), cb.slide_lo, cb.slide_hi, col_slide)

    def _call(self, n, resume, split):
        sim = self.sim
        ucb = sim.compiled_callback
        self.iv[I_USER_CB] = ucb[0] if ucb else 0
        params = ucb[1] if ucb else self.user_params
        return ride_steps(n, resume, split, self.fns, sim._m_addr, sim._d_addr, *self.head, *self.engine,
                          *self.rails, *self.loads, *self.ride, *self.out, params)

    def run(self, t_stop: float) -> None:
        """Step until t >= t_stop or the ride is done (Simulation.run's count of steps)."""
        import mujoco

        from coaster_mj.sim.engine import guard_error
        sim, cb, ic = self.sim, self.cb, self.ic
        if sim._fresh:
            mujoco.mj_kinematics(sim.model, sim.data)
            sim._fresh = False
            sim._since = sim.reanchor_every
        ic[K_SINCE], ic[K_STEPS], ic[K_APPLIED], ic[K_WARM] = (sim._since, sim.steps, sim._applied,
                                                               sim.anchors._warm)
        ic[K_ROW] = cb.writer.n if cb.writer is not None else 0
        ic[K_BODY_ROW] = cb.body_writer.n if cb.body_writer is not None else 0
        left = max(int(round((t_stop - sim.t) / sim.dt)), 0)
        split = bool(sim.callbacks)
        code = DONE_STEPS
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
                        from coaster_mj.errors import CoasterError
                        raise CoasterError(cb.ctl.stall_message(code - STALL_BASE, sim.t, self.s_unwrapped()))
                    raise guard_error(int(code), sim)
                if cb.opt.progress is not None:
                    cb.opt.progress(sim.t, self.s_unwrapped() % cb.L if cb.closed else self.s_unwrapped())
                if code == RIDE_DONE:
                    break
        finally:
            self._sync()

    def s_unwrapped(self) -> float:
        return float(self.rs[R_S_PREV] + self.rs[R_LAPS] * self.cb.L) if not np.isnan(self.rs[R_S_PREV]) else 0.0

    def _sync(self) -> None:
        """Counters and results back into the Python objects (writers, Simulation, RideForces)."""
        sim, cb, ic, rs = self.sim, self.cb, self.ic, self.rs
        sim._since, sim._applied = int(ic[K_SINCE]), bool(ic[K_APPLIED])
        sim.steps = int(ic[K_STEPS])
        sim.anchors._warm = bool(ic[K_WARM])
        for w, k in ((cb.writer, K_ROW), (cb.body_writer, K_BODY_ROW)):
            if w is not None:
                w.rows += int(ic[k]) - w.n
                w.n = int(ic[k])
                if w.n == len(w.buf):
                    w.flush()
                ic[k] = w.n
        if ic[K_LOADS_STEPS]:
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
        cb.done = bool(self.cb.ctl.state[C_DONE])
        cb.pending = None

