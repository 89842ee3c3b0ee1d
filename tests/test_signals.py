"""SIGTERM and SIGINT to the main process of a ride with forked workers (``simulate --config
all`` and the pipeline's ride stage) stop every worker within 5 s, leave no orphan and no
partial directory, and leave the previous complete result (or nothing) in ``--out``.

Real subprocesses, real signals sent to the main process alone (not to its process group, so
the workers hear nothing but what the main process does about them), psutil to find every
descendant and to check that none survives.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from coaster_mj.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = Path(__file__).parent / "fixtures" / "pipeline_track"
STOP_S = 5.0          # the workers are gone this long after the signal at the latest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    base = tmp_path_factory.mktemp("signals")
    shutil.copytree(FIXTURE, base / "trk", ignore=shutil.ignore_patterns("*.py"))
    shutil.copytree(ROOT / "models", base / "models")
    w = {"track": base / "trk", "vehicle": base / "models" / "spinning_car.toml", "run": base / "run"}
    assert main(["simulate", "--track", str(w["track"]), "--vehicle", str(w["vehicle"]), "--config", "all",
                 "--quiet", "--out", str(w["run"])]) == 0
    return w


def _snapshot(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): (p.read_bytes() if p.is_file() else b"<dir>") for p in sorted(path.rglob("*"))}


def _foreground() -> None:
    """The command as a user starts it in a terminal: SIGINT at its default action. (A
    background job of a non-interactive shell inherits SIGINT ignored, POSIX 2.11, and Python
    then keeps it ignored: no Ctrl-C could reach such a process, so the test would not test.)"""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(cmd: list[str], sig: int, writing: str, where: Path, n_workers: int) -> list[psutil.Process]:
    """Start ``cmd``; once ``n_workers`` forked rides are writing (``where.glob(writing)`` finds
    their files), send ``sig`` to the main process alone. Returns the descendants it had then,
    after checking that the main process and every one of them ended within STOP_S."""
    proc = subprocess.Popen(cmd, env={**os.environ, "PYTHONPATH": str(ROOT)}, preexec_fn=_foreground,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    main_p = psutil.Process(proc.pid)
    t0 = time.monotonic()
    try:
        while len(list(where.glob(writing))) < n_workers:
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() - t0 < 600, "the rides never got under way"
            time.sleep(0.1)
        kids = main_p.children(recursive=True)
        assert len(kids) >= n_workers, kids
        proc.send_signal(sig)
        t_sig = time.monotonic()
        rc = proc.wait(timeout=STOP_S + 30)
        _, alive = psutil.wait_procs(kids, timeout=max(t_sig + STOP_S - time.monotonic(), 0.1))
        assert not alive, f"{len(alive)} of {len(kids)} workers survived {STOP_S} s after the signal: {alive}"
        assert time.monotonic() - t_sig < STOP_S + 1.0, "the main process took too long to stop"
        err = proc.stderr.read()
        assert rc == (143 if sig == signal.SIGTERM else 130), err
        assert err.strip().splitlines()[-1] == ("terminated" if sig == signal.SIGTERM else "interrupted"), err
    finally:
        for k in main_p.children(recursive=True) if proc.poll() is None else []:
            k.kill()
        proc.kill()
        proc.wait()
    return kids


@pytest.mark.parametrize("sig, previous", [(signal.SIGTERM, True), (signal.SIGINT, False)])
def test_simulate_all_stops_its_forked_rides(work, tmp_path, sig, previous):
    out = tmp_path / "run"
    if previous:
        shutil.copytree(work["run"], out)
    before = _snapshot(out) if previous else None
    cmd = [sys.executable, "-m", "coaster_mj.cli", "simulate", "--track", str(work["track"]),
           "--vehicle", str(work["vehicle"]), "--config", "all", "--quiet", "--out", str(out)]
    _interrupt(cmd, sig, ".run.partial-*/.config_*.partial-*/timeseries.parquet", tmp_path, 4)
    time.sleep(1.0)                     # an orphan would go on writing: give it the chance
    if previous:
        assert _snapshot(out) == before                      # the previous result, as it was
    else:
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == (["run"] if previous else [])


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_pipeline_ride_stage_stops_its_forked_rides(work, tmp_path, sig):
    out = tmp_path / "p"
    cmd = [sys.executable, "-m", "coaster_mj.cli", "pipeline", "--track", str(work["track"]),
           "--vehicle", str(work["vehicle"]), "--until", "ride", "--quiet", "--out", str(out)]
    _interrupt(cmd, sig, ".*ride.partial-*/.config_*.partial-*/timeseries.parquet", out, 4)
    time.sleep(1.0)
    assert not (out / "ride").exists()
    leftovers = [str(p.relative_to(out)) for p in out.rglob("*") if ".partial-" in p.name or ".old-" in p.name]
    assert not leftovers
    assert (out / "track" / "summary.json").is_file()        # what finished before is kept
