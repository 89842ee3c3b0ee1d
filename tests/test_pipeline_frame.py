"""The pipeline frame: stage graph, content-hash caching, --force, resume, report, summary.json.

These run the real orchestration and the real report writer on the stages as they are; a
stage whose package has not landed must fail with a clear message and never fake a result.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coaster_mj.cli import main
from coaster_mj.errors import CoasterError
from coaster_mj.io.summary import write_summary
from coaster_mj.pipeline.graph import Settings, Stage, select
from coaster_mj.pipeline.graphs import car as stage_defs
from coaster_mj.pipeline.run import run_pipeline
from coaster_mj.pipeline.runner import RECORD, Reporter, run_stages
from coaster_mj.report.build import ORDER


def _inputs(tmp_path: Path) -> tuple[Path, Path]:
    track = tmp_path / "trk"
    track.mkdir()
    (track / "track.csv").write_text("placeholder\n")
    vehicle = tmp_path / "car.toml"
    vehicle.write_text("# vehicle\n")
    return track, vehicle


class Log(Reporter):
    def __init__(self):
        self.lines: list[str] = []
        super().__init__(self.lines.append)


class Calls:
    """The names of the stages called, kept in a file: a stage of a parallel run runs in a
    process of its own, where a list of this test would not see its call."""

    def __init__(self, path: Path):
        self.path = path

    def append(self, name: str) -> None:
        with open(self.path, "a") as fh:
            fh.write(name + "\n")

    def clear(self) -> None:
        self.path.unlink(missing_ok=True)

    def sorted(self) -> list[str]:
        return sorted(self.path.read_text().split()) if self.path.is_file() else []


def _counting_stage(name, calls, deps=(), fail=None, settings=()):
    """A stage of this test's own making: writes one number it computes, counts its calls."""

    def run(ctx):
        calls.append(name)
        if fail and fail[0]:
            raise CoasterError(f"{name}: deliberate failure")
        value = sum(json.loads((ctx.stage_dir(d) / "summary.json").read_text())["value"] for d in deps) + 1
        write_summary(ctx.work, {"value": value})

    return Stage(name=name, title=name, run=run, deps=tuple(deps), reads=("track",), settings=settings)


@pytest.mark.parametrize("jobs", [1, 2])
def test_cache_force_and_resume(tmp_path, jobs):
    track, vehicle = _inputs(tmp_path)
    out = tmp_path / "out"
    calls = Calls(tmp_path / "calls.txt")
    fail = [True]
    graph = [_counting_stage("a", calls), _counting_stage("b", calls, ["a"], fail),
             _counting_stage("c", calls, ["b"]), _counting_stage("d", calls, ["a"], settings=("sample_dt",))]
    s = Settings()

    def run(settings=s, force=False):
        return {r.name: r.status for r in run_stages(graph, track, vehicle, out, settings, force=force,
                                                     reporter=Log(), jobs=jobs)}

    res = run()
    # b fails: c is blocked, d (independent of b) still runs; a and d are kept on disk
    assert res == {"a": "done", "b": "failed", "c": "blocked", "d": "done"}
    assert not (out / "b").exists() and not list(out.glob(".b.partial-*"))
    assert (out / "a" / RECORD).is_file()

    calls.clear()
    fail[0] = False
    res = run()
    assert res == {"a": "skipped", "b": "done", "c": "done", "d": "skipped"}  # resumes at b
    assert calls.sorted() == ["b", "c"]
    assert json.loads((out / "c" / "summary.json").read_text())["value"] == 3

    calls.clear()
    res = run()
    assert set(res.values()) == {"skipped"} and calls.sorted() == []

    # a setting only d depends on reruns d alone
    res = run(Settings(sample_dt=0.5))
    assert calls.sorted() == ["d"] and res["d"] == "done" and res["c"] == "skipped"

    # an edited input file reruns everything that reads it
    calls.clear()
    (track / "track.csv").write_text("changed\n")
    run(Settings(sample_dt=0.5))
    assert calls.sorted() == ["a", "b", "c", "d"]

    # a hand-edited result is detected and recomputed; --force reruns all
    calls.clear()
    (out / "b" / "summary.json").write_text('{"value": 99}')
    run(Settings(sample_dt=0.5))
    # b is recomputed; its output is the same as before the edit, so c's inputs are unchanged
    assert calls.sorted() == ["b"]
    assert json.loads((out / "b" / "summary.json").read_text())["value"] == 2
    calls.clear()
    run(Settings(sample_dt=0.5), force=True)
    assert calls.sorted() == ["a", "b", "c", "d"]


def _waits_for(name: str, other: str, flags: Path, deps=(), wait_s: float = 20.0):
    """A stage that marks its start and waits (at most ``wait_s``) until ``other`` has started:
    two such stages finish only if they run at the same time."""

    def run(ctx):
        (flags / name).write_text("started")
        deadline = time.monotonic() + wait_s
        while not (flags / other).exists():
            if time.monotonic() > deadline:
                raise CoasterError(f"{name}: {other} did not start while {name} ran")
            time.sleep(0.02)
        write_summary(ctx.work, {"value": 1, "pid": os.getpid()})

    return Stage(name=name, run=run, deps=tuple(deps), reads=("track",))


def test_independent_stages_run_at_once_each_in_its_own_process(tmp_path):
    track, vehicle = _inputs(tmp_path)
    flags = tmp_path / "flags"
    flags.mkdir()
    out = tmp_path / "out"
    graph = [_counting_stage("a", Calls(tmp_path / "calls.txt")),
             _waits_for("b", "c", flags, ["a"]), _waits_for("c", "b", flags, ["a"])]
    res = {r.name: r for r in run_stages(graph, track, vehicle, out, Settings(), reporter=Log(), jobs=2)}
    assert {n: r.status for n, r in res.items()} == {"a": "done", "b": "done", "c": "done"}
    assert res["b"].started_s < res["c"].ended_s and res["c"].started_s < res["b"].ended_s
    pids = {json.loads((out / n / "summary.json").read_text())["pid"] for n in ("b", "c")}
    assert len(pids) == 2 and os.getpid() not in pids
    # with one job they would wait for each other: the first fails after its wait (which no
    # wait can end: the other starts only after it, so a short one serves)
    for d in ("b", "c"):
        (flags / d).unlink()
    graph = [graph[0], _waits_for("b", "c", flags, ["a"], wait_s=1.0), _waits_for("c", "b", flags, ["a"], wait_s=1.0)]
    res = {r.name: r.status for r in run_stages(graph, track, vehicle, tmp_path / "seq", Settings(),
                                                reporter=Log(), jobs=1) if r.name != "a"}
    assert sorted(res.values()) == ["done", "failed"]


def test_a_failed_stage_of_a_parallel_run_keeps_no_partial_result_and_a_rerun_resumes(tmp_path):
    """b fails while its sibling c runs: c finishes and is kept, b leaves nothing, d (needs b)
    is blocked; the rerun runs b and d only."""
    track, vehicle = _inputs(tmp_path)
    out = tmp_path / "out"
    calls = Calls(tmp_path / "calls.txt")
    flags = tmp_path / "flags"
    flags.mkdir()
    fail = [True]

    def failing(ctx):
        calls.append("b")
        (ctx.work / "half.txt").write_text("half")
        if fail[0]:
            while not (flags / "c").exists():       # c is running when b fails
                time.sleep(0.02)
            raise CoasterError("b: deliberate failure")
        write_summary(ctx.work, {"value": 2})

    def sibling(ctx):
        calls.append("c")
        (flags / "c").write_text("started")
        time.sleep(0.5)
        write_summary(ctx.work, {"value": 3})

    graph = [Stage(name="b", run=failing, reads=("track",)), Stage(name="c", run=sibling, reads=("track",)),
             _counting_stage("d", calls, ["b"])]
    res = {r.name: r for r in run_stages(graph, track, vehicle, out, Settings(), reporter=Log(), jobs=2)}
    assert {n: r.status for n, r in res.items()} == {"b": "failed", "c": "done", "d": "blocked"}
    assert res["b"].message == "b: deliberate failure"
    assert not (out / "b").exists() and not list(out.glob(".b*"))
    assert (out / "c" / RECORD).is_file()
    calls.clear()
    fail[0] = False
    res = {r.name: r.status for r in run_stages(graph, track, vehicle, out, Settings(), reporter=Log(), jobs=2)}
    assert res == {"b": "done", "c": "skipped", "d": "done"} and calls.sorted() == ["b", "d"]


def test_params_are_keyword_arguments_of_the_adapter_and_key_it(tmp_path):
    track, vehicle = _inputs(tmp_path)
    out = tmp_path / "out"

    def scaled(ctx, *, factor):
        write_summary(ctx.work, {"value": factor * 2})

    for factor, status in ((3, "done"), (3, "skipped"), (4, "done")):
        res = run_stages([Stage(name="a", run=scaled, reads=("track",), params={"factor": factor})],
                         track, vehicle, out, Settings(), reporter=Log(), jobs=2)
        assert res[0].status == status
        assert json.loads((out / "a" / "summary.json").read_text())["value"] == 2 * factor


SIGTERM_SCRIPT = """
import os, sys, time
from pathlib import Path
from coaster_mj.pipeline.graph import Settings, Stage
from coaster_mj.pipeline.runner import Reporter, run_stages

tmp = Path(sys.argv[1])

def forever(ctx):
    (ctx.work / "half.txt").write_text("half")
    (tmp / f"pid_{os.getpid()}").write_text("")
    while True:
        time.sleep(0.05)

graph = [Stage(name=n, run=forever, reads=("track",)) for n in ("a", "b")]
try:
    run_stages(graph, tmp / "trk", tmp / "car.toml", tmp / "out", Settings(), reporter=Reporter(lambda l: None), jobs=2)
except KeyboardInterrupt:
    sys.exit(130)
"""


def test_sigterm_of_a_parallel_run_ends_its_stage_processes(tmp_path):
    """No stage process outlives the runner, and none leaves its temporary directory."""
    _inputs(tmp_path)
    proc = subprocess.Popen([sys.executable, "-c", SIGTERM_SCRIPT, str(tmp_path)])
    deadline = time.monotonic() + 60.0
    while len(list(tmp_path.glob("pid_*"))) < 2:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 130
    for f in tmp_path.glob("pid_*"):
        pid = int(f.name.split("_")[1])
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert not list((tmp_path / "out").glob(".*partial*")) and not (tmp_path / "out" / "a").exists()


@pytest.mark.parametrize("jobs", [1, 2])
def test_interrupt_keeps_finished_stages(tmp_path, jobs):
    track, vehicle = _inputs(tmp_path)
    out = tmp_path / "out"
    calls: list[str] = []

    def interrupted(ctx):
        (ctx.work / "half.txt").write_text("half")
        raise KeyboardInterrupt

    graph = [_counting_stage("a", calls), Stage(name="b", run=interrupted, deps=("a",))]
    with pytest.raises(KeyboardInterrupt):
        run_stages(graph, track, vehicle, out, Settings(), reporter=Log(), jobs=jobs)
    assert (out / "a" / "summary.json").is_file()
    assert not (out / "b").exists() and not list(out.glob(".b.partial-*"))
    res = run_stages(graph[:1], track, vehicle, out, Settings(), reporter=Log())
    assert res[0].status == "skipped"


def test_until_selects_dependencies():
    names = [s.name for s in select(stage_defs.STAGES, "fatigue")]
    # fatigue reads the transient's stress basis and the ride; --until modal needs the
    # transient, which solves the modes on the run's one factorisation of K
    assert names == ["track", "model", "ride", "transient", "fatigue"]
    assert [s.name for s in select(stage_defs.STAGES, "modal")] == ["track", "model", "ride", "transient", "modal"]
    with pytest.raises(CoasterError, match="unknown stage 'nope'"):
        select(stage_defs.STAGES, "nope")


def test_graph_covers_the_thesis_order():
    # every analysis of the pipeline is a stage, and the report has a section for each (in the
    # thesis's order, ORDER); the graph lists the transient before modal and static, which
    # take the modes and the load shapes K^-1 B of its factorisation of K
    names = [s.name for s in stage_defs.STAGES]
    assert names == ["track", "model", "ride", "accel", "loadcases", "transient", "modal", "static",
                     "fatigue", "calibrated", "dynamics", "replay", "flexible"]
    assert sorted({stage for _, stage, _, _ in ORDER}) == sorted(names)
    assert "msup" in [key for key, _, _, _ in ORDER]   # Tables 3.7-3.8 have their own section


def test_report_and_summary_name_every_stage(tmp_path):
    """With whatever stages exist, the report is written and names every stage and its state."""
    track, vehicle = _inputs(tmp_path)
    out = tmp_path / "out"
    log = Log()
    try:
        run_pipeline(track, vehicle, out, reporter=log)
    except CoasterError as exc:
        assert "pipeline incomplete" in str(exc)
    summary = json.loads((out / "summary.json").read_text())
    for key in ["accel_passed", "n_conventional", "n_optimized", "sigma_vm_max_conventional_pa",
                "sigma_vm_max_optimized_pa", "sigma_vm_max_transient_pa", "msup_sigma_error",
                "fatigue_damage_per_cycle", "stage_wall_s"]:
        assert key in summary
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    for key, _, _, _ in ORDER:
        assert f"({key})" in html and f"({key})" in md
    assert "src=\"http" not in html  # self-contained
    for st in summary["stages"].values():
        if st["status"] == "failed":
            assert st["message"]  # a failure always says why
    # nothing changed: the second run skips every finished stage and is fast
    t0 = time.perf_counter()
    log2 = Log()
    try:
        run_pipeline(track, vehicle, out, reporter=log2)
    except CoasterError:
        pass
    assert time.perf_counter() - t0 < 10
    assert "[pipeline] report: skipped: unchanged" in log2.lines


def test_cli_bad_track_is_one_clear_error(tmp_path, capsys):
    rc = main(["pipeline", "--track", str(tmp_path / "missing"), "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--track" in err and "missing" in err and "Traceback" not in err


FIXTURE = Path(__file__).parent / "fixtures" / "pipeline_track"
VEHICLE = Path(__file__).parents[1] / "models" / "spinning_car.toml"


def test_real_track_stage_resumes_after_bad_input(tmp_path):
    """The real track stage: a broken CSV fails the stage with its clear message, the report
    still names it; the repaired file makes the next run resume and finish."""
    import shutil

    track = tmp_path / "trk"
    shutil.copytree(FIXTURE, track)
    good = (track / "track.csv").read_text()
    lines = good.splitlines()
    lines[5] = lines[5].replace("\t", "\tx", 1)          # a non-numeric field on line 6
    (track / "track.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    with pytest.raises(CoasterError, match="track.csv"):
        run_pipeline(track, VEHICLE, out, until="track", reporter=Log())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stage_status"] == {"track": "failed", "report": "done"}
    assert "line 6" in summary["stages"]["track"]["message"]
    assert "Stage track did not finish" in (out / "report.html").read_text()

    (track / "track.csv").write_text(good)
    summary = run_pipeline(track, VEHICLE, out, until="track", reporter=Log())
    assert summary["complete"] and summary["stage_status"]["track"] == "done"
    ts = json.loads((out / "track" / "summary.json").read_text())
    assert ts["closed"] and 115 < ts["length_m"] < 135
    assert {s["type"] for s in ts["sections"]} == {"station_exit", "lift", "gravity", "brake",
                                                    "turnaround", "station_entry"}
    html = (out / "report.html").read_text()
    assert "track/track.png" in html and html.count("data:image/png;base64,") >= 1
    assert (out / "report" / "figures" / "track_track.png").is_file()
    assert "](report/figures/track_track.png)" in (out / "report.md").read_text()

    again = run_pipeline(track, VEHICLE, out, until="track", reporter=Log())
    assert again["stage_status"] == {"track": "skipped", "report": "skipped"}
