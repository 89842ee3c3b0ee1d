"""Stage-specific report sections (figures and tables made from the stage outputs).

``SECTIONS[stage](out, summary) -> list[Block]``; the generic part (headline numbers and the
stage's own PNGs) is added by ``build.py`` for every stage.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from coaster_mj.report import figures
from coaster_mj.report.doc import Block, Figure, Heading, Para, Table, fmt
from coaster_mj.report.pipeline import read_summary


def overview(out: Path, available: tuple[str, ...]) -> list[Block]:
    from coaster_mj.report.build import ORDER

    rows = [[stage, title, "finished" if stage in available else "did not finish"]
            for stage, title, _ in ORDER]
    return [Heading("Stages", 2, "stages"),
            Table("Stages of this run", ["stage", "content", "state"], rows,
                  [f"{s}/summary.json" for s, _, _ in ORDER])]


def _columns(path: Path, wanted: list[str]) -> dict[str, np.ndarray]:
    """The columns of a parquet file that exist among ``wanted`` (others are simply absent)."""
    import pyarrow.parquet as pq

    have = set(pq.read_schema(path).names)
    cols = [c for c in wanted if c in have]
    table = pq.read_table(path, columns=cols)
    return {c: table.column(c).to_numpy() for c in cols}


def _configs(stage_dir: Path) -> list[Path]:
    return sorted(p for p in stage_dir.glob("config_*") if (p / "timeseries.parquet").is_file())


def ride_section(out: Path, summary: dict[str, Any]) -> list[Block]:
    """Velocity and gondola angle per configuration (Figs. 2.11-2.13), friction and drag
    (Figs. 2.5-2.10), and the ride table with the mean friction coefficients (§2.4.3)."""
    import pyarrow.parquet as pq

    blocks: list[Block] = []
    cdirs = _configs(out / "ride")
    if not cdirs:
        return [Para("The ride stage wrote no config_N/timeseries.parquet.")]
    inputs = [f"ride/{c.name}/timeseries.parquet" for c in cdirs]
    data = {c.name: _columns(c / "timeseries.parquet", ["t", "s", "v", "v_ref", "gondola_angle",
                                                        "drag_gondola", "drag_chassis", "ctrl_F"])
            for c in cdirs}
    with figures.figure(2, 1, (9, 6.5), sharex=True) as (fig, ax, png):
        for name, d in data.items():
            ax[0, 0].plot(d["t"], d["v"], label=f"{name} v")
            if "v_ref" in d:
                ax[0, 0].plot(d["t"], d["v_ref"], "--", lw=0.8, label=f"{name} reference")
            ax[1, 0].plot(d["t"], d["gondola_angle"], label=name)
        ax[0, 0].set_ylabel("speed [m/s]")
        ax[1, 0].set_ylabel("gondola angle [rad]")
        ax[1, 0].set_xlabel("t [s]")
        ax[0, 0].legend(fontsize=7, ncol=2)
        ax[1, 0].legend(fontsize=7)
    blocks.append(Figure("ride_velocity_gondola.png", "Speed (and its reference where the controller "
                         "has one) and gondola angle against time per configuration (cf. Figs. 2.11-2.13)",
                         png[0], inputs))
    with figures.figure(1, 1, (9, 3.5)) as (fig, ax, png):
        for name, d in data.items():
            ax[0, 0].plot(d["s"], d["v"], label=name)
        ax[0, 0].set_xlabel("s [m]")
        ax[0, 0].set_ylabel("speed [m/s]")
        ax[0, 0].legend(fontsize=7)
    blocks.append(Figure("ride_speed_profile.png", "Speed along the track per configuration", png[0], inputs))

    # wheel friction and drag of the first configuration (the thesis shows the full gondola)
    first = cdirs[0] / "timeseries.parquet"
    names = pq.read_schema(first).names
    frr = [c for c in names if c.startswith("wheel_") and c.endswith("_Frr")]
    fbr = [c for c in names if c.startswith("wheel_") and c.endswith("_Fbr")]
    if frr or fbr:
        d = _columns(first, ["t"] + frr + fbr)
        with figures.figure(1, 2, (10, 3.8), sharey=True) as (fig, ax, png):
            for c in frr:
                ax[0, 0].plot(d["t"], d[c], lw=0.7, label=c[6:-4])
            for c in fbr:
                ax[0, 1].plot(d["t"], d[c], lw=0.7, label=c[6:-4])
            ax[0, 0].set_title("rolling friction per wheel")
            ax[0, 1].set_title("bearing friction per wheel")
            for a in ax[0]:
                a.set_xlabel("t [s]")
            ax[0, 0].set_ylabel("force [N]")
            ax[0, 0].legend(fontsize=6, ncol=2)
        blocks.append(Figure("ride_friction.png", f"Rolling and bearing friction force per wheel, "
                             f"{cdirs[0].name} (cf. Figs. 2.5-2.6)", png[0], [inputs[0]]))
    d = data[cdirs[0].name]
    if "drag_gondola" in d:
        with figures.figure(1, 1, (9, 3.2)) as (fig, ax, png):
            ax[0, 0].plot(d["t"], d["drag_gondola"], label="gondola")
            if "drag_chassis" in d:
                ax[0, 0].plot(d["t"], d["drag_chassis"], label="chassis and bogies")
            ax[0, 0].set_xlabel("t [s]")
            ax[0, 0].set_ylabel("drag [N]")
            ax[0, 0].legend(fontsize=7)
        blocks.append(Figure("ride_drag.png", f"Air drag, {cdirs[0].name} (cf. Figs. 2.9-2.10)",
                             png[0], [inputs[0]]))

    keys = ["completed_cycle", "duration_s", "v_max_mps", "final_s_m", "final_gondola_angle_rad",
            "max_follower_drift_m", "mean_rolling_friction_coeff_running",
            "mean_rolling_friction_coeff_guide", "wall_s", "real_time_factor"]
    rows = []
    for c in cdirs:
        cs = read_summary(c) or {}
        rows.append([c.name] + [fmt(cs.get(k)) for k in keys])
    rows.append(["thesis"] + ["—"] * 6 + ["0.0066", "0.0039", "265 (CPU)", "—"])
    blocks.append(Table("Ride per configuration; thesis mean friction coefficients §2.4.3, "
                        "CPU time Table 2.3", ["config"] + keys, rows,
                        [f"ride/{c.name}/summary.json" for c in cdirs]))
    return blocks


def accel_section(out: Path, summary: dict[str, Any]) -> list[Block]:
    """Verdict table per configuration and passenger (§2.7); the stage's own Figs. 2.16-2.17
    follow from the generic part."""
    rows = []
    for cname, cfg in (summary.get("configurations") or {}).items():
        for pname, p in (cfg.get("passengers") or {}).items():
            u, c, w = p.get("max_utilisation", {}), p.get("max_combined", {}), p.get("worst", {})
            failed = [k for k, v in (p.get("criteria") or {}).items() if v == "fail"]
            rows.append([cname, pname, "pass" if p.get("passed") else "FAIL " + ", ".join(failed)]
                        + [fmt(u.get(a), 3) for a in ("x", "y", "z")]
                        + [fmt(v, 3) for v in c.values()]
                        + [f"{w.get('criterion')} {fmt(w.get('value'), 3)} at t = {fmt(w.get('t'), 4)} s, "
                           f"s = {fmt(w.get('s'), 4)} m"])
    pairs = next((list(p.get("max_combined", {}))
                  for cfg in (summary.get("configurations") or {}).values()
                  for p in (cfg.get("passengers") or {}).values()), [])
    lim = summary.get("limits") or {}
    return [Para(f"Overall EN 13814 verdict: {'PASS' if summary.get('passed') else 'FAIL'} "
                 f"(limits: {lim.get('name', '?')}, {lim.get('file', '?')})."),
            Table("EN 13814 per passenger: maximum utilisation |a|/|a_adm| per axis (1 = limit), "
                  "combined factors of eq. 2.8-2.10, worst criterion",
                  ["config", "passenger", "verdict", "x", "y", "z"] + pairs + ["worst"], rows,
                  ["accel/summary.json"])]


SECTIONS: dict[str, Callable[[Path, dict[str, Any]], list[Block]]] = {
    "ride": ride_section,
    "accel": accel_section,
}
