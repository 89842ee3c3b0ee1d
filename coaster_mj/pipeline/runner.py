"""The runner: every stage of a graph whose dependencies are done, up to ``jobs`` at once, each
in a process of its own (``jobs`` 1: one after the other in this process), skipped when its
key and its output are unchanged. It knows nothing of what a stage computes (``graph.Stage``).

After a stage's call the runner stores a record ``OUT/<stage>/.stage.json`` holding

- ``key``: the stage's key (``keys.stage_key``: settings, the content of every declared
  input file, the output hashes of the stages it reads, the source of its adapter and of every
  coaster_mj module the adapter runs);
- ``output_hash``: the content hash of the stage directory as written;
- ``undeclared_reads``: files below the input directories that the stage opened although it
  does not declare them (``audit.py``); normally empty.

A stage is skipped when the key is unchanged and the directory still hashes to its
``output_hash`` (nothing deleted or edited by hand); ``force=True`` reruns all. A failing or
interrupted stage leaves every finished stage's directory intact, so the next run resumes;
a stage's directory appears only when its call returned (``atomic_output_dir``), so nothing
partial is taken as a result. In a parallel run a failed stage blocks the stages that need
it, as in a sequential one; the stages already running finish, the independent ones still
run. An interrupt (SIGINT, or SIGTERM while the runner runs stages in processes) ends every
running stage's process (their partial directories are removed) before it propagates.
File hashes are cached in ``OUT/.pipeline/hash_cache.json`` by (size, mtime_ns, inode, ctime_ns)
(:class:`HashCache`), so a run with nothing changed costs well under a second of hashing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable
from multiprocessing.connection import wait as wait_any
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from coaster_mj import counters
from coaster_mj.errors import CoasterError
from coaster_mj.io.outputs import STAGE_RECORD, atomic_output_dir
from coaster_mj.io.summary import to_json
from coaster_mj.pipeline import keys
from coaster_mj.pipeline.audit import ReadAudit, undeclared_reads
from coaster_mj.pipeline.graph import Context, Settings, Stage, check_graph

RECORD = STAGE_RECORD
PACKAGE_ROOT = keys.PACKAGE_ROOT


class HashCache:
    """SHA-256 of files, remembered between runs by (size, mtime_ns, inode, ctime_ns).

    A file's hash is reused only when all four match: an edit changes the mtime and the
    ctime (which no user call can set back), a replacement by another file the inode.
    """

    def __init__(self, path: Path):
        self.path = path
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError):
            stored = {}
        if not isinstance(stored, dict) or not isinstance(stored.get("files"), dict):
            stored = {}                 # an older cache (by size and mtime only): start afresh
        self.data: dict[str, list] = stored.get("files", {})
        # the coaster_mj imports of a source file by module and content hash (keys.import_closure)
        imports = stored.get("imports")
        self.imports: dict[str, list[str]] = imports if isinstance(imports, dict) else {}
        self._n_imports = len(self.imports)
        self.dirty = False
        self._resolved: dict[str, str] = {}

    @staticmethod
    def _stamp(st: os.stat_result) -> list[int]:
        return [st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns]

    def file(self, p: Path) -> str:
        # the resolved name once per path and run: every stage's key hashes the same sources
        name = str(p)
        real = self._resolved.get(name)
        if real is None:
            real = self._resolved[name] = str(p.resolve())
        return self._file(real)

    def _file(self, key: str) -> str:
        """``key``: the file's absolute, resolved path."""
        stamp = self._stamp(os.stat(key))
        hit = self.data.get(key)
        if hit and hit[:-1] == stamp:
            return hit[-1]
        h = hashlib.sha256()
        with open(key, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        digest = h.hexdigest()
        self.data[key] = [*stamp, digest]
        self.dirty = True
        return digest

    def tree(self, root: Path, skip: tuple[str, ...] = (RECORD,), suffix: str | None = None) -> str:
        """Hash of every file under ``root`` (relative names and contents), or of one file.

        Hidden files and directories, ``__pycache__`` and the names in ``skip`` are left out.
        """
        if root.is_file():
            return self.file(root)
        base = str(root.resolve())
        h = hashlib.sha256()
        for rel in sorted(_walk(base, skip, suffix), key=lambda r: r.split("/")):   # Path order
            h.update(rel.encode())
            h.update(self._file(os.path.join(base, rel)).encode())
        return h.hexdigest()

    def moved(self, old: Path, new: Path) -> None:
        """``old`` (a directory) was renamed to ``new``: its files keep their hashes (their
        inode, size and times do not change with the parent's name; :meth:`_file` checks them)."""
        a, b = str(old.resolve()) + os.sep, str(new.resolve()) + os.sep
        for key in [k for k in self.data if k.startswith(a)]:
            self.data[b + key[len(a):]] = self.data.pop(key)
            self.dirty = True

    def save(self) -> None:
        if self.dirty or len(self.imports) != self._n_imports:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"files": self.data, "imports": self.imports}))
            os.replace(tmp, self.path)
            self.dirty, self._n_imports = False, len(self.imports)


def _walk(base: str, skip: tuple[str, ...], suffix: str | None, rel: str = "") -> list[str]:
    """Relative paths of the regular files below ``base`` (``os.scandir``: one stat per entry)."""
    found = []
    with os.scandir(os.path.join(base, rel) if rel else base) as it:
        for e in it:
            if e.name.startswith(".") or e.name == "__pycache__":
                continue
            r = f"{rel}/{e.name}" if rel else e.name
            if e.is_dir(follow_symlinks=False):         # as Path.rglob: links to directories not entered
                found += _walk(base, skip, suffix, r)
            elif (e.is_file() and e.name not in skip
                  and (suffix is None or os.path.splitext(e.name)[1] == suffix)):
                found.append(r)
    return found


@dataclasses.dataclass
class StageResult:
    name: str
    status: str            # "done", "skipped", "failed", "blocked", "interrupted"
    wall_s: float | None   # wall time of the run that produced the directory
    message: str = ""
    counts: dict[str, int] = dataclasses.field(default_factory=dict)   # counters.since of this run's call
    started_s: float | None = None     # when its call started and ended, from the start of run_stages
    ended_s: float | None = None       # (None: not run now)
    cpu_s: float | None = None         # CPU time of its process (its own and its children's)


def stage_key(stage: Stage, ctx_track: Path, ctx_vehicle: Path, settings: Settings,
              dep_hashes: dict[str, str], cache: HashCache, root: Path = PACKAGE_ROOT) -> str:
    """The content hash that decides whether ``stage`` must run (``keys.stage_key``);
    ``ctx_track`` / ``ctx_vehicle``: the run's (a stage's ``sources`` replace them)."""
    track, vehicle = stage.inputs(ctx_track, ctx_vehicle)
    return keys.stage_key(stage, track, vehicle, settings.as_dict(), dep_hashes, cache.file, root,
                          cache.imports)


def read_record(stage_dir: Path) -> dict[str, Any] | None:
    try:
        return json.loads((stage_dir / RECORD).read_text())
    except (OSError, ValueError):
        return None


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


class Reporter:
    """Progress sink: plain log lines (``quiet``) or a rich live display (``display.py``)."""

    def __init__(self, log: Callable[[str], None] | None = None):
        self._log = log or (lambda line: print(line, flush=True))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def start(self, stage: Stage) -> Callable[[float | None, str], None]:
        self._log(f"[pipeline] {stage.name}: running")
        return lambda frac, text: None

    def finish(self, stage: Stage, result: StageResult) -> None:
        wall = f" in {result.wall_s:.1f} s" if result.wall_s is not None and result.status == "done" else ""
        msg = f": {result.message}" if result.message else ""
        self._log(f"[pipeline] {stage.name}: {result.status}{wall}{msg}")


def run_stages(stages: list[Stage], track: Path, vehicle: Path, out: Path, settings: Settings,
               force: bool = False, reporter: Reporter | None = None, jobs: int = 1,
               warm_up: Callable[[], None] | None = None) -> list[StageResult]:
    """Run the graph; return one result per stage, in the graph's order.

    Every stage whose dependencies are done runs, up to ``jobs`` at once (each in a forked
    process of its own; ``jobs`` 1: in this process, in the graph's order). A stage whose
    dependency failed is ``blocked``; independent stages still run, so one broken stage costs
    as little of the report as possible. KeyboardInterrupt propagates after the running
    stages' processes have ended and the finished stages' records are safe on disk.

    ``warm_up``: called once in this process after the first stages of a parallel run have
    started (e.g. imports the stages share, which the later stages' forked processes then
    inherit); it must not change any result.
    """
    check_graph(stages)
    if jobs < 1:
        raise CoasterError(f"--jobs must be at least 1 (got {jobs})")
    out.mkdir(parents=True, exist_ok=True)
    cache = HashCache(out / ".pipeline" / "hash_cache.json")
    reporter = reporter or Reporter()
    sched = _Scheduler(stages, track, vehicle, out, settings, force, reporter, cache, jobs)
    sched.warm_up = warm_up
    try:
        sched.run()
    except KeyboardInterrupt:
        for st in stages:
            if st.name not in sched.results:
                sched.results[st.name] = StageResult(st.name, "interrupted", None)
        raise
    finally:
        cache.save()
    return [sched.results[s.name] for s in stages]


class _Scheduler:
    """The state of one run_stages call: what is decided, what runs, the output hashes."""

    def __init__(self, stages, track, vehicle, out, settings, force, reporter, cache, jobs):
        self.stages, self.track, self.vehicle, self.out = stages, track, vehicle, out
        self.settings, self.force, self.reporter, self.cache, self.jobs = settings, force, reporter, cache, jobs
        self.results: dict[str, StageResult] = {}
        self.out_hashes: dict[str, str] = {}
        self.running: dict[str, _Child] = {}
        self.cores = available_cores()
        self.t0 = time.perf_counter()
        self.warm_up: Callable[[], None] | None = None

    def _decide(self, st: Stage) -> tuple[Stage, str] | None:
        """Block or skip ``st`` (recorded, None returned) or return it with its key to run."""
        bad = [d for d in st.deps if self.results[d].status not in ("done", "skipped")]
        if bad and not st.needs_all:
            st = dataclasses.replace(st, deps=tuple(d for d in st.deps if d not in bad))
            bad = []
        if bad:
            self._finish(st, StageResult(st.name, "blocked", None, f"needs {', '.join(bad)}"))
            return None
        key = stage_key(st, self.track, self.vehicle, self.settings, {d: self.out_hashes[d] for d in st.deps},
                        self.cache)
        sdir = self.out / st.name
        rec = read_record(sdir)
        if (not self.force and rec and rec.get("key") == key
                and rec.get("output_hash") == self.cache.tree(sdir)):
            self.out_hashes[st.name] = rec["output_hash"]
            self._finish(st, StageResult(st.name, "skipped", rec.get("wall_s"), "unchanged"))
            return None
        return st, key

    def _finish(self, st: Stage, res: StageResult) -> None:
        self.results[st.name] = res
        if res.status == "done":
            self.out_hashes[st.name] = read_record(self.out / st.name)["output_hash"]
        self.reporter.finish(st, res)

    def run(self) -> None:
        if self.jobs == 1:
            with _one_thread():
                self._run_sequential()
            return
        previous = _terminate_as_interrupt()
        try:
            self._run_parallel()
        finally:
            for child in list(self.running.values()):
                child.stop()
            self.running.clear()
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)

    def _run_sequential(self) -> None:
        for st in self.stages:
            todo = self._decide(st)
            if todo is not None:
                st, key = todo
                progress = self.reporter.start(st)
                started = time.perf_counter() - self.t0
                cpu0 = _cpu()
                res = run_stage(st, key, self.track, self.vehicle, self.out, self.settings, self.cache,
                                progress, self.cores)
                res.started_s, res.ended_s, res.cpu_s = started, time.perf_counter() - self.t0, _cpu() - cpu0
                self._finish(st, res)

    def _run_parallel(self) -> None:
        rank = critical_path(self.stages)
        waiting = list(self.stages)            # undecided, in the graph's order
        ready: list[tuple[Stage, str]] = []    # to run, keys computed
        while waiting or ready or self.running:
            progressed = True
            while progressed:                  # decide every stage whose dependencies are decided
                progressed = False
                for st in list(waiting):
                    if all(d in self.results for d in st.deps):
                        waiting.remove(st)
                        todo = self._decide(st)
                        if todo is not None:
                            ready.append(todo)
                        progressed = True
            ready.sort(key=lambda todo: -rank[todo[0].name])      # stable: graph order among equals
            while ready and len(self.running) < self.jobs:
                st, key = ready.pop(0)
                # the stage's share of the cores: the machine's over the stages running when it starts
                share = max(1, self.cores // (len(self.running) + 1))
                self.running[st.name] = _Child(st, key, self, share)
            if self.warm_up is not None and self.running:
                warm, self.warm_up = self.warm_up, None
                warm()                         # while the first stages run
            if not self.running:
                if waiting and not ready:      # cannot happen for a checked graph
                    raise CoasterError(f"pipeline: stages {[s.name for s in waiting]} can never run")
                continue
            for conn in wait_any([c.conn for c in self.running.values()]):
                child = next(c for c in self.running.values() if c.conn is conn)
                res = child.receive()
                if res is not None:
                    del self.running[child.stage.name]
                    self._finish(child.stage, res)


def critical_path(stages: list[Stage]) -> dict[str, float]:
    """Each stage's work ahead: its cost and the largest of its dependents' (the stage that
    holds up the longest chain starts first)."""
    rank: dict[str, float] = {}
    for st in reversed(stages):
        after = [rank[s.name] for s in stages if st.name in s.deps and s.name in rank]
        rank[st.name] = st.cost + max(after, default=0.0)
    return rank


def _cpu() -> float:
    """CPU seconds of this process and its waited-for children so far."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt while stages run in processes (so that their processes are
    ended, not orphaned); returns the handler to restore, None where none was replaced."""
    try:
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return None
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:                         # not the main thread: leave signals alone
        return None


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


class _Child:
    """One stage in a forked process: progress and its result come back through a pipe."""

    def __init__(self, st: Stage, key: str, sched: _Scheduler, cores: int):
        self.stage, self.sched = st, sched
        self.progress = sched.reporter.start(st)
        self.started = time.perf_counter() - sched.t0
        ctx = multiprocessing.get_context("fork")       # the stage's adapter need not be picklable
        self.conn, child_end = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_child_main, name=f"stage {st.name}", daemon=False,
                                args=(child_end, st, key, sched.track, sched.vehicle, sched.out, sched.settings,
                                      sched.cache, cores))
        self.proc.start()
        child_end.close()

    def receive(self) -> StageResult | None:
        """The stage's result once it has one (None: a progress message, or more to come)."""
        try:
            msg = self.conn.recv()
        except (EOFError, OSError):
            self.proc.join()
            return StageResult(self.stage.name, "failed", None,
                               f"the stage's process ended without a result (exit status {self.proc.exitcode})")
        if msg[0] == "progress":
            self.progress(msg[1], msg[2])
            return None
        _, res, entries = msg
        self.proc.join()
        self.conn.close()
        if res.status == "interrupted":
            raise KeyboardInterrupt(f"stage {self.stage.name} was interrupted")
        self.sched.cache.data.update(entries)
        self.sched.cache.dirty = self.sched.cache.dirty or bool(entries)
        res.started_s, res.ended_s = self.started, time.perf_counter() - self.sched.t0
        return res

    def stop(self, grace_s: float = 10.0) -> None:
        """End the process: SIGTERM (its stage's temporary directory is removed), then SIGKILL."""
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(grace_s)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join()
        self.conn.close()


def _child_main(conn, st: Stage, key: str, track: Path, vehicle: Path, out: Path, settings: Settings,
                cache: HashCache, cores: int) -> None:
    """A stage's process: run it, send its result and the hashes of the files it wrote."""
    signal.signal(signal.SIGTERM, _raise_interrupt)      # cleanup of its temporary directory runs
    signal.signal(signal.SIGINT, signal.default_int_handler)
    _die_with_parent()
    _one_thread()
    known = dict(cache.data)
    cpu0 = _cpu()
    try:
        res = run_stage(st, key, track, vehicle, out, settings, cache,
                        lambda frac, text: conn.send(("progress", frac, text)), cores)
    except KeyboardInterrupt:
        res = StageResult(st.name, "interrupted", None)
    res.cpu_s = _cpu() - cpu0
    entries = {k: v for k, v in cache.data.items() if known.get(k) != v}
    try:
        conn.send(("result", res, entries))
    except (BrokenPipeError, OSError):
        pass
    conn.close()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    os._exit(0)      # no atexit handlers, no flush of the parent's inherited buffers


def _one_thread() -> threadpool_limits:
    """Every stage computes on one thread, in a process of its own (a parallel run) or in this
    one (``jobs`` 1): the run's cores are its processes (the stages at once, and a stage's own
    processes: ``ctx.cores``). Threaded BLAS and MKL in several processes on the same cores only
    spin against each other (docs/performance.md), and a threaded reduction rounds differently
    from a serial one, so one thread everywhere keeps the results independent of ``jobs``.
    Libraries loaded later read the variables; those already loaded (numpy's and SciPy's
    OpenBLAS, MKL) are set through threadpoolctl (its limits end with the returned object's
    ``with`` block, or with the process)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    return threadpool_limits(limits=1)


def _die_with_parent() -> None:
    """Linux: the stage's process gets SIGTERM when the runner's process dies (no orphans
    even after a SIGKILL of the runner)."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)                  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def run_stage(st: Stage, key: str, track: Path, vehicle: Path, out: Path, settings: Settings,
              cache: HashCache, progress: Callable[[float | None, str], None], cores: int = 1) -> StageResult:
    """One stage's call into its temporary directory, its record, the directory moved into place."""
    track, vehicle = st.inputs(track, vehicle)
    t0 = time.perf_counter()
    before = counters.snapshot()
    try:
        # OUT is claimed by run_pipeline: its stage directories are the pipeline's own
        with atomic_output_dir(out / st.name, f"pipeline {st.name}", owned=True) as tmp:
            ctx = Context(track, vehicle, out, settings, tmp, progress, st.deps, dict(st.aliases), cores)
            with ReadAudit() as opened:
                st.run(ctx, **st.params)
            os.chmod(tmp, 0o755)  # mkdtemp makes it 0700; results are for everyone to read
            if not (tmp / "summary.json").is_file():
                raise CoasterError(f"stage '{st.name}' wrote no summary.json")
            wall = time.perf_counter() - t0
            counts = counters.since(before)
            record = {"stage": st.name, "key": key, "wall_s": wall,
                      "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                      "output_hash": cache.tree(tmp), "counts": counts,
                      "undeclared_reads": undeclared_reads(opened, st, track, vehicle, out, settings.sweep)}
            (tmp / RECORD).write_text(to_json(record) + "\n")
    except CoasterError as exc:
        return StageResult(st.name, "failed", None, str(exc))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - a stage's bug must not take the finished stages down
        return StageResult(st.name, "failed", None, f"{type(exc).__name__}: {exc}")
    # the directory was renamed into place: its files' hashes move with it
    cache.moved(tmp, out / st.name)
    return StageResult(st.name, "done", wall, counts=counts)
