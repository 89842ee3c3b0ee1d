"""The ride's summaries, typed: ``config_N/summary.json`` of one configuration's ride (also a
sweep's governing rerun, with the case fields) and the run's ``summary.json`` (docs/outputs.md)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar

from coaster_mj.contract import FILE, Record, Summary, optional


@dataclasses.dataclass(frozen=True, kw_only=True)
class EnergyRecord(Record):
    """Energy balance of the gravity run (sim.metrics.gravity_run_energy)."""

    delta_E_J: float | None  # noqa: N815 (the symbol)
    work_nonconservative_J: float | None  # noqa: N815
    mismatch_rel: float | None
    drift_rel_of_max_kinetic: float | None = optional()


@dataclasses.dataclass(frozen=True, kw_only=True)
class RideConfig(Record):
    """One configuration's ride (thesis §2.4-2.6; Table 2.3 for the followers' travel)."""

    config: int
    occupied_seats: list[int]
    completed_cycle: bool
    duration_s: float
    track_length_m: float
    start_s_m: float
    final_s_m: float
    stop_offset_m: float | None
    final_gondola_angle_rad: float
    v_max_mps: float
    max_follower_drift_m: float
    prismatic_travel_pp_m: dict[str, float]
    mean_rolling_friction_coeff_running: float
    mean_rolling_friction_coeff_guide: float
    mean_rolling_friction_coeff_running_pair_load: float
    mean_rolling_friction_coeff_guide_pair_load: float
    thesis_rolling_friction_coeff_running: float
    thesis_rolling_friction_coeff_guide: float
    mass_kg: float
    spin_inertia_kgm2: float
    work_J: dict[str, float]  # noqa: N815
    wall_s: float
    real_time_factor: float | None
    steps: int
    dt_s: float
    reanchor_every: int
    dt_out_s: float
    # the recorded ride's metrics (sim.metrics.ride_metrics: only where the track has the section)
    chain_speed_mps: float | None = optional()
    lift_speed_min_mps: float | None = optional()
    lift_speed_max_mps: float | None = optional()
    lift_speed_max_dev_rel: float | None = optional()
    lift_catch_time_s: float | None = optional()
    brake_entry_speed_mps: float | None = optional()
    brake_exit_speed_mps: float | None = optional()
    energy_gravity_run: EnergyRecord | None = optional()
    vehicle_hash: str | None = optional()
    track_hash: str | None = optional()
    rows: int | None = optional()
    track: str | None = optional()
    vehicle: str | None = optional()
    # a sweep's governing rerun (coaster_mj.sweep.governing)
    case: int | None = optional()
    key: str | None = optional()
    factors: dict[str, Any] | None = optional()
    governs: list[str] | None = optional()
    # a car of a train (coaster_mj.sim.train_run): which car, and its coupling points (vehicle frame)
    train: dict[str, Any] | None = optional()
    coupling_points_m: dict[str, Any] | None = optional()


@dataclasses.dataclass(frozen=True, kw_only=True)
class RideConfigSummary(RideConfig, Summary):
    """``config_N/summary.json``: one configuration's ride with its provenance."""

    STAGE: ClassVar[str] = "ride"


@dataclasses.dataclass(frozen=True, kw_only=True)
class RideSummary(Summary):
    """``summary.json`` of a ride run (the pipeline's ride stage): every configuration, keyed ``config_N``."""

    STAGE: ClassVar[str] = "ride"
    configurations: dict[str, RideConfig]
    completed_all: bool
    track: str
    vehicle: str
    friction: bool
    drag: bool
    dt_s: float
    wall_s: float
    # a train's car (car_K/summary.json, docs/outputs.md): car, n_cars, pattern; couplings (vehicle frame)
    train: dict[str, Any] | None = optional()
    coupling_points_m: dict[str, Any] | None = optional()


@dataclasses.dataclass(frozen=True, kw_only=True)
class RideHeader(Summary):
    """The fields every ride directory's summaries carry (docs/interfaces.md, "Ride results"),
    read with ``RideHeader.read(dir, part=True)`` by the readers of any ride directory (the
    EN 13814 check, the ride sheet, the replay), which may come from another tool."""

    config: int | str | None = optional()
    occupied_seats: list[int] | None = optional()
    track: str | None = optional()


def ride_track(run_dir: str | Path) -> str | None:
    """The track a ride ran on as ``run_dir``'s summary names it, else its parent's; or None."""
    run_dir = Path(run_dir)
    for d in (run_dir, run_dir.parent):
        if (d / FILE).is_file():
            track = RideHeader.read(d, part=True).track
            if track:
                return track
    return None
