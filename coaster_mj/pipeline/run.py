"""The main job: the whole analysis (docs/architecture.md) as a graph of cached, resumable stages.

Each stage is one library call of its own package (``graphs/``) writing its own directory
``OUT/<stage>/`` with ``summary.json``, atomically (:func:`coaster_mj.io.atomic_output_dir`);
the runner (``runner.py``) keys it by everything it reads (``keys.py``) and skips it when
nothing changed. ``OUT`` itself is claimed like every stage's ``--out``
(:func:`coaster_mj.io.claim_output_dir`): absent, empty, or a previous pipeline output (its
marker file, or the ``.pipeline`` directory of an older version); anything else is refused
before a stage runs (``lock.py``). After the stages the report is published
(``publish.py``) and ``OUT/summary.json`` written (``summary.py``).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from coaster_mj.errors import CoasterError
from coaster_mj.io.summary import to_json
from coaster_mj.pipeline.graph import Settings, Stage, select
from coaster_mj.pipeline.graphs import car as car_graph
from coaster_mj.pipeline.graphs import sweep as sweep_graph
from coaster_mj.pipeline.graphs import warm_up
from coaster_mj.pipeline.graphs.train import CAR_STAGES, TRAIN_REPORT, car_stage, train_stages
from coaster_mj.pipeline.inputs import check_inputs, resolve_inputs
from coaster_mj.pipeline.lock import claim, lock, remove_stale
from coaster_mj.pipeline.preflight import check_parameter_files, remember, remembered_check
from coaster_mj.pipeline.publish import publish, publish_replay
from coaster_mj.pipeline.runner import Reporter, available_cores, run_stages
from coaster_mj.pipeline.summary import pipeline_summary
from coaster_mj.pipeline.train import TrainRun, train_run


def stage_graph(sweep: bool, until: str | None = None, train: TrainRun | None = None) -> list[Stage]:
    """The stages of a run (``sweep``: ``pipeline --sweep``; ``train``: a train's),
    up to ``until``, and the report. For a train ``until`` may name a per-car stage by its
    plain name (``static``: every car's) or one car's (``cars/car_2/static``)."""
    stages, report = ((sweep_graph.SWEEP_STAGES, sweep_graph.SWEEP_REPORT) if sweep
                      else (car_graph.STAGES, car_graph.REPORT))
    if train is not None:
        stages, report = train_stages(train.cars, train.car_file, train.path), TRAIN_REPORT
        if until in CAR_STAGES:
            picked = {s.name for c in train.cars for s in select(stages, car_stage(c, until))}
            graph = [s for s in stages if s.name in picked]
            return graph + [dataclasses.replace(report, deps=tuple(s.name for s in graph))]
    graph = select(stages, until)
    return graph + [dataclasses.replace(report, deps=tuple(s.name for s in graph))]


def run_pipeline(track: Path | None = None, vehicle: Path | None = None, out: Path = Path("out"),
                 settings: Settings | None = None, force: bool = False, until: str | None = None,
                 reporter: Reporter | None = None, sweep: Path | None = None,
                 jobs: int | None = None) -> dict[str, Any]:
    """Run every stage (or those up to ``until``), the report, and write ``out/summary.json``.

    ``track`` / ``vehicle``: default the shipped spinner track and car; a train file
    (``coaster_mj.vehicle.train``) runs the train's ride and each car's stages in
    OUT/cars/car_K/ (``graphs.train.train_stages``). ``sweep``: a sweep file
    (``--sweep``) run in place of the configurations: its sweep stage replaces model,
    ride, accel and loadcases, static solves its envelope loadcases, transient and fatigue its
    governing cases; the track and vehicle are the sweep file's.

    ``jobs``: stages run at once, each in a process of its own (default: the machine's cores;
    1: one after the other in this process); the results do not depend on it. A ``sweep`` runs
    its stages one after the other in this process (its cases on the sweep's Dask cluster).

    Returns the pipeline summary. Raises :class:`CoasterError` naming the failed stages
    after the report of what did finish has been written.
    """
    settings = settings or Settings()
    track, vehicle, sweep = resolve_inputs(track, vehicle, sweep if sweep is not None else settings.sweep)
    more: tuple[Path, ...] = ()
    if sweep is not None:
        settings = dataclasses.replace(settings, sweep=str(sweep))
        more = (sweep,)
    out = Path(out)
    check_inputs(track, vehicle)
    # the late stages' parameter files, before any stage runs (or an earlier check of the same files)
    memo = remembered_check(vehicle, out)
    checked = memo if memo is not None else check_parameter_files(vehicle)
    train = train_run(vehicle)
    if train is not None and sweep is not None:
        raise CoasterError(f"--sweep with the train file {vehicle}: a sweep runs single cars (its own vehicle)")
    claim(out, track, vehicle, *more)
    graph = stage_graph(sweep is not None, until, train)
    t0 = time.perf_counter()
    with lock(out):
        if memo is None:
            remember(vehicle, out, checked)
        remove_stale(out)
        if train is not None:
            for car in train.cars:        # a per-car stage's temporaries lie in OUT/cars/car_K
                if (out / "cars" / car).is_dir():
                    remove_stale(out / "cars" / car)
        # A sweep's cases run on its own Dask cluster, which uses the cores itself; its stages
        # run one after the other in this process: a LocalCluster started in a stage process
        # forked from this (threaded) one was seen to wait forever for its first results.
        jobs = 1 if sweep is not None else (available_cores() if jobs is None else jobs)
        results = run_stages(graph, track, vehicle, out, settings, force, reporter, jobs=jobs, warm_up=warm_up)
    status = {r.name: r for r in results}
    if status["report"].status in ("done", "skipped"):
        publish(out)
    if "replay" in status and status["replay"].status in ("done", "skipped"):
        publish_replay(out)
    summary = pipeline_summary(out, results, time.perf_counter() - t0, track, vehicle, settings,
                               None if train is None else train.cars).to_dict()
    tmp = out / ".summary.json.tmp"
    tmp.write_text(to_json(summary) + "\n")
    tmp.replace(out / "summary.json")
    failed = [r for r in results if r.status == "failed"]
    if failed:
        msgs = "; ".join(f"{r.name}: {r.message}" for r in failed)
        raise CoasterError(f"pipeline incomplete, {len(failed)} stage(s) failed ({msgs}); "
                           f"finished stages are kept in {out}, rerun to resume")
    return summary
