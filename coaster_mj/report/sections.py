"""Stage-specific report sections (figures and tables made from the stage outputs).

``SECTIONS[stage](out, summary) -> list[Block]``; the generic part (headline numbers and the
stage's own PNGs) is added by ``build.py`` for every stage.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from coaster_mj.accel.ride_sheet import ride_sheets, sheet_rows, track_of_run
from coaster_mj.accel.summary import AccelSummary
from coaster_mj.errors import CoasterError
from coaster_mj.fem.flex_compare import FlexibleSummary
from coaster_mj.fem.stress_field import surface_triangles
from coaster_mj.fem.summary import (
    CalibratedSummary,
    FatigueMargin,
    FatigueSummary,
    ModalSummary,
    QuasiStaticMargin,
    StaticSummary,
    TransientSummary,
)
from coaster_mj.loads.summary import DynamicsSummary, LoadcasesSummary
from coaster_mj.report import figures
from coaster_mj.report.doc import Block, Figure, Heading, Para, Table, fmt, summary_table
from coaster_mj.report.labels import human
from coaster_mj.report.outline import ORDER
from coaster_mj.report.reference import thesis
from coaster_mj.sim.summary import RideConfigSummary, RideSummary
from coaster_mj.track.summary import TrackSummary
from coaster_mj.vehicle.summary import ModelSummary


def overview(out: Path, available: tuple[str, ...], order: list | None = None) -> list[Block]:
    order = order or ORDER      # the report's sections of this run (build.report_order)
    rows = [[key, f"{stage}/", title, "finished" if stage in available else "did not finish"]
            for key, stage, title, _ in order]
    return [Heading("Stages", 2, "stages"),
            Table("Report sections and the stage directories they read", ["section", "stage dir", "content",
                                                                          "state"], rows,
                  sorted({f"{stage}/summary.json" for _, stage, _, _ in order}))]


def track_section(out: Path, summary: TrackSummary) -> list[Block]:
    """Track headline numbers with the gauge deviation (its own row: not Table 2.3's quantity), and the sections
    beside Table 2.5; the 3-D view, profile and banking figure follows (track/track.png)."""
    rows = [["length [m]", fmt(summary.length_m), thesis("track", "length")],
            ["closed circuit", fmt(summary.closed), thesis("track", "closed")],
            ["min radius [m]", f"{fmt(summary.min_radius_m)} at s = {fmt(summary.min_radius_s_m)}", "—"],
            ["max bank [deg]", fmt(summary.max_bank_deg), "—"],
            ["max roll rate [deg/m]", fmt(summary.max_roll_rate_deg_per_m), "—"],
            ["rail-gauge deviation max [mm]", fmt(summary.gauge_deviation_max_m * 1e3),
             "— (a property of our rails; Table 2.3's oscillation is the followers' travel: ride section)"],
            ["height range [m]", f"{fmt(summary.z_min_m)} … {fmt(summary.z_max_m)}", "—"]]
    blocks: list[Block] = [Table("Track geometry", ["quantity", "ours", "thesis"], rows, ["track/summary.json"])]
    blocks.append(Table("Track sections and their motion control (cf. Table 2.5)", ["type", "s start [m]",
                        "s end [m]", "parameters"],
                        [[x.type, fmt(x.s_start), fmt(x.s_end), ", ".join(f"{k} = {v}" for k, v in x.params.items())]
                         for x in summary.sections], ["track/summary.json"]))
    if summary.coast is not None:
        t = summary_table("track", {"coast": summary.coast.to_dict()})
        t.caption = "Coast check of the gravity run (track layer's own estimate, before the ride)"
        blocks.append(t)
    return blocks


#: the model table's rows: quantities of model/summary.json, thesis values from [model] of the reference file
MODEL_KEYS = ["occupied_seats", "tree_dofs", "rail_rows", "dof", "empty_mass_kg", "total_mass_kg",
              "rotating_mass_kg", "spin_inertia_kg_m2", "timestep_s"]


def model_section(out: Path, summary: ModelSummary) -> list[Block]:
    """Generated models per configuration beside Tables 2.1-2.2 and App. H.4."""
    cfgs = summary.configurations
    # transposed: one column per configuration keeps the table within the page
    rows = [[k] + [fmt(c.get(k)) if not isinstance(c.get(k), list) else ", ".join(map(str, c.get(k)))
                   for c in cfgs.values()] + [thesis("model", k)] for k in MODEL_KEYS]
    return [Table("Vehicle model per configuration (generated MJCF model.xml, loads stand-alone in MuJoCo)",
                  ["quantity", *cfgs, "thesis"], rows, [f"model/{n}/summary.json" for n in cfgs])]


def _columns(path: Path, wanted: list[str]) -> dict[str, np.ndarray]:
    """The columns of a parquet file that exist among ``wanted`` (others are simply absent)."""
    import pyarrow.parquet as pq

    have = set(pq.read_schema(path).names)
    cols = [c for c in wanted if c in have]
    table = pq.read_table(path, columns=cols)
    return {c: table.column(c).to_numpy() for c in cols}


def _configs(stage_dir: Path) -> list[Path]:
    return sorted(p for p in stage_dir.glob("config_*") if (p / "timeseries.parquet").is_file())


def ride_section(out: Path, summary: RideSummary) -> list[Block]:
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
        for i, (name, d) in enumerate(data.items()):
            col = f"C{i}"           # one colour per configuration in both panels
            ax[0, 0].plot(d["t"], d["v"], color=col, label=f"{name} v")
            if "v_ref" in d:
                ax[0, 0].plot(d["t"], d["v_ref"], "--", color=col, lw=0.8, label=f"{name} reference")
            ax[1, 0].plot(d["t"], d["gondola_angle"], color=col, label=name)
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
    fig_ = friction_figure(first, names)
    if fig_ is not None:
        blocks.append(Figure("ride_friction.png", f"Rolling and bearing friction force per wheel, one row per "
                             f"wheel type, {cdirs[0].name} (cf. Figs. 2.5-2.6)", fig_, [inputs[0]]))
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
    per = [RideConfigSummary.read(c) for c in cdirs]
    # transposed (one column per configuration): ten quantities side by side were 1740 px wide
    rows = [[k] + [fmt(cs.get(k)) for cs in per] + [str(thesis("ride", k))] for k in keys]
    blocks.append(Table("Ride per configuration; thesis mean friction coefficients §2.4.3, "
                        "CPU time Table 2.3", ["quantity", *(c.name for c in cdirs), "thesis"], rows,
                        [f"ride/{c.name}/summary.json" for c in cdirs]))
    travel = prismatic_travel_table(cdirs)
    if travel is not None:
        blocks.append(travel)
    return blocks


def friction_figure(path: Path, names: list[str]) -> bytes | None:
    """Small multiples: one row per wheel type (running, guide, upstop), rolling and bearing
    friction side by side, one colour per wheel position shared by all panels (8 legend
    entries, not 24)."""
    import re

    wheels = {}
    for c in names:
        m = re.fullmatch(r"wheel_([a-z]+)_(\w+?)_(Frr|Fbr)", c)
        if m:
            wheels.setdefault(m.group(1), set()).add(m.group(2))
    if not wheels:
        return None
    kinds = sorted(wheels, key=lambda k: ("running", "guide", "upstop").index(k)
                   if k in ("running", "guide", "upstop") else 9)
    positions = sorted(set().union(*wheels.values()))
    d = _columns(path, ["t"] + [f"wheel_{k}_{p}_{q}" for k in kinds for p in wheels[k] for q in ("Frr", "Fbr")])
    with figures.figure(len(kinds), 2, (10, 2.3 * len(kinds) + 0.8), rect=(0, 0.07, 1, 1),
                        sharex=True) as (fig, ax, png):
        for r, kind in enumerate(kinds):
            for col, q, title in ((0, "Frr", "rolling friction"), (1, "Fbr", "bearing friction")):
                a = ax[r, col]
                for i, pos in enumerate(positions):
                    key = f"wheel_{kind}_{pos}_{q}"
                    if key in d:
                        a.plot(d["t"], d[key], lw=0.7, color=f"C{i % 10}", label=pos)
                a.set_title(f"{kind} wheels: {title}", fontsize=9)
                a.set_ylabel("force [N]")
        for a in ax[-1]:
            a.set_xlabel("t [s]")
        handles, labels = ax[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=len(positions), fontsize=8, title="wheel position",
                   title_fontsize=8, bbox_to_anchor=(0.5, 0.0))
    return png[0]


def prismatic_travel_table(cdirs: list[Path]) -> Table | None:
    """Peak-to-peak travel of each prismatic follower (the running wheels' lateral slides) beside
    thesis Table 2.3 ("track oscillation sensed at the follower frames", [prismatic_travel] of
    the reference file: Δs = 1 m, and the range over all its increments)."""
    ref = {k: v for k, v in thesis("prismatic_travel").items() if k.startswith("slide_")}
    rows = []
    for c in cdirs:
        tr = RideConfigSummary.read(c).prismatic_travel_pp_m
        if tr:
            rows.append([c.name] + [fmt(float("nan") if tr.get(k) is None else tr[k] * 1e3) for k in ref])
    if not rows:
        return None
    rows.append(["thesis Table 2.3 (Δs = 1 m)"] + [fmt(v) for v in ref.values()])
    rows.append(["thesis Table 2.3 (all Δs)"] + [thesis("prismatic_travel", "all_increments")] * len(ref))
    return Table("Travel of the prismatic followers, peak to peak [mm] (front-right / rear-left running "
                 "wheels; cf. Table 2.3: the thesis's spline wiggles, ours the rails' width variation and the "
                 "car's compliance in the follower constraints)", ["config"] + list(ref), rows,
                 [f"ride/{c.name}/summary.json" for c in cdirs])


def accel_section(out: Path, summary: AccelSummary) -> list[Block]:
    """Verdict table per configuration and passenger (§2.7); the stage's own Figs. 2.16-2.17
    follow from the generic part."""
    rows = []
    for cname, cfg in summary.configurations.items():
        for pname, p in cfg.passengers.items():
            u, c, w = p.max_utilisation, p.max_combined, p.worst
            failed = [k for k, v in p.criteria.items() if v == "fail"]
            rows.append([cname, pname, "pass" if p.passed else "FAIL " + ", ".join(failed)]
                        + [fmt(u.get(a), 3) for a in ("x", "y", "z")]
                        + [fmt(v, 3) for v in c.values()]
                        + [f"{w.criterion} {fmt(w.value, 3)} at t = {fmt(w.t, 4)} s, "
                           f"s = {fmt(w.s, 4)} m"])
    pairs = next((list(p.max_combined) for cfg in summary.configurations.values()
                  for p in cfg.passengers.values()), [])
    lim = summary.limits
    blocks: list[Block] = []
    sheet = ride_sheet_table(out)
    if sheet is not None:
        blocks += split_columns(sheet)
    return [*blocks,
            Para(f"Overall EN 13814 verdict, thesis reading: {'PASS' if summary.passed else 'FAIL'} "
                 f"(limits: {lim.name}, {lim.file})."),
            Table("EN 13814 per passenger, thesis reading (App. I.6: unfiltered, duration since the last zero "
                  "crossing): maximum utilisation |a|/|a_adm| per axis (1 = limit), combined factors of "
                  "eq. 2.8-2.10, worst criterion",
                  ["configuration", "seat", "verdict", "x", "y", "z"] + pairs + ["worst"], rows,
                  ["accel/summary.json"]),
            *standards_tables(summary)]


def _gov(g: dict) -> str:
    nb = "\u00a0"            # no-break spaces: "s = 529.1 m" stays on one line
    at = f"t{nb}={nb}{fmt(g['t'], 4)}{nb}s" + ("" if g.get("s") is None else f", s{nb}={nb}{fmt(g['s'], 4)}{nb}m")
    return f"{g['criterion']} at {at}"


def standards_tables(summary: AccelSummary) -> list[Block]:
    """EN 13814 in the thesis's reading and the standard's side by side with their difference,
    and ASTM F2291 (coaster_mj.accel.standard), per configuration and seat."""
    en, astm = [], []
    for cname, cfg in summary.configurations.items():
        for pname, p in cfg.passengers.items():
            st = p.standards or {}
            e, a = st.get("en13814"), st.get("astm-f2291")
            if e is not None:
                g = e["governing"]
                en.append([cname, pname, "pass" if p.passed else "FAIL", p.worst.criterion, fmt(p.worst.value, 3),
                           "pass" if e["passed"] else "FAIL", _gov(g), fmt(g["value"], 3),
                           fmt(g["value"] - p.worst.value, 3)])
            if a is not None:
                g = a["governing"]
                c = a["criteria"]
                area = c.get("restraint_area", {})
                onset = c.get("onset", {})
                astm.append([cname, pname, "pass" if a["passed"] else "FAIL", _gov(g), fmt(g["value"], 3),
                             "—" if onset.get("status") in (None, "not_applicable") else fmt(onset["value"], 3),
                             fmt(area.get("area")), fmt(area.get("min_a_z_1hz_g"), 3)])
    out: list[Block] = []
    if en:
        out.append(Table("EN 13814: the thesis's reading (App. I.6) and the standard's (EN 13814-1:2019: 5 Hz 4-pole "
                         "Butterworth, single pass; durations by slicing at 0.1 g) side by side: worst criterion "
                         "and utilisation of each, difference standard − thesis",
                         ["configuration", "seat", "thesis verdict", "thesis worst", "thesis utilisation",
                          "standard verdict", "standard governing", "standard utilisation", "difference"],
                         en, ["accel/summary.json"], quantities="mixed"))
    if astm:
        out.append(Table("ASTM F2291 (5 Hz filter, level durations, quarter-ellipses, reversal and onset rules; "
                         "limit values unverified: models/limits/astm_f2291.toml): governing criterion and "
                         "utilisation, onset utilisation, restraint area (1 Hz trace, informative)",
                         ["configuration", "seat", "verdict", "governing", "utilisation", "onset utilisation",
                          "restraint area", "lowest a_z, 1 Hz [g]"], astm, ["accel/summary.json"],
                         quantities="mixed"))
    return out


def ride_sheet_table(out: Path) -> Table | None:
    """The ride sheet per configuration and seat (coaster_mj.accel.ride_sheet), from the rides
    and the track they ran on (the one ride/summary.json names)."""
    if not _configs(out / "ride"):
        return None
    try:
        track = track_of_run(out / "ride")
        sheets = ride_sheets([out / "ride"], track)
    except CoasterError:
        return None
    header, rows = sheet_rows(sheets)
    body = [[r[0]] + [fmt(v if d else int(v), d or 4) for v, d in r[1:]] for r in rows]
    return Table("Ride sheet per configuration and seat: track, ride and passenger g (specific force at the "
                 "PMP, passenger frame; airtime: time with n_z below 0 and below 0.2 g; roll rate about the "
                 "track tangent)", header, body,
                 [f"ride/{c.name}/timeseries.parquet" for c in _configs(out / "ride")] + ["track (ride/summary.json)"],
                 quantities="rows")


def split_columns(t: Table, width: int = 6) -> list[Table]:
    """A table with many value columns as several of at most ``width`` value columns each (the
    first column repeated), so that none is wider than the page."""
    n = len(t.header) - 1
    if n <= width:
        return [t]
    parts = []
    for k in range(0, n, width):
        cols = [0] + list(range(1 + k, 1 + min(n, k + width)))
        cap = t.caption if k == 0 else f"{t.caption.split(':')[0]} (continued)"
        parts.append(Table(cap, [t.header[j] for j in cols], [[r[j] for j in cols] for r in t.rows],
                           t.inputs, t.quantities))
    return parts


def read_loadcase_csv(path: Path) -> tuple[list[str], list[list[str]], dict[str, str]]:
    """Header, rows and ``# key: value`` comments of a loadcase file (docs/interfaces.md)."""
    import csv

    meta: dict[str, str] = {}
    lines = []
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            key, _, val = line[1:].partition(":")
            meta[key.strip()] = val.strip()
        elif line.strip():
            lines.append(line)
    rows = list(csv.reader(lines))
    return rows[0], rows[1:], meta


def loadcase_table(out: Path, rel: str, caption: str) -> Table | None:
    """The loadcases of one set in kN and kN·m (Tables 3.1, K.1-K.3 style)."""
    path = out / rel
    if not path.is_file():
        return None
    header, rows, meta = read_loadcase_csv(path)
    cols = [c for c in ["id", "config", "t", "s", "F_x", "F_y", "F_z", "T_x", "T_y", "T_z", "T_rear",
                        "a_x", "a_y", "a_z", "theta"] if c in header]
    idx = [header.index(c) for c in cols]
    scale = {c: 1e-3 for c in ["F_x", "F_y", "F_z", "T_x", "T_y", "T_z", "T_rear"]}

    def cell(c: str, v: str) -> str:
        if c in scale and v not in ("", None):
            return fmt(float(v) * scale[c], 4)
        try:
            return fmt(float(v), 4) if c not in ("id", "config") else v
        except ValueError:
            return v

    body = [[cell(c, r[i]) for c, i in zip(cols, idx, strict=True)] for r in rows]
    head = [c + (" [kN]" if c.startswith("F_") else " [kN·m]" if c.startswith("T_") else "") for c in cols]
    return Table(f"{caption} ({len(rows)} loadcases, frame: {meta.get('frame', '?')})", head, body, [rel])


def loadcases_section(out: Path, summary: LoadcasesSummary) -> list[Block]:
    lc = summary
    head = ["n_samples", "n_conventional", "n_optimized", "sample_dt"]
    blocks: list[Block] = [Table("Loadcase sets", ["key", "value"],
                                 [[k, fmt(getattr(lc, k))] for k in head] +
                                 [["thesis", thesis("loadcases", "text")]],
                                 ["loadcases/summary.json"])]
    for name, cap in (("conventional", "Conventional loadcases (Table 3.1 rule)"),
                      ("optimized", "Optimized loadcases: boundary of the load clouds (Tables K.1-K.3)")):
        for rel in (f"loadcases/{name}.csv", f"loadcases/{name}_vehicle.csv"):
            t = loadcase_table(out, rel, cap)
            if t is not None:
                blocks.append(t)
                break
    rest = {k: v for k, v in lc.to_dict().items() if k not in (*head, "input_hashes", "coaster_mj_version")}
    if rest:
        blocks.append(summary_table("loadcases", rest))
    return blocks


def _pct(fraction) -> str:
    return "—" if fraction is None else fmt(100.0 * fraction, 3)


def _minus(v: float, digits: int) -> str:
    """A signed thesis figure as the thesis prints it (typographic minus)."""
    return f"{v:.{digits}f}".replace("-", "−")


def _reaction_reference(k: str) -> str:
    """Table 3.2's average (> 5) and maximum of one reaction, under the thesis's name."""
    ref = thesis("reactions", k, None)
    if ref is None:
        return "—"
    t = ref.get("rpd_pct")
    return f"{ref['name']}: {t[2]:.2f} % (max {t[3]:.2f} %)" if t else ref["name"]


def static_section(out: Path, summary: StaticSummary) -> list[Block]:
    """Table 3.3 (min/average/max of σ_max and d_max per set), eq. 3.4 and the reaction check
    of Table 3.2, each beside the thesis."""
    st = summary
    conv, opt = st.sets.get("conventional"), st.sets.get("optimized")
    ref = [thesis("static", k) for k in ("sigma_conventional_mpa", "sigma_optimized_mpa", "disp_conventional_mm",
                                         "disp_optimized_mm")]
    rows = []
    for name, suf in (("Minimum", "min"), ("Average", "mean"), ("Maximum", "max")):
        sig = [None if s_ is None else getattr(s_, f"sigma_vm_{suf}_pa") for s_ in (conv, opt)]
        dis = [None if s_ is None else getattr(s_, f"disp_{suf}_m") for s_ in (conv, opt)]
        rows.append([name] + [fmt(None if v is None else v * 1e-6) for v in sig]
                    + [fmt(None if v is None else v * 1e3) for v in dis] + [f"{r[suf]:g}" for r in ref])
    blocks: list[Block] = [Table(
        f"Maximum von Mises stress and displacement over the loadcases ({conv.n_loadcases if conv else '?'} "
        f"conventional, {opt.n_loadcases if opt else '?'} optimized; {st.n_dofs} DOFs, "
        f"mesh size {fmt(st.mesh_size_m)} m) beside the thesis (Table 3.3)",
        ["", "σ_max conv. [MPa]", "σ_max opt. [MPa]", "d_max conv. [mm]", "d_max opt. [mm]",
         "thesis σ conv.", "thesis σ opt.", "thesis d conv.", "thesis d opt."], rows, ["static/summary.json"])]
    c = st.optimized_vs_conventional
    blocks.append(Table("Proportional difference optimized vs conventional, (O − C) / C [%] (eq. 3.4)",
                        ["", "ours [%]", "thesis [%]"],
                        [["σ_max", fmt(c and c.sigma_vm_max_pct, 3), _minus(thesis("static", "sigma_vm_max_pct"), 2)],
                         ["d_max", fmt(c and c.disp_max_pct, 3), _minus(thesis("static", "disp_max_pct"), 2)]],
                        ["static/summary.json"]))
    for name, set_ in (("conventional", conv), ("optimized", opt)):
        rc = (set_ and set_.reaction_check) or {}
        if rc:
            blocks.append(Table(f"Reaction check, {name} set: RPD [%] between the FE pilots and the simulated "
                                "joint loads (eq. 3.2-3.3) beside the thesis (Table 3.2, average (> 5)); every "
                                "component the FE constrains, the front F_x (applied at the pilot, free in x) "
                                "and the F_x sum",
                                ["reaction", "kind", "min", "average (all)", "average (mean > 5)", "max", "counted",
                                 "thesis"],
                                [[k, v.kind]
                                 + [_pct(v.get(q)) for q in ("min_rpd", "avg_rpd_all", "avg_rpd_gt5", "max_rpd")]
                                 + [fmt(v.n_counted), _reaction_reference(k)] for k, v in rc.items()],
                                ["static/summary.json"]))
    keys = ["n_loadcases", "n_dofs", "n_elements", "mesh_size_m", "beam_mass_kg", "sigma_vm_max_pa",
            "disp_max_m", "assembly_s", "factorization_s", "solve_s", "solver", "wall_s"]
    blocks.append(Table(f"Static analysis: model and timing (thesis beam {thesis('model', 'beam_mass_kg')}; "
                        "Ansys ≈ 15 min for 39 loadcases)", ["quantity", "value"],
                        [[human(k), fmt(st.get(k))] for k in keys], ["static/summary.json"], quantities="rows"))
    if st.loadcases:
        blocks.append(Table("Per loadcase (cf. Table M.1)", ["set", "id", "σ_max [MPa]", "d_max [mm]"],
                            [[p.set, fmt(p.id), fmt(p.sigma_vm_max_pa * 1e-6), fmt(p.disp_max_m * 1e3)]
                             for p in st.loadcases], ["static/summary.json"]))
    return blocks


def step_streams(stage_dir: Path) -> list[Path]:
    """The per-step parquet streams of a transient stage (columns t, sigma_vm_max_pa, disp_max_m)."""
    import pyarrow.parquet as pq

    found = []
    for p in sorted(stage_dir.rglob("*.parquet")):
        names = set(pq.read_schema(p).names)
        if {"t", "sigma_vm_max_pa", "disp_max_m"} <= names:
            found.append(p)
    return found


def transient_section(out: Path, summary: TransientSummary) -> list[Block]:
    """Fig. 3.6 (σ_max and d_max against time per configuration) and Tables 3.5-3.6."""
    streams = [p for p in step_streams(out / "transient") if p.stem == "steps_full"] \
        or step_streams(out / "transient")
    blocks: list[Block] = []
    if not streams:
        return [Para("The transient stage wrote no per-step stream (t, sigma_vm_max_pa, disp_max_m).")]
    data = {}
    for p in streams:
        label = p.parent.name if p.stem == "steps_full" else p.relative_to(out / "transient").with_suffix("").as_posix()
        data[label] = _columns(p, ["t", "sigma_vm_max_pa", "disp_max_m"])
    inputs = [p.relative_to(out).as_posix() for p in streams]
    with figures.figure(2, 1, (9, 6), sharex=True) as (fig, ax, png):
        for label, d in data.items():
            ax[0, 0].plot(d["t"], d["sigma_vm_max_pa"] * 1e-6, lw=0.8, label=label)
            ax[1, 0].plot(d["t"], d["disp_max_m"] * 1e3, lw=0.8, label=label)
        ax[0, 0].set_ylabel("max von Mises [MPa]")
        ax[1, 0].set_ylabel("max displacement [mm]")
        ax[1, 0].set_xlabel("t [s]")
        ax[0, 0].legend(fontsize=7)
    blocks.append(Figure("transient_sigma_disp.png", "Maximum von Mises stress and displacement of the beam "
                         "against time, full transient (cf. Fig. 3.6)", png[0], inputs))
    for key, col, scale, unit, num, ref_key in (("sigma", "sigma_vm_max_pa", 1e-6, "MPa", "3.5", "sigma_mpa"),
                                                ("disp", "disp_max_m", 1e3, "mm", "3.6", "disp_mm")):
        rows = []
        for stat, fn, stat_key in (("Minimum", np.nanmin, "min"), ("Average", np.nanmean, "mean"),
                                   ("Maximum", np.nanmax, "max")):
            rows.append([stat] + [fmt(float(fn(d[col])) * scale) for d in data.values()]
                        + [", ".join(f"{v:g}" for v in thesis("transient", ref_key)[stat_key])])
        blocks.append(Table(f"Per-step maximum {'von Mises stress' if key == 'sigma' else 'displacement'} "
                            f"[{unit}] over the ride (cf. Table {num})",
                            ["", *data.keys(), "thesis config 1-4"], rows, inputs))
    return blocks


def msup_section(out: Path, summary: TransientSummary) -> list[Block]:
    """Tables 3.7-3.8 / O.1-O.2: deviation of mode superposition (and mode acceleration) from
    the full transient per mode count."""
    tr = summary
    blocks: list[Block] = []
    for c, cfg in tr.configurations.items():
        if not cfg.deviations:
            continue
        body = [[r.method, fmt(r.n_modes), fmt(r.dsigma_mean_pa * 1e-6, 3), fmt(r.dsigma_max_pa * 1e-6, 3),
                 fmt(r.ddisp_mean_m * 1e3, 3), fmt(r.ddisp_max_m * 1e3, 3), fmt(r.sigma_vm_max_dev_pct, 3),
                 fmt(r.disp_max_dev_pct, 3), fmt(r.wall_s, 3),
                 thesis("msup", r.n_modes) if r.method == "msup" else "—"] for r in cfg.deviations]
        blocks.append(Table(f"Deviation from the full transient (configurations.{c}.deviations; "
                            "cf. Tables 3.7-3.8, O.1-O.2)",
                            ["method", "modes", "mean Δσ [MPa]", "max Δσ [MPa]", "mean Δd [mm]", "max Δd [mm]",
                             "σ_max dev. [%]", "d_max dev. [%]", "wall [s]",
                             "thesis config 1: mean/max Δσ [MPa]; σ_max dev.; CPU"], body, ["msup/summary.json"]))
    if not blocks:
        blocks.append(Para("The msup stage's summary holds no deviation rows."))
    return blocks


def modal_section(out: Path, summary: ModalSummary) -> list[Block]:
    """Modal table (§3.6.1): frequency and automatic label per mode."""
    md = summary
    f, labels = md.frequencies_hz, md.labels
    ref = thesis("modal", "labels")
    rows = [[str(k), fmt(fk), lab, ref.get(str(k), "—")]
            for k, (fk, lab) in enumerate(zip(f, labels + [""] * (len(f) - len(labels)), strict=True), 1)]
    blocks: list[Block] = [Table(f"Modes of the beam with the static pilot constraints ({md.n_dof} "
                                 f"DOFs, mesh size {fmt(md.mesh_size_m)} m, {fmt(md.wall_s)} s); "
                                 f"thesis: {thesis('modal', 'text')}",
                                 ["mode", "f [Hz]", "label (ours)", "thesis"], rows, ["modal/summary.json"])]
    shapes = mode_shape_figure(out, labels, f)
    if shapes is not None:
        blocks.append(shapes)
    eff = md.effective_mass_fraction_cumulative
    if eff:
        blocks.append(Table("Cumulative effective-mass fraction of the retained modes per acceleration direction",
                            ["direction", "fraction"], [[k, fmt(v)] for k, v in eff.items()], ["modal/summary.json"]))
    return blocks


def mode_shape_figure(out: Path, labels: list[str], freqs: list[float], n: int = 3) -> Figure | None:
    """The first mode shapes (cf. Fig. 3.8): the beam's outer surface, deformed by the
    mass-normalised shape scaled to 10 % of the beam length, coloured by |shape|."""
    import meshio
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    files = sorted((out / "modal").glob("mode_*.vtu"))[:n]
    if not files:
        return None
    with figures.figure(1, len(files), (4.2 * len(files) + 0.8, 3.6), rect=(0, 0, 0.93, 1),
                        subplot_kw={"projection": "3d"}) as (fig, ax, png):
        for k, path in enumerate(files):
            m = meshio.read(path)
            phi = np.asarray(next(iter(m.point_data.values())))[:, :3]
            cells = next(c.data for c in m.cells if c.type.startswith("hexahedron"))
            tri = surface_triangles(cells)
            span = np.ptp(m.points, axis=0).max()
            pts = m.points + phi * (0.1 * span / max(np.abs(phi).max(), 1e-30))
            mag = np.linalg.norm(phi, axis=1)[tri].mean(axis=1)
            a = ax[0, k]
            a.add_collection3d(Poly3DCollection(pts[tri], facecolors=matplotlib_colors(mag / mag.max()),
                                                linewidths=0))
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            c, r = (lo + hi) / 2, (hi - lo).max() / 2
            a.set_xlim(c[0] - r, c[0] + r)
            a.set_ylim(c[1] - r, c[1] + r)
            a.set_zlim(c[2] - r, c[2] + r)
            a.set_title(f"mode {k + 1}: {freqs[k]:.0f} Hz, {labels[k] if k < len(labels) else ''}", fontsize=9)
            a.set_axis_off()
        # one colour scale for all panels: each shape is normalised to its own largest |φ|
        import matplotlib as mpl

        cax = fig.add_axes((0.94, 0.15, 0.015, 0.7))
        fig.colorbar(mpl.cm.ScalarMappable(norm=mpl.colors.Normalize(0.0, 1.0), cmap="viridis"), cax=cax,
                     label="|φ| / max |φ| (mass-normalised shape)")
    return Figure("modal_shapes.png", f"The first {len(files)} mode shapes, vehicle frame, deformation "
                  "exaggerated (cf. Fig. 3.8)", png[0], [p.relative_to(out).as_posix() for p in files])


def matplotlib_colors(x: np.ndarray) -> np.ndarray:
    import matplotlib

    return matplotlib.colormaps["viridis"](np.clip(x, 0.0, 1.0))


def fatigue_section(out: Path, summary: FatigueSummary) -> list[Block]:
    """Rainflow + Palmgren-Miner damage of the hot-spot stress history per configuration."""
    fa = summary
    keys = ["n_cycles", "max_range_pa", "damage_per_cycle", "cycle_time_s", "cycles_design_life",
            "damage_design_life", "life_years", "hotspot_node"]
    labels = ["cycles per ride", "largest range [MPa]", "damage per ride", "cycle time [s]", "rides in the design life",
              "damage over the design life", "life [years]", "hot-spot node"]
    scale = {"max_range_pa": 1e-6}
    rows = [[c] + [fmt(None if r.get(k) is None else r.get(k) * scale.get(k, 1.0), 4) for k in keys]
            for c, r in fa.configurations.items()]
    for row, r in zip(rows, fa.configurations.values(), strict=True):
        if r.damage_per_cycle == 0.0 and r.life_years is None:
            row[keys.index("life_years") + 1] = "∞ (no damage)"     # JSON holds an infinite life as null
    r0 = next(iter(fa.configurations.values()), None)
    duty = "" if r0 is None or r0.design_life_h is None else (
        f"; design life {fmt(r0.design_life_h)} operating hours (EN 13814), duty {fmt(r0.hours_per_day)} h/day, "
        f"{fmt(r0.days_per_year)} days/year")
    head = (f"S-N curve {fa.curve} ({fa.curve_source}), stress measure "
            f"{fa.stress_measure.replace('_', ' ')}, γ_Ff {fa.gamma_Ff}, γ_Mf {fa.gamma_Mf}{duty}; "
            f"history: {fa.method} transient")
    blocks: list[Block] = [
        Para(head),
        Table("Fatigue damage at the hot spot per ride and over the design life (not made in the thesis; §5 "
              "recommends it)", ["configuration"] + labels, rows,
              ["fatigue/summary.json"] + [f"transient/{c}/steps_{fa.method}.parquet" for c in fa.configurations])]
    welds = [[c, name, f"{w['detail']} / {w['shear_detail']}", fmt(w["sigma_perp"]["max_range_pa"] * 1e-6, 4),
              fmt(w["tau"]["max_range_pa"] * 1e-6, 4), fmt(w["sigma_perp"].get("damage_design_life"), 4),
              fmt(w["tau"].get("damage_design_life"), 4), fmt(w.get("interaction_design_life"), 4)]
             for c, r in fa.configurations.items() for name, w in (r.welds or {}).items()]
    if welds:
        blocks.append(Table("EN 1993-1-9 at the welds of the vehicle file (quasi-static stress at the nearest node): "
                            "direct stress range normal to the weld Δσ⊥ and shear range along it Δτ, each with its "
                            "detail category; damage over the design life and the interaction of eq. (8.3)",
                            ["configuration", "weld", "detail σ / τ", "Δσ⊥ max [MPa]", "Δτ max [MPa]", "D σ⊥",
                             "D τ", "D σ⊥ + D τ"], welds, ["fatigue/summary.json", "models/spinning_car.toml"]))
    margin = fatigue_margin_table(fa)
    if margin is not None:
        blocks.append(margin)
    return blocks


MARGIN_KEYS = ["max_range_pa", "utilisation_D", "utilisation_L", "reserve_factor", "damage_code", "damage_uncut"]
MARGIN_LABELS = ["largest range [MPa]", "utilisation of Δσ_D", "utilisation of Δσ_L", "reserve factor",
                 "damage per ride (code)", "damage per ride (uncut curve)"]
MARGIN_HISTORIES = [("transient_hotspot", "peak-stress node, transient"),
                    ("range_hotspot", "largest-range node, sample step"),
                    ("range_hotspot_native", "largest-range node, native step")]


def margin_rows(configs: dict[str, FatigueMargin | QuasiStaticMargin], label: str = "") -> list[list[str]]:
    """One row per configuration (``config_N``) and hot-spot history of its margins."""
    rows = []
    for c, fm in configs.items():
        for key, what in MARGIN_HISTORIES:
            m = fm.get(key)
            if m:
                rows.append([f"{label}{c}", what]
                            + [fmt(None if m.get(k) is None else m.get(k) * (1e-6 if k == "max_range_pa" else 1.0))
                               for k in MARGIN_KEYS])
    return rows


def _margins(fa: FatigueSummary | None) -> dict[str, FatigueMargin]:
    if fa is None:
        return {}
    return {c: r.fatigue_margin for c, r in fa.configurations.items() if r.fatigue_margin is not None}


def fatigue_margin_table(fatigue: FatigueSummary) -> Table | None:
    """How far from failure: utilisation γ·Δσ_max/Δσ_D and /Δσ_L, reserve factor Δσ_D/(γ·Δσ_max),
    damage with the code's cut-off and on the full curve, at both hot spots and both time steps."""
    rows = margin_rows(_margins(fatigue))
    if not rows:
        return None
    return Table("Fatigue margin (EN 1993-1-9): utilisation of the constant-amplitude limit Δσ_D and the "
                 "cut-off Δσ_L by the largest design range, reserve factor Δσ_D / (γ Δσ_max), Miner damage per "
                 "ride with the code's limits and on the uncut curve (m1 = 3, then m2 = 5 without cut-off)",
                 ["configuration", "hot spot, history"] + MARGIN_LABELS, rows, ["fatigue/summary.json"])


def calibrated_section(out: Path, summary: CalibratedSummary) -> list[Block]:
    """The default beam and the beam calibrated to the thesis side by side."""
    cal = summary
    st, md = StaticSummary.read_if(out / "static"), ModalSummary.read_if(out / "modal")
    fa = FatigueSummary.read_if(out / "fatigue")
    sets = {} if st is None else st.sets

    def mpa(v):
        return fmt(None if v is None else v * 1e-6)

    def mm(v):
        return fmt(None if v is None else v * 1e3)

    def of(k, attr):
        return None if k not in sets else getattr(sets[k], attr)

    rows = [["beam mass [kg]", fmt(st and st.beam_mass_kg), fmt(cal.beam_mass_kg), thesis("model", "beam_mass_kg")]]
    for k in ("conventional", "optimized"):
        rows.append([f"σ_max {k} [MPa]", mpa(of(k, "sigma_vm_max_pa")), mpa(cal.sigma_vm_max_pa.get(k)),
                     f"{thesis('static', f'sigma_{k}_mpa')['max']:.2f} (Table 3.3, its loads)"])
        rows.append([f"d_max {k} [mm]", mm(of(k, "disp_max_m")), mm(cal.disp_max_m.get(k)),
                     f"{thesis('static', f'disp_{k}_mm')['max']:.3f} (Table 3.3, its loads)"])
    f0, f1 = ([] if md is None else md.frequencies_hz), cal.frequencies_hz
    ref = thesis("modal", "frequencies_hz")
    for k in range(max(len(f0), len(f1))):
        rows.append([f"mode {k + 1} [Hz]", fmt(f0[k] if k < len(f0) else None), fmt(f1[k] if k < len(f1) else None),
                     ref.get(str(k + 1), "—")])
    blocks: list[Block] = [Table("Default beam and the beam calibrated to the thesis (Table M.1 fit, "
                                 "python -m scripts.studies.beam_calibration) on the same loads", ["", "default", "thesis_calibrated",
                                                                                 "thesis"], rows,
                                 ["static/summary.json", "modal/summary.json", "calibrated/summary.json"])]
    frows = margin_rows(_margins(fa), "default ")
    frows += margin_rows(cal.fatigue.configurations, "calibrated ")
    if frows:
        blocks.append(Table("Fatigue margin, default (fatigue stage) and calibrated beam (quasi-static)",
                            ["beam, configuration", "hot spot, history"] + MARGIN_LABELS, frows,
                            ["fatigue/summary.json", "calibrated/summary.json"]))
    return blocks


DYNAMICS_LABELS = {"pivot_force": "pivot |F| [N]", "front_force": "front axle |F| [N]",
                   "rear_force": "rear axle |F| [N]", "running_wheel_load": "running wheel load [N]",
                   "beam_vertical": "beam CoM vertical acceleration [m/s²]",
                   "beam_vertical_filtered": "beam CoM vertical acceleration, 5 Hz [m/s²]",
                   "en13814_utilisation": "EN 13814 utilisation (5 Hz) [-]"}


def dynamics_section(out: Path, summary: DynamicsSummary) -> list[Block]:
    """The amplification table: realistic (compliant wheels, irregular rails) against rigid ride."""
    if not summary.written:
        return [Para(f"Not ridden in this run ({summary.reason}).")]
    rows = []
    for key, res in (summary.configurations or {}).items():
        for q, row in res["table"].items():
            rows.append([key, DYNAMICS_LABELS.get(q, q), fmt(row["rigid_peak"]), fmt(row["realistic_peak"]),
                         fmt(row["peak_factor"], 3), fmt(row["rigid_rms"]), fmt(row["realistic_rms"]),
                         fmt(row["rms_factor"], 3), fmt(summary.en13814_practice, 3)])
        sp = res["wheel_load_spectrum"]
        above = fmt(sp["realistic"]["dominant_from_hz"])
        rows.append([key, f"running wheel load: dominant frequency above {above} Hz [Hz]",
                     fmt(sp["rigid"]["dominant_hz"]), fmt(sp["realistic"]["dominant_hz"]), "—", "—", "—", "—", "—"])
        rows.append([key, f"running wheel load: RMS above {above} Hz [N]", "—", "—", "—",
                     fmt(sp["rigid"]["vibration_rms_N"]), fmt(sp["realistic"]["vibration_rms_N"]),
                     fmt(None if not sp["rigid"]["vibration_rms_N"] else
                         sp["realistic"]["vibration_rms_N"] / sp["rigid"]["vibration_rms_N"], 3), "—"])
    for k, row in (summary.stress or {}).items():
        rows.append(["all", f"σ_max {k} loadcases [MPa]", fmt(row["rigid_sigma_vm_max_pa"] * 1e-6),
                     fmt(row["realistic_sigma_vm_max_pa"] * 1e-6), fmt(row["factor"], 3), "—", "—", "—",
                     fmt(summary.en13814_practice, 3)])
    for key, row in (summary.fatigue or {}).items():
        a, b = row["rigid"], row["realistic"]
        rows.append([key, "fatigue: largest stress range, hot spot [MPa]", fmt(a["max_range_pa"] * 1e-6),
                     fmt(b["max_range_pa"] * 1e-6), fmt(row["range_factor"], 3), "—", "—", "—",
                     fmt(summary.en13814_practice, 3)])
        rows.append([key, "fatigue: reserve factor [-]", fmt(a["reserve_factor"]), fmt(b["reserve_factor"]),
                     "—", "—", "—", "—", "—"])
        rows.append([key, "fatigue: damage per year (uncut) [-]", fmt(a["damage_uncut_per_year"]),
                     fmt(b["damage_uncut_per_year"]), "—", "—", "—", "—", "—"])
    return [Para("The realistic ride (compliant Hertz + Hunt-Crossley wheels with their play, over the "
                 f"irregular rails of {summary.irregularity or 'the design rails'}) beside the thesis's rigid ride "
                 "of each configuration (full cycles of the same ride): each figure's dynamic amplification "
                 "factor (realistic / rigid) beside the 1.44 of EN 13814 / DIN 4112 practice (impact 1.2 x "
                 "vibration 1.2). The wheel-load rows give the loads' spectrum above the standards' 5 Hz: its "
                 "dominant frequency and RMS (the vibration the rigid ride lacks). The σ_max rows: the "
                 "conventional and optimized loadcases (§3.1) of all realistic rides on the static stage's "
                 "beam, beside the static stage's of the rigid rides; the fatigue rows: the governing margin of each "
                 "ride, quasi-statically on the default beam (the same method for both)."),
            Table("Dynamic amplification, realistic against rigid ride", ["configuration", "quantity", "rigid peak",
                  "realistic peak", "peak factor", "rigid RMS", "realistic RMS", "RMS factor", "EN 13814 practice"],
                  rows, ["dynamics/summary.json", "dynamics/amplification.csv", "static/summary.json"],
                  quantities="mixed")]


def flexible_section(out: Path, summary: FlexibleSummary) -> list[Block]:
    """Rigid ride + one-way FE transient against the coupled flexible ride (fem.flex_compare)."""
    if not summary.written:
        return [Para(f"Not run: {summary.reason}.")]
    rows = []
    for key, c in (summary.configurations or {}).items():
        lp, s, d, rb = c["loads"], c["sigma_vm_max_mpa"], c["deflection_max_mm"], c["rigid_body_assumption"]
        ratio = c["fatigue"]["damage_ratio"]
        rows.append([key, fmt(lp["pivot"]["rigid"]["peak_n"] / 1e3), fmt(lp["pivot"]["flexible"]["peak_n"] / 1e3),
                     fmt(lp["pivot"]["rms_diff_pct"]), fmt(lp["front"]["rms_diff_pct"]), fmt(lp["rear"]["rms_diff_pct"]),
                     fmt(s["rigid_one_way"]), fmt(s["coupled"]),
                     fmt(c["fatigue"]["rigid_one_way"]["range_max_mpa"]), fmt(c["fatigue"]["coupled"]["range_max_mpa"]),
                     "—" if ratio is None else fmt(ratio), fmt(d["rigid_one_way"]), fmt(d["coupled"]),
                     f"{'holds' if rb['holds'] else 'does not hold'} ({fmt(rb['largest_diff_pct'])} %)"])
    head = ["configuration", "pivot peak rigid [kN]", "pivot peak coupled [kN]", "pivot RMS diff [%]",
            "front RMS diff [%]", "rear RMS diff [%]", "σ_max rigid + FE [MPa]", "σ_max coupled [MPa]",
            "largest range rigid + FE [MPa]", "largest range coupled [MPa]", "damage ratio rigid/coupled",
            "deflection rigid + FE [mm]", "deflection coupled [mm]", f"rigid body (≤ {fmt(summary.holds_pct)} %)"]
    return [Para(f"The chassis beam's Craig–Bampton reduced FE (cut-off {fmt(summary.cutoff_hz)} Hz, "
                 f"{summary.n_coordinates} coordinates, modal damping {fmt(summary.damping_ratio)}) two-way coupled "
                 "in the ride, against the rigid ride whose loads drive the one-way transient on the same reduced "
                 "beam (docs/flexible_beam.md)."),
            Table("Rigid ride + one-way FE transient against the coupled flexible ride", head, rows,
                  ["flexible/summary.json", "flexible/comparison.md"], quantities="mixed")]


# a section takes the stage's summary: its typed summary (build.SUMMARY_TYPES) or the plain mapping
SECTIONS: dict[str, Callable[[Path, Any], list[Block]]] = {
    "track": track_section,
    "model": model_section,
    "ride": ride_section,
    "accel": accel_section,
    "static": static_section,
    "loadcases": loadcases_section,
    "transient": transient_section,
    "msup": msup_section,
    "modal": modal_section,
    "fatigue": fatigue_section,
    "calibrated": calibrated_section,
    "dynamics": dynamics_section,
    "flexible": flexible_section,
}
