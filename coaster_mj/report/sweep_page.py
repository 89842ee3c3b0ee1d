"""The report page of a sweep: a self-contained ``report.html`` (tables, matplotlib figures
embedded as base64 PNG) of the cases and the envelopes that ``coaster_mj.sweep.envelope``
computed (``write_envelopes``); written by ``coaster-mj sweep`` and the pipeline's sweep stage."""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from coaster_mj.sweep import envelope as env

PLOT_COLS = 3


# --------------------------------------------------------------------------------------------

def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4g}"
    return html.escape(str(v))


def _table(rows: list[dict], cols: list[str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(c))}</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fig_cloud(samples: dict) -> str:
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    c = samples["config"]
    for ax, (a, b) in zip(axs, (("F_x", "F_z"), ("T_x", "T_y")), strict=True):
        sc = ax.scatter(samples[a] / 1e3, samples[b] / 1e3, c=c, s=4, cmap="viridis")
        ax.set_xlabel(f"{a} [kN{'m' if a[0] == 'T' else ''}]")
        ax.set_ylabel(f"{b} [kN{'m' if b[0] == 'T' else ''}]")
        ax.set_title(f"pivot {a[0]} samples, all cases")
    fig.colorbar(sc, ax=axs, label="case")
    return _png(fig)


def _fig_main_effects(sens: list[dict], response: str) -> str | None:
    import matplotlib.pyplot as plt

    rows = [r for r in sens if r["response"] == response and len(r["means"]) > 1]
    if not rows:
        return None
    n = len(rows)
    ncol = min(PLOT_COLS, n)
    nrow = (n + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(4 * ncol, 3 * nrow), squeeze=False)
    for ax, r in zip(axs.ravel(), rows, strict=False):
        ax.plot(range(len(r["means"])), r["means"], "o-")
        ax.set_xticks(range(len(r["levels"])), [str(v) for v in r["levels"]], rotation=30, fontsize=7)
        ax.set_title(r["factor"], fontsize=9)
        ax.set_ylabel(response, fontsize=8)
    for ax in axs.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    return _png(fig)


def _fig_utilisation(cases: pa.Table, train: bool = False) -> str:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ok = [r for r in cases.to_pylist() if r["status"] == "ok"]
    for k in range(1, 5):
        pts = [(r["case"], r[f"u_seat{k}"]) for r in ok if r.get(f"u_seat{k}") is not None
               and np.isfinite(r[f"u_seat{k}"])]
        if pts:
            ax.plot(*zip(*pts, strict=True), "o", ms=3, label=f"seat {k}{' (worst car)' if train else ''}")
    ax.axhline(1.0, color="r", lw=0.8)
    ax.set_xlabel("case")
    ax.set_ylabel("EN 13814 utilisation")
    ax.legend(fontsize=7)
    return _png(fig)


def _governing_train(summary: dict) -> list[str]:
    """A train sweep: the case, car (and seat) that governs each response (envelope.governing_train)."""
    names = {"max_F_pivot_N": "largest pivot force |F| [N]", "max_utilisation": "largest EN 13814 utilisation",
             "max_drawbar_tension_N": "largest drawbar tension [N]",
             "max_drawbar_compression_N": "largest drawbar compression [N]"}
    rows = [{"response": names.get(k, k), **v} for k, v in summary["governing_train"].items()]
    u = summary["governing_train"].get("max_utilisation")
    lead = (f"<p>Governing for EN 13814: car {u['car']} (car 1 = the lead car), seat {u['seat']}, case "
            f"{u['case']} (u = {u['value']:.3g}). Train of {summary['n_cars']} cars; the load envelope below "
            "is the union of every car's samples (every car has the same beam); coupling 1 joins cars 1 "
            "and 2.</p>") if u else ""
    return ["<h2>Governing car of the train</h2>", lead,
            _table(rows, ["response", "value", "case", "car", "seat", "coupling"])]


def write_html(path: Path, cases: pa.Table, factors: list[str], summary: dict, samples: dict | None) -> None:
    rows = cases.to_pylist()
    failed = [r for r in rows if r["status"] != "ok"]
    train = summary.get("governing_train") is not None
    parts = [f"<h1>Operating-case sweep: {html.escape(str(summary.get('name', '')))}</h1>",
             f"<p>coaster-mj {summary['version']}; {summary['n_cases']} cases: {summary['status']['ok']} ok, "
             f"{summary['status']['failed']} failed physically, {summary['status']['error']} errors. "
             f"Sweep file <code>{html.escape(str(summary.get('sweep_file', '')))}</code>, "
             f"sweep hash <code>{summary.get('sweep_hash', '')}</code>.</p>",
             "<h2>Worst EN 13814 utilisation per seat</h2>",
             _table(summary["worst_per_seat"], (["car"] if train else []) + ["seat", "max_utilisation", "case",
                                                                              "criterion", "n_cases"])]
    if train:
        parts += _governing_train(summary)
    if rows and any(r["status"] == "ok" for r in rows):
        parts += ["<img alt='utilisation per case' src='data:image/png;base64," + _fig_utilisation(cases, train) + "'>"]
    lc = summary.get("loadcases")
    if lc:
        parts += ["<h2>Envelope loadcases (union of all load samples)</h2>",
                  f"<p>{lc['n_samples']} samples; {lc['n_conventional']} conventional and {lc['n_optimized']} "
                  f"optimized loadcases (files {', '.join(lc['files'].values())}); cases on the boundary: "
                  f"{', '.join(map(str, lc['cases_on_boundary']))}"
                  f"{'; cars on the boundary: ' + ', '.join(map(str, lc['cars_on_boundary'])) if 'cars_on_boundary' in lc else ''}"
                  f". Largest |F|: conventional "
                  f"{lc['max_F_abs_N']['conventional']:.0f} N, optimized {lc['max_F_abs_N']['optimized']:.0f} N.</p>",
                  "<img alt='load cloud' src='data:image/png;base64," + _fig_cloud(samples) + "'>"]
    parts += ["<h2>Sensitivity</h2>",
              "<p>Spearman rank correlation of each factor with the response over the ok cases, and the spread "
              "of the main effect (mean response per level or quartile bin: max - min).</p>",
              _table(summary["sensitivity"], ["factor", "response", "spearman", "effect"])]
    for resp in (*env.RESPONSES, *env.TRAIN_RESPONSES):     # the drawbar responses: a train sweep only
        img = _fig_main_effects(summary["sensitivity"], resp)
        if img:
            parts += [f"<h3>Main effects on {resp}</h3><img alt='main effects' src='data:image/png;base64,{img}'>"]
    if failed:
        parts += ["<h2>Failed cases</h2>", _table(failed, ["case", "status", "reason", *factors])]
    head = ["case", "status", *factors, "max_F_pivot_N", "max_utilisation", "duration_s", "wall_s"]
    if train:
        head[-2:-2] = ["max_F_pivot_car", "governing_car", "governing_seat", "max_drawbar_tension_N",
                       "max_drawbar_compression_N"]
    parts += ["<h2>All cases</h2>", _table(rows, head)]
    style = ("body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse;font-size:12px}"
             "td,th{border:1px solid #ccc;padding:2px 6px}img{max-width:100%}")
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>sweep report</title><style>{style}</style>"
           f"</head><body>{''.join(parts)}</body></html>")
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(doc)
    tmp.replace(path)
