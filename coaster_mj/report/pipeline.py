"""The main job: the whole analysis of SPEC §1 as a graph of cached, resumable stages.

Each stage is one library call of its own package (see ``stages.py``) writing its own
directory ``OUT/<stage>/`` with ``summary.json``. The directory is written atomically
(:func:`coaster_mj.io.atomic_output_dir`), and after the call the pipeline stores a record
``OUT/<stage>/.stage.json`` holding

- ``key``: SHA-256 of the stage's settings, the content of every external file it declares
  it reads (``Stage.reads``: track files, vehicle TOML, friction/drag/control, limits, S-N
  file), the output hashes of the stages it reads, and the source of its adapter and of every
  coaster_mj module its adapter imports, transitively (a code change reruns the stage: an
  engineer who edits a friction law expects the rides to be rerun). See ``keys.py``;
- ``output_hash``: the content hash of the stage directory as written;
- ``undeclared_reads``: files below the input directories that the stage opened although it
  does not declare them (a bug of the declaration: its cache could go stale); normally empty.

``OUT`` itself is claimed like every stage's ``--out`` (:func:`coaster_mj.io.claim_output_dir`):
absent, empty, or a previous pipeline output (its marker file, or the ``.pipeline`` directory
of an older version); anything else is refused before a stage runs.

A stage is skipped when the key is unchanged and the directory still hashes to its
``output_hash`` (nothing deleted or edited by hand); ``force=True`` reruns all. A failing or
interrupted stage leaves every finished stage's directory intact, so the next run resumes.
File hashes are cached by (size, mtime) in ``OUT/.pipeline/hash_cache.json`` so a run with
nothing changed costs well under a second of hashing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaster_mj.errors import CoasterError
from coaster_mj.io import (
    MARKER,
    atomic_output_dir,
    claim_output_dir,
    clean_stale_partials,
    marker_stage,
    shipped_path,
    to_json,
)
from coaster_mj.report import keys

RECORD = ".stage.json"
PACKAGE_ROOT = keys.PACKAGE_ROOT


@dataclasses.dataclass
class Settings:
    """Run settings of the pipeline; defaults follow the thesis (reason next to each)."""

    configs: tuple[int, ...] = (1, 2, 3, 4)    # the four occupancies of §2.7.1
    sample_dt: float = 0.25                    # loadcase and transient sampling, §3.1 / §3.5
    modes: tuple[int, ...] = (3, 7, 10, 13)    # mode counts of Tables 3.7-3.8
    n_modal: int = 13                          # 13 modes below 1000 Hz, §3.6.1
    mesh_size: float | None = None             # None: the vehicle file's default mesh
    workers: int = 0                           # 0: one process per core, at most one per ride
    replay: bool = True                        # write OUT/ride.rrd
    replay_frame_s: float = 1.0                # beam stress frames in the replay: one per second
                                               # keeps the recording small (surface x frames colours)
    sweep: str | None = None                   # --sweep: the sweep file run in place of the configurations
                                               # (its content keys the sweep stage, not its path)

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


@dataclasses.dataclass
class Context:
    """What an adapter gets: where its inputs are and where it writes (``work``)."""

    track: Path
    vehicle: Path
    out: Path
    settings: Settings
    work: Path                                  # the stage's temporary directory
    progress: Callable[[float | None, str], None] = lambda frac, text: None
    deps: tuple[str, ...] = ()                  # stages it may read (finished in this run)

    def stage_dir(self, name: str) -> Path:
        """The finished directory of an earlier stage."""
        return self.out / name

    def input_sweep(self) -> Path:
        """The sweep file of ``--sweep`` (the input name ``keys.SWEEP_INPUT``)."""
        if self.settings.sweep is None:
            raise CoasterError("this stage needs a sweep file (pipeline --sweep)")
        return Path(self.settings.sweep)

    def input(self, name: str) -> Path:
        """The file a declared input name stands for (``keys.INPUTS``), e.g. ``"limits"``."""
        return keys.input_file(name, self.track, self.vehicle)


@dataclasses.dataclass(frozen=True)
class Stage:
    """One node of the graph."""

    name: str                       # directory name under OUT
    title: str                      # what the report and the progress display call it
    run: Callable[[Context], None]  # adapter: writes ctx.work (incl. summary.json)
    deps: tuple[str, ...] = ()      # stages whose directories it reads
    reads: tuple[str, ...] = ("track", "vehicle")   # external inputs it reads (keys.INPUTS names)
    settings: tuple[str, ...] = ()  # Settings fields that change its result
    code: tuple[str, ...] = ()      # extra coaster_mj modules whose source enters the key (the
    #                                 adapter's imports are found by keys.code_modules)
    needs_all: bool = True          # False: runs on the deps that finished (the report)


class HashCache:
    """SHA-256 of files, remembered by (size, mtime_ns) between runs."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.data: dict[str, list] = json.loads(path.read_text())
        except (OSError, ValueError):
            self.data = {}
        self.dirty = False

    def file(self, p: Path) -> str:
        st = p.stat()
        key = str(p.resolve())
        hit = self.data.get(key)
        if hit and hit[0] == st.st_size and hit[1] == st.st_mtime_ns:
            return hit[2]
        h = hashlib.sha256()
        with open(p, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        digest = h.hexdigest()
        self.data[key] = [st.st_size, st.st_mtime_ns, digest]
        self.dirty = True
        return digest

    def tree(self, root: Path, skip: tuple[str, ...] = (RECORD,), suffix: str | None = None) -> str:
        """Hash of every file under ``root`` (relative names and contents), or of one file."""
        h = hashlib.sha256()
        if root.is_file():
            return self.file(root)
        files = sorted(q for q in root.rglob("*") if q.is_file() and q.name not in skip
                       and not any(part.startswith(".") for part in q.relative_to(root).parts)
                       and (suffix is None or q.suffix == suffix)
                       and "__pycache__" not in q.parts)
        for f in files:
            h.update(str(f.relative_to(root)).encode())
            h.update(self.file(f).encode())
        return h.hexdigest()

    def save(self) -> None:
        if self.dirty:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.data))
            os.replace(tmp, self.path)


@dataclasses.dataclass
class StageResult:
    name: str
    status: str            # "done", "skipped", "failed", "blocked", "interrupted"
    wall_s: float | None   # wall time of the run that produced the directory
    message: str = ""


def stage_key(stage: Stage, ctx_track: Path, ctx_vehicle: Path, settings: Settings,
              dep_hashes: dict[str, str], cache: HashCache, root: Path = PACKAGE_ROOT) -> str:
    """The content hash that decides whether ``stage`` must run (``keys.stage_key``)."""
    return keys.stage_key(stage, ctx_track, ctx_vehicle, settings.as_dict(), dep_hashes, cache.file, root)


class ReadAudit:
    """The files a stage opens while it runs (Python's ``open`` audit event, PEP 578).

    Only the calling process is seen (ride workers of several configurations are not, but the
    parent reads the same parameter files to validate them). One hook for the process; it
    records only while a stage is running.
    """

    _lock = threading.Lock()
    _active: list[set[str]] | None = None
    _installed = False

    @classmethod
    def _hook(cls, event: str, args: tuple) -> None:
        if event == "open" and cls._active is not None:
            path, mode = args[0], args[1]
            if isinstance(path, (str, bytes, os.PathLike)) and (mode is None or "r" in str(mode)):
                cls._active[0].add(os.fsdecode(path))

    def __enter__(self) -> set[str]:
        with self._lock:
            if not ReadAudit._installed:
                sys.addaudithook(ReadAudit._hook)
                ReadAudit._installed = True
        self.files: set[str] = set()
        ReadAudit._active = [self.files]
        return self.files

    def __exit__(self, *exc) -> bool:
        ReadAudit._active = None
        return False


def undeclared_reads(opened: set[str], stage: Stage, track: Path, vehicle: Path, out: Path,
                     sweep: str | None = None) -> list[str]:
    """Files below the input directories (the track's, the vehicle's, the shipped models/ and
    tracks/) that a stage opened without declaring them; outputs under ``out`` excepted."""
    from coaster_mj.io import shipped_dir

    declared = {p.resolve() for ps in keys.declared_files(stage.reads, track, vehicle, sweep).values() for p in ps}
    tdir = track if track.is_dir() else track.parent
    roots = [r.resolve() for r in (tdir, vehicle.parent, shipped_dir("models"), shipped_dir("tracks"))]
    out = out.resolve()
    bad = []
    for f in sorted(opened):
        p = Path(f).resolve()
        if p in declared or out == p or out in p.parents or p.suffix == ".py" or not p.is_file():
            continue
        if any(r in p.parents for r in roots):
            bad.append(str(p))
    return bad


def read_record(stage_dir: Path) -> dict[str, Any] | None:
    try:
        return json.loads((stage_dir / RECORD).read_text())
    except (OSError, ValueError):
        return None


def read_summary(stage_dir: Path) -> dict[str, Any] | None:
    """A stage's summary.json, or None when the stage has not (completely) run."""
    try:
        return json.loads((stage_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def _check_graph(stages: list[Stage]) -> None:
    seen: set[str] = set()
    for st in stages:
        missing = [d for d in st.deps if d not in seen]
        if missing:
            raise CoasterError(f"pipeline stage '{st.name}' depends on {missing}, which do not run before it")
        seen.add(st.name)


def select(stages: list[Stage], until: str | None) -> list[Stage]:
    """The stages up to and including ``until`` together with what they need."""
    if until is None:
        return stages
    names = [s.name for s in stages]
    if until not in names:
        raise CoasterError(f"--until: unknown stage '{until}' (stages: {', '.join(names)})")
    by_name = {s.name: s for s in stages}
    need: set[str] = set()
    todo = [until]
    while todo:
        n = todo.pop()
        if n not in need:
            need.add(n)
            todo.extend(by_name[n].deps)
    return [s for s in stages if s.name in need]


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
               force: bool = False, reporter: Reporter | None = None) -> list[StageResult]:
    """Run the graph in order; return one result per stage.

    A stage whose dependency failed is ``blocked``; independent stages still run, so one
    broken stage costs as little of the report as possible. KeyboardInterrupt propagates
    after the finished stages' records are safe on disk.
    """
    _check_graph(stages)
    out.mkdir(parents=True, exist_ok=True)
    cache = HashCache(out / ".pipeline" / "hash_cache.json")
    reporter = reporter or Reporter()
    results: dict[str, StageResult] = {}
    out_hashes: dict[str, str] = {}
    try:
        for st in stages:
            bad = [d for d in st.deps if results[d].status not in ("done", "skipped")]
            if bad and not st.needs_all:
                st = dataclasses.replace(st, deps=tuple(d for d in st.deps if d not in bad))
                bad = []
            if bad:
                res = StageResult(st.name, "blocked", None, f"needs {', '.join(bad)}")
                results[st.name] = res
                reporter.finish(st, res)
                continue
            key = stage_key(st, track, vehicle, settings, {d: out_hashes[d] for d in st.deps}, cache)
            sdir = out / st.name
            rec = read_record(sdir)
            if (not force and rec and rec.get("key") == key
                    and rec.get("output_hash") == cache.tree(sdir)):
                out_hashes[st.name] = rec["output_hash"]
                res = StageResult(st.name, "skipped", rec.get("wall_s"), "unchanged")
                results[st.name] = res
                reporter.finish(st, res)
                continue
            res = _run_one(st, key, track, vehicle, out, settings, cache, reporter)
            results[st.name] = res
            if res.status == "done":
                out_hashes[st.name] = read_record(sdir)["output_hash"]
            reporter.finish(st, res)
    except KeyboardInterrupt:
        for st in stages:
            if st.name not in results:
                results[st.name] = StageResult(st.name, "interrupted", None)
        raise
    finally:
        cache.save()
    return [results[s.name] for s in stages]


def _run_one(st: Stage, key: str, track: Path, vehicle: Path, out: Path, settings: Settings,
             cache: HashCache, reporter: Reporter) -> StageResult:
    progress = reporter.start(st)
    t0 = time.perf_counter()
    try:
        # OUT is claimed by run_pipeline: its stage directories are the pipeline's own
        with atomic_output_dir(out / st.name, f"pipeline {st.name}", owned=True) as tmp:
            ctx = Context(track, vehicle, out, settings, tmp, progress, st.deps)
            with ReadAudit() as opened:
                st.run(ctx)
            os.chmod(tmp, 0o755)  # mkdtemp makes it 0700; results are for everyone to read
            if not (tmp / "summary.json").is_file():
                raise CoasterError(f"stage '{st.name}' wrote no summary.json")
            wall = time.perf_counter() - t0
            record = {"stage": st.name, "key": key, "wall_s": wall,
                      "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                      "output_hash": cache.tree(tmp),
                      "undeclared_reads": undeclared_reads(opened, st, track, vehicle, out, settings.sweep)}
            (tmp / RECORD).write_text(to_json(record) + "\n")
    except CoasterError as exc:
        return StageResult(st.name, "failed", None, str(exc))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - a stage's bug must not take the finished stages down
        return StageResult(st.name, "failed", None, f"{type(exc).__name__}: {exc}")
    # the directory was renamed into place: cache entries keyed by tmp paths are stale
    return StageResult(st.name, "done", wall)


def remove_stale(out: Path) -> None:
    """Delete leftovers of interrupted runs in ``out`` (``.<name>.partial-PID-*``,
    ``.<name>.old-PID`` of dead processes: :func:`coaster_mj.io.clean_stale_partials`).

    ``out`` belongs to the pipeline (claimed, and locked against a second pipeline), so every
    such hidden directory is a temporary of an :func:`atomic_output_dir` that never completed.
    """
    clean_stale_partials(out)


DEFAULT_TRACK = Path("tracks/spinner")
DEFAULT_VEHICLE = Path("models/spinning_car.toml")


def _check_inputs(track: Path, vehicle: Path) -> None:
    if not track.exists():
        raise CoasterError(f"--track {track}: no such track directory or CSV file")
    if not vehicle.is_file():
        raise CoasterError(f"--vehicle {vehicle}: no such vehicle file")


def _claim(out: Path, track: Path, vehicle: Path, *more: Path) -> None:
    """Refuse an ``--out`` that is not ours (see the module docstring), then mark it ours."""
    legacy = (out / ".pipeline").is_dir() and marker_stage(out) is None   # written before markers
    if not legacy:
        claim_output_dir(out, "pipeline", [track, vehicle, *more])
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / MARKER).write_text("pipeline\n")
    except OSError as exc:
        raise CoasterError(f"--out {out}: cannot create the output directory there ({exc.strerror})") from None


@contextlib.contextmanager
def _lock(out: Path):
    """One pipeline at a time per directory: a second one would race on the stage dirs."""
    lock = out / ".pipeline" / "lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    try:
        pid = int(lock.read_text())
        os.kill(pid, 0)
        if pid != os.getpid():
            raise CoasterError(f"{out}: another pipeline (pid {pid}) is running in this directory")
    except (OSError, ValueError):
        pass  # no lock, or its process is gone
    lock.write_text(str(os.getpid()))
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def sweep_inputs(sweep: Path, track: Path | None, vehicle: Path | None) -> tuple[Path, Path, Path]:
    """The sweep file (checked whole: one error naming its field) and the track and vehicle it
    names, which the run's non-sweep stages (track, FE) use; a ``--track`` / ``--vehicle`` that
    names another is refused rather than silently ignored."""
    from coaster_mj.sweep.spec import load_sweep

    spec = load_sweep(shipped_path(sweep))
    for flag, given, own in (("--track", track, spec.track), ("--vehicle", vehicle, spec.vehicle)):
        if given is not None and shipped_path(given).resolve() != own:
            raise CoasterError(f"{flag} {given}: the sweep file {spec.path} names its own "
                               f"{flag[2:]} ({own}); give one or the other")
    return spec.path, spec.track, spec.vehicle


def resolve_inputs(track: Path | None, vehicle: Path | None,
                   sweep: Path | str | None = None) -> tuple[Path, Path, Path | None]:
    """The run's track, vehicle and sweep file: the shipped defaults, or with a sweep file the
    sweep's own (:func:`sweep_inputs`)."""
    if sweep is not None:
        sweep, track, vehicle = sweep_inputs(Path(sweep), track, vehicle)
    track = shipped_path(track if track is not None else DEFAULT_TRACK)
    vehicle = shipped_path(vehicle if vehicle is not None else DEFAULT_VEHICLE)
    return track, vehicle, sweep


def stage_graph(sweep: bool, until: str | None = None) -> list[Stage]:
    """The stages of a run (``sweep``: ``pipeline --sweep``), up to ``until``, and the report."""
    from coaster_mj.report import stages as stage_defs

    stages, report = ((stage_defs.SWEEP_STAGES, stage_defs.SWEEP_REPORT) if sweep
                      else (stage_defs.STAGES, stage_defs.REPORT))
    graph = select(stages, until)
    return graph + [dataclasses.replace(report, deps=tuple(s.name for s in graph))]


def run_pipeline(track: Path | None = None, vehicle: Path | None = None, out: Path = Path("out"),
                 settings: Settings | None = None, force: bool = False, until: str | None = None,
                 reporter: Reporter | None = None, sweep: Path | None = None) -> dict[str, Any]:
    """Run every stage (or those up to ``until``), the report, and write ``out/summary.json``.

    ``track`` / ``vehicle``: default the shipped spinner track and car. ``sweep``: a sweep file
    (``--sweep``, issue 18) run in place of the configurations: its sweep stage replaces model,
    ride, accel and loadcases, static solves its envelope loadcases, transient and fatigue its
    governing cases; the track and vehicle are the sweep file's.

    Returns the pipeline summary. Raises :class:`CoasterError` naming the failed stages
    after the report of what did finish has been written.
    """
    from coaster_mj.report import build
    from coaster_mj.report.preflight import check_parameter_files
    from coaster_mj.report.summary import pipeline_summary

    settings = settings or Settings()
    track, vehicle, sweep = resolve_inputs(track, vehicle, sweep if sweep is not None else settings.sweep)
    more: tuple[Path, ...] = ()
    if sweep is not None:
        settings = dataclasses.replace(settings, sweep=str(sweep))
        more = (sweep,)
    out = Path(out)
    _check_inputs(track, vehicle)
    check_parameter_files(vehicle)             # the late stages' parameter files, before any stage runs
    _claim(out, track, vehicle, *more)
    graph = stage_graph(sweep is not None, until)
    t0 = time.perf_counter()
    with _lock(out):
        remove_stale(out)
        results = run_stages(graph, track, vehicle, out, settings, force, reporter)
    status = {r.name: r for r in results}
    if status["report"].status in ("done", "skipped"):
        build.publish(out)
    if "replay" in status and status["replay"].status in ("done", "skipped"):
        build.publish_replay(out)
    summary = pipeline_summary(out, results, time.perf_counter() - t0, track, vehicle, settings)
    tmp = out / ".summary.json.tmp"
    tmp.write_text(to_json(summary) + "\n")
    tmp.replace(out / "summary.json")
    failed = [r for r in results if r.status == "failed"]
    if failed:
        msgs = "; ".join(f"{r.name}: {r.message}" for r in failed)
        raise CoasterError(f"pipeline incomplete, {len(failed)} stage(s) failed ({msgs}); "
                           f"finished stages are kept in {out}, rerun to resume")
    return summary
