"""The ride's per-step forces: friction, drag and control on the MuJoCo car, and its recorded rows.

:class:`RideForces` holds the ride's parameters and state; the ride runs compiled, many steps per
call (coaster_mj/sim/ride_loop.py, the same arithmetic), and :meth:`RideForces.__call__` is the
same per-step physics as a Python callback of :class:`coaster_mj.sim.engine.Simulation`
(``RideOptions(python_step=True)``: the compiled loop's peer, equal bit for bit). Items 1-4 are refreshed every
``[ride] force_interval`` (5 ms, the thesis used its 10 ms step) and held in between, item 5
runs every step:

1. wheel normal forces by wheel type from the follower reactions of the PREVIOUS step
   (thesis §2.4: friction uses the previous step's normal force; eq. J.3-J.5, wheels.py);
2. per wheel the rolling resistance (eq. 2.3-2.4, App. E) and the bearing resistance
   (eq. 2.5, App. F), applied at the wheel's contact point on the body that carries it,
   against that point's velocity (along the rail), regularised by tanh(|v|/v_reg) at rest;
3. the pivot bearing moment (SKF 32922 pair, App. F) from the last pivot load, on the spin;
4. air drag (§2.5, App. G): the gondola's on the gondola at its spin axis (the thesis put it
   on the beam for convenience, §2.5.4: here it loads the pivot as it does in reality), the
   chassis' and bogies' on the beam at its CoM, both against the air-relative velocity
   (still air unless RideOptions.wind / head_wind say otherwise: operating-case sweeps);
5. motion control per section (control.py): the drive/chain/brake force along the track at
   the beam CoM and the gondola torque on the pivot.

The work of each force family is integrated with the trapezoidal rule (the held force times
the mean of its point's velocities at the start and end of the hold; the control per step),
so the energy bookkeeping E(t) - E(0) = W_friction + W_drag + W_control can be checked on
the results.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from coaster_mj.constants import G0
from coaster_mj.errors import CoasterError
from coaster_mj.sim.drag import drag_forces
from coaster_mj.sim.friction import WheelFrictionModel, pivot_bearing_moment
from coaster_mj.sim.metrics import SECTION_INDEX
from coaster_mj.sim.options import RideOptions, RideParams
from coaster_mj.sim.ride_kernels import (
    add_wind_forces,
    air_velocity,
    apply_forces,
    beam_row,
    circular_mean_s,
    friction_stats,
    held_work,
    max_drift,
    point_velocities,
    relative_flow,
    ride_state,
    wheel_forces,
    wind_work,
)
from coaster_mj.sim.wheels import assignment_matrix, follower_names, wheel_set

GUIDE_CONTACT_N = 1.0   # N: a guide wheel counts as touching above this load (mean mu "while in contact")


class RideForces:
    """The per-step callback: friction, drag, control, work integrals and row recording."""

    def __init__(self, sim, params: RideParams, options: RideOptions, controller, writer, s_start: float,
                 car: int = 0):
        m, d = sim.model, sim.data
        self.sim, self.m, self.d, self.p, self.opt = sim, m, d, params, options
        self.ctl, self.writer = controller, writer
        # car ``car`` (0-based) of a train: its index, vehicle, loads and its followers' s (a view)
        self.car = car
        ix = self.index = sim.cars[car]
        veh = self.vehicle = sim.car_vehicles[car]
        self.extractor = sim.extractors[car]
        self.row0 = 16 * car                         # its first rail row (engine.N_ROWS per car)
        self.fs = sim.anchors.s[8 * car:8 * car + 8]
        self.ws = wheel_set()
        self.csite = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{ix.prefix}contact_{w}")
                               for w in self.ws.names])
        if np.any(self.csite < 0):
            raise CoasterError(f"{veh.source}: the model lacks contact sites for some wheels")
        self.cbody = m.site_bodyid[self.csite].copy()
        b_beam, b_gond = ix.body["beam"], ix.body["gondola"]
        # bodies the 26 forces act on: 24 wheel holders, the gondola (its drag), the beam (chassis drag)
        self.pbody_force = np.concatenate([self.cbody, [b_gond, b_beam]])
        hold, inv = np.unique(self.pbody_force, return_inverse=True)
        self.holder_ids = hold                       # bodies that get point forces ...
        self.hold = inv.astype(np.intp)              # ... and each point's body among them
        self.AFT = np.zeros((len(hold), 6))          # held wrench per body (xfrc_applied convention)
        side = {f.bogie: f.side for f in veh.followers()}
        self.G = assignment_matrix(self.ws, follower_names(), side)
        self.fm = WheelFrictionModel(self.ws.types, params.friction)
        # operating-factor multipliers (1.0 = the physical model as calibrated: x * 1.0 == x exactly)
        self.fm.mu1 = self.fm.mu1 * np.array([options.rolling_scale.get(t, 1.0) for t in self.ws.types])
        self.k_bearing = np.array([options.bearing_scale.get(t, 1.0) for t in self.ws.types])
        self.k_pivot = float(options.bearing_scale.get("pivot", 1.0))
        self.wind = np.asarray(options.wind, float)
        self.has_wind = bool(np.any(self.wind != 0.0) or options.head_wind != 0.0)
        self.w_air = None                            # air velocity of the held drag (None: still air)
        self._w = np.zeros(3)                        # its buffer (the kernels write into it)
        self._beam_row = np.zeros(6)                 # beam_ext_F*, beam_w* of a row
        self.inv_vreg = 1.0 / params.friction.v_reg
        self.guide_contact = GUIDE_CONTACT_N
        self.j_pivot = self.extractor.names.index("pivot")
        self.is_run = np.array([t == "running" for t in self.ws.types])
        # the other wheel of the same type on the same bogie (its pair), for the thesis-style mu
        self.pair = np.array([next(j for j, (t2, b2, i2) in enumerate(zip(self.ws.types, self.ws.bogie, self.ws.station,
                                                                           strict=True))
                                   if t2 == t and b2 == b and i2 != i)
                              for t, b, i in zip(self.ws.types, self.ws.bogie, self.ws.station, strict=True)])
        self.is_guide = np.array([t == "guide" for t in self.ws.types])
        self.b_beam = ix.body["beam"]
        self.b_gond = ix.body["gondola"]
        self.root = int(m.body_rootid[self.b_beam])
        self.pbody = np.concatenate([self.cbody, [self.b_beam, self.b_beam]])  # the axis point moves with the beam
        self.P = np.zeros((len(self.pbody), 3))
        self.vel = np.zeros((len(self.pbody), 3))
        self.vel_ref = np.zeros((len(self.pbody), 3))    # point velocities at the last refresh
        nw = len(self.ws.names)
        self.N, self.mu, self.Frr, self.Fbr, self.c_rr, self.c_br = (np.zeros(nw) for _ in range(6))
        self.state = np.zeros(11)
        self.fstats = np.zeros(6)
        self._dof_base = ix.joint_dof["base"]
        self._q_pivot = ix.joint_qpos["pivot"]
        self._xfrc, self._qfrc = d.xfrc_applied, d.qfrc_applied
        self.site_pivot = ix.site(m, "joint_pivot")
        self.gondola_h = float(veh.bodies["gondola"].com[2] - veh.joints["pivot"].anchor[2])
        self.dof_pivot = ix.joint_dof["pivot"]
        self.mass = float(m.body_subtreemass[self.b_beam])
        # a train's mass (the section controllers share it, ride_loop.share_control_mass)
        self.train_mass = float(sum(m.body_subtreemass[ix.body["beam"]] for ix in sim.cars))
        m_rot = veh.rotating_part(sim.config)[0]
        self.pivot_load = (0.0, m_rot * G0)            # (radial, axial) until the first loads
        self.L = sim.track.length
        self.closed = sim.track.closed
        self.s_offset = beam_offset(veh)
        self.s_prev = None
        self.laps = 0
        self.s_start = s_start
        self.n_out = max(int(round(options.dt_out / sim.dt)), 1)
        # friction and drag are refreshed every n_force steps and held in between (the thesis
        # updated them every 10 ms step, §2.4.3); the control runs every step
        self.n_force = math.gcd(max(int(round(params.control.ride.force_interval / sim.dt)), 1), self.n_out)
        # (a divisor of the row interval: rows then see the work integrals up to date)
        self.k = 0
        self.done = False
        # work integrals (J) and the previous step's forces for the trapezoidal rule
        self.W = {"rolling": 0.0, "bearing": 0.0, "drag": 0.0, "control": 0.0}
        self.held = None          # (point velocities, spin rate, t) at the last force refresh
        self.prev_ctl = None      # last step's control force (world), beam CoM velocity, torque, rate
        # running summaries
        self.v_max = 0.0
        self.drift_max = 0.0
        self.Dg = self.Dc = self.M = self.T_br = self.c_g = self.c_c = 0.0
        self.pending = None
        self.cols = writer.index if writer is not None else None
        if writer is not None:
            self.col_N, self.col_Frr, self.col_Fbr = (np.array([writer.index[f"wheel_{w}_{q}"] for w in self.ws.names])
                                                      for q in ("N", "Frr", "Fbr"))
            self.load_cols, self.load_src = load_columns(writer.index, self.extractor, ix.passengers)
        self.body_writer = None
        # the car's moving bodies (its tree: a train's other cars are other trees)
        self.pose_ids = np.array([b for b in range(1, m.nbody) if m.body_mocapid[b] < 0
                                  and m.body_rootid[b] == self.b_beam])
        seats = ix.passengers
        self.seats = tuple(seats)
        self.slide_q = [(j, int(ix.joint_qpos[j])) for j in slider_joints(veh)]
        # range of each prismatic follower's travel over the rows (Table 2.3's "track oscillation")
        self.slide_lo = np.full(len(self.slide_q), np.inf)
        self.slide_hi = np.full(len(self.slide_q), -np.inf)

    # -- helpers -----------------------------------------------------------------------------
    def beam_s(self, follower_s) -> float:
        """Heartline s of the beam CoM from the followers' s, safe across the wrap of a closed
        track (a plain mean of wrapped values jumps by L/2 while the car straddles s = 0)."""
        return beam_s(follower_s, self.L, self.closed, self.s_offset)

    def unwrap(self, s: float) -> float:
        if self.closed and self.s_prev is not None and s - self.s_prev < -0.5 * self.L:
            self.laps += 1
        self.s_prev = s
        return s + self.laps * self.L

    # -- the step ------------------------------------------------------------------------------
    def __call__(self, ctx) -> None:
        d, opt, sim = self.d, self.opt, self.sim
        t, dt = float(d.time), sim.dt
        st = self.state
        ride_state(self.fs, self.L, self.closed, self.s_offset, d.xmat, d.qpos, d.qvel, d.cvel, d.xipos,
                   d.subtree_com, self.b_beam, self.root, self._dof_base, self._q_pivot, self.dof_pivot, st)
        s_raw, v, th, om, g_t, vc0, vc1, vc2, x0, x1, x2 = st.tolist()
        s = self.unwrap(s_raw)
        vc = (vc0, vc1, vc2)
        if self.prev_ctl is not None:     # work of last step's control force and gondola torque
            f, w0, T, om0 = self.prev_ctl
            self.W["control"] += 0.5 * dt * (f[0] * (w0[0] + vc0) + f[1] * (w0[1] + vc1) + f[2] * (w0[2] + vc2)
                                             + T * (om0 + om))

        if self.k % self.n_force == 0:
            # points the forces act at: 24 wheel contacts, the gondola axis point, the beam CoM;
            # their velocities from the com-based body velocities (cvel about the root subtree CoM)
            point_velocities(d.site_xpos, d.xipos, d.cvel, d.subtree_com, d.xmat, self.csite, self.site_pivot,
                             self.gondola_h, self.b_beam, self.root, self.pbody, self.P, self.vel)
            self._held_work(om, t)
            self._update_forces(ctx, v, th, om)
            self.vel_ref, self.vel = self.vel, self.vel_ref
            self.held = (om, t)

        # motion control; then the held point forces, the control force and the pivot torque
        # (control + bearing moment) into MuJoCo's applied forces
        out = self.ctl.update(t, dt, s, v, g_t, th, om)
        apply_forces(self._xfrc, self._qfrc, self.holder_ids, self.AFT, self.b_beam, out.force, x0, x1, x2,
                     self.dof_pivot, out.torque + self.T_br)
        ctx.mark_applied()
        self.done = out.done
        self.prev_ctl = ((out.force * x0, out.force * x1, out.force * x2), vc, out.torque, om)
        # rows: the loads of a staged step arrive with the next step
        if self.pending is not None and ctx.loads is not None and ctx.loads.t == self.pending:
            if self.writer is not None:
                self._write_row(ctx.loads)
            self.pending = None
        if self.k % self.n_out == 0:
            self._stage_row(t, s, v, th, om, out)
        if abs(v) > self.v_max:
            self.v_max = abs(v)
        if opt.progress is not None and self.k % 100 == 0:
            opt.progress(t, s % self.L if self.closed else s)
        self.k += 1

    def _update_forces(self, ctx, v, th, om) -> None:
        """Friction and drag of this step from the previous step's loads (held n_force steps)."""
        p, opt = self.p, self.opt
        vel = self.vel
        if opt.friction:
            A, B = self.fm.bearing_coeffs(v)
            A, B = A * self.k_bearing, B * self.k_bearing
            loads = ctx.loads
            if loads is not None:
                pf = loads.block("joint")[self.j_pivot, 0]
                self.pivot_load = (math.hypot(pf[0], pf[1]), abs(pf[2]))
            fp = p.friction
            self.M = float(pivot_bearing_moment(self.pivot_load[0], self.pivot_load[1], om, fp.pivot_bearing,
                                                fp.lubrication, fp.bearings_at_pivot)) * self.k_pivot
            self.T_br = -self.M * math.tanh(om / fp.omega_reg)
        else:
            A = B = self.N
            self.M = self.T_br = 0.0
        # air drag on the gondola (at its spin axis) and on chassis + bogies (beam CoM)
        self.w_air = None
        if opt.drag and self.has_wind:
            self._drag_in_wind(th)
        elif opt.drag:
            sg, sc = math.hypot(*vel[24]), math.hypot(*vel[25])
            self.Dg = float(p.drag.gondola_force(sg, th))
            self.Dc = float(p.drag.chassis_force(sc))
            self.c_g, self.c_c = -self.Dg / max(sg, 1e-12), -self.Dc / max(sc, 1e-12)
        else:
            self.Dg = self.Dc = self.c_g = self.c_c = 0.0
        # = ctx.apply_force(body, f, point=P) for every point: the documented accumulation into
        # xfrc_applied (force, and its moment about the body CoM), summed per body once
        wheel_forces(self.G, ctx.follower_forces[8 * self.car:8 * self.car + 8], vel, self.P, self.d.xipos, self.pbody_force, self.hold,
                     self.fm.mu1, A, B, self.inv_vreg, opt.friction, self.c_g, self.c_c, self.N, self.mu,
                     self.Frr, self.Fbr, self.c_rr, self.c_br, self.AFT)
        if self.w_air is not None:
            self._add_wind_forces()

    def air_velocity(self) -> np.ndarray:
        """Wind (air velocity, world) at the car: the uniform vector plus the along-track part,
        -head_wind along the beam x axis (a head wind blows against the travel)."""
        w = np.zeros(3)
        air_velocity(self.d.xmat, self.b_beam, self.wind, float(self.opt.head_wind), w)
        return w

    def _drag_in_wind(self, th) -> None:
        """Drag on the air-relative velocity v - w (eq. 2.6 with the relative speed, §2.5):
        the magnitude and C_D(v) from the relative speed, the gondola's angle taken to the
        relative flow (its yaw in the beam's x-y plane), the force along -(v - w)."""
        # the compiled loop's kernels (ride_loop.refresh_forces), so both paths agree bit for bit
        w, d = self._w, self.d
        air_velocity(d.xmat, self.b_beam, self.wind, float(self.opt.head_wind), w)
        sg, sc, yaw = relative_flow(self.vel, len(self.N), d.xmat, self.b_beam, w)
        dg, dc = drag_forces(*self.p.drag.kernel_args(), sg, th - yaw, sc)
        self.Dg, self.Dc = float(dg), float(dc)
        self.c_g, self.c_c = -self.Dg / max(sg, 1e-12), -self.Dc / max(sc, 1e-12)
        self.w_air = w

    def _add_wind_forces(self) -> None:
        """The kernel applies c v at the drag points; the drag is c (v - w): add -c w there
        (force, and its moment about the body's CoM, as wheel_forces accumulates them)."""
        add_wind_forces(self.AFT, self.hold, self.pbody_force, self.P, self.d.xipos, len(self.N), self.c_g,
                        self.c_c, self.w_air)

    def _held_work(self, om, t) -> None:
        """Work of the forces held since the last refresh, trapezoidal over that interval.

        A held force is f = c v_ref (v_ref: its point's velocity at the refresh), so its power
        is c v_ref . v; the pivot bearing moment T_br does T_br omega.
        """
        if self.held is None:
            return
        om0, t0 = self.held
        w_rr, w_br, w_dr = held_work(self.vel_ref, self.vel, self.c_rr, self.c_br, self.c_g, self.c_c)
        h = 0.5 * (t - t0)
        W = self.W
        W["rolling"] += h * w_rr
        W["bearing"] += h * (w_br + self.T_br * (om0 + om))
        W["drag"] += h * w_dr
        if self.w_air is not None:     # the held drag is c (v_ref - w): its -c w part's work
            W["drag"] -= h * wind_work(self.w_air, self.vel_ref, self.vel, len(self.N), self.c_g, self.c_c)

    def _stage_row(self, t, s, v, th, om, out) -> None:
        m, d = self.m, self.d
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        drift = max_drift(d.efc_pos[self.row0:self.row0 + 16])
        self.drift_max = max(self.drift_max, drift)
        friction_stats(self.N, self.mu, self.fm.mu1, self.is_run, self.is_guide, self.pair, GUIDE_CONTACT_N,
                       self.fstats)
        self.pending = t
        for k, (_, q) in enumerate(self.slide_q):
            self.slide_lo[k] = min(self.slide_lo[k], d.qpos[q])
            self.slide_hi[k] = max(self.slide_hi[k], d.qpos[q])
        self.sim.compute_loads_next_step()     # pivot load for the bearing, and the row's loads
        if self.writer is None:
            return
        row = self.writer.row()
        row[:] = np.nan
        c = self.cols
        row[c["t"]], row[c["s"]], row[c["v"]] = t, s, v
        row[c["gondola_angle"]], row[c["gondola_rate"]] = th, om
        row[self.col_N], row[self.col_Frr], row[self.col_Fbr] = self.N, self.Frr, self.Fbr
        row[c["drag_gondola"]], row[c["drag_chassis"]] = self.Dg, self.Dc
        row[c["ctrl_F"]], row[c["ctrl_T"]], row[c["v_ref"]] = out.force, out.torque, out.v_ref
        # force on the beam outside its joints, beam frame: the control force along the beam x
        # axis plus the held chassis drag c_c (v - w) (its point's velocity at the last refresh,
        # relative to the air); the beam's angular velocity (cvel: [angular; linear], world axes)
        bx = self._beam_row
        w = self.w_air if self.w_air is not None else self._w     # still air: zeros
        beam_row(d.xmat, d.cvel, self.b_beam, self.c_c, self.vel_ref, len(self.N), w, out.force, bx)
        row[c["beam_ext_Fx"]], row[c["beam_ext_Fy"]], row[c["beam_ext_Fz"]] = bx[:3]
        row[c["beam_wx"]], row[c["beam_wy"]], row[c["beam_wz"]] = bx[3:]
        for name, q in self.slide_q:
            row[c[name]] = d.qpos[q]
        row[c["section"]] = SECTION_INDEX.get(out.section, -1)
        row[c["pivot_Mbr"]] = self.M
        row[c["E_mech"]] = float(d.energy[0] + d.energy[1])
        row[c["E_kin"]] = float(d.energy[1])
        for k in ("rolling", "bearing", "drag", "control"):
            row[c[f"W_{k}"]] = self.W[k]
        row[c["follower_drift"]] = drift
        if self.body_writer is not None:
            pr = self.body_writer.row()
            pr[0] = t
            n = 3 * len(self.pose_ids)
            pr[1:1 + n] = d.xpos[self.pose_ids].ravel()
            pr[1 + n:] = d.xquat[self.pose_ids].ravel()
            self.body_writer.commit()

    def _write_row(self, loads) -> None:
        """The staged row's joint loads, accelerations and PMP values from that step's loads."""
        self.writer.row()[self.load_cols] = loads.flat[self.load_src]
        self.writer.commit()
        self.pending = None

    @property
    def stats(self) -> dict:
        f = self.fstats
        return {"v_max": self.v_max, "drift_max": self.drift_max, "mu_run_sum": f[0], "mu_run_n": int(f[1]),
                "mu_guide_sum": f[2], "mu_guide_n": int(f[3]), "mu_run_pair_sum": f[4], "mu_guide_pair_sum": f[5]}

    def finish(self) -> None:
        """Write the last staged row (its loads are those of the last step)."""
        if self.pending is not None and self.sim.last is not None and self.sim.last.t == self.pending:
            self._write_row(self.sim.last)
        self.pending = None


def slider_joints(vehicle) -> list[str]:
    """The prismatic (running-wheel follower) joints of the vehicle, in file order."""
    return [n for n, j in vehicle.joints.items() if j.type == "prismatic"]


def load_columns(index: dict, ext, seats) -> tuple[np.ndarray, np.ndarray]:
    """(columns, flat indices): where each loads column of timeseries.parquet comes from in a
    step's flat loads array (:class:`coaster_mj.sim.kinematics.StepLoads`, ``ext.layout``)."""
    cols, src = [], []

    def take(col0: str, block: str, offset: int) -> None:
        sl, _ = ext.layout[block]
        cols.extend(range(index[col0], index[col0] + 3))
        src.extend(range(sl.start + offset, sl.start + offset + 3))

    for j, name in enumerate(ext.names):            # joint block (nj, 2, 3): force, torque
        if f"{name}_Fx" in index:                   # pivot, front, rear, hinge_fl ... (not the sliders)
            take(f"{name}_Fx", "joint", 6 * j)
            take(f"{name}_Tx", "joint", 6 * j + 3)
    take("beam_ax", "beam", 0)                          # beam block rows: see StepLoads._BEAM
    take("beam_alx", "beam", 3 * 2)
    take("rot_ax", "beam", 3 * 4)
    for i, k in enumerate(ext.seats):
        take(f"pmp{k}_x", "pmp", 3 * i)
    for a, end in enumerate(("front", "rear")):      # a train's drawbars (sim.train_run)
        if f"coupling_{end}_Fx" in index:
            take(f"coupling_{end}_Fx", "coupling", 3 * a)
    cols.append(index["theta_rear"])
    src.append(ext.layout["theta"][0].start)
    if list(seats) != list(ext.seats):
        raise CoasterError("ride: the occupied seats of the model and of the loads differ")
    return np.array(cols), np.array(src)


def beam_offset(vehicle) -> float:
    """Beam CoM x minus the mean follower x (vehicle frame) [m]."""
    return float(vehicle.bodies["beam"].com[0] - np.mean([f.point[0] for f in vehicle.followers()]))


def beam_s(follower_s, length: float, closed: bool, offset: float) -> float:
    """Beam-CoM heartline s: circular mean of the follower s plus the CoM's offset."""
    return float(circular_mean_s(np.asarray(follower_s, dtype=float), float(length), bool(closed), float(offset)))
