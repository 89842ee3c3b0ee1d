"""CLI wrapper of the sweep stage: ``coaster-mj sweep SWEEP.toml --out DIR`` (issue 18)."""

from __future__ import annotations

from pathlib import Path

import typer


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
                                   "max utilisation) as ride results in OUT/governing/config_<case>/ for "
                                   "'coaster-mj fem transient' and 'fem fatigue'."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress on stderr."),
) -> None:
    """Run every operating case (ride + EN 13814 + load samples) as Dask tasks; envelopes and report."""
    from coaster_mj.sweep.driver import run_sweep

    r = run_sweep(sweep_file, out, scheduler=scheduler, workers=workers, limit=limit, progress=not quiet,
                  governing=governing)
    typer.echo(f"{r.n_cases} cases: {r.n_ok} ok, {r.n_failed} failed, {r.n_error} errors "
               f"({r.n_run} run now, {r.n_skipped} finished before) in {r.wall_s:.1f} s; wrote {out}")
