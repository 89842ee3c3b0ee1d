"""Time-duration limits as data: one generic evaluator for piecewise-linear TOML tables.

The EN 13814 base-case limits (thesis App. I.3-I.5, SPEC §6) live in
``models/limits/en13814_base_case.toml``; another restraint class or standard is another
file with the same layout, read by the same code. See that file for the layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.io import read_toml, shipped_file

AXES = ("x", "y", "z")
DEFAULT_LIMITS = shipped_file("models/limits/en13814_base_case.toml")


@dataclass(frozen=True)
class Table:
    """Piecewise-linear admissible acceleration [g] over running duration [s].

    Below the first breakpoint the first value holds (the norm starts at 0.2 s; shorter
    durations use the 0.2 s limit), beyond the last one the last value holds.
    """

    t: np.ndarray
    a: np.ndarray

    def __call__(self, duration: np.ndarray) -> np.ndarray:
        return np.interp(duration, self.t, self.a)


@dataclass(frozen=True)
class Limits:
    """One set of EN 13814-style limits read from a TOML file."""

    name: str
    source: str
    path: Path
    positive: dict[str, Table]
    negative: dict[str, Table]
    min_sustained_s: float
    reversal_gap_s: float
    reversal_factor: float
    reversal_axes: tuple[str, ...]
    reversal_axes_if_negative: tuple[str, ...]
    combined_pairs: tuple[str, ...]
    combined_limit: float

    def admissible(self, axis: str, a: np.ndarray, duration: np.ndarray) -> np.ndarray:
        """Admissible value [g] (signed) for samples ``a`` [g] at running ``duration`` [s].

        The table is chosen by the sign of each sample (a >= 0: positive table, as in
        AdmissibleX/Y/Z.m of thesis App. I.3-I.5).
        """
        a = np.asarray(a, dtype=float)
        duration = np.asarray(duration, dtype=float)
        return np.where(a >= 0.0, self.positive[axis](duration), self.negative[axis](duration))


def _need(data: dict, key: str, where: str, path: Path):
    if key not in data:
        raise CoasterError(f"{path}: missing field '{where}{key}'")
    return data[key]


def _table(data: dict, field: str, sign: float, path: Path) -> Table:
    t = np.asarray(_need(data, "t", field + ".", path), dtype=float)
    a = np.asarray(_need(data, "a", field + ".", path), dtype=float)
    if t.ndim != 1 or t.size == 0 or t.shape != a.shape:
        raise CoasterError(f"{path}: field '{field}': 't' and 'a' must be equal-length non-empty lists")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(a)):
        raise CoasterError(f"{path}: field '{field}': values must be finite numbers")
    if np.any(np.diff(t) <= 0.0) or t[0] < 0.0:
        raise CoasterError(f"{path}: field '{field}.t' must be non-negative and strictly increasing")
    if np.any(a * sign <= 0.0):
        word = "positive" if sign > 0 else "negative"
        raise CoasterError(f"{path}: field '{field}.a' must be all {word} (signed admissible values in g)")
    return Table(t=t, a=a)


def _axes(values, field: str, path: Path) -> tuple[str, ...]:
    values = tuple(values)
    for v in values:
        if v not in AXES:
            raise CoasterError(f"{path}: field '{field}': unknown axis {v!r} (use x, y, z)")
    return values


def load_limits(path: str | Path = DEFAULT_LIMITS) -> Limits:
    """Read a limits TOML file (layout of ``models/limits/en13814_base_case.toml``)."""
    path = Path(path)
    data = read_toml(path, "limits file")
    tables = _need(data, "limits", "", path)
    pos, neg = {}, {}
    for axis in AXES:
        ax = _need(tables, axis, "limits.", path)
        pos[axis] = _table(_need(ax, "positive", f"limits.{axis}.", path), f"limits.{axis}.positive", 1.0, path)
        neg[axis] = _table(_need(ax, "negative", f"limits.{axis}.", path), f"limits.{axis}.negative", -1.0, path)
    events = _need(data, "events", "", path)
    rev = _need(data, "reversal", "", path)
    comb = _need(data, "combined", "", path)
    pairs = tuple(_need(comb, "pairs", "combined.", path))
    for p in pairs:
        if len(p) != 2 or p[0] not in AXES or p[1] not in AXES or p[0] == p[1]:
            raise CoasterError(f"{path}: field 'combined.pairs': bad pair {p!r} (e.g. \"xz\")")
    return Limits(
        name=str(data.get("name", path.stem)),
        source=str(data.get("source", "")),
        path=path,
        positive=pos,
        negative=neg,
        min_sustained_s=float(_need(events, "min_sustained_s", "events.", path)),
        reversal_gap_s=float(_need(rev, "max_peak_gap_s", "reversal.", path)),
        reversal_factor=float(_need(rev, "limit_factor", "reversal.", path)),
        reversal_axes=_axes(_need(rev, "axes", "reversal.", path), "reversal.axes", path),
        reversal_axes_if_negative=_axes(rev.get("axes_if_negative", []), "reversal.axes_if_negative", path),
        combined_pairs=pairs,
        combined_limit=float(_need(comb, "limit", "combined.", path)),
    )
