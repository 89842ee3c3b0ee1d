"""One operating case as one task: the ride, its EN 13814 assessment and its load samples.

The factors (SPEC §12, every value a sweep input, none a design value) enter the models as
physical inputs, the rest of the chain is the one the four thesis configurations run through:

- occupancy pattern ``1100`` -> the seats occupied (character k = seat k, Fig. 2.15);
- passenger masses -> the passenger bodies of the generated model (inertia scaled with mass);
- friction multipliers -> the rolling resistance (eq. 2.3-2.4) and bearing moments (App. F)
  per wheel type and of the pivot bearing;
- wind -> the drag on the air-relative velocity (eq. 2.6, sim/ride.py);
- chain speed, brake deceleration -> the targets of the lift and brake sections (SPEC §5);
- release angle -> the gondola's start angle, held on the lift, released at the gravity run.

A ride that fails physically (the car stalls on the lift, the simulation goes unstable) is a
result, ``status = "failed"`` with the reason, not an error of the sweep.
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
from coaster_mj.io import file_hash, tree_hash
from coaster_mj.loads.sampling import read_ride, sample_ride
from coaster_mj.sim.ride import RideOptions, load_ride_params, run_ride, track_files
from coaster_mj.sweep.spec import SEATS, WHEEL_TYPES, SweepSpec
from coaster_mj.track import load_track
from coaster_mj.vehicle.definition import load_vehicle

#: packages whose code decides a case's result (their sources enter the case key)
CODE_PARTS = ("track", "vehicle", "sim", "accel", "loads")
CODE_FILES = ("io.py", "jit.py", "errors.py", "sweep/case.py")


def code_hash() -> str:
    """SHA-256 over the sources that compute a case (a code change invalidates old results)."""
    root = Path(coaster_mj.__file__).resolve().parent
    files = sorted(p for part in CODE_PARTS for p in (root / part).rglob("*.py"))
    files += [root / f for f in CODE_FILES]
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def input_files(spec: SweepSpec) -> dict[str, list[Path]]:
    """Every file a case reads, by name: the track's files, the vehicle, the three ride
    parameter files (``[sweep] models``, else beside the vehicle, else shipped:
    sim.ride.load_ride_params), the EN 13814 limits (:func:`limits_file`)."""
    params = load_ride_params(_param_dirs(spec))
    return {"track": track_files(spec.track), "vehicle": [spec.vehicle],
            **{name: [p] for name, p in params.files.items()},
            "limits": [limits_file(spec)]}


def limits_file(spec: SweepSpec) -> Path:
    """The EN 13814 limits of the cases: ``[sweep] limits``, else ``limits/en13814_base_case.toml``
    in the ``[sweep] models`` directory or beside the vehicle (the rule of the ride parameter
    files, and of the pipeline's accel stage), else the shipped file."""
    if spec.limits is not None:
        return spec.limits
    rel = Path("limits") / "en13814_base_case.toml"
    return next((d / rel for d in _param_dirs(spec) if (d / rel).is_file()), DEFAULT_LIMITS)


def input_hashes(spec: SweepSpec) -> dict:
    """Hashes of every file a case reads (:func:`input_files`)."""
    files = input_files(spec)
    return {name: tree_hash(ps) if name == "track" else file_hash(ps[0]) for name, ps in files.items()}


def _param_dirs(spec: SweepSpec) -> list[Path]:
    return [d for d in (spec.models, spec.vehicle.parent) if d is not None]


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
    """Base models, read once per worker process."""
    return (load_track(track), load_vehicle(vehicle), load_ride_params(list(param_dirs)),
            load_limits(limits or DEFAULT_LIMITS))


def seats_of(pattern: str) -> tuple[int, ...]:
    return tuple(k + 1 for k, c in enumerate(pattern) if c == "1")


def case_vehicle(veh, factors: dict):
    """The vehicle with the case's occupancy (as configuration 1) and passenger masses."""
    pattern = factors.get("occupancy")
    seats = seats_of(pattern) if pattern is not None else veh.occupied(1)
    masses = {}
    if "passenger_mass" in factors:
        masses = {k: float(factors["passenger_mass"]) for k in range(1, SEATS + 1)}
    for k in range(1, SEATS + 1):
        if f"mass_seat{k}" in factors:
            masses[k] = float(factors[f"mass_seat{k}"])
    return dataclasses.replace(veh, occupancy={1: seats}, seat_mass=masses)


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


def case_options(factors: dict, task_settings: dict):
    """RideOptions of the case: wind, friction multipliers, release angle, output settings."""
    roll = {t: float(factors.get(f"rolling_friction_{t}", factors.get("rolling_friction", 1.0))) for t in WHEEL_TYPES}
    brg = {t: float(factors.get(f"bearing_friction_{t}", factors.get("bearing_friction", 1.0)))
           for t in (*WHEEL_TYPES, "pivot")}
    return RideOptions(dt_out=task_settings["dt_out"], timestep=task_settings["timestep"],
                       wind=tuple(float(factors.get(f"wind_{a}", 0.0)) for a in "xyz"),
                       head_wind=float(factors.get("head_wind", 0.0)),
                       rolling_scale={k: v for k, v in roll.items() if v != 1.0},
                       bearing_scale={k: v for k, v in brg.items() if v != 1.0},
                       spin0=float(factors.get("release_angle", 0.0)))


# --------------------------------------------------------------------------------------------
# the task
# --------------------------------------------------------------------------------------------

def run_case(task: dict) -> dict:
    """One case: ``task`` = {"case", "key", "factors", "settings"}. Returns {"row", "samples"}
    (samples None for a failed case). Physical failures are caught and reported."""
    st = task["settings"]
    track, veh, params, limits = _base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])
    f = task["factors"]
    row = {"case": task["case"], "key": task["key"], "status": "ok", "reason": ""}
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coaster_case_") as tmp:
        try:
            v = case_vehicle(veh, f)
            summary = run_ride(v, case_track(track, f), 1, params, tmp, case_options(f, st), t_end=st["t_end"])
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
    c = ride.columns
    F = np.sqrt(c["pivot_Fx"] ** 2 + c["pivot_Fy"] ** 2 + c["pivot_Fz"] ** 2)
    T = np.sqrt(c["pivot_Tx"] ** 2 + c["pivot_Ty"] ** 2 + c["pivot_Tz"] ** 2)
    head = {"max_F_pivot_N": float(F.max()), "max_T_pivot_Nm": float(T.max()),
            **{f"max_{k}": float(c[k].max()) for k in ("pivot_Fx", "pivot_Fy", "pivot_Fz")},
            **{f"min_{k}": float(c[k].min()) for k in ("pivot_Fx", "pivot_Fy", "pivot_Fz")},
            "n_samples": int(samples["t"].size)}
    return samples, head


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
