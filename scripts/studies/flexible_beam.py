"""The Craig–Bampton reduced chassis beam checked against the full FE and against Exudyn.

``python -m scripts.studies.flexible_beam [--mesh-size H] [--cutoff F] [--t-end T] [--no-exudyn]
[--ride-t-end T] [--no-ride]``

Figures (last line, JSON):

- ``fe_static_deflection_err_pct``: the reduced beam's static pilot deflections against the full
  FE's (``Kff q = Bf L``) under gravity plus a pivot load, with the FE's supports (largest pilot
  DOF error relative to the largest pilot deflection);
- ``fe_modal_err_pct_max``: its natural frequencies with the FE's supports against the full FE's
  (``fem.modal.modal_analysis``), every mode up to a third of the cut-off;
- ``step_mode_convergence_pct``: the pinned beam's step-response hot-spot stress when the
  cut-off doubles (the reduced beam alone);
- ``exudyn_rms_err_pct``: the pivot deflection under a step load at the pivot, the beam pinned at
  its axle pilots, 0 .. ``t_end`` (0.2 s): our reduced beam (exact state-space step response)
  against Exudyn's ObjectFFRFreducedOrder built from the same scikit-fem M and K with its own
  Craig–Bampton modes (FEMinterface.ComputeHurtyCraigBamptonModes, RBE2 interfaces = the pilots'
  rigid patches), RMS of the difference over RMS of ours;
- ``rigid_limit_pivot_rms_pct``, ``rigid_limit_speed_pct``: the coupled ride with the reduced
  stiffness x 1e4 against the rigid ride, configuration 1 over the full cycle: the pivot force
  (timeseries pivot_Fx..Fz) RMS difference over the rigid ride's RMS, and the largest speed
  difference over the rigid ride's top speed;
- ``ratio_flexible_to_rigid_wall``: the coupled ride's (x 1) wall time over the rigid ride's,
  the same configuration and cycle, in this process, both compiled before, the smaller of two
  rides each taken in turns;
- ``ride_static_deflection_err_pct``: the car standing on the level station straight (gravity
  only, the station's drive held at zero speed), the coupled ride's pilot deflections (mean over
  the last second) against the full FE's static solution for the same pilot and body loads
  (the ride's own, same mean), largest pilot translation error over the largest;
- ``ride_modal_err_pct_max``: the coupled beam as it sits in the MuJoCo model, rung: the standing
  car's elastic state started in one mode of the reduced beam with the carried bodies' added
  mass, the frequency of that mode's coordinate from its zero crossings (a row per 1 ms step:
  the modes below 450 Hz, under the rows' Nyquist frequency), against the full FE's with the
  same supports and the same added masses at its pilots;
- ``mode_convergence_pct``: the hot-spot von Mises stress of the coupled ride (the largest over
  the assessed nodes and the cycle, fem.flex_stress) when the cut-off doubles;
- ``static_deflection_err_pct``, ``modal_err_pct_max``: the acceptance keys, the in-ride figures
  ``ride_static_deflection_err_pct`` and ``ride_modal_err_pct_max`` (null with ``--no-ride``).

Exudyn (Gerstmayr 2023, Multibody System Dynamics 58, 385-417; pip ``exudyn``) is a test-only
dependency: without it ``exudyn_rms_err_pct`` is null.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from coaster_mj.fem.drivers.modal import COMPARED_FRACTION
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.flex_stress import ride_stress
from coaster_mj.fem.modal import modal_analysis
from coaster_mj.fem.reduction import craig_bampton
from coaster_mj.fem.stress import von_mises
from coaster_mj.fem.system import build_system
from coaster_mj.sim import flex_ride
from coaster_mj.sim.elastic_beam import ElasticBeam
from coaster_mj.sim.engine import Simulation
from coaster_mj.sim.options import RideOptions, load_ride_params
from coaster_mj.sim.results import read_timeseries
from coaster_mj.sim.run import default_start, run_ride
from coaster_mj.track import load_track
from coaster_mj.track.sections import Section
from coaster_mj.vehicle.definition import load_vehicle

#: a step load of the ride's order at the pivot [N]: the gondola (532.2 kg, thesis Table 2.1) with
#: four riders, about 0.85 t, at about 3.4 g vertically and 0.35 g / 0.25 g horizontally
PIVOT_STEP_N = (3.0e3, 2.0e3, -2.8e4)
#: the axle pilots' pins of the Exudyn check: rear pinned in x, y, z and roll, front in y, z
#: (the FE's static supports, thesis §3.2)
PINS = {"rear": ("ux", "uy", "uz", "rx"), "front": ("uy", "uz")}
#: stiffness-proportional (Rayleigh) damping in both codes: zeta = 0.5 % at the first mode
#: (106 Hz); Exudyn applies beta K to its modal coordinates, so both damp alike (assumed value:
#: it only keeps the high constraint-mode frequencies from ringing through the comparison)
ZETA_FIRST = 0.005
F_FIRST_HZ = 106.5


def beta_damping() -> float:
    return 2 * ZETA_FIRST / (2 * np.pi * F_FIRST_HZ)


# --------------------------------------------------------------------------- our reduced beam
def step_response(rb, force, t, supports=PINS, beta: float | None = None) -> np.ndarray:
    """Reduced coordinates x(t) (len(t), n) of the beam with ``supports`` under a force (3,)
    applied at the pivot pilot from t = 0, from rest: the exact discrete solution of
    M x'' + beta K x' + K x = f (state-space matrix exponential, constant load)."""
    beta = beta_damping() if beta is None else beta
    K, M, keep = rb.constrained(supports)
    f = np.zeros(rb.n)
    f[rb.pilot_index("pivot")[:3]] = force
    f = f[keep]
    n = len(keep)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -beta * Minv @ K]])
    b = np.concatenate([np.zeros(n), Minv @ f])
    dt = float(t[1] - t[0])
    Phi = sla.expm(A * dt)
    Gam = np.linalg.solve(A, (Phi - np.eye(2 * n)) @ b)
    s = np.zeros(2 * n)
    out = np.zeros((len(t), rb.n))
    for k in range(len(t)):
        out[k, keep] = s[:n]
        s = Phi @ s + Gam
    return out


# --------------------------------------------------------------------------- Exudyn
def exudyn_step_response(model, n_eigen: int, force, t_end: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, pivot displacement (len(t), 3)) from Exudyn: the scikit-fem beam's full M and K in
    FEMinterface, Craig–Bampton modes with the pilots' patches as RBE2 interfaces (the rear one
    first: Exudyn's floating frame), ObjectFFRFreducedOrder pinned at the axle pilots by generic
    joints, a constant force at the pivot patch from t = 0."""
    import exudyn as exu
    import exudyn.itemInterface as eii
    from exudyn.FEM import FEMinterface, HCBstaticModeSelection, ObjectFFRFreducedOrderInterface

    order = ["rear", "pivot", "front"]
    patches = [np.asarray(model.pilot(p).nodes, int) for p in order]
    fem = FEMinterface()
    fem.nodes = {"Position": np.asarray(model.mesh.nodes, float)}
    fem.massMatrix = model.M.tocsr()
    fem.stiffnessMatrix = model.K.tocsr()
    fem.ComputeHurtyCraigBamptonModes(boundaryNodesList=patches, nEigenModes=n_eigen, useSparseSolver=True,
                                      computationMode=HCBstaticModeSelection.RBE2, timerTreshold=10**12)
    cms = ObjectFFRFreducedOrderInterface(fem)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    obj = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0, 0, 0], stiffnessProportionalDamping=beta_damping())
    body = obj["oFFRFreducedOrder"]
    ground = mbs.AddObject(eii.ObjectGround())
    markers = {}
    for name, nodes in zip(order, patches, strict=True):
        centre = model.mesh.nodes[nodes].mean(axis=0)
        markers[name] = mbs.AddMarker(eii.MarkerSuperElementRigid(
            bodyNumber=body, meshNodeNumbers=nodes, weightingFactors=np.full(len(nodes), 1.0 / len(nodes)),
            offset=list(np.asarray(model.pilot(name).point) - centre)))
    for name, dofs in PINS.items():
        axes = [int(d in dofs) for d in ("ux", "uy", "uz", "rx", "ry", "rz")]
        mg = mbs.AddMarker(eii.MarkerBodyRigid(bodyNumber=ground, localPosition=list(model.pilot(name).point)))
        mbs.AddObject(eii.GenericJoint(markerNumbers=[mg, markers[name]], constrainedAxes=axes))
    mbs.AddLoad(eii.LoadForceVector(markerNumber=markers["pivot"], loadVector=list(force)))
    sensor = mbs.AddSensor(eii.SensorMarker(markerNumber=markers["pivot"], storeInternal=True, writeToFile=False,
                                            outputVariableType=exu.OutputVariableType.Position))
    mbs.Assemble()
    ss = exu.SimulationSettings()
    ss.timeIntegration.numberOfSteps = int(round(t_end / dt))
    ss.timeIntegration.endTime = t_end
    ss.timeIntegration.verboseMode = 0
    ss.timeIntegration.newton.useModifiedNewton = True
    ss.timeIntegration.generalizedAlpha.spectralRadius = 1.0      # no numerical damping
    ss.solution.file.write = False
    ss.solution.sensors.writePeriod = dt
    ss.show.computationTime = False
    mbs.SolveDynamic(ss)
    data = np.asarray(mbs.GetSensorStoredData(sensor))
    t, pos = data[:, 0], data[:, 1:4]
    return t, pos - np.asarray(model.pilot("pivot").point)


def exudyn_comparison(model, rb, t_end: float = 0.2, dt: float = 2e-5, force=PIVOT_STEP_N) -> dict:
    """Pivot deflection histories of our reduced beam and of Exudyn: the RMS error [%]."""
    t_ex, u_ex = exudyn_step_response(model, rb.n_modes, force, t_end, dt)
    t = np.arange(len(t_ex)) * dt
    x = step_response(rb, force, t)
    u = x[:, rb.pilot_index("pivot")[:3]]
    # Exudyn stores the initial state at t = 0 and one row per step
    m = min(len(u), len(u_ex))
    err = np.sqrt(np.mean(np.sum((u[:m] - u_ex[:m]) ** 2, axis=1)) / np.mean(np.sum(u[:m] ** 2, axis=1)))
    return {"exudyn_rms_err_pct": float(100 * err), "pivot_peak_mm": float(1e3 * np.abs(u[:, 2]).max()),
            "exudyn_pivot_peak_mm": float(1e3 * np.abs(u_ex[:, 2]).max()), "n_steps": int(m),
            "t": t[:m], "u": u[:m], "u_exudyn": u_ex[:m]}


# --------------------------------------------------------------------------- FE checks
def static_check(model, rb) -> float:
    """Largest pilot-DOF error [%] of the reduced static solution (gravity + pivot load)."""
    names = list(model.load_names)
    L = np.zeros(len(names))
    L[names.index("a_z")] = -9.81
    for k, v in zip(("F_x", "F_y", "F_z"), PIVOT_STEP_N, strict=True):
        L[names.index(k)] = v
    Q = np.zeros(model.T.shape[1])
    Q[model.free] = Factorization(model.Kff).solve(model.Bf @ L)
    K, _, keep = rb.constrained()
    x = np.zeros(rb.n)
    x[keep] = np.linalg.solve(K, (rb.loads @ L)[keep])
    full = np.concatenate([Q[model.pilot(p).q_index[:3]] for p in rb.interface])
    red = np.concatenate([x[rb.pilot_index(p)[:3]] for p in rb.interface])
    return float(100 * np.abs(red - full).max() / np.abs(full).max())


def modal_check(system, rb) -> tuple[float, int]:
    """Largest frequency error [%] of the reduced beam with the FE's supports, every mode up to a
    third of the cut-off (fem.drivers.modal.reduced_summary)."""
    fe = modal_analysis(system, 16).freq_hz
    red = rb.frequencies_hz()[: fe.size]
    sel = fe <= rb.cutoff_hz * COMPARED_FRACTION
    return float(100 * np.abs(red[sel] / fe[sel] - 1).max()), int(sel.sum())


def hotspot_peak(rb, t) -> float:
    """Largest von Mises stress [Pa] over the masked nodes and the step response."""
    x = step_response(rb, PIVOT_STEP_N, t)
    k = int(np.argmax(np.abs(x[:, rb.pilot_index("pivot")[2]])))
    s = rb.stress_of(x[k])[rb.stress_mask]
    return float(von_mises(s).max())


# --------------------------------------------------------------------------- the coupled ride
ROOT = Path(__file__).resolve().parents[2]
TRACK = ROOT / "tracks" / "spinner"
RIGID_VEHICLE = ROOT / "models" / "spinning_car.toml"
FLEX_VEHICLE = ROOT / "models" / "spinning_car_flexible.toml"
#: the rigid-limit check's factor on the reduced stiffness (every frequency x 100)
RIGID_LIMIT_SCALE = 1.0e4
#: the ringing check: modes below this [Hz] (the rows come every 1 ms step: Nyquist 500 Hz)
RING_MAX_HZ = 450.0
RING_T = 0.4            # s of ringing per mode
STAND_T = 3.0           # s the car stands in the static check; the last STAND_MEAN averaged
STAND_MEAN = 1.0
PILOT_AMPLITUDE = 1e-4  # m: a rung mode's largest pilot translation at the start


def standing_track(track_path=TRACK):
    """The track with its station's drive held at zero speed: the car stands on the level
    station straight under gravity alone (control.py's speed hold)."""
    tr = load_track(track_path)
    first = tr.sections[0]
    tr.sections = [Section(first.type, first.s_start, first.s_end, {"accel": 0.0, "target_speed": 0.0}),
                   *tr.sections[1:]]
    return tr


def ride(vehicle_path, out, rb=None, scale: float = 1.0, t_end=None, state0=None, dt_out: float = 0.01,
         track=None, config: int = 1) -> dict:
    """One ride of ``vehicle_path`` into ``out`` (coaster_mj.sim.run.run_ride); its summary."""
    veh = load_vehicle(vehicle_path)
    tr = track if track is not None else load_track(TRACK)
    params = load_ride_params([Path(vehicle_path).parent])
    opts = RideOptions(reduced_beam=rb, beam_stiffness_scale=scale, beam_state0=state0, dt_out=dt_out)
    Path(out).mkdir(parents=True, exist_ok=True)
    return run_ride(veh, tr, config, params, out, opts, t_end=t_end)


def _columns(out, names) -> dict:
    table, _, _ = read_timeseries(Path(out) / "timeseries.parquet")
    return {n: table.column(n).to_numpy() for n in names}


def rigid_limit(rb, work: Path, t_end=None) -> dict:
    """Rigid ride, coupled ride x 1e4 and x 1 (config 1): the rigid-limit and cost figures."""
    ride(RIGID_VEHICLE, work / "warm_rigid", t_end=0.05)            # compiled before the timing
    ride(FLEX_VEHICLE, work / "warm_flex", rb, t_end=0.05)
    out = {}
    # the wall times: the smaller of two rides each, taken in turns (a shared machine's load
    # changes over a minute)
    rigid = ride(RIGID_VEHICLE, work / "rigid", t_end=t_end)
    flex = ride(FLEX_VEHICLE, work / "flex", rb, t_end=t_end)
    walls = {"rigid": [rigid["wall_s"]], "flex": [flex["wall_s"]]}
    walls["rigid"].append(ride(RIGID_VEHICLE, work / "rigid_2", t_end=t_end)["wall_s"])
    walls["flex"].append(ride(FLEX_VEHICLE, work / "flex_2", rb, t_end=t_end)["wall_s"])
    stiff = ride(FLEX_VEHICLE, work / "stiff", rb, RIGID_LIMIT_SCALE, t_end=t_end)
    names = ["t", "v", "pivot_Fx", "pivot_Fy", "pivot_Fz"]
    a, b = _columns(work / "rigid", names), _columns(work / "stiff", names)
    m = min(len(a["t"]), len(b["t"]))
    Fa = np.column_stack([a[n][:m] for n in names[2:]])
    Fb = np.column_stack([b[n][:m] for n in names[2:]])
    out["rigid_limit_pivot_rms_pct"] = float(100 * np.sqrt(np.mean(np.sum((Fb - Fa) ** 2, axis=1))
                                                           / np.mean(np.sum(Fa ** 2, axis=1))))
    out["rigid_limit_speed_pct"] = float(100 * np.abs(b["v"][:m] - a["v"][:m]).max() / np.abs(a["v"]).max())
    out["rigid_limit_duration_s"] = [rigid["duration_s"], stiff["duration_s"]]
    out["completed_cycle"] = bool(rigid["completed_cycle"] and flex["completed_cycle"] and stiff["completed_cycle"])
    out["rigid_wall_s"], out["flexible_wall_s"] = min(walls["rigid"]), min(walls["flex"])
    out["ratio_flexible_to_rigid_wall"] = out["flexible_wall_s"] / out["rigid_wall_s"]
    return out


def fe_static_pilots(model, u_mean: np.ndarray) -> np.ndarray:
    """The full FE's static pilot-coupled solution q (n_q,) for the ride's inputs u (U_NAMES):
    the pilot wrenches at the pilots, the body loads through the FE's load vectors, with the FE's
    supports (thesis §3.2)."""
    f = np.zeros(model.T.shape[1])
    for k, p in enumerate(flex_ride.PILOT_JOINTS):
        f[model.pilot(p).q_index] += u_mean[6 * k:6 * k + 6]
    names = list(model.load_names)
    for k, n in enumerate(flex_ride.U_NAMES[24:]):
        f += model.B[:, names.index(n)] * u_mean[24 + k]
    q = np.zeros_like(f)
    q[model.free] = Factorization(model.Kff).solve(f[model.free])
    return q


def static_in_ride(model, rb, work: Path) -> dict:
    """The standing car's pilot deflections against the FE's (module docstring)."""
    out_dir = work / "standing"
    ride(FLEX_VEHICLE, out_dir, rb, t_end=STAND_T, track=standing_track())
    t, x, u, _ = flex_ride.read_elastic(out_dir, rb)
    last = t >= t[-1] - STAND_MEAN
    xm, um = x[last].mean(axis=0), u[last].mean(axis=0)
    q = fe_static_pilots(model, um)
    full = np.concatenate([q[model.pilot(p).q_index[:3]] for p in rb.interface])
    red = np.concatenate([xm[rb.pilot_index(p)[:3]] for p in rb.interface])
    return {"ride_static_deflection_err_pct": float(100 * np.abs(red - full).max() / np.abs(full).max()),
            "standing_pivot_uz_mm": float(1e3 * xm[rb.pilot_index("pivot")[2]]),
            "fe_pivot_uz_mm": float(1e3 * q[model.pilot("pivot").q_index[2]])}


def carried_mass(rb) -> np.ndarray:
    """The added mass of the carried bodies (flex_ride.attached_mass) of the standing car."""
    veh = load_vehicle(FLEX_VEHICLE)
    tr = standing_track()
    sim = Simulation(veh, tr, 1, s0=default_start(veh, tr), loads_every=0)
    return flex_ride.attached_mass(sim, 0, rb, veh)


def fe_frequencies_with_mass(model, rb, added: np.ndarray, k: int = 24) -> np.ndarray:
    """Natural frequencies [Hz] of the full FE with its supports and the carried bodies' added
    mass at its pilots (the same boundary conditions as the beam in the ride)."""
    b = np.concatenate([model.pilot(p).q_index for p in rb.interface])
    nb = len(b)
    Madd = sp.coo_matrix(added[:nb, :nb])
    P = sp.csr_matrix((np.ones(nb), (b, np.arange(nb))), shape=(model.T.shape[1], nb))
    M = (model.Mq + P @ Madd @ P.T).tocsr()
    free = model.free
    w2, _ = spla.eigsh(model.Kq[free][:, free].tocsc(), k, M[free][:, free].tocsc(), sigma=0.0)
    return np.sqrt(np.sort(np.clip(w2, 0, None))) / (2 * np.pi)


def ring_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Frequency [Hz] of a ringing signal from its zero crossings about its mean (linear
    interpolation between samples)."""
    y = y - y.mean()
    k = np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    tc = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    if len(tc) < 4:
        return float("nan")
    return float((len(tc) - 1) / (2 * (tc[-1] - tc[0])))


def modal_in_ride(model, rb, work: Path, max_hz: float = RING_MAX_HZ) -> dict:
    """The coupled beam's frequencies in the MuJoCo model by ringing (module docstring)."""
    added = carried_mass(rb)
    eb = ElasticBeam(rb, 1e-3, added_mass=added)
    w2, phi = sla.eigh(eb.K, eb.M)
    f_red = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    sel = np.nonzero(f_red < max_hz)[0]
    f_fe = fe_frequencies_with_mass(model, rb, added, k=max(len(sel) + 4, 8))
    trans = np.array([k for k, j in enumerate(eb.keep) if j < rb.n_interface and (j % 6) < 3])
    rows = []
    for i in sel:
        ph = phi[:, i]
        amp = PILOT_AMPLITUDE / np.abs(ph[trans]).max()
        s0 = np.concatenate([amp * ph, np.zeros(eb.n)])
        d = work / f"ring_{i}"
        ride(FLEX_VEHICLE, d, rb, t_end=RING_T, state0=s0, dt_out=1e-3, track=standing_track())
        t, x, _, _ = flex_ride.read_elastic(d, rb)
        eta = x[:, eb.keep] @ (eb.M @ ph)
        rows.append(ring_frequency(t, eta))
    f_ring = np.array(rows)
    err = 100 * np.abs(f_ring / f_fe[: len(sel)] - 1)
    return {"ride_modal_err_pct_max": float(err.max()) if err.size else None, "ring_hz": f_ring.round(3).tolist(),
            "fe_with_carried_mass_hz": f_fe[: len(sel)].round(3).tolist(),
            "reduced_with_carried_mass_hz": f_red[sel].round(3).tolist(), "ride_modal_n_compared": int(len(sel))}


def convergence_in_ride(model_cutoffs, work: Path, t_end=None) -> dict:
    """Hot-spot sigma_vm of the coupled ride (config 1) at the cut-off and twice it."""
    out = []
    for k, rb in enumerate(model_cutoffs):
        d = work / f"conv_{k}"
        ride(FLEX_VEHICLE, d, rb, t_end=t_end)
        t, x, _, _ = flex_ride.read_elastic(d, rb)
        out.append(ride_stress(rb, t, x).sigma_max)
    return {"mode_convergence_pct": float(100 * abs(out[1] - out[0]) / out[1]),
            "ride_sigma_vm_max_mpa": [v / 1e6 for v in out]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh-size", type=float, default=0.07, help="beam element size [m]")
    ap.add_argument("--cutoff", type=float, default=2000.0, help="fixed-interface mode cut-off [Hz]")
    ap.add_argument("--t-end", type=float, default=0.2, help="Exudyn comparison duration [s]")
    ap.add_argument("--dt", type=float, default=2e-5, help="Exudyn time step [s]")
    ap.add_argument("--no-exudyn", action="store_true", help="leave out the Exudyn peer check")
    ap.add_argument("--ride-t-end", type=float, default=None,
                    help="stop the coupled rides after this many seconds (default: the full cycle)")
    ap.add_argument("--no-ride", action="store_true", help="leave out the coupled-ride checks")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    model, system = build_system(FLEX_VEHICLE, mesh_size=a.mesh_size)
    zeta = load_vehicle(FLEX_VEHICLE).beam_model.damping_ratio
    rb = craig_bampton(model, a.cutoff, damping_ratio=zeta, source_key=system.key())
    out = {"mesh_size_m": a.mesh_size, "cutoff_hz": a.cutoff, "n_coordinates": rb.n,
           "n_fixed_interface_modes": rb.n_modes}
    out["fe_static_deflection_err_pct"] = static_check(model, rb)
    out["fe_modal_err_pct_max"], out["modal_n_compared"] = modal_check(system, rb)
    exudyn = None
    if not a.no_exudyn:
        try:
            import exudyn
        except ImportError:
            exudyn = None
    if exudyn is not None:
        r = exudyn_comparison(model, rb, a.t_end, a.dt)
        out.update({k: v for k, v in r.items() if not isinstance(v, np.ndarray)})
        out["exudyn_version"] = exudyn.__version__
    else:
        out["exudyn_rms_err_pct"] = None
    rb2 = craig_bampton(model, 2 * a.cutoff, damping_ratio=zeta, source_key=system.key())
    t = np.arange(0.0, 0.05, 5e-5)
    s1, s2 = hotspot_peak(rb, t), hotspot_peak(rb2, t)
    out["sigma_vm_step_mpa"] = s1 / 1e6
    out["step_mode_convergence_pct"] = float(100 * abs(s2 - s1) / s2)
    keys = ("rigid_limit_pivot_rms_pct", "ratio_flexible_to_rigid_wall", "mode_convergence_pct",
            "static_deflection_err_pct", "modal_err_pct_max")
    out.update(dict.fromkeys(keys))
    if not a.no_ride:
        with tempfile.TemporaryDirectory(prefix="flexible_beam_") as tmp:
            work = Path(tmp)
            out.update(rigid_limit(rb, work, a.ride_t_end))
            out.update(static_in_ride(model, rb, work))
            out.update(modal_in_ride(model, rb, work))
            out.update(convergence_in_ride((rb, rb2), work, a.ride_t_end))
        out["static_deflection_err_pct"] = out["ride_static_deflection_err_pct"]
        out["modal_err_pct_max"] = out["ride_modal_err_pct_max"]
    out["wall_s"] = time.perf_counter() - t0
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
