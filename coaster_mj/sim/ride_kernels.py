"""The ride's per-step arithmetic, compiled: gather, combine, scatter. The force laws stay in
friction.py (eq. 2.3-2.5), wheels.py (eq. J.3-J.5) and drag.py (eq. 2.6); ride_loop.py calls these.
"""

from __future__ import annotations

import math

import numpy as np

from coaster_mj.constants import G0
from coaster_mj.jit import copy_into, njit
from coaster_mj.sim.friction import wheel_bearing_resistance, wheel_rolling_coeff


@njit
def circular_mean_s(fs, length, closed, offset):
    """Beam-CoM heartline s: the followers' mean s plus the CoM's offset; on a closed track the
    circular mean wrapped to [0, L) (a plain mean jumps by L/2 while the car straddles s = 0)."""
    n = len(fs)
    if not closed:
        return fs.sum() / n + offset
    ref, half = fs[0], 0.5 * length
    rel = 0.0
    for x in fs:
        rel += (x - ref + half) % length - half
    return (ref + rel / n + offset) % length


@njit
def unwrap_s(s, s_prev, laps, length, closed):
    """(s unwrapped over laps, laps): a closed track's s that fell back by more than half a lap
    since ``s_prev`` (nan: no previous s) has crossed the lap's end."""
    if closed and not np.isnan(s_prev) and s - s_prev < -0.5 * length:
        laps += 1.0
    return s + laps * length, laps


@njit
def ride_state(fs, length, closed, s_offset, xmat, qpos, qvel, cvel, xipos, subtree_com, beam, root,
               dof_base, q_pivot, dof_pivot, out):
    """The state the ride reads every step into ``out`` (RIDE_STATE): s (:func:`circular_mean_s`),
    v along the beam x, gondola angle and rate, grade acceleration g_t = -g x_z (> 0 downhill),
    the beam CoM velocity (world, from the com-based cvel) and the beam x axis (world)."""
    R = xmat[beam]
    w = cvel[beam]
    r0, r1, r2 = (xipos[beam, 0] - subtree_com[root, 0], xipos[beam, 1] - subtree_com[root, 1],
                  xipos[beam, 2] - subtree_com[root, 2])
    out.s = circular_mean_s(fs, length, closed, s_offset)
    out.v = R[0] * qvel[dof_base] + R[3] * qvel[dof_base + 1] + R[6] * qvel[dof_base + 2]
    out.theta = qpos[q_pivot]
    out.omega = qvel[dof_pivot]
    out.g_t = -G0 * R[6]
    vc, x = out.v_com, out.x_axis
    vc[0] = w[3] + w[1] * r2 - w[2] * r1
    vc[1] = w[4] + w[2] * r0 - w[0] * r2
    vc[2] = w[5] + w[0] * r1 - w[1] * r0
    x[0], x[1], x[2] = R[0], R[3], R[6]


@njit
def point_velocities(site_xpos, xipos, cvel, subtree_com, xmat, csite, site_pivot, gondola_h, beam, root,
                     pbody, P, vel):
    """Points the ride's forces act at (world): the wheel contacts, the gondola's spin-axis point
    at its CoM height (its drag), the beam CoM; their velocities v = v_c + w x (p - c) from the
    com-based cvel (angular 0-2, linear 3-5, about the root subtree's CoM c)."""
    n = len(csite)
    for i in range(n):
        copy_into(P[i], site_xpos[csite[i]])
    R = xmat[beam]
    for a in range(3):
        P[n, a] = site_xpos[site_pivot, a] + gondola_h * R[3 * a + 2]
    copy_into(P[n + 1], xipos[beam])
    c = subtree_com[root]
    for i in range(n + 2):
        w = cvel[pbody[i]]
        r0, r1, r2 = P[i, 0] - c[0], P[i, 1] - c[1], P[i, 2] - c[2]
        vel[i, 0] = w[3] + w[1] * r2 - w[2] * r1
        vel[i, 1] = w[4] + w[2] * r0 - w[0] * r2
        vel[i, 2] = w[5] + w[0] * r1 - w[1] * r0


@njit
def held_work(v_ref, vel, c_rr, c_br, c_g, c_c):
    """Work over 2h of forces f = c v_ref held since the last refresh (trapezoid): the sum of
    c v_ref . (v_ref + v) per family (rolling, wheel bearings, drag)."""
    n = len(c_rr)
    w_rr = w_br = w_dg = w_dc = 0.0
    for i in range(n + 2):
        pw = 0.0
        for a in range(3):
            pw += v_ref[i, a] * (v_ref[i, a] + vel[i, a])
        if i < n:
            w_rr += c_rr[i] * pw
            w_br += c_br[i] * pw
        elif i == n:
            w_dg = c_g * pw
        else:
            w_dc = c_c * pw
    return w_rr, w_br, w_dg + w_dc


@njit
def add_wrench(W, k, r0, r1, r2, f0, f1, f2):
    """Add force f acting at offset r from a body's CoM to row k of W (force, then moment
    r x f: the wrench at the CoM, MuJoCo's xfrc_applied convention)."""
    W[k, 0] += f0
    W[k, 1] += f1
    W[k, 2] += f2
    W[k, 3] += r1 * f2 - r2 * f1
    W[k, 4] += r2 * f0 - r0 * f2
    W[k, 5] += r0 * f1 - r1 * f0


@njit
def _add_point_force(AFT, hold, pbody_force, P, xipos, i, f0, f1, f2):
    """Accumulate force f at point P[i] into its holder's row of AFT (:func:`add_wrench` about
    the CoM of the body it acts on)."""
    b = pbody_force[i]
    add_wrench(AFT, hold[i], P[i, 0] - xipos[b, 0], P[i, 1] - xipos[b, 1], P[i, 2] - xipos[b, 2], f0, f1, f2)


@njit
def wheel_forces(Gm, ff, vel, P, xipos, pbody_force, hold, mu1, A, B, inv_vreg, friction, c_g, c_c,
                 N, mu, Frr, Fbr, c_rr, c_br, AFT):
    """Wheel loads and resistances, every point force's wrench summed per body into AFT (force,
    moment about the CoM of body ``hold[point]``). N = max(0, G r) (eq. J.3-J.5); rolling mu(N) N
    and bearing A N^0.31 + B N against the contact point's velocity, regularised by
    tanh(|v| / v_reg) at rest; drag c_g v, c_c v at the gondola axis point and the beam CoM."""
    nw, nr = Gm.shape
    AFT.fill(0.0)
    for w in range(nw + 2):
        if w < nw:
            x = 0.0
            for j in range(nr):
                x += Gm[w, j] * ff[j // 2, j % 2]
            N[w] = max(x, 0.0)
            if friction:
                spd = np.sqrt(vel[w, 0] ** 2 + vel[w, 1] ** 2 + vel[w, 2] ** 2)
                reg = np.tanh(spd * inv_vreg)
                mu[w] = wheel_rolling_coeff(mu1[w], N[w])
                Frr[w] = mu[w] * N[w] * reg
                Fbr[w] = wheel_bearing_resistance(A[w], B[w], N[w]) * reg
                inv = 1.0 / max(spd, 1e-12)
                c_rr[w], c_br[w] = -Frr[w] * inv, -Fbr[w] * inv
            else:
                mu[w] = Frr[w] = Fbr[w] = c_rr[w] = c_br[w] = 0.0
            c = c_rr[w] + c_br[w]
        else:
            c = c_g if w == nw else c_c
        if c == 0.0:
            continue
        _add_point_force(AFT, hold, pbody_force, P, xipos, w, c * vel[w, 0], c * vel[w, 1], c * vel[w, 2])


@njit
def air_velocity(xmat, beam, wind, head_wind, w):
    """Air velocity at the car (world) into ``w`` (3,): the uniform wind plus -head_wind along the
    beam x axis (a head wind blows against the travel; operating cases)."""
    R = xmat[beam]
    w[0] = wind[0] - head_wind * R[0]
    w[1] = wind[1] - head_wind * R[3]
    w[2] = wind[2] - head_wind * R[6]


@njit
def relative_flow(vel, n, xmat, beam, w):
    """Air-relative speeds of the gondola axis point (vel[n]) and the beam CoM (vel[n + 1]),
    and the yaw of the gondola's relative flow in the beam's x-y plane [rad] (eq. 2.6 with the
    relative speed, §2.5: the gondola's angle to the flow is its angle minus this yaw)."""
    R = xmat[beam]
    g0, g1, g2 = vel[n, 0] - w[0], vel[n, 1] - w[1], vel[n, 2] - w[2]
    c0, c1, c2 = vel[n + 1, 0] - w[0], vel[n + 1, 1] - w[1], vel[n + 1, 2] - w[2]
    sg, sc = norm3(g0, g1, g2, 3), norm3(c0, c1, c2, 3)
    yaw = math.atan2(g0 * R[1] + g1 * R[4] + g2 * R[7], g0 * R[0] + g1 * R[3] + g2 * R[6]) if sg > 1e-9 else 0.0
    return sg, sc, yaw


@njit
def add_wind_forces(AFT, hold, pbody_force, P, xipos, n, c_g, c_c, w):
    """wheel_forces applied the drag as c v at the drag points; in wind it is c (v - w): add
    -c w there (force, and its moment about the body CoM, as wheel_forces accumulates them)."""
    for i in (n, n + 1):
        c = c_g if i == n else c_c
        _add_point_force(AFT, hold, pbody_force, P, xipos, i, -c * w[0], -c * w[1], -c * w[2])


@njit
def wind_work(w, v_ref, vel, n, c_g, c_c):
    """The held drag in wind is c (v_ref - w): the -c w part's power summed over the hold's
    two ends (subtract h times this from the drag work, :func:`held_work`'s trapezoid)."""
    pg = w[0] * (v_ref[n, 0] + vel[n, 0]) + w[1] * (v_ref[n, 1] + vel[n, 1]) + w[2] * (v_ref[n, 2] + vel[n, 2])
    pc = (w[0] * (v_ref[n + 1, 0] + vel[n + 1, 0]) + w[1] * (v_ref[n + 1, 1] + vel[n + 1, 1])
          + w[2] * (v_ref[n + 1, 2] + vel[n + 1, 2]))
    return c_g * pg + c_c * pc


@njit
def beam_row(xmat, cvel, beam, c_c, v_ref, n, w, force, out):
    """The beam's row columns into ``out`` (6,), beam frame: the force outside its joints, R^T c_c
    (v_ref - w) (the held chassis drag on the air-relative velocity) plus the control force
    along x, and its angular velocity R^T w_beam."""
    R = xmat[beam]
    e0, e1, e2 = c_c * (v_ref[n + 1, 0] - w[0]), c_c * (v_ref[n + 1, 1] - w[1]), c_c * (v_ref[n + 1, 2] - w[2])
    out[0] = R[0] * e0 + R[3] * e1 + R[6] * e2 + force
    out[1] = R[1] * e0 + R[4] * e1 + R[7] * e2
    out[2] = R[2] * e0 + R[5] * e1 + R[8] * e2
    om = cvel[beam]
    out[3] = R[0] * om[0] + R[3] * om[1] + R[6] * om[2]
    out[4] = R[1] * om[0] + R[4] * om[1] + R[7] * om[2]
    out[5] = R[2] * om[0] + R[5] * om[1] + R[8] * om[2]


@njit
def apply_forces(xfrc, qfrc, holder_ids, AFT, beam, force, x0, x1, x2, dof_pivot, torque):
    """Add the held wrenches, the control force along the beam x axis (at the beam CoM) and
    the pivot torque to MuJoCo's applied-force arrays."""
    for k in range(len(holder_ids)):
        for a in range(6):
            xfrc[holder_ids[k], a] += AFT[k, a]
    xfrc[beam, 0] += force * x0
    xfrc[beam, 1] += force * x1
    xfrc[beam, 2] += force * x2
    qfrc[dof_pivot] += torque


# running sums of the mean rolling-friction coefficients of summary.json (friction_stats)
FRICTION_STATS = np.dtype([(n, "f8") for n in ("mu_run_sum", "mu_run_n", "mu_guide_sum", "mu_guide_n",
                                                "mu_run_pair_sum", "mu_guide_pair_sum")])


@njit
def friction_stats(N, mu, mu1, is_run, is_guide, pair, guide_contact, stats):
    """Running sums of the mean rolling-friction coefficients into ``stats``: per wheel in contact
    (running: N > 0; guide: N > guide_contact) its mu, and mu at its wheel pair's load (eq. J.3
    gives "the running wheels" the bogie's sum)."""
    for w in range(len(N)):
        if is_run[w] and N[w] > 0.0:
            stats.mu_run_sum += mu[w]
            stats.mu_run_n += 1.0
            stats.mu_run_pair_sum += wheel_rolling_coeff(mu1[w], N[w] + N[pair[w]])
        elif is_guide[w] and N[w] > guide_contact:
            stats.mu_guide_sum += mu[w]
            stats.mu_guide_n += 1.0
            stats.mu_guide_pair_sum += wheel_rolling_coeff(mu1[w], N[w] + N[pair[w]])


@njit
def max_drift(efc_pos):
    """Largest follower distance from its rail: |(lateral, up) row violations| per follower."""
    m = 0.0
    for k in range(len(efc_pos) // 2):
        m = max(m, np.sqrt(efc_pos[2 * k] ** 2 + efc_pos[2 * k + 1] ** 2))
    return m


@njit
def _split(x):
    t = x * 134217729.0          # Veltkamp split: 2^27 + 1
    hi = t - (t - x)
    return hi, x - hi


@njit
def _two_prod(x, y):
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit
def norm3(a, b, c, n):
    """math.hypot(a, b[, c]) (n = 2 or 3) with CPython 3.11's ``vector_norm`` arithmetic (scaled,
    compensated sum of squares, one differential correction): the stored reference rides' bits."""
    v0, v1, v2 = abs(a), abs(b), abs(c) if n == 3 else 0.0
    mx = max(v0, max(v1, v2))
    if np.isinf(mx):
        return mx
    if np.isnan(v0) or np.isnan(v1) or np.isnan(v2):
        return np.nan
    if mx == 0.0:
        return mx
    e = math.frexp(mx)[1]
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for i in range(n):
        x = (v0 if i == 0 else v1 if i == 1 else v2) * scale
        hi, lo = _two_prod(x, x)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale
