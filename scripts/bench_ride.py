#!/usr/bin/env python3
"""Ride acceptance figures and timings (issues 8, 19), printed beside the targets.

    python scripts/bench_ride.py [--track tracks/spinner] [--out /tmp/bench_ride] [--skip-single] [--skip-all]

0. the ride step against a bare MuJoCo RK4 step on the same model, interleaved in one run
   (best of --repeat): ``mj_step`` of the ride's compiled model (RK4, the car at rest on its
   16 rail rows) in a Python loop, and the ride step (compiled loop of coaster_mj/sim/ride_loop.py:
   re-anchoring, four RK4 stages, friction, drag, control, work, rows and their loads at
   100 Hz) over the first --piece seconds of the cycle (target ratio <= 1.3, moonshot 1.1);
1. one configuration alone (config 1, one process): wall time of the full cycle (target <= 15 s);
2. `--config all`: the four configurations in parallel processes (target <= 40 s on 2 cores);
3. per configuration: stop offset (<= 1 m), final gondola angle (<= 2 deg), lift speed
   deviation (<= 2 %), brake exit speed (<= 1 m/s), gravity-run energy mismatch (<= 1 %),
   mean rolling-friction coefficients vs the thesis (0.0066 running, 0.0039 guide).
Timings on the shared 2-core machine are noisy: the load average is printed with them.
The step kernels are compiled on first use and cached (coaster_mj/jit.py); for the timings of
a new install, give numba an empty cache: ``NUMBA_CACHE_DIR=$(mktemp -d) python scripts/bench_ride.py``
(with --skip-single for the cold ``--config all`` figure).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

from coaster_mj.sim.engine import Simulation
from coaster_mj.sim.ride import RideOptions, default_start, load_ride_params, run_ride, simulate_configs
from coaster_mj.track import load_track
from coaster_mj.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]


def step_costs(track_path: str, vehicle_path: str, piece: float, repeat: int, out: Path) -> dict:
    """Bare mj_step vs ride step [s per step], interleaved, best of ``repeat`` (section 0)."""
    import mujoco
    import numpy as np


    veh, track = load_vehicle(vehicle_path), load_track(track_path)
    params = load_ride_params([Path(vehicle_path).parent])
    run_ride(veh, track, 1, params, None, RideOptions(), t_end=0.02)        # compiled kernels loaded
    sim = Simulation(veh, track, 1, s0=default_start(veh, track), loads_every=0)
    n = int(round(piece / sim.dt))
    bare, ride, bare_cpu, ride_cpu = [], [], [], []
    out.mkdir(parents=True, exist_ok=True)
    for _ in range(repeat):
        m, d = sim.model, mujoco.MjData(sim.model)
        d.qpos[:], d.mocap_pos[:] = sim.data.qpos, sim.data.mocap_pos
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            mujoco.mj_step(m, d)
        bare.append((time.perf_counter() - t0) / n)
        bare_cpu.append((time.process_time() - c0) / n)
        assert np.all(np.isfinite(d.qpos)) and np.abs(d.efc_pos[:16]).max() < 1e-3, "bare loop went astray"
        tm = {}
        s = run_ride(veh, track, 1, params, out, RideOptions(), t_end=piece, timing=tm)   # the stepping only
        ride.append(tm["wall_s"] / s["steps"])
        ride_cpu.append(tm["cpu_s"] / s["steps"])
    b, r, bc, rc = min(bare), min(ride), min(bare_cpu), min(ride_cpu)
    print(f"step cost, config 1, first {piece:g} s of the cycle, best of {repeat} (load {load()}):")
    print(f"  bare mj_step (RK4)  {b * 1e6:7.1f} us/step")
    print(f"  ride step           {r * 1e6:7.1f} us/step   ratio {r / b:.3f} (target <= 1.3, moonshot 1.1); "
          f"real time x{sim.dt / r:.1f}")
    print(f"  process CPU time: bare {bc * 1e6:.1f}, ride {rc * 1e6:.1f} us/step, ratio {rc / bc:.3f} "
          "(less affected by other processes)")
    return {"ratio_ride_to_bare_step": r / b, "us_per_ride_step": r * 1e6, "us_bare_step": b * 1e6,
            "real_time_factor_step": sim.dt / r, "ratio_ride_to_bare_step_cpu": rc / bc,
            "us_per_ride_step_cpu": rc * 1e6, "us_bare_step_cpu": bc * 1e6}


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def report(summary: dict) -> bool:
    ok_all = True
    print(f"{'config':8} {'done':5} {'t[s]':>6} {'stop[m]':>8} {'gond[deg]':>9} {'lift dev':>8} {'brake out':>9} "
          f"{'E mismatch':>10} {'mu run':>7} {'mu guide':>8} {'drift[mm]':>9} {'wall[s]':>7} {'RTF':>5}")
    for key, s in summary["configurations"].items():
        e = s.get("energy_gravity_run", {}) or {}
        checks = [s["completed_cycle"], s["stop_offset_m"] is not None and abs(s["stop_offset_m"]) <= 1.0,
                  abs(math.degrees(s["final_gondola_angle_rad"])) <= 2.0,
                  s.get("lift_speed_max_dev_rel", 1.0) <= 0.02, s.get("brake_exit_speed_mps", 9.0) <= 1.0,
                  (e.get("mismatch_rel") or 1.0) <= 0.01]
        ok_all &= all(checks)
        print(f"{key:8} {str(s['completed_cycle']):5} {s['duration_s']:6.1f} {s['stop_offset_m'] or float('nan'):8.3f} "
              f"{math.degrees(s['final_gondola_angle_rad']):9.3f} {s.get('lift_speed_max_dev_rel', float('nan')):8.4f} "
              f"{s.get('brake_exit_speed_mps', float('nan')):9.3f} {e.get('mismatch_rel') or float('nan'):10.5f} "
              f"{s['mean_rolling_friction_coeff_running']:7.4f} {s['mean_rolling_friction_coeff_guide']:8.4f} "
              f"{s['max_follower_drift_m'] * 1e3:9.3f} {s['wall_s']:7.1f} {s['real_time_factor']:5.2f}"
              f"  {'ok' if all(checks) else 'FAIL'}")
    print("targets: stop <= 1 m, gondola <= 2 deg, lift dev <= 0.02, brake out <= 1 m/s, E mismatch <= 0.01; "
          "thesis mu 0.0066 running / 0.0039 guide")
    return ok_all


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default=str(ROOT / "tracks" / "spinner"))
    ap.add_argument("--vehicle", default=str(ROOT / "models" / "spinning_car.toml"))
    ap.add_argument("--out", default="/tmp/bench_ride")
    ap.add_argument("--skip-single", action="store_true")
    ap.add_argument("--workers", type=int, default=4)
    ap.add_argument("--skip-all", action="store_true")
    ap.add_argument("--piece", type=float, default=3.0, help="seconds of the cycle timed in section 0")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    out = Path(a.out)
    res = step_costs(a.track, a.vehicle, a.piece, a.repeat, out / "piece")
    res["real_time_factor"] = res["real_time_factor_step"]
    ok = True
    if not a.skip_single:
        print(f"one configuration, one process (load {load()})")
        t0, c0 = time.perf_counter(), time.process_time()
        s1 = simulate_configs(a.track, a.vehicle, [1], out / "single", progress=False).to_dict()
        w, cpu = time.perf_counter() - t0, time.process_time() - c0
        c = s1["configurations"]["config_1"]
        print(f"  config 1: {c['duration_s']:.1f} s simulated in {c['wall_s']:.1f} s ride wall, {w:.1f} s with I/O "
              f"(target <= 15 s); {c['steps']} steps, {1e6 * c['wall_s'] / c['steps']:.0f} us/step wall, "
              f"{cpu:.1f} s CPU = {100.0 * cpu / c['duration_s']:.1f} s CPU per 100 s of ride")
        res.update(real_time_factor=c["real_time_factor"], single_wall_s=c["wall_s"],
                   single_cpu_real_time_factor=c["duration_s"] / cpu)
    if not a.skip_all:
        print(f"--config all, {a.workers} processes on {os.cpu_count()} cores (load {load()})")
        t0 = time.perf_counter()
        s = simulate_configs(a.track, a.vehicle, [1, 2, 3, 4], out / "all", workers=a.workers,
                             progress=False).to_dict()
        res["all_wall_s"] = time.perf_counter() - t0
        print(f"  all four: {res['all_wall_s']:.1f} s wall (target <= 40 s on 2 cores)")
        ok = report(s)
    res["load_average"] = os.getloadavg()[0]
    print(json.dumps(res))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
