"""The full ride cycle: friction, drag and control on the MuJoCo car, recorded to results files.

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
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.sim.control import ControlSettings, RideController, check_timestep, load_control_settings
from coaster_mj.sim.drag import DragModel, drag_forces, load_drag_model
from coaster_mj.sim.friction import (
    FrictionParams,
    WheelFrictionModel,
    load_friction_params,
    pivot_bearing_moment,
)
from coaster_mj.sim.results import TimeseriesWriter, ride_columns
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
from coaster_mj.sim.ride_loop import RideLoop
from coaster_mj.sim.wheels import assignment_matrix, follower_names, wheel_set

G = 9.80665
PARAM_FILES = ("friction.toml", "drag.toml", "control.toml")
START_MARGIN = 0.5      # m: the rearmost follower starts this far into station_exit (clear of s = 0)
GUIDE_CONTACT_N = 1.0   # N: a guide wheel counts as touching above this load (mean mu "while in contact")


def shipped_models_dir() -> Path:
    """The models/ directory shipped with the package (package data, :func:`coaster_mj.io.shipped_dir`)."""
    from coaster_mj.io import shipped_dir

    return shipped_dir("models")


@dataclass(frozen=True)
class RideParams:
    """Friction, drag and control parameters (models/friction.toml, drag.toml, control.toml)."""

    friction: FrictionParams
    drag: DragModel
    control: ControlSettings
    files: dict = field(default_factory=dict)     # name -> Path (for the input hashes)


def load_ride_params(search_dirs=()) -> RideParams:
    """Load the three parameter files from the first directory holding each (else shipped)."""
    dirs = [Path(d) for d in search_dirs] + [shipped_models_dir()]
    files = {}
    for name in PARAM_FILES:
        files[name] = next((d / name for d in dirs if (d / name).is_file()), dirs[-1] / name)
    return RideParams(load_friction_params(files["friction.toml"]), load_drag_model(files["drag.toml"]),
                      load_control_settings(files["control.toml"]), files)


@dataclass
class RideOptions:
    friction: bool = True          # rolling + bearing friction (wheels and pivot)
    drag: bool = True
    dt_out: float = 0.01           # s between recorded rows (the thesis's fixed step)
    s0: float | None = None        # start s of the beam's reference point; default: in station_exit
    v0: float = 0.0                # start speed (> 0: a car placed moving, e.g. a piece of the ride)
    progress: object = None        # callable(t, s) every ~0.1 s of simulated time
    timestep: float | None = None  # RK4 step [s]; default [constraints] timestep (1 ms: see
    #                                scripts/timestep_study.py for why the ride keeps it)
    reanchor_every: int | None = None  # default [constraints] reanchor_every
    # operating factors (issue 18, SPEC §12); the defaults leave the ride as it was, bit for bit
    wind: tuple = (0.0, 0.0, 0.0)  # m/s: uniform air velocity, world frame; drag acts on the air-relative velocity
    head_wind: float = 0.0         # m/s: wind along the track against the car's x axis (+ head, - tail)
    rolling_scale: dict = field(default_factory=dict)  # wheel type -> multiplier on its rolling resistance
    bearing_scale: dict = field(default_factory=dict)  # wheel type or "pivot" -> multiplier on the bearing moment
    spin0: float = 0.0             # rad: gondola angle at the start, held on the lift, the angle at release
    callbacks: tuple = ()          # Python fn(ctx) per step (Simulation.add_callback): one step per call
    compiled_callback: tuple | None = None   # (numba cfunc, params array): Simulation.add_compiled_callback
    python_step: bool = False      # the Python-stepped ride (RideForces as a Simulation callback): the
    #                                peer of the compiled loop in the tests, same numbers


class RideForces:
    """The per-step callback: friction, drag, control, work integrals and row recording."""

    def __init__(self, sim, params: RideParams, options: RideOptions, controller, writer, s_start: float):
        m, d = sim.model, sim.data
        self.sim, self.m, self.d, self.p, self.opt = sim, m, d, params, options
        self.ctl, self.writer = controller, writer
        veh = sim.vehicle
        self.ws = wheel_set()
        self.csite = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"contact_{w}") for w in self.ws.names])
        if np.any(self.csite < 0):
            raise CoasterError(f"{veh.source}: the model lacks contact sites for some wheels")
        self.cbody = m.site_bodyid[self.csite].copy()
        b_beam, b_gond = sim.index.body["beam"], sim.index.body["gondola"]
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
        self.j_pivot = sim.extractor.names.index("pivot")
        self.is_run = np.array([t == "running" for t in self.ws.types])
        # the other wheel of the same type on the same bogie (its pair), for the thesis-style mu
        self.pair = np.array([next(j for j, (t2, b2, i2) in enumerate(zip(self.ws.types, self.ws.bogie, self.ws.station,
                                                                           strict=True))
                                   if t2 == t and b2 == b and i2 != i)
                              for t, b, i in zip(self.ws.types, self.ws.bogie, self.ws.station, strict=True)])
        self.is_guide = np.array([t == "guide" for t in self.ws.types])
        self.b_beam = sim.index.body["beam"]
        self.b_gond = sim.index.body["gondola"]
        self.root = int(m.body_rootid[self.b_beam])
        self.pbody = np.concatenate([self.cbody, [self.b_beam, self.b_beam]])  # the axis point moves with the beam
        self.P = np.zeros((len(self.pbody), 3))
        self.vel = np.zeros((len(self.pbody), 3))
        self.vel_ref = np.zeros((len(self.pbody), 3))    # point velocities at the last refresh
        nw = len(self.ws.names)
        self.N, self.mu, self.Frr, self.Fbr, self.c_rr, self.c_br = (np.zeros(nw) for _ in range(6))
        self.state = np.zeros(11)
        self.fstats = np.zeros(6)
        self._dof_base = sim.index.joint_dof["base"]
        self._q_pivot = sim.index.joint_qpos["pivot"]
        self._xfrc, self._qfrc = d.xfrc_applied, d.qfrc_applied
        self.site_pivot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "joint_pivot")
        self.gondola_h = float(veh.bodies["gondola"].com[2] - veh.joints["pivot"].anchor[2])
        self.dof_pivot = sim.index.joint_dof["pivot"]
        self.mass = float(m.body_subtreemass[self.b_beam])
        m_rot = veh.rotating_part(sim.config)[0]
        self.pivot_load = (0.0, m_rot * G)            # (radial, axial) until the first loads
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
            self.load_cols, self.load_src = load_columns(writer.index, sim.extractor, sim.index.passengers)
        self.body_writer = None
        self.pose_ids = np.array([b for b in range(1, m.nbody) if m.body_mocapid[b] < 0])
        seats = sim.index.passengers
        self.seats = tuple(seats)
        self.slide_q = [(j, int(sim.index.joint_qpos[j])) for j in slider_joints(veh)]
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
        ride_state(sim.anchors.s, self.L, self.closed, self.s_offset, d.xmat, d.qpos, d.qvel, d.cvel, d.xipos,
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
        wheel_forces(self.G, ctx.follower_forces, vel, self.P, self.d.xipos, self.pbody_force, self.hold,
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
        drift = max_drift(d.efc_pos)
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
    cols.append(index["theta_rear"])
    src.append(ext.layout["theta"][0].start)
    if list(seats) != list(ext.seats):
        raise CoasterError("ride: the occupied seats of the model and of the loads differ")
    return np.array(cols), np.array(src)


SECTION_TYPES = ("station_exit", "lift", "gravity", "brake", "turnaround", "station_entry")
SECTION_INDEX = {t: i for i, t in enumerate(SECTION_TYPES)}


def body_pose_units(model, ids) -> dict:
    """Columns of bodies.parquet: t, then per body <name>_{x,y,z} [m] and <name>_{qw,qx,qy,qz}.

    World pose of each moving body's frame (MuJoCo xpos / xquat) at the rows of
    timeseries.parquet, for the replay.
    """
    cols = {"t": "s"}
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(b)) for b in ids]
    for n in names:
        cols.update({f"{n}_x": "m", f"{n}_y": "m", f"{n}_z": "m"})
    for n in names:
        cols.update({f"{n}_qw": "-", f"{n}_qx": "-", f"{n}_qy": "-", f"{n}_qz": "-"})
    return cols


def beam_offset(vehicle) -> float:
    """Beam CoM x minus the mean follower x (vehicle frame) [m]."""
    return float(vehicle.bodies["beam"].com[0] - np.mean([f.point[0] for f in vehicle.followers()]))


def beam_s(follower_s, length: float, closed: bool, offset: float) -> float:
    """Beam-CoM heartline s: circular mean of the follower s plus the CoM's offset."""
    return float(circular_mean_s(np.asarray(follower_s, dtype=float), float(length), bool(closed), float(offset)))


def default_start(vehicle, track) -> float:
    """Start s of the beam's reference point: the whole car inside the station_exit section,
    its rearmost follower START_MARGIN past the section start."""
    rear = -min(f.point[0] for f in vehicle.followers())
    for sec in track.sections or []:
        if sec.type == "station_exit":
            return float(sec.s_start) + rear + START_MARGIN
    raise CoasterError(f"{track.source}: sections.toml has no station_exit section: the ride cycle needs one")


def run_ride(vehicle, track, config: int, params: RideParams, out_dir: str | Path | None,
             options: RideOptions | None = None, t_end: float | None = None, track_hash: str = "",
             timing: dict | None = None) -> dict:
    """Simulate one configuration's full cycle; write timeseries.parquet + model.xml into out_dir.

    Returns the summary dict (without hashes). ``t_end`` stops early (tests of pieces of the
    ride); the cycle is then reported as not completed. ``timing``: a dict that receives the
    stepping's wall and process CPU seconds (``wall_s``, ``cpu_s``; scripts/bench_ride.py).
    """
    from coaster_mj.sim.engine import Simulation

    options = options or RideOptions()
    if not track.sections:
        raise CoasterError(f"{track.source}: no sections: the ride cycle needs sections.toml beside the track")
    s0 = default_start(vehicle, track) if options.s0 is None else float(options.s0)
    cp = vehicle.constraints
    sim = Simulation(vehicle, track, config, s0=s0, v0=options.v0, spin=options.spin0, spin_rate=0.0, loads_every=0,
                     timestep=options.timestep or cp.timestep, reanchor_every=options.reanchor_every or cp.reanchor_every)
    s_start = beam_s(sim.anchors.s, track.length, track.closed, beam_offset(vehicle))
    ctl = RideController(track.sections, track.length, s_start, float(sim.model.body_subtreemass[sim.index.body["beam"]]),
                         vehicle.spin_inertia(config), params.control, moving_start=options.v0 > 0)
    if options.spin0:      # hold the gondola at its start angle (not the nearest full turn) until release
        ctl.hold_angle(float(options.spin0))
    writer = None
    if out_dir is not None:
        out_dir = Path(out_dir)
        # the full model (geoms, rails, light, ground, keyframe `start` at s0) that loads stand-alone
        # and that the replay draws; the simulation itself runs its geom-free model, unchanged
        (out_dir / "model.xml").write_text(sim.model_xml(s0))
        units = ride_columns(wheel_set().names, sim.index.passengers, slider_joints(vehicle))
        meta = {"config": config, "vehicle_hash": vehicle.sha256, "track_hash": track_hash,
                "dt_out": options.dt_out}
        writer = TimeseriesWriter(out_dir / "timeseries.parquet", units, meta)
    cb = RideForces(sim, params, options, ctl, writer, s_start)
    python_step = options.python_step
    if out_dir is not None:
        cb.body_writer = TimeseriesWriter(out_dir / "bodies.parquet", body_pose_units(sim.model, cb.pose_ids), meta)
    if python_step:
        sim.add_callback(cb)
    for fn in options.callbacks:
        sim.add_callback(fn)
    if options.compiled_callback is not None:
        sim.add_compiled_callback(*options.compiled_callback)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    t_stop = params.control.ride.t_max if t_end is None else t_end
    try:
        if python_step:
            sim.run(t_stop, stop=lambda ctx: cb.done)
            cb.finish()
        else:
            RideLoop(sim, cb).run(t_stop)
    finally:
        for w in (writer, cb.body_writer):
            if w is not None:
                w.close()
    wall = time.perf_counter() - wall0
    if timing is not None:
        timing.update(wall_s=wall, cpu_s=time.process_time() - cpu0)
    if t_end is None and not cb.done:
        raise CoasterError(f"the ride did not end within t_max = {t_stop:g} s ({params.files.get('control.toml', 'control.toml')} [ride]): "
                           f"the car is at s = {sim.s:.2f} m, v = {sim.v:.3f} m/s")
    st = cb.stats
    s_final = cb.unwrap(cb.beam_s(sim.anchors.s))
    th = float(sim.data.qpos[sim.index.joint_qpos["pivot"]])
    return {
        "config": config,
        "occupied_seats": list(sim.index.passengers),
        "completed_cycle": bool(cb.done),
        "duration_s": sim.t,
        "track_length_m": track.length,
        "start_s_m": s_start,
        "final_s_m": s_final % track.length if track.closed else s_final,
        "stop_offset_m": s_final - track.length - s_start if cb.done else None,
        "final_gondola_angle_rad": math.remainder(th, 2.0 * math.pi),
        "v_max_mps": st["v_max"],
        "max_follower_drift_m": st["drift_max"],
        # Table 2.3 compares this: the travel of the running wheels' prismatic followers
        "prismatic_travel_pp_m": {name: float(cb.slide_hi[k] - cb.slide_lo[k])
                                  for k, (name, _) in enumerate(cb.slide_q)},
        "mean_rolling_friction_coeff_running": st["mu_run_sum"] / max(st["mu_run_n"], 1),
        "mean_rolling_friction_coeff_guide": st["mu_guide_sum"] / max(st["mu_guide_n"], 1),
        "mean_rolling_friction_coeff_running_pair_load": st["mu_run_pair_sum"] / max(st["mu_run_n"], 1),
        "mean_rolling_friction_coeff_guide_pair_load": st["mu_guide_pair_sum"] / max(st["mu_guide_n"], 1),
        "thesis_rolling_friction_coeff_running": 0.0066,
        "thesis_rolling_friction_coeff_guide": 0.0039,
        "mass_kg": cb.mass,
        "spin_inertia_kgm2": vehicle.spin_inertia(config),
        "work_J": dict(cb.W),
        "wall_s": wall,
        "real_time_factor": sim.t / wall if wall > 0 else None,
        "steps": sim.steps,
        "dt_s": sim.dt,
        "reanchor_every": sim.reanchor_every,
        "dt_out_s": options.dt_out,
    }


# --------------------------------------------------------------------------------------------
# Several configurations, results directories
# --------------------------------------------------------------------------------------------

def track_files(track_path: str | Path) -> list[Path]:
    """The files a track is read from (for its hash): track.csv and sections.toml if present."""
    p = Path(track_path)
    csv = p / "track.csv" if p.is_dir() else p
    files = [csv]
    if (csv.parent / "sections.toml").is_file():
        files.append(csv.parent / "sections.toml")
    return files


def gravity_run_energy(table) -> dict:
    """Energy bookkeeping over the gravity run from a timeseries table (rows of section 2).

    Returns the change of mechanical energy, the work of friction + drag (+ control, zero
    there) and their relative mismatch |dE - W| / |W|.
    """
    sec = table["section"].to_numpy()
    idx = np.nonzero(sec == SECTION_INDEX["gravity"])[0]
    if len(idx) < 2:
        return {"delta_E_J": None, "work_nonconservative_J": None, "mismatch_rel": None}
    i0, i1 = idx[0], idx[-1]
    E = table["E_mech"].to_numpy()
    W = sum(table[f"W_{k}"].to_numpy() for k in ("rolling", "bearing", "drag", "control"))
    dE, dW = float(E[i1] - E[i0]), float(W[i1] - W[i0])
    ke_max = float(table["E_kin"].to_numpy()[i0:i1 + 1].max()) if "E_kin" in table.column_names else None
    return {"delta_E_J": dE, "work_nonconservative_J": dW,
            "mismatch_rel": abs(dE - dW) / abs(dW) if dW else None,
            # integration error |dE - W| against the largest kinetic energy of the run (datum-free)
            "drift_rel_of_max_kinetic": abs(dE - dW) / ke_max if ke_max else None}


def ride_metrics(table, sections) -> dict:
    """Lift speed and brake exit speed of a recorded ride."""
    sec = table["section"].to_numpy()
    v = table["v"].to_numpy()
    out = {}
    lift = np.nonzero(sec == SECTION_INDEX["lift"])[0]
    chain = next((float(s.params.get("chain_speed", 4.0)) for s in sections if s.type == "lift"), None)
    if len(lift) and chain:
        caught = lift[np.argmax(np.abs(v[lift] - chain) < 0.005 * chain)]   # chain has caught the car
        on = lift[lift >= caught]
        out.update(chain_speed_mps=chain, lift_speed_min_mps=float(v[on].min()), lift_speed_max_mps=float(v[on].max()),
                   lift_speed_max_dev_rel=float(np.max(np.abs(v[on] - chain)) / chain),
                   lift_catch_time_s=float(table["t"].to_numpy()[caught] - table["t"].to_numpy()[lift[0]]))
    brake = np.nonzero(sec == SECTION_INDEX["brake"])[0]
    if len(brake):
        out.update(brake_entry_speed_mps=float(v[brake[0]]), brake_exit_speed_mps=float(v[brake[-1]]))
    return out


def simulate_config(track_path, vehicle_path, config: int, out_dir, dt_out: float = 0.01,
                    progress=None, params_dirs=(), friction: bool = True, drag: bool = True,
                    timestep: float | None = None, owned: bool = False) -> dict:
    """One configuration into ``out_dir`` (written atomically): parquet, model.xml, summary.json.

    ``owned``: ``out_dir`` lies inside a directory the caller has claimed (simulate_configs)."""
    from coaster_mj.io import atomic_output_dir, file_hash, tree_hash, write_summary
    from coaster_mj.sim.results import read_timeseries
    from coaster_mj.track import load_track
    from coaster_mj.vehicle.definition import load_vehicle

    veh = load_vehicle(vehicle_path)
    veh.occupied(config)                    # unknown configuration: one clear error
    track = load_track(track_path)
    params = load_ride_params([Path(vehicle_path).parent, *params_dirs])
    check_timestep(params.control, timestep or veh.constraints.timestep, params.files["control.toml"])
    thash = tree_hash(track_files(track_path))
    with atomic_output_dir(out_dir, "simulate", [track_path, vehicle_path], owned=owned) as tmp:
        summary = run_ride(veh, track, config, params, tmp,
                           RideOptions(dt_out=dt_out, progress=progress, friction=friction, drag=drag,
                                       timestep=timestep),
                           track_hash=thash)
        table, _, _ = read_timeseries(tmp / "timeseries.parquet")
        summary.update(ride_metrics(table, track.sections))
        summary["energy_gravity_run"] = gravity_run_energy(table)
        summary.update(vehicle_hash=veh.sha256, track_hash=thash, rows=table.num_rows,
                       track=str(track_path), vehicle=str(vehicle_path))
        inputs = {"vehicle": veh.sha256, "track": thash,
                  **{name: file_hash(p) for name, p in params.files.items()}}
        write_summary(tmp, summary, inputs=inputs)
    return summary


def warm_up(vehicle, track, config: int, params: RideParams) -> None:
    """Compile (or load from numba's on-disk cache) the step kernels in this process by a few
    steps of the ride, so that forked workers inherit them instead of each compiling them
    (about 33 s of CPU on a new install with the compiled ride loop, measured)."""
    run_ride(vehicle, track, config, params, None, RideOptions(), t_end=0.02)


def _worker(args):
    """Process-pool entry: one configuration, progress messages through a queue."""
    track_path, vehicle_path, config, out_dir, dt_out, queue, physics = args
    last = [0.0]

    def progress(t, s):
        if queue is not None and t - last[0] >= 0.2:
            last[0] = t
            queue.put((config, t, s))

    return config, simulate_config(track_path, vehicle_path, config, out_dir, dt_out, progress, owned=True,
                                   **physics)


def simulate_configs(track_path, vehicle_path, configs, out_dir, dt_out: float = 0.01,
                     workers: int | None = None, progress: bool = True, friction: bool = True,
                     drag: bool = True, timestep: float | None = None) -> dict:
    """Run the given configurations (in parallel processes when several) into out_dir/config_N.

    Each config_N directory is written atomically; ``out_dir/summary.json`` (all configurations
    of this run, with the input hashes) is written last, so an interrupted run leaves neither
    a half-written configuration nor a summary claiming one.
    """
    import concurrent.futures as cf
    import multiprocessing as mp
    import os

    from coaster_mj.io import (
        MARKER,
        claim_output_dir,
        clean_stale_partials,
        file_hash,
        tree_hash,
        write_summary,
    )
    from coaster_mj.track import load_track
    from coaster_mj.vehicle.definition import load_vehicle

    claim_output_dir(out_dir, "simulate", [track_path, vehicle_path])   # before any work
    # validate everything once here, so bad input is one clear message before any process starts
    veh = load_vehicle(vehicle_path)
    for c in configs:
        veh.occupied(c)
    track = load_track(track_path)
    default_start(veh, track)
    params = load_ride_params([Path(vehicle_path).parent])
    check_timestep(params.control, timestep or veh.constraints.timestep, params.files["control.toml"])
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / MARKER).write_text("simulate\n")   # from here on this directory is ours
    except OSError as exc:
        raise CoasterError(f"--out {out_dir}: cannot create the output directory there ({exc.strerror})") from None
    clean_stale_partials(out_dir)   # what killed runs of this command left inside it
    # a summary of an earlier run must not vouch for this one while it is incomplete
    (out_dir / "summary.json").unlink(missing_ok=True)
    wall0 = time.perf_counter()
    n_workers = min(len(configs), workers or len(configs), max(os.cpu_count() or 1, 1) * 2)
    results = {}
    physics = {"friction": friction, "drag": drag, "timestep": timestep}
    bar = _Progress(configs, track.length) if progress else None
    try:
        if len(configs) == 1 or n_workers == 1:
            for c in configs:
                cb = (lambda t, s, c=c: bar.update(c, t, s)) if bar else None
                results[c] = simulate_config(track_path, vehicle_path, c, out_dir / f"config_{c}", dt_out, cb,
                                             owned=True, **physics)
                if bar:
                    bar.finish(c)
        else:
            warm_up(veh, track, configs[0], params)
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
            with ctx.Manager() as manager:
                queue = manager.Queue() if bar else None
                with cf.ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
                    futs = [pool.submit(_worker, (track_path, vehicle_path, c, out_dir / f"config_{c}", dt_out, queue,
                                                  physics))
                            for c in configs]
                    pending = set(futs)
                    while pending:
                        done, pending = cf.wait(pending, timeout=0.2)
                        while queue is not None and not queue.empty():
                            bar.update(*queue.get_nowait())
                        for f in done:
                            c, summ = f.result()      # re-raises a worker's CoasterError here
                            results[c] = summ
                            if bar:
                                bar.finish(c)
    finally:
        if bar:
            bar.stop()
    wall = time.perf_counter() - wall0
    top = {"configurations": {f"config_{c}": results[c] for c in sorted(results)},
           "completed_all": all(r["completed_cycle"] for r in results.values()),
           "track": str(track_path), "vehicle": str(vehicle_path), "friction": friction, "drag": drag,
           "dt_s": timestep or veh.constraints.timestep,
           "wall_s": wall}
    inputs = {"vehicle": veh.sha256, "track": tree_hash(track_files(track_path)),
              **{name: file_hash(p) for name, p in params.files.items()}}
    tmp = out_dir / ".summary.json.partial"
    tmp.mkdir(exist_ok=True)
    write_summary(tmp, top, inputs=inputs)
    os.replace(tmp / "summary.json", out_dir / "summary.json")
    tmp.rmdir()
    return top


class _Progress:
    """A rich progress bar per configuration: simulated time and s along the track."""

    def __init__(self, configs, length: float):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        # stderr: stdout carries the command's result (and --json); rich draws no live bar
        # where stderr is not a terminal, only the final state
        self.p = Progress(TextColumn("config {task.fields[config]}"), BarColumn(),
                          TextColumn("t = {task.fields[t]:6.1f} s  s = {task.fields[s]:6.1f} m"),
                          TimeElapsedColumn(), transient=False, console=Console(stderr=True))
        self.length = length
        self.tasks = {c: self.p.add_task("", total=length, config=c, t=0.0, s=0.0) for c in configs}
        self.start_s = {}
        self.p.start()

    def update(self, config, t, s):
        s0 = self.start_s.setdefault(config, s)
        done = (s - s0) % self.length if t > 1.0 else max(s - s0, 0.0)
        self.p.update(self.tasks[config], completed=done, t=t, s=s)

    def finish(self, config):
        self.p.update(self.tasks[config], completed=self.length)

    def stop(self):
        self.p.stop()
