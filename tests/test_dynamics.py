"""The amplification table (coaster_mj/loads/dynamics.py): the realistic ride (compliant wheels,
irregular rails) beside the rigid ride, full cycles of the one compiled ride loop."""

import csv
import json
from pathlib import Path

import pytest

from coaster_mj.io import MARKER
from coaster_mj.loads import dynamics
from coaster_mj.sim.options import load_ride_params
from coaster_mj.track.track import load_track
from coaster_mj.vehicle.definition import load_vehicle

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cars():
    return (load_vehicle(ROOT / "models" / "spinning_car.toml"),
            load_vehicle(ROOT / "models" / "spinning_car_realistic.toml"), load_track(ROOT / "tracks" / "spinner"),
            load_ride_params([ROOT / "models"]))


@pytest.mark.slow
def test_smooth_rails_give_no_amplification_of_the_mean_loads(cars, tmp_path):
    """Design rails, the first 30 s (station, lift, first drop): the compliant car's RMS of |F|
    at the pivot and axles equals the rigid car's to 1 % (dominated by the quasi-static load)."""
    rigid, real, track, params = cars
    rig = dynamics.ride(rigid, track, 1, params, tmp_path / "rigid", t_end=30.0)
    smo = dynamics.ride(real, track, 1, params, tmp_path / "smooth", irregularity=dynamics.design_rails(track.length),
                        t_end=30.0)
    res = dynamics.compare(rig, smo)
    for q in ("pivot_force", "front_force", "rear_force", "beam_vertical_filtered"):
        assert res["table"][q]["rms_factor"] == pytest.approx(1.0, abs=0.01), q


@pytest.mark.slow
def test_write_dynamics_files(cars, tmp_path):
    """The stage's files from full cycles of config 1: the table, the CSV, the irregularity."""
    rigid, real, track, params = cars
    rig = dynamics.ride(rigid, track, 1, params, tmp_path / "ride" / "config_1")
    s = dynamics.write_dynamics(tmp_path / "dynamics", {1: rig.path}, real, track, params,
                                ROOT / "models" / "irregularity.toml")
    out = tmp_path / "dynamics"
    assert (out / MARKER).read_text().strip() == "dynamics"
    on_disk = json.loads((out / "summary.json").read_text())
    table = on_disk["configurations"]["config_1"]["table"]
    assert table.keys() == {*dynamics.LOADS, "en13814_utilisation"}
    assert "coaster_mj_version" in on_disk and on_disk["input_hashes"]["irregularity"]
    irr = list(csv.DictReader((out / "irregularity.csv").open()))
    assert irr[0].keys() == {"s_m", "rail", "lateral_m", "vertical_m"} and {r["rail"] for r in irr} == {"left", "right"}
    rows = list(csv.DictReader((out / "amplification.csv").open()))
    assert len(rows) == len(table)
    for r in rows:
        assert float(r["peak_factor"]) == pytest.approx(float(r["realistic_peak"]) / float(r["rigid_peak"]), rel=1e-4)
        assert r["en13814_practice"] == "1.44"
    # the irregular rails raise the peak wheel load above the rigid car's
    assert s.configurations["config_1"]["table"]["running_wheel_load"]["peak_factor"] > 1.0
