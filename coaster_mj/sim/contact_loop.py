"""The compliant wheel-rail contact inside the ride's compiled step loop (ride_loop.ride_steps).

A vehicle file with ``contact = "compliant"`` (coaster_mj/sim/contact.py: Hertz + Hunt-Crossley
per wheel, unilateral, with the wheel set's play) rides without the thesis's 16 rail rows (§2.3;
its limitation §5, "Modelling wheel-rail contact"): :func:`attach` switches them off
(``mjData.eq_active``) and the loop's RK4 step is :func:`contact_step` in place of
``ride_loop.rk4_step``. Every stage of it evaluates every wheel's contact force on that stage's
state (a stiff tyre force held over a step grows the 13 Hz bounce by ~0.7 % per 1 ms step, faster
than the tyre's damping removes it), measured from the rail displaced by the track's
irregularity (coaster_mj/track/irregularity.py), and puts it on the follower body's
``xfrc_applied`` over the forces the ride holds over the step (friction, drag, control, user
callbacks), which MuJoCo reads in the same stage's acceleration and ``mj_rnePostConstraint``
(the joint loads).

Which MuJoCo means, and why: MuJoCo's soft constraints (e.g. tendon limits with a negative
``solref`` as stiffness and damping) give a linear spring-damper whose force also depends on the
constraint's effective mass, not the Hertz law, and MuJoCo's own RK4 calls its passive callback
(``mjcb_passive``, one global Python callback) at every stage outside the compiled loop; the
force is therefore one compiled kernel (:func:`stage_contact`, calling
:func:`coaster_mj.sim.contact.wheel_force`) between each stage's velocity and acceleration parts.

What the rest of the ride sees of it, unchanged otherwise:

- the follower reactions ``StepArrays.ff`` (rail on car along the rail's Left and Up, the RK4
  mean): lateral = side x guide force, up = running - up-stop force; the wheel loads of the
  friction laws (ride_kernels.wheel_forces, eq. 2.3-2.5, App. F) then come from each wheel's own
  contact force through ``wheels.assignment_matrix(..., own=True)`` (the rigid rows' eq. J.3-J.5 share the
  lateral load of an axle between its guide wheels, a compliant guide wheel carries its own);
- the loads' follower block (kinematics.accumulate_stage) reads each stage's contact as the rows'
  forces of its own row array ``efc`` (the normal components along the rail's Left and Up);
- the rows' drift (the output rows' ``follower_drift``, the summary's maximum) is the follower's
  offset from its irregular rail beyond the wheel set's play, i.e. the tyres' deflection
  (lateral: the guide wheel's, up: the running or up-stop wheel's), guarded by
  ``[constraints] max_drift`` (a 10 mm deflection carries 29 kN on a running tyre: no ride);
- the guards (mjc.stage_fault) see a row count of zero; their efc pointer check points at the
  contact's own row array (no MuJoCo rows exist to move).

The running wheels that the thesis mounts on lateral prismatic joints (§2.3.1) have no lateral
tyre force in this model; their slides are held by a stiff joint spring (MuJoCo's
``jnt_stiffness`` and ``dof_damping``), so that they follow their bogie.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.jit import copy_into, njit
from coaster_mj.sim import mjc
from coaster_mj.sim.contact import ContactParams, contact_params, wheel_force, wheel_set_penetrations
from coaster_mj.sim.kinematics import accumulate_stage
from coaster_mj.sim.ride_kernels import add_wrench
from coaster_mj.track.irregularity import generate, load_irregularity
from coaster_mj.vehicle.rails import project_rails

SLIDE_STIFFNESS = 1.0e6     # N/m: holds a running wheel on its slide to 0.06 mm under 64 N (6.4 kg x 1 g)
SLIDE_DAMPING_RATIO = 1.0   # critically damped slide (63 Hz): no ringing of the 6.4 kg wheel

_W = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)     # RK4 weights (as ride_loop)
_C = (0.0, 0.5, 0.5, 1.0)                            # RK4 stage offsets

# The contact's settings and integrals.
CONTACT = np.dtype([
    ("K_running", "f8"), ("K_upstop", "f8"), ("K_guide", "f8"), ("alpha", "f8"),   # Hertz K [N/m^1.5], HC alpha [s/m]
    ("dev_ds", "f8"), ("dev_len", "f8"),            # irregularity sample step, period [m]
    ("rail_h", "f8"), ("rail_length", "f8"), ("closed", "i8"), ("max_drift", "f8"),
    ("w_damping", "f8"),     # J dissipated by the tyres' Hunt-Crossley damping and the slides' dampers
    ("elastic", "f8"),       # J in the tyres (2/5 K delta^2.5) at the last step's start
    ("steps", "i8"),
])


class ContactArrays(NamedTuple):
    """What :func:`contact_step` works on (one car's wheels, built once by :func:`attach`)."""

    rec: np.ndarray             # (1,) CONTACT
    c: np.ndarray               # rail spline coefficients (RailSet)
    rail: np.ndarray            # (n,) rail of each follower (0 left, 1 right)
    sites: np.ndarray           # (n,) follower sites
    site_body: np.ndarray       # (n,) their bodies
    body_root: np.ndarray       # (nbody,) model.body_rootid
    s: np.ndarray               # (n,) follower rail s (warm start, updated at stage 1)
    s_stage: np.ndarray         # (n,) scratch of stages 2-4
    dev: np.ndarray             # (2 rails, 2 [lateral, vertical], samples) irregularity [m]
    play_v: np.ndarray          # (n,) [m]
    play_l: np.ndarray
    side: np.ndarray            # (n,) +1 left rail, -1 right
    sign: np.ndarray            # (n, 2) side of each row's anchor (RailAnchors.sign)
    force: np.ndarray           # (n, 3) world force on each follower, this stage
    N: np.ndarray               # (n, 3) running, up-stop, guide normal force, this stage [N]
    pen: np.ndarray             # (n, 3, 2) penetration, rate
    step_N: np.ndarray          # (n, 3) the step's RK4 means
    step_force: np.ndarray      # (n, 3)
    base: np.ndarray            # (nbody, 6) the forces held over the step (xfrc_applied at stage 1)
    efc: np.ndarray             # (2n,) the stage's contact as row forces (accumulate_stage)
    efc_pos: np.ndarray         # (2n,) tyre deflections [guide, running or up-stop] (the drift, module text)
    efc_ptr: np.ndarray         # (1,) int64: efc's address (the guard's efc pointer reads it)
    slide_dofs: np.ndarray
    slide_c: np.ndarray
    p: np.ndarray               # (n, 3) scratch
    r: np.ndarray
    left: np.ndarray
    up: np.ndarray
    kappa: np.ndarray


@njit
def _deviation(dev, dev_ds, dev_len, rail, direction, s):
    """Deviation and slope of the irregularity at s (linear between samples, wrapped)."""
    n = dev.shape[2]
    x = (s % dev_len) / dev_ds
    i = int(math.floor(x)) % n
    j = (i + 1) % n
    f = x - math.floor(x)
    a, b = dev[rail, direction, i], dev[rail, direction, j]
    return a + f * (b - a), (b - a) / dev_ds


@njit
def stage_contact(ca, s, site_xpos, cvel, subtree_com, xipos, xfrc):
    """Wheel-set forces of one stage on MuJoCo's positions and velocities of that stage.

    Followers at ``site_xpos[sites]`` are projected onto their rails from the warm start ``s``
    (one Newton step, in place); the rail point is moved by the irregularity ``dev`` along the
    rail's Left and Up. Fills ``force``, ``N``, ``pen``, ``efc`` (the contact's components along
    the rail's Left and Up as row forces: -sign F) and ``efc_pos``; ``xfrc`` = ``base`` plus each
    follower's force at its point (force, moment about the body's CoM ``xipos``). Returns (power
    the tyres' damping dissipates [W], elastic energy of all tyres [J])."""
    rec = ca.rec[0]
    n = len(ca.sites)
    p, r, left, up = ca.p, ca.r, ca.left, ca.up
    for i in range(n):
        for j in range(3):
            p[i, j] = site_xpos[ca.sites[i], j]
    project_rails(ca.c, rec.rail_h, rec.rail_length, rec.closed != 0, ca.rail, p, s, 1, r, left, up, ca.kappa)
    K = (rec.K_running, rec.K_upstop, rec.K_guide)
    alpha = rec.alpha
    dev, dev_ds, dev_len = ca.dev, rec.dev_ds, rec.dev_len
    total, elastic = 0.0, 0.0
    copy_into(xfrc, ca.base)
    for i in range(n):
        b = ca.site_body[i]
        root = ca.body_root[b]
        w0, w1, w2 = cvel[b, 0], cvel[b, 1], cvel[b, 2]
        d0 = p[i, 0] - subtree_com[root, 0]
        d1 = p[i, 1] - subtree_com[root, 1]
        d2 = p[i, 2] - subtree_com[root, 2]
        v0 = cvel[b, 3] + w1 * d2 - w2 * d1
        v1 = cvel[b, 4] + w2 * d0 - w0 * d2
        v2 = cvel[b, 5] + w0 * d1 - w1 * d0
        t0 = -(up[i, 1] * left[i, 2] - up[i, 2] * left[i, 1])     # tangent = -(up x left) = left x up
        t1 = -(up[i, 2] * left[i, 0] - up[i, 0] * left[i, 2])
        t2 = -(up[i, 0] * left[i, 1] - up[i, 1] * left[i, 0])
        sdot = v0 * t0 + v1 * t1 + v2 * t2
        lat, lat_slope = _deviation(dev, dev_ds, dev_len, ca.rail[i], 0, s[i])
        ver, ver_slope = _deviation(dev, dev_ds, dev_len, ca.rail[i], 1, s[i])
        e0, e1, e2 = p[i, 0] - r[i, 0], p[i, 1] - r[i, 1], p[i, 2] - r[i, 2]
        o_lat = e0 * left[i, 0] + e1 * left[i, 1] + e2 * left[i, 2]
        o_up = e0 * up[i, 0] + e1 * up[i, 1] + e2 * up[i, 2]
        d_lat_dot = v0 * left[i, 0] + v1 * left[i, 1] + v2 * left[i, 2] - lat_slope * sdot
        d_up_dot = v0 * up[i, 0] + v1 * up[i, 1] + v2 * up[i, 2] - ver_slope * sdot
        pen = ca.pen[i]
        wheel_set_penetrations(o_up - ver, d_up_dot, o_lat - lat, d_lat_dot, ca.side[i], ca.play_v[i],
                               ca.play_l[i], pen)
        ca.efc_pos[2 * i] = max(pen[2, 0], 0.0)                    # the tyres' deflection: beyond the play
        ca.efc_pos[2 * i + 1] = max(pen[0, 0], pen[1, 0], 0.0)
        for w in range(3):
            dl, dd = pen[w, 0], pen[w, 1]
            f = wheel_force(dl, dd, K[w], alpha)
            ca.N[i, w] = f
            if dl > 0.0:
                el = K[w] * dl * math.sqrt(dl)
                total += (f - el) * dd
                elastic += 0.4 * el * dl
        # Each force acts along the gradient of its gap: the rail's Up (Left) tilted by the
        # irregularity's slope, up - ver' t (left - lat' t), so that its power is exactly
        # -N d(delta)/dt (the work bookkeeping above); a wheel climbing a ramp is held back.
        fu = ca.N[i, 0] - ca.N[i, 1]            # running pushes the car up, up-stop down
        fl = ca.side[i] * ca.N[i, 2]            # a left rail's guide pushes the car to +Left
        f0 = fu * (up[i, 0] - ver_slope * t0) + fl * (left[i, 0] - lat_slope * t0)
        f1 = fu * (up[i, 1] - ver_slope * t1) + fl * (left[i, 1] - lat_slope * t1)
        f2 = fu * (up[i, 2] - ver_slope * t2) + fl * (left[i, 2] - lat_slope * t2)
        ca.force[i, 0], ca.force[i, 1], ca.force[i, 2] = f0, f1, f2
        ca.efc[2 * i] = -ca.sign[i, 0] * fl
        ca.efc[2 * i + 1] = -ca.sign[i, 1] * fu
        add_wrench(xfrc, b, p[i, 0] - xipos[b, 0], p[i, 1] - xipos[b, 1], p[i, 2] - xipos[b, 2], f0, f1, f2)
    return total, elastic


@njit
def _slide_power(ca, qvel):
    """Power [W] the slides' dampers dissipate."""
    out = 0.0
    for j in range(len(ca.slide_dofs)):
        v = qvel[ca.slide_dofs[j]]
        out += ca.slide_c[j] * v * v
    return out


@njit
def contact_step(k, dv, ca, loads, las, los):
    """The RK4 step of a car on compliant wheels, stage 1's position and velocity parts being in
    mjData already (ride_loop.ride_steps), in place of ``ride_loop.rk4_step``.

    Per stage: the contact (:func:`stage_contact`) over the held forces, the acceleration
    (``mj_forwardSkip`` past the velocity stage), the guard (mjc.stage_fault), the loads
    (``loads``); stages 2-4 start from q0 (+) c_i dt vel[i-1], v0 + c_i dt acc[i-1] and recompute
    positions and velocities. The update as rk4_step; the follower reactions ``k.ff`` and the
    wheel loads ``step_N`` are the stages' RK4 means, the damping work their mean power x dt.
    Stage 1 also checks the tyres' deflections (the drift, module text) against max_drift."""
    m, d, dt = k.m, k.d, k.dt
    qpos, qvel, qacc, q0, v0, acc, vel, vsum = k.qpos, k.qvel, k.qacc, k.q0, k.v0, k.acc, k.vel, k.vsum
    rec = ca.rec[0]
    nv = qvel.shape[0]
    n = len(ca.sites)
    copy_into(ca.base, dv.xfrc)
    copy_into(q0, qpos)
    copy_into(v0, qvel)
    ca.step_N.fill(0.0)
    ca.step_force.fill(0.0)
    power = 0.0
    for i in range(4):
        if i > 0:
            mjc.rk4_stage_state(k.integrate_pos, m, qpos, qvel, q0, v0, vel[i - 1], acc[i - 1], _C[i] * dt)
            mjc.call_md(dv.fwd_position, m, d)
            mjc.call_md(dv.fwd_velocity, m, d)
            copy_into(ca.s_stage, ca.s)
            pw, _ = stage_contact(ca, ca.s_stage, dv.site_xpos, dv.cvel, dv.subtree_com, dv.xipos, dv.xfrc)
        else:
            pw, el = stage_contact(ca, ca.s, dv.site_xpos, dv.cvel, dv.subtree_com, dv.xipos, dv.xfrc)
            rec.elastic = el
            worst, at = 0.0, 0
            for j in range(2 * n):
                a = abs(ca.efc_pos[j])
                if not a <= worst:         # larger, or NaN
                    worst, at = a, j
            if not worst < rec.max_drift:
                return (mjc.FAULT_DRIFT << 32) | at
        mjc.call_mdii(k.forward_skip, m, d, mjc.STAGE_VEL, 0)
        fault = mjc.stage_fault(k.guard[0], ca.efc, k.warn, k.warn0, qpos, qvel, k.qfrc_smooth, k.qacc_smooth, qacc)
        if fault:
            copy_into(qpos, q0)
            copy_into(qvel, v0)
            return fault | (i << 40)
        copy_into(vel[i], qvel)
        copy_into(acc[i], qacc)
        w = _W[i]
        power += w * (pw + _slide_power(ca, qvel))
        for a in range(n):
            for b in range(3):
                ca.step_N[a, b] += w * ca.N[a, b]
                ca.step_force[a, b] += w * ca.force[a, b]
        if loads:
            mjc.call_md(k.rne_post_constraint, m, d)
            for c in range(len(las)):
                accumulate_stage(w, i == 0, ca.efc, las[c], los[c])
    for j in range(nv):
        vsum[j] = _W[0] * vel[0, j] + _W[1] * vel[1, j] + _W[2] * vel[2, j] + _W[3] * vel[3, j]
    copy_into(qpos, q0)
    mjc.call_mppd(k.integrate_pos, m, qpos.ctypes.data, vsum.ctypes.data, dt)
    for j in range(nv):
        qvel[j] = v0[j] + dt * (_W[0] * acc[0, j] + _W[1] * acc[1, j] + _W[2] * acc[2, j] + _W[3] * acc[3, j])
    ff = k.ff
    for a in range(n):
        ff[a, 0] = ca.side[a] * ca.step_N[a, 2]
        ff[a, 1] = ca.step_N[a, 0] - ca.step_N[a, 1]
    rec.w_damping += dt * power
    rec.steps += 1
    dv.engine[0].applied = 1          # xfrc_applied holds the contact: cleared before the next step
    return 0


class WheelContact:
    """A Simulation's car on compliant wheels (module text): made by :func:`attach`; ``arrays``
    go to the step loop (engine.StepLoop), the rest reads its results."""

    def __init__(self, sim, arrays: ContactArrays, params: ContactParams, delta0: float):
        self.sim, self.arrays, self.params, self.delta0 = sim, arrays, params, delta0

    @property
    def damping_work(self) -> float:
        """J dissipated by the tyres' and slides' damping since the start."""
        return float(self.arrays.rec[0]["w_damping"])

    @property
    def elastic(self) -> float:
        """J stored in the tyres at the last step's start."""
        return float(self.arrays.rec[0]["elastic"])

    @property
    def step_N(self) -> np.ndarray:
        """(n, 3) the last step's RK4-mean running, up-stop, guide force per wheel set [N]."""
        return self.arrays.step_N

    @property
    def step_force(self) -> np.ndarray:
        """(n, 3) the last step's RK4-mean world force of the rails on each follower [N]."""
        return self.arrays.step_force

    def evaluate(self) -> tuple[float, float]:
        """The contact on the current state (positions, velocities; no step): fills N, force
        and MuJoCo's derived quantities through the acceleration with the contact applied
        (xfrc_applied = the contact alone). Returns (damping power [W], elastic energy [J])."""
        m, d, ca = self.sim.model, self.sim.data, self.arrays
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        ca.base[:] = 0.0
        s = ca.s.copy()
        out = stage_contact(ca, s, d.site_xpos, d.cvel, d.subtree_com, d.xipos, d.xfrc_applied)
        mujoco.mj_forwardSkip(m, d, int(mujoco.mjtStage.mjSTAGE_VEL), 0)
        self.sim.mark_applied()
        return out


def attach(sim, params: ContactParams, irregularity=None, settle: bool = True) -> WheelContact:
    """Put ``sim``'s car (a single car, placed) on compliant wheels: its rail rows off, the
    running-wheel slides held by springs, the car lowered onto its tyres (``settle``: each
    running wheel at its static penetration under an equal share of the weight, so that a ride
    does not start with the car dropping), the step loop's contact step on.

    ``irregularity``: a :class:`coaster_mj.track.irregularity.Irregularity` (None: the design
    rails), or a tuple (dev (2 rails, 2 directions, n) [m], ds [m], period [m])."""
    m, d = sim.model, sim.data
    if len(sim.cars) != 1:
        raise CoasterError(f"{sim.vehicle.source}: vehicle.contact = 'compliant' rides a single car only, "
                           f"not a train of {len(sim.cars)}")
    if np.any(m.jnt_stiffness) or np.any(m.dof_damping):
        raise CoasterError(f"{sim.vehicle.source}: the vehicle model has joint springs or dampers that the "
                           "compliant car would switch on")
    track, ix = sim.track, sim.index
    d.eq_active[:sim.n_rows] = 0
    dis = mujoco.mjtDisableBit      # the rigid model disables springs and dampers: the slides need them
    m.opt.disableflags &= ~(int(dis.mjDSBL_SPRING) | int(dis.mjDSBL_DAMPER))
    slide_dofs, slide_c = [], []
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and m.body_rootid[m.jnt_bodyid[j]] == ix.body["beam"]:
            dof, qa = m.jnt_dofadr[j], m.jnt_qposadr[j]
            mass = float(m.body_mass[m.jnt_bodyid[j]])
            m.jnt_stiffness[j] = SLIDE_STIFFNESS
            m.qpos_spring[qa] = d.qpos[qa]
            m.dof_damping[dof] = 2.0 * SLIDE_DAMPING_RATIO * math.sqrt(SLIDE_STIFFNESS * mass)
            slide_dofs.append(int(dof))
            slide_c.append(float(m.dof_damping[dof]))
    followers = sim.vehicle.followers()
    n = len(followers)
    side = np.array([float(f.side) for f in followers])
    keys = [(f.bogie, int(f.name.rsplit("_", 1)[1])) for f in followers]
    if irregularity is None:
        dev, ds, period = np.zeros((2, 2, 2)), 1.0, track.length
    elif isinstance(irregularity, tuple):
        dev, ds, period = irregularity
    else:
        dev = np.stack([np.stack([irregularity.deviation(r, c) for c in ("lateral", "vertical")])
                        for r in ("left", "right")])
        ds, period = irregularity.spec.ds, irregularity.length
    rec = np.zeros(1, CONTACT)
    rs = sim.anchors.rails
    r = rec[0]
    r["K_running"], r["K_upstop"], r["K_guide"] = params.K["running"], params.K["upstop"], params.K["guide"]
    r["alpha"], r["dev_ds"], r["dev_len"] = params.alpha, float(ds), float(period)
    r["rail_h"], r["rail_length"], r["closed"], r["max_drift"] = rs.h, rs.length, bool(rs.closed), sim.max_drift
    efc = np.zeros(2 * n)
    ip = np.intp
    sites = np.asarray(ix.follower_site, dtype=ip)
    ca = ContactArrays(rec, rs._c, np.where(side > 0, 0, 1).astype(ip), sites,
                       np.asarray(m.site_bodyid[sites], dtype=ip), np.asarray(m.body_rootid, dtype=ip),
                       sim.anchors.s.copy(), np.zeros(n), np.ascontiguousarray(dev, dtype=float),
                       np.array([params.play_vertical[k] for k in keys]),
                       np.array([params.play_lateral[k] for k in keys]), side, sim.anchors.sign,
                       np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3, 2)), np.zeros((n, 3)), np.zeros((n, 3)),
                       np.zeros((m.nbody, 6)), efc, np.zeros(2 * n), np.array([efc.ctypes.data], dtype=np.int64),
                       np.array(slide_dofs, dtype=ip), np.array(slide_c), np.zeros((n, 3)), np.zeros((n, 3)),
                       np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 2)))
    delta0 = 0.0
    mujoco.mj_kinematics(m, d)
    if settle:
        weight = float(m.body_subtreemass[ix.body["beam"]]) * float(np.linalg.norm(m.opt.gravity))
        delta0 = (weight / n / params.K["running"]) ** (2.0 / 3.0)
        up = track.heartline.frame(sim.s)[:, 2]
        qa = ix.joint_qpos["base"]
        d.qpos[qa:qa + 3] -= delta0 * up
    mujoco.mj_forward(m, d)
    if d.nefc != 0:
        raise CoasterError(f"{sim.vehicle.source}: {d.nefc} constraint rows remain with the rail rows off")
    # the guards: no rows, and the efc pointer check reads the contact's own row array's address
    g = sim._guard
    g[0]["nefc"] = 0
    g[0]["efc_at"] = ca.efc_ptr.ctypes.data
    wc = WheelContact(sim, ca, params, delta0)
    sim.contact = wc
    sim._loop = None
    return wc


def irregularity_file(vehicle) -> Path | None:
    """The irregularity file the vehicle's [contact] names (relative to the vehicle file), or None."""
    name = vehicle.contact.irregularity
    return (Path(vehicle.source).parent / name) if name else None


def attach_ride(sim, vehicle, friction, irregularity=None, contact: ContactParams | None = None) -> WheelContact:
    """:func:`attach` for a ride: the contact of the vehicle file (``contact``: in its place, the
    sweep factors) with the tyre of ``friction`` (FrictionParams), over ``irregularity`` (an
    Irregularity; default the one the vehicle file names, generated over the track's length)."""
    cp = contact or contact_params(vehicle, friction)
    if irregularity is None:
        irregularity = ride_irregularity(vehicle, sim.track.length)
    return attach(sim, cp, irregularity)


def ride_irregularity(vehicle, length: float):
    """The Irregularity of the file the vehicle's [contact] names, over a track of ``length``
    (None: design rails); a bad file is one clear error naming it."""
    path = irregularity_file(vehicle)
    if path is None:
        return None
    if not path.is_file():
        raise CoasterError(f"{vehicle.source}: contact.irregularity: no file {path}")
    return generate(load_irregularity(path), length)
