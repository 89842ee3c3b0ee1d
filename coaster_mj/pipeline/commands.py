"""``coaster-mj pipeline`` (the whole analysis on the shipped defaults) and ``coaster-mj sweep``
(an operating-case sweep with its report page): thin typer layers over ``run.py`` and ``sweep.py``."""

from __future__ import annotations

from pathlib import Path

import typer

from coaster_mj.errors import CoasterError
from coaster_mj.pipeline.inputs import DEFAULT_TRACK, DEFAULT_TRAIN_TRACK, DEFAULT_VEHICLE, resolve_inputs


def _ints(text: str, name: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise CoasterError(f"{name}: expected comma-separated integers, got '{text}'") from None


def pipeline(
    track: Path = typer.Option(None, "--track", show_default=False,
                               help=f"Track directory (track.csv + sections.toml) or NL2 CSV [default: "
                                    f"{DEFAULT_TRACK}; a train file: {DEFAULT_TRAIN_TRACK}; with --sweep: the "
                                    "sweep file's]."),
    vehicle: Path = typer.Option(None, "--vehicle", show_default=False,
                                 help=f"Vehicle definition TOML, or a train file (e.g. models/spinning_train.toml) "
                                      f"[default: {DEFAULT_VEHICLE}; with --sweep: the sweep file's]."),
    sweep: Path = typer.Option(None, "--sweep", metavar="SWEEP.toml",
                               help="Run this operating-case sweep (see 'coaster-mj sweep') in place of the "
                                    "configurations: its envelope loadcases go to static, its governing cases "
                                    "to transient and fatigue. --configs does not apply."),
    out: Path = typer.Option(Path("out"), "--out", help="Pipeline directory: one sub-directory per stage."),
    force: bool = typer.Option(False, "--force", help="Rerun every stage even if its inputs are unchanged."),
    quiet: bool = typer.Option(False, "--quiet", help="Plain log lines instead of the live progress display."),
    until: str = typer.Option(None, "--until", help="Run only up to this stage (and what it needs)."),
    configs: str = typer.Option(None, "--configs", show_default=False,
                                help="Occupancy configurations to ride [default: 1,2,3,4; a train file: "
                                     "its configurations (occupancy patterns)]."),
    mesh_size: float = typer.Option(None, "--mesh-size", help="FE element size in metres (default: the vehicle file's)."),
    no_replay: bool = typer.Option(False, "--no-replay", help="Do not write the rerun recording."),
    dynamics: bool = typer.Option(False, "--dynamics",
                                  help="Also ride the realistic car (compliant wheels, irregular rails) per "
                                       "configuration: the dynamic amplification table (OUT/dynamics)."),
    flexible: bool = typer.Option(False, "--flexible",
                                  help="Run the rigid-vs-flexible comparison stage: every configuration ridden "
                                       "again with the chassis beam flexible (a second ride each)."),
    jobs: int = typer.Option(None, "--jobs", "-j", min=1, show_default=False,
                             help="Stages run at once, each in a process of its own [default: the machine's "
                                  "cores]; 1: one after the other. The results do not depend on it."),
) -> None:
    """Run model build, rides, EN 13814, loadcases, FE static/modal/transient/MSUP, fatigue, report.

    A train file (--vehicle models/spinning_train.toml) runs the train's ride and every car's
    EN 13814, loadcases, static, transient and fatigue (OUT/cars/car_K/), the modal analysis once."""
    # the stages' libraries and the report load when the command runs, not for --help
    from coaster_mj.pipeline.graph import Settings  # lazy: stage libraries, not for --help
    from coaster_mj.pipeline.preflight import check_parameter_files  # lazy: stage libraries, not for --help
    from coaster_mj.pipeline.run import run_pipeline, stage_graph  # lazy: stage libraries, not for --help
    from coaster_mj.pipeline.runner import Reporter  # lazy: stage libraries, not for --help
    from coaster_mj.pipeline.train import train_run  # lazy: stage libraries, not for --help

    # before the live display: one error line (a bad sweep file, or a late stage's parameter file)
    track, vehicle, sweep = resolve_inputs(track, vehicle, sweep)
    train = train_run(vehicle) if sweep is None else None
    default = "1,2,3,4" if train is None else ",".join(map(str, train.configs))
    settings = Settings(configs=_ints(configs if configs is not None else default, "--configs"),
                        mesh_size=mesh_size, replay=not no_replay, dynamics=dynamics, flexible=flexible)
    check_parameter_files(vehicle, out)
    if quiet:
        reporter = Reporter()
    else:
        from coaster_mj.pipeline.display import RichReporter  # lazy: rich's live display

        reporter = RichReporter(stage_graph(sweep is not None, until, train))
    with reporter:
        summary = run_pipeline(track, vehicle, out, settings, force, until, reporter, sweep=sweep, jobs=jobs)
    typer.echo(f"pipeline complete in {summary['wall_s']:.1f} s: {out / 'report.html'}")



def sweep(
    sweep_file: Path = typer.Argument(..., metavar="SWEEP.toml", help="Sweep file: base track and vehicle, factors."),
    out: Path = typer.Option(..., "--out", help="Output directory (cases.parquet, samples/, envelope/, "
                                                "report.html); rerunning resumes it."),
    scheduler: str | None = typer.Option(None, "--scheduler", metavar="ADDRESS",
                                         help="Address of a running Dask scheduler (e.g. tcp://host:8786); "
                                              "default: a LocalCluster on this machine."),
    workers: int | None = typer.Option(None, "--workers", min=1,
                                       help="LocalCluster worker processes (default: one per core)."),
    limit: int | None = typer.Option(None, "--limit", min=1, help="Only the first K cases of the design."),
    governing: bool = typer.Option(False, "--governing", help="Also rerun the governing cases (max |F_pivot|, "
                                   "max utilisation) as ride results in OUT/governing/config_<case>/ (a train: "
                                   "OUT/governing/car_K/config_<case>/) for 'coaster-mj fem transient' and "
                                   "'fem fatigue'."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress on stderr."),
) -> None:
    """Run every operating case (ride + EN 13814 + load samples) as Dask tasks; envelopes and report."""
    from coaster_mj.pipeline.sweep import run_sweep  # lazy: Dask and the ride models, not for --help

    r = run_sweep(sweep_file, out, scheduler=scheduler, workers=workers, limit=limit, progress=not quiet,
                  governing=governing)
    typer.echo(f"{r.n_cases} cases: {r.n_ok} ok, {r.n_failed} failed, {r.n_error} errors "
               f"({r.n_run} run now, {r.n_skipped} finished before) in {r.wall_s:.1f} s; wrote {out}")
    if r.n_error:       # a case that raised: a software error, not a physical result (a stall is "failed")
        typer.echo(f"error: {r.n_error} of {r.n_cases} cases raised an error (not a physical result; "
                   f"see their reason in {out}/cases.parquet); a rerun retries them", err=True)
        raise typer.Exit(1)
