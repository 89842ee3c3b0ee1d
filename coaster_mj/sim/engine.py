"""The ride simulation core: the own RK4 driver over MuJoCo, rail re-anchoring, callbacks.

Own RK4 (thesis §2.3): four forward stages with the weights (1, 2, 2, 1)/6 integrate as
MuJoCo's RK4 and give the step's averaged reactions (MuJoCo's ``mj_step`` leaves the last
stage's ``efc_force``; docs/physics.md §2). Every step runs in the compiled loop
:func:`coaster_mj.sim.ride_loop.ride_steps`, driven by :class:`StepLoop` (docs/interfaces.md).
"""

from __future__ import annotations

import contextlib
import gc
from typing import NamedTuple

import mujoco
import numpy as np
from numba import types as nb_types

from coaster_mj.errors import CoasterError
from coaster_mj.sim import mjc
from coaster_mj.sim.kinematics import LoadExtractor, StepLoads
from coaster_mj.sim.ride_kernels import circular_mean_s
from coaster_mj.sim.ride_loop import (
    DONE_STEPS,
    ENGINE,
    RIDE_DONE,
    RIDE_STATE,
    ROWS_PER_CAR,
    SPLIT,
    STALL_BASE,
    LoopViews,
    RailArrays,
    ride_steps,
)
from coaster_mj.sim.wheels import wheel_normals
from coaster_mj.vehicle.mjcf import build_model
from coaster_mj.vehicle.model_file import model_xml
from coaster_mj.vehicle.rails import RailAnchors, place_car, place_train


class SimulationError(CoasterError):
    """The run went unstable (NaN or huge values, a MuJoCo warning, rail rows changing within
    a step, follower drift); names time and s."""


# Signature of a compiled callback (Simulation.add_compiled_callback): numba.cfunc(COMPILED_CALLBACK_SIG)
COMPILED_CALLBACK_SIG = nb_types.void(nb_types.float64, *[nb_types.CPointer(nb_types.float64)] * 4)


def guard_error(code: int, sim) -> SimulationError:
    """The SimulationError of a guard's fault code, naming t and s of the step's start (rk4_step
    puts qpos, qvel back on a fault; the kinematics are recomputed here)."""
    m, d = sim.model, sim.data
    mujoco.mj_kinematics(m, d)
    where = f"simulation unstable at t = {sim.t:.4f} s, s = {sim.s:.3f} m"
    what = mjc.describe_fault(m, d, code, sim.index.follower_names)
    if mjc.fault_parts(code)[1] == mjc.FAULT_DRIFT:
        viol = float(np.abs(d.efc_pos[:sim.n_rows] if sim.contact is None else sim.contact.arrays.efc_pos).max())
        return SimulationError(f"{where}: follower {viol * 1e3:.2f} mm off its rail (limit "
                               f"{sim.max_drift * 1e3:.1f} mm; {what})")
    return SimulationError(f"{where}: {what}")


class StepArrays(NamedTuple):
    """What :func:`~coaster_mj.sim.ride_loop.rk4_step` works on, built once per Simulation:
    MuJoCo's function addresses, model / data pointers, views into mjData and the step's
    scratch arrays (a NamedTuple: numba passes it as one struct)."""

    forward_skip: int           # mj_forwardSkip
    integrate_pos: int          # mj_integratePos
    rne_post_constraint: int    # mj_rnePostConstraint
    m: int                      # mjModel*
    d: int                      # mjData*
    dt: float
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    q0: np.ndarray              # the step's start state
    v0: np.ndarray
    acc: np.ndarray             # (4, nv) stage accelerations
    vel: np.ndarray             # (4, nv) stage velocities
    efcs: np.ndarray            # (4, nefc) stage row forces: 16 rail rows per car, then the drawbars
    vsum: np.ndarray            # weighted mean velocity
    sign: np.ndarray            # (8 per car, 2) side of each row's anchor (RailAnchors.sign)
    ff: np.ndarray              # (8 per car, 2) the step's follower reactions (out)
    guard: np.ndarray           # (1,) mjc.GUARD (mjc.guard_of)
    warn: np.ndarray            # MuJoCo's warning counters (live view)
    warn0: np.ndarray           # their values at the placement
    qfrc_smooth: np.ndarray
    qacc_smooth: np.ndarray
    fc: np.ndarray              # (N - 1,) the step's drawbar row forces (out; trains)


class StepContext:
    """What a per-step callback sees and how it applies forces (docs/interfaces.md)."""

    def __init__(self, sim: Simulation):
        self._sim = sim
        self.model = sim.model
        self.data = sim.data
        self.dt = sim.dt

    # -- state (start of the step) --------------------------------------------------------
    t = property(lambda self: self._sim.t)
    s = property(lambda self: self._sim.s)
    v = property(lambda self: self._sim.v)
    gondola_angle = property(lambda self: float(self.data.qpos[self._sim._q_pivot]))
    gondola_rate = property(lambda self: float(self.data.qvel[self._sim._d_pivot]))
    follower_s = property(lambda self: self._sim.anchors.s)
    follower_forces = property(lambda self: self._sim.follower_forces)
    loads = property(lambda self: self._sim.last, doc="StepLoads of the last step with loads, or None.")

    @property
    def wheel_normals(self) -> dict:
        return wheel_normals(self._sim.follower_forces, self._sim.index.follower_names,
                             self._sim.index.follower_side)

    def body_id(self, name: str) -> int:
        return self._sim.index.body[name]

    def dof(self, joint: str) -> int:
        return self._sim.index.joint_dof[joint]

    # -- applying forces (held over the whole step) ---------------------------------------
    def apply_force(self, body: str, force, point=None, torque=None) -> None:
        b = self._sim.index.body[body]
        f = np.asarray(force, dtype=float)
        xf = self.data.xfrc_applied[b]
        xf[:3] += f
        if point is not None:
            xf[3:] += np.cross(np.asarray(point, dtype=float) - self.data.xipos[b], f)
        if torque is not None:
            xf[3:] += np.asarray(torque, dtype=float)
        self._sim.mark_applied()

    def apply_joint(self, joint: str, value: float) -> None:
        self.data.qfrc_applied[self._sim.index.joint_dof[joint]] += float(value)
        self._sim.mark_applied()

    def mark_applied(self) -> None:
        """Forces were added to ``data.xfrc_applied`` / ``qfrc_applied`` directly: cleared before
        the next step."""
        self._sim.mark_applied()

    def apply_tangential(self, force: float) -> None:
        b = self._sim._b_beam
        self.data.xfrc_applied[b, :3] += float(force) * self.data.xmat[b].reshape(3, 3)[:, 0]
        self._sim.mark_applied()


class Simulation:
    """A vehicle on a track in MuJoCo, stepped by an own RK4 driver with exact rail rows
    (docs/interfaces.md, "Simulation"). ``built``: one BuiltModel per Simulation (the rows'
    lengths ``model.eq_data`` change at every re-placement). Settings and counters: ``engine``."""

    def __init__(self, vehicle, track, config: int = 1, s0: float = 0.0, v0: float = 0.0,
                 spin: float = 0.0, spin_rate: float = 0.0, loads_every: int = 1, built=None,
                 reanchor_every: int | None = None, timestep: float | None = None, car_vehicles=None,
                 pitch: float = 0.0):
        if track.gauge != vehicle.gauge and abs(track.gauge - vehicle.gauge) > 1e-9:
            raise CoasterError(f"{vehicle.source}: track_interface.gauge = {vehicle.gauge} m does not match "
                               f"the track gauge {track.gauge} m ({track.source})")
        self.vehicle, self.track, self.config = vehicle, track, config
        self.built = built or build_model(vehicle, track, config, visual=False)
        self.model = self.built.model
        # cars of a train (vehicle.mjcf.build_train_model): their indices and vehicles; one car: itself
        self.cars = self.built.cars
        self.car_vehicles = list(car_vehicles) if car_vehicles is not None else [vehicle]
        self.pitch = float(pitch)
        nc = len(self.built.coupling_eq)
        self.n_rows = ROWS_PER_CAR * len(self.cars) + nc       # rail rows, car after car, then the drawbars
        if timestep is not None:
            # MuJoCo keeps the rail rows' solref time constant >= 2 dt by itself (refsafe):
            # the rows' (2 dt, 1) then holds at any step.
            self.model.opt.timestep = float(timestep)
        self.data = mujoco.MjData(self.model)
        self.index = self.built.index
        self.dt = float(self.model.opt.timestep)
        self.loads_every = max(int(loads_every), 0)
        self.max_drift = vehicle.constraints.max_drift
        self.reanchor_every = int(reanchor_every or vehicle.constraints.reanchor_every)
        self.anchors = RailAnchors(self.model, self.index, track, vehicle.constraints.anchor_distance)
        self.extractors = [LoadExtractor(self.model, ix, cv, row0=ROWS_PER_CAR * c, couplings=self._couplings(c))
                           for c, (ix, cv) in enumerate(zip(self.cars, self.car_vehicles, strict=True))]
        for ext in self.extractors:
            ext.bind(self.data)
        self.extractor = self.extractors[0]
        self.callbacks = []
        self._b_beam = self.index.body["beam"]
        self._q_pivot = self.index.joint_qpos["pivot"]
        self._d_pivot = self.index.joint_dof["pivot"]
        nv, nq, d = self.model.nv, self.model.nq, self.data
        self.follower_forces = np.zeros((len(self.index.follower_site), 2))
        self.coupling_forces = np.zeros(nc)     # drawbar row force f: on car k's rear point f u, u from car k+1's front
        self.last: StepLoads | None = None
        self._ctx = StepContext(self)
        self.views = mjc.data_views(d)
        self.warn0 = np.zeros_like(d.warning.number)
        self._guard = np.zeros(1, mjc.GUARD)
        # views into mjData (valid for its lifetime), the step's start state and its stages' scratch
        self.kernel = StepArrays(mjc.FORWARD_SKIP, mjc.INTEGRATE_POS, mjc.RNE_POST_CONSTRAINT, self.model._address,
                                 d._address, self.dt, d.qpos, d.qvel, d.qacc, np.zeros(nq), np.zeros(nv),
                                 np.zeros((4, nv)), np.zeros((4, nv)), np.zeros((4, self.n_rows)), np.zeros(nv),
                                 self.anchors.sign, self.follower_forces, self._guard, d.warning.number, self.warn0,
                                 d.qfrc_smooth, d.qacc_smooth, self.coupling_forces)
        self.compiled_callback = None     # (address, params) of Simulation.add_compiled_callback
        self.s_offset = beam_offset(vehicle)
        self.engine = np.zeros(1, ENGINE)
        self.cb_state = np.zeros(1, RIDE_STATE)
        rails, e = self.anchors.rails, self.engine[0]
        e["dt"], e["max_drift"], e["rail_h"], e["rail_length"] = self.dt, self.max_drift, rails.h, rails.length
        e["kmin"], e["closed"], e["reanchor_every"] = self.anchors._kmin, bool(rails.closed), self.reanchor_every
        e["loads_every"], e["length"], e["s_offset"] = self.loads_every, track.length, self.s_offset
        e["beam"], e["root"] = self._b_beam, int(self.model.body_rootid[self._b_beam])
        e["dof_base"], e["q_pivot"], e["dof_pivot"] = self.index.joint_dof["base"], self._q_pivot, self._d_pivot
        self._loop = None         # the StepLoop of Simulation.step (made on its first call)
        self.contact = None       # a compliant car's contact_loop.WheelContact (contact_loop.attach)
        self.place(s0, v0, spin, spin_rate)

    def _couplings(self, car: int) -> np.ndarray:
        """(2, 3) per end (front, rear) of car ``car`` (0-based): its coupling site, the other
        car's site and the drawbar row's place in efc_force; -1 where the train ends."""
        out = np.full((2, 3), -1, dtype=np.int64)
        cpl = self.built.couplings          # (N - 1, 2): car k's rear, car k+1's front site
        first = ROWS_PER_CAR * len(self.cars)     # the drawbar rows follow every car's rail rows
        if car > 0:
            out[0] = (cpl[car - 1, 1], cpl[car - 1, 0], first + car - 1)
        if car < len(cpl):
            out[1] = (cpl[car, 0], cpl[car, 1], first + car)
        return out

    # ---------------------------------------------------------------------------------------
    def place(self, s0: float, v0: float, spin: float = 0.0, spin_rate: float = 0.0) -> None:
        """Assemble the car on the rails at s0 (all 16 rows satisfied) moving at v0."""
        if self.contact is not None:     # the placement needs the rows: contact_loop.attach comes after it
            raise CoasterError(f"{self.vehicle.source}: a car on compliant wheels is placed once, before "
                               "contact_loop.attach")
        # the placement reads efc_J as a dense (nefc, nv) block; a train of 4 cars and more then
        # steps with sparse rows (nv >= 60, MuJoCo's own rule for mjJAC_AUTO)
        opt = self.model.opt
        opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
        try:
            self._place(s0, v0, spin, spin_rate)
        finally:
            if self.model.nv >= 60:
                opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
                mujoco.mj_forward(self.model, self.data)
                self._rows_placed()    # efc_force may lie elsewhere in the arena now

    def _rows_placed(self) -> None:
        """The rows' forces at the placement, and where the guards find nefc and efc_force."""
        nr = 2 * len(self.follower_forces)
        self.follower_forces[:] = -self.data.efc_force[:nr].reshape(-1, 2) * self.anchors.sign
        self.coupling_forces[:] = self.data.efc_force[nr:self.n_rows]
        self._guard[:] = mjc.guard_of(self.data, self.n_rows)

    def _place(self, s0: float, v0: float, spin: float, spin_rate: float) -> None:
        if len(self.cars) == 1:
            place_car(self.model, self.data, self.index, self.anchors, self.track, s0, v0, spin, spin_rate)
        else:
            place_train(self.model, self.data, self.cars, self.anchors, self.track, s0, self.pitch, v0, spin,
                        spin_rate)
        self.warn0[:] = self.data.warning.number      # counters at the placement (the guards)
        e = self.engine[0]
        e["since"], e["applied"], e["warm"], e["force_loads"] = 1, 0, int(self.anchors._warm), 0
        self._loop = None                             # the loop's views of the rails: anew
        self._rows_placed()
        self._fresh = True

    t = property(lambda self: float(self.data.time))
    steps = property(lambda self: int(self.engine[0]["steps"]))

    @property
    def s(self) -> float:
        """Heartline s of the beam CoM: the followers' s at the last re-anchoring
        (:func:`~coaster_mj.sim.ride_kernels.circular_mean_s`) plus the distance run since."""
        L, closed = self.track.length, self.track.closed
        s = circular_mean_s(self.anchors.s, L, closed, self.s_offset) + self.v * self.dt * (
            int(self.engine[0]["since"]) - 1)
        return s % L if closed else s

    @property
    def v(self) -> float:
        d = self.data
        da = self.index.joint_dof["base"]
        return float(d.xmat[self._b_beam].reshape(3, 3)[:, 0] @ d.qvel[da:da + 3])

    def add_callback(self, fn) -> None:
        """fn(ctx: StepContext) every step, in Python (the ride then steps one step per call)."""
        self.callbacks.append(fn)

    def add_compiled_callback(self, fn, params=None) -> None:
        """A compiled per-step callback (one only): a numba ``cfunc`` of :data:`COMPILED_CALLBACK_SIG`,
        called every step after the ride's forces, before the acceleration stage, with the lead
        car's RIDE_STATE record and ``params`` (float64, kept alive here; docs/interfaces.md)."""
        self._cb_params = np.ascontiguousarray(np.zeros(1) if params is None else params, dtype=float)
        self._cb_fn = fn
        self.compiled_callback = (int(fn.address), self._cb_params)

    def compute_loads_next_step(self) -> None:
        self.engine[0]["force_loads"] = 1

    def mark_applied(self) -> None:
        """Forces were added to MuJoCo's applied forces: cleared before the next step."""
        self.engine[0]["applied"] = 1

    def step(self) -> None:
        """One RK4 step of dt with re-anchored rails, callbacks and averaged reactions: the
        compiled loop (:func:`~coaster_mj.sim.ride_loop.ride_steps`) for one step."""
        if self._loop is None:
            self._loop = StepLoop(self)
        self._loop.advance(1)

    def run(self, t_end: float, stop=None, every=None) -> None:
        """Step until t >= t_end (or ``stop(ctx)`` is true); ``every(sim)`` after each step."""
        n = max(int(round((t_end - self.t) / self.dt)), 0)
        if stop is None and every is None:      # many steps per call of the loop
            if self._loop is None:
                self._loop = StepLoop(self)
            self._loop.advance(n)
            return
        for _ in range(n):
            self.step()
            if every is not None:
                every(self)
            if stop is not None and stop(self._ctx):
                break

    def model_xml(self, s0: float | None = None) -> str:
        """Stand-alone MJCF text of this vehicle and track (keyframe ``start`` at s0, default the
        current s) for ``model.xml``: the simulation's own model has no geoms and anchors 1e5 m
        away that 6-digit MJCF text cannot carry."""
        return model_xml(self.vehicle, self.track, self.config, self.s if s0 is None else s0)

    # -- diagnostics -------------------------------------------------------------------------
    def forward(self) -> None:
        """Make every derived quantity of ``data`` consistent with the current state."""
        mujoco.mj_forward(self.model, self.data)

    def energy(self) -> float:
        """Total mechanical energy (kinetic + gravitational potential) [J]."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        return float(d.energy[0] + d.energy[1])

    def follower_offsets(self) -> np.ndarray:
        """(8, 2) follower offsets from the rail along [left, up] normals at the current state [m]."""
        mujoco.mj_kinematics(self.model, self.data)
        self.anchors.update(self.data, iters=2)
        return self.anchors.offsets(self.data)


def beam_offset(vehicle) -> float:
    """Beam CoM x minus the mean follower x (vehicle frame) [m]: the beam CoM's s ahead of the
    followers' mean s."""
    return float(vehicle.bodies["beam"].com[0] - np.mean([f.point[0] for f in vehicle.followers()]))


class StepLoop:
    """Drives the compiled loop of ``sim``: its bare steps, or a ride of ``cars`` (RideCar, lead
    car first). With Python callbacks one step per call, returning after the forces for them."""

    CHUNK = 500          # steps per call at most (progress messages every 0.5 s of ride)

    def __init__(self, sim: Simulation, cars=(), progress=None):
        self.sim, self.cars, self.progress = sim, list(cars), progress
        d, m, an = sim.data, sim.model, sim.anchors
        self.user_params = np.zeros(1)
        wc = sim.contact.arrays if sim.contact is not None else None   # compliant: its own rows (contact_loop)
        self.contact = wc
        self.views = LoopViews(sim.engine, sim.cb_state, mjc.FWD_POSITION, mjc.FWD_VELOCITY, mjc.ENERGY_POS,
                               mjc.ENERGY_VEL, sim.views["time"], d.efc_force if wc is None else wc.efc,
                               d.efc_pos if wc is None else wc.efc_pos, d.xfrc_applied,
                               d.qfrc_applied, d.site_xpos, d.xipos, d.xmat, d.cvel, d.subtree_com, d.energy, d.xpos,
                               d.xquat, d.mocap_pos, m.eq_data)
        self.rails = RailArrays(an.rails._c, an.rail, an.site, an.s, an._ds, an.len0, an.point, an.normals, an.sign)
        self.ride = tuple(c.arrays for c in self.cars) or None
        self.rows = tuple(c.rows for c in self.cars) or None

    def _call(self, n: int, resume: bool, split: bool) -> int:
        sim = self.sim
        ucb = sim.compiled_callback
        sim.engine[0]["user_cb"] = ucb[0] if ucb else 0
        params = ucb[1] if ucb else self.user_params
        ext = sim.extractors
        return ride_steps(n, resume, split, sim.kernel, tuple(e.args for e in ext), tuple(e.out for e in ext),
                          self.views, self.rails, self.ride, self.rows, params, self.contact)

    def advance(self, n: int) -> int:
        """Up to n steps (fewer when the ride is done); returns the loop's last code."""
        sim = self.sim
        e = sim.engine[0]
        if sim._fresh:
            mujoco.mj_kinematics(sim.model, sim.data)
            sim._fresh = False
            e["since"] = e["reanchor_every"]
        for c in self.cars:
            c.resume()
        left, split, code = int(n), bool(sim.callbacks), DONE_STEPS
        with mjc.timers_off(), gc_paused():     # no clock reads in every stage, no full collections
            try:
                while left > 0:
                    s0 = int(e["steps"])
                    code = self._call(1 if split else min(left, self.CHUNK), False, split)
                    if code == SPLIT:
                        self._sync()
                        for fn in sim.callbacks:
                            fn(sim._ctx)
                        code = self._call(1, True, False)
                    left -= int(e["steps"]) - s0
                    self._sync()
                    if code > 0:
                        raise self._error(int(code))
                    if self.progress is not None:
                        self.progress(sim.t, self.cars[0].s_track())
                    if code == RIDE_DONE:
                        break
            finally:
                self._sync()
        return code

    def _error(self, code: int) -> CoasterError:
        if STALL_BASE <= code < mjc.FAULT_BASE:
            car, stall = divmod(code - STALL_BASE, 4)
            msg = self.cars[car].stall_message(stall, self.sim.t)
            return CoasterError(msg if len(self.cars) == 1 else f"car {car + 1} of the train: {msg}")
        return guard_error(code, self.sim)

    def _sync(self) -> None:
        """The loads of the last step with loads (``sim.last``), the writers' rows (RideCar.sync)."""
        sim = self.sim
        e = sim.engine[0]
        if e["loads_steps"]:     # a copy: the loop goes on in ext.out; the follower forces of the last step
            sim.last = sim.extractor.finish(float(e["loads_t"]), sim.follower_forces)
            e["loads_steps"] = 0
        for c in self.cars:
            c.sync()


@contextlib.contextmanager
def gc_paused():
    """Python's cycle collector off inside, as it was after. Why: the loop makes little cyclic
    garbage, but a full collection walks every object of the process (numba, MuJoCo, SciPy)."""
    on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if on:
            gc.enable()
