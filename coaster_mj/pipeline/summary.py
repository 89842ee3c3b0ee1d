"""``OUT/summary.json`` of the pipeline: the headline numbers of every stage in one object."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar

from coaster_mj.accel.summary import AccelSummary
from coaster_mj.contract import Record, Summary
from coaster_mj.fem.summary import FatigueSummary, StaticSummary, TransientSummary
from coaster_mj.loads.summary import LoadcasesSummary
from coaster_mj.pipeline.graph import Settings
from coaster_mj.pipeline.runner import StageResult
from coaster_mj.sweep.summary import SeatWorst, SweepStageSummary


def _per_config(transient: TransientSummary | None, key: str) -> dict[str, Any] | None:
    if transient is None:
        return None
    return {c: getattr(r, key) for c, r in transient.configurations.items()}


def msup_errors(transient: TransientSummary | None) -> dict[str, Any] | None:
    """σ_max deviation from the full transient [%] per variant, mode count and configuration:
    ``{"msup": {"3": {"config_1": -29.7, ...}, ...}, "msup-ma": {...}}`` (thesis Table 3.8)."""
    if transient is None:
        return None
    out: dict[str, dict[str, dict[str, float]]] = {}
    for c, r in transient.configurations.items():
        for d in r.deviations or []:
            out.setdefault(d.method, {}).setdefault(str(d.n_modes), {})[c] = d.sigma_vm_max_dev_pct
    return out


def _set_value(static: StaticSummary | None, name: str, key: str) -> Any:
    """A figure of one loadcase set of the static stage (``conventional``, or the sweep's ``sweep conventional``)."""
    st = None if static is None else static.set(name)
    return None if st is None else getattr(st, key)


@dataclasses.dataclass(frozen=True, kw_only=True)
class StageState(Record):
    """How a stage ended in this run (runner.StageResult)."""

    status: str
    message: str


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepHeadline(Record):
    """The sweep stage's headline results (``pipeline --sweep``): sweep.summary.SweepStageSummary's."""

    name: str | None
    n_cases: int
    status: dict[str, int]
    governing: dict[str, int]
    worst_per_seat: list[SeatWorst]
    loadcases: dict[str, Any] | None


@dataclasses.dataclass(frozen=True, kw_only=True)
class PipelineSummary(Summary):
    """``OUT/summary.json``: the headline numbers of every stage (None where the stage did not
    finish in this run), per-configuration figures keyed ``config_N``."""

    STAGE: ClassVar[str] = "pipeline"
    complete: bool
    track: str
    vehicle: str
    settings: dict[str, Any]
    stages: dict[str, StageState]
    sweep: SweepHeadline | None
    accel_passed: bool | None
    n_conventional: int | None
    n_optimized: int | None
    n_samples: int | None
    sigma_vm_max_conventional_pa: float | None
    sigma_vm_max_optimized_pa: float | None
    disp_max_conventional_m: float | None
    disp_max_optimized_m: float | None
    optimized_vs_conventional_pct: dict[str, Any] | None
    sigma_vm_max_transient_pa: dict[str, Any] | None
    disp_max_transient_m: dict[str, Any] | None
    msup_sigma_error: dict[str, Any] | None
    fatigue_damage_per_cycle: dict[str, Any] | None
    stage_wall_s: dict[str, float | None]
    stage_status: dict[str, str]
    wall_s: float


def pipeline_summary(out: Path, results: list[StageResult], wall_s: float, track: Path, vehicle: Path,
                     settings: Settings) -> PipelineSummary:
    ok = {r.name for r in results if r.status in ("done", "skipped")}

    def typed(cls):
        return cls.read(out / cls.STAGE) if cls.STAGE in ok else None

    loads, static = typed(LoadcasesSummary), typed(StaticSummary)
    transient, fatigue = typed(TransientSummary), typed(FatigueSummary)
    accel = AccelSummary.read(out / "accel") if "accel" in ok else None
    sweep = SweepStageSummary.read(out / "sweep") if "sweep" in ok else None
    return PipelineSummary(
        complete=all(r.status in ("done", "skipped") for r in results),
        track=str(track), vehicle=str(vehicle), settings=settings.as_dict(),
        stages={r.name: StageState(status=r.status, message=r.message) for r in results},
        sweep=None if sweep is None else SweepHeadline(
            name=sweep.name, n_cases=sweep.n_cases, status=sweep.status, governing=sweep.governing,
            worst_per_seat=sweep.worst_per_seat, loadcases=sweep.loadcases),
        accel_passed=None if accel is None else accel.passed,
        n_conventional=None if loads is None else loads.n_conventional,
        n_optimized=None if loads is None else loads.n_optimized,
        n_samples=None if loads is None else loads.n_samples,
        sigma_vm_max_conventional_pa=_set_value(static, "conventional", "sigma_vm_max_pa"),
        sigma_vm_max_optimized_pa=_set_value(static, "optimized", "sigma_vm_max_pa"),
        disp_max_conventional_m=_set_value(static, "conventional", "disp_max_m"),
        disp_max_optimized_m=_set_value(static, "optimized", "disp_max_m"),
        optimized_vs_conventional_pct=None if static is None or static.optimized_vs_conventional is None
        else static.optimized_vs_conventional.to_dict(),
        sigma_vm_max_transient_pa=_per_config(transient, "sigma_vm_max_pa"),
        disp_max_transient_m=_per_config(transient, "disp_max_m"),
        msup_sigma_error=msup_errors(transient),
        fatigue_damage_per_cycle=None if fatigue is None else fatigue.damage_per_cycle,
        stage_wall_s={r.name: r.wall_s for r in results},
        stage_status={r.name: r.status for r in results},
        wall_s=wall_s,
    )
