"""The stage graph of a train (:func:`train_stages`, :data:`TRAIN_REPORT`): track, the train's
model, its ride, EN 13814 of every car, the modal analysis once per beam, then per car
(OUT/cars/car_K/<stage>) the loadcases, static, transient and fatigue of that car's ride with
the single car's adapters (``graphs.car``; their ``ctx.stage_dir`` the car's through
``Stage.aliases``, their ``ctx.vehicle`` the car file through ``Stage.sources``), and the
whole train's replay.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from coaster_mj.contract import config_key
from coaster_mj.errors import CoasterError
from coaster_mj.pipeline.graph import Context, Stage
from coaster_mj.pipeline.graphs.car import STAGES, _start_s, _track_inputs, run_flexible
from coaster_mj.pipeline.libs import require as _require
from coaster_mj.pipeline.stage_summaries import ReplaySummary, ReportSummary

# the stages that run once per car, each in OUT/cars/car_K/<stage>
CAR_STAGES = ("loadcases", "static", "transient", "fatigue")


def car_stage(car: str, name: str) -> str:
    """The graph name (and directory below OUT) of a per-car stage: ``cars/car_2/static``."""
    return f"cars/{car}/{name}"


def run_train_ride(ctx: Context) -> None:
    """The train's ride (coaster_mj.sim.train_run): the whole train through
    the cycle per configuration (the configurations in parallel processes, as a single car's);
    OUT/ride/car_K is each car's complete single-car ride directory, which every per-car stage
    reads as a single car's OUT/ride."""
    simulate_train = _require("ride", "coaster_mj.sim.train_run", "simulate_train")
    ctx.progress(None, f"{len(ctx.settings.configs)} configurations")
    simulate_train(ctx.track.resolve(), ctx.vehicle.resolve(), list(ctx.settings.configs), ctx.work,
                   workers=ctx.settings.workers or None, progress=False)
    cfgs = json.loads((ctx.work / "summary.json").read_text()).get("configurations", {})
    bad = [k for k, v in cfgs.items() if not v.get("completed_cycle", False)]
    if bad:
        raise CoasterError(f"stage ride: {', '.join(bad)} did not complete the ride cycle "
                           f"(see {ctx.stage_dir('ride')}/summary.json)")


def run_model_train(ctx: Context) -> None:
    """The train's model: one MJCF per configuration with every car and the
    drawbars (coaster_mj.vehicle.model_file.write_train_model), loadable stand-alone."""
    load_train = _require("model", "coaster_mj.vehicle.train", "load_train")
    write_train_model = _require("model", "coaster_mj.vehicle.model_file", "write_train_model")
    load_track = _require("model", "coaster_mj.track", "load_track")
    load_beam_params = _require("model", "coaster_mj.fem.beam", "load_beam_params")
    ModelSummary = _require("model", "coaster_mj.vehicle.summary", "ModelSummary")  # noqa: N806 (a class)
    train, track = load_train(ctx.vehicle), load_track(ctx.track)
    load_beam_params(train.car_path)      # the car's [beam_section] refused here, before any riding
    per = {}
    for k, cfg in enumerate(ctx.settings.configs):
        ctx.progress(k / len(ctx.settings.configs), f"config {cfg}")
        per[config_key(cfg)] = write_train_model(train, track, cfg, ctx.work / config_key(cfg), s0=_start_s(track),
                                                 track_source=str(ctx.track))
    ModelSummary(configurations=per, input_hashes={"vehicle": train.sha256, **_track_inputs(ctx.track)}).write(ctx.work)


def run_accel_train(ctx: Context) -> None:
    """EN 13814 of every seat of every car: each car's assessment in
    accel/car_K/ as a single car's, the train's verdict and governing car and seat in
    accel/summary.json (coaster_mj.accel.train)."""
    check_train, write_train_results = _require("accel", "coaster_mj.accel.train", "check_train",
                                                "write_train_results")
    load_limits = _require("accel", "coaster_mj.accel.limits", "load_limits")
    write_train_results(check_train(ctx.stage_dir("ride"), load_limits(ctx.input("limits"))), ctx.work)


def run_replay_train(ctx: Context) -> None:
    """Rerun recording of the whole train (published as OUT/ride.rrd): every car's bodies on
    each configuration's timeline (coaster_mj.viz.replay.write_train_replay), each car's beam
    coloured by its own von Mises field (its transient stage's stress basis times the car's
    loads, quasi-static, as for a single car)."""
    write_train_replay = _require("replay", "coaster_mj.viz.replay", "write_train_replay")
    beam_replay, compare_to_transient = _require("replay", "coaster_mj.viz.beam", "beam_replay",
                                                 "compare_to_transient")
    read_stress_basis, basis_file = _require("replay", "coaster_mj.fem.stress_field", "read_stress_basis",
                                             "STRESS_BASIS_FILE")
    train_cars = _require("replay", "coaster_mj.sim.train_dirs", "train_cars")
    load_limits = _require("replay", "coaster_mj.accel.limits", "load_limits")
    if not ctx.settings.replay:
        ReplaySummary(written=False, reason="--no-replay").write(ctx.work)
        return
    ride = ctx.stage_dir("ride")
    beams = {car: beam_replay(d, read_stress_basis(ctx.stage_dir(car_stage(car, "transient")) / basis_file),
                              ctx.vehicle, list(ctx.settings.configs), ctx.settings.replay_frame_s)
             for car, d in train_cars(ride).items()}
    write_train_replay(ride, ctx.work / "ride.rrd", recording_id=f"ride-{ride.name}", beams=beams,
                       limits=load_limits(ctx.input("limits")))
    ReplaySummary(
        written=True, rrd="ride.rrd", bytes=(ctx.work / "ride.rrd").stat().st_size,
        configurations=[f.key for f in next(iter(beams.values())).frames],
        beam_frames_per_config={f.key: int(f.t.size) for f in next(iter(beams.values())).frames},
        beam_frame_s=ctx.settings.replay_frame_s,
        beam_surface_nodes=int(next(iter(beams.values())).field.points.shape[0]),
        beam_field=f"per car: quasi-static u = K^-1 f(t) of the car's sampled loads, from its transient "
                   f"stage's stress basis (cars/car_K/transient/{basis_file})",
        beam_colour_scale_top_pa=max(float(m.max()) for b in beams.values() for m in b.maxima.values()),
        max_rel_diff_to_transient={f"{car}/{f.key}": compare_to_transient(
            f.t, b.maxima[f.key], ctx.stage_dir(car_stage(car, "transient")) / f.key / "steps_full.parquet")
            for car, b in beams.items() for f in b.frames},
        cars=list(beams)).write(ctx.work)


def run_report_train(ctx: Context) -> None:
    """The report of a train's run: the train's section, every car's sections (coaster_mj.report)."""
    write_report = _require("report", "coaster_mj.report.build", "write_report")
    info = write_report(ctx.out, ctx.work, ctx.deps, train=True)
    ReportSummary(**info).write(ctx.work)


def car_couplings(cars: list[str]) -> dict[str, tuple[str, ...]]:
    """Each car's couplings in train order (car 1 leads): the lead car only its rear drawbar, the
    last only its front one, the cars between both (the ride's coupling columns, and so the
    coupling pilots of the car's beam FE: coaster_mj.fem.history.histories_couplings)."""
    n = len(cars)
    return {c: tuple(e for e, on in (("front", k > 1), ("rear", k < n)) if on) for k, c in enumerate(cars, 1)}


def modal_dir(couplings: tuple[str, ...], lead: tuple[str, ...]) -> str:
    """Where a train's modal stage writes the modes of a beam with ``couplings``: OUT/modal for
    the lead car's beam, OUT/modal/couplings_<ends> for another set of coupling pilots."""
    return "modal" if couplings == lead else f"modal/couplings_{'_'.join(couplings) or 'none'}"


def run_modal_train(ctx: Context) -> None:
    """FE modal analysis of a train's beams: every car has the car file's
    beam, but a train car's beam FE carries a pilot node at each of its couplings (the lead
    car: rear, the last car: front, the others both), so the modes are computed once per
    distinct set of coupling pilots (at most three beams for any N), the lead car's in OUT/modal,
    the others in OUT/modal/couplings_<ends>; each car's transient reuses its beam's."""
    run_modal_fe = _require("modal", "coaster_mj.fem.drivers.modal", "run_modal")
    load_train = _require("modal", "coaster_mj.vehicle.train", "load_train")
    train = load_train(ctx.vehicle)
    sets = car_couplings([f"car_{k}" for k in range(1, train.n_cars + 1)])
    lead = sets["car_1"]
    for couplings in dict.fromkeys(sets.values()):          # distinct, in train order: the lead car's first
        ctx.progress(None, f"couplings {', '.join(couplings) or 'none'}")
        # the lead car's beam first, into the (still empty) stage directory itself
        where = ctx.work.joinpath(*Path(modal_dir(couplings, lead)).parts[1:])
        run_modal_fe(where, train.car_path, ctx.settings.n_modal, None, ctx.settings.mesh_size, couplings=couplings)


def run_flexible_train(ctx: Context) -> None:
    """Rigid train ride + one-way FE transient against the coupled flexible train ride, every
    car of every configuration (coaster_mj.fem.flex_compare): opt-in (``--flexible``)."""
    run_flexible(ctx, compare="run_train_comparison")


# the train's report reads the track too (the ride sheet of each car's EN 13814 section)
TRAIN_REPORT = Stage(name="report", title="Report (HTML, Markdown)", run=run_report_train,
                     reads=("track", "thesis_reference", "steel_strength"), needs_all=False)



def train_stages(cars: list[str], car_file: Path, train_file: Path | None = None) -> list[Stage]:
    """The stage graph of a train: track, the train's model, its ride, EN 13814 of every car,
    the modal analysis once per beam (:func:`run_modal_train`), then per car (OUT/cars/car_K/
    <stage>) the loadcases, static, transient and fatigue of that car's ride as for a single car
    (the same adapters, their ``ctx.stage_dir`` the car's: ``Stage.aliases``), and the whole train's
    replay. The calibrated beam's stage is a single car's study and does not run for
    a train. ``train_file``: read by the per-car transient and fatigue and the replay besides the
    car file (the load histories' check that the car's ride is of a train of this car)."""
    read = (Path(train_file),) if train_file is not None else ()
    by = {s.name: s for s in STAGES}
    graph = [by["track"],
             Stage(name="model", title="Train model (one generated MJCF: every car, the drawbars)",
                   run=run_model_train, deps=("track",), reads=("track", "vehicle", "car"), settings=("configs",)),
             Stage(name="ride", title="Train ride simulation x configurations", run=run_train_ride, deps=("model",),
                   reads=("track", "vehicle", "car", "car_params"), settings=("configs",)),
             Stage(name="accel", title="EN 13814: every seat of every car", run=run_accel_train, deps=("ride",),
                   reads=("limits", "astm_limits")),
             Stage(name="modal", title="FE modal analysis (one per beam: lead, middle, last car)", run=run_modal_train,
                   reads=("vehicle", "car"), settings=("mesh_size", "n_modal"))]
    sets = car_couplings(cars)
    for car in cars:
        aliases = {"ride": f"ride/{car}", "modal": modal_dir(sets[car], sets[cars[0]]),
                   **{name: car_stage(car, name) for name in CAR_STAGES}}
        # in the order of their dependencies; each car's transient reuses its beam's modes (the
        # modal stage above) and factorises the car's beam once for itself and its static stage
        for name in ("loadcases", "transient", "static", "fatigue"):
            base = by[name]
            deps = base.deps + (("modal",) if name == "transient" else ())
            graph.append(dataclasses.replace(
                base, name=car_stage(car, name), title=f"{base.title}: {car}", sources={"vehicle": Path(car_file)},
                aliases=aliases, deps=tuple(car_stage(car, d) if d in CAR_STAGES else d for d in deps),
                reads=base.reads + (read if name in ("transient", "fatigue") else ())))
    # the replay draws every car's bodies of the ride and its beam (the car file's)
    graph.append(Stage(name="replay", title="Replay recording of the train (rerun)", run=run_replay_train,
                       deps=("ride", *(car_stage(c, "transient") for c in cars)), reads=("track", "vehicle", "limits", *read),
                       settings=("replay", "replay_frame_s", "configs"), sources={"vehicle": Path(car_file)}))
    # flexible: opt-in (--flexible); the coupled train ride beside the rigid one, every car
    graph.append(Stage(name="flexible", title="Rigid vs flexible beam (coupled train ride)", run=run_flexible_train,
                       deps=("ride",), reads=("track", "vehicle", "car", "car_params", "fatigue", "flexible_beam"),
                       settings=("configs", "flexible")))
    return graph
