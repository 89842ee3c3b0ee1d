"""CLI wrapper of the replay: ``coaster-mj replay RUN_DIR [--rrd FILE] [--spawn]`` (rerun)."""

from __future__ import annotations

from pathlib import Path

import typer


def replay(
    run_dir: Path = typer.Argument(..., metavar="RUN_DIR",
                                   help="Ride results: a config directory or a parent with config_* directories."),
    rrd: Path | None = typer.Option(None, "--rrd", metavar="FILE", help="Recording to write (default RUN_DIR/ride.rrd)."),
    spawn: bool = typer.Option(False, "--spawn", help="Open the rerun viewer on the recording."),
    every: int = typer.Option(1, "--every", help="Use every n-th recorded row."),
) -> None:
    """Write a rerun recording of a ride: track, car bodies, force arrows, time series.

    RUN_DIR may also be a pipeline directory (rides under RUN_DIR/ride/): with --spawn and no
    --rrd its existing RUN_DIR/ride.rrd is opened as it is.
    """
    from coaster_mj.viz.replay import open_viewer, write_replay  # lazy: rerun, mujoco: ~1 s

    pipeline_rrd = run_dir / "ride.rrd"
    if spawn and rrd is None and (run_dir / "ride").is_dir() and pipeline_rrd.is_file():
        open_viewer(pipeline_rrd)
        typer.echo(f"opened {pipeline_rrd}")
        return
    path = write_replay(run_dir, rrd, every=every, spawn=spawn)
    typer.echo(f"wrote {path}")
