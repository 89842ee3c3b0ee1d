"""Typed ``loadcases/summary.json`` (coaster_mj.contract): the loadcases stage's result (thesis §2.8, §3.1).

Written by :func:`coaster_mj.loads.build.write_results`, read by the report and the pipeline's
summary through :meth:`LoadcasesSummary.read`. Per-configuration mappings are keyed ``config_N``;
``configs`` lists the configuration numbers of the rides.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from coaster_mj.contract import Record, Summary, optional


@dataclasses.dataclass(frozen=True, kw_only=True)
class LoadValidation(Record):
    """The Newton-Euler check of the simulated joint loads (§2.8), or why it was skipped."""

    configurations: dict[str, dict[str, dict[str, float | None]]] | None = optional()  # config_N -> quantity
    max_rms_error_pct: dict[str, float] | None = optional()
    quantities_not_checked: list[str] | None = optional()
    vehicle_matches_rides: bool | None = optional()
    skipped: str | None = optional()


@dataclasses.dataclass(frozen=True, kw_only=True)
class ForceMagnitudes(Record):
    """Largest |F| of each set [N]."""

    conventional: float
    optimized: float
    samples: float


@dataclasses.dataclass(frozen=True, kw_only=True)
class LoadcaseConfig(Record):
    """One configuration's share of the samples and where its loads' inputs came from."""

    n_samples: int
    gravity_source: str                           # where the beam's gravity came from
    external_force_source: str
    angular_velocity_source: str


@dataclasses.dataclass(frozen=True, kw_only=True)
class CouplingLoads(Record):
    """A train car's drawbar forces carried by its loadcases (absent for a single car)."""

    couplings: list[str]                          # 'front', 'rear': the couplings the car has
    columns: list[str]                            # loadcase columns Fc_<c>_x..z (force ON the beam)
    points_m: dict[str, list[float] | None]       # coupling point, vehicle frame (ride summary.json)
    samples: dict[str, dict[str, float]]          # per column min / max over the samples [N]
    n_hull_vertices: dict[str, int]               # per coupling: samples on its 3-D force-cloud hull


@dataclasses.dataclass(frozen=True, kw_only=True)
class LoadcasesSummary(Summary):
    """``loadcases/summary.json`` (keys documented in the README block <!-- stage:loadcases -->)."""

    STAGE = "loadcases"
    n_samples: int
    n_conventional: int
    n_optimized: int
    n_optimized_alpha: int
    n_force_hull_vertices: int
    n_torque_hull_vertices: int
    alpha_force: float | None
    alpha_torque: float | None
    sample_dt: float
    configs: list[int]
    configurations: dict[str, LoadcaseConfig]     # config_N -> its samples and sources
    frame: str
    roll_symmetric: bool
    theta_max_rad: float
    conventional_envelope: dict[str, list[float]]
    max_force_abs_n: ForceMagnitudes
    conventional: dict[str, dict[str, float]]     # per column: min / max
    optimized: dict[str, dict[str, float]]
    optimized_alpha: dict[str, dict[str, float]]
    vehicle_hash: str
    track_hash: str
    validation: LoadValidation
    couplings: CouplingLoads | None = optional()  # train car only


__all__ = ["CouplingLoads", "ForceMagnitudes", "LoadcaseConfig", "LoadValidation", "LoadcasesSummary"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class DynamicsSummary(Summary):
    """``dynamics/summary.json``: the amplification table per configuration (:func:`compare`),
    or why the stage did not ride (it is opt-in: ``pipeline --dynamics``)."""

    STAGE: ClassVar[str] = "dynamics"
    written: bool
    reason: str | None = optional()
    en13814_practice: float | None = optional()
    realistic_vehicle: str | None = optional()
    irregularity: str | None = optional()
    configurations: dict[str, dict] | None = optional()
    wall_s: float | None = optional()          # the realistic rides' and tables' cost
    # per loadcase set (conventional, optimized): sigma_vm_max [Pa] of the rigid (static stage) and
    # the realistic rides' loadcases on the same beam, their factor, the realistic set's size
    stress: dict[str, dict] | None = optional()
    # per config_N: the governing fatigue margin of each ride (quasi-static, default beam):
    # reserve factor, utilisation_D, damage per year (uncut), its largest range; range_factor
    fatigue: dict[str, dict] | None = optional()
