"""The stage graph of ``pipeline --sweep`` (:data:`SWEEP_STAGES`, :data:`SWEEP_REPORT`): the
sweep stage (every operating case as a Dask task, coaster_mj.sweep.driver) replaces model,
ride, accel and loadcases (its cases build their own models; it reads the sweep file and,
through it, the track, vehicle, ride parameters and limits: keys.sweep_files); static and
transient read its envelope and governing rides, the replay (of the four configurations) is
not made. Track and modal are the single car's stages (``graphs.car``).
"""

from __future__ import annotations

import json

from coaster_mj.errors import CoasterError
from coaster_mj.pipeline.graph import Context, Stage
from coaster_mj.pipeline.graphs.car import STAGES
from coaster_mj.pipeline.libs import require as _require
from coaster_mj.pipeline.stage_summaries import ReportSummary
from coaster_mj.sweep.summary import SweepStageSummary

SWEEP_STORE = ".pipeline/sweep"   # under OUT: the resumable case store of the sweep stage


def run_sweep_stage(ctx: Context) -> None:
    """Operating-case sweep in place of the configurations' rides, EN 13814 check and
    loadcases: every case of the sweep file as a Dask task (coaster_mj.sweep.driver), resumed
    from the case store OUT/.pipeline/sweep (cases keyed by their inputs and code), the envelope
    loadcases of the union of all cases' load samples, and the governing cases (max |F_pivot|,
    max utilisation) rerun as full rides in governing/config_<case>/ for the transient stage."""
    run_sweep = _require("sweep", "coaster_mj.sweep.driver", "run_sweep")
    write_html = _require("sweep", "coaster_mj.report.sweep_page", "write_html")
    export_sweep = _require("sweep", "coaster_mj.sweep.export", "export_sweep")
    store = ctx.out / SWEEP_STORE
    done = []

    def step(row: dict) -> None:
        done.append(row["status"])
        ctx.progress(None, f"{len(done)} cases run, {done.count('failed')} failed")

    r = run_sweep(ctx.input_sweep(), store, workers=ctx.settings.workers or None, progress=False,
                  on_result=step, governing=True, render=write_html)
    if r.n_error:       # a case that raised is a software error: the stage fails, the store keeps the rest
        raise CoasterError(f"sweep: {r.n_error} of {r.n_cases} cases raised an error (not a physical result; "
                           f"their reason in {store}/cases.parquet); a rerun retries them")
    gov = export_sweep(store, ctx.work)
    env = json.loads((ctx.work / "envelope.json").read_text())
    SweepStageSummary.from_dict({
        "name": env.get("name"), "sweep_hash": env.get("sweep_hash"), "n_cases": r.n_cases,
        "status": env["status"], "cases_run_now": r.n_run, "cases_from_store": r.n_skipped,
        "worst_per_seat": env["worst_per_seat"], "loadcases": env.get("loadcases"),
        "governing": gov, "store": SWEEP_STORE, "input_hashes": env.get("input_hashes") or {}},
        str(ctx.work)).write(ctx.work)


def run_static_sweep(ctx: Context) -> None:
    """FE static of the sweep's envelope loadcases (conventional and optimized of the
    union of every case's load samples), as the pipeline's static stage solves the four
    configurations' sets."""
    run_static_fe = _require("static", "coaster_mj.fem.drivers.static", "run_static")
    env = ctx.stage_dir("sweep") / "envelope"
    run_static_fe([env / "conventional.csv", env / "optimized.csv"], ctx.vehicle, mesh_size=ctx.settings.mesh_size,
                  out=ctx.work, vtu="governing")


def run_transient_sweep(ctx: Context) -> None:
    """FE dynamics of the sweep's governing cases: their full rides (sweep/governing/
    config_<case>, a ride results directory) through the transient stage's own call."""
    run_transient_fe = _require("transient", "coaster_mj.fem.drivers.transient", "run_transient")
    run_transient_fe(ctx.stage_dir("sweep") / "governing", ctx.work, dt=ctx.settings.sample_dt,
                     methods=("full", "msup", "msup-ma"), modes=ctx.settings.modes, vehicle=ctx.vehicle,
                     mesh_size=ctx.settings.mesh_size, plots=True,
                     worst_field=True, modal_dir=ctx.stage_dir("modal"), workers=ctx.cores)


def run_fatigue_sweep(ctx: Context) -> None:
    """Fatigue of the sweep's governing cases (their rides: sweep/governing)."""
    run_fatigue_fe = _require("fatigue", "coaster_mj.fem.drivers.fatigue", "run_fatigue")
    run_fatigue_fe(ctx.stage_dir("transient"), ctx.work, method="full", fatigue_file=ctx.input("fatigue"),
                   ride_dir=ctx.stage_dir("sweep") / "governing", vehicle=ctx.vehicle,
                   mesh_size=ctx.settings.mesh_size)


def run_report_sweep(ctx: Context) -> None:
    """The report of a sweep run: the sweep's envelope in place of the configurations' sections."""
    write_report = _require("report", "coaster_mj.report.build", "write_report")
    info = write_report(ctx.out, ctx.work, ctx.deps, sweep=True)
    ReportSummary(**info).write(ctx.work)


_BY_NAME = {s.name: s for s in STAGES}
SWEEP_STAGES: list[Stage] = [
    _BY_NAME["track"],
    Stage(name="sweep", title="Operating-case sweep (Dask): cases, envelope, governing rides", run=run_sweep_stage,
          reads=("sweep",)),
    Stage(name="static", title="FE static of the sweep's envelope loadcases", run=run_static_sweep, deps=("sweep",),
          reads=("vehicle",), settings=("mesh_size",)),
    # the modes first: the governing cases' transient reuses them
    Stage(name="modal", cost=15, title="FE modal analysis", run=_BY_NAME["modal"].run, reads=("vehicle",),
          settings=("mesh_size", "n_modal")),
    Stage(name="transient", title="FE transient of the governing cases: full, MSUP, mode acceleration",
          run=run_transient_sweep, deps=("sweep", "modal"), reads=("vehicle",),
          settings=("mesh_size", "sample_dt", "modes")),
    Stage(name="fatigue", title="Fatigue of the governing cases (rainflow, Miner, margins)", run=run_fatigue_sweep,
          deps=("transient", "sweep"), reads=("vehicle", "fatigue"), settings=("mesh_size",)),
]
SWEEP_REPORT = Stage(name="report", title="Report (HTML, Markdown)", run=run_report_sweep,
                     deps=tuple(s.name for s in SWEEP_STAGES), reads=("thesis_reference", "steel_strength"), needs_all=False)
