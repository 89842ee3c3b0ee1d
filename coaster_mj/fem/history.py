"""Load histories of the beam from ride results (thesis §3.5: the loads of every instant in order).

A ride results directory holds ``config_N/timeseries.parquet`` (docs/interfaces.md). Each is
read and sampled with the loads stage's own reader (:mod:`coaster_mj.loads.sampling`), so the
transient sees exactly the loadcase conventions of the static analysis: pivot force and
torque on the beam, body-force accelerations a = g - a_kin and alpha = -alpha_kin about the
beam CoM, and the rear torque. Rear torque: by default eq. 3.1, T_rear = -T_x,pivot sin(theta)
with the sample's theta_rear, as the static loadcases (Table K.3) and the thesis's transient
use it; ``rear_torque="simulated"`` takes the ride's own rear-joint torque about the lateral
axis (column ``rear_Ty``) instead, which eq. 2.13 says is the same torque.

Sampling: every 0.25 s as the thesis (401 steps for 100 s) or at the ride's own output step
("native", 0.01 s: the "shorter sample time" of §5); between samples the loads are linear,
which is what the modal integration assumes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.fem.model import LOAD_PARAMS, loads_matrix
from coaster_mj.fem.stress_field import STRESS_BASIS_FILE, stress_basis, write_stress_basis
from coaster_mj.io import shipped_file

DEFAULT_VEHICLE = shipped_file("models/spinning_car.toml")


@dataclass
class LoadHistory:
    """One configuration's load parameters (LOAD_PARAMS order) at increasing times."""

    t: np.ndarray                 # (ns,) [s]
    q: np.ndarray                 # (ns, 13)
    config: int
    source: Path
    vehicle_hash: str = ""
    track_hash: str = ""
    dt: float = 0.0

    @property
    def names(self) -> tuple[str, ...]:
        return LOAD_PARAMS

    @property
    def n_steps(self) -> int:
        return self.t.size


def parse_dt(dt: str | float) -> float | None:
    """``--dt``: a step in seconds, or 'native' (None: the ride's own output step)."""
    if isinstance(dt, (int, float)):
        value = float(dt)
    elif str(dt).strip().lower() == "native":
        return None
    else:
        try:
            value = float(dt)
        except ValueError:
            raise CoasterError(f"--dt: '{dt}' is neither a step in seconds nor 'native'") from None
    if not np.isfinite(value) or value <= 0:
        raise CoasterError(f"--dt: the step must be positive (got {dt})")
    return value


def vehicle_sha(vehicle: str | Path | None) -> tuple[str, Path]:
    """SHA-256 of the vehicle definition the beam model belongs to (what rides record)."""
    from coaster_mj.vehicle.definition import load_vehicle

    path = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    v = load_vehicle(path)
    return v.sha256, path


def read_histories(run_dir: str | Path, dt: str | float = 0.25, vehicle: str | Path | None = None,
                   rear_torque: str = "eq3.1", check_vehicle: bool = True,
                   configs: list[int] | None = None) -> list[LoadHistory]:
    """The load history of every configuration under ``run_dir`` (or of one config dir/file)."""
    from coaster_mj.loads.sampling import find_timeseries, read_ride, sample_ride
    from coaster_mj.vehicle.definition import load_vehicle

    if rear_torque not in ("eq3.1", "simulated"):
        raise CoasterError(f"--rear-torque: '{rear_torque}' is not 'eq3.1' or 'simulated'")
    step = parse_dt(dt)
    vpath = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    veh = load_vehicle(vpath)
    out = []
    for path in find_timeseries([run_dir]):
        ride = read_ride(path)
        if configs and ride.config not in configs:
            continue
        if check_vehicle and ride.vehicle_hash != veh.sha256:
            raise CoasterError(
                f"{path}: vehicle_hash {ride.vehicle_hash[:12]} differs from {vpath} "
                f"({veh.sha256[:12]}): the load history comes from a different vehicle than the beam model")
        t = ride.columns["t"]
        native = float(np.median(np.diff(t)))
        cols = sample_ride(ride, native if step is None else step, veh.bodies["beam"].mass)
        if rear_torque == "simulated":
            from coaster_mj.loads.sampling import sample_times
            ts = sample_times(t, native if step is None else step, path)
            cols["T_rear"] = np.interp(ts, t, _rear_ty(path))
        q = loads_matrix(cols).T
        out.append(LoadHistory(np.asarray(cols["t"], float), q, ride.config, path, ride.vehicle_hash,
                               ride.track_hash, native if step is None else step))
    if not out:
        raise CoasterError(f"{run_dir}: no configuration {configs} in the ride results")
    return sorted(out, key=lambda h: h.config)


def _rear_ty(path: Path) -> np.ndarray:
    import pyarrow.parquet as pq
    return pq.read_table(path, columns=["rear_Ty"]).column("rear_Ty").to_numpy().astype(float)


# --------------------------------------------------------------------------- the ride analyses
METHODS = ("full", "msup", "msup-ma")


def parse_list(text: str | list, kind=str, name: str = "") -> list:
    """'3,7,10,13' -> [3, 7, 10, 13]; a bad item names the option."""
    if isinstance(text, (list, tuple)):
        return [kind(x) for x in text]
    out = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        try:
            out.append(kind(item))
        except ValueError:
            raise CoasterError(f"{name}: '{item}' is not a valid value") from None
    if not out:
        raise CoasterError(f"{name}: empty list")
    return out


def build_system(vehicle=None, mesh_size: float | None = None, variant: str | None = None):
    """The default beam model (``[beam_section]`` of the vehicle TOML) and its DynamicSystem."""
    import time

    from coaster_mj.fem.modal import beam_system
    from coaster_mj.fem.model import build_beam_model

    t0 = time.perf_counter()
    model = build_beam_model(Path(vehicle) if vehicle else DEFAULT_VEHICLE, mesh_size=mesh_size, variant=variant)
    system = beam_system(model)
    system.meta["build_s"] = time.perf_counter() - t0
    system.meta["mesh_size_m"] = model.mesh.size
    return model, system


def modal_summary(system, modal, wall: float) -> dict:
    """summary.json content of a modal analysis."""
    eff = modal.effective_mass
    out = {"n_modes": modal.n_modes, "frequencies_hz": modal.freq_hz.tolist(), "labels": modal.labels,
           "wall_s": wall, "n_dof": system.n, "n_nodes": system.n_nodes}
    if eff is not None and system.total_mass:
        out["effective_mass_fraction_cumulative"] = {
            ch: float(eff[:, j].sum() / system.total_mass) for j, ch in enumerate(("a_x", "a_y", "a_z"))}
    return out


def run_modal(out: str | Path, vehicle=None, n_modes: int = 13, f_max_hz: float | None = None,
              mesh_size: float | None = None, variant: str | None = None, vtu: bool = True) -> dict:
    """``coaster-mj fem modal``: modes of the beam with the static pilot constraints (§3.6.1)."""
    import time

    from coaster_mj.fem.modal import modal_analysis, write_modes
    from coaster_mj.io import atomic_output_dir, claim_output_dir, file_hash, write_summary

    vpath = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    claim_output_dir(out, "fem modal", [vpath])   # before any work
    _, system = build_system(vpath, mesh_size, variant)
    t0 = time.perf_counter()
    modal = modal_analysis(system, n_modes, f_max_hz)
    wall = time.perf_counter() - t0
    summary = modal_summary(system, modal, wall)
    summary.update(build_s=system.meta["build_s"], mesh_size_m=system.meta["mesh_size_m"])
    with atomic_output_dir(out, "fem modal", [vpath]) as tmp:
        write_modes(tmp, system, modal, vtu=vtu)
        write_summary(tmp, summary, inputs={vpath.name: file_hash(vpath)})
    return summary


def run_transient(run_dir: str | Path, out: str | Path, dt: str | float = 0.25,
                  methods=("full", "msup", "msup-ma"), modes=(3, 7, 10, 13), vehicle=None,
                  mesh_size: float | None = None, variant: str | None = None, damping=None,
                  alpha: float = 0.0, solver: str = "krylov", rear_torque: str = "eq3.1",
                  configs: list[int] | None = None, fatigue_file=None, plots: bool = True,
                  check_vehicle: bool = True, fields_every: int = 0, worst_field: bool = False) -> dict:
    """``coaster-mj fem transient``: full transient, MSUP and mode acceleration of every
    configuration of a ride (§3.5-§3.6, Tables 3.7-3.8 / O.1-O.2) and the hot spot's fatigue.

    ``fields_every`` > 0: also VTU fields of every that-many-th step of the reference method.
    ``worst_field``: the reference method's field at its largest von Mises stress
    (``config_N/field_worst_<step>.vtu`` and ``field_worst.pvd``; Krylov or modal solutions).
    """
    import time

    from coaster_mj.fem import fatigue as fat
    from coaster_mj.fem.modal import SparseFactor, modal_analysis
    from coaster_mj.fem.msup import RecoveryShapes, deviation_table_markdown, deviations, mode_superposition
    from coaster_mj.fem.transient import augmented, full_transient, full_transient_krylov
    from coaster_mj.io import atomic_output_dir, claim_output_dir, file_hash, write_summary

    t_all = time.perf_counter()
    methods = parse_list(methods, str, "--method")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise CoasterError(f"--method: '{bad[0]}' is not one of {', '.join(METHODS)}")
    modes = sorted(set(parse_list(modes, int, "--modes")))
    if solver not in ("krylov", "direct"):
        raise CoasterError(f"--solver: '{solver}' is not 'krylov' or 'direct'")
    vpath = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    curve = fat.load_sn_curve(fatigue_file)        # every input file refused before any work
    fdef = fat.fatigue_defaults(fatigue_file)
    inputs = [run_dir, vpath, *([fatigue_file] if fatigue_file else [])]
    claim_output_dir(out, "fem transient", inputs)   # before any work
    histories = read_histories(run_dir, dt, vpath, rear_torque, check_vehicle, configs)
    model, system = build_system(vpath, mesh_size, variant)
    timings = {"build_s": system.meta["build_s"]}
    modal = None
    msup_methods = [m for m in methods if m != "full"]
    if msup_methods:
        if max(modes) > system.n:
            raise CoasterError(f"--modes: {max(modes)} modes requested but the model has only "
                               f"{system.n} degrees of freedom")
        t0 = time.perf_counter()
        modal = modal_analysis(system, max(modes))
        timings["modal_s"] = time.perf_counter() - t0
    factor = modal.factor if modal is not None else None
    space = None
    static_stress = None
    results: dict = {}
    with atomic_output_dir(out, "fem transient", inputs) as tmp:
        tables = []
        for h in histories:
            cdir = tmp / f"config_{h.config}"
            cdir.mkdir()
            meta = {"config": h.config, "source": str(h.source), "dt_s": h.dt}
            B_aug, q_aug = augmented(system, h.q)
            if factor is None:
                t0 = time.perf_counter()
                factor = SparseFactor(system.K)
                timings["factor_s"] = time.perf_counter() - t0
            shapes = RecoveryShapes(system, modal, B_aug, factor, R=None if space is None else space.R) \
                if modal is not None else None
            runs = {}
            hotspot = shapes.hotspot(q_aug) if shapes is not None else None
            if "full" in methods:
                if solver == "krylov":
                    r = full_transient_krylov(system, h.t, h.q, damping=damping, alpha=alpha, hotspot=hotspot,
                                              recorder_path=cdir / "steps_full.parquet", meta=meta,
                                              factor=factor, space=space,
                                              static_shapes=None if shapes is None else shapes.R)
                    space = r.space
                else:
                    r = full_transient(system, h.t, h.q, damping=damping, alpha=alpha, hotspot=hotspot,
                                       recorder_path=cdir / "steps_full.parquet", meta=meta)
                runs["full"] = r
                hotspot = r.hotspot_node
            for variant_ in msup_methods:
                for k in modes:
                    r = mode_superposition(system, modal, h.t, h.q, k, variant=variant_, damping=damping,
                                           hotspot=hotspot, shapes=shapes, meta=meta,
                                           recorder_path=cdir / f"steps_{variant_}-{k}.parquet")
                    runs[r.name] = r
                    hotspot = r.hotspot_node
            ref = runs.get("full") or next(iter(runs.values()))
            res = {"n_steps": h.n_steps, "dt_s": h.dt, "reference": ref.name,
                   "wall_s": float(sum(r.wall_s for r in runs.values())),
                   "sigma_vm_max_pa": float(ref.sigma_vm_max.max()), "disp_max_m": float(ref.disp_max.max()),
                   "hotspot_node": ref.hotspot_node,
                   "hotspot_point_m": system.points[ref.hotspot_node].tolist(),
                   "methods": {name: r.summary() for name, r in runs.items()}}
            if "full" in runs and len(runs) > 1:
                rows = [deviations(runs["full"], r) for name, r in runs.items() if name != "full"]
                res["deviations"] = rows
                md = deviation_table_markdown(runs["full"], rows)
                (cdir / "deviations.md").write_text(f"# Configuration {h.config}: deviation from the full "
                                                    f"transient (Tables 3.7-3.8)\n\n" + md)
                tables.append((h.config, md))
            fr = fat.assess(ref.hotspot_stress, curve, float(fdef.get("rides_per_year", 0.0)),
                            fdef.get("stress_measure", "signed_von_mises"))
            res["fatigue"] = fr.summary()
            res["fatigue_damage_per_cycle"] = fr.damage_per_cycle
            if static_stress is None:                     # quasi-static stress per load parameter
                static_stress = system.stress(factor.solve(np.asarray(system.loads, float)))
            res["fatigue_margin"] = fatigue_margin(system, static_stress, h, ref, curve, fdef, run_dir, vpath,
                                                   rear_torque, check_vehicle)
            if plots:
                plot_history(cdir / "stress_history.png", runs, h.config)
            if fields_every:
                from coaster_mj.fem.transient import write_fields
                write_fields(cdir, system, ref, fields_every, config=h.config)
            if worst_field:
                from coaster_mj.fem.transient import write_worst_field
                res["worst_field"] = write_worst_field(cdir, system, ref, h.config)
            results[str(h.config)] = res
        # the replay's beam frames, each one dense product of this basis (fem.stress_field)
        write_stress_basis(tmp / STRESS_BASIS_FILE, stress_basis(model, system, static_stress, factor))
        if tables:
            (tmp / "deviations.md").write_text("".join(f"## Configuration {c}\n\n{md}\n" for c, md in tables))
        wall = time.perf_counter() - t_all
        summary = {
            "sigma_vm_max_pa": max(r["sigma_vm_max_pa"] for r in results.values()),
            "disp_max_m": max(r["disp_max_m"] for r in results.values()),
            "wall_s": wall, "methods": methods, "modes": modes, "dt": str(dt), "solver": solver,
            "rear_torque": rear_torque, "hht_alpha": alpha,
            "damping": None if damping is None else {"alpha_m": damping.alpha_m, "beta_k": damping.beta_k},
            "fatigue_damage_per_cycle": {c: r["fatigue_damage_per_cycle"] for c, r in results.items()},
            "n_dof": system.n, "timings": timings, "configs": results,
        }
        if modal is not None:
            summary["modal"] = modal_summary(system, modal, timings["modal_s"])
        inputs = {vpath.name: file_hash(vpath), **{f"config_{h.config}": file_hash(h.source) for h in histories}}
        write_summary(tmp, summary, inputs=inputs)
    return summary


def fatigue_margin(system, static_stress, h: LoadHistory, ref, curve, fdef: dict, run_dir, vpath,
                   rear_torque: str, check_vehicle: bool) -> dict:
    """Issue 14 item 6 (coaster_mj.fem.fatigue_margin): utilisation, reserve factor and damage
    with and without the cut-off, at the transient's peak-stress hot spot and at the node of the
    largest quasi-static range, on this history's steps and on the ride's native steps."""
    from coaster_mj.fem import fatigue_margin as fm

    measure = fdef.get("stress_measure", "signed_von_mises")
    rpy = float(fdef.get("rides_per_year", 0.0))
    Y = np.asarray(h.q, float).T
    node, rng, peak_node = fm.range_hotspot(static_stress, Y, system.stress_mask, measure)
    S = static_stress.reshape(-1, 6, static_stress.shape[1])
    native = read_histories(run_dir, "native", vpath, rear_torque, check_vehicle, [h.config])[0]
    Yn = np.asarray(native.q, float).T
    out = {"stress_measure": measure, "curve": curve.name, "gamma_Ff": curve.gamma_Ff, "gamma_Mf": curve.gamma_Mf,
           "range_hotspot_node": node, "range_hotspot_point_m": system.points[node].tolist(),
           "peak_stress_node_quasi_static": peak_node, "transient_hotspot_node": int(ref.hotspot_node),
           "dt_s": h.dt, "native_dt_s": native.dt,
           "transient_hotspot": fm.assess_history(ref.hotspot_stress, curve, rpy, measure),
           "range_hotspot": fm.assess_history((S[node] @ Y).T, curve, rpy, measure),
           "range_hotspot_native": fm.assess_history((S[node] @ Yn).T, curve, rpy, measure),
           "transient_hotspot_native_quasi_static":
               fm.assess_history((S[int(ref.hotspot_node)] @ Yn).T, curve, rpy, measure)}
    worst = max(("range_hotspot", "range_hotspot_native"), key=lambda k: out[k]["utilisation_D"])
    out["governing"] = {k: out[worst][k] for k in ("utilisation_D", "utilisation_L", "reserve_factor",
                                                   "damage_code", "damage_uncut")}
    out["governing"]["history"] = worst
    return out


def plot_history(path: Path, runs: dict, config: int) -> None:
    """Fig. 3.6 / 3.9: maximum von Mises stress and displacement vs time, full and MSUP."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name, r in runs.items():
        style = {"lw": 1.6, "color": "k"} if name == "full" else {"lw": 0.8}
        ax[0].plot(r.t, r.sigma_vm_max / 1e6, label=name, **style)
        ax[1].plot(r.t, r.disp_max * 1e3, label=name, **style)
    ax[0].set_ylabel("max von Mises [MPa]")
    ax[1].set_ylabel("max displacement [mm]")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title(f"Configuration {config}")
    ax[0].legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_fatigue(transient_dir: str | Path, out: str | Path, method: str = "full",
                measure: str | None = None, curve_name: str | None = None, fatigue_file=None,
                rides_per_year: float | None = None) -> dict:
    """``coaster-mj fem fatigue``: rainflow + Miner of each configuration's hot-spot history."""
    import pyarrow.parquet as pq

    from coaster_mj.fem import fatigue as fat
    from coaster_mj.fem.modal import STRESS_COMPONENTS
    from coaster_mj.io import atomic_output_dir, claim_output_dir, file_hash, write_summary

    fdef = fat.fatigue_defaults(fatigue_file)        # the S-N file refused before any work
    curve = fat.load_sn_curve(fatigue_file, curve_name)
    tdir = Path(transient_dir)
    inputs = [tdir, *([fatigue_file] if fatigue_file else [])]
    claim_output_dir(out, "fem fatigue", inputs)   # before any work
    files = sorted(tdir.glob(f"config_*/steps_{method}.parquet"))
    if not files:
        raise CoasterError(f"{tdir}: no config_N/steps_{method}.parquet (run 'coaster-mj fem transient' "
                           f"with --method {method.split('-')[0]} first)")
    measure = measure or fdef.get("stress_measure", "signed_von_mises")
    rpy = float(rides_per_year if rides_per_year is not None else fdef.get("rides_per_year", 0.0))
    if rpy < 0:
        raise CoasterError(f"--rides-per-year must be >= 0 (got {rpy})")
    results = {}
    with atomic_output_dir(out, "fem fatigue", inputs) as tmp:
        for f in files:
            tab = pq.read_table(f)
            cfg = f.parent.name.split("_")[-1]
            missing = [f"hotspot_s{c}" for c in STRESS_COMPONENTS if f"hotspot_s{c}" not in tab.column_names]
            if missing:
                raise CoasterError(f"{f}: missing column(s) {', '.join(missing)}")
            s = np.column_stack([tab.column(f"hotspot_s{c}").to_numpy() for c in STRESS_COMPONENTS])
            r = fat.assess(s, curve, rpy, measure)
            np.savetxt(tmp / f"cycles_config_{cfg}.csv", r.cycles, delimiter=",",
                       header="range_pa,mean_pa,count", comments="")
            md = tab.schema.metadata or {}
            res = r.summary()
            res["hotspot_node"] = int(md.get(b"hotspot_node", b"-1"))
            results[cfg] = res
        worst = max(results, key=lambda c: results[c]["damage_per_cycle"])
        summary = {"method": method, "curve": curve.name, "curve_source": curve.source,
                   "gamma_Ff": curve.gamma_Ff, "gamma_Mf": curve.gamma_Mf,
                   "delta_sigma_C_pa": curve.delta_sigma_C, "delta_sigma_D_pa": curve.delta_sigma_D,
                   "delta_sigma_L_pa": curve.delta_sigma_L, "stress_measure": measure,
                   "rides_per_year": rpy,
                   "damage_per_cycle": {c: r["damage_per_cycle"] for c, r in results.items()},
                   "worst_config": int(worst),
                   "damage_per_year_worst": results[worst]["damage_per_year"],
                   "cycles_to_failure_worst": results[worst]["cycles_to_failure"],
                   "configs": results}
        write_summary(tmp, summary, inputs={f"config_{f.parent.name.split('_')[-1]}": file_hash(f) for f in files})
    return summary
