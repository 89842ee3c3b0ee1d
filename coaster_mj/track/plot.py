"""``coaster-mj track plot``: 3-D view, height profile and bank angle versus s (matplotlib, Agg)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from coaster_mj.plotting import pyplot

SECTION_COLOURS = {"station_exit": "tab:green", "lift": "tab:orange", "gravity": "tab:blue",
                   "brake": "tab:red", "turnaround": "tab:purple", "station_entry": "tab:olive"}


def plot_track(track, out: str | os.PathLike, title: str | None = None) -> Path:
    """Write a PNG: 3-D heartline and rails coloured by section, z(s), bank(s)."""
    plt = pyplot()
    s = np.linspace(0.0, track.length, max(int(track.length / track.ds) * 4, 200))
    p = track.heartline.position(s)
    bank = np.degrees(track.heartline.roll(s))
    fig = plt.figure(figsize=(12, 8))
    ax3 = fig.add_subplot(2, 2, (1, 3), projection="3d")
    for sec in track.sections:
        m = (s >= sec.s_start) & (s <= sec.s_end)
        ax3.plot(*p[m].T, color=SECTION_COLOURS.get(sec.type, "k"), lw=1.5, label=sec.type)
    for rail in (track.left_rail, track.right_rail):
        ax3.plot(*rail.position(s).T, color="0.6", lw=0.4)
    lo, hi = p.min(axis=0), p.max(axis=0)
    ext = np.maximum(hi - lo, 1.0)
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(min(0.0, lo[2]), hi[2] + 1.0)
    # true horizontal proportions, heights exaggerated 3x so the profile is readable
    ax3.set_box_aspect((ext[0], ext[1], 3.0 * (hi[2] + 1.0 - min(0.0, lo[2]))))
    ax3.set_title("heights x3", fontsize=8)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    handles, labels = ax3.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    ax3.legend(uniq.values(), uniq.keys(), fontsize=7, loc="upper left")
    ax_z = fig.add_subplot(2, 2, 2)
    ax_b = fig.add_subplot(2, 2, 4, sharex=ax_z)
    ax_z.plot(s, p[:, 2], "k", lw=1)
    ax_b.plot(s, bank, "k", lw=1)
    for ax in (ax_z, ax_b):
        for sec in track.sections:
            ax.axvspan(sec.s_start, sec.s_end, color=SECTION_COLOURS.get(sec.type, "0.8"), alpha=0.12, lw=0)
        ax.grid(alpha=0.3)
    ax_z.set_ylabel("height z [m]")
    ax_b.set_ylabel("bank angle [deg]")
    ax_b.set_xlabel("heartline arc length s [m]")
    fig.suptitle(title or f"{track.source}: {track.length:.1f} m, {'closed' if track.closed else 'open'}")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)  # no half-written image left behind
    return out
