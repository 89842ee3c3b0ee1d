"""Assemble the report from the stage directories, in the order of the thesis.

Each stage has a section: its own figures and tables (``sections.py`` where the stage's
outputs are known in detail) and always its ``summary.json`` headline numbers and every PNG
the stage wrote, so no stage's result is left out of the report. Stages that did not finish
in this run are named with their state, never filled from an older directory.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from coaster_mj.accel.summary import AccelSummary
from coaster_mj.contract import Record, Summary
from coaster_mj.fem.flex_compare import FlexibleSummary
from coaster_mj.fem.summary import (
    CalibratedSummary,
    FatigueSummary,
    ModalSummary,
    StaticSummary,
    TransientSummary,
)
from coaster_mj.io.outputs import STAGE_RECORD as RECORD
from coaster_mj.io.shipped import shipped_dir
from coaster_mj.io.summary import read_summary
from coaster_mj.loads.summary import DynamicsSummary, LoadcasesSummary
from coaster_mj.report import html, markdown, sections, sweep_section, train_section
from coaster_mj.report.doc import Block, Figure, Heading, Para, Table, fmt, summary_table
from coaster_mj.report.figures import compress_png
from coaster_mj.report.labels import human, is_raw_key
from coaster_mj.report.outline import ORDER, report_order, stage_names
from coaster_mj.report.verdict import verdict_block
from coaster_mj.sim.summary import RideSummary
from coaster_mj.sweep.summary import SweepStageSummary
from coaster_mj.track.summary import TrackSummary
from coaster_mj.vehicle.summary import ModelSummary

__all__ = ["ORDER", "build_blocks", "portable", "relative_paths", "report_order",
           "stage_names", "summary_table", "tidy_table", "write_report"]

TITLE = "coaster-mj pipeline report"

# Thesis times for the run-time table; None: the thesis gives no time.
THESIS_TIME = {
    "ride": "265 s CPU per configuration (Simulink, 100 s ride, Δs = 1 m; Table 2.3)",
    "static": "≈ 15 min for the 39 optimized loadcases (Ansys; §3.4)",
    "transient": "full: ≈ 110 min per configuration, > 8 h for all 1604 steps; MSUP 3 / 7 / 10 / 13 modes: "
                 "12 / 18 / 19 / 22 min per configuration (Ansys; §3.5, Table 3.8)",
}

def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")


def stage_figures(out: Path, stage: str, used: set[str]) -> list[Figure]:
    """Every PNG the stage wrote that a specific section has not shown yet."""
    figs = []
    sdir = out / stage
    for png in sorted(sdir.rglob("*.png")):
        rel = png.relative_to(out).as_posix()
        if rel in used:
            continue
        name = _slug(png.relative_to(sdir).with_suffix("").as_posix())
        figs.append(Figure(f"{stage}_{name}.png", f"{stage}: {png.stem.replace('_', ' ')}",
                           png.read_bytes(), [rel]))
    return figs


def runtime_table(out: Path, stages: list[str]) -> Table:
    import os

    rows, total = [], 0.0
    for name in stages:
        try:
            rec = json.loads((out / name / RECORD).read_text())
            wall = fmt(float(rec["wall_s"]), 3)
            total += float(rec["wall_s"])
        except (OSError, ValueError, KeyError):
            wall = "this report" if name == "report" else "not run"
        rows.append([name, wall, THESIS_TIME.get(name, "—")])
    rows.append(["total (stages before the report)", fmt(total, 4), "—"])
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    return Table("Run time per stage (wall, this machine: "
                 f"{os.cpu_count()} CPUs, load average {load} when the report was written) beside the thesis's "
                 "times; ride and transient cover all configurations of the run, the rides in "
                 "parallel processes", ["stage", "wall [s]", "thesis"], rows, [f"{s}/{RECORD}" for s in stages])


def train_blocks(out: Path, available: tuple[str, ...]) -> list[Block]:
    """The report of a train's run (``train_section``): the track, the train's own
    section, per car the single car's sections, the modal analysis (one beam for all cars) and
    the replay."""
    blocks: list[Block] = [verdict_block(out, train=True),
                           Para("The whole analysis of a train of spinning roller-coaster cars on one track: "
                                "each section names the thesis sections it mirrors and every table and figure "
                                "the files it was made from (paths relative to the pipeline directory).")]
    titles = {key: title for key, _, title, _ in ORDER}
    rows = [[key, f"{stage}/", title, "finished" if stage in available else "did not finish"]
            for key, stage, title, _ in (ORDER[0], ORDER[1], train_section.TRAIN_ROW)]
    rows += [[f"{key} (per car)", f"{train_section.car_dir('car_K', stage)}/", titles[key],
              f"{sum(1 for a in available if a.startswith('cars/') and a.endswith('/' + stage))} car(s) finished"
              if stage in train_section.CAR_STAGES else ("finished" if stage in available else "did not finish")]
             for key, stage in train_section.CAR_SECTIONS]
    rows += [[key, f"{stage}/", title, "finished" if stage in available else "did not finish"]
             for key, stage, title, _ in ORDER if key in ("modal", "replay")]
    blocks += [Heading("Stages", 2, "stages"),
               Table("Report sections and the stage directories they read", ["section", "stage dir", "content",
                                                                             "state"], rows, ["summary.json"])]
    for key, stage, title, ref in (ORDER[0], ORDER[1], train_section.TRAIN_ROW):
        blocks.append(Heading(f"{title} ({key})", 2, key))
        blocks.append(Para(f"Thesis: {ref}. Stage directory: {stage}/."))
        if stage not in available:
            blocks.append(Para(f"Stage {stage} did not finish in this run; nothing of an older run is shown."))
            continue
        if key == "train":
            blocks += train_section.train_section(out)
        elif key == "model":      # the train's numbers: no single car's thesis values beside them
            blocks.append(summary_table(stage, stage_summary(out, stage).to_dict()))
        else:
            blocks += sections.track_section(out, stage_summary(out, stage)) + stage_figures(out, stage, set())
    if "ride" in available:
        blocks += train_section.car_sections(out, available, sections.SECTIONS, stage_summary, titles,
                                             stage_figures, summary_table)
    for key, stage, title, ref in ORDER:
        if key not in ("modal", "replay"):
            continue
        blocks.append(Heading(f"{title} ({key})", 2, key))
        blocks.append(Para(f"Thesis: {ref}. Stage directory: {stage}/."))
        if stage not in available:
            blocks.append(Para(f"Stage {stage} did not finish in this run; nothing of an older run is shown."))
            continue
        summary = stage_summary(out, stage)
        made = sections.SECTIONS[key](out, summary) if key in sections.SECTIONS else []
        beams = train_section.modal_beams_table(out) if key == "modal" else None
        made += [beams] if beams is not None else []
        blocks += made or [summary_table(stage, summary.to_dict() if isinstance(summary, Record) else summary)]
        blocks += stage_figures(out, stage, {i for b in made if isinstance(b, Figure) for i in b.inputs})
    blocks.append(Heading("Run times", 2, "runtimes"))
    blocks.append(runtime_table(out, [*train_section.stage_names(out, available), "report"]))
    return blocks


def build_blocks(out: Path, available: tuple[str, ...], sweep: bool = False) -> list[Block]:
    blocks: list[Block] = [verdict_block(out),
                           Para("The whole analysis of the spinning roller-coaster car on one track and "
                                "one vehicle definition: each section names the thesis sections it "
                                "mirrors and every table and figure the files it was made from "
                                "(paths relative to the pipeline directory).")]
    if sweep:
        blocks.append(Para("This run swept the operating cases of a sweep file (pipeline --sweep) in place "
                           "of the four configurations: the FE stages solve the sweep's envelope "
                           "loadcases and its governing cases (section sweep)."))
    order = report_order(sweep)
    blocks += sections.overview(out, available, order)
    specific_of = {**sections.SECTIONS, "sweep": sweep_section.sweep_section}
    for key, stage, title, ref in order:
        blocks.append(Heading(f"{title} ({key})", 2, key))
        blocks.append(Para(f"Thesis: {ref}. Stage directory: {stage}/."))
        summary = stage_summary(out, stage) if stage in available else None
        if summary is None:
            blocks.append(Para(f"Stage {stage} did not finish in this run; see the pipeline log and "
                               "summary.json of the pipeline directory. Nothing of an older run is shown."))
            continue
        specific = specific_of.get(key)
        used: set[str] = set()
        if specific is not None:
            made = specific(out, summary)
            blocks += made
            used = {i for b in made if isinstance(b, Figure) for i in b.inputs}
        if specific is None or not any(isinstance(b, Table) for b in made):
            blocks.append(summary_table(stage, summary.to_dict() if isinstance(summary, Record) else summary))
        if key == stage:
            blocks += stage_figures(out, stage, used)
    blocks.append(Heading("Run times", 2, "runtimes"))
    blocks.append(runtime_table(out, stage_names(sweep) + ["report"]))
    return blocks


#: the typed summary.json of each stage whose sections read it by field
SUMMARY_TYPES: dict[str, type[Summary]] = {
    "track": TrackSummary, "model": ModelSummary, "ride": RideSummary, "accel": AccelSummary,
    "sweep": SweepStageSummary, "loadcases": LoadcasesSummary, "static": StaticSummary, "modal": ModalSummary,
    "transient": TransientSummary, "fatigue": FatigueSummary, "calibrated": CalibratedSummary,
    "dynamics": DynamicsSummary,
    "flexible": FlexibleSummary}


def stage_summary(out: Path, stage: str) -> Summary | dict[str, Any] | None:
    """The summary of ``out/stage``: its typed summary where the stage has one (a missing or
    renamed field is an error naming the file and field), else the file's mapping."""
    typ = SUMMARY_TYPES.get(stage)
    return typ.read(out / stage) if typ is not None else read_summary(out / stage)


_NUMBER = re.compile(r"^[-+−]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$", re.IGNORECASE)
NOISE = 1e-9     # a value below 1e-9 of its column's largest is round-off of a zero (T_rear 1.267e-15)


def tidy_table(t: Table) -> Table:
    """Round-off zeros shown as 0: a number below NOISE x the largest of *the same quantity* -
    its column where each column is one quantity (``t.quantities == "columns"``), its row where
    each row is one (key/value and transposed tables); a table of mixed quantities is left as it
    is. (Comparing a key/value table's 1.1e-4 m displacement with its 5e7 Pa stress in the same
    column turned the displacement into 0.)"""
    if not t.rows or t.quantities == "mixed":
        return t
    width = max(len(r) for r in t.rows)
    lines = range(width) if t.quantities == "columns" else range(len(t.rows))
    for j in lines:
        cells = ([(i, j) for i, r in enumerate(t.rows) if j < len(r)] if t.quantities == "columns"
                 else [(j, k) for k in range(1, len(t.rows[j]))])
        vals = {}
        for i, k in cells:
            c = t.rows[i][k]
            if isinstance(c, str) and _NUMBER.match(c.strip()):
                vals[(i, k)] = float(c.strip().replace("−", "-"))
        big = max((abs(v) for v in vals.values()), default=0.0)
        for (i, k), v in vals.items():
            if v != 0.0 and abs(v) < NOISE * big:
                t.rows[i][k] = "0"
    return t


def _label(text: str) -> str:
    """A header or cell with each bare identifier (``config_1``, ``pmp2``, ``max_range_pa``) in
    human words; file paths and other words as they are."""
    if is_raw_key(text):
        return human(text)
    return " ".join(human(w) if is_raw_key(w) else w for w in text.split(" "))


def relative_paths(text: str, out: Path) -> str:
    """Text without a path of the machine that wrote it: paths below the pipeline directory
    or the project as relative paths, any other absolute path by its last two parts."""
    data_root = shipped_dir("models").parent     # the checkout, or coaster_mj/_shipped when installed
    for root in sorted({str(out), str(out.resolve()), str(data_root), str(Path.cwd())}, key=len, reverse=True):
        text = text.replace(root.rstrip("/") + "/", "")
    return re.sub(r"(?<![\w.~])/(?:[\w.+-]+/)+[\w.+-]+", lambda m: "/".join(m.group(0).split("/")[-2:]), text)


def portable(blocks: list[Block], out: Path) -> list[Block]:
    """Every text of the report relative (see :func:`relative_paths`), tables tidied."""
    for b in blocks:
        if isinstance(b, Para):
            b.text = relative_paths(b.text, out)
        elif isinstance(b, Table):
            b.caption = relative_paths(b.caption, out)
            b.header = [_label(str(h)) for h in b.header]
            b.rows = [[_label(relative_paths(str(c), out)) for c in r] for r in b.rows]
            b.inputs = [relative_paths(i, out) for i in b.inputs]
            tidy_table(b)
        elif isinstance(b, Figure):
            b.caption = relative_paths(b.caption, out)
            b.inputs = [relative_paths(i, out) for i in b.inputs]
            b.png = compress_png(b.png)
    return blocks


def write_report(out: Path, work: Path, available: tuple[str, ...], sweep: bool = False,
                 train: bool = False) -> dict[str, Any]:
    """Write ``work/report.html`` (self-contained), ``work/report.md`` and ``work/figures/``
    (``sweep``: the report of a ``pipeline --sweep`` run; ``train``: of a train's run)."""
    blocks = portable(train_blocks(out, available) if train else build_blocks(out, available, sweep), out)
    (work / "report.html").write_text(html.render(blocks, TITLE))
    markdown.write_figures(blocks, work / "figures")
    (work / "report.md").write_text(markdown.render(blocks, TITLE, "figures/"))
    names = train_section.stage_names(out, available) if train else stage_names(sweep)
    return {"n_figures": sum(isinstance(b, Figure) for b in blocks),
            "n_tables": sum(isinstance(b, Table) for b in blocks),
            "stages_reported": [s for s in names if s in available],
            "stages_missing": [s for s in names if s not in available]}
