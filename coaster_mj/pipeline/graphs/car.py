"""The single car's stage graph (:data:`STAGES` and :data:`REPORT`) and one small adapter per stage.

Each adapter calls its stage's own library (never a re-implementation) and writes into
``ctx.work``; the runner makes the directory atomic and cached (``runner.py``). A stage
whose library is not there yet fails with a clear "not available yet" error: the pipeline
never invents a result.

Each stage declares the external files it reads (``reads``, names of ``keys.INPUTS``), and an
adapter takes every such file from ``ctx.input(name)`` or ``ctx.track`` / ``ctx.vehicle``, so
what the key hashes is what the stage reads (``tests/test_stage_keys.py`` edits every shipped
file and checks which stages rerun; the pipeline's read audit records any undeclared read).
The train's graph (``graphs.train``) and the sweep's (``graphs.sweep``) reuse these adapters.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from coaster_mj.contract import config_key
from coaster_mj.errors import CoasterError
from coaster_mj.fem.summary import CalibratedSummary, StaticSummary
from coaster_mj.io import file_hash
from coaster_mj.pipeline import keys
from coaster_mj.pipeline.graph import Context, Stage
from coaster_mj.pipeline.libs import require as _require
from coaster_mj.pipeline.stage_summaries import ReplaySummary, ReportSummary


def run_track(ctx: Context) -> None:
    """Track layer: the `track info` summary and the `track plot` figure."""
    load_track = _require("track", "coaster_mj.track", "load_track")
    track_summary = _require("track", "coaster_mj.track.inspect", "track_summary")
    plot_track = _require("track", "coaster_mj.track.plot", "plot_track")
    TrackSummary = _require("track", "coaster_mj.track.summary", "TrackSummary")  # noqa: N806 (a class)
    track = load_track(ctx.track)
    summary = TrackSummary.from_dict({**track_summary(track), "input_hashes": _track_inputs(ctx.track)}, "track")
    plot_track(track, ctx.work / "track.png")
    summary.write(ctx.work)


def _track_inputs(track) -> dict[str, str]:
    p = Path(track)
    files = [p / "track.csv", p / "sections.toml"] if p.is_dir() else [p, p.parent / "sections.toml"]
    return {str(f): file_hash(f) for f in files if f.is_file()}


def _start_s(track) -> float:
    """Where the car stands: the start of the track's station_exit section, else s = 0."""
    return next((float(sec.s_start) for sec in track.sections if sec.type == "station_exit"), 0.0)


def run_model(ctx: Context) -> None:
    """Vehicle model: the generated MJCF of every configuration, loadable stand-alone."""
    load_vehicle = _require("model", "coaster_mj.vehicle.definition", "load_vehicle")
    write_model = _require("model", "coaster_mj.vehicle.model_file", "write_model")
    load_track = _require("model", "coaster_mj.track", "load_track")
    load_beam_params = _require("model", "coaster_mj.fem.beam", "load_beam_params")
    ModelSummary = _require("model", "coaster_mj.vehicle.summary", "ModelSummary")  # noqa: N806 (a class)
    veh, track = load_vehicle(ctx.vehicle), load_track(ctx.track)
    load_beam_params(ctx.vehicle)       # its [beam_section] refused here, before any riding
    per = {}
    for k, cfg in enumerate(ctx.settings.configs):
        ctx.progress(k / len(ctx.settings.configs), f"config {cfg}")
        per[config_key(cfg)] = write_model(veh, track, cfg, ctx.work / config_key(cfg), s0=_start_s(track),
                                           track_source=str(ctx.track))
    ModelSummary(configurations=per, input_hashes={"vehicle": file_hash(ctx.vehicle),
                                                   **_track_inputs(ctx.track)}).write(ctx.work)


def run_ride(ctx: Context) -> None:
    """Ride simulation: every configuration in its own process, config_N/ each."""
    simulate_configs = _require("ride", "coaster_mj.sim.ride", "simulate_configs")
    ctx.progress(None, f"{len(ctx.settings.configs)} configurations")
    summary = simulate_configs(ctx.track.resolve(), ctx.vehicle.resolve(), list(ctx.settings.configs), ctx.work,
                               workers=ctx.settings.workers or None, progress=False)
    bad = [k for k, v in summary.configurations.items() if not v.completed_cycle]
    if bad:
        raise CoasterError(f"stage ride: {', '.join(bad)} did not complete the ride cycle "
                           f"(see {ctx.stage_dir('ride')}/config_N/summary.json)")


def run_accel(ctx: Context) -> None:
    """EN 13814: every passenger of every ride, with the Figs. 2.16-2.17 plots."""
    check_runs, write_results = _require("accel", "coaster_mj.accel.check", "check_runs", "write_results")
    load_limits = _require("accel", "coaster_mj.accel.limits", "load_limits")
    result = check_runs([ctx.stage_dir("ride")], load_limits(ctx.input("limits")))
    write_results(result, ctx.work)


def run_loadcases(ctx: Context) -> None:
    """Validation of the joint loads (§2.8) and the conventional and optimized loadcases (§3.1)."""
    make_loadcases, write_results = _require("loadcases", "coaster_mj.loads.build", "make_loadcases",
                                             "write_results")
    load_vehicle = _require("loadcases", "coaster_mj.vehicle.definition", "load_vehicle")
    veh = load_vehicle(ctx.vehicle)
    res = make_loadcases([ctx.stage_dir("ride")], ctx.settings.sample_dt, beam_mass=veh.bodies["beam"].mass)
    write_results(res, ctx.work, plots=True, vehicle=veh)


def run_static(ctx: Context) -> None:
    """FE static: both loadcase sets in one call, one factorisation of the stiffness."""
    run_static_fe = _require("static", "coaster_mj.fem.drivers.static", "run_static")
    lc = ctx.stage_dir("loadcases")
    # the governing fields for ParaView: per set the loadcases of largest sigma and largest d
    # K^-1 B from the transient stage's factorisation of the same beam: K is factorised once
    run_static_fe([lc / "conventional.csv", lc / "optimized.csv"], ctx.vehicle, mesh_size=ctx.settings.mesh_size,
                  out=ctx.work, vtu="governing",
                  load_shapes=ctx.stage_dir("transient") if "transient" in ctx.deps else None)


def run_modal(ctx: Context) -> None:
    """FE modal analysis: modes with the static pilot constraints, mode-shape VTUs. After the
    transient (single car), its modes: solved there on the run's one factorisation of K."""
    run_modal_fe = _require("modal", "coaster_mj.fem.drivers.modal", "run_modal")
    run_modal_fe(ctx.work, ctx.vehicle, ctx.settings.n_modal, None, ctx.settings.mesh_size,
                 modes_dir=ctx.stage_dir("transient") if "transient" in ctx.deps else None)


def run_transient(ctx: Context) -> None:
    """FE dynamics in the library's one call per ride: full transient of every
    configuration at the loadcase sampling step, mode superposition and mode acceleration with
    each mode count, their deviations from the full transient (Tables 3.7-3.8)."""
    run_transient_fe = _require("transient", "coaster_mj.fem.drivers.transient", "run_transient")
    run_transient_fe(ctx.stage_dir("ride"), ctx.work, dt=ctx.settings.sample_dt,
                     methods=("full", "msup", "msup-ma"), modes=ctx.settings.modes, vehicle=ctx.vehicle,
                     mesh_size=ctx.settings.mesh_size, plots=True, worst_field=True,
                     modal_dir=ctx.stage_dir("modal") if "modal" in ctx.deps else None, workers=ctx.cores,
                     n_modal=ctx.settings.n_modal, write_modal=True)


def run_fatigue(ctx: Context) -> None:
    """Fatigue: rainflow and Palmgren-Miner of each configuration's hot-spot history,
    and the margins on the ride's loads the transient ran on."""
    run_fatigue_fe = _require("fatigue", "coaster_mj.fem.drivers.fatigue", "run_fatigue")
    run_fatigue_fe(ctx.stage_dir("transient"), ctx.work, method="full", fatigue_file=ctx.input("fatigue"),
                   ride_dir=ctx.stage_dir("ride"), vehicle=ctx.vehicle, mesh_size=ctx.settings.mesh_size)


CALIBRATED = "thesis_calibrated"


def run_calibrated(ctx: Context) -> None:
    """The beam calibrated to the thesis (``[beam_section.variants.thesis_calibrated]``)
    on the same loads as the default beam: static (both loadcase sets), modal, and the fatigue
    margins quasi-statically on the ride's histories, beside the default beam's figures."""
    run_static_fe = _require("calibrated", "coaster_mj.fem.drivers.static", "run_static")
    run_modal_fe = _require("calibrated", "coaster_mj.fem.drivers.modal", "run_modal")
    quasi_static_fatigue = _require("calibrated", "coaster_mj.fem.fatigue_margin", "quasi_static_fatigue")
    build_system = _require("calibrated", "coaster_mj.fem.system", "build_system")
    factorization = _require("calibrated", "coaster_mj.fem.factor", "Factorization")
    lc = ctx.stage_dir("loadcases")
    # one assembly and one factorisation of the calibrated beam serve all three analyses
    ctx.progress(0.0, "assembly")
    model, system = build_system(ctx.vehicle, ctx.settings.mesh_size, CALIBRATED)
    factor = factorization(system.K)
    ctx.progress(0.2, "static")
    st = run_static_fe([lc / "conventional.csv", lc / "optimized.csv"], ctx.vehicle, mesh_size=ctx.settings.mesh_size,
                       variant=CALIBRATED, out=ctx.work / "static", model=model, factorization=factor)
    ctx.progress(0.4, "modal")
    md = run_modal_fe(ctx.work / "modal", ctx.vehicle, ctx.settings.n_modal, None, ctx.settings.mesh_size,
                      CALIBRATED, vtu=False, system=system, factor=factor)
    ctx.progress(0.6, "fatigue")
    fat = quasi_static_fatigue(ctx.stage_dir("ride"), ctx.vehicle, ctx.settings.mesh_size, CALIBRATED,
                               ctx.settings.sample_dt, fatigue_file=ctx.input("fatigue"),
                               configs=list(ctx.settings.configs), built=(model, system), factor=factor)
    sets = StaticSummary.from_dict(st, "calibrated/static").sets
    CalibratedSummary(variant=CALIBRATED, beam_mass_kg=st["beam_mass_kg"],
                      sigma_vm_max_pa={k: v.sigma_vm_max_pa for k, v in sets.items()},
                      disp_max_m={k: v.disp_max_m for k, v in sets.items()},
                      frequencies_hz=md["frequencies_hz"], fatigue=fat).write(ctx.work)


def run_replay(ctx: Context) -> None:
    """Rerun recording (published as OUT/ride.rrd): every configuration's ride on its timeline
    with the car's geometry and the shipped blueprint, and the beam's surface coloured by von
    Mises stress riding on each configuration's beam, in one recording (coaster_mj.viz). The
    beam's field per frame is the FE library's (coaster_mj.fem.stress_field): the transient
    stage's stress basis times the frame's loads, quasi-static, no solve."""
    write_replay = _require("replay", "coaster_mj.viz.replay", "write_replay")
    beam_replay, compare_to_transient = _require("replay", "coaster_mj.viz.beam", "beam_replay",
                                                 "compare_to_transient")
    read_stress_basis, basis_file = _require("replay", "coaster_mj.fem.stress_field", "read_stress_basis",
                                             "STRESS_BASIS_FILE")
    load_limits = _require("replay", "coaster_mj.accel.limits", "load_limits")
    if not ctx.settings.replay:
        ReplaySummary(written=False, reason="--no-replay").write(ctx.work)
        return
    transient = ctx.stage_dir("transient")
    beam = beam_replay(ctx.stage_dir("ride"), read_stress_basis(transient / basis_file), ctx.vehicle,
                       list(ctx.settings.configs), ctx.settings.replay_frame_s)
    # the EN 13814 limit lines of the recording: the limits the accel stage checks against
    write_replay(ctx.stage_dir("ride"), ctx.work / "ride.rrd", recording_id=f"ride-{ctx.stage_dir('ride').name}",
                 beam=beam, limits=load_limits(ctx.input("limits")))
    maxima = beam.maxima
    ReplaySummary(
        written=True, rrd="ride.rrd", bytes=(ctx.work / "ride.rrd").stat().st_size,
        configurations=[f.key for f in beam.frames],
        beam_frames_per_config={f.key: int(f.t.size) for f in beam.frames},
        beam_frame_s=ctx.settings.replay_frame_s, beam_surface_nodes=int(beam.field.points.shape[0]),
        beam_field=f"quasi-static u = K^-1 f(t) of the sampled loads, from the transient stage's "
                   f"stress basis ({basis_file})",
        beam_colour_scale_top_pa=max(float(m.max()) for m in maxima.values()),
        max_rel_diff_to_transient={f.key: compare_to_transient(
            f.t, maxima[f.key], transient / f.key / "steps_full.parquet") for f in beam.frames}).write(ctx.work)


def run_dynamics(ctx: Context) -> None:
    """Dynamic amplification (opt-in, ``--dynamics``): per configuration the realistic ride
    (compliant wheels over the irregular rails its vehicle file names) beside the ride stage's
    rigid ride: peak and RMS pivot and axle loads, running wheel loads, EN 13814 utilisation
    (filtered), the wheel-load spectrum, each with its factor beside EN 13814's 1.44; and the
    conventional and optimized loadcases of the realistic rides (the loadcases stage's library)
    on the static stage's beam (its library): sigma_max beside the static stage's; the fatigue
    margins of both rides, quasi-statically on the default beam (fem.fatigue_margin)."""
    dynamics_into, DynamicsSummary = _require("dynamics", "coaster_mj.loads.dynamics", "dynamics_into",  # noqa: N806
                                              "DynamicsSummary")
    if not ctx.settings.dynamics:
        DynamicsSummary(written=False, reason="opt-in: pipeline --dynamics").write(ctx.work)
        return
    load_vehicle = _require("dynamics", "coaster_mj.vehicle.definition", "load_vehicle")
    load_track = _require("dynamics", "coaster_mj.track", "load_track")
    load_ride_params = _require("dynamics", "coaster_mj.sim.ride", "load_ride_params")
    load_limits = _require("dynamics", "coaster_mj.accel.limits", "load_limits")
    make_loadcases, write_csv = _require("dynamics", "coaster_mj.loads.build", "make_loadcases", "write_csv")
    run_static_fe = _require("dynamics", "coaster_mj.fem.drivers.static", "run_static")
    real = ctx.input("realistic_vehicle")
    irr = next(iter(keys.INPUTS["irregularity"](ctx.track, ctx.vehicle)), None)
    ride = ctx.stage_dir("ride")
    # the ride parameters of the rigid ride (beside the run's vehicle file): the same ride
    summary = dynamics_into(ctx.work, {c: ride / config_key(c) for c in ctx.settings.configs}, load_vehicle(real),
                            load_track(ctx.track), load_ride_params([ctx.vehicle.parent]), irr,
                            progress=ctx.progress, limits=load_limits(ctx.input("limits")))
    ctx.progress(0.9, "loadcases and static FE of the realistic rides")
    veh = load_vehicle(ctx.vehicle)
    res = make_loadcases([ctx.work / "realistic"], ctx.settings.sample_dt, beam_mass=veh.bodies["beam"].mass)
    lc = ctx.work / "loadcases"
    lc.mkdir()
    sets = ("conventional", "optimized")
    files = [write_csv(lc / f"{n}.csv", getattr(res, n), "vehicle", n) for n in sets]
    # one assembly of the default beam for the static solve and the fatigue margins, on the
    # transient stage's load shapes K^-1 B of that beam (no factorisation here)
    build_system = _require("dynamics", "coaster_mj.fem.system", "build_system")
    load_load_shapes = _require("dynamics", "coaster_mj.fem.modal_io", "load_load_shapes")
    model, system = build_system(ctx.vehicle, ctx.settings.mesh_size)
    shapes = load_load_shapes(ctx.stage_dir("transient"), system.key())
    st = StaticSummary.from_dict(run_static_fe(files, ctx.vehicle, mesh_size=ctx.settings.mesh_size, model=model,
                                               load_shapes=ctx.stage_dir("transient")), "static")
    rigid = StaticSummary.read(ctx.stage_dir("static"))
    stress = {}
    for n in sets:
        a, b = rigid.set(n).sigma_vm_max_pa, st.set(n).sigma_vm_max_pa
        stress[n] = {"rigid_sigma_vm_max_pa": a, "realistic_sigma_vm_max_pa": b, "factor": b / a if a else None,
                     "n_loadcases": int(res.conventional["id"].size if n == "conventional" else
                                        res.optimized["id"].size)}
    # fatigue, quasi-statically on the default beam for both rides (the same method for the two:
    # the fatigue stage's transient of the rigid ride is not redone for the realistic one)
    ctx.progress(0.95, "fatigue margins of both rides")
    quasi_static_fatigue = _require("dynamics", "coaster_mj.fem.fatigue_margin", "quasi_static_fatigue")
    # (the realistic rides' histories name their own vehicle file: its beam is the default one)
    margins = [quasi_static_fatigue(d, v, ctx.settings.mesh_size, None, ctx.settings.sample_dt,
                                    fatigue_file=ctx.input("fatigue"), configs=list(ctx.settings.configs),
                                    built=(model, system), load_shapes=shapes).configurations
               for d, v in ((ride, ctx.vehicle), (ctx.work / "realistic", real))]
    fatigue = {}
    for key, rig in margins[0].items():
        rea = margins[1][key]
        row = {}
        for name, m in (("rigid", rig), ("realistic", rea)):
            h = getattr(m, m.governing.history)
            row[name] = {"reserve_factor": m.governing.reserve_factor, "utilisation_D": m.governing.utilisation_D,
                         "damage_uncut_per_year": h.damage_uncut_per_year, "max_range_pa": h.max_range_pa,
                         "history": m.governing.history}
        a, b = row["rigid"]["max_range_pa"], row["realistic"]["max_range_pa"]
        row["range_factor"] = b / a if a else None
        fatigue[key] = row
    dataclasses.replace(summary, stress=stress, fatigue=fatigue).write(ctx.work)
def run_flexible(ctx: Context, compare: str = "run_comparison") -> None:
    """Rigid ride + one-way FE transient against the coupled flexible ride, every configuration
    (coaster_mj.fem.flex_compare, its function ``compare``: a train's is
    ``run_train_comparison``): opt-in (``--flexible``), a second ride of each."""
    run_comparison = _require("flexible", "coaster_mj.fem.flex_compare", compare)
    FlexibleSummary = _require("flexible", "coaster_mj.fem.flex_compare", "FlexibleSummary")  # noqa: N806 (a class)
    if not ctx.settings.flexible:
        FlexibleSummary(written=False, reason="opt-in: --flexible not given").write(ctx.work)
        return
    run_comparison(ctx.stage_dir("ride"), ctx.work, ctx.vehicle, ctx.track, list(ctx.settings.configs),
                   fatigue_file=ctx.input("fatigue"), variant=ctx.input("flexible_beam"), progress=ctx.progress)


def run_report(ctx: Context) -> None:
    """The report (coaster_mj.report): HTML and Markdown from every stage's directory."""
    write_report = _require("report", "coaster_mj.report.build", "write_report")
    info = write_report(ctx.out, ctx.work, ctx.deps)
    ReportSummary(**info).write(ctx.work)


# reads: the external inputs of keys.INPUTS each stage's library opens (the ride's parameter
# files are looked up beside the vehicle file, else shipped: sim.ride.load_ride_params);
# cost: the stage's share of a run's work on the shipped defaults (scripts/bench/pipeline.py
# measures it), so that the transient, the longest chain, starts as soon as it can
STAGES: list[Stage] = [
    Stage(name="track", cost=1, title="Track (NL2 import, rails, sections)", run=run_track, reads=("track",)),
    Stage(name="model", cost=1, title="Vehicle model (generated MJCF)", run=run_model, deps=("track",),
          reads=("track", "vehicle"), settings=("configs",)),
    Stage(name="ride", cost=17, title="Ride simulation x configurations", run=run_ride, deps=("model",),
          reads=("track", "vehicle", "friction", "drag", "control"), settings=("configs",)),
    Stage(name="accel", cost=4, title="EN 13814 passenger accelerations", run=run_accel, deps=("ride",), reads=("limits", "astm_limits")),
    Stage(name="loadcases", cost=4, title="Load validation and loadcases", run=run_loadcases, deps=("ride",),
          reads=("vehicle",), settings=("sample_dt",)),
    # transient: the run's one factorisation of the beam's K; on it the modes (also the modal
    # stage's) and the static load shapes K^-1 B (the static stage's)
    Stage(name="transient", cost=60, title="FE transient: full, MSUP, mode acceleration", run=run_transient,
          deps=("ride",), reads=("vehicle",), settings=("mesh_size", "sample_dt", "modes", "n_modal")),
    Stage(name="modal", cost=2, title="FE modal analysis", run=run_modal, deps=("transient",), reads=("vehicle",),
          settings=("mesh_size", "n_modal")),
    Stage(name="static", cost=3, title="FE static (conventional, optimized)", run=run_static,
          deps=("loadcases", "transient"), reads=("vehicle",), settings=("mesh_size",)),
    # fatigue: the margins' quasi-static stresses from the transient's stress basis (no new
    # factorisation), on the ride's loads
    Stage(name="fatigue", cost=5, title="Fatigue (rainflow, Miner, margins)", run=run_fatigue, deps=("transient", "ride"),
          reads=("vehicle", "fatigue"), settings=("mesh_size",)),
    Stage(name="calibrated", cost=25, title="Beam calibrated to the thesis: static, modal, fatigue", run=run_calibrated,
          deps=("loadcases", "ride"), reads=("vehicle", "fatigue"),
          settings=("mesh_size", "n_modal", "sample_dt", "configs")),
    # replay: the rides, the transient's stress basis and full-transient maxima (its mesh
    # enters through the transient's output hash)
    # dynamics: opt-in (--dynamics); the realistic rides beside the ride stage's rigid ones
    Stage(name="dynamics", cost=17, title="Dynamic amplification (compliant wheels, irregular rails)",
          run=run_dynamics, deps=("ride", "static", "transient"),
          reads=("track", "vehicle", "realistic_vehicle", "irregularity", "friction", "drag", "control", "limits",
                 "fatigue"),
          settings=("dynamics", "configs", "sample_dt", "mesh_size")),
    Stage(name="replay", cost=2, title="Replay recording (rerun)", run=run_replay, deps=("ride", "transient"),
          reads=("track", "vehicle", "limits"), settings=("replay", "replay_frame_s", "configs")),
    # flexible: opt-in (--flexible); a coupled ride of every configuration beside the rigid one
    Stage(name="flexible", cost=1, title="Rigid vs flexible beam (coupled ride)", run=run_flexible, deps=("ride",),
          reads=("track", "vehicle", "friction", "drag", "control", "fatigue", "flexible_beam"),
          settings=("configs", "flexible")),
]

REPORT = Stage(name="report", title="Report (HTML, Markdown)", run=run_report, deps=tuple(s.name for s in STAGES),
               reads=("thesis_reference", "steel_strength"), needs_all=False)
