"""Plots of the EN 13814 check, after thesis Fig. 2.17 and Fig. 2.16 (matplotlib, Agg).

Fig. 2.17: actual (blue) and admissible accelerations per axis, the admissible value red
during sustained events and green during non-sustained ones; critical reversal peaks and
their halved limits purple. Fig. 2.16: the combined factors of eq. 2.8-2.10 against 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from coaster_mj.accel.assess import PassengerAssessment
from coaster_mj.accel.limits import AXES

_NAMES = {"xy": "x-y (eq. 2.8)", "xz": "x-z (eq. 2.9)", "zy": "z-y (eq. 2.10)"}


def plot_axes(p: PassengerAssessment, path: Path, title: str) -> Path:
    """Actual versus admissible acceleration per axis (like thesis Fig. 2.17)."""
    fig = Figure(figsize=(10, 8), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(3, 1, sharex=True)
    for ax, name in zip(axs, AXES, strict=True):
        r = p.axes[name]
        ax.plot(p.t, r.a, color="tab:blue", lw=0.8, label="actual")
        ax.plot(p.t, np.where(r.sustained, r.admissible, np.nan), color="red", lw=1.0,
                label="admissible, sustained")
        ax.plot(p.t, np.where(r.sustained, np.nan, r.admissible), color="green", lw=1.0,
                label="admissible, non-sustained")
        rv = r.reversals
        if rv.peak.size:
            ax.plot(p.t[rv.peak], r.a[rv.peak], "o", color="purple", ms=4, label="reversal peak")
            ax.plot(p.t[rv.peak], rv.held_limit, "_", color="purple", ms=12, mew=2,
                    label="halved limit")
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_ylabel(f"a_{name} [g]")
        ax.legend(loc="upper right", fontsize=7, ncol=5)
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title(title)
    fig.savefig(path, dpi=110)
    return path


def plot_combined(p: PassengerAssessment, path: Path, title: str) -> Path:
    """Combined acceleration factors against the limit 1 (like thesis Fig. 2.16)."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for pair, f in p.combined.items():
        line, = ax.plot(p.t, f, lw=0.9, label=_NAMES.get(pair, pair))
        # Terms of non-sustained events do not count (assess.py, interpretation 3); where
        # they change the factor, the full value is drawn dotted.
        full = np.where(np.isclose(p.combined_all[pair], f), np.nan, p.combined_all[pair])
        if np.any(np.isfinite(full)):
            ax.plot(p.t, full, ":", lw=0.8, color=line.get_color())
    ax.axhline(p.limits.combined_limit, color="red", lw=1.2, label="limit")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("combined factor [-]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(path, dpi=110)
    return path
