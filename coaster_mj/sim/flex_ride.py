"""The flexible chassis beam in the ride: the Craig–Bampton reduced beam two-way coupled in the
compiled step loop (docs/flexible_beam.md §3).

The reduced beam (Craig & Bampton 1968; ``coaster_mj.vehicle.reduced_beam``) rides in the
floating frame of the MuJoCo beam body, the frame being the FE's isostatic supports (thesis
§3.2: rear pilot ux, uy, uz, rx, front pilot uy, uz): its remaining coordinates x are the
elastic part (``coaster_mj.sim.elastic_beam.ElasticBeam``). Per ride step, inside
:func:`~coaster_mj.sim.ride_loop.ride_steps`:

1. **Loads -> modes.** After the step's RK4 stages, the joint wrenches (of the last stage) on the beam
   at the pilots (pivot, front and rear joint centres = the pilot points; a train car's drawbar
   forces at its coupling pilots) and the frame's inertial body load in the FE's convention
   (``a = g - a_CoM``, ``alpha = -alpha``, ``w2_ij = w_i w_j``, the applied wrench ``Fe, Me`` at
   the CoM: coaster_mj.fem.beam_model.LOAD_PARAMS, projected by the reduced load vectors) are held
   over the step and the elastic state is advanced by the exact zero-order-hold propagator
   s_{k+1} = Phi s_k + G B u_k (unconditionally stable: every mode up to the cut-off is kept).
2. **Deformation -> attachment points.** The pilots' elastic displacements and rotations move
   the bodies carried there: ``model.body_pos`` / ``body_quat`` of the gondola and the axles
   (their joint anchors), set after each step for the next (staggered, one step of lag); a
   train car's coupling sites keep the rigid beam's place (see FlexCar: the drawbar's hard row
   in a staggered loop diverged), while the drawbar forces drive the coupling pilots.
3. **Elastic momentum -> frame.** The frame receives the elastic inertia wrench
   -R^T M x'' (``ElasticBeam.inertia_wrench``) as its mean over the step, -R^T M (x'_{k+1} - x'_k) / dt
   (the impulse exact), applied in the next step at the beam CoM — every component but the force
   along the track, where the frame is free (see FlexCar); a train car's frame gets none.

A body moved through ``body_pos`` moves without the elastic velocity, so MuJoCo's joint forces
lack the carried bodies' inertia of the elastic motion; it enters the elastic equation as an
added mass at the pilots instead (:func:`attached_mass`): each child subtree's rigid-body mass
matrix about its pilot, restricted to what its joint transmits (the pivot: translations and the
tilts rx, ry, spin-averaged; the spherical front joint and the revolute rear joint:
translations — the axles' own pitch inertia, 0.16-0.24 kg m^2, is left out).

The rigid vehicle (``vehicle.beam = "rigid"``, the default) carries a switched-off record and
empty arrays: the loop skips every step of this module (:func:`flex_on` is false).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
import pyarrow.parquet as pq

from coaster_mj.errors import CoasterError
from coaster_mj.jit import njit
from coaster_mj.sim import mjc
from coaster_mj.sim.elastic_beam import ElasticBeam, rigid_modes
from coaster_mj.sim.kinematics import LoadOut, accumulate_stage
from coaster_mj.sim.results import TimeseriesWriter
from coaster_mj.vehicle.reduced_beam import ReducedBeam, load_reduced

#: the joints whose centres are interface pilots of the beam (joint name = pilot name)
PILOT_JOINTS = ("pivot", "front", "rear")
#: the inputs u of one step: the three joint wrenches (force, torque), the drawbar forces at
#: the front and rear coupling pilots, then the body-load parameters of the FE
U_NAMES = (tuple(f"{j}_{q}" for j in PILOT_JOINTS for q in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"))
           + tuple(f"coupling_{e}_F{a}" for e in ("front", "rear") for a in "xyz")
           + ("a_x", "a_y", "a_z", "alpha_x", "alpha_y", "alpha_z",
              "w2_xx", "w2_yy", "w2_zz", "w2_xy", "w2_xz", "w2_yz",
              "Fe_x", "Fe_y", "Fe_z", "Me_x", "Me_y", "Me_z"))
NU = len(U_NAMES)
U_UNITS = {n: ("N" if "_F" in n or n.startswith("Fe") else "N m" if "_T" in n or n.startswith("Me")
               else "m/s^2" if n.startswith("a_") else "rad/s^2" if n.startswith("alpha") else "rad^2/s^2")
           for n in U_NAMES}
#: the loads on the beam at its pilots in the coupled ride: the joint's wrench less the carried
#: bodies' inertia of the elastic motion (added mass x the step's mean elastic acceleration)
PILOT_LOADS = tuple(f"pilot_{n}" for n in U_NAMES[:18])
SPIN_SAMPLES = 8        # gondola angles averaged in the pivot's added mass (exact for its 2nd harmonics)
ELASTIC_FILE = "elastic.parquet"

FLEX = np.dtype([("on", "i8"), ("n", "i8"), ("beam", "i8"), ("j_pivot", "i8"), ("j_front", "i8"),
                 ("j_rear", "i8"), ("steps", "i8")])


class FlexArrays(NamedTuple):
    """One car's flexible beam in the step loop (module docstring); empty when rigid."""

    rec: np.ndarray             # (1,) FLEX
    PhiT: np.ndarray            # (2n, 2n) state propagator, transposed (columns contiguous)
    GBT: np.ndarray             # (NU, 2n) input -> state, transposed
    WV: np.ndarray              # (n, 6) velocity change -> inertia wrench (beam frame, about the beam CoM)
    MA: np.ndarray              # (n, 18) velocity change -> the carried bodies' elastic inertia at the pilots
    s: np.ndarray               # (2n,) [x; x']
    s_new: np.ndarray
    u: np.ndarray               # (NU,) this step's inputs
    wrench: np.ndarray          # (6,) the inertia wrench applied in the next step
    child: np.ndarray           # bodies at the pilots (gondola, front axle, rear axle)
    child_pos0: np.ndarray      # (nc, 3) their nominal body_pos
    child_quat0: np.ndarray     # (nc, 4) ... and body_quat
    child_map: np.ndarray       # (nc, 6) their pilot's elastic coordinate per DOF (-1: a support)
    site: np.ndarray            # coupling sites on the beam
    site_pos0: np.ndarray       # (ns, 3)
    site_map: np.ndarray        # (ns, 3)
    body_pos: np.ndarray        # model views
    body_quat: np.ndarray
    site_pos: np.ndarray
    xrows: np.ndarray           # (rows, 1 + n + NU + 18) output rows: t, x (step start), the step's
    #                             inputs u and the pilot loads on the beam (PILOT_LOADS)
    lo: tuple                   # kinematics.LoadOut: the step's loads (its last RK4 stage)


def rigid_arrays() -> FlexArrays:
    """The switched-off record of a rigid beam (same types as a flexible one)."""
    z1, z2, zi = np.zeros(0), np.zeros((0, 0)), np.zeros(0, np.intp)
    lo = LoadOut(np.zeros((0, 2, 3)), z2, z2, z2, z2, z2, z1, z2)
    return FlexArrays(np.zeros(1, FLEX), z2, z2, z2, z2, z1, z1, np.zeros(NU), np.zeros(6), zi, z2, z2,
                      np.zeros((0, 0), np.intp), zi, z2, np.zeros((0, 0), np.intp), z2, z2, z2, np.zeros((1, 1)), lo)


# --------------------------------------------------------------------------- set-up (Python)
def check_reduced(rb: ReducedBeam, spec, source: str) -> None:
    """The reduced beam must have the ride's pilots as interface nodes, the FE's supports, and
    the vehicle file's cut-off and damping."""
    for p in PILOT_JOINTS:
        if p not in rb.interface:
            raise CoasterError(f"{source}: flexible_beam: the pilot '{p}' is not an interface node of the "
                               f"reduced beam (interface: {', '.join(rb.interface)})")
    if spec is not None:
        if abs(rb.cutoff_hz - spec.cutoff_hz) > 1e-9 * spec.cutoff_hz:
            raise CoasterError(f"{source}: flexible_beam.cutoff_hz = {spec.cutoff_hz:g} Hz, the reduced beam's "
                               f"is {rb.cutoff_hz:g} Hz")
        # the file's ratio to its printed digits (0.0031831 for 0.02 / 2 pi)
        if abs(rb.damping_ratio - spec.damping_ratio) > 1e-5 * spec.damping_ratio:
            raise CoasterError(f"{source}: flexible_beam.damping_ratio = {spec.damping_ratio:g}, the reduced "
                               f"beam's is {rb.damping_ratio:g}")


def reduced_beam_of(vehicle, given: ReducedBeam | None = None) -> ReducedBeam:
    """The reduced beam a flexible vehicle rides with: ``given`` (made by the FE's reduction,
    coaster_mj.fem.reduction.vehicle_reduced_beam, in the layers above the ride) or the file the
    vehicle names (flexible_beam.reduced_beam: its cut-off and damping must be the file's)."""
    spec = vehicle.beam_model
    if given is not None:           # the caller's (a study varies the cut-off): its pilots checked
        check_reduced(given, None, vehicle.source)
        return given
    if not spec.reduced_beam:
        raise CoasterError(f"{vehicle.source}: vehicle.beam = 'flexible' needs its reduced beam: name a file "
                           "(flexible_beam.reduced_beam, written by coaster-mj fem modal --reduce-cutoff F "
                           "--damping Z), or compare it with coaster-mj pipeline --flexible, which reduces the "
                           "[beam_section] FE itself")
    rb = load_reduced(spec.reduced_beam)
    check_reduced(rb, spec, vehicle.source)
    return rb


def subtree_mass(m, d, body: int, pilot_w: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(6, 6) rigid mass matrix of ``body``'s subtree about the point ``pilot_w`` (world), in
    the frame R (world from beam): coordinates (u, theta), v_i = u' + theta' x r_i."""
    Mp = np.zeros((6, 6))
    for i in range(m.nbody):
        a, inside = i, False
        while a > 0:
            if a == body:
                inside = True
                break
            a = int(m.body_parentid[a])
        if not inside or m.body_mass[i] == 0.0:
            continue
        mi = float(m.body_mass[i])
        r = R.T @ (d.xipos[i] - pilot_w)
        Ri = R.T @ d.ximat[i].reshape(3, 3)
        Ii = Ri @ np.diag(m.body_inertia[i]) @ Ri.T
        rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        Mp[:3, :3] += mi * np.eye(3)
        Mp[:3, 3:] += -mi * rx
        Mp[3:, :3] += mi * rx
        Mp[3:, 3:] += Ii - mi * rx @ rx
    return Mp


def attached_mass(sim, car: int, rb: ReducedBeam, vehicle) -> np.ndarray:
    """(rb.n, rb.n) the added mass of the bodies the pilots carry (module docstring), from the
    model at its placement; the gondola's spin-averaged over SPIN_SAMPLES angles."""
    m, d, ix = sim.model, sim.data, sim.cars[car]
    mujoco.mj_kinematics(m, d)
    b_beam = ix.body["beam"]
    R = d.xmat[b_beam].reshape(3, 3).copy()
    out = np.zeros((rb.n, rb.n))
    joints = vehicle.joints
    for name in PILOT_JOINTS:
        j = joints[name]
        b = ix.body[j.child]
        pw = d.xpos[b].copy()
        if name == "pivot":
            q = int(ix.joint_qpos["pivot"])
            q0 = float(d.qpos[q])
            Mp = np.zeros((6, 6))
            for k in range(SPIN_SAMPLES):
                d.qpos[q] = q0 + 2 * math.pi * k / SPIN_SAMPLES
                mujoco.mj_kinematics(m, d)
                Mp += subtree_mass(m, d, b, pw, R) / SPIN_SAMPLES
            d.qpos[q] = q0
            mujoco.mj_kinematics(m, d)
            free = _free_rotations(j)
        else:
            Mp = subtree_mass(m, d, b, pw, R)
            free = (0, 1, 2)            # axles: translations only (module docstring)
        for a in free:
            Mp[3 + a, :] = 0.0
            Mp[:, 3 + a] = 0.0
        idx = rb.pilot_index(name)
        out[np.ix_(idx, idx)] += Mp
    return out


def _free_rotations(joint) -> tuple[int, ...]:
    """The beam-frame rotation axes a revolute joint does not transmit (its axis: one of x, y, z)."""
    ax = np.abs(np.asarray(joint.axis, float))
    k = int(np.argmax(ax))
    if ax[k] < 1 - 1e-9:
        raise CoasterError(f"flexible beam: joint '{joint.name}' axis {list(joint.axis)} is not along a beam axis")
    return (k,)


def input_matrix(rb: ReducedBeam, keep: np.ndarray) -> np.ndarray:
    """(len(keep), NU) generalized force of the inputs U_NAMES on the elastic coordinates."""
    B = np.zeros((rb.n, NU))
    for k, p in enumerate(PILOT_JOINTS):
        B[np.ix_(rb.pilot_index(p), 6 * k + np.arange(6))] = np.eye(6)
    for k, e in enumerate(("front", "rear")):
        if f"coupling_{e}" in rb.interface:
            B[np.ix_(rb.pilot_index(f"coupling_{e}")[:3], 18 + 3 * k + np.arange(3))] = np.eye(3)
    names = list(rb.load_names)
    for k, n in enumerate(U_NAMES[24:]):
        if n not in names:
            raise CoasterError(f"reduced beam: no load vector '{n}' (load parameters: {', '.join(names)})")
        B[:, 24 + k] = rb.loads[:, names.index(n)]
    return B[keep]


class FlexCar:
    """One car's flexible beam: its propagator, its arrays for the loop and its output rows."""

    def __init__(self, sim, car: int, rb: ReducedBeam, vehicle, stiffness_scale: float = 1.0):
        self.rb = rb
        m, ix, ext = sim.model, sim.cars[car], sim.extractors[car]
        self.added = attached_mass(sim, car, rb, vehicle)
        eb = self.elastic = ElasticBeam(rb, sim.dt, stiffness_scale, added_mass=self.added)
        n, keep = eb.n, eb.keep
        Bin = input_matrix(rb, keep)
        # the beam_section frame of the FE -> the vehicle (beam body) frame: a shift, same axes
        shift = np.asarray(vehicle.joints["pivot"].anchor, float) - rb.points[rb.interface.index("pivot")]
        b_beam = ix.body["beam"]
        com = np.asarray(m.body_ipos[b_beam], float)               # beam CoM, beam body frame
        ref = rb.points.mean(axis=0) + shift                       # the inertia wrench's point
        R = rigid_modes(rb, rb.points.mean(axis=0))
        d = ref - com
        S = np.eye(6)
        S[3:, :3] = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
        # the step's elastic momentum change over dt (the mean of -R^T M x'' over the step, exact
        # for the impulse), about the beam CoM
        WV = S @ (-R.T @ eb.M_full[:, keep]) / sim.dt
        # not along the track (beam x): there the frame is free (no rail holds it), and this
        # staggered exchange of momentum is an explicit added-mass coupling (the pilots carry
        # about half the car's mass) that diverged within 0.1 s of ride; the rails hold the frame
        # in every other direction. What is left out is the axial elastic momentum (the beam's
        # stretch, micrometres) pushing the car along the track.
        WV[0] = 0.0
        # a train car (drawbars to its neighbours) gets none: there the exchange diverged too
        # (a 2-car train's full cycle, mesh 0.1 m: a follower 10 mm off its rail at t = 16.9 s,
        # the cars' frames coupled through the hard drawbar rows); its frame then carries the
        # beam as rigid, and its elastic coordinates are driven as a single car's
        if (ext.cpl[:, 0] >= 0).any():
            WV[:] = 0.0
        pos = {int(j): k for k, j in enumerate(keep)}
        child = [ix.body[vehicle.joints[p].child] for p in PILOT_JOINTS]
        cmap = np.array([[pos.get(int(j), -1) for j in rb.pilot_index(p)] for p in PILOT_JOINTS], np.intp)
        sites, smap = [], []
        for a, e in enumerate(("front", "rear")):
            if ext.cpl[a, 0] >= 0:
                if f"coupling_{e}" not in rb.interface:
                    raise CoasterError(f"{vehicle.source}: flexible_beam: the car's coupling_{e} is not an interface "
                                       f"node of the reduced beam (interface: {', '.join(rb.interface)})")
                # the drawbar force drives the coupling pilot, but its deflection is not fed back
                # to the drawbar's site: the drawbar is a hard row between two cars, and the
                # staggered exchange through it (the beam end's compliance against the row's
                # stiffness) diverged in a full train cycle; the sites keep the rigid beam's place
                sites.append(int(ext.cpl[a, 0]))
                smap.append([-1, -1, -1])
        self.rec = np.zeros(1, FLEX)
        r = self.rec[0]
        r["on"], r["n"], r["beam"] = 1, n, b_beam
        r["j_pivot"], r["j_front"], r["j_rear"] = (ext.names.index(p) for p in PILOT_JOINTS)
        child = np.array(child, np.intp)
        site = np.array(sites, np.intp)
        self.keep, self.n, self._Bin = keep, n, Bin
        piv = np.concatenate([rb.pilot_index(p) for p in PILOT_JOINTS])
        MA = self.added[np.ix_(piv, keep)] / sim.dt
        self._parts = (np.ascontiguousarray(eb.Phi.T), np.ascontiguousarray((eb.G @ Bin).T),
                       np.ascontiguousarray(WV.T), np.ascontiguousarray(MA.T), np.zeros(2 * n), np.zeros(2 * n), np.zeros(NU), np.zeros(6),
                       child, m.body_pos[child].copy(), m.body_quat[child].copy(), cmap, site,
                       m.site_pos[site].copy() if len(site) else np.zeros((0, 3)),
                       np.array(smap, np.intp).reshape(-1, 3), m.body_pos, m.body_quat, m.site_pos)
        self.lo = LoadOut(*(np.zeros(shape) for shape in ext._shapes))
        self.writer = None
        self.arrays: FlexArrays | None = None

    def static_state(self, sim, car: int) -> np.ndarray:
        """[x; 0]: the beam's static deflection under the loads of the car as placed (its joint
        wrenches and body loads, from one evaluation of the placed state), where the ride starts,
        as the FE's transient starts from the static solution of its first loads."""
        m, d, ext = sim.model, sim.data, sim.extractors[car]
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        accumulate_stage(1.0, True, d.efc_force, ext.args, self.lo)
        u = np.zeros(NU)
        fill_inputs(u, self.lo, self.rec[0], np.zeros(6))
        return np.concatenate([np.linalg.solve(self.elastic.K, self._Bin @ u), np.zeros(self.n)])

    def coordinate_names(self) -> list[str]:
        """Names of the elastic coordinates x: pilot DOFs (``pivot_ux`` ...) then ``eta_k``."""
        names = [f"{p}_{q}" for p in self.rb.interface for q in ("ux", "uy", "uz", "rx", "ry", "rz")]
        names += [f"eta_{k + 1}" for k in range(self.rb.n_modes)]
        return [names[int(j)] for j in self.keep]

    def bind(self) -> FlexArrays:
        """The loop's arrays (the output buffer: the elastic writer's, as long as the timeseries')."""
        buf = self.writer.buf if self.writer is not None else np.zeros((1, 1 + self.n + NU + 18))
        self.arrays = FlexArrays(self.rec, *self._parts, buf, self.lo)
        return self.arrays

    def sync(self, row: int) -> None:
        """After a call of the loop: the rows written (the timeseries' count), flushed when full."""
        w = self.writer
        if w is None:
            return
        w.rows += row - w.n
        w.n = row
        if w.n == len(w.buf):
            w.flush()

    def resume(self, row: int) -> None:
        if self.writer is not None:
            self.writer.n = row

    def pilot_deflection(self, pilot: str) -> np.ndarray:
        """(6,) the pilot's elastic displacement and rotation now (beam frame)."""
        out = np.zeros(6)
        x = self.arrays.s[: self.n] if self.arrays is not None else np.zeros(self.n)
        for k, j in enumerate(self.rb.pilot_index(pilot)):
            hit = np.nonzero(self.keep == j)[0]
            if hit.size:
                out[k] = x[hit[0]]
        return out


def attach(sim, cb, vehicle, options, out_dir, meta: dict, couplings=()):
    """A flexible vehicle's car ``cb`` (RideCar) gets its FlexCar and, with ``out_dir``, its
    elastic.parquet writer (returned, for the ride to close; None for a rigid vehicle)."""
    if not vehicle.beam_model.flexible:
        return None
    given = options.reduced_beam
    if callable(given):
        given = given(tuple(couplings))
    rb = reduced_beam_of(vehicle, given)
    fc = cb.flex = FlexCar(sim, cb.car, rb, vehicle, options.beam_stiffness_scale)
    if options.beam_state0 is not None:
        s0 = np.asarray(options.beam_state0, float)
        if s0.shape != (2 * fc.n,):
            raise CoasterError(f"flexible beam: initial state of {s0.size} values, the beam has {2 * fc.n}")
    else:
        s0 = fc.static_state(sim, cb.car)
    fc._parts[4][:] = s0
    _move_children(fc.bind(), fc._parts[4])
    if out_dir is None or cb.writer is None:
        return None
    units = {"t": "s"}
    for name in fc.coordinate_names():
        units[name] = "m" if name[-2:] in ("ux", "uy", "uz") else "rad" if name[-2:] in ("rx", "ry", "rz") else "kg^0.5 m"
    for name in U_NAMES:
        units[f"u_{name}"] = U_UNITS[name]
    for name in PILOT_LOADS:
        units[name] = U_UNITS[name[6:]]
    meta = {**meta, "reduced_beam": rb.key(), "stiffness_scale": options.beam_stiffness_scale,
            "cutoff_hz": rb.cutoff_hz, "damping_ratio": rb.damping_ratio}
    fc.writer = TimeseriesWriter(Path(out_dir) / ELASTIC_FILE, units, meta, rows_per_group=len(cb.writer.buf))
    return fc.writer


def read_elastic(path, rb: ReducedBeam) -> tuple[np.ndarray, np.ndarray]:
    """(t, x, u, pilot loads) of an elastic.parquet: x (rows, rb.n) the full reduced coordinates
    (supports 0) at the rows' times, u (rows, NU) the inputs of the step from there (U_NAMES),
    the pilot loads on the beam {``pivot_Fx`` ...: (rows,)} (PILOT_LOADS)."""
    path = Path(path)
    if path.is_dir():
        path = path / ELASTIC_FILE
    table = pq.read_table(path)
    names = [f"{p}_{q}" for p in rb.interface for q in ("ux", "uy", "uz", "rx", "ry", "rz")]
    names += [f"eta_{k + 1}" for k in range(rb.n_modes)]
    t = table.column("t").to_numpy()
    x = np.zeros((len(t), rb.n))
    for j, name in enumerate(names):
        if name in table.column_names:
            x[:, j] = table.column(name).to_numpy()
    u = np.column_stack([table.column(f"u_{n}").to_numpy() for n in U_NAMES])
    pl = {n[6:]: table.column(n).to_numpy() for n in PILOT_LOADS}
    return t, x, u, pl


# --------------------------------------------------------------------------- the loop's kernels
@njit
def flex_on(cars) -> bool:
    """Whether any car of the ride has a flexible beam."""
    for c in range(len(cars)):
        if cars[c].flex.rec[0].on != 0:
            return True
    return False


@njit
def flex_forces(cars, xmat, xfrc):
    """The forces stage: each flexible car's frame gets the last step's elastic inertia wrench
    (beam frame, about the beam CoM) at its CoM, in world axes."""
    for c in range(len(cars)):
        f = cars[c].flex
        if f.rec[0].on == 0:
            continue
        b = f.rec[0].beam
        R, W = xmat[b], f.wrench
        for a in range(3):
            xfrc[b, a] += R[3 * a] * W[0] + R[3 * a + 1] * W[1] + R[3 * a + 2] * W[2]
            xfrc[b, 3 + a] += R[3 * a] * W[3] + R[3 * a + 1] * W[4] + R[3 * a + 2] * W[5]


@njit
def flex_after_step(cars, k, las, efc, t0):
    """After a step's RK4 stages: the loads of its last stage (``mj_rnePostConstraint`` once,
    mjData holding that stage; the loads every car's own, ``las``), then each flexible car's
    output row (the step's start state, when the step staged a timeseries row), its inputs, the
    inertia wrench for the next step, the state advanced and the attachment points moved (module
    docstring). Why the last stage and not the RK4 mean: one evaluation instead of four per
    step (the mean's, accumulate_stage x 4, doubled the ride's cost); it is the state at the step's
    end, held over the step as the zero-order hold's input."""
    mjc.call_md(k.rne_post_constraint, k.m, k.d)
    for c in range(len(cars)):
        f = cars[c].flex
        fr = f.rec[0]
        if fr.on == 0:
            continue
        lo = f.lo
        accumulate_stage(1.0, True, efc, las[c], lo)
        p = cars[c].car[0]
        n = fr.n
        s, u = f.s, f.u
        staged = p.force_loads != 0 and p.writer != 0
        if staged:
            row = f.xrows[p.row]
            row[0] = t0
            for i in range(n):
                row[1 + i] = s[i]
        fill_inputs(u, lo, fr, f.wrench)
        if staged:
            for j in range(u.shape[0]):
                row[1 + n + j] = u[j]
        # s_new = Phi s + G B u as sums of columns (the matrices stored transposed): independent
        # lanes that vectorise, where a row-by-row dot product is one long chain of additions
        sn = f.s_new
        sn.fill(0.0)
        m2 = 2 * n
        for j in range(m2):
            sj = s[j]
            col = f.PhiT[j]
            for i in range(m2):
                sn[i] += col[i] * sj
        for j in range(u.shape[0]):
            uj = u[j]
            if uj != 0.0:
                col = f.GBT[j]
                for i in range(m2):
                    sn[i] += col[i] * uj
        for a in range(6):
            f.wrench[a] = 0.0
        for j in range(n):
            dvj = sn[n + j] - s[n + j]
            for a in range(6):
                f.wrench[a] += f.WV[j, a] * dvj
        if staged:         # the pilot loads on the beam: the joints' less the carried bodies' elastic inertia
            for a in range(18):
                acc = u[a]
                for j in range(n):
                    acc -= f.MA[j, a] * (sn[n + j] - s[n + j])
                row[1 + n + NU + a] = acc
        for i in range(2 * n):
            s[i] = sn[i]
        _move_children(f, s)
        fr.steps += 1


@njit
def fill_inputs(u, lo, fr, wrench):
    """The step's inputs u (U_NAMES) from its loads ``lo`` (kinematics.LoadOut): the joint
    wrenches on the beam, the drawbar forces, the body loads in the FE's convention, the wrench
    applied at the beam less the inertia wrench ``wrench`` this module applied."""
    jt = lo.joint
    for a in range(3):
        u[a], u[3 + a] = jt[fr.j_pivot, 0, a], jt[fr.j_pivot, 1, a]
        u[6 + a], u[9 + a] = jt[fr.j_front, 0, a], jt[fr.j_front, 1, a]
        u[12 + a], u[15 + a] = jt[fr.j_rear, 0, a], jt[fr.j_rear, 1, a]
        u[18 + a], u[21 + a] = lo.coupling[0, a], lo.coupling[1, a]
        u[24 + a] = -lo.beam[1, a]                 # a = g - a_CoM (beam frame)
        u[27 + a] = -lo.beam[2, a]                 # alpha = -alpha
        u[36 + a] = lo.beam[8, a] - wrench[a]      # applied at the beam, less our own wrench
        u[39 + a] = lo.beam[9, a] - wrench[3 + a]
    w = lo.beam[3]
    u[30], u[31], u[32] = w[0] * w[0], w[1] * w[1], w[2] * w[2]
    u[33], u[34], u[35] = w[0] * w[1], w[0] * w[2], w[1] * w[2]


@njit
def _move_children(f, s):
    """The carried bodies and coupling sites at their pilots' deflected places (beam frame)."""
    for i in range(len(f.child)):
        b = f.child[i]
        mp = f.child_map[i]
        for a in range(3):
            f.body_pos[b, a] = f.child_pos0[i, a] + (s[mp[a]] if mp[a] >= 0 else 0.0)
        rx = s[mp[3]] if mp[3] >= 0 else 0.0
        ry = s[mp[4]] if mp[4] >= 0 else 0.0
        rz = s[mp[5]] if mp[5] >= 0 else 0.0
        th = np.sqrt(rx * rx + ry * ry + rz * rz)
        if th > 0.0:
            k = np.sin(0.5 * th) / th
            qw, qx, qy, qz = np.cos(0.5 * th), k * rx, k * ry, k * rz
        else:
            qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
        q0 = f.child_quat0[i]           # q = q_rot (parent frame) * q0
        f.body_quat[b, 0] = qw * q0[0] - qx * q0[1] - qy * q0[2] - qz * q0[3]
        f.body_quat[b, 1] = qw * q0[1] + qx * q0[0] + qy * q0[3] - qz * q0[2]
        f.body_quat[b, 2] = qw * q0[2] - qx * q0[3] + qy * q0[0] + qz * q0[1]
        f.body_quat[b, 3] = qw * q0[3] + qx * q0[2] - qy * q0[1] + qz * q0[0]
    for i in range(len(f.site)):
        st = f.site[i]
        for a in range(3):
            j = f.site_map[i, a]
            f.site_pos[st, a] = f.site_pos0[i, a] + (s[j] if j >= 0 else 0.0)
