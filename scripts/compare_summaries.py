#!/usr/bin/env python3
"""Compare every summary.json of two pipeline directories (issue 15: "same summary.json values").

    python -m scripts.compare_summaries REF_OUT NEW_OUT [--rtol 1e-9]

REF_OUT may be a run of the code before the typed summaries (issue 15 item 3): its loads and FE
summaries are first put into the new key convention — per-configuration mappings named
``configurations`` keyed ``config_N`` (was ``configs`` / ``per_config`` keyed ``N``; the
loadcases stage's ``n_samples_per_config`` and ``*_source`` maps become fields of each
configuration), the fatigue damages keyed ``config_N``, and the thesis's eq. 3.4 figures
dropped from the static summary (the report's now). Timings (``*_s`` durations, ``timings``,
``real_time_factor``, ``wall_dev_pct``), input hashes and stage states are not compared.
Prints the keys only one side has, every differing text, and the largest relative difference
of the numbers; exit status 1 above --rtol.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

OLD_STAGES = ("loadcases", "static", "modal", "transient", "fatigue", "calibrated", "")
TIMINGS = {"wall_dev_pct", "real_time_factor", "stage_wall_s", "timings", "wall_s"}
NOT_TIMES = {"dt_s", "native_dt_s", "t_s", "t_sigma_vm_max_s", "t_disp_max_s", "duration_s", "timestep_s",
             "beam_frame_s", "replay_frame_s"}     # times of the physics, not durations of the run
LOADCASE_MAPS = {"n_samples_per_config": "n_samples", "gravity_source": "gravity_source",
                 "external_force_source": "external_force_source",
                 "angular_velocity_source": "angular_velocity_source"}


def ck(k) -> str:
    return k if str(k).startswith("config_") else f"config_{k}"


def _rekey(o):
    if isinstance(o, dict):
        out = {}
        for k, v in o.items():
            if k in ("configs", "per_config") and isinstance(v, dict):
                out["configurations"] = {ck(c): _rekey(x) for c, x in v.items()}
            elif k in ("fatigue_damage_per_cycle", "damage_per_cycle") and isinstance(v, dict):
                out[k] = {ck(c): x for c, x in v.items()}
            else:
                out[k] = _rekey(v)
        return out
    if isinstance(o, list):
        return [_rekey(x) for x in o]
    return o


def to_new_keys(stage: str, d: dict) -> dict:
    """An old summary of ``stage`` ("" = OUT/summary.json) in the configurations/config_N convention."""
    if "configurations" in d and stage != "":
        return d                              # already the new convention
    d = _rekey(d)
    if stage == "loadcases" and "n_samples_per_config" in d:
        per: dict = {}
        for old, new in LOADCASE_MAPS.items():
            for c, v in d.pop(old).items():
                per.setdefault(ck(c), {})[new] = v
        d["configurations"] = per
    diff = d.get("optimized_vs_conventional") if stage == "static" else d.get("optimized_vs_conventional_pct")
    for k in ("thesis_sigma_vm_max_pct", "thesis_disp_max_pct"):
        (diff or {}).pop(k, None)
    return d


def flat(o, p=""):
    if isinstance(o, dict):
        for k, v in o.items():
            yield from flat(v, f"{p}.{k}" if p else str(k))
    elif isinstance(o, list):
        for i, v in enumerate(o):
            yield from flat(v, f"{p}[{i}]")
    else:
        yield p, o


def is_timing(path: str) -> bool:
    parts = [x.split("[")[0] for x in path.split(".")]
    return parts[0] in ("input_hashes", "stages", "stage_status") or any(
        x in TIMINGS or (x.endswith("_s") and x not in NOT_TIMES) for x in parts)


def compare(ref: Path, new: Path) -> tuple[float, str, list[str]]:
    worst, where, notes = 0.0, "", []
    for fa in sorted(ref.rglob("summary.json")):
        rel = fa.relative_to(ref)
        if rel.parts[0].startswith("."):
            continue
        fb = new / rel
        if not fb.is_file():
            notes.append(f"{rel}: missing in {new}")
            continue
        # OUT/summary.json, OUT/<stage>/summary.json, and the calibrated stage's own static/ and modal/
        stage = {1: "", 2: rel.parts[0]}.get(len(rel.parts), rel.parts[1] if rel.parts[0] == "calibrated" else None)
        da, db = json.loads(fa.read_text()), json.loads(fb.read_text())
        if stage in OLD_STAGES:
            da = to_new_keys(stage, da)
        xa, xb = dict(flat(da)), dict(flat(db))
        only = sorted(k for k in set(xa) ^ set(xb) if not is_timing(k))
        if only:
            notes.append(f"{rel}: keys in one only: {', '.join(only[:6])}{' …' if len(only) > 6 else ''}")
        for k in sorted(set(xa) & set(xb)):
            va, vb = xa[k], xb[k]
            if is_timing(k) or va == vb:
                continue
            if isinstance(va, (int, float)) and isinstance(vb, (int, float)) and not isinstance(va, bool):
                d = abs(va - vb) / max(abs(va), abs(vb))
                if math.isnan(d) or d > worst:
                    worst, where = d, f"{rel}:{k} ({va!r} vs {vb!r})"
            elif not (isinstance(va, str) and va.replace(str(ref), str(new)) == vb):
                notes.append(f"{rel}:{k}: {va!r} != {vb!r}")
    return worst, where, notes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ref")
    ap.add_argument("new")
    ap.add_argument("--rtol", type=float, default=1e-9)
    a = ap.parse_args(argv)
    worst, where, notes = compare(Path(a.ref), Path(a.new))
    for n in notes:
        print(n)
    print(f"largest relative difference (timings excluded): {worst:.3g} {where}")
    print(json.dumps({"max_rel_diff": worst, "where": where, "n_notes": len(notes)}))
    return 1 if worst > a.rtol else 0


if __name__ == "__main__":
    raise SystemExit(main())
