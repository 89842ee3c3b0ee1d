"""Fixtures shared by several test modules (no test module imports another).

The builders behind them live in tests/support/ (plain modules, no tests): small scikit-fem
solid models for the dynamics tests, the thesis-table CSV fixtures, tracks built in code.
"""

import os

# Each test process computes on one thread: the README's `pytest -n 2` puts two worker processes
# on two cores, and BLAS/OpenMP pools of a thread per core in both only spin against each other
# (the pipeline's stages run on one thread for the same reason: docs/performance.md, "Threads in
# a parallel pipeline"). The tests' subprocesses inherit the variables; threadpoolctl sets the
# pools of libraries already loaded.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402
from support import fem_models, tables, tracks  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from coaster_mj.track import Section, Track, write_nl2_csv, write_sections_file  # noqa: E402
from coaster_mj.track.shapes import circle  # noqa: E402

threadpool_limits(limits=1)


def _write_circle_cycle(root, radius: float = 10.0):
    """A flat circle of ``radius`` [m] with the full section cycle (exit, lift, gravity, brake,
    turnaround, entry) written as a track directory ``root/track``; returns (that directory, the Track)."""
    track = Track.from_frames(*circle(radius, n=240), closed=True)
    secs = [Section("station_exit", 0.0, 5.0, {"accel": 2.0, "target_speed": 4.0}),
            Section("lift", 5.0, 13.0, {"chain_speed": 4.0}),
            Section("gravity", 13.0, 44.0),
            Section("brake", 44.0, 53.0, {"decel": 2.0, "exit_speed": 1.0}),
            Section("turnaround", 53.0, 54.0),
            Section("station_entry", 54.0, track.length, {"decel": 2.0, "exit_speed": 0.0})]
    tdir = root / "track"
    tdir.mkdir()
    write_nl2_csv(tdir / "track.csv", track)
    write_sections_file(tdir / "sections.toml", secs, gauge=0.9, name="flat circle")
    return tdir, track


@pytest.fixture(scope="session")
def circle_cycle_track():
    """Writer of a flat-circle track with the whole ride cycle: ``circle_cycle_track(root, R)``."""
    return _write_circle_cycle


@pytest.fixture(scope="session")
def flat_circle():
    """Builder of a flat closed circle track: ``flat_circle(radius=20.0, right=False)``."""
    return tracks.flat_circle


@pytest.fixture(scope="session")
def read_fixture():
    """Reader of a thesis-table CSV of tests/fixtures: ``read_fixture(name) -> {column: array}``."""
    return tables.read_fixture


@pytest.fixture(scope="session")
def box_beam():
    """Builder of a hollow box beam of 20-node hexahedra with its DynamicSystem:
    ``box_beam(length, b, h, t, nx, fixed=cantilever(), ...)`` (tests/support/fem_models.py)."""
    return fem_models.box_beam


@pytest.fixture(scope="session")
def cantilever():
    """Support of a box beam: all DOFs at x = 0 fixed (``fixed=cantilever()``)."""
    return fem_models.cantilever


@pytest.fixture(scope="session")
def simply_supported():
    """Support of a box beam: fork supports at both ends (``fixed=simply_supported(length)``)."""
    return fem_models.simply_supported


@pytest.fixture(scope="session")
def spring_chain():
    """Builder of an analytic chain of masses and springs: ``spring_chain(k, m)``."""
    return fem_models.spring_chain


@pytest.fixture(scope="module")
def client():
    """A Dask client on a 2-worker LocalCluster (processes, one thread each), per test module."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()
