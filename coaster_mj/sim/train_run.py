"""A train's ride (thesis §5): N coupled cars through the full cycle in one MuJoCo model, each
with its own friction, drag, gondola and controller (RideCar); the drawbars are distance rows,
their forces ``coupling_{front,rear}_F*`` (beam frame). ``out_dir/car_K`` is a single-car ride
directory (docs/interfaces.md, "Train ride"); ``E_mech`` / ``E_kin`` are the train's, ``W_*`` each car's.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from coaster_mj.contract import Record, Summary, config_key, optional
from coaster_mj.errors import CoasterError
from coaster_mj.io.hashing import tree_hash
from coaster_mj.io.outputs import atomic_output_dir, claim_output_dir
from coaster_mj.sim.configs import input_hashes, track_files
from coaster_mj.sim.engine import beam_offset
from coaster_mj.sim.metrics import ride_metrics
from coaster_mj.sim.options import RideOptions, RideParams, load_ride_params
from coaster_mj.sim.results import read_timeseries
from coaster_mj.sim.ride_kernels import circular_mean_s
from coaster_mj.sim.ride_loop import FOLLOWERS_PER_CAR
from coaster_mj.sim.run import default_start, ride_car, ride_pool, ride_simulation, ride_summary, step_ride
from coaster_mj.sim.summary import RideConfig, RideConfigSummary, RideSummary
from coaster_mj.sim.validate import check_ride_settings
from coaster_mj.track import load_track
from coaster_mj.vehicle.mjcf import build_train_model
from coaster_mj.vehicle.model_file import model_xml
from coaster_mj.vehicle.train import Train, load_train

STATION = ("station_exit", "station_entry")    # where a train's cars may stand at the start
COUPLING_UNITS = {f"coupling_{end}_F{a}": "N" for end in ("front", "rear") for a in "xyz"}


def coupling_columns(train: Train, car: int) -> dict[str, str]:
    """The coupling columns of car ``car`` (1-based): front unless it leads, rear unless last."""
    ends = [e for e, p in train.couplings(car).items() if p is not None]
    return {c: u for c, u in COUPLING_UNITS.items() if c.split("_")[1] in ends}


def _check_start(track, sim, vehicles) -> list[float]:
    """Each car's start s (beam CoM); every car must stand in the station (exit or entry)."""
    out = []
    for c, v in enumerate(vehicles):
        fs = sim.anchors.s[FOLLOWERS_PER_CAR * c:FOLLOWERS_PER_CAR * (c + 1)]
        s = float(circular_mean_s(fs, track.length, track.closed, beam_offset(v)))
        sec = next((x for x in track.sections if x.s_start <= s % track.length < x.s_end), track.sections[-1])
        if sec.type not in STATION:
            raise CoasterError(f"{track.source}: car {c + 1} of the train starts at s = {s % track.length:.2f} m in a "
                               f"{sec.type!r} section; the station (station_exit + station_entry) must hold the whole "
                               "train: lengthen station_entry in sections.toml (e.g. tracks/spinner_train)")
        out.append(s)
    return out


def run_train_ride(train: Train, track, config: int, params: RideParams, out_dir: str | Path | None,
                   options: RideOptions | None = None, t_end: float | None = None, track_hash: str = "",
                   timing: dict | None = None) -> tuple[list[dict], dict]:
    """One train configuration's full cycle; each car's files into ``out_dir/car_K``.

    Returns (per-car summary dicts as :func:`coaster_mj.sim.run.run_ride`'s, the train's dict)."""
    options = options or RideOptions()
    cars = train.cars()
    # the lead car starts as a single car does; the cars behind it stand in station_entry
    built = build_train_model(train, track, config, visual=False)
    sim, s0 = ride_simulation(cars[0], track, config, options, built=built, car_vehicles=cars,
                              pitch=train.pitch)
    starts = _check_start(track, sim, cars)
    # a car standing behind the lap's end of a closed track (in station_entry) starts one lap
    # back: its s runs from just below 0 to its stop, as the lead car's (not from L - 3 m to 2 L)
    laps = [-1 if c > 0 and track.closed and starts[c] > starts[0] else 0 for c in range(len(cars))]
    starts = [s + k * track.length for s, k in zip(starts, laps, strict=True)]
    cbs, writers = [], []
    for c, v in enumerate(cars):
        d = meta = None
        if out_dir is not None:
            d = Path(out_dir) / f"car_{c + 1}"
            d.mkdir(parents=True, exist_ok=True)
            ref = s0 - c * train.pitch                 # the car's reference point (place_train)
            (d / "model.xml").write_text(model_xml(v, track, config, ref % track.length if track.closed else ref))
            meta = {"config": config, "vehicle_hash": train.sha256, "track_hash": track_hash,
                    "dt_out": options.dt_out, "car": c + 1, "n_cars": train.n_cars}
        cb, ws = ride_car(sim, params, options, c, starts[c], d, meta, coupling_columns(train, c + 1),
                          [e for e, pt in train.couplings(c + 1).items() if pt is not None])
        cb.laps = laps[c]
        cbs.append(cb)
        writers += ws
    wall = step_ride(sim, cbs, writers, options, params, t_end, timing)
    done = all(cb.done for cb in cbs)
    per_car = [{**ride_summary(sim, track, config, cb, wall, options, done),
                "train": {"car": c + 1, "n_cars": train.n_cars, "pattern": train.configurations[config]},
                "coupling_points_m": train.couplings(c + 1)} for c, cb in enumerate(cbs)]
    W = {k: sum(s["work_J"][k] for s in per_car) for k in per_car[0]["work_J"]}
    top = {"config": config, "pattern": train.configurations[config], "completed_cycle": done,
           "duration_s": sim.t, "wall_s": wall, "real_time_factor": sim.t / wall if wall > 0 else None,
           "steps": sim.steps, "dof": int(sim.model.nv), "constraint_rows": int(sim.n_rows),
           "mass_kg": float(sum(s["mass_kg"] for s in per_car)), "work_J": W}
    return per_car, top


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrainConfig(Record):
    """One train configuration's ride: the train's figures (the cars' are in car_K/)."""

    config: int
    pattern: str
    completed_cycle: bool
    duration_s: float
    wall_s: float
    real_time_factor: float | None
    steps: int
    dof: int
    constraint_rows: int
    mass_kg: float
    work_J: dict[str, float]  # noqa: N815
    energy_balance: dict[str, Any] | None = optional()
    coupling_force_N: dict[str, Any] | None = optional()


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrainRideSummary(Summary):
    """``summary.json`` of a train's ride run: the train, its configurations, its cars' directories."""

    STAGE: ClassVar[str] = "ride"
    n_cars: int
    car_dirs: list[str]
    pitch_m: float
    drawbar_length_m: float
    configurations: dict[str, TrainConfig]
    completed_all: bool
    track: str
    vehicle: str
    friction: bool
    drag: bool
    dt_s: float
    wall_s: float


def _train_metrics(car_dirs: list[Path], config: int) -> dict:
    """The train's energy balance over the whole ride (E(end) - E(0) against the cars' summed
    work) and each drawbar's extreme axial forces, from the written rows."""
    tabs = [read_timeseries(d / config_key(config) / "timeseries.parquet")[0] for d in car_dirs]
    e = tabs[0].column("E_mech").to_numpy()
    w = sum(sum(t.column(f"W_{k}").to_numpy() for k in ("rolling", "bearing", "drag", "control")) for t in tabs)
    dE, dW = float(e[-1] - e[0]), float(w[-1] - w[0])
    bal = {"delta_E_J": dE, "work_nonconservative_J": dW,
           "mismatch_rel_of_max_kinetic": abs(dE - dW) / max(float(np.max(tabs[0].column("E_kin").to_numpy())), 1e-9)}
    forces = {}
    for k, t in enumerate(tabs[:-1]):     # car k's rear point: its beam x component is the axial force
        fx = t.column("coupling_rear_Fx").to_numpy()
        forces[f"coupling_{k + 1}"] = {"max_tension_N": float(max(-fx.min(), 0.0)),
                                       "max_compression_N": float(max(fx.max(), 0.0))}
    return {"energy_balance": bal, "coupling_force_N": forces}


def simulate_train(track_path, train_path, configs, out_dir, dt_out: float = 0.01, progress: bool = True,
                   friction: bool = True, drag: bool = True, timestep: float | None = None,
                   workers: int | None = None) -> TrainRideSummary:
    """Every given train configuration into ``out_dir/car_K/config_N`` (in parallel processes
    when several, at most one per core or ``workers``), each written atomically, summaries last."""
    claim_output_dir(out_dir, "simulate", [track_path, train_path])
    train = load_train(train_path)
    if train.car.contact.model != "rigid":     # contact_loop rides a single car only
        raise CoasterError(f"{train.car.source}: vehicle.contact = {train.car.contact.model!r}: a train rides on "
                           "the rigid rail rows only (a compliant car rides alone: coaster-mj simulate)")
    for c in configs:
        train.seats(c, 1)
    track = load_track(track_path)
    default_start(train.car, track)
    params = load_ride_params([Path(train.car_path).parent])
    check_ride_settings(params, train.car, timestep)   # the cross-field rules (sim/validate.py)
    with atomic_output_dir(out_dir, "simulate", [track_path, train_path]) as work:
        thash = tree_hash(track_files(track_path))
        inputs = input_hashes(train.sha256, thash, params)
        car_dirs = [work / f"car_{k}" for k in range(1, train.n_cars + 1)]
        for d in car_dirs:
            d.mkdir(exist_ok=True)
        wall0 = time.perf_counter()
        per_car = {k: {} for k in range(train.n_cars)}
        tops = {}
        job = dict(track_path=str(track_path), train_path=str(train_path), out_dir=str(work), dt_out=dt_out,
                   friction=friction, drag=drag, timestep=timestep, thash=thash, inputs=inputs,
                   progress=progress)
        n_workers = min(len(configs), workers or len(configs), max(os.cpu_count() or 1, 1))
        if n_workers > 1:
            run_train_ride(train, track, configs[0], params, None, RideOptions(timestep=timestep), t_end=0.02)
            with ride_pool(n_workers) as pool:   # kernels inherited (warm above)
                done = list(pool.map(_train_config, [dict(job, config=c) for c in configs]))
        else:
            done = [_train_config(dict(job, config=c)) for c in configs]
        for c, (cars, top) in zip(configs, done, strict=True):
            staged = work / f".train_{config_key(c)}"
            # move each car's configuration into place (atomic per directory), then the train's figures
            for k, d in enumerate(car_dirs):
                target = d / config_key(c)
                if target.exists():
                    shutil.rmtree(target, ignore_errors=True)
                os.replace(staged / f"car_{k + 1}", target)
                per_car[k][c] = RideConfig.from_dict(cars[k], config_key(c))
            shutil.rmtree(staged, ignore_errors=True)
            top.update(_train_metrics(car_dirs, c))
            tops[c] = TrainConfig.from_dict(top, config_key(c))
        wall = time.perf_counter() - wall0
        common = dict(track=str(track_path), vehicle=str(train_path), friction=friction, drag=drag,
                      dt_s=timestep or train.car.constraints.timestep, wall_s=wall, input_hashes=inputs)
        for k, d in enumerate(car_dirs):
            RideSummary(configurations={config_key(c): per_car[k][c] for c in sorted(per_car[k])},
                        completed_all=all(r.completed_cycle for r in per_car[k].values()), **common).write(d)
        out = TrainRideSummary(n_cars=train.n_cars, car_dirs=[d.name for d in car_dirs], pitch_m=train.pitch,
                               drawbar_length_m=train.drawbar_length,
                               configurations={config_key(c): tops[c] for c in sorted(tops)},
                               completed_all=all(t.completed_cycle for t in tops.values()), **common)
        out.write(work)
        return out


def _train_config(job: dict) -> tuple[list[dict], dict]:
    """A process-pool task: one train configuration into ``out_dir/.train_config_N`` (atomically),
    every car's files and summary.json; returns (per-car summary dicts, the train's dict)."""
    c, out_dir = job["config"], Path(job["out_dir"])
    train, track = load_train(job["train_path"]), load_track(job["track_path"])
    params = load_ride_params([Path(train.car_path).parent])
    prog = _progress(c, track.length) if job["progress"] else None
    with atomic_output_dir(out_dir / f".train_{config_key(c)}", "simulate", [job["track_path"], job["train_path"]],
                           owned=True) as tmp:
        cars, top = run_train_ride(train, track, c, params, tmp,
                                   RideOptions(dt_out=job["dt_out"], progress=prog, friction=job["friction"],
                                               drag=job["drag"], timestep=job["timestep"]), track_hash=job["thash"])
        for k, s in enumerate(cars):
            d = tmp / f"car_{k + 1}"
            table, _, _ = read_timeseries(d / "timeseries.parquet")
            s.update(ride_metrics(table, track.sections))
            s.update(vehicle_hash=train.sha256, track_hash=job["thash"], rows=table.num_rows,
                     track=job["track_path"], vehicle=job["train_path"])
            RideConfigSummary.from_dict({**s, "input_hashes": job["inputs"]}, str(d)).write(d)
    if prog is not None:
        print(f"train configuration {c}: ride complete in {top['wall_s']:.1f} s", flush=True)
    return cars, top


def _progress(config: int, length: float):
    last = [0.0]

    def report(t, s):
        if t - last[0] >= 10.0:
            last[0] = t
            print(f"  train configuration {config}: t = {t:5.1f} s, lead car at s = {s:6.1f} m of {length:.0f}",
                  flush=True)
    return report

