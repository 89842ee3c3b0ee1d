#!/usr/bin/env python3
"""Compare two `coaster-mj simulate` results directories (issue 19: results unchanged).

    python scripts/compare_rides.py REF_DIR NEW_DIR [--rtol 1e-9]

Per configuration: every column of timeseries.parquet and bodies.parquet, and every number in
summary.json except the timings (wall_s, real_time_factor). The difference of a column is
taken relative to the column's largest magnitude (a force crossing zero has no relative
error of its own). Prints the largest difference; exit status 1 above --rtol.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

TIMINGS = {"wall_s", "real_time_factor"}


def numbers(obj, prefix=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in TIMINGS:
                yield from numbers(v, f"{prefix}{k}.")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield prefix[:-1], float(obj)


def compare_table(a, b):
    worst = (0.0, "")
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return (np.inf, f"shape/columns differ: {a.num_rows} vs {b.num_rows} rows")
    for name in a.column_names:
        x, y = a[name].to_numpy(), b[name].to_numpy()
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return (np.inf, f"{name}: NaN pattern differs")
        ok = ~np.isnan(x)
        if not ok.any():
            continue
        scale = max(np.abs(x[ok]).max(), 1e-300)
        d = float(np.abs(x[ok] - y[ok]).max() / scale)
        if d > worst[0]:
            worst = (d, name)
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ref")
    ap.add_argument("new")
    ap.add_argument("--rtol", type=float, default=1e-9)
    a = ap.parse_args(argv)
    worst = 0.0
    for cdir in sorted(Path(a.ref).glob("config_*")):
        ndir = Path(a.new) / cdir.name
        if not ndir.is_dir():
            print(f"{cdir.name}: missing in {a.new}")
            continue
        for f in ("timeseries.parquet", "bodies.parquet"):
            d, where = compare_table(pq.read_table(cdir / f), pq.read_table(ndir / f))
            print(f"{cdir.name}/{f}: largest difference {d:.3g} (relative to the column's max) in {where or '-'}")
            worst = max(worst, d)
        sa = dict(numbers(json.loads((cdir / "summary.json").read_text())))
        sb = dict(numbers(json.loads((ndir / "summary.json").read_text())))
        dmax, wk = 0.0, "-"
        for k, v in sa.items():
            w = sb.get(k)
            d = np.inf if w is None else abs(v - w) / max(abs(v), 1e-300)
            if d > dmax:
                dmax, wk = d, k
        print(f"{cdir.name}/summary.json: largest relative difference {dmax:.3g} in {wk}")
        worst = max(worst, dmax)
    print(f"largest difference {worst:.3g} (limit {a.rtol:g})")
    return 0 if worst <= a.rtol else 1


if __name__ == "__main__":
    raise SystemExit(main())
