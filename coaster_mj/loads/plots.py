"""Load-cloud plots like thesis Figs. 3.1–3.3 and validation overlays like Figs. 2.18–2.22.

Fig. 3.1: the pivot forces in 3-D, Fig. 3.2: the pivot torques (roll, pitch) in 2-D,
Fig. 3.3: the beam-CoM accelerations; samples coloured by configuration, the conventional
envelope in red, the optimized boundary (hull) in blue. matplotlib with the Agg backend.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial import ConvexHull, QhullError

from coaster_mj.plotting import pyplot

plt = pyplot()   # this module only draws (Agg, set in one place)

COLOURS = {1: "tab:green", 2: "tab:orange", 3: "tab:purple", 4: "tab:cyan"}


def _scatter_configs(ax, table, cols, three_d=False):
    for c in np.unique(table["config"]):
        sel = table["config"] == c
        pts = [table[k][sel] for k in cols]
        ax.scatter(*pts, s=4, color=COLOURS.get(int(c), "grey"), label=f"configuration {int(c)}", alpha=0.6)


def _box_edges(lo, hi):
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
    for i, j in itertools.combinations(range(8), 2):
        if np.count_nonzero(corners[i] != corners[j]) == 1:
            yield corners[[i, j]]


def plot_force_cloud(path, samples, conv, opt_idx, axes=("x", "y", "z"), unit=1e3):
    """Fig. 3.1: 3-D pivot-force cloud, conventional box (red), optimized hull (blue)."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    cols = [f"F_{a}" for a in axes]
    scaled = {k: np.asarray(samples[k]) / unit for k in cols}
    _scatter_configs(ax, {**scaled, "config": samples["config"]}, cols, True)
    lo = [conv[k].min() / unit for k in cols]
    hi = [conv[k].max() / unit for k in cols]
    for e in _box_edges(lo, hi):
        ax.plot(*e.T, color="red", lw=1)
    ax.scatter(*[conv[k] / unit for k in cols], color="red", s=25, label="conventional loadcases")
    pts = np.column_stack([scaled[k] for k in cols])
    try:
        hull = ConvexHull(pts)
        ax.add_collection3d(Poly3DCollection(pts[hull.simplices], alpha=0.15, facecolor="tab:blue",
                                             edgecolor="tab:blue", linewidths=0.3))
    except QhullError:
        pass  # degenerate cloud: no surface to draw, the points still are
    ax.scatter(*pts[opt_idx].T, color="blue", s=18, label="optimized loadcases")
    ax.set_xlabel(f"{cols[0]} [kN]")
    ax.set_ylabel(f"{cols[1]} [kN]")
    ax.set_zlabel(f"{cols[2]} [kN]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Pivot forces (cf. thesis Fig. 3.1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _plot_2d(ax, samples, cols, conv_lo, conv_hi, conv_pts, opt_idx, unit, hull=True):
    x, y = (np.asarray(samples[c]) / unit for c in cols)
    for c in np.unique(samples["config"]):
        sel = samples["config"] == c
        ax.scatter(x[sel], y[sel], s=4, color=COLOURS.get(int(c), "grey"), alpha=0.6,
                   label=f"configuration {int(c)}")
    (x0, y0), (x1, y1) = np.asarray(conv_lo) / unit, np.asarray(conv_hi) / unit
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="red", lw=1.2, label="conventional envelope")
    if conv_pts is not None:
        ax.scatter(*(np.asarray(conv_pts) / unit).T, color="red", s=25)
    pts = np.column_stack([x, y])
    if hull:
        try:
            h = ConvexHull(pts)
            ring = np.r_[h.vertices, h.vertices[:1]]
            ax.plot(pts[ring, 0], pts[ring, 1], color="blue", lw=1.2, label="optimized boundary")
        except QhullError:
            pass  # degenerate cloud: no polygon
    if opt_idx is not None:
        ax.scatter(pts[opt_idx, 0], pts[opt_idx, 1], color="blue", s=16, label="optimized loadcases")
    ax.grid(alpha=0.3)


def plot_torque_cloud(path, samples, conv, opt_idx, roll="x", pitch="y", unit=1e3):
    """Fig. 3.2: (roll, pitch) pivot-torque cloud, rectangle (red), hull (blue)."""
    cols = (f"T_{roll}", f"T_{pitch}")
    fig, ax = plt.subplots(figsize=(6, 5))
    lo = [conv[c].min() for c in cols]
    hi = [conv[c].max() for c in cols]
    _plot_2d(ax, samples, cols, lo, hi, np.column_stack([conv[c] for c in cols]), opt_idx, unit)
    ax.set_xlabel(f"{cols[0]} (roll) [kN·m]")
    ax.set_ylabel(f"{cols[1]} (pitch) [kN·m]")
    ax.set_title("Pivot torques (cf. thesis Fig. 3.2)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_accel_cloud(path, samples, conv, opt_idx, axes=("x", "y", "z")):
    """Fig. 3.3: beam-CoM accelerations, three 2-D views, acceleration box (red)."""
    pairs = [(axes[0], axes[2]), (axes[1], axes[2]), (axes[0], axes[1])]
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (p, q) in zip(axs, pairs, strict=True):
        cols = (f"a_{p}", f"a_{q}")
        lo = [conv[c].min() for c in cols]
        hi = [conv[c].max() for c in cols]
        # the optimized set is defined on the loads: its samples' accelerations, no hull here
        _plot_2d(ax, samples, cols, lo, hi, np.column_stack([conv[c] for c in cols]), opt_idx, 1.0,
                 hull=False)
        ax.set_xlabel(f"{cols[0]} [m/s²]")
        ax.set_ylabel(f"{cols[1]} [m/s²]")
    axs[0].legend(fontsize=7)
    fig.suptitle("Beam-CoM accelerations a = g − a_kin (cf. thesis Fig. 3.3)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_overlay(path, t, pairs, title):
    """Figs. 2.18–2.22: measured (solid) against calculated (dashed) signals.

    ``pairs``: list of (label, measured, calculated) arrays over ``t``.
    """
    fig, axs = plt.subplots(len(pairs), 1, figsize=(9, 1.9 * len(pairs) + 0.6), sharex=True, squeeze=False)
    for ax, (label, meas, calc) in zip(axs[:, 0], pairs, strict=True):
        ax.plot(t, meas, color="tab:blue", lw=1.0, label="measured (simulation)")
        ax.plot(t, calc, color="tab:red", lw=1.0, ls="--", label="calculated (Newton–Euler)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7, loc="upper right")
    axs[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
