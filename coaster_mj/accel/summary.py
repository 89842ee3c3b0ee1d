"""``accel/summary.json`` of the EN 13814 check (:func:`coaster_mj.accel.check.write_results`),
typed: the verdict per configuration and passenger (thesis §2.7, App. I; SPEC §6)."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from coaster_mj.contract import Record, Summary


@dataclasses.dataclass(frozen=True, kw_only=True)
class LimitsRecord(Record):
    """The limits file the check ran against."""

    name: str
    file: str
    source: str


@dataclasses.dataclass(frozen=True, kw_only=True)
class WorstRecord(Record):
    """The criterion closest to (or beyond) its limit on the utilisation scale, and where."""

    criterion: str
    value: float
    t: float
    s: float | None


@dataclasses.dataclass(frozen=True, kw_only=True)
class PassengerRecord(Record):
    """One passenger's assessment (accel.assess.PassengerAssessment.summary); the per-axis,
    combined and reversal details are the assessment's own tables (free-form per criterion)."""

    passed: bool
    criteria: dict[str, str]
    max_utilisation: dict[str, float]
    max_combined: dict[str, float]
    worst: WorstRecord
    axes: dict[str, dict[str, Any]]
    combined: dict[str, dict[str, Any]]
    reversals: dict[str, dict[str, Any]]


@dataclasses.dataclass(frozen=True, kw_only=True)
class AccelConfig(Record):
    """One configuration's ride, every occupied seat."""

    config: int | str
    path: str
    passed: bool
    duration_s: float
    sample_step_s: float
    passengers: dict[str, PassengerRecord]


@dataclasses.dataclass(frozen=True, kw_only=True)
class AccelSummary(Summary):
    """The accel stage: the overall verdict, the limits, every configuration keyed ``config_N``."""

    STAGE: ClassVar[str] = "accel"
    passed: bool
    limits: LimitsRecord
    configurations: dict[str, AccelConfig]
    plots: list[str]
