#!/usr/bin/env python3
"""Compare every summary.json of two pipeline directories (issue 15: summaries unchanged by the
redesign, 1e-9 relative, timings excepted).

    python scripts/compare_summaries.py BEFORE_DIR AFTER_DIR [--rtol 1e-9] [--checkouts OLD NEW]

Walks both trees (OUT/summary.json and every stage's, the .pipeline store left out) and
compares every value: key sets, strings (with each directory's own path replaced by a
placeholder, so two output directories compare; ``--checkouts``: the same for the two source
trees the runs were made from, when they differ), numbers relatively. Configuration keys of the
old convention ("1") are read as "config_1". Timings (wall clocks, the FE stages' phase times)
are skipped. Prints the largest relative difference and where; exit status 1 above --rtol or
on any key or text difference.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

# measured, not computed: wall clocks and the FE stages' phase times
TIMINGS = {"wall_s", "real_time_factor", "stage_wall_s", "integrate_s", "postprocess_s", "factorization_s",
           "assembly_s", "build_s", "steps_s", "solve_s", "factor_s", "modal_s", "wall_dev_pct", "bytes"}


def _key(k: str, roots: tuple[str, ...]) -> str:
    k = _text(k, roots)
    return f"config_{k}" if k.isdigit() else k


def _text(v: str, roots: tuple[str, ...]) -> str:
    for r in roots:
        v = v.replace(r, "<OUT>")
    return v


def compare(a, b, path: str, roots: tuple[str, ...], found: dict) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        a = {_key(k, roots): v for k, v in a.items()}
        b = {_key(k, roots): v for k, v in b.items()}
        if set(a) != set(b):
            found["keys"].append(f"{path}: {sorted(set(a) ^ set(b))}")
        for k in sorted(set(a) & set(b)):
            if k not in TIMINGS and not k.endswith("_wall_s"):
                compare(a[k], b[k], f"{path}.{k}", roots, found)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            found["keys"].append(f"{path}: {len(a)} vs {len(b)} items")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            compare(x, y, f"{path}[{i}]", roots, found)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        found["n"] += 1
        if a != b and not (math.isnan(a) and math.isnan(b)):
            rel = abs(a - b) / max(abs(a), abs(b))
            found["worst"] = max(found["worst"], (rel, path))
    else:
        found["n"] += 1
        if (_text(a, roots) if isinstance(a, str) else a) != (_text(b, roots) if isinstance(b, str) else b):
            found["text"].append(f"{path}: {a!r} vs {b!r}")


def compare_dirs(before: Path, after: Path, checkouts: tuple[str, ...] = ()) -> dict:
    roots = tuple(sorted({str(before), str(before.resolve()), str(after), str(after.resolve()), *checkouts},
                         key=len, reverse=True))
    found = {"keys": [], "text": [], "n": 0, "worst": (0.0, "-"), "files": 0}
    rels = {p.relative_to(d) for d in (before, after) for p in d.rglob("summary.json")
            if ".pipeline" not in p.relative_to(d).parts}
    for rel in sorted(rels):
        if not (before / rel).is_file() or not (after / rel).is_file():
            found["keys"].append(f"{rel}: only in {'after' if (after / rel).is_file() else 'before'}")
            continue
        found["files"] += 1
        compare(json.loads((before / rel).read_text()), json.loads((after / rel).read_text()), str(rel), roots,
                found)
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--checkouts", nargs=2, default=(), metavar=("OLD", "NEW"),
                    help="source trees of the two runs (their paths in the summaries compare equal)")
    a = ap.parse_args(argv)
    f = compare_dirs(a.before, a.after, tuple(a.checkouts))
    for line in f["keys"] + f["text"]:
        print(line)
    rel, where = f["worst"]
    print(f"{f['files']} summary.json files, {f['n']} values; key differences {len(f['keys'])}, "
          f"text differences {len(f['text'])}")
    print(f"largest relative difference {rel:.3g} at {where} (limit {a.rtol:g})")
    return 0 if rel <= a.rtol and not f["keys"] and not f["text"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
