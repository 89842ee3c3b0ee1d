"""Rerun replay of a ride, read back with rerun's own reader (rerun.chunk.RrdReader)."""

import math
from pathlib import Path

import numpy as np
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.sim.ride import RideOptions, load_ride_params, run_ride
from coaster_mj.track import Section, Track
from coaster_mj.track.shapes import circle
from coaster_mj.vehicle.definition import load_vehicle
from coaster_mj.viz.replay import FORCE_SCALE, write_replay

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("run")
    track = Track.from_frames(*circle(20.0, n=400), closed=True, sections=[Section("gravity", 0.0, 40 * math.pi)])
    veh = load_vehicle(MODELS / "spinning_car.toml")
    (root / "config_2").mkdir()
    run_ride(veh, track, 2, load_ride_params(), root / "config_2", RideOptions(s0=5.0, v0=8.0), t_end=0.5)
    return root, track


def read_chunks(path):
    import rerun.chunk as rc

    out = {}
    for ch in rc.RrdReader(str(path)).store().stream():
        out.setdefault(ch.entity_path, []).append(ch.to_record_batch())
    return out


def test_replay_contains_track_bodies_forces_and_series(run):
    root, track = run
    rrd = write_replay(root, track=track)
    assert rrd == root / "ride.rrd" and rrd.stat().st_size > 0
    assert not list(root.glob(".ride.rrd.partial*"))
    chunks = read_chunks(rrd)
    ents = set(chunks)
    for e in ("/track/heartline", "/track/left_rail", "/track/right_rail", "/config_2/car/beam", "/config_2/car/gondola",
              "/config_2/car/bogie_fl", "/config_2/car/wheel_fr_1", "/config_2/car/passenger1",
              "/config_2/car/beam/forces/pivot", "/config_2/car/beam/forces/front", "/config_2/car/beam/forces/rear",
              "/config_2/plots/speed/v_mps", "/config_2/plots/pivot/Fz", "/config_2/plots/pmp1/z_g",
              "/config_2/plots/gondola/angle_rad"):
        assert e in ents, e
    assert "/config_2/plots/pmp4/z_g" not in ents         # configuration 2: seats 1-3
    # one pose per recorded row on the ride timeline, on the circle of radius ~20 m
    beam = chunks["/config_2/car/beam"][0]
    t = beam.column("ride").to_numpy()
    assert len(t) == 50
    pos = np.array(beam.column("Transform3D:translation").to_pylist()).reshape(-1, 3)
    assert np.allclose(np.hypot(pos[:, 0], pos[:, 1]), 20.0, atol=0.6)
    # the speed series is the ride's speed; the pivot arrow carries the gondola's weight (Fz < 0 on the beam)
    v = np.concatenate([np.array(b.column("Scalars:scalars").to_pylist()).ravel()
                        for b in chunks["/config_2/plots/speed/v_mps"]])
    assert np.all((v > 7.5) & (v <= 8.0 + 1e-6))
    arrows = chunks["/config_2/car/beam/forces/pivot"][0]
    vec = np.array(arrows.column("Arrows3D:vectors").to_pylist()).reshape(-1, 3)
    assert np.all(vec[:, 2] * FORCE_SCALE < -0.9 * (532.2 + 3 * 80) * 9.81)
    org = np.array(arrows.column("Arrows3D:origins").to_pylist()).reshape(-1, 3)
    np.testing.assert_allclose(org, [[0.0, 0.0, 0.30]] * len(org), atol=1e-9)   # pivot centre, beam frame


def test_replay_of_a_missing_run_is_a_clear_error(tmp_path):
    with pytest.raises(CoasterError, match="no ride results"):
        write_replay(tmp_path)
    with pytest.raises(CoasterError, match="no such directory"):
        write_replay(tmp_path / "nope")


def test_replay_of_a_pipeline_directory(run, tmp_path):
    import shutil

    root, track = run
    shutil.copytree(root / "config_2", tmp_path / "ride" / "config_2")
    rrd = write_replay(tmp_path, tmp_path / "replay" / "ride.rrd", every=5, track=track, recording_id="pipeline-x")
    chunks = read_chunks(rrd)
    beam = chunks["/config_2/car/beam"][0]
    assert len(beam.column("ride")) == 10                  # every 5th of 50 rows
    import rerun.chunk as rc
    assert "pipeline-x" in str(rc.RrdReader(str(rrd)).recordings())
