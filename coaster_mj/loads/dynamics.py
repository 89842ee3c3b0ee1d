"""Dynamic amplification: the car on compliant wheels over irregular rails beside the thesis's
rigid car on the design rails (thesis §5, "Modelling wheel-rail contact", and the design factors
it says must cover "track irregularities due to production inaccuracies").

Both cars ride the same segment of the track under gravity alone, from the same start: the rigid
one with the ride's RK4 and rail rows (coaster_mj.sim.engine.Simulation), the realistic one on
compliant wheels (coaster_mj.sim.compliant.CompliantCar) over the irregularity of the
irregularity file. Friction, drag and section control are off in both (the compliant car has
none), so the difference is the wheel-rail contact and the rails alone.

Per quantity the peak and the RMS of both rides and their ratio, the dynamic amplification
factor, beside the 1.44 of EN 13814 / DIN 4112 practice (impact 1.2 x vibration 1.2):

- pivot force and front / rear joint forces (each |F|, beam frame);
- the beam CoM's vertical specific force, unfiltered and through the standards' 5 Hz
  4-pole Butterworth (coaster_mj.accel.filters.lowpass, EN 13814-1:2019, ASTM F2291);
- the running wheel loads (all eight: the rigid car's from its follower rows, eq. J.3), with
  the spectrum of the realistic ride's first wheel (Welch) and its dominant frequency.

The first 0.5 s (``SETTLE``) of both rides are left out of the figures: the compliant car
starts lowered by an equal share's static penetration and settles on its tyres meanwhile.

Not computed here: the loadcases, sigma_max and fatigue of the realistic ride (they need the
full cycle of the ride stage with the compliant wheels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.signal import welch

from coaster_mj.accel.filters import lowpass
from coaster_mj.io import atomic_output_dir, file_hash, write_summary
from coaster_mj.sim.contact_loop import CompliantCar
from coaster_mj.sim.contact import contact_params
from coaster_mj.sim.engine import Simulation
from coaster_mj.sim.friction import load_friction_params
from coaster_mj.track.irregularity import generate, load_irregularity

EN13814_PRACTICE = 1.44     # impact 1.2 x vibration 1.2 (EN 13814 / DIN 4112 design practice)
QUANTITIES = ("pivot_force", "front_force", "rear_force", "beam_vertical", "beam_vertical_filtered",
              "running_wheel_load")


@dataclass
class Ride:
    dt: float
    series: dict[str, np.ndarray] = field(default_factory=dict)


def rigid_ride(vehicle, track, config, s0, v0, T) -> Ride:
    """The thesis's rigid car (rail rows), gravity only, loads every step."""
    sim = Simulation(vehicle, track, config, s0=s0, v0=v0, loads_every=1)
    rows = {k: [] for k in ("pivot", "front", "rear", "beam", "wheels")}
    for _ in range(int(round(T / sim.dt))):
        sim.step()
        L = sim.last
        rows["pivot"].append(L.joint_force["pivot"].copy())
        rows["front"].append(L.joint_force["front"].copy())
        rows["rear"].append(L.joint_force["rear"].copy())
        rows["beam"].append(L.beam_spec_acc.copy())
        rows["wheels"].append(np.maximum(L.follower_forces[:, 1], 0.0))     # running wheels, eq. J.3
    return Ride(sim.dt, {k: np.array(v) for k, v in rows.items()})


def compliant_ride(vehicle, track, config, s0, v0, T, irregularity, contact=None) -> Ride:
    """The car on compliant wheels over ``irregularity`` (an Irregularity), gravity only;
    ``contact``: ContactParams in place of the vehicle file's (sweep factors)."""
    cp = contact or contact_params(vehicle, load_friction_params(_friction_file(vehicle)))
    dev = np.stack([np.stack([irregularity.deviation(r, d) for d in ("lateral", "vertical")])
                    for r in ("left", "right")])
    car = CompliantCar(vehicle, track, cp, config=config, s0=s0, v0=v0, irregularity=dev,
                       irr_ds=irregularity.spec.ds, irr_length=irregularity.length)
    rows = {k: [] for k in ("pivot", "front", "rear", "beam", "wheels")}
    for _ in range(int(round(T / car.dt))):
        car.step()
        rows["wheels"].append(car.step_N[:, 0].copy())      # the step's RK4-weighted loads
        car.forward()
        rows["pivot"].append(car.joint_force("gondola"))
        rows["front"].append(car.joint_force("front_axle"))
        rows["rear"].append(car.joint_force("rear_axle"))
        R = car.data.xmat[car._b_beam].reshape(3, 3)
        rows["beam"].append(R.T @ car.beam_specific_force())
    return Ride(car.dt, {k: np.array(v) for k, v in rows.items()})


def _friction_file(vehicle) -> Path:
    beside = Path(vehicle.source).parent / "friction.toml"
    return beside if beside.is_file() else Path(__file__).resolve().parents[2] / "models" / "friction.toml"


SETTLE = 0.5    # s left out of the figures: the compliant car's start on its tyres settling


def _figures(r: Ride) -> dict[str, np.ndarray]:
    k = int(round(SETTLE / r.dt))
    s = {name: a[k:] for name, a in r.series.items()}
    vert = s["beam"][:, 2]
    return {"pivot_force": np.linalg.norm(s["pivot"], axis=1), "front_force": np.linalg.norm(s["front"], axis=1),
            "rear_force": np.linalg.norm(s["rear"], axis=1), "beam_vertical": vert,
            "beam_vertical_filtered": lowpass(vert, r.dt), "running_wheel_load": s["wheels"].reshape(-1)}


def amplification(rigid_vehicle, realistic_vehicle, track, irregularity_file, config: int = 1,
                  s0: float = 50.0, v0: float = 4.0, duration: float = 10.0) -> dict:
    """The amplification table of one configuration (module text): per quantity
    {rigid_peak, realistic_peak, peak_factor, rigid_rms, realistic_rms, rms_factor}, plus the
    realistic first running wheel's load spectrum."""
    irr = generate(load_irregularity(irregularity_file), track.length)
    rig = rigid_ride(rigid_vehicle, track, config, s0, v0, duration)
    rea = compliant_ride(realistic_vehicle, track, config, s0, v0, duration, irr)
    out = compare(rig, rea)
    out.update({"config": config, "s0": s0, "v0": v0, "duration_s": duration})
    return out


def compare(rig: Ride, rea: Ride) -> dict:
    """The table of :func:`amplification` for two rides of the same segment."""
    fr, fa = _figures(rig), _figures(rea)
    table = {}
    for q in QUANTITIES:
        a, b = fr[q], fa[q]
        # signed accelerations: peak of |a - mean| about the quasi-static level is not what a
        # designer factors; the peak of |a| and the RMS of a are
        pa, pb = float(np.abs(a).max()), float(np.abs(b).max())
        ra, rb = float(np.sqrt(np.mean(a**2))), float(np.sqrt(np.mean(b**2)))
        table[q] = {"rigid_peak": pa, "realistic_peak": pb, "peak_factor": pb / pa if pa else math.nan,
                    "rigid_rms": ra, "realistic_rms": rb, "rms_factor": rb / ra if ra else math.nan}
    w = rea.series["wheels"][int(round(SETTLE / rea.dt)):, 0]
    f, P = welch(w - w.mean(), fs=1.0 / rea.dt, nperseg=min(len(w), 1024))
    spectrum = {"f_hz": f.tolist(), "psd_N2_per_hz": P.tolist(), "dominant_hz": float(f[np.argmax(P[1:]) + 1]),
                "dynamic_rms_N": float(np.std(w))}
    return {"en13814_practice": EN13814_PRACTICE, "table": table, "wheel_load_spectrum": spectrum}


def write_dynamics(out_dir, rigid_vehicle, realistic_vehicle, track, irregularity_file, configs=(1,),
                   duration: float = 10.0, s0: float = 50.0, v0: float = 4.0, owned: bool = False) -> dict:
    """``dynamics/``: summary.json (the amplification table per configuration),
    amplification.csv (one row per configuration and quantity) and irregularity.csv (the rails'
    deviations the realistic ride ran on: s, rail, lateral, vertical), written atomically."""
    per = {f"config_{c}": amplification(rigid_vehicle, realistic_vehicle, track, irregularity_file, c,
                                        s0=s0, v0=v0, duration=duration) for c in configs}
    summary = {"stage": "dynamics", "configurations": per,
               "input_hashes": {"vehicle": rigid_vehicle.sha256, "realistic_vehicle": realistic_vehicle.sha256,
                                "irregularity": file_hash(irregularity_file)}}
    with atomic_output_dir(out_dir, "dynamics", owned=owned) as work:
        work = Path(work)
        write_summary(work, summary)
        lines = ["config,quantity,rigid_peak,realistic_peak,peak_factor,rigid_rms,realistic_rms,rms_factor,"
                 "en13814_practice"]
        for key, res in per.items():
            for q, row in res["table"].items():
                lines.append(",".join([key, q] + [f"{row[k]:.6g}" for k in ("rigid_peak", "realistic_peak",
                                      "peak_factor", "rigid_rms", "realistic_rms", "rms_factor")]
                                      + [f"{EN13814_PRACTICE:g}"]))
        (work / "amplification.csv").write_text("\n".join(lines) + "\n")
        generate(load_irregularity(irregularity_file), track.length).to_csv(work / "irregularity.csv")
    return summary

