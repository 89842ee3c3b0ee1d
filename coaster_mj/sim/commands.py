"""``coaster-mj simulate`` (thesis §2.3-§2.6): a typer layer over
:func:`coaster_mj.sim.configs.simulate_configs`; bad input raises CoasterError (exit status 2)."""

from __future__ import annotations

from pathlib import Path

import typer

from coaster_mj.errors import CoasterError
from coaster_mj.io.defaults import DEFAULT_TRACK, DEFAULT_TRAIN_TRACK, DEFAULT_VEHICLE, resolve_vehicle_track
from coaster_mj.params import check_option


def parse_configs(value: str, known=(1, 2, 3, 4)) -> list[int]:
    """'1'..'4' or 'all' -> list of configuration numbers; anything else is a CoasterError."""
    v = value.strip().lower()
    if v == "all":
        return list(known)
    try:
        n = int(v)
    except ValueError:
        n = None
    if n not in known:
        raise CoasterError(f"--config: unknown occupancy configuration {value!r} "
                           f"(use one of {', '.join(map(str, known))} or all)")
    return [n]


def simulate(
    track: Path = typer.Option(None, "--track", metavar="DIR", show_default=False,
                               help=f"Track directory (track.csv + sections.toml) or NL2 CSV [default: "
                                    f"{DEFAULT_TRACK}; a train file: {DEFAULT_TRAIN_TRACK}]."),
    vehicle: Path = typer.Option(DEFAULT_VEHICLE, "--vehicle", metavar="TOML",
                                 help="Vehicle definition (a car or a train file)."),
    config: str = typer.Option("all", "--config", metavar="{1,2,3,4,all}",
                               help="Occupancy configuration (thesis Fig. 2.15), or all four in parallel."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="Results directory (config_N/ per configuration)."),
    dt_out: float = typer.Option(0.01, "--dt-out", help="Output interval of timeseries.parquet [s]."),
    workers: int = typer.Option(0, "--workers", help="Parallel processes for several configurations "
                                                     "(0: one per configuration)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
    no_friction: bool = typer.Option(False, "--no-friction", help="Study: no rolling or bearing friction."),
    no_drag: bool = typer.Option(False, "--no-drag", help="Study: no air drag."),
) -> None:
    """Simulate the full ride cycle and write timeseries.parquet, model.xml, summary.json per configuration
    (a train file: every car's, in car_K/, and the drawbar forces)."""
    from coaster_mj.sim.configs import simulate_configs  # lazy: CLI start-up time
    from coaster_mj.vehicle.train import is_train_file, load_train  # lazy: CLI start-up time

    # the defaults are relative to the source tree when the current directory lacks them
    track, vehicle = resolve_vehicle_track(track, vehicle)
    check_option("dt_out", dt_out, "--dt-out")
    if is_train_file(vehicle):
        _simulate_train(track, vehicle, config, out, dt_out, load_train(vehicle), quiet, no_friction, no_drag,
                        workers)
        return
    configs = parse_configs(config)
    summary = simulate_configs(track, vehicle, configs, out, dt_out=dt_out, workers=workers or None,
                               progress=not quiet, friction=not no_friction, drag=not no_drag)
    rows = []
    for key, s in summary.configurations.items():
        rows.append(f"  {key}: {'completed' if s.completed_cycle else 'NOT completed'} in {s.duration_s:.1f} s, "
                    f"stop {s.stop_offset_m:+.3f} m from start, gondola {s.final_gondola_angle_rad:+.4f} rad, "
                    f"v_max {s.v_max_mps:.2f} m/s, mu running/guide {s.mean_rolling_friction_coeff_running:.4f}/"
                    f"{s.mean_rolling_friction_coeff_guide:.4f}, wall {s.wall_s:.1f} s")
    typer.echo("\n".join([f"ride on {track} -> {out}", *rows]))
    typer.echo(f"total wall {summary.wall_s:.1f} s")


def _simulate_train(track, vehicle, config, out, dt_out, train, quiet, no_friction, no_drag, workers) -> None:
    from coaster_mj.sim.train_run import simulate_train  # lazy: CLI start-up time

    configs = parse_configs(config, tuple(train.configurations))
    summary = simulate_train(track, vehicle, configs, out, dt_out=dt_out, progress=not quiet,
                             friction=not no_friction, drag=not no_drag, workers=workers or None)
    rows = [f"  {key}: {s.pattern} {'completed' if s.completed_cycle else 'NOT completed'} in {s.duration_s:.1f} s, "
            f"drawbar tension max {max(f['max_tension_N'] for f in s.coupling_force_N.values()) / 1e3:.2f} kN, "
            f"wall {s.wall_s:.1f} s" if s.coupling_force_N else f"  {key}: {s.pattern}, wall {s.wall_s:.1f} s"
            for key, s in summary.configurations.items()]
    typer.echo("\n".join([f"train of {summary.n_cars} cars on {track} -> {out} (car_1 ... car_{summary.n_cars})",
                          *rows]))
    typer.echo(f"total wall {summary.wall_s:.1f} s")
