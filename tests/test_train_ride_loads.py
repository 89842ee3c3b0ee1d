"""A real train ride: a 2-car train (coaster_mj.sim.train_run, MuJoCo) through the
station and onto the lift of tracks/spinner_train (15 s), each car's loads downstream.

Per car: the §2.8 Newton–Euler balances with the drawbar forces ≤ 1 % RMS,
the loadcases carrying the ride's drawbar force, and the beam FE with its coupling pilot
reproducing the ride's joint reactions (thesis §3.3 reaction check, eq. 3.2–3.3).
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from coaster_mj.fem.drivers.fatigue import run_fatigue
from coaster_mj.fem.drivers.static import run_static
from coaster_mj.fem.drivers.transient import run_transient
from coaster_mj.fem.history import read_histories
from coaster_mj.fem.system import build_system
from coaster_mj.fem.transient import full_transient
from coaster_mj.loads.build import make_loadcases, write_results
from coaster_mj.loads.sampling import read_ride
from coaster_mj.loads.validation import validate_rides
from coaster_mj.sim.options import RideOptions, load_ride_params
from coaster_mj.sim.train_run import run_train_ride
from coaster_mj.track import load_track
from coaster_mj.vehicle.train import load_train

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

ROOT = Path(__file__).parents[1]
T_END = 15.0          # s: the station drive pulls car 1, the drawbar drags car 2 (up to ~4.9 kN), then the lift
NE_CHECKED = ("pivot_Fx", "pivot_Fy", "pivot_Fz", "pivot_Tx", "pivot_Ty", "axles_Fx", "axles_Fy", "axles_Fz",
              "rear_Tx_full")


@pytest.fixture(scope="module")
def train_ride(tmp_path_factory):
    """``ride/car_K/config_1`` of a 2-car train (patterns 1111-1100), laid out as simulate_train
    writes a car's directory (timeseries, bodies, the configuration's summary.json with the car's
    ``coupling_points_m``), on a 15 s segment instead of the full cycle (test time)."""
    root = tmp_path_factory.mktemp("train2")
    (root / "train.toml").write_text(
        f'[train]\nname = "two"\ncar = "{ROOT / "models" / "spinning_car.toml"}"\ncars = 2\npitch = 4.5\n'
        '[occupancy]\npatterns = ["1111-1100"]\n')
    train = load_train(root / "train.toml")
    track = load_track(ROOT / "tracks" / "spinner_train")
    params = load_ride_params([Path(train.car_path).parent])
    cars, _ = run_train_ride(train, track, 1, params, root / "run", RideOptions(dt_out=0.01), t_end=T_END)
    for k, car in enumerate(cars, start=1):
        d = root / "ride" / f"car_{k}" / "config_1"
        d.mkdir(parents=True)
        for f in ("timeseries.parquet", "bodies.parquet"):
            shutil.move(root / "run" / f"car_{k}" / f, d / f)
        (d / "summary.json").write_text(json.dumps({"train": car["train"],
                                                    "coupling_points_m": car["coupling_points_m"]}))
    return train, root / "ride"


def test_transient_and_fatigue_of_a_train_car_with_the_train_file(train_ride, tmp_path):
    """``fem transient`` / ``fem fatigue`` of car 2 given the TRAIN file as the vehicle: the ride's
    vehicle hash (the train's) is accepted, the beam is the car file's with the front coupling
    pilot, and the stage solves exactly the car's load history (the HHT run by hand)."""
    train, ride_dir = train_ride
    car = ride_dir / "car_2"
    h = read_histories(car, 0.25, train.source)[0]                   # hash check on: the train's hash
    assert h.couplings == ("front",)
    np.testing.assert_allclose(h.q[:, h.names.index("Fc_front_x")],
                               np.interp(h.t, *(read_ride(car / "config_1" / "timeseries.parquet").columns[k]
                                                for k in ("t", "coupling_front_Fx"))), rtol=1e-9, atol=1e-6)
    s = run_transient(car, tmp_path / "transient", dt=0.25, methods=("full",), vehicle=train.source,
                      mesh_size=0.12, plots=False, solver="direct")
    _, system = build_system(train.source, 0.12, couplings=("front",))
    assert s["n_dof"] == system.n
    ref = full_transient(system, h.t, h.q)
    assert s["configurations"]["config_1"]["sigma_vm_max_pa"] == pytest.approx(ref.sigma_vm_max.max(), rel=1e-9)
    f = run_fatigue(tmp_path / "transient", tmp_path / "fatigue", ride_dir=car, vehicle=train.source, mesh_size=0.12)
    margin = f["configurations"]["config_1"]["fatigue_margin"]
    assert margin["range_hotspot"]["max_range_pa"] > 0 and margin["transient_hotspot_node"] == \
        s["configurations"]["config_1"]["hotspot_node"]


def test_newton_euler_per_car_with_the_coupling_forces(train_ride):
    train, ride_dir = train_ride
    for k in (1, 2):
        ride = read_ride(ride_dir / f"car_{k}" / "config_1" / "timeseries.parquet")
        assert ride.couplings == (("rear",) if k == 1 else ("front",))
        f_cpl = np.column_stack([ride.columns[f"coupling_{ride.couplings[0]}_F{a}"] for a in "xyz"])
        assert np.abs(f_cpl[:, 0]).max() > 3000.0                   # the drawbar carries kN
        table = validate_rides([ride], train.car_vehicle(k))["1"]
        for q in NE_CHECKED:
            assert table[q]["rms_error_pct"] <= 1.0, (k, q, table[q]["rms_error_pct"])
        # T_y at the rear revolute joint is ~0 by the joint (RMS 0.02-3 N·m against terms of kN·m):
        # its balance is held in N·m, not in % of a vanishing signal
        m, c = table["_series"]["rear_Ty_full"]
        assert np.sqrt(np.mean((m - c) ** 2)) <= 1.0, k
        # without the drawbar force the car's balances fail: the coupling terms are what close them
        ride.columns = {n: v for n, v in ride.columns.items() if not n.startswith("coupling_")}
        bare = validate_rides([ride], train.car_vehicle(k))["1"]
        assert bare["axles_Fx"]["rms_error_pct"] > 10.0
        m, c = bare["_series"]["rear_Ty_full"]
        assert np.sqrt(np.mean((m - c) ** 2)) > 5.0, k


def test_loadcases_and_beam_fe_per_car_reproduce_the_ride_reactions(train_ride, tmp_path):
    """Each car's loadcases carry its drawbar force; the beam FE with the coupling pilot balances
    them so that its support reactions are the ride's joint reactions (average RPD of eq. 3.3
    ≤ 1 % for every constrained component); without the coupling force it is not."""
    train, ride_dir = train_ride
    for k in (1, 2):
        vehicle = train.car_vehicle(k)
        res = make_loadcases([ride_dir / f"car_{k}"], 0.25, beam_mass=vehicle.bodies["beam"].mass)
        ride = res.rides[0]
        c = ride.couplings[0]
        t = ride.columns["t"]
        for a in "xyz":       # the samples are the ride's drawbar force at the sample times
            want = np.interp(res.samples["t"], t, ride.columns[f"coupling_{c}_F{a}"])
            np.testing.assert_allclose(res.samples[f"Fc_{c}_{a}"], want, rtol=1e-9, atol=1e-6)
        out = tmp_path / f"car_{k}"
        out.mkdir()
        summary = write_results(res, out, plots=False, vehicle=vehicle)
        assert summary["couplings"]["points_m"][c] == train.couplings(k)[c]
        static = run_static([out / "optimized.csv"], train.source, mesh_size=0.08)     # the train file: its car's beam
        checks = static["sets"]["optimized"]["reaction_check"]
        for name, chk in checks.items():
            if chk["avg_rpd_gt5"] is not None:
                assert chk["avg_rpd_gt5"] <= 0.01, (k, name, chk["avg_rpd_gt5"])
        assert checks["rear_Fx"]["avg_rpd_gt5"] is not None
        # the same loadcases without the drawbar force: the x load path no longer closes
        bare = out / "bare.csv"
        text = (out / "optimized.csv").read_text().splitlines()
        cols = text[4].split(",")
        keep = [i for i, n in enumerate(cols) if not n.startswith("Fc_")]
        bare.write_text("\n".join(text[:4] + [",".join(line.split(",")[i] for i in keep) for line in text[4:]]) + "\n")
        wrong = run_static([bare], ROOT / "models" / "spinning_car.toml", mesh_size=0.08)
        assert wrong["sets"]["optimized"]["reaction_check"]["rear_Fx"]["avg_rpd_gt5"] > 0.05
