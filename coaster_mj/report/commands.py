"""``coaster-mj pipeline``: the whole analysis on the shipped defaults (a thin typer layer)."""

from __future__ import annotations

from pathlib import Path

import typer

from coaster_mj.report.pipeline import DEFAULT_TRACK, DEFAULT_VEHICLE, Reporter, Settings, run_pipeline


def _ints(text: str, name: str) -> tuple[int, ...]:
    from coaster_mj.errors import CoasterError

    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise CoasterError(f"{name}: expected comma-separated integers, got '{text}'") from None


def pipeline(
    track: Path = typer.Option(None, "--track", show_default=False,
                               help=f"Track directory (track.csv + sections.toml) or NL2 CSV [default: "
                                    f"{DEFAULT_TRACK}; with --sweep: the sweep file's]."),
    vehicle: Path = typer.Option(None, "--vehicle", show_default=False,
                                 help=f"Vehicle definition TOML [default: {DEFAULT_VEHICLE}; with --sweep: the "
                                      "sweep file's]."),
    sweep: Path = typer.Option(None, "--sweep", metavar="SWEEP.toml",
                               help="Run this operating-case sweep (see 'coaster-mj sweep') in place of the "
                                    "configurations: its envelope loadcases go to static, its governing cases "
                                    "to transient and fatigue. --configs does not apply."),
    out: Path = typer.Option(Path("out"), "--out", help="Pipeline directory: one sub-directory per stage."),
    force: bool = typer.Option(False, "--force", help="Rerun every stage even if its inputs are unchanged."),
    quiet: bool = typer.Option(False, "--quiet", help="Plain log lines instead of the live progress display."),
    until: str = typer.Option(None, "--until", help="Run only up to this stage (and what it needs)."),
    configs: str = typer.Option("1,2,3,4", "--configs", help="Occupancy configurations to ride."),
    mesh_size: float = typer.Option(None, "--mesh-size", help="FE element size in metres (default: the vehicle file's)."),
    no_replay: bool = typer.Option(False, "--no-replay", help="Do not write the rerun recording."),
) -> None:
    """Run model build, rides, EN 13814, loadcases, FE static/modal/transient/MSUP, fatigue, report."""
    from coaster_mj.report.pipeline import resolve_inputs
    from coaster_mj.report.preflight import check_parameter_files

    settings = Settings(configs=_ints(configs, "--configs"), mesh_size=mesh_size, replay=not no_replay)
    # before the live display: one error line (a bad sweep file, or a late stage's parameter file)
    track, vehicle, sweep = resolve_inputs(track, vehicle, sweep)
    check_parameter_files(vehicle)
    if quiet:
        reporter = Reporter()
    else:
        from coaster_mj.report.display import RichReporter
        from coaster_mj.report.pipeline import stage_graph

        reporter = RichReporter(stage_graph(sweep is not None, until))
    with reporter:
        summary = run_pipeline(track, vehicle, out, settings, force, until, reporter, sweep=sweep)
    typer.echo(f"pipeline complete in {summary['wall_s']:.1f} s: {out / 'report.html'}")
