"""Envelopes of a finished sweep (issue 18): worst EN 13814 utilisation per seat, the loadcases
of the whole load cloud, and the sensitivity of the governing quantities to each factor.

- Worst utilisation per seat: the largest ``u_seatK`` (accel.assess "worst" criterion: the
  single-axis u = |a|/|a_adm| or the radial utilisation sqrt(f) of eq. 2.8-2.10) over the
  finished cases, with the case it comes from.
- Loadcases: the union of every ok case's load samples (each sample keeps its case number in
  ``config``) through the loads stage's own methods, conventional (§3.1, Table 3.1) and
  optimized (convex boundary, Tables K.1-K.3), written in the loadcase CSV format the FE stages
  read (docs/interfaces.md, loads/loadcase_io.py).
- Sensitivity of max |F_pivot| and max utilisation: Spearman's rank correlation with each
  numeric factor (scipy.stats.spearmanr; monotone, scale-free; occupancy ranked by its number
  of passengers) and the main effect of every
  factor (mean response per level, or per quartile bin of a sampled factor, minus the mean;
  the effect's size is the spread max - min of those means, as in a main-effects plot).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from coaster_mj import __version__
from coaster_mj.errors import CoasterError
from coaster_mj.io import to_json
from coaster_mj.loads import conventional as cv
from coaster_mj.loads.loadcase_io import LoadcaseSet, write_loadcases
from coaster_mj.loads.sampling import LOADCASE_COLUMNS, REACTION_COLUMNS, concat
from coaster_mj.sweep.spec import SEATS

RESPONSES = ("max_F_pivot_N", "max_utilisation")
N_BINS = 4   # quartile bins of a sampled (continuous) factor for its main effect


def worst_per_seat(cases: pa.Table) -> list[dict]:
    """Per seat: the largest utilisation over the ok cases, its case and criterion."""
    rows = cases.to_pylist()
    out = []
    for k in range(1, SEATS + 1):
        cand = [r for r in rows if r.get("status") == "ok" and r.get(f"u_seat{k}") is not None
                and np.isfinite(r[f"u_seat{k}"])]
        if not cand:
            out.append({"seat": k, "max_utilisation": None, "case": None, "criterion": None, "n_cases": 0})
            continue
        best = max(cand, key=lambda r: r[f"u_seat{k}"])
        out.append({"seat": k, "max_utilisation": float(best[f"u_seat{k}"]), "case": int(best["case"]),
                    "criterion": best[f"criterion_seat{k}"], "n_cases": len(cand)})
    return out


def union_samples(out: Path, cases: pa.Table) -> dict[str, np.ndarray]:
    """The load samples of every ok case of ``cases`` (one part file at a time), renumbered."""
    cols = [c for c in LOADCASE_COLUMNS if c != "id"] + REACTION_COLUMNS
    parts = []
    for r in cases.select(["case", "key", "status"]).to_pylist():
        if r["status"] != "ok":
            continue
        p = Path(out) / "samples" / f"case={r['case']:05d}" / f"{r['key']}.parquet"
        t = pq.read_table(p, columns=cols)
        parts.append({c: t.column(c).to_numpy() for c in cols})
    if not parts:
        raise CoasterError(f"{out}: no finished case with load samples: no envelope")
    return concat(parts)


def loadcases(samples: dict[str, np.ndarray]) -> tuple[dict, dict]:
    """Conventional and optimized (convex) loadcases of the union, vehicle frame."""
    if samples["t"].size < 4:
        raise CoasterError(f"only {samples['t'].size} load samples in the sweep: too few for an envelope")
    conv = cv.conventional_loadcases(samples, cv.VEHICLE, True)
    opt, _ = cv.optimized_loadcases(samples, cv.VEHICLE, "convex")
    return conv, opt


def write_loadcase_files(out_dir: Path, conv: dict, opt: dict) -> dict[str, Path]:
    """conventional.csv and optimized.csv (vehicle frame) plus the thesis-frame copies."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, t in (("conventional", conv), ("optimized", opt)):
        lcs = LoadcaseSet.from_columns(t, set_name=f"sweep {name}")
        paths[name] = write_loadcases(out_dir / f"{name}.csv", lcs, frame="vehicle")
        write_loadcases(out_dir / f"{name}_thesis.csv", lcs, frame="thesis")
    return paths


def _numeric(values) -> np.ndarray | None:
    try:
        a = np.asarray(values, float)
    except (TypeError, ValueError):
        return None
    return a


def sensitivity(cases: pa.Table, factors: list[str]) -> list[dict]:
    """Spearman rank correlation and main-effect spread of each factor for each response."""
    from scipy.stats import spearmanr

    ok = cases.filter(pc.equal(cases.column("status"), "ok"))
    out = []
    for f in factors:
        if f not in ok.column_names:
            continue
        x_raw = ok.column(f).to_pylist()
        # occupancy: ranked by the number of passengers (a seat string is no number)
        x = np.array([p.count("1") for p in x_raw], float) if f == "occupancy" else _numeric(x_raw)
        for resp in RESPONSES:
            if resp not in ok.column_names:
                continue
            y = np.asarray(ok.column(resp).to_pylist(), float)
            m = np.isfinite(y)
            rho = None
            if x is not None and m.sum() >= 3 and np.ptp(x[m]) > 0 and np.ptp(y[m]) > 0:
                rho = float(spearmanr(x[m], y[m]).statistic)
            levels, means = main_effect([v for v, k in zip(x_raw, m, strict=True) if k], y[m])
            out.append({"factor": f, "response": resp, "spearman": rho, "levels": levels, "means": means,
                        "effect": float(np.ptp(means)) if len(means) > 1 else 0.0})
    return out


def main_effect(x: list, y: np.ndarray) -> tuple[list, list[float]]:
    """Mean response per level (listed values) or per quartile bin (more than 8 distinct values)."""
    if not len(y):
        return [], []
    distinct = sorted(set(x), key=lambda v: (str(type(v)), v))
    if len(distinct) <= 8:
        return distinct, [float(np.mean([yi for xi, yi in zip(x, y, strict=True) if xi == d])) for d in distinct]
    xa = np.asarray(x, float)
    edges = np.quantile(xa, np.linspace(0, 1, N_BINS + 1))
    idx = np.clip(np.searchsorted(edges, xa, side="right") - 1, 0, N_BINS - 1)
    levels, means = [], []
    for b in range(N_BINS):
        sel = idx == b
        if sel.any():
            levels.append(f"{edges[b]:.3g}-{edges[b + 1]:.3g}")
            means.append(float(y[sel].mean()))
    return levels, means


def write_envelopes(out: Path, cases: pa.Table, factors: list[str], meta: dict) -> tuple[dict, dict | None]:
    """Envelopes of the finished cases into ``out`` (``envelope/`` loadcase files and
    ``envelope.json``); returns the envelope summary and the union of the ok cases' load
    samples (None when no case is ok), which the sweep's report page plots."""
    out = Path(out)
    summary = {"version": __version__, **meta,
               "n_cases": cases.num_rows,
               "status": {s: cases.column("status").to_pylist().count(s) for s in ("ok", "failed", "error")},
               "worst_per_seat": worst_per_seat(cases)}
    samples = None
    if summary["status"]["ok"]:
        samples = union_samples(out, cases)
        conv, opt = loadcases(samples)
        paths = write_loadcase_files(out / "envelope", conv, opt)
        summary["loadcases"] = {"n_samples": int(samples["t"].size), "n_conventional": int(conv["id"].size),
                                "n_optimized": int(opt["id"].size),
                                "cases_on_boundary": sorted({int(c) for c in opt["config"]}),
                                "files": {k: str(p.relative_to(out)) for k, p in paths.items()},
                                "max_F_abs_N": {"conventional": cv.load_magnitude_max(conv),
                                                "optimized": cv.load_magnitude_max(opt)}}
    summary["sensitivity"] = sensitivity(cases, factors)
    (out / "envelope.json").write_text(to_json(summary) + "\n")
    return summary, samples
