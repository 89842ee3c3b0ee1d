"""The comparison the thesis asks for (§5, "Modelling flexible bodies"): the rigid ride plus the
one-way FE transient against the coupled flexible ride, per configuration.

- **Rigid + one-way**: the pipeline's rigid ride (config_N/timeseries.parquet), its load history
  at the ride's own output step (fem.history, the loadcase conventions) through the HHT
  transient (fem.transient.full_transient, undamped as the thesis's §3.5) on the SAME reduced
  beam (fem.reduction.reduced_system), so that the two answers differ by the coupling only, not
  by the mesh or the reduction.
- **Coupled**: the same car and configuration ridden with the flexible beam (sim.flex_ride), its
  stresses from the ride's own elastic coordinates (fem.flex_stress).

Figures: the pivot, front- and rear-joint loads on the beam (peak and RMS of the force
magnitude; the band RMS of the vertical force's spectrum up to the rows' Nyquist frequency),
sigma_vm,max over the assessed nodes, the hot spot's rainflow ranges and Miner damage per ride
(fem.fatigue.assess, the fatigue file's default S-N curve and stress measure), the largest
deflection; and whether the rigid-body assumption holds: every one of those loads' peak and
RMS and sigma_max within :data:`HOLDS_PCT` of the coupled ride's.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from coaster_mj.contract import Summary, config_key, optional
from coaster_mj.errors import CoasterError
from coaster_mj.fem.fatigue import assess, fatigue_defaults, load_sn_curve
from coaster_mj.fem.flex_stress import RideStress, ride_stress
from coaster_mj.fem.history import read_histories
from coaster_mj.fem.reduction import craig_bampton, reduced_system
from coaster_mj.fem.system import build_system
from coaster_mj.fem.transient import full_transient
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.shipped import shipped_dir
from coaster_mj.sim import flex_ride
from coaster_mj.sim.options import RideOptions, load_ride_params
from coaster_mj.sim.results import read_timeseries
from coaster_mj.sim.run import run_ride
from coaster_mj.sim.train_run import run_train_ride
from coaster_mj.track import load_track
from coaster_mj.vehicle.definition import load_vehicle
from coaster_mj.vehicle.train import load_train

#: the rigid-body assumption "holds" when the rigid ride's loads and stress are within this of
#: the coupled ride's (assumed: 5 %, the order of the thesis's own model differences, e.g. its
#: MSUP against the full transient, Tables 3.7-3.8, and well inside EN 13814's load factors)
HOLDS_PCT = 5.0
#: the spectrum's bands [Hz]: the ride's manoeuvres, the car's bounce and roll, up to the rows'
#: Nyquist frequency (the beam's own modes, 40 Hz and up with the gondola on it, lie there)
BANDS_HZ = ((0.0, 2.0), (2.0, 10.0), (10.0, 50.0))
JOINTS = ("pivot", "front", "rear")
#: the flexible-beam parameters a rigid vehicle file is compared with: the shipped variant's
DEFAULT_FLEXIBLE = "spinning_car_flexible.toml"
COMPARISON_FILE = "comparison.md"


@dataclasses.dataclass(frozen=True, kw_only=True)
class FlexibleSummary(Summary):
    """The rigid-vs-flexible comparison stage (flexible/summary.json), or why it did not run."""

    STAGE: ClassVar[str] = "flexible"
    written: bool
    reason: str | None = optional()
    cutoff_hz: float | None = optional()
    damping_ratio: float | None = optional()
    mesh_size_m: float | None = optional()
    n_coordinates: int | None = optional()
    holds_pct: float | None = optional()
    configurations: dict[str, Any] | None = optional()
    wall_s: float | None = optional()


def _load_stats(F: np.ndarray, dt: float) -> dict:
    """Peak and RMS of the force magnitude, the band RMS of the vertical component's spectrum."""
    mag = np.linalg.norm(F, axis=1)
    fz = F[:, 2] - F[:, 2].mean()
    spec = np.fft.rfft(fz)
    f = np.fft.rfftfreq(len(fz), dt)
    power = 2 * np.abs(spec) ** 2 / len(fz) ** 2
    bands = {f"{lo:g}-{hi:g}_hz": float(np.sqrt(power[(f >= lo) & (f < hi)].sum())) for lo, hi in BANDS_HZ}
    above = np.nonzero(f >= BANDS_HZ[1][0])[0]          # the largest peak above the manoeuvres
    k = int(above[np.argmax(np.abs(spec[above]))]) if above.size else 0
    return {"peak_n": float(mag.max()), "rms_n": float(np.sqrt(np.mean(mag ** 2))), "fz_band_rms_n": bands,
            "fz_peak_frequency_hz": float(f[k])}


def _pct(a: float, b: float) -> float:
    return float(100 * (a - b) / b) if b else 0.0


def _fatigue(hot_sigma: np.ndarray, fatigue_file) -> dict:
    d = fatigue_defaults(fatigue_file)
    curve = load_sn_curve(fatigue_file)
    r = assess(hot_sigma, curve, float(d.get("rides_per_year", 0.0)), measure=d.get("stress_measure", "principal"))
    rng = r.cycles[:, 0] if r.cycles.size else np.zeros(1)
    return {"damage_per_ride": r.damage_per_cycle, "range_max_mpa": float(rng.max() / 1e6),
            "n_cycles": float(r.cycles[:, 2].sum()) if r.cycles.size else 0.0, "curve": curve.name}


def compare_config(rigid_dir, flex_dir, rb, vehicle_path, fatigue_file=None) -> dict:
    """One configuration's comparison (module docstring): ``rigid_dir`` / ``flex_dir`` its rigid
    and coupled ride directories (config_N), ``rb`` the coupled ride's reduced beam."""
    rigid_dir, flex_dir = Path(rigid_dir), Path(flex_dir)
    table, _, _ = read_timeseries(rigid_dir / "timeseries.parquet")
    t_r = table.column("t").to_numpy()
    dt = float(np.median(np.diff(t_r)))
    t_f, x, _, pl = flex_ride.read_elastic(flex_dir, rb)
    loads = {}
    for j in JOINTS:
        Fr = np.column_stack([table.column(f"{j}_F{a}").to_numpy() for a in "xyz"])
        Ff = np.column_stack([pl[f"{j}_F{a}"] for a in "xyz"])
        r, f = _load_stats(Fr, dt), _load_stats(Ff, dt)
        loads[j] = {"rigid": r, "flexible": f, "peak_diff_pct": _pct(r["peak_n"], f["peak_n"]),
                    "rms_diff_pct": _pct(r["rms_n"], f["rms_n"])}
    # the one-way transient on the same reduced beam, the rigid ride's loads at its own step
    hist = read_histories(rigid_dir, dt="native", vehicle=vehicle_path, check_vehicle=False)[0]
    res = full_transient(reduced_system(rb), hist.t, hist.q)
    rs: RideStress = ride_stress(rb, t_f, x)
    sig_r, sig_f = float(res.sigma_vm_max.max()), rs.sigma_max
    fat_r, fat_f = _fatigue(res.hotspot_stress, fatigue_file), _fatigue(rs.hot_sigma, fatigue_file)
    diffs = [abs(v) for j in JOINTS for v in (loads[j]["peak_diff_pct"], loads[j]["rms_diff_pct"])]
    diffs.append(abs(_pct(sig_r, sig_f)))
    return {
        "loads": loads,
        "sigma_vm_max_mpa": {"rigid_one_way": sig_r / 1e6, "coupled": sig_f / 1e6, "diff_pct": _pct(sig_r, sig_f)},
        "hot_spot_node": {"rigid_one_way": int(res.hotspot_node), "coupled": int(rs.hot_node)},
        "fatigue": {"rigid_one_way": fat_r, "coupled": fat_f,
                    "damage_ratio": fat_r["damage_per_ride"] / fat_f["damage_per_ride"]
                    if fat_f["damage_per_ride"] else None},
        "deflection_max_mm": {"rigid_one_way": float(res.disp_max.max() * 1e3), "coupled": float(rs.disp_max.max() * 1e3)},
        "pivot_uz_min_mm": float(1e3 * x[:, rb.pilot_index("pivot")[2]].min()),
        "rigid_body_assumption": {"holds": bool(max(diffs) <= HOLDS_PCT), "largest_diff_pct": float(max(diffs)),
                                  "limit_pct": HOLDS_PCT},
        "rows": int(len(t_f)), "dt_s": dt,
    }


def flexible_vehicle(vehicle_path, variant=None):
    """The vehicle ridden flexible: the file itself if it says ``beam = "flexible"``, else the
    same car with the [flexible_beam] parameters of ``variant`` (default: the shipped
    models/spinning_car_flexible.toml)."""
    veh = load_vehicle(vehicle_path)
    if veh.beam_model.flexible:
        return veh
    spec = load_vehicle(variant or shipped_dir("models") / DEFAULT_FLEXIBLE).beam_model
    if not spec.flexible:
        raise CoasterError(f"{variant}: vehicle.beam is not 'flexible': no [flexible_beam] parameters to compare with")
    return dataclasses.replace(veh, beam_model=spec)


def run_comparison(ride_dir, out, vehicle_path, track_path, configs, fatigue_file=None, variant=None,
                   progress=None) -> dict:
    """The comparison of every configuration of the rigid ride ``ride_dir`` (config_N each):
    the coupled rides into ``out/config_N``, the summary (FlexibleSummary) and comparison.md."""
    t0 = time.perf_counter()
    out = Path(out)
    veh = flexible_vehicle(vehicle_path, variant)
    spec = veh.beam_model
    model, system = build_system(vehicle_path, mesh_size=spec.mesh_size)
    rb = craig_bampton(model, spec.cutoff_hz, damping_ratio=spec.damping_ratio, source_key=system.key())
    track = load_track(track_path)
    params = load_ride_params([Path(vehicle_path).parent])
    per = {}
    for k, cfg in enumerate(configs):
        if progress is not None:
            progress(k / len(configs), f"config {cfg}")
        rigid = Path(ride_dir) / config_key(cfg)
        if not (rigid / "timeseries.parquet").is_file():
            raise CoasterError(f"{rigid}: no rigid ride of configuration {cfg} to compare with")
        d = out / config_key(cfg)
        d.mkdir(parents=True, exist_ok=True)
        s = run_ride(veh, track, cfg, params, d, RideOptions(reduced_beam=rb))
        if not s["completed_cycle"]:
            raise CoasterError(f"flexible ride of configuration {cfg} did not complete the cycle")
        per[config_key(cfg)] = {**compare_config(rigid, d, rb, vehicle_path, fatigue_file),
                                "flexible_ride_wall_s": s["wall_s"]}
    summary = FlexibleSummary(written=True, cutoff_hz=rb.cutoff_hz, damping_ratio=rb.damping_ratio,
                              mesh_size_m=spec.mesh_size, n_coordinates=rb.n, holds_pct=HOLDS_PCT,
                              configurations=per, wall_s=time.perf_counter() - t0,
                              input_hashes={"vehicle": file_hash(vehicle_path), "reduced_beam": rb.key(),
                                            **({"flexible_beam": file_hash(variant)} if variant else {})})
    summary.write(out)
    (out / COMPARISON_FILE).write_text(comparison_table(per))
    return summary.to_dict()


def run_train_comparison(ride_dir, out, train_path, track_path, configs, fatigue_file=None, variant=None,
                         progress=None) -> dict:
    """A train's comparison, every car of every configuration: the rigid train ride
    ``ride_dir/car_K/config_N`` against the coupled train ride (every car's beam flexible, each
    with the reduced beam of its couplings) into ``out/config_N/car_K``; the summary's
    configurations keyed ``config_N/car_K``."""
    t0 = time.perf_counter()
    out = Path(out)
    train = load_train(train_path)
    car_file = Path(train.car_path)
    car = flexible_vehicle(car_file, variant)
    spec = car.beam_model
    train = dataclasses.replace(train, car=car)
    beams: dict[tuple, Any] = {}

    def reduced(couplings):
        if couplings not in beams:
            model, system = build_system(car_file, mesh_size=spec.mesh_size, couplings=couplings)
            beams[couplings] = craig_bampton(model, spec.cutoff_hz, damping_ratio=spec.damping_ratio,
                                             source_key=system.key())
        return beams[couplings]

    track = load_track(track_path)
    params = load_ride_params([car_file.parent])
    per = {}
    for k, cfg in enumerate(configs):
        if progress is not None:
            progress(k / len(configs), f"config {cfg}")
        d = out / config_key(cfg)
        d.mkdir(parents=True, exist_ok=True)
        run_train_ride(train, track, cfg, params, d, RideOptions(reduced_beam=reduced))
        for c in range(1, train.n_cars + 1):
            cpl = tuple(e for e, pt in train.couplings(c).items() if pt is not None)
            rigid = Path(ride_dir) / f"car_{c}" / config_key(cfg)
            per[f"{config_key(cfg)}/car_{c}"] = compare_config(rigid, d / f"car_{c}", reduced(cpl), car_file,
                                                               fatigue_file)
    rb = next(iter(beams.values()))
    summary = FlexibleSummary(written=True, cutoff_hz=rb.cutoff_hz, damping_ratio=rb.damping_ratio,
                              mesh_size_m=spec.mesh_size, n_coordinates=rb.n, holds_pct=HOLDS_PCT,
                              configurations=per, wall_s=time.perf_counter() - t0,
                              input_hashes={"vehicle": file_hash(train_path), "car": file_hash(car_file),
                                            **({"flexible_beam": file_hash(variant)} if variant else {})})
    summary.write(out)
    (out / COMPARISON_FILE).write_text(comparison_table(per))
    return summary.to_dict()


def comparison_table(per: dict) -> str:
    """The report's table (Markdown): one row per configuration."""
    lines = ["| configuration | pivot peak rigid / coupled [kN] | pivot RMS diff [%] | front RMS diff [%] | "
             "rear RMS diff [%] | sigma_max rigid+FE / coupled [MPa] | damage ratio | deflection rigid+FE / "
             "coupled [mm] | rigid-body assumption |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key, c in per.items():
        lp = c["loads"]
        s, dfl, rb = c["sigma_vm_max_mpa"], c["deflection_max_mm"], c["rigid_body_assumption"]
        ratio = c["fatigue"]["damage_ratio"]
        lines.append(
            f"| {key} | {lp['pivot']['rigid']['peak_n'] / 1e3:.2f} / {lp['pivot']['flexible']['peak_n'] / 1e3:.2f} | "
            f"{lp['pivot']['rms_diff_pct']:+.2f} | {lp['front']['rms_diff_pct']:+.2f} | {lp['rear']['rms_diff_pct']:+.2f} | "
            f"{s['rigid_one_way']:.2f} / {s['coupled']:.2f} | {'-' if ratio is None else f'{ratio:.3f}'} | "
            f"{dfl['rigid_one_way']:.4f} / {dfl['coupled']:.4f} | "
            f"{'holds' if rb['holds'] else 'does not hold'} (largest difference {rb['largest_diff_pct']:.2f} %) |")
    return "\n".join(lines) + "\n"
