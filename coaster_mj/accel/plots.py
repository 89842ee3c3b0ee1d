"""Plots of the EN 13814 check, after thesis Fig. 2.17 and Fig. 2.16 (matplotlib, Agg).

Fig. 2.17: actual (blue) and admissible accelerations per axis, the admissible value red
during sustained events and green during non-sustained ones; critical reversal peaks and
their halved limits purple; samples beyond the limit black crosses. Fig. 2.16: the combined factors of eq. 2.8-2.10 against 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaster_mj.accel.assess import PassengerAssessment
from coaster_mj.accel.limits import AXES

_NAMES = {"xy": "x-y (eq. 2.8)", "xz": "x-z (eq. 2.9)", "zy": "z-y (eq. 2.10)"}


def _figure(figsize):
    """A matplotlib Figure on its own Agg canvas (no pyplot state, no backend switch); matplotlib
    is imported here, on first use, since it costs ~0.3 s and most runs of the check draw nothing."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_axes(p: PassengerAssessment, path: Path, title: str) -> Path:
    """Actual versus admissible acceleration per axis (like thesis Fig. 2.17)."""
    fig = _figure((10, 8))
    axs = fig.subplots(3, 1, sharex=True)
    for ax, name in zip(axs, AXES, strict=True):
        r = p.axes[name]
        ax.plot(p.t, r.a, color="tab:blue", lw=0.8, label="actual")
        # One line per sign and kind, broken (NaN) elsewhere: no vertical jumps at crossings.
        for sign in (r.a >= 0.0, r.a < 0.0):
            ax.plot(p.t, np.where(sign & r.sustained, r.admissible, np.nan), color="red", lw=1.0,
                    label="admissible, sustained")
            ax.plot(p.t, np.where(sign & ~r.sustained, r.admissible, np.nan), color="green", lw=1.0,
                    label="admissible, non-sustained")
        rv = r.reversals
        if rv.peak.size:
            ax.plot(p.t[rv.peak], r.a[rv.peak], "o", color="purple", ms=4, label="reversal peak")
            ax.plot(p.t[rv.peak], rv.held_limit, "_", color="purple", ms=12, mew=2,
                    label="halved limit")
        bad = np.flatnonzero(r.assessed > 1.0 + 1e-9)
        if bad.size:
            ax.plot(p.t[bad], r.a[bad], "x", color="black", ms=4, label="beyond the limit")
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_ylabel(f"a_{name} [g]")
    handles = {h.get_label(): h for ax in axs for h in ax.get_lines() if not h.get_label().startswith("_")}
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=6, fontsize=8)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    return path


def plot_combined(p: PassengerAssessment, path: Path, title: str) -> Path:
    """Combined acceleration factors against the limit 1 (like thesis Fig. 2.16)."""
    fig = _figure((10, 4))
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
    # below the axes: inside, the legend sat on the limit line at 1
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", fontsize=8, ncol=4)
    fig.savefig(path, dpi=110)
    return path
