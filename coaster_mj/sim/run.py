"""One ride: a configuration's full cycle on the MuJoCo car, written to its results files
(timeseries.parquet, bodies.parquet, model.xml) with its summary values."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import mujoco

from coaster_mj.errors import CoasterError
from coaster_mj.sim import flex_ride
from coaster_mj.sim.contact_loop import attach_ride
from coaster_mj.sim.control import RideController
from coaster_mj.sim.engine import Simulation, StepLoop
from coaster_mj.sim.forces import RideCar, slider_joints
from coaster_mj.sim.options import RideOptions, RideParams
from coaster_mj.sim.results import TimeseriesWriter, ride_columns
from coaster_mj.sim.ride_kernels import circular_mean_s
from coaster_mj.sim.wheels import wheel_set

START_MARGIN = 0.5      # m: the rearmost follower starts this far into station_exit (clear of s = 0)
STOP_GRACE_S = 2.0      # s: a worker asked to stop (SIGTERM) that has not ended by then is killed
PR_SET_PDEATHSIG = 1    # prctl(2) option: the signal a process receives when its parent dies (Linux)


def _die_with_parent(parent: int) -> None:
    """Process-pool initializer: a ride worker ignores SIGINT (:func:`ride_pool` stops it), takes
    SIGTERM's default and ends with its parent (``PR_SET_PDEATHSIG`` on Linux, else a watcher)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    armed = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if not armed:
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)
        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:       # the parent died before the guard was set
        os._exit(1)


def _stop_workers(pool: cf.ProcessPoolExecutor) -> None:
    """End the pool's worker processes now (SIGTERM, SIGKILL after STOP_GRACE_S):
    ``ProcessPoolExecutor.shutdown`` cannot cancel running tasks (a whole ride)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs:
        p.join(max(deadline - time.monotonic(), 0.0))
        if p.is_alive():
            with contextlib.suppress(Exception):
                p.kill()
            p.join(1.0)
    pool.shutdown(wait=False, cancel_futures=True)


@contextlib.contextmanager
def ride_pool(n_workers: int) -> Iterator[cf.ProcessPoolExecutor]:
    """A process pool of ride workers (forked where possible: the compiled kernels are inherited)
    that never outlives the block: on any exception (Ctrl-C, SIGTERM) its workers stop at once."""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    pool = cf.ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_die_with_parent, initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)


def body_pose_units(model, ids) -> dict:
    """Columns of bodies.parquet: t, then per body <name>_{x,y,z} [m] and <name>_{qw,qx,qy,qz}:
    the world pose (xpos / xquat) of each moving body's frame at the rows, for the replay."""
    cols = {"t": "s"}
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(b)) for b in ids]
    for n in names:
        cols.update({f"{n}_x": "m", f"{n}_y": "m", f"{n}_z": "m"})
    for n in names:
        cols.update({f"{n}_qw": "-", f"{n}_qx": "-", f"{n}_qy": "-", f"{n}_qz": "-"})
    return cols


def default_start(vehicle, track) -> float:
    """Start s of the beam's reference point: the rearmost follower START_MARGIN into station_exit."""
    rear = -min(f.point[0] for f in vehicle.followers())
    for sec in track.sections or []:
        if sec.type == "station_exit":
            return float(sec.s_start) + rear + START_MARGIN
    raise CoasterError(f"{track.source}: sections.toml has no station_exit section: the ride cycle needs one")


def ride_simulation(vehicle, track, config: int, options: RideOptions, **train) -> tuple[Simulation, float]:
    """(the Simulation of a ride, its start s): the car (a train: ``train``, the Simulation's
    ``built``, ``car_vehicles``, ``pitch``) placed at ``options.s0``, else :func:`default_start`."""
    if not track.sections:
        raise CoasterError(f"{track.source}: no sections: the ride cycle needs sections.toml beside the "
                           "track")
    s0 = default_start(vehicle, track) if options.s0 is None else float(options.s0)
    cp = vehicle.constraints
    sim = Simulation(vehicle, track, config, s0=s0, v0=options.v0, spin=options.spin0, loads_every=0,
                     timestep=options.timestep or cp.timestep,
                     reanchor_every=options.reanchor_every or cp.reanchor_every, **train)
    return sim, s0


def ride_car(sim, params: RideParams, options: RideOptions, car: int, s_start: float, out_dir: Path | None,
             meta: dict, extra_units=None, couplings=()) -> tuple[RideCar, list]:
    """Car ``car`` (0-based) of a ride: its controller, its writers (``out_dir`` None: none) of
    timeseries.parquet (with ``extra_units``), bodies.parquet and a flexible beam's
    elastic.parquet, and its RideCar. Returns (the RideCar, its writers)."""
    vehicle, ix, track = sim.car_vehicles[car], sim.cars[car], sim.track
    mass = float(sim.model.body_subtreemass[ix.body["beam"]])
    ctl = RideController(track.sections, track.length, s_start, mass, vehicle.spin_inertia(sim.config),
                         params.control, moving_start=options.v0 > 0 or car > 0)
    if options.spin0:      # hold the gondola at its start angle (not the nearest full turn) until release
        ctl.hold_angle(float(options.spin0))
    writer = None
    if out_dir is not None:
        units = ride_columns(wheel_set().names, ix.passengers, slider_joints(vehicle)) | (extra_units or {})
        writer = TimeseriesWriter(out_dir / "timeseries.parquet", units, meta)
    cb = RideCar(sim, params, options, ctl, writer, s_start, car=car)
    if out_dir is not None:
        cut = len(ix.prefix)          # a train car's bodies by their own names
        poses = {k[cut:] if k != "t" else k: u for k, u in body_pose_units(sim.model, cb.pose_ids).items()}
        cb.body_writer = TimeseriesWriter(out_dir / "bodies.parquet", poses, meta)
    elastic = flex_ride.attach(sim, cb, vehicle, options, out_dir, meta if out_dir is not None else {},
                               couplings)
    return cb, [w for w in (writer, cb.body_writer, elastic) if w is not None]


def run_ride(vehicle, track, config: int, params: RideParams, out_dir: str | Path | None,
             options: RideOptions | None = None, t_end: float | None = None, track_hash: str = "",
             timing: dict | None = None) -> dict:
    """Simulate one configuration's full cycle; write timeseries.parquet + model.xml into out_dir.
    Returns the summary dict (without hashes). ``t_end`` stops early (the cycle is then not
    completed); ``timing`` receives the stepping's ``wall_s`` and ``cpu_s``."""
    options = options or RideOptions()
    sim, s0 = ride_simulation(vehicle, track, config, options)
    if vehicle.contact.model == "compliant":       # the rail rows off, the wheels' contact on (contact_loop)
        attach_ride(sim, vehicle, params.friction, options.irregularity, options.contact)
    s_start = float(circular_mean_s(sim.anchors.s, track.length, track.closed, sim.s_offset))
    meta = {"config": config, "vehicle_hash": vehicle.sha256, "track_hash": track_hash,
            "dt_out": options.dt_out}
    if out_dir is not None:
        out_dir = Path(out_dir)
        # the full model (geoms, rails, light, ground, keyframe `start` at s0) that loads stand-alone
        # and that the replay draws; the simulation itself runs its geom-free model, unchanged
        (out_dir / "model.xml").write_text(sim.model_xml(s0))
    cb, writers = ride_car(sim, params, options, 0, s_start, out_dir, meta)
    wall = step_ride(sim, [cb], writers, options, params, t_end, timing)
    return ride_summary(sim, track, config, cb, wall, options, cb.done)


def step_ride(sim, cbs: list, writers: list, options: RideOptions, params: RideParams, t_end: float | None,
              timing: dict | None) -> float:
    """Step the ride of the cars ``cbs`` (lead car first) with ``options``' callbacks until it is
    done or t_end (else [ride] t_max; not done by then: a CoasterError), the writers closed
    whatever happens. Returns the wall seconds of the stepping."""
    for fn in options.callbacks:
        sim.add_callback(fn)
    if options.compiled_callback is not None:
        sim.add_compiled_callback(*options.compiled_callback)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    t_stop = params.control.ride.t_max if t_end is None else t_end
    try:
        StepLoop(sim, cbs, options.progress).advance(max(int(round((t_stop - sim.t) / sim.dt)), 0))
    finally:
        for w in writers:
            w.close()
    wall = time.perf_counter() - wall0
    if timing is not None:
        timing.update(wall_s=wall, cpu_s=time.process_time() - cpu0)
    if t_end is None and not all(cb.done for cb in cbs):
        ride, car = ("the ride", "the car") if len(sim.cars) == 1 else ("the train's ride", "the lead car")
        raise CoasterError(f"{ride} did not end within t_max = {t_stop:g} s "
                           f"({params.files.get('control.toml', 'control.toml')} [ride]): "
                           f"{car} is at s = {sim.s:.2f} m, v = {sim.v:.3f} m/s")
    return wall


def ride_summary(sim, track, config: int, cb, wall: float, options: RideOptions, done: bool) -> dict:
    """One car's summary values of a ride (RideCar ``cb``; ``done``: the ride ended)."""
    st = cb.stats
    s_final = cb.s_final()
    ix = cb.index
    th = float(sim.data.qpos[ix.joint_qpos["pivot"]])
    return {
        "config": config,
        "occupied_seats": list(ix.passengers),
        "completed_cycle": bool(done),
        "duration_s": sim.t,
        "track_length_m": track.length,
        "start_s_m": cb.s_start,
        "final_s_m": s_final % track.length if track.closed else s_final,
        "stop_offset_m": s_final - track.length - cb.s_start if done else None,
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
        "spin_inertia_kgm2": cb.vehicle.spin_inertia(config),
        "work_J": cb.W,
        "wall_s": wall,
        "real_time_factor": sim.t / wall if wall > 0 else None,
        "steps": sim.steps,
        "dt_s": sim.dt,
        "reanchor_every": sim.reanchor_every,
        "dt_out_s": options.dt_out,
    }
