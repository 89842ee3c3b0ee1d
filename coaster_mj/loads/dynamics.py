"""Dynamic amplification: the realistic ride (compliant wheels over irregular rails) beside the
thesis's rigid ride on the design rails (thesis §5, "Modelling wheel-rail contact", and the
design factors it says must cover "track irregularities due to production inaccuracies").

Both are full cycles of the same ride (section control, friction, drag, pivot friction: the one
compiled ride loop, coaster_mj/sim/ride_loop.py); the realistic one rides a vehicle file with
``contact = "compliant"`` (coaster_mj/sim/contact_loop.py) over the irregularity class its
[contact] names. Per configuration and quantity the peak and the RMS of both rides and their
ratio, the dynamic amplification factor, beside the 1.44 of EN 13814 / DIN 4112 practice
(impact 1.2 x vibration 1.2):

- pivot force and front / rear axle joint forces (each |F|, beam frame, at the output rows);
- the running wheel loads (all eight running wheels' N of the rows: the rigid car's from its
  rail rows, eq. J.3; the compliant car's its own tyre forces);
- the EN 13814 utilisation (the governing criterion of the worst passenger, on the standard's
  5 Hz 4-pole Butterworth filtered accelerations, coaster_mj.accel.standard);
- the beam CoM's vertical acceleration, unfiltered and filtered (coaster_mj.accel.filters);

and the running wheel-load spectrum (Welch, the mean of the eight wheels' PSDs) of both rides
with its dominant frequency and RMS above ``VIBRATION_FROM_HZ``. The first ``SETTLE`` seconds are left out of the figures: the
compliant car starts lowered by an equal share's static penetration and settles on its tyres.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import welch

from coaster_mj.accel.filters import lowpass
from coaster_mj.accel.limits import STANDARD_FILES, load_limits
from coaster_mj.accel.ride_data import read_ride
from coaster_mj.accel.standard import assess_standard
from coaster_mj.errors import CoasterError
from coaster_mj.io import atomic_output_dir, file_hash
from coaster_mj.loads.summary import DynamicsSummary
from coaster_mj.sim.contact_loop import ride_irregularity
from coaster_mj.sim.options import RideOptions
from coaster_mj.sim.results import read_timeseries
from coaster_mj.sim.run import run_ride

EN13814_PRACTICE = 1.44     # impact 1.2 x vibration 1.2 (EN 13814 / DIN 4112 design practice)
SETTLE = 0.5                # s left out of the figures: the compliant car's start on its tyres
VIBRATION_FROM_HZ = 5.0      # Hz: the wheel loads' vibration: the dominant frequency and the RMS above the
#                             standards' 5 Hz (below: the track's curvature, quasi-static at ride speeds,
#                             dominates every spectrum)
LOADS = ("pivot_force", "front_force", "rear_force", "running_wheel_load", "beam_vertical",
         "beam_vertical_filtered")
JOINT_OF = {"pivot_force": "pivot", "front_force": "front", "rear_force": "rear"}


@dataclass
class Ride:
    """One configuration's ride: its directory (timeseries.parquet), columns, summary, wall time."""

    path: Path
    columns: dict[str, np.ndarray]
    summary: dict
    wall_s: float

    @property
    def dt(self) -> float:
        t = self.columns["t"]
        return float(t[1] - t[0])


def read(config_dir: str | Path, summary: dict | None = None, wall_s: float = math.nan) -> Ride:
    """A ride's configuration directory (the ride stage's config_N/, or one :func:`ride` wrote)."""
    cdir = Path(config_dir)
    table, _, _ = read_timeseries(cdir / "timeseries.parquet")
    cols = {n: table.column(n).to_numpy() for n in table.column_names}
    if summary is None:
        import json

        f = cdir / "summary.json"
        summary = json.loads(f.read_text()) if f.is_file() else {}
    return Ride(cdir, cols, summary, float(summary.get("wall_s", wall_s)) if math.isnan(wall_s) else wall_s)


def ride(vehicle, track, config: int, params, out_dir: str | Path, *, contact=None, irregularity=None,
         timestep: float | None = None, t_end: float | None = None, friction: bool = True,
         drag: bool = True) -> Ride:
    """One configuration's full cycle (``t_end``: stop there) into ``out_dir`` (a scratch or stage
    directory): the library's ride (sim.run.run_ride); ``contact``, ``irregularity`` (an
    Irregularity or (dev, ds, period)) replace a compliant vehicle file's (the sweep factors)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timing: dict = {}
    t0 = time.perf_counter()
    summ = run_ride(vehicle, track, config, params, out,
                    RideOptions(friction=friction, drag=drag, timestep=timestep, contact=contact,
                                irregularity=irregularity), t_end=t_end, timing=timing)
    wall = timing.get("wall_s", time.perf_counter() - t0)
    return read(out, summ, wall)


def design_rails(length: float) -> tuple:
    """The design rails as an irregularity (zero deviation) for :func:`ride`."""
    return np.zeros((2, 2, 2)), 1.0, float(length)


def series(r: Ride) -> dict[str, np.ndarray]:
    """The figures' time series of a ride after ``SETTLE`` (module text)."""
    c = r.columns
    k = np.searchsorted(c["t"], c["t"][0] + SETTLE)
    out = {}
    for q, j in JOINT_OF.items():
        out[q] = np.sqrt(c[f"{j}_Fx"] ** 2 + c[f"{j}_Fy"] ** 2 + c[f"{j}_Fz"] ** 2)[k:]
    run = sorted(n for n in c if n.startswith("wheel_running_") and n.endswith("_N"))
    out["running_wheel_load"] = np.stack([c[n][k:] for n in run], axis=1)
    az = c["beam_az"]
    out["beam_vertical"] = az[k:]
    out["beam_vertical_filtered"] = lowpass(az, r.dt)[k:]
    return out


def en13814_utilisation(r: Ride, limits=None) -> float:
    """The governing EN 13814 utilisation of the ride's worst passenger (5 Hz filtered), against
    ``limits`` (a Limits; the accel stage's: an EN 13814 file, else the shipped one)."""
    acc = read_ride(r.path)
    lim = limits if limits is not None and limits.standard == "en13814" else load_limits(STANDARD_FILES["en13814"])
    return max(assess_standard(acc.t, a, lim, s=acc.s, name=k).governing().value for k, a in acc.passengers.items())


def wheel_spectrum(r: Ride) -> dict:
    """Welch PSD of the running wheel loads about their means, mean over the wheels [N^2/Hz]."""
    w = series(r)["running_wheel_load"]
    f, P = welch(w - w.mean(axis=0), fs=1.0 / r.dt, nperseg=min(len(w), 1024), axis=0)
    P = P.mean(axis=1)
    above = np.flatnonzero(f >= VIBRATION_FROM_HZ)
    return {"f_hz": f.tolist(), "psd_N2_per_hz": P.tolist(),
            "dominant_hz": float(f[above[np.argmax(P[above])]]), "dominant_from_hz": VIBRATION_FROM_HZ,
            "vibration_rms_N": float(np.sqrt(np.sum(P[above]) * (f[1] - f[0]))),
            "dynamic_rms_N": float(np.sqrt(np.mean((w - w.mean(axis=0)) ** 2)))}


def _factor(a: float, b: float) -> float | None:
    return b / a if a else None


def compare(rig: Ride, rea: Ride, limits=None) -> dict:
    """The amplification table of two rides of one configuration (module text); ``limits``: as
    :func:`en13814_utilisation`."""
    fr, fa = series(rig), series(rea)
    table = {}
    for q in LOADS:
        a, b = fr[q], fa[q]
        pa, pb = float(np.abs(a).max()), float(np.abs(b).max())
        ra, rb = float(np.sqrt(np.mean(a**2))), float(np.sqrt(np.mean(b**2)))
        table[q] = {"rigid_peak": pa, "realistic_peak": pb, "peak_factor": _factor(pa, pb),
                    "rigid_rms": ra, "realistic_rms": rb, "rms_factor": _factor(ra, rb)}
    ua, ub = en13814_utilisation(rig, limits), en13814_utilisation(rea, limits)
    table["en13814_utilisation"] = {"rigid_peak": ua, "realistic_peak": ub, "peak_factor": _factor(ua, ub),
                                    "rigid_rms": None, "realistic_rms": None, "rms_factor": None}
    return {"en13814_practice": EN13814_PRACTICE, "table": table,
            "wheel_load_spectrum": {"rigid": wheel_spectrum(rig), "realistic": wheel_spectrum(rea)},
            "wall_s": {"rigid": rig.wall_s, "realistic": rea.wall_s},
            "duration_s": {"rigid": float(rig.columns["t"][-1]), "realistic": float(rea.columns["t"][-1])}}


def dynamics_into(work: str | Path, rigid_dirs: dict, realistic_vehicle, track, params, irregularity_file=None,
                  input_hashes: dict | None = None, progress=None, limits=None) -> DynamicsSummary:
    """Into ``work`` (a stage's temporary directory): per configuration (``rigid_dirs``: config
    number -> the rigid ride's config_N/ directory) the realistic ride in ``realistic/config_N/``,
    summary.json (:class:`DynamicsSummary`), amplification.csv (one row per configuration and
    quantity) and, over irregular rails, irregularity.csv (the rails the realistic ride ran on:
    s, rail, lateral, vertical); ``limits``: the EN 13814 limits (Limits) of the utilisation."""
    t0 = time.perf_counter()
    if realistic_vehicle.contact.model != "compliant":
        raise CoasterError(f"{realistic_vehicle.source}: vehicle.contact must be 'compliant' for the realistic ride")
    irr = ride_irregularity(realistic_vehicle, track.length)
    work = Path(work)
    per = {}
    for k, (cfg, rdir) in enumerate(sorted(rigid_dirs.items())):
        if progress is not None:
            progress(k / len(rigid_dirs), f"config {cfg}")
        rea = ride(realistic_vehicle, track, cfg, params, work / "realistic" / f"config_{cfg}", irregularity=irr)
        if not rea.summary.get("completed_cycle", False):
            raise CoasterError(f"dynamics: the realistic ride of config {cfg} did not complete its cycle")
        per[f"config_{cfg}"] = {"config": cfg, **compare(read(rdir), rea, limits)}
    lines = ["config,quantity,rigid_peak,realistic_peak,peak_factor,rigid_rms,realistic_rms,rms_factor,"
             "en13814_practice"]
    for key, res in per.items():
        for q, row in res["table"].items():
            lines.append(",".join([key, q] + ["" if row[k] is None else f"{row[k]:.6g}" for k in
                                              ("rigid_peak", "realistic_peak", "peak_factor", "rigid_rms",
                                               "realistic_rms", "rms_factor")] + [f"{EN13814_PRACTICE:g}"]))
    (work / "amplification.csv").write_text("\n".join(lines) + "\n")
    if irr is not None:
        irr.to_csv(work / "irregularity.csv")
    hashes = {"realistic_vehicle": realistic_vehicle.sha256, **(input_hashes or {})}
    if irregularity_file is not None:
        hashes["irregularity"] = file_hash(irregularity_file)
    summary = DynamicsSummary(written=True, en13814_practice=EN13814_PRACTICE,
                              realistic_vehicle=str(realistic_vehicle.source),
                              irregularity=None if irregularity_file is None else str(irregularity_file),
                              configurations=per, wall_s=time.perf_counter() - t0, input_hashes=hashes)
    summary.write(work)
    return summary


def write_dynamics(out_dir, rigid_dirs: dict, realistic_vehicle, track, params, irregularity_file=None,
                   owned: bool = False, input_hashes: dict | None = None) -> DynamicsSummary:
    """:func:`dynamics_into` into ``out_dir``, written atomically."""
    with atomic_output_dir(out_dir, "dynamics", owned=owned) as work:
        return dynamics_into(work, rigid_dirs, realistic_vehicle, track, params, irregularity_file, input_hashes)
