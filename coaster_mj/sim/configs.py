"""Rides of several occupancy configurations into one results directory: each configuration
written atomically (:func:`simulate_config`), in a process pool when several
(:func:`simulate_configs`), with the run's summary.json last."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import time
from pathlib import Path

from coaster_mj.contract import config_key
from coaster_mj.io.hashing import file_hash, tree_hash
from coaster_mj.io.outputs import atomic_output_dir, claim_output_dir
from coaster_mj.sim.contact_loop import irregularity_file, ride_irregularity
from coaster_mj.sim.flex_ride import reduced_beam_of
from coaster_mj.sim.metrics import gravity_run_energy, ride_metrics
from coaster_mj.sim.options import RideOptions, RideParams, load_ride_params
from coaster_mj.sim.progress import RideProgress
from coaster_mj.sim.results import read_timeseries
from coaster_mj.sim.run import default_start, ride_pool, run_ride
from coaster_mj.sim.summary import RideConfig, RideConfigSummary, RideSummary
from coaster_mj.sim.validate import check_ride_settings
from coaster_mj.track import load_track
from coaster_mj.vehicle.definition import load_vehicle


def track_files(track_path: str | Path) -> list[Path]:
    """The files a track is read from (for its hash): track.csv and sections.toml if present."""
    p = Path(track_path)
    csv = p / "track.csv" if p.is_dir() else p
    files = [csv]
    if (csv.parent / "sections.toml").is_file():
        files.append(csv.parent / "sections.toml")
    return files


def input_hashes(vehicle_hash: str, track_hash: str, params: RideParams, extra=()) -> dict[str, str]:
    """The ride's input hashes: vehicle, track, the three parameter files (and ``extra`` files:
    a compliant vehicle's irregularity, :func:`ride_inputs`)."""
    return {"vehicle": vehicle_hash, "track": track_hash, **{n: file_hash(p) for n, p in params.files.items()},
            **{p.name: file_hash(p) for p in extra}}


def ride_inputs(veh) -> list:
    """Files of the ride beyond the track and the vehicle: a compliant vehicle's irregularity file."""
    path = irregularity_file(veh)
    return [path] if path is not None else []


def simulate_config(track_path, vehicle_path, config: int, out_dir, dt_out: float = 0.01,
                    progress=None, params_dirs=(), friction: bool = True, drag: bool = True,
                    timestep: float | None = None, owned: bool = False, reduced_beam=None) -> RideConfig:
    """One configuration into ``out_dir`` (atomically): parquet, model.xml, summary.json;
    ``owned``: inside a directory the caller has claimed; ``reduced_beam``: a flexible vehicle's."""
    veh = load_vehicle(vehicle_path)
    veh.occupied(config)                    # unknown configuration: one clear error
    track = load_track(track_path)
    params = load_ride_params([Path(vehicle_path).parent, *params_dirs])
    check_ride_settings(params, veh, timestep)          # the cross-field rules (sim/validate.py)
    thash = tree_hash(track_files(track_path))
    with atomic_output_dir(out_dir, "simulate", [track_path, vehicle_path], owned=owned) as tmp:
        summary = run_ride(veh, track, config, params, tmp,
                           RideOptions(dt_out=dt_out, progress=progress, friction=friction, drag=drag,
                                       timestep=timestep, reduced_beam=reduced_beam),
                           track_hash=thash)
        table, _, _ = read_timeseries(tmp / "timeseries.parquet")
        summary.update(ride_metrics(table, track.sections))
        summary["energy_gravity_run"] = gravity_run_energy(table)
        summary.update(vehicle_hash=veh.sha256, track_hash=thash, rows=table.num_rows,
                       track=str(track_path), vehicle=str(vehicle_path))
        inputs = input_hashes(veh.sha256, thash, params, ride_inputs(veh))
        RideConfigSummary.from_dict({**summary, "input_hashes": inputs}, str(tmp)).write(tmp)
    return RideConfig.from_dict(summary, f"config_{config}")


def warm_up(vehicle, track, config: int, params: RideParams, reduced_beam=None) -> None:
    """A few steps of the ride: the kernels compiled (or loaded) here, inherited by forked workers."""
    run_ride(vehicle, track, config, params, None, RideOptions(reduced_beam=reduced_beam), t_end=0.02)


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
                     drag: bool = True, timestep: float | None = None, reduced_beam=None) -> RideSummary:
    """The given configurations (in parallel processes when several) into out_dir/config_N,
    atomically as a whole (a failed run leaves the previous result), ``summary.json`` last."""
    claim_output_dir(out_dir, "simulate", [track_path, vehicle_path])   # before any work
    # validate everything once here, so bad input is one clear message before any process starts
    veh = load_vehicle(vehicle_path)
    for c in configs:
        veh.occupied(c)
    track = load_track(track_path)
    default_start(veh, track)
    ride_irregularity(veh, track.length)                # a compliant car's rails: one clear error
    params = load_ride_params([Path(vehicle_path).parent])
    check_ride_settings(params, veh, timestep)          # the cross-field rules (sim/validate.py)
    if veh.beam_model.flexible:                         # its reduced beam, before any process starts
        reduced_beam = reduced_beam_of(veh, reduced_beam)
    with atomic_output_dir(out_dir, "simulate", [track_path, vehicle_path]) as work:
        wall0 = time.perf_counter()
        n_workers = min(len(configs), workers or len(configs), max(os.cpu_count() or 1, 1) * 2)
        results = {}
        physics = {"friction": friction, "drag": drag, "timestep": timestep, "reduced_beam": reduced_beam}
        bar = RideProgress(configs, track.length) if progress else None
        try:
            if len(configs) == 1 or n_workers == 1:
                for c in configs:
                    cb = (lambda t, s, c=c: bar.update(c, t, s)) if bar else None
                    results[c] = simulate_config(track_path, vehicle_path, c, work / f"config_{c}", dt_out,
                                                 cb, owned=True, **physics)
                    if bar:
                        bar.finish(c)
            else:
                warm_up(veh, track, configs[0], params, reduced_beam)
                ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
                with ctx.Manager() as manager, ride_pool(n_workers) as pool:
                    queue = manager.Queue() if bar else None
                    pending = {pool.submit(_worker, (track_path, vehicle_path, c, work / f"config_{c}",
                                                     dt_out, queue, physics)) for c in configs}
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
        inputs = input_hashes(veh.sha256, tree_hash(track_files(track_path)), params, ride_inputs(veh))
        top = RideSummary(configurations={config_key(c): results[c] for c in sorted(results)},
                          completed_all=all(r.completed_cycle for r in results.values()),
                          track=str(track_path), vehicle=str(vehicle_path), friction=friction, drag=drag,
                          dt_s=timestep or veh.constraints.timestep, wall_s=wall, input_hashes=inputs)
        top.write(work)
        return top
