"""The sweep on Dask distributed: one task per case, results streamed to Parquet.

Engine (thesis §5): an embedded ``distributed.LocalCluster`` (worker processes, one thread
each: a ride is single-threaded MuJoCo + numba) or, with ``scheduler``, any running Dask
scheduler (dask-jobqueue on Slurm/PBS, dask-kubernetes, ``dask scheduler`` by hand) through
``distributed.Client(address)``. Cases are submitted a window at a time (:func:`window_size`);
results come back with ``as_completed`` and are written at once, one part file per case, so
the client holds one case's result at a time:

    OUT/cases/<key>.parquet                    one row: factors, status, reason, headlines
    OUT/samples/case=<id>/<key>.parquet        the case's load samples (loadcase columns)
    OUT/cases.parquet                          all rows of this sweep, written at the end

A part file appears complete or not at all (written beside, then renamed). A case whose key
(case.py: factors, settings, input files, code) already has a part with status ok or failed,
and whose files check out (:func:`finished_keys`: readable, and an ok case's samples file
holds the row's ``n_samples`` rows), is not run again: rerunning the command resumes an
interrupted sweep, and a damaged case is run again. One sweep at a time per directory
(:func:`coaster_mj.io.lock.directory_lock` on ``OUT/.sweep.lock``).

The plan is lazy (:class:`Plan`, ``design.iter_cases``): the cases are computed as they are
submitted, so ``--limit`` builds only what it runs and the client's memory does not grow with
the number of cases. Worker deaths are Dask's to handle (it reschedules the lost tasks); a
task that raises (a software error, not a physical result: a stall or an unstable ride is
status "failed") or keeps killing workers ends as status "error", makes the sweep's exit
status non-zero, and is retried by the next run.
"""

from __future__ import annotations

import os
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from coaster_mj.errors import CoasterError
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.lock import directory_lock
from coaster_mj.io.outputs import MARKER, claim_output_dir
from coaster_mj.sweep import case as cs
from coaster_mj.sweep.design import case_at, iter_cases, n_cases
from coaster_mj.sweep.envelope import write_envelopes
from coaster_mj.sweep.governing import governing_cases, write_governing_rides
from coaster_mj.sweep.spec import SweepSpec, load_sweep

FINISHED = ("ok", "failed")
LOCK = ".sweep.lock"        # under OUT: held while a sweep writes there


@dataclass
class SweepRun:
    """What one invocation did."""

    out: Path
    n_cases: int            # cases selected (after --limit)
    n_run: int              # tasks executed by this invocation
    n_skipped: int          # already finished (resume)
    n_ok: int
    n_failed: int
    n_error: int
    wall_s: float
    dashboard: str | None
    timings: dict           # s: plan (keys, hashes), run (submit to last result written), finish


def _atomic_parquet(table: pa.Table, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.partial")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def case_row_table(row: dict, factors: dict) -> pa.Table:
    """The one-row cases table of a result; factor columns carry the factor's name."""
    data = {**{k: [v] for k, v in factors.items()}, **{k: [v] for k, v in row.items()}}
    return pa.table(data)


def _case_files_ok(out: Path, p: Path) -> str | None:
    """The status of the case part ``p`` if it and its samples are whole, else None."""
    try:
        row = pq.read_table(p).to_pylist()[0]
    except Exception:           # a foreign, truncated or empty file: run the case again
        return None
    st = row.get("status")
    if st == "ok":
        n = row.get("n_samples")
        samples = out / "samples" / f"case={row.get('case', 0):05d}" / f"{p.stem}.parquet"
        try:
            if n is None or pq.read_metadata(samples).num_rows != int(n):
                return None
        except Exception:       # missing, truncated, not Parquet
            return None
    return st if st in FINISHED else None


def finished_keys(out: Path) -> dict[str, str]:
    """key -> status of the cases already finished (status ok or failed) whose files check out:
    the case's row is readable, and an ok case's samples file exists, is readable Parquet and
    holds the row's ``n_samples`` rows. A damaged case is left out, so it is run again."""
    done = {}
    for p in (out / "cases").glob("*.parquet"):
        st = _case_files_ok(out, p)
        if st is not None:
            done[p.stem] = st
    return done


@dataclass
class Plan:
    """The tasks of a sweep (its first ``n`` cases), each computed when asked for (lazily): a
    sequence (``len``, ``plan[i]``, iteration in case order) that holds no task."""

    spec: SweepSpec
    n: int                  # cases selected (after --limit)
    settings: dict
    inputs: dict
    code: str

    def task(self, case: dict) -> dict:
        return {"case": case["case"], "factors": case["factors"], "settings": self.settings, "inputs": self.inputs,
                "code": self.code, "key": cs.case_key(case["factors"], self.settings, self.inputs, self.code)}

    def tasks(self) -> Iterator[dict]:
        """Every selected task, in case order."""
        return (self.task(c) for c in iter_cases(self.spec, 0, self.n))

    def task_of(self, number: int) -> dict:
        """The task of case ``number`` alone."""
        return self.task(case_at(self.spec, number))

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        """The i-th selected task (0-based, as a list's), computed alone."""
        if not -self.n <= i < self.n:
            raise IndexError(f"task {i} of a plan of {self.n}")
        return self.task_of(i % self.n + 1)

    def __iter__(self) -> Iterator[dict]:
        return self.tasks()


def plan(spec: SweepSpec, limit: int | None = None) -> Plan:
    """The tasks of the sweep (first ``limit`` cases of the design), each with its key, computed
    as they are iterated: nothing is built for a case that is not asked for."""
    n = n_cases(spec)
    if limit is not None:
        n = min(n, limit)
    st = cs.settings(spec)
    # bad input is one clear error here, before any task: the base models, read once
    track, veh, _, _ = cs._base(st["track"], st["vehicle"], tuple(st["param_dirs"]), st["limits"])
    cs.check_start(veh, track)
    return Plan(spec, n, st, cs.input_hashes(spec), cs.code_hash())


class Progress:
    """Cases done / running / failed and the ETA on stderr (one line per finished case, or a
    line rewritten in place on a terminal)."""

    def __init__(self, total: int, slots: int, enabled: bool = True, stream=None):
        self.total, self.slots, self.enabled = total, slots, enabled
        self.stream = stream or sys.stderr
        self.done = self.failed = self.error = 0
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, status: str, running: int | None = None) -> None:
        self.done += 1
        self.failed += status == "failed"
        self.error += status == "error"
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        left = max(self.total - self.done, 0)
        eta = el / self.done * left
        running = min(left, self.slots) if running is None else running
        msg = (f"sweep: {self.done}/{self.total} done, {running} running, {self.failed} failed"
               f"{f', {self.error} error' if self.error else ''}, {el:.0f} s elapsed, ETA {eta:.0f} s")
        self.stream.write(("\r" + msg) if self.tty else msg + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")


def _client(scheduler: str | None, workers: int | None):
    """A client of the given scheduler, or of a new LocalCluster (one process per worker).
    Connecting waits Dask's ``distributed.comm.timeouts.connect`` (30 s unless configured, e.g.
    by ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=60s``) for the scheduler."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=dask.config.get("distributed.comm.timeouts.connect")), None
        except (OSError, TimeoutError) as exc:
            raise CoasterError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    n = workers or max(os.cpu_count() or 1, 1)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
    return Client(cluster), cluster


def _slots(client) -> int:
    try:
        return max(sum(client.nthreads().values()), 1)
    except Exception:
        return 1


def _running(client) -> int | None:
    """Tasks the scheduler has on workers now (None if it cannot say)."""
    try:
        return sum(len(v) for v in client.processing().values())
    except Exception:
        return None


def write_result(out: Path, res: dict, task: dict) -> str:
    """The case's row and samples as part files; returns the status."""
    row = res["row"]
    if res["samples"] is not None:
        s = {k: np.asarray(v) for k, v in res["samples"].items()}
        s["key"] = np.array([task["key"]] * len(s["t"]))
        _atomic_parquet(pa.table(s), out / "samples" / f"case={task['case']:05d}" / f"{task['key']}.parquet")
    _atomic_parquet(case_row_table(row, task["factors"]), out / "cases" / f"{task['key']}.parquet")
    return row["status"]


def window_size(client) -> int:
    """Cases in flight at a time: twice the workers' threads (at least 4), so every worker has
    its next case queued while one result travels back, and neither the client nor the scheduler
    holds a task or a future per case of the sweep (their memory stays flat in the number of
    cases). Asked again while the sweep runs (run_tasks: at most every 2 s), so a cluster that
    grows (dask-jobqueue scaling up) gets more cases in flight."""
    return max(2 * _slots(client), 4)


def run_tasks(tasks, out: Path, client, progress: Progress, on_result=None) -> dict:
    """Submit the tasks a window at a time (:func:`window_size`) and write each result as it
    completes; counts of the statuses."""
    from distributed import as_completed

    pending = iter(tasks)
    by_key = {}
    flow = as_completed()
    size = [window_size(client), time.perf_counter()]

    def window() -> int:
        # the workers' thread count, asked of the scheduler at most every 2 s (one round trip)
        if time.perf_counter() - size[1] > 2.0:
            size[:] = [window_size(client), time.perf_counter()]
        return size[0]

    def submit_next() -> bool:
        t = next(pending, None)
        if t is None:
            return False
        # a fresh task key per submission: a result the scheduler still remembers from an
        # earlier run of this client must not stand in for running the case
        fut = client.submit(cs.run_case, t, key=f"coaster-case-{t['case']}-{t['key'][:16]}-{uuid.uuid4().hex[:8]}")
        by_key[fut.key] = t
        flow.add(fut)
        return True

    while len(by_key) < window() and submit_next():
        pass
    counts = {"ok": 0, "failed": 0, "error": 0}
    for fut in flow:
        t = by_key.pop(fut.key)
        try:
            res = fut.result()
        except Exception as exc:        # KilledWorker and the like: the infrastructure, not physics
            res = {"row": {"case": t["case"], "key": t["key"], "status": "error",
                           "reason": f"{type(exc).__name__}: {exc}"}, "samples": None}
        fut.release()
        status = write_result(out, res, t)
        counts[status] += 1
        while len(by_key) < window() and submit_next():
            pass
        progress.update(status, _running(client) if progress.enabled else None)
        if on_result is not None:
            on_result(res["row"])
        del res
    return counts


def consolidate(out: Path, tasks) -> pa.Table:
    """cases.parquet: the rows of this sweep's cases, in case order (atomic)."""
    parts = []
    for t in tasks:
        p = out / "cases" / f"{t['key']}.parquet"
        if p.is_file():
            parts.append(pq.read_table(p))
    if not parts:
        raise CoasterError(f"{out}: no case finished")
    table = pa.concat_tables(parts, promote_options="default")
    _atomic_parquet(table, out / "cases.parquet")
    return table


def run_sweep(sweep_file: str | Path, out: str | Path, scheduler: str | None = None, workers: int | None = None,
              limit: int | None = None, client=None, progress: bool = True, on_result=None,
              on_start=None, envelopes: bool = True, governing: bool = False, render=None) -> SweepRun:
    """Run (or resume) a sweep into ``out``; then write cases.parquet.

    ``client``: an existing distributed.Client (tests, notebooks); else one is made from
    ``scheduler`` or a LocalCluster of ``workers`` processes. ``on_result(row)`` is called
    after each case is written, ``on_start(client)`` once before the first submission.
    ``governing``: also rerun the governing cases as full rides into OUT/governing/ (governing.py).
    ``render(path, cases, factors, envelope_summary, samples)``: writes the sweep's report page
    after the envelopes (``coaster_mj.report.sweep_page.write_html``, passed in by the
    orchestration, ``coaster_mj.pipeline.sweep``: the sweep imports nothing of the report).
    """
    spec = load_sweep(sweep_file)
    if limit is not None and limit < 1:
        raise CoasterError(f"--limit must be >= 1, got {limit}")
    out = Path(out)
    wall0 = time.perf_counter()
    tasks = plan(spec, limit)
    # A sweep output is a resumable dataset written in place (not renamed into place): claim it
    # like any stage output (absent, empty, or an earlier sweep's; never a user's directory).
    claim_output_dir(out, "sweep", [sweep_file], in_place=True)
    if out.is_dir():        # an earlier sweep's: refused at once (no cluster started) while another runs in it
        with directory_lock(out / LOCK, "another sweep"):
            pass
    timings = {"plan_s": time.perf_counter() - wall0, "run_s": 0.0}
    done = finished_keys(out)
    # lazily: stops at the first case to run (the plan is never built whole)
    anything = any(t["key"] not in done for t in tasks)
    own = None
    dash = None
    own_cluster = None
    n_run = 0
    if anything and client is None:     # a scheduler that cannot be reached: no output directory
        client, own_cluster = _client(scheduler, workers)
        own = client
    try:
        out.mkdir(parents=True, exist_ok=True)      # after every input was read and checked
        with directory_lock(out / LOCK, "another sweep"):
            (out / MARKER).write_text("sweep\n")
            done = finished_keys(out)               # what a sweep that held the lock before finished
            todo = (t for t in tasks if t["key"] not in done)
            if anything:
                # for the progress line only: finished parts may belong to other plans (a longer --limit)
                left = max(len(tasks) - len(done), 1)
                dash = client.dashboard_link
                if progress:
                    print(f"sweep: {len(tasks)} cases, about {left} to run ({len(done)} finished before); "
                          f"dashboard {dash}", file=sys.stderr, flush=True)
                if on_start is not None:
                    on_start(client)
                bar = Progress(left, _slots(client), progress)
                t_run = time.perf_counter()
                n_run = sum(run_tasks(todo, out, client, bar, on_result).values())
                timings["run_s"] = time.perf_counter() - t_run
                bar.close()
            t_fin = time.perf_counter()
            table, summary = _finish(out, spec, tasks, envelopes, governing, render)
    finally:
        if own is not None:
            own.close()
        if own_cluster is not None:
            own_cluster.close()
    timings["finish_s"] = time.perf_counter() - t_fin
    st = table.column("status").to_pylist()
    return SweepRun(out, len(tasks), n_run, len(tasks) - n_run, st.count("ok"), st.count("failed"),
                    st.count("error"), time.perf_counter() - wall0, dash, timings)


def _finish(out: Path, spec: SweepSpec, tasks: Plan, envelopes: bool, governing: bool, render):
    """cases.parquet, the envelopes (and the report page), the governing rides."""
    table = consolidate(out, tasks)
    summary = None
    if envelopes:
        summary, samples = write_envelopes(
            out, table, spec.factor_names(),
            {"name": spec.name, "sweep_file": str(spec.path), "sweep_hash": file_hash(spec.path),
             "input_hashes": {**tasks.inputs, "code": tasks.code} if len(tasks) else {}})
        if render is not None:
            render(out / "report.html", table, spec.factor_names(), summary, samples)
    if governing:
        gov = governing_cases(out / "cases.parquet")
        write_governing_rides([tasks.task_of(n) for n in sorted(set(gov.values()))], out)
    return table, summary


def serial_run(sweep_file, out, limit=None):
    """The same sweep without Dask, in this process (reference for the tests and benchmarks)."""
    spec = load_sweep(sweep_file)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = plan(spec, limit)
    for t in tasks.tasks():
        write_result(out, cs.run_case(t), t)
    return consolidate(out, tasks)
