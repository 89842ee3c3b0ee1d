"""The governing cases of a finished sweep as ride results, for the FE dynamics.

The sweep keeps each case's load samples, not its full time series (hundreds of rides of
~100 MB each would not be a campaign one keeps). The transient FE analysis and the fatigue
need full rides of the cases that govern: the case of the largest |F_pivot| and the case of
the largest EN 13814 utilisation. A case is a deterministic function of its key, so it is
rerun here and written as ``OUT/governing/config_<case>/`` (timeseries.parquet, bodies.parquet,
model.xml, summary.json): a ride results directory that ``coaster-mj fem transient`` and
``coaster-mj fem fatigue`` read like the four configurations' rides.

A train sweep's governing cases are rerun as the whole train (sim.train_run.run_train_ride)
into the train ride layout (docs/interfaces.md, "Train ride"), the case number as the
configuration: ``OUT/governing/car_K/config_<case>/`` (each car's complete configuration
directory; its summary.json with ``case``, ``key``, ``factors``, ``governs`` and the car's
``train`` record), ``OUT/governing/car_K/summary.json`` (the car's ride summary over the
governing cases) and ``OUT/governing/summary.json`` (the train's: TrainRideSummary). Each
case's cars are written beside and renamed into place, the summaries last.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
from pathlib import Path

import pyarrow.parquet as pq

from coaster_mj.contract import FILE, config_key
from coaster_mj.errors import CoasterError
from coaster_mj.io.outputs import atomic_output_dir
from coaster_mj.sim.ride import run_ride
from coaster_mj.sim.summary import RideConfig, RideConfigSummary, RideSummary
from coaster_mj.sim.train_run import TrainConfig, TrainRideSummary, run_train_ride
from coaster_mj.sim.train_run import _train_metrics as train_metrics  # the train ride's own figures
from coaster_mj.sweep import case as cs
from coaster_mj.vehicle.train import Train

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
    if tasks:
        st = tasks[0]["settings"]
        veh = cs._base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])[1]
        if isinstance(veh, Train):
            write_governing_train(veh, [by_case[n] for n in sorted(set(gov.values()))], gov, out / "governing")
            return gov
    for n in sorted(set(gov.values())):
        t = by_case[n]
        if _written(out / "governing" / f"config_{n}", t["key"]):
            continue        # the same case (same key: same inputs, code) was rerun before: resume
        st, f = t["settings"], t["factors"]
        track, veh, params, _ = cs._base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])
        v = cs.case_vehicle(veh, f)
        v = dataclasses.replace(v, occupancy={n: v.occupied(1)})     # the case number as configuration
        with atomic_output_dir(out / "governing" / f"config_{n}", "sweep governing", owned=True) as tmp:
            summary = run_ride(v, cs.case_track(track, f), n, params, tmp, cs.case_options(f, st, veh, track),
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


def write_governing_train(train: Train, tasks: list[dict], gov: dict[str, int], out: Path) -> None:
    """Rerun a train sweep's governing cases into ``out`` (= OUT/governing) in the train ride layout."""
    out.mkdir(parents=True, exist_ok=True)
    old = _old_train_summary(out)
    tops = {}
    for t in tasks:
        n = t["case"]
        dirs = [out / f"car_{k}" / config_key(n) for k in range(1, train.n_cars + 1)]
        if all(_written(d, t["key"]) for d in dirs) and old is not None and config_key(n) in old.configurations:
            tops[n] = old.configurations[config_key(n)]
            continue        # the same case (same key) was rerun before: resume
        tops[n] = _rerun_train_case(train, t, gov, out, dirs)
    _write_train_summaries(train, tasks, tops, out)


def _rerun_train_case(train: Train, t: dict, gov: dict[str, int], out: Path, dirs: list[Path]) -> TrainConfig:
    n, st, f = t["case"], t["settings"], t["factors"]
    track, _, params, _ = cs._base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])
    tr = cs.case_train(train, f, config=n)           # the case number as the configuration
    governs = [k for k, c in gov.items() if c == n]
    with atomic_output_dir(out / f".train_{config_key(n)}", "sweep governing", owned=True) as tmp:
        cars, top = run_train_ride(tr, cs.case_track(track, f), n, params, tmp, cs.case_options(f, st),
                                   t_end=st["t_end"], track_hash=t["inputs"]["track"])
        for k, s in enumerate(cars, start=1):
            RideConfigSummary.from_dict({**s, "case": n, "key": t["key"], "factors": f, "governs": governs,
                                         "input_hashes": {**t["inputs"], "code": t["code"]}},
                                        str(tmp / f"car_{k}")).write(tmp / f"car_{k}")
        for k, d in enumerate(dirs, start=1):      # each car's configuration into place
            d.parent.mkdir(parents=True, exist_ok=True)
            if d.exists():
                shutil.rmtree(d)
            os.replace(tmp / f"car_{k}", d)
    shutil.rmtree(out / f".train_{config_key(n)}", ignore_errors=True)
    top.update(train_metrics([d.parent for d in dirs], n))
    return TrainConfig.from_dict(top, config_key(n))


def _old_train_summary(out: Path) -> TrainRideSummary | None:
    try:
        return TrainRideSummary.read_if(out)
    except CoasterError:
        return None         # another version's: its cases are rerun


def _write_train_summaries(train: Train, tasks: list[dict], tops: dict, out: Path) -> None:
    """Each car's RideSummary and the train's TrainRideSummary over the governing cases."""
    t0 = tasks[0]
    st = t0["settings"]
    common = dict(track=st["track"], vehicle=st["vehicle"], friction=True, drag=True,
                  dt_s=st["timestep"] or train.car.constraints.timestep,
                  wall_s=sum(x.wall_s for x in tops.values()), input_hashes={**t0["inputs"], "code": t0["code"]})
    for k in range(1, train.n_cars + 1):
        d = out / f"car_{k}"
        confs = {config_key(t["case"]): RideConfig.from_dict(RideConfigSummary.read(d / config_key(t["case"])).to_dict(),
                                                             config_key(t["case"]), part=True)
                 for t in tasks}
        RideSummary(configurations=confs, completed_all=all(c.completed_cycle for c in confs.values()),
                    **common).write(d)
    TrainRideSummary(n_cars=train.n_cars, car_dirs=[f"car_{k}" for k in range(1, train.n_cars + 1)],
                     pitch_m=train.pitch, drawbar_length_m=train.drawbar_length,
                     configurations={config_key(n): c for n, c in sorted(tops.items())},
                     completed_all=all(c.completed_cycle for c in tops.values()), **common).write(out)
