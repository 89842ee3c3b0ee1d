"""One operating case as one task: the ride, its EN 13814 assessment and its load samples.

The factors (every value a sweep input, none a design value) enter the models as
physical inputs, the rest of the chain is the one the four thesis configurations run through:

- occupancy pattern ``1100`` -> the seats occupied (character k = seat k, Fig. 2.15);
- passenger masses -> the passenger bodies of the generated model (inertia scaled with mass);
- friction multipliers -> the rolling resistance (eq. 2.3-2.4) and bearing moments (App. F)
  per wheel type and of the pivot bearing;
- wind -> the drag on the air-relative velocity (eq. 2.6, sim/ride.py);
- chain speed, brake deceleration -> the targets of the lift and brake sections (thesis §2.6, App. H);
- release angle -> the gondola's start angle, held on the lift, released at the gravity run;
- a vehicle on compliant wheels (vehicle.contact = "compliant", sim/contact.py): the wheel
  stiffness scale and the plays -> the vehicle's [contact] stiffness_scale and every wheel set's
  play_vertical / play_lateral (mm); the irregularity scale -> every amplitude of the
  irregularity file the vehicle names (track/irregularity.py ``scaled``), generated over the
  track from the file's seed (the same rails at every scale, only their amplitude changes).

A ride that fails physically (the car stalls on the lift, the simulation goes unstable) is a
result, ``status = "failed"`` with the reason, not an error of the sweep.

A train (``[sweep] vehicle`` a train file): the case's occupancy is the train's one
configuration (``"1111-1100-..."``, one group per car), the passenger masses apply to the same
seat of every car, and the whole train rides once (sim.train_run.run_train_ride). The row then
holds every car's and every seat's results (``u_car{k}_seat{j}``, ``max_F_pivot_car{k}_N``),
their maxima over the cars with the car (and seat) they come from, and the drawbars' largest
tension and compression; the samples are every car's (a ``car`` column), so that the envelope
is the union over the cars (every car has the same beam).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

import coaster_mj
from coaster_mj.accel.check import assess_ride
from coaster_mj.accel.limits import DEFAULT_LIMITS, load_limits
from coaster_mj.accel.ride_data import read_ride as read_accel_ride
from coaster_mj.errors import CoasterError
from coaster_mj.io.hashing import code_hash as _code_hash
from coaster_mj.io.hashing import file_hash, tree_hash
from coaster_mj.loads import sampling
from coaster_mj.loads.sampling import read_ride, sample_ride
from coaster_mj.sim.contact_loop import irregularity_file
from coaster_mj.sim.ride import RideOptions, load_ride_params, run_ride, track_files
from coaster_mj.sim.run import default_start
from coaster_mj.sim.train_run import STATION, run_train_ride
from coaster_mj.sweep.spec import SEATS, WHEEL_TYPES, SweepSpec, limits_file
from coaster_mj.sweep.spec import param_dirs as _param_dirs
from coaster_mj.track import load_track
from coaster_mj.track.irregularity import generate, load_irregularity, scaled
from coaster_mj.vehicle.definition import ContactSpec, load_vehicle
from coaster_mj.vehicle.train import Train, is_train_file, load_train

#: packages whose code decides a case's result (their sources enter the case key)
CODE_PARTS = ("io", "track", "vehicle", "sim", "accel", "loads")
CODE_FILES = ("jit.py", "errors.py", "sweep/case.py")


def code_hash() -> str:
    """SHA-256 over the sources that compute a case (a code change invalidates old results)."""
    root = Path(coaster_mj.__file__).resolve().parent
    files = sorted(p for part in CODE_PARTS for p in (root / part).rglob("*.py"))
    files += [root / f for f in CODE_FILES]
    return _code_hash(files, root)


def input_files(spec: SweepSpec) -> dict[str, list[Path]]:
    """Every file a case reads, by name: the track's files, the vehicle, the three ride
    parameter files (``[sweep] models``, else beside the vehicle, else shipped:
    sim.ride.load_ride_params), the EN 13814 limits (:func:`limits_file`), and a compliant
    vehicle's irregularity file (its [contact] irregularity)."""
    params = load_ride_params(_param_dirs(spec))
    car = {"car": [load_train(spec.vehicle).car_path]} if spec.is_train else {}   # a train file names its car file
    irr = None if spec.is_train else irregularity_file(load_vehicle(spec.vehicle))
    return {"track": track_files(spec.track), "vehicle": [spec.vehicle], **car,
            **{name: [p] for name, p in params.files.items()},
            "limits": [limits_file(spec)], **({"irregularity": [irr]} if irr is not None else {})}


def input_hashes(spec: SweepSpec) -> dict:
    """Hashes of every file a case reads (:func:`input_files`)."""
    files = input_files(spec)
    return {name: tree_hash(ps) if name == "track" else file_hash(ps[0]) for name, ps in files.items()}


def settings(spec: SweepSpec) -> dict:
    """What a task needs besides its factors (plain data: it travels to remote workers)."""
    return {"track": str(spec.track), "vehicle": str(spec.vehicle),
            "param_dirs": [str(d) for d in _param_dirs(spec)],
            "limits": str(limits_file(spec)),
            "sample_dt": spec.sample_dt, "dt_out": spec.dt_out, "t_end": spec.t_end, "timestep": spec.timestep}


def case_key(factors: dict, task_settings: dict, inputs: dict, code: str) -> str:
    """The case's identity: hash of its factors, the settings, the input files and the code."""
    s = {k: v for k, v in task_settings.items() if k not in ("track", "vehicle", "param_dirs", "limits")}
    blob = json.dumps({"factors": factors, "settings": s, "inputs": inputs, "code": code,
                       "version": coaster_mj.__version__}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# applying the factors
# --------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _base(track: str, vehicle: str, param_dirs: tuple, limits: str | None):
    """Base models, read once per worker process (the vehicle: a Vehicle, or a Train for a train file)."""
    veh = load_train(vehicle) if is_train_file(vehicle) else load_vehicle(vehicle)
    return (load_track(track), veh, load_ride_params(list(param_dirs)), load_limits(limits or DEFAULT_LIMITS))


def check_start(veh, track) -> None:
    """Bad input before any task: the start of the car (sim.run.default_start), and for a train
    that every car's beam CoM stands in the station (station_exit + station_entry), as the
    train's ride checks it (sim.train_run; straight-line estimate: car k's reference point
    (k - 1) pitches behind the lead car's)."""
    if not isinstance(veh, Train):
        default_start(veh, track)
        return
    s0 = default_start(veh.car, track) + float(veh.car.bodies["beam"].com[0])
    for k in range(veh.n_cars):
        s = s0 - k * veh.pitch
        s = s % track.length if track.closed else s
        sec = next((x for x in track.sections if x.s_start <= s < x.s_end), None)
        if sec is None or sec.type not in STATION:
            raise CoasterError(f"{track.source}: car {k + 1} of the {veh.n_cars}-car train would start at "
                               f"s = {s:.2f} m in a {sec.type if sec else 'no'!r} section: the station "
                               "(station_exit + station_entry) must hold the whole train (sweep.track, "
                               "sections.toml; e.g. tracks/spinner_train)")


def seats_of(pattern: str) -> tuple[int, ...]:
    return tuple(k + 1 for k, c in enumerate(pattern) if c == "1")


def seat_masses(factors: dict) -> dict[int, float]:
    """Seat -> passenger mass of the case's mass factors (seats not given: the model's mass)."""
    masses = {}
    if "passenger_mass" in factors:
        masses = {k: float(factors["passenger_mass"]) for k in range(1, SEATS + 1)}
    for k in range(1, SEATS + 1):
        if f"mass_seat{k}" in factors:
            masses[k] = float(factors[f"mass_seat{k}"])
    return masses


def case_vehicle(veh, factors: dict):
    """The vehicle with the case's occupancy (as configuration 1), passenger masses and, on
    compliant wheels, the case's wheel stiffness and plays (:func:`case_contact`)."""
    if isinstance(veh, Train):
        return case_train(veh, factors)
    pattern = factors.get("occupancy")
    seats = seats_of(pattern) if pattern is not None else veh.occupied(1)
    return dataclasses.replace(veh, occupancy={1: seats}, seat_mass=seat_masses(factors),
                               contact=case_contact(veh.contact, factors))


def case_contact(contact: ContactSpec, factors: dict) -> ContactSpec:
    """The vehicle's [contact] with the case's ``wheel_stiffness_scale`` (its stiffness_scale)
    and ``play_vertical`` / ``play_lateral`` [mm] (every wheel set's, in place of the file's
    per-set values); unchanged without these factors."""
    out = contact
    if "wheel_stiffness_scale" in factors:
        out = dataclasses.replace(out, stiffness_scale=float(factors["wheel_stiffness_scale"]))
    for name in ("play_vertical", "play_lateral"):
        if name in factors:
            play = 1e-3 * float(factors[name])          # mm -> m, as the vehicle file's
            out = dataclasses.replace(out, **{name: {k: play for k in getattr(out, name)}})
    return out


@functools.lru_cache(maxsize=2)
def _irregularity_spec(path: str):
    return load_irregularity(path)


def case_irregularity(veh, track, factors: dict):
    """The rails of a compliant case with ``irregularity_scale``: the vehicle's irregularity
    file with every amplitude times the factor (track.irregularity.scaled), generated over the
    track; None without the factor (the ride generates the file's own, sim/contact_loop.py)."""
    if "irregularity_scale" not in factors or isinstance(veh, Train):
        return None
    path = irregularity_file(veh)
    return generate(scaled(_irregularity_spec(str(path)), float(factors["irregularity_scale"])), track.length)


def case_train(train: Train, factors: dict, config: int = 1) -> Train:
    """The train with the case's occupancy as its configuration ``config`` (default the train
    file's first pattern) and the passenger masses on the same seat of every car."""
    pattern = factors.get("occupancy", train.configurations[min(train.configurations)])
    car = dataclasses.replace(train.car, seat_mass=seat_masses(factors))
    return dataclasses.replace(train, car=car, configurations={config: pattern})


def case_track(track, factors: dict):
    """The track with the case's chain speed (lift sections) and brake deceleration."""
    if "chain_speed" not in factors and "brake_decel" not in factors:
        return track
    secs = []
    for sec in track.sections:
        p = dict(sec.params)
        if sec.type == "lift" and "chain_speed" in factors:
            p["chain_speed"] = float(factors["chain_speed"])
        if sec.type == "brake" and "brake_decel" in factors:
            p["decel"] = float(factors["brake_decel"])
        secs.append(dataclasses.replace(sec, params=p))
    out = copy.copy(track)
    out.sections = secs
    return out


def case_options(factors: dict, task_settings: dict, veh=None, track=None):
    """RideOptions of the case: wind, friction multipliers, release angle, output settings and,
    given the base vehicle and track, a compliant case's rails (:func:`case_irregularity`)."""
    roll = {t: float(factors.get(f"rolling_friction_{t}", factors.get("rolling_friction", 1.0))) for t in WHEEL_TYPES}
    brg = {t: float(factors.get(f"bearing_friction_{t}", factors.get("bearing_friction", 1.0)))
           for t in (*WHEEL_TYPES, "pivot")}
    return RideOptions(dt_out=task_settings["dt_out"], timestep=task_settings["timestep"],
                       wind=tuple(float(factors.get(f"wind_{a}", 0.0)) for a in "xyz"),
                       head_wind=float(factors.get("head_wind", 0.0)),
                       rolling_scale={k: v for k, v in roll.items() if v != 1.0},
                       bearing_scale={k: v for k, v in brg.items() if v != 1.0},
                       spin0=float(factors.get("release_angle", 0.0)),
                       irregularity=case_irregularity(veh, track, factors) if veh is not None else None)


# --------------------------------------------------------------------------------------------
# the task
# --------------------------------------------------------------------------------------------

def run_case(task: dict) -> dict:
    """One case: ``task`` = {"case", "key", "factors", "settings"}. Returns {"row", "samples"}
    (samples None for a failed case). Physical failures are caught and reported."""
    st = task["settings"]
    track, veh, params, limits = _base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])
    if isinstance(veh, Train):
        return run_train_case(task, track, veh, params, limits)
    f = task["factors"]
    row = {"case": task["case"], "key": task["key"], "status": "ok", "reason": ""}
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coaster_case_") as tmp:
        try:
            v = case_vehicle(veh, f)
            summary = run_ride(v, case_track(track, f), 1, params, tmp, case_options(f, st, veh, track),
                               t_end=st["t_end"])
        except CoasterError as exc:        # stall on the lift, instability, ride not ending ...
            row.update(status="failed", reason=str(exc), wall_s=time.perf_counter() - wall0)
            return {"row": row, "samples": None}
        ride_wall = time.perf_counter() - wall0
        row.update(_ride_headlines(summary))
        samples, loads = _loads(Path(tmp), v, task["case"], st["sample_dt"])
        row.update(loads)
        row.update(_assessment(Path(tmp), limits))
    row["ride_wall_s"] = ride_wall
    row["wall_s"] = time.perf_counter() - wall0
    return {"row": row, "samples": samples}


def run_train_case(task: dict, track, train: Train, params, limits) -> dict:
    """A train case: the whole train's ride, then every car's loads and EN 13814 assessment."""
    st, f = task["settings"], task["factors"]
    row = {"case": task["case"], "key": task["key"], "status": "ok", "reason": "", "n_cars": train.n_cars}
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coaster_case_") as tmp:
        try:
            tr = case_train(train, f)
            cars, top = run_train_ride(tr, case_track(track, f), 1, params, tmp, case_options(f, st),
                                       t_end=st["t_end"])
        except CoasterError as exc:        # a car stalls on the lift, instability, ride not ending ...
            row.update(status="failed", reason=str(exc), wall_s=time.perf_counter() - wall0)
            return {"row": row, "samples": None}
        ride_wall = time.perf_counter() - wall0
        row.update(_train_headlines(cars, top))
        dirs = [Path(tmp) / f"car_{k}" for k in range(1, train.n_cars + 1)]
        parts, per_car = [], []
        for k, d in enumerate(dirs, start=1):
            samples, loads = _loads(d, tr.car, task["case"], st["sample_dt"])
            samples["car"] = np.full(samples["t"].size, float(k))
            parts.append(samples)
            per_car.append({**loads, **_assessment(d, limits)})
        row.update(_train_loads(per_car, dirs))
        samples = _same_columns(parts)
    row["ride_wall_s"] = ride_wall
    row["wall_s"] = time.perf_counter() - wall0
    return {"row": row, "samples": samples}


def _train_headlines(cars: list[dict], top: dict) -> dict:
    """The train's ride figures; per car what differs between the cars."""
    out = {"duration_s": top["duration_s"], "completed_cycle": top["completed_cycle"],
           "v_max_mps": max(c["v_max_mps"] for c in cars), "mass_kg": top["mass_kg"],
           "max_follower_drift_m": max(c["max_follower_drift_m"] for c in cars),
           "W_drag_J": top["work_J"]["drag"], "W_friction_J": top["work_J"]["rolling"] + top["work_J"]["bearing"]}
    for k, c in enumerate(cars, start=1):
        out[f"mass_car{k}_kg"] = c["mass_kg"]
        out[f"spin_inertia_car{k}_kgm2"] = c["spin_inertia_kgm2"]
        out[f"final_gondola_angle_car{k}_rad"] = c["final_gondola_angle_rad"]
    return out


def _train_loads(per_car: list[dict], dirs: list[Path]) -> dict:
    """Per car and seat results, their maxima over the cars (with the car, and seat, they come
    from) and the drawbars' extreme forces from the full-rate rows."""
    out = {}
    for k, r in enumerate(per_car, start=1):
        out[f"max_F_pivot_car{k}_N"] = r["max_F_pivot_N"]
        out[f"max_T_pivot_car{k}_Nm"] = r["max_T_pivot_Nm"]
        out[f"max_utilisation_car{k}"] = r["max_utilisation"]
        for j in range(1, SEATS + 1):
            out[f"u_car{k}_seat{j}"] = r[f"u_seat{j}"]
            out[f"criterion_car{k}_seat{j}"] = r[f"criterion_seat{j}"]
    kF = max(range(len(per_car)), key=lambda k: per_car[k]["max_F_pivot_N"])
    kT = max(range(len(per_car)), key=lambda k: per_car[k]["max_T_pivot_Nm"])
    out.update(max_F_pivot_N=per_car[kF]["max_F_pivot_N"], max_F_pivot_car=kF + 1,
               max_T_pivot_Nm=per_car[kT]["max_T_pivot_Nm"], max_T_pivot_car=kT + 1)
    for a in ("Fx", "Fy", "Fz"):
        out[f"max_pivot_{a}"] = max(r[f"max_pivot_{a}"] for r in per_car)
        out[f"min_pivot_{a}"] = min(r[f"min_pivot_{a}"] for r in per_car)
    out["n_samples"] = sum(r["n_samples"] for r in per_car)
    out["en13814_passed"] = all(r["en13814_passed"] for r in per_car)
    # per seat: the worst over the cars (the single car's columns), and the car it comes from
    worst, gov = -math.inf, (None, None)
    for j in range(1, SEATS + 1):
        u = [(r[f"u_seat{j}"], k + 1) for k, r in enumerate(per_car) if np.isfinite(r[f"u_seat{j}"])]
        best = max(u) if u else (math.nan, None)
        out[f"u_seat{j}"] = float(best[0])
        out[f"car_seat{j}"] = best[1] or 0
        out[f"criterion_seat{j}"] = per_car[best[1] - 1][f"criterion_seat{j}"] if best[1] else ""
        if u and best[0] > worst:
            worst, gov = best[0], (best[1], j)
    out["max_utilisation"] = worst if worst > -math.inf else math.nan
    out["governing_car"], out["governing_seat"] = gov[0] or 0, gov[1] or 0
    out.update(_drawbars(dirs))
    return out


def _drawbars(dirs: list[Path]) -> dict:
    """Largest drawbar tension and compression over the couplings (the axial force: the beam-x
    component of the force ON car k's beam at its rear coupling point, negative = tension, as
    sim.train_run's summary), the coupling (1 = between cars 1 and 2) and the largest |F|."""
    import pyarrow.parquet as pq

    best = {"max_drawbar_tension_N": (0.0, 0), "max_drawbar_compression_N": (0.0, 0), "max_F_coupling_N": (0.0, 0)}
    for k, d in enumerate(dirs[:-1], start=1):
        t = pq.read_table(d / "timeseries.parquet", columns=[f"coupling_rear_F{a}" for a in "xyz"])
        fx, fy, fz = (t.column(f"coupling_rear_F{a}").to_numpy() for a in "xyz")
        for name, v in (("max_drawbar_tension_N", max(-float(fx.min()), 0.0)),
                        ("max_drawbar_compression_N", max(float(fx.max()), 0.0)),
                        ("max_F_coupling_N", float(np.sqrt(fx * fx + fy * fy + fz * fz).max()))):
            if v > best[name][0] or best[name][1] == 0:
                best[name] = (v, k)
    out = {}
    for name, (v, k) in best.items():
        out[name] = v
        out[name.replace("_N", "_coupling")] = k
    return out


def _same_columns(parts: list[dict]) -> dict[str, np.ndarray]:
    """The cars' samples as one table: a car without a coupling (the lead car's front, the last
    car's rear) has zero force there (no drawbar), so every car's rows carry every column."""
    names = list(dict.fromkeys(k for p in parts for k in p))
    out = {}
    for k in names:
        out[k] = np.concatenate([p[k] if k in p else np.zeros(p["t"].size) for p in parts])
    return out


def _ride_headlines(s: dict) -> dict:
    return {"duration_s": s["duration_s"], "completed_cycle": s["completed_cycle"], "v_max_mps": s["v_max_mps"],
            "mass_kg": s["mass_kg"], "spin_inertia_kgm2": s["spin_inertia_kgm2"],
            "final_gondola_angle_rad": s["final_gondola_angle_rad"], "max_follower_drift_m": s["max_follower_drift_m"],
            "W_drag_J": s["work_J"]["drag"], "W_friction_J": s["work_J"]["rolling"] + s["work_J"]["bearing"]}


def _loads(run_dir: Path, veh, case: int, dt: float) -> tuple[dict, dict]:
    """Load samples every dt (thesis §3.1) and the full-rate pivot maxima."""
    ride = read_ride(run_dir / "timeseries.parquet")
    samples = sample_ride(ride, dt, veh.bodies["beam"].mass)
    samples["config"] = np.full(samples["t"].size, float(case))    # the loadcase names its case
    samples.update(_coupling_samples(run_dir / "timeseries.parquet", ride, dt, samples))
    c = ride.columns
    F = np.sqrt(c["pivot_Fx"] ** 2 + c["pivot_Fy"] ** 2 + c["pivot_Fz"] ** 2)
    T = np.sqrt(c["pivot_Tx"] ** 2 + c["pivot_Ty"] ** 2 + c["pivot_Tz"] ** 2)
    head = {"max_F_pivot_N": float(F.max()), "max_T_pivot_Nm": float(T.max()),
            **{f"max_{k}": float(c[k].max()) for k in ("pivot_Fx", "pivot_Fy", "pivot_Fz")},
            **{f"min_{k}": float(c[k].min()) for k in ("pivot_Fx", "pivot_Fy", "pivot_Fz")},
            "n_samples": int(samples["t"].size)}
    return samples, head


#: the loadcase columns of a train car's coupling forces (docs/interfaces.md, "Loadcase files")
COUPLING_SAMPLES = {f"coupling_{c}_F{a}": f"Fc_{c}_{a}" for c in ("front", "rear") for a in "xyz"}


def _coupling_samples(path: Path, ride, dt: float, samples: dict) -> dict:
    """A train car's drawbar forces at the sample times as ``Fc_<front|rear>_<axis>`` (force ON
    the beam at the coupling point, beam frame), with the loads stage's own interpolation.
    The sampling of loads/ carries them itself once it knows the coupling columns (branch
    train_fem); until then it drops unknown columns and the sweep adds them here. None for a
    single car (no coupling columns: its samples unchanged)."""
    import pyarrow.parquet as pq

    names = [c for c in pq.read_schema(path).names if c in COUPLING_SAMPLES
             and COUPLING_SAMPLES[c] not in samples]
    if not names:
        return {}
    tab = pq.read_table(path, columns=names)
    v = np.column_stack([tab.column(c).to_numpy().astype(float) for c in names])
    t = ride.columns["t"]
    vs = sampling._interp_rows(t, sampling.sample_times(t, dt, path), v)
    return {COUPLING_SAMPLES[c]: vs[:, i] for i, c in enumerate(names)}


def _assessment(run_dir: Path, limits) -> dict:
    """EN 13814 per seat (App. I): worst utilisation and its criterion; NaN for empty seats."""
    res = assess_ride(read_accel_ride(run_dir), limits)
    out = {"en13814_passed": bool(res.passed)}
    worst = -math.inf
    for k in range(1, SEATS + 1):
        p = res.passengers.get(f"pmp{k}")
        w = p.summary()["worst"] if p is not None else None
        out[f"u_seat{k}"] = float(w["value"]) if w else math.nan
        out[f"criterion_seat{k}"] = w["criterion"] if w else ""
        if w:
            worst = max(worst, float(w["value"]))
    out["max_utilisation"] = worst if worst > -math.inf else math.nan
    return out
