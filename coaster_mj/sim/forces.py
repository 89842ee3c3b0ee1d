"""One car's ride (:class:`RideCar`): the force laws' parameters and arrays for the compiled
step loop (ride_loop.py), and its results read back. Wheel loads (eq. J.3-J.5), rolling and
bearing resistance (eq. 2.3-2.5, App. E, F), the pivot bearing (App. F) and drag (§2.5, App. G)
are refreshed every ``[ride] force_interval`` and held in between; the control acts every step;
each force family's work is integrated (trapezoid) for the energy balance (docs/physics.md §3).
"""

from __future__ import annotations

import math
from functools import cached_property

import mujoco
import numpy as np

from coaster_mj.constants import G0
from coaster_mj.errors import CoasterError
from coaster_mj.sim.engine import beam_offset
from coaster_mj.sim.flex_ride import rigid_arrays
from coaster_mj.sim.friction import WheelFrictionModel, bearing_vector
from coaster_mj.sim.options import RideOptions, RideParams
from coaster_mj.sim.ride_kernels import FRICTION_STATS, circular_mean_s, unwrap_s
from coaster_mj.sim.ride_loop import (
    BEAM_COLUMNS,
    CAR,
    COLUMNS,
    FOLLOWERS_PER_CAR,
    RIDE_STATE,
    ROWS_PER_CAR,
    RideArrays,
    RowArrays,
)
from coaster_mj.sim.wheels import assignment_matrix, follower_names, wheel_set

GUIDE_CONTACT_N = 1.0   # N: a guide wheel counts as touching above this load (mean mu "while in contact")
WORK = ("rolling", "bearing", "drag", "control")


class RideCar:
    """One car of a ride: its parameters, its arrays for the step loop, its results."""

    def __init__(self, sim, params: RideParams, options: RideOptions, controller, writer, s_start: float,
                 car: int = 0):
        m, fp = sim.model, params.friction
        self.sim, self.p, self.opt, self.ctl, self.writer, self.body_writer = sim, params, options, controller, writer, None
        self.flex = None        # flex_ride.FlexCar of a flexible beam (set before the ride starts)
        # car ``car`` (0-based) of a train: its index, vehicle, loads and its followers' s (a view)
        self.car, self.s_start = car, s_start
        ix = self.index = sim.cars[car]
        veh = self.vehicle = sim.car_vehicles[car]
        self.extractor = sim.extractors[car]
        f0 = FOLLOWERS_PER_CAR * car
        self.fs = sim.anchors.s[f0:f0 + FOLLOWERS_PER_CAR]
        self.L, self.closed, self.s_offset = sim.track.length, sim.track.closed, beam_offset(veh)
        ws = self.ws = wheel_set()
        self.csite = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{ix.prefix}contact_{w}")
                               for w in ws.names])
        if np.any(self.csite < 0):
            raise CoasterError(f"{veh.source}: the model lacks contact sites for some wheels")
        cbody = m.site_bodyid[self.csite]
        b_beam, b_gond = ix.body["beam"], ix.body["gondola"]
        # the force points (wheel contacts, gondola axis point, beam CoM): the bodies they act on
        # and whose velocity they have (the axis point moves with the beam)
        self.pbody_force = np.concatenate([cbody, [b_gond, b_beam]])
        self.pbody = np.concatenate([cbody, [b_beam, b_beam]])
        hold, inv = np.unique(self.pbody_force, return_inverse=True)
        self.holder_ids = hold                       # bodies that get point forces ...
        self.hold = inv.astype(np.intp)              # ... and each point's body among them
        self.AFT = np.zeros((len(hold), 6))          # held wrench per body (xfrc_applied convention)
        self.P, self.vel, self.vel_ref = (np.zeros((len(self.pbody), 3)) for _ in range(3))  # vel_ref: at the refresh
        side = {f.bogie: f.side for f in veh.followers()}
        # compliant wheels: each wheel's own contact force
        self.G = assignment_matrix(ws, follower_names(), side, own=veh.contact.model == "compliant")
        self.fm = WheelFrictionModel(ws.types, fp)
        # operating-factor multipliers (1.0 = the physical model as calibrated: x * 1.0 == x exactly)
        self.fm.mu1 = self.fm.mu1 * np.array([options.rolling_scale.get(t, 1.0) for t in ws.types])
        self.k_bearing = np.array([options.bearing_scale.get(t, 1.0) for t in ws.types])
        self.wind = np.asarray(options.wind, float)
        self.is_run = np.array([t == "running" for t in ws.types])
        self.is_guide = np.array([t == "guide" for t in ws.types])
        # the other wheel of the same type on the same bogie (its pair), for the thesis-style mu
        wheels = list(zip(ws.types, ws.bogie, ws.station, strict=True))
        self.pair = np.array([next(j for j, (t2, b2, i2) in enumerate(wheels) if t2 == t and b2 == b and i2 != i)
                              for t, b, i in wheels])
        nw = len(ws.names)
        self.N, self.mu, self.Frr, self.Fbr, self.c_rr, self.c_br = (np.zeros(nw) for _ in range(6))
        self.fstats = np.zeros(1, FRICTION_STATS)
        self.mass = float(m.body_subtreemass[b_beam])
        # the car's moving bodies (its tree: a train's other cars are other trees)
        self.pose_ids = np.array([b for b in range(1, m.nbody) if m.body_mocapid[b] < 0 and m.body_rootid[b] == b_beam])
        self.slide_q = [(j, int(ix.joint_qpos[j])) for j in slider_joints(veh)]
        # range of each prismatic follower's travel over the rows (Table 2.3's "track oscillation")
        self.slide_lo = np.full(len(self.slide_q), np.inf)
        self.slide_hi = np.full(len(self.slide_q), -np.inf)
        n_out = max(int(round(options.dt_out / sim.dt)), 1)
        self.car_record = np.zeros(1, CAR)
        r = self.car_record[0]
        r["beam"], r["root"], r["site_pivot"] = b_beam, int(m.body_rootid[b_beam]), ix.site(m, "joint_pivot")
        r["dof_base"], r["q_pivot"], r["dof_pivot"] = ix.joint_dof["base"], ix.joint_qpos["pivot"], ix.joint_dof["pivot"]
        r["j_pivot"], r["row0"], r["follower0"] = self.extractor.names.index("pivot"), ROWS_PER_CAR * car, f0
        # friction and drag refreshed every n_force steps (the thesis: every 10 ms step, §2.4.3), a
        # divisor of the row interval n_out (rows see the work integrals up to date)
        r["n_out"] = n_out
        r["n_force"] = math.gcd(max(int(round(params.control.ride.force_interval / sim.dt)), 1), n_out)
        r["friction"], r["drag"], r["writer"] = bool(options.friction), bool(options.drag), writer is not None
        r["wind"] = bool(np.any(self.wind != 0.0) or options.head_wind != 0.0)
        r["head_wind"], r["k_pivot"] = float(options.head_wind), float(options.bearing_scale.get("pivot", 1.0))
        r["length"], r["s_offset"] = self.L, self.s_offset
        r["gondola_h"] = float(veh.bodies["gondola"].com[2] - veh.joints["pivot"].anchor[2])
        r["inv_vreg"], r["omega_reg"], r["guide_contact"] = 1.0 / fp.v_reg, fp.omega_reg, GUIDE_CONTACT_N
        r["bearings_at_pivot"], r["bearings_per_wheel"] = fp.bearings_at_pivot, fp.bearings_per_wheel
        # a train's mass (the section controllers share it, ride_loop.share_control_mass)
        r["train_mass"] = float(sum(m.body_subtreemass[c.body["beam"]] for c in sim.cars))
        r["s_prev"] = np.nan
        # the pivot load (radial, axial) until the first loads: the rotating part's weight
        r["pivot_radial"], r["pivot_axial"] = 0.0, veh.rotating_part(sim.config)[0] * G0

    # -- the step loop's arrays ----------------------------------------------------------------
    @cached_property
    def arrays(self) -> RideArrays:
        """The loop's arrays of this car (made once, when the ride starts; shared in place)."""
        self.car_record[0]["bodies"] = self.body_writer is not None
        fm, fp = self.fm, self.p.friction
        nw = len(self.N)
        ip = np.intp
        return RideArrays(self.car_record, np.zeros(1, RIDE_STATE), self.fs, self.csite.astype(ip),
                          self.pbody.astype(ip), self.pbody_force.astype(ip), self.hold, self.holder_ids.astype(ip),
                          self.P, self.vel, self.vel_ref, self.G, fm.mu1, np.zeros(nw), np.zeros(nw), fm.brgs,
                          fm.type_radius, fm.lub, fm._tidx,
                          bearing_vector(fp.pivot_bearing), self.N, self.mu, self.Frr, self.Fbr, self.c_rr, self.c_br,
                          self.AFT, self.is_run, self.is_guide, self.pair.astype(ip), self.fstats, self.ctl.state,
                          self.ctl.table, self.ctl.k, self.p.drag.kernel_args(), self.k_bearing, self.wind, np.zeros(3),
                          np.zeros(6), np.array([q for _, q in self.slide_q], dtype=ip), self.slide_lo, self.slide_hi,
                          self.flex.bind() if self.flex else rigid_arrays())

    @cached_property
    def rows(self) -> RowArrays:
        """Where the loop writes this car's rows (the writers' buffers, the columns)."""
        w, bw, ip = self.writer, self.body_writer, np.intp
        units = w.index if w is not None else {}
        cols = np.zeros(1, COLUMNS)
        for name in COLUMNS.names:
            if name != "beam":
                cols[0][name] = units.get(name, 0)
        cols[0]["beam"] = [units.get(n, 0) for n in BEAM_COLUMNS]
        none = np.zeros(0, dtype=ip)
        if w is not None:
            col_n, col_frr, col_fbr = (np.array([units[f"wheel_{n}_{q}"] for n in self.ws.names], dtype=ip)
                                       for q in ("N", "Frr", "Fbr"))
            load_cols, load_src = (np.asarray(a, ip) for a in load_columns(units, self.extractor, self.index.passengers))
            col_slide = np.array([units[name] for name, _ in self.slide_q], dtype=ip)
            rows = w.buf
        else:
            col_n = col_frr = col_fbr = load_cols = load_src = col_slide = none
            rows = np.zeros((1, 1))
        n = len(self.pose_ids)
        # bodies.parquet: t, every body's position (x, y, z), then every body's orientation (w, x, y, z)
        pos_cols = 1 + np.arange(3 * n, dtype=ip).reshape(n, 3)
        quat_cols = 1 + 3 * n + np.arange(4 * n, dtype=ip).reshape(n, 4)
        body_rows = bw.buf if bw is not None else np.zeros((1, 1))
        return RowArrays(rows, cols, col_n, col_frr, col_fbr, load_cols, load_src, self.extractor.flat, body_rows,
                         self.pose_ids.astype(ip), pos_cols, quat_cols, col_slide)

    def resume(self) -> None:
        """Before a call of the loop: the writers' row counts into the record."""
        r = self.car_record[0]
        r["row"] = self.writer.n if self.writer is not None else 0
        r["body_row"] = self.body_writer.n if self.body_writer is not None else 0
        if self.flex:
            self.flex.resume(int(r["row"]))

    def sync(self) -> None:
        """After a call of the loop: the rows written into the writers (a full buffer flushed)."""
        r = self.car_record[0]
        if self.flex:
            self.flex.sync(int(r["row"]))
        for w, k in ((self.writer, "row"), (self.body_writer, "body_row")):
            if w is not None:
                w.rows += int(r[k]) - w.n
                w.n = int(r[k])
                if w.n == len(w.buf):
                    w.flush()
                r[k] = w.n

    # -- results -------------------------------------------------------------------------------
    @property
    def laps(self) -> int:
        return int(self.car_record[0]["laps"])

    @laps.setter
    def laps(self, n: int) -> None:
        """A train's car starting behind the lap's end: -1."""
        self.car_record[0]["laps"] = n

    done = property(lambda self: bool(self.ctl.state[0]["done"]))

    @property
    def W(self) -> dict:
        """The work integrals [J] of each force family."""
        r = self.car_record[0]
        return {k: float(r[f"w_{k}"]) for k in WORK}

    def s_unwrapped(self) -> float:
        """The beam CoM's s of the last step, unwrapped over laps (0 before the first)."""
        r = self.car_record[0]
        return float(r["s_prev"] + r["laps"] * self.L) if not np.isnan(r["s_prev"]) else 0.0

    def s_track(self) -> float:
        """The beam CoM's s of the last step on the track (a closed track: within the lap)."""
        s = self.s_unwrapped()
        return s % self.L if self.closed else s

    def s_final(self) -> float:
        """The beam CoM's s now (from the followers' s at the last re-anchoring), unwrapped."""
        r = self.car_record[0]
        s = circular_mean_s(self.fs, self.L, self.closed, self.s_offset)
        return float(unwrap_s(s, r["s_prev"], r["laps"], self.L, self.closed)[0])

    def stall_message(self, code: int, t: float) -> str:
        return self.ctl.stall_message(code, t, self.s_unwrapped())

    @property
    def stats(self) -> dict:
        f, r = self.fstats[0], self.car_record[0]
        return {"v_max": float(r["v_max"]), "drift_max": float(r["drift_max"]),
                **{k: int(f[k]) if k.endswith("_n") else float(f[k]) for k in FRICTION_STATS.names}}


def slider_joints(vehicle) -> list[str]:
    """The prismatic (running-wheel follower) joints of the vehicle, in file order."""
    return [n for n, j in vehicle.joints.items() if j.type == "prismatic"]


def load_columns(index: dict, ext, seats) -> tuple[np.ndarray, np.ndarray]:
    """(columns, flat indices): each loads column of timeseries.parquet and its place in a
    step's flat loads array (``ext.layout``)."""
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


