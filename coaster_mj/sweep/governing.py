"""The governing cases of a finished sweep as ride results, for the FE dynamics (issue 18).

The sweep keeps each case's load samples, not its full time series (hundreds of rides of
~100 MB each would not be a campaign one keeps). The transient FE analysis and the fatigue
need full rides of the cases that govern: the case of the largest |F_pivot| and the case of
the largest EN 13814 utilisation. A case is a deterministic function of its key, so it is
rerun here and written as ``OUT/governing/config_<case>/`` (timeseries.parquet, bodies.parquet,
model.xml, summary.json): a ride results directory that ``coaster-mj fem transient`` and
``coaster-mj fem fatigue`` read like the four configurations' rides.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pyarrow.parquet as pq

from coaster_mj.contract import FILE
from coaster_mj.errors import CoasterError
from coaster_mj.io import atomic_output_dir
from coaster_mj.sim.ride import run_ride
from coaster_mj.sim.summary import RideConfigSummary
from coaster_mj.sweep import case as cs

GOVERNING = ("max_F_pivot_N", "max_utilisation")


def governing_cases(cases_file: str | Path) -> dict[str, int]:
    """Response -> number of the ok case that maximises it."""
    rows = [r for r in pq.read_table(cases_file).to_pylist() if r["status"] == "ok"]
    out = {}
    for resp in GOVERNING:
        cand = [r for r in rows if r.get(resp) is not None and not math.isnan(r[resp])]
        if cand:
            out[resp] = int(max(cand, key=lambda r: r[resp])["case"])
    if not out:
        raise CoasterError(f"{cases_file}: no finished ok case: no governing case")
    return out


def write_governing_rides(tasks: list[dict], out: str | Path) -> dict[str, int]:
    """Rerun the governing cases of ``out/cases.parquet`` into ``out/governing/config_<case>``
    (a case already rerun there under the same key is kept: a resumed sweep does not ride it again)."""
    out = Path(out)
    gov = governing_cases(out / "cases.parquet")
    by_case = {t["case"]: t for t in tasks}
    for n in sorted(set(gov.values())):
        t = by_case[n]
        if _written(out / "governing" / f"config_{n}", t["key"]):
            continue        # the same case (same key: same inputs, code) was rerun before: resume
        st, f = t["settings"], t["factors"]
        track, veh, params, _ = cs._base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])
        v = cs.case_vehicle(veh, f)
        v = dataclasses.replace(v, occupancy={n: v.occupied(1)})     # the case number as configuration
        with atomic_output_dir(out / "governing" / f"config_{n}", "sweep governing", owned=True) as tmp:
            summary = run_ride(v, cs.case_track(track, f), n, params, tmp, cs.case_options(f, st),
                               t_end=st["t_end"], track_hash=t["inputs"]["track"])
            RideConfigSummary.from_dict({**summary, "case": n, "key": t["key"], "factors": f,
                                         "governs": [k for k, c in gov.items() if c == n],
                                         "input_hashes": {**t["inputs"], "code": t["code"]}}, str(tmp)).write(tmp)
    return gov


def _written(run_dir: Path, key: str) -> bool:
    """Whether ``run_dir`` holds a finished rerun of the case ``key`` (summary.json is written last)."""
    if not (run_dir / FILE).is_file() or not (run_dir / "timeseries.parquet").is_file():
        return False
    try:
        return RideConfigSummary.read(run_dir).key == key
    except CoasterError:
        return False        # another version's rerun: ride it again
