"""The ride simulation core: own RK4 driver over MuJoCo, rail re-anchoring, per-step callbacks.

Why an own RK4 driver (SPEC §11, measured here): Euler and implicitfast dissipate energy at
first order in dt through the rail rows, so RK4 it is; but after MuJoCo's RK4 ``mj_step`` the
``efc_force`` in ``mjData`` belongs to the last stage, not to the step. Four forward stages
with the classical weights (1, 2, 2, 1)/6 give the same integration as MuJoCo's RK4 (to
2.5e-11 m per step, tests/test_step_kernels.py) and let the stage constraint forces and
accelerations be averaged with the same weights: those averages are what the step applied
(Newton's law holds for them exactly, since it holds per stage and is linear). In
:meth:`Simulation.step` stage 1 and the callbacks run in Python; stages 2-4, the update and the
loads in the compiled kernel :func:`rk4_step`. The ride runs the whole step compiled, many steps
per call (coaster_mj/sim/ride_loop.py), with the same kernels and the same guards
(:func:`coaster_mj.sim.mjc.position_fault` after stage 1's positions and velocities,
:func:`coaster_mj.sim.mjc.stage_fault` after each stage's acceleration: the rail rows' count
and place in MuJoCo's arena, MuJoCo's warning counters, NaN or |x| > 1e10 in qpos, qvel,
qfrc_smooth, qacc_smooth, qacc, follower drift; :func:`guard_error` words them). See
docs/interfaces.md, section Simulation.
"""

from __future__ import annotations

import ctypes
from typing import NamedTuple

import mujoco
import numpy as np
from numba import types as nb_types

from coaster_mj.errors import CoasterError
from coaster_mj.jit import copy_into, njit, struct_of
from coaster_mj.sim import mjc
from coaster_mj.sim.constraints import RailAnchors, place_car, place_train
from coaster_mj.sim.kinematics import LoadExtractor, StepLoads, accumulate_stage, wheel_normals
from coaster_mj.sim.ride_kernels import ride_state
from coaster_mj.vehicle.mjcf import build_model
from coaster_mj.vehicle.model_file import model_xml

_W = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)     # RK4 weights
_C = (0.0, 0.5, 0.5, 1.0)                            # RK4 stage offsets


class SimulationError(CoasterError):
    """The run went unstable (NaN or huge values, a MuJoCo warning, rail rows changing within
    a step, follower drift); names time and s."""


# -- step guards (shared by the Python step and the compiled ride loop) ------------------------
# The checks are mjc.position_fault (stage 1's positions and velocities, before the callbacks)
# and mjc.stage_fault (after each of the four stages' acceleration, in rk4_step); their fault
# codes (>= mjc.FAULT_BASE) become a SimulationError in guard_error.
N_ROWS = 16          # the rail rows: the kernels rely on exactly these in the efc arena
# Signature of a compiled callback (Simulation.add_compiled_callback): numba.cfunc(COMPILED_CALLBACK_SIG)
COMPILED_CALLBACK_SIG = nb_types.void(nb_types.float64, *[nb_types.CPointer(nb_types.float64)] * 4)


def guard_error(code: int, sim) -> SimulationError:
    """The SimulationError of a fault code of mjc.position_fault / mjc.stage_fault, naming t and
    s of the step: the state is the step's start (rk4_step puts qpos, qvel back on a fault and
    the time is not advanced), its kinematics are recomputed here for s and v."""
    m, d = sim.model, sim.data
    mujoco.mj_kinematics(m, d)
    where = f"simulation unstable at t = {sim.t:.4f} s, s = {sim.s:.3f} m"
    what = mjc.describe_fault(m, d, code, sim.index.follower_names)
    if mjc.fault_parts(code)[1] == mjc.FAULT_DRIFT:
        viol = float(np.abs(d.efc_pos[:sim.n_rows]).max())
        return SimulationError(f"{where}: follower {viol * 1e3:.2f} mm off its rail (limit "
                               f"{sim.max_drift * 1e3:.1f} mm; {what})")
    return SimulationError(f"{where}: {what}")


class StepArrays(NamedTuple):
    """What :func:`rk4_step` works on, built once per :class:`Simulation`: MuJoCo's function
    addresses and model / data pointers, views into mjData (valid for its lifetime) and the
    step's scratch arrays. A NamedTuple: numba passes it to a kernel as one struct."""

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
    guard: np.ndarray           # mjc.guard_of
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
    @property
    def t(self) -> float:
        return self._sim.t

    @property
    def s(self) -> float:
        return self._sim.s

    @property
    def v(self) -> float:
        return self._sim.v

    @property
    def gondola_angle(self) -> float:
        return float(self.data.qpos[self._sim._q_pivot])

    @property
    def gondola_rate(self) -> float:
        return float(self.data.qvel[self._sim._d_pivot])

    @property
    def follower_s(self) -> np.ndarray:
        return self._sim.anchors.s

    @property
    def follower_forces(self) -> np.ndarray:
        return self._sim.follower_forces

    @property
    def wheel_normals(self) -> dict:
        return wheel_normals(self._sim.follower_forces, self._sim.index.follower_names,
                             self._sim.index.follower_side)

    @property
    def loads(self) -> StepLoads | None:
        return self._sim.last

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
        self._sim._applied = True

    def apply_joint(self, joint: str, value: float) -> None:
        self.data.qfrc_applied[self._sim.index.joint_dof[joint]] += float(value)
        self._sim._applied = True

    def mark_applied(self) -> None:
        """Forces were added to ``data.xfrc_applied`` / ``qfrc_applied`` directly (a compiled
        callback): they are cleared before the next step like those of the methods here."""
        self._sim._applied = True

    def apply_tangential(self, force: float) -> None:
        b = self._sim._b_beam
        self.data.xfrc_applied[b, :3] += float(force) * self.data.xmat[b].reshape(3, 3)[:, 0]
        self._sim._applied = True


class Simulation:
    """A vehicle on a track in MuJoCo, stepped by an own RK4 driver with exact rail rows.

    ``s0``: heartline arc length where the beam's reference point (below the pivot) starts;
    ``v0``: initial speed along the track; ``spin``/``spin_rate``: gondola angle and rate
    relative to the beam. ``loads_every``: full loads (joint reactions, accelerations, PMP)
    every n-th step (follower forces every step). ``built``: a BuiltModel to use; one per
    Simulation, since the rail rows' reference lengths (``model.eq_data``) change every
    re-placement. ``reanchor_every``: override of ``[constraints] reanchor_every``;
    ``timestep``: override of ``[constraints] timestep`` (scripts/timestep_study.py).
    """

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
        self.n_rows = N_ROWS * len(self.cars) + nc       # rail rows, car after car, then the drawbars
        if timestep is not None:
            # MuJoCo keeps the rail rows' solref time constant >= 2 dt by itself (refsafe):
            # SPEC §11's (2 dt, 1) then holds at any step.
            self.model.opt.timestep = float(timestep)
        self.data = mujoco.MjData(self.model)
        self.index = self.built.index
        self.dt = float(self.model.opt.timestep)
        self.loads_every = max(int(loads_every), 0)
        self.max_drift = vehicle.constraints.max_drift
        self.reanchor_every = int(reanchor_every or vehicle.constraints.reanchor_every)
        self.anchors = RailAnchors(self.model, self.index, track, vehicle.constraints.anchor_distance)
        self.extractors = [LoadExtractor(self.model, ix, cv, row0=N_ROWS * c, couplings=self._couplings(c))
                           for c, (ix, cv) in enumerate(zip(self.cars, self.car_vehicles, strict=True))]
        for ext in self.extractors:
            ext.bind(self.data)
        self.extractor = self.extractors[0]
        self._m_addr, self._d_addr = self.model._address, self.data._address
        self.callbacks = []
        self._b_beam = self.index.body["beam"]
        self._q_pivot = self.index.joint_qpos["pivot"]
        self._d_pivot = self.index.joint_dof["pivot"]
        nv, nq = self.model.nv, self.model.nq
        self._acc = np.zeros((4, nv))
        self._vel = np.zeros((4, nv))
        self._efc = np.zeros((4, self.n_rows))
        d = self.data
        # Cached views into mjData (valid for its lifetime): no per-step attribute wrapping.
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._qfrc_smooth, self._qacc_smooth = d.qfrc_smooth, d.qacc_smooth
        self._warn = d.warning.number       # MuJoCo's warning counters (a live int32 view)
        self._q0 = np.zeros(nq)
        self._v0 = np.zeros(nv)
        self._vsum = np.zeros(nv)
        self.follower_forces = np.zeros((len(self.index.follower_site), 2))
        self.coupling_forces = np.zeros(nc)     # drawbar row force f: on car k's rear point f u, u from car k+1's front
        self.last: StepLoads | None = None
        self._force_loads = False
        self._applied = False
        self.steps = 0
        self._ctx = StepContext(self)
        self.views = mjc.data_views(d)
        self.warn0 = np.zeros_like(d.warning.number)
        self._guard = np.zeros(3, dtype=np.int64)
        self.kernel = StepArrays(mjc.FORWARD_SKIP, mjc.INTEGRATE_POS, mjc.RNE_POST_CONSTRAINT, self._m_addr,
                                 self._d_addr, self.dt, self._qpos, self._qvel, self._qacc, self._q0, self._v0,
                                 self._acc, self._vel, self._efc, self._vsum, self.anchors.sign,
                                 self.follower_forces, self._guard, self._warn, self.warn0, self._qfrc_smooth,
                                 self._qacc_smooth, self.coupling_forces)
        self._structs = None      # (kernel, loads) as numba structs for step(): made on its first call
        self.compiled_callback = None     # (address, params) of Simulation.add_compiled_callback
        self._beam_com_x = float(vehicle.bodies["beam"].com[0])
        self._follower_x = np.array([f.point[0] for f in vehicle.followers()])
        self.place(s0, v0, spin, spin_rate)

    def _couplings(self, car: int) -> np.ndarray:
        """(2, 3) per end (front, rear) of car ``car`` (0-based): its coupling site, the other
        car's site and the drawbar row's place in efc_force; -1 where the train ends."""
        out = np.full((2, 3), -1, dtype=np.int64)
        cpl = self.built.couplings          # (N - 1, 2): car k's rear, car k+1's front site
        first = N_ROWS * len(self.cars)     # the drawbar rows follow every car's rail rows
        if car > 0:
            out[0] = (cpl[car - 1, 1], cpl[car - 1, 0], first + car - 1)
        if car < len(cpl):
            out[1] = (cpl[car, 0], cpl[car, 1], first + car)
        return out

    # ---------------------------------------------------------------------------------------
    def place(self, s0: float, v0: float, spin: float = 0.0, spin_rate: float = 0.0) -> None:
        """Assemble the car on the rails at s0 (all 16 rows satisfied) moving at v0."""
        # the placement reads efc_J as a dense (nefc, nv) block; a train of 4 cars and more
        # (nv >= 60, MuJoCo's own rule for mjJAC_AUTO) then steps with sparse rows: 291 against
        # 377 us per bare mj_step for 4 cars (measured, same process), dense faster below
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
        # Where nefc and efc_force live in this mjData, and the rows (the guards): in place,
        # since the ride loop holds the array.
        self._rows_placed()
        self._fresh = True
        self._since = 1

    @property
    def t(self) -> float:
        return float(self.data.time)

    @property
    def s(self) -> float:
        """Heartline s of the beam CoM: the followers' mean s at the last re-anchoring, plus
        the distance run since, plus the beam CoM's x offset from the followers' mean."""
        fs = self.anchors.s
        if self.track.closed:       # followers may straddle the lap's end: mean of the offsets
            half = 0.5 * self.track.length
            mean = fs[0] + float(np.mean(np.mod(fs - fs[0] + half, 2 * half) - half))
        else:
            mean = float(np.mean(fs))
        s = mean + self._beam_com_x - self._follower_x.mean() + self.v * self.dt * (self._since - 1)
        return s % self.track.length if self.track.closed else s

    @property
    def v(self) -> float:
        d = self.data
        da = self.index.joint_dof["base"]
        return float(d.xmat[self._b_beam].reshape(3, 3)[:, 0] @ d.qvel[da:da + 3])

    def add_callback(self, fn) -> None:
        """fn(ctx: StepContext) every step, in Python (the ride then steps one step per call)."""
        self.callbacks.append(fn)

    def add_compiled_callback(self, fn, params=None) -> None:
        """A compiled per-step callback for the compiled ride loop (and :meth:`step`): a numba
        ``cfunc`` of signature :data:`COMPILED_CALLBACK_SIG`,
        ``void(float64 t, float64* state, float64* xfrc_applied, float64* qfrc_applied, float64* params)``,
        called every step after the ride's own forces, before the acceleration stage. ``state``:
        the 11 values of :func:`coaster_mj.sim.ride_kernels.ride_state` (s, v, gondola angle and
        rate, g_t, beam CoM velocity (3), beam x axis (3)); ``xfrc_applied`` (nbody x 6) and
        ``qfrc_applied`` (nv) are MuJoCo's arrays (add to them; cleared before the next step);
        ``params``: the float64 array given here (kept alive by the simulation). One only."""
        self._cb_params = np.ascontiguousarray(np.zeros(1) if params is None else params, dtype=float)
        self._cb_fn = fn
        self._cb_state = np.zeros(11)
        self.compiled_callback = (int(fn.address), self._cb_params)

    def compute_loads_next_step(self) -> None:
        self._force_loads = True

    # ---------------------------------------------------------------------------------------
    def step(self) -> None:
        """One RK4 step of dt with re-anchored rails, callbacks and averaged reactions."""
        m, d = self.model, self.data
        # Re-anchor from the follower positions of the last stage (within ~1e-5 m of the
        # step's end state, far below what matters for the row directions), then stage 1.
        if self._fresh:
            mujoco.mj_kinematics(m, d)
            self._fresh = False
            self._since = self.reanchor_every
        if self._since >= self.reanchor_every:
            self.anchors.update(d)
            self._since = 0
        self._since += 1
        if self._applied:          # clear last step's applied forces (only if any were set)
            d.xfrc_applied[:] = 0.0
            d.qfrc_applied[:] = 0.0
            self._applied = False
        if self.callbacks or self.compiled_callback is not None:
            # Position and velocity stages only, then the callbacks, then acceleration and
            # constraint solve once with their forces (instead of a full mj_forward that the
            # callbacks' forces would make stale): same numbers, one acceleration stage less.
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            self._check()
            for cb in self.callbacks:
                cb(self._ctx)
            if self.compiled_callback is not None:
                self._call_compiled()
            mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_VEL, 0)
        else:
            mujoco.mj_forward(m, d)
            self._check()
        want_loads = bool(self._force_loads or (self.loads_every and self.steps % self.loads_every == 0))
        ext = self.extractor
        if want_loads:
            ext.begin()
        t0 = d.time
        # The three further stages, the RK4 update and the averaged follower forces in one
        # compiled kernel calling MuJoCo's C functions (mjc.py); ``efc_force`` keeps its place
        # in the arena over the step: the model has no contacts, limits or friction loss, so
        # every stage makes the same 16 rows (checked after every stage, mjc.stage_fault).
        if self._structs is None:     # fixed bundles: one object each for the dispatcher (jit.struct_of)
            self._structs = (struct_of(self.kernel), tuple(struct_of(e.args) for e in self.extractors))
        k, las = self._structs
        if want_loads:
            for e in self.extractors[1:]:
                e.begin()
        fault = rk4_step(k, d.efc_force, want_loads, las, tuple(e.out for e in self.extractors))
        if fault:
            raise guard_error(fault, self)
        d.time = t0 + self.dt
        if want_loads:
            self.last = ext.finish(t0, self.follower_forces)
            self._force_loads = False
        self.steps += 1

    def _check(self) -> None:
        """Stop on a fault of stage 1's positions and velocities (:func:`mjc.position_fault`:
        the rows, a MuJoCo warning, NaN or huge qpos / qvel, a follower off its rail by
        max_drift), before the callbacks see the state."""
        d = self.data
        code = mjc.position_fault(self._guard, d.efc_force, self._warn, self.warn0, self._qpos, self._qvel,
                                  d.efc_pos, self.max_drift)
        if code:
            raise guard_error(code, self)

    def _call_compiled(self) -> None:
        """The compiled callback from Python (the ride's loop calls it inside numba)."""
        d, ix = self.data, self.index
        st = self._cb_state
        offset = self._beam_com_x - float(self._follower_x.mean())
        ride_state(self.anchors.s, self.track.length, self.track.closed, offset, d.xmat, d.qpos, d.qvel, d.cvel,
                   d.xipos, d.subtree_com, self._b_beam, int(self.model.body_rootid[self._b_beam]),
                   ix.joint_dof["base"], self._q_pivot, self._d_pivot, st)
        ptr = ctypes.POINTER(ctypes.c_double)
        self._cb_fn.ctypes(float(d.time), st.ctypes.data_as(ptr), d.xfrc_applied.ctypes.data_as(ptr),
                           d.qfrc_applied.ctypes.data_as(ptr), self._cb_params.ctypes.data_as(ptr))
        self._applied = True

    def run(self, t_end: float, stop=None, every=None) -> None:
        """Step until t >= t_end (or ``stop(ctx)`` is true); ``every(sim)`` after each step."""
        n = int(round((t_end - self.t) / self.dt))
        for _ in range(max(n, 0)):
            self.step()
            if every is not None:
                every(self)
            if stop is not None and stop(self._ctx):
                break

    def model_xml(self, s0: float | None = None) -> str:
        """Stand-alone MJCF text of this vehicle and track (geoms, rails, keyframe ``start`` at
        s0, default the current s) for ``model.xml``: the simulation's own model has no geoms
        and anchors 1e5 m away that 6-digit MJCF text cannot carry (vehicle.model_file.model_xml)."""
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


@njit
def rk4_step(k, efc, loads, las, los):
    """Stages 2-4 of the classical RK4 step and its update, stage 1 being in mjData already.

    ``k``: the :class:`StepArrays` of the simulation (or its :func:`coaster_mj.jit.struct_of`); ``efc``: the view of ``efc_force`` the
    step reads (16 rail rows per car, then a train's drawbar rows); ``las``, ``los``: per car the
    loads' :class:`~coaster_mj.sim.kinematics.LoadArrays` and this step's
    :class:`~coaster_mj.sim.kinematics.LoadOut` (tuples, one entry per car).

    Stage i starts from q0 (+) c_i dt vel[i-1], v0 + c_i dt acc[i-1] (c = 0, 1/2, 1/2, 1;
    positions through ``mj_integratePos``, quaternions included), as MuJoCo's own RK4; the
    step applies the weighted means (1, 2, 2, 1)/6 of the stage velocities, accelerations and
    row forces. The follower reactions ``ff`` (8, 2): row force f acts along d(length)/dq,
    i.e. on the follower -sign f along the rail normal. ``loads``: add every stage's loads
    (``mj_rnePostConstraint`` + :func:`accumulate_stage` into ``lo``).

    Every stage, the first included, is checked by :func:`mjc.stage_fault` (row count, place
    of efc_force, MuJoCo's warning counters ``warn`` against ``warn0``, NaN or huge values); on
    a fault the state
    goes back to the step's start (q0, v0) and the fault code is returned with the stage in
    bits 40-47; 0 otherwise.
    """
    m, d, dt = k.m, k.d, k.dt
    qpos, qvel, qacc, q0, v0, acc, vel, efcs, vsum = k.qpos, k.qvel, k.qacc, k.q0, k.v0, k.acc, k.vel, k.efcs, k.vsum
    nv = qvel.shape[0]
    nr = efcs.shape[1]
    copy_into(q0, qpos)
    copy_into(v0, qvel)
    for i in range(4):
        if i > 0:
            c = _C[i] * dt
            copy_into(qpos, q0)
            mjc.call_mppd(k.integrate_pos, m, qpos.ctypes.data, vel[i - 1].ctypes.data, c)
            for j in range(nv):
                qvel[j] = v0[j] + c * acc[i - 1, j]
            mjc.call_mdii(k.forward_skip, m, d, mjc.STAGE_NONE, 0)
        fault = mjc.stage_fault(k.guard, efc, k.warn, k.warn0, qpos, qvel, k.qfrc_smooth, k.qacc_smooth, qacc)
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
    nf = 2 * ff.shape[0]
    for j in range(nr):
        f = _W[0] * efcs[0, j] + _W[1] * efcs[1, j] + _W[2] * efcs[2, j] + _W[3] * efcs[3, j]
        if j < nf:
            ff[j // 2, j % 2] = -f * sign[j // 2, j % 2]
        else:
            fc[j - nf] = f
    return 0
