#!/usr/bin/env python3
"""The whole job timed: ``coaster-mj pipeline`` with every stage run afresh, then unchanged.

1. the pipeline with ``force`` (every stage runs, up to ``--jobs`` at once): its wall time,
   every stage's wall and CPU time, when each ran, the most stages that ran at once, and the
   sparse factorisations of the run (counted by coaster_mj.fem.factor);
2. the same inputs again on the same ``--out``: every stage skipped, its wall time.

The machine may be shared: the load average is printed beside the figures, and the stages'
CPU seconds (which other users' load does not inflate) beside their wall times. Prints a
table; the last line is one JSON object (also written to ``--json``).

    python -m scripts.bench.pipeline [--out out-bench] [--jobs N] [--json bench.json]
    python -m scripts.bench.pipeline --track tests/fixtures/pipeline_track --configs 1 \\
        --mesh-size 0.12 --modes 3 --n-modal 3       # tiny: the smoke test
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from coaster_mj.io import to_json
from coaster_mj.pipeline.graph import Settings
from coaster_mj.pipeline.inputs import DEFAULT_TRACK, DEFAULT_VEHICLE
from coaster_mj.pipeline.run import run_pipeline
from coaster_mj.pipeline.runner import Reporter, available_cores
from scripts.bench import record

#: the figures of its row in docs/performance.md
RECORD_KEYS = ("wall_s", "max_stages_at_once", "factorizations", "rerun_unchanged_wall_s", "load_average")


def stage_rows(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per stage: status, wall and CPU seconds of this run (None: not run now)."""
    walls, cpus = summary.get("stage_wall_s") or {}, summary.get("stage_cpu_s") or {}
    return {name: {"status": status, "wall_s": walls.get(name), "cpu_s": cpus.get(name)}
            for name, status in (summary.get("stage_status") or {}).items()}


def table(b: dict[str, Any]) -> str:
    fresh = b["fresh"]
    lines = [f"load average {b['load_average']}, {b['cpus']} CPUs, --jobs {b['jobs']}", "",
             f"{'stage':<24} {'wall [s]':>9} {'CPU [s]':>9}  status"]
    for name, r in fresh["stages"].items():
        w = "—" if r["wall_s"] is None else f"{r['wall_s']:.2f}"
        c = "—" if r["cpu_s"] is None else f"{r['cpu_s']:.2f}"
        lines.append(f"{name:<24} {w:>9} {c:>9}  {r['status']}")
    lines += ["", f"fresh run wall [s]              {fresh['wall_s']:.2f}",
              f"sum of the stages' wall [s]     {sum(r['wall_s'] or 0.0 for r in fresh['stages'].values()):.2f}",
              f"most stages at once             {fresh['max_stages_at_once']}",
              f"factorisations in the run       {fresh['counts'].get('factorizations')}",
              f"unchanged rerun wall [s]        "
              f"{'—' if b['rerun']['wall_s'] is None else format(b['rerun']['wall_s'], '.3f')}"
              f" (all skipped: {b['rerun']['all_skipped']})"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out-bench"))
    ap.add_argument("--json", type=Path, default=Path("bench.json"))
    ap.add_argument("--track", type=Path, default=DEFAULT_TRACK)
    ap.add_argument("--vehicle", type=Path, default=DEFAULT_VEHICLE)
    ap.add_argument("--jobs", type=int, default=None, help="stages at once (default: the machine's cores)")
    ap.add_argument("--configs", default="1,2,3,4")
    ap.add_argument("--mesh-size", type=float, default=None)
    ap.add_argument("--modes", default=None, help="mode counts of the superposition, e.g. 3,7,10,13 (the default)")
    ap.add_argument("--n-modal", type=int, default=None, help="modes of the modal stage (default 13)")
    record.add_option(ap)
    args = ap.parse_args(argv)
    smaller = {}                                 # a smaller FE job than the defaults (smoke test)
    if args.modes:
        smaller["modes"] = tuple(int(k) for k in args.modes.split(","))
    if args.n_modal:
        smaller["n_modal"] = args.n_modal
    settings = Settings(configs=tuple(int(c) for c in args.configs.split(",")), mesh_size=args.mesh_size,
                        **smaller)
    jobs = args.jobs or available_cores()
    reporter = Reporter(lambda line: print(line, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    try:
        summary = run_pipeline(args.track, args.vehicle, args.out, settings, force=True, reporter=reporter, jobs=jobs)
    except Exception as exc:  # noqa: BLE001 - still report what ran
        print(f"pipeline did not complete: {exc}", file=sys.stderr)
        summary = json.loads((args.out / "summary.json").read_text()) if (args.out / "summary.json").is_file() else {}
    wall = time.perf_counter() - t0
    rerun: dict[str, Any] = {"wall_s": None, "all_skipped": False}
    if summary.get("complete"):                  # the same inputs again on the same --out
        t0 = time.perf_counter()
        again = run_pipeline(args.track, args.vehicle, args.out, settings, reporter=reporter, jobs=jobs)
        rerun = {"wall_s": time.perf_counter() - t0,
                 "all_skipped": all(v == "skipped" for v in (again.get("stage_status") or {}).values())}
    bench = {"bench": "pipeline", "load_average": os.getloadavg()[0], "cpus": os.cpu_count(), "jobs": jobs,
             "out": str(args.out), "configs": list(settings.configs), "mesh_size": args.mesh_size,
             "fresh": {"wall_s": wall, "complete": bool(summary.get("complete")), "stages": stage_rows(summary),
                       "max_stages_at_once": summary.get("max_stages_at_once"),
                       "counts": summary.get("counts") or {}},
             "rerun": rerun}
    print(table(bench))
    args.json.write_text(to_json(bench) + "\n")
    res = {"bench": "pipeline", "wall_s": wall, "complete": bench["fresh"]["complete"],
           "stage_wall_s": {k: r["wall_s"] for k, r in bench["fresh"]["stages"].items()},
           "stage_cpu_s": {k: r["cpu_s"] for k, r in bench["fresh"]["stages"].items()},
           "max_stages_at_once": bench["fresh"]["max_stages_at_once"],
           "factorizations": bench["fresh"]["counts"].get("factorizations"),
           "rerun_unchanged_wall_s": rerun["wall_s"], "rerun_all_skipped": rerun["all_skipped"],
           "jobs": jobs, "cpus": os.cpu_count(), "load_average": bench["load_average"]}
    record.record(args.record, "pipeline", "scripts.bench.pipeline", argv, res, RECORD_KEYS)
    print(json.dumps(res))
    return 0 if summary.get("complete") else 1


if __name__ == "__main__":
    raise SystemExit(main())
