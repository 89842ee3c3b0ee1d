"""Operating-case sweeps on Dask: sweep file, design, factors, driver, envelopes.

The sweeps are tiny (tests/fixtures/sweep: 8 cases of 3 s on the short pipeline circuit) so
that one LocalCluster of 2 worker processes serves every driver test in about a minute.
"""

from __future__ import annotations

import json
import os
import signal
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial import ConvexHull
from support.sweeps import assert_same_cases

from coaster_mj.errors import CoasterError
from coaster_mj.pipeline.sweep import run_sweep
from coaster_mj.sweep import case as cs
from coaster_mj.sweep.design import generate_cases
from coaster_mj.sweep.driver import plan
from coaster_mj.sweep.spec import load_sweep

FIX = Path(__file__).parent / "fixtures"
TINY = FIX / "sweep" / "tiny.toml"
STALL = FIX / "sweep" / "stall.toml"
TRACK = FIX / "pipeline_track"
VEHICLE = Path(__file__).parents[1] / "models" / "spinning_car.toml"


def _sweep_file(tmp_path: Path, sweep: str, factors: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(f'[sweep]\ntrack = "{TRACK}"\nvehicle = "{VEHICLE}"\n{sweep}\n[factors]\n{factors}\n')
    return p


# ------------------------------------------------------------------ sweep file and design

@pytest.mark.parametrize("sweep, factors, field", [
    ("", "passenger_mass = [80, -5]", "factors.passenger_mass[1]"),
    ("", 'occupancy = ["1101", "11"]', "factors.occupancy[1]"),
    ("", "wind_speed = 3", "factors.wind_speed: unknown factor"),
    ("", "chain_speed = { min = 3.6, max = 4.4 }", "factors.chain_speed.levels"),
    ("", 'head_wind = { distribution = "normal", mean = 0, std = 5 }', "factors.head_wind.distribution"),
    ('design = "lhs"', "head_wind = { min = 0, max = 15 }", "sweep.samples"),
    ('design = "lhs"\nsamples = 4', "release_angle = { min = 2, max = 1 }", "factors.release_angle.max"),
    ("sample_dt = -1", "passenger_mass = 80", "sweep.sample_dt"),
    ("color = 1", "passenger_mass = 80", "sweep.color"),
])
def test_bad_sweep_file_names_the_field(tmp_path, sweep, factors, field):
    with pytest.raises(CoasterError) as e:
        load_sweep(_sweep_file(tmp_path, sweep, factors))
    assert field in str(e.value) and str(tmp_path) in str(e.value)


def test_factorial_is_every_combination_in_order(tmp_path):
    spec = load_sweep(_sweep_file(tmp_path, "", 'occupancy = ["1111", "1000"]\n'
                                               "chain_speed = { min = 3.6, max = 4.4, levels = 3 }"))
    cases = generate_cases(spec)
    assert [c["case"] for c in cases] == list(range(1, 7))
    assert [(c["factors"]["occupancy"], c["factors"]["chain_speed"]) for c in cases] == [
        ("1111", 3.6), ("1111", 4.0), ("1111", 4.4), ("1000", 3.6), ("1000", 4.0), ("1000", 4.4)]
    assert len(load_sweep(_sweep_file(tmp_path, "", 'occupancy = "all"')).factors[0].values) == 15


def test_latin_hypercube_stratifies_every_factor_and_is_seeded(tmp_path):
    f = ('passenger_mass = { min = 40, max = 110 }\noccupancy = ["1111", "1100"]\n'
         'head_wind = { distribution = "normal", mean = 0, std = 5, min = -15, max = 15 }\nbrake_decel = 2.0')
    spec = load_sweep(_sweep_file(tmp_path, 'design = "lhs"\nsamples = 10\nseed = 7', f))
    cases = generate_cases(spec)
    m = np.array([c["factors"]["passenger_mass"] for c in cases])
    # one case in each of the 10 equal strata of [40, 110] (McKay et al. 1979)
    assert sorted(np.floor((m - 40) / 7).astype(int)) == list(range(10))
    assert sorted(c["factors"]["occupancy"] for c in cases) == ["1100"] * 5 + ["1111"] * 5
    assert all(c["factors"]["brake_decel"] == 2.0 for c in cases)
    assert all(-15 <= c["factors"]["head_wind"] <= 15 for c in cases)
    assert generate_cases(spec) == cases
    other = load_sweep(_sweep_file(tmp_path, 'design = "lhs"\nsamples = 10\nseed = 8', f))
    assert generate_cases(other) != cases


def test_case_key_follows_factors_and_files(tmp_path):
    spec = load_sweep(TINY)
    keys = [t["key"] for t in plan(spec)]
    assert len(set(keys)) == 8 and keys == [t["key"] for t in plan(spec)]
    st, inputs, code = cs.settings(spec), cs.input_hashes(spec), cs.code_hash()
    f = {"occupancy": "1111", "passenger_mass": 80.0}
    k0 = cs.case_key(f, st, inputs, code)
    assert cs.case_key({**f, "passenger_mass": 80.5}, st, inputs, code) != k0
    assert cs.case_key(f, st, {**inputs, "track": "0" * 64}, code) != k0
    assert cs.case_key(f, {**st, "t_end": 4.0}, inputs, code) != k0
    assert cs.case_key(f, {**st, "track": "/elsewhere"}, inputs, code) == k0   # content, not the path


# ------------------------------------------------------------------ factors as physical inputs

def _ride(opts_kw, t_end=2.5):
    from coaster_mj.sim.results import read_timeseries
    from coaster_mj.sim.ride import RideOptions, load_ride_params, run_ride
    from coaster_mj.track import load_track
    from coaster_mj.vehicle.definition import load_vehicle

    veh, track = load_vehicle(VEHICLE), load_track(TRACK)
    params = load_ride_params([VEHICLE.parent])
    with tempfile.TemporaryDirectory() as tmp:
        s = run_ride(veh, track, 1, params, tmp, RideOptions(**opts_kw), t_end=t_end)
        table, _, _ = read_timeseries(Path(tmp) / "timeseries.parquet")
        return s, {c: table[c].to_numpy() for c in table.column_names}, params


@pytest.mark.slow
def test_wind_friction_and_release_angle_act_physically():
    base_s, base, params = _ride({})
    s, r, _ = _ride({"head_wind": 10.0, "rolling_scale": {"running": 1.5, "guide": 1.5, "upstop": 1.5},
                     "spin0": 1.0})
    # still air, explicitly: the same path, the same numbers bit for bit
    _, still, _ = _ride({"wind": (0.0, 0.0, 0.0), "head_wind": 0.0, "rolling_scale": {}, "spin0": 0.0})
    for c in base:
        np.testing.assert_array_equal(still[c], base[c], err_msg=c)
    # chassis drag on the relative air speed v + W (eq. 2.6; C_D, A constant)
    d = params.drag
    fast = r["v"] > 1.0
    expect = 0.5 * d.rho * d.cd_chassis * d.area_chassis * (r["v"] + 10.0) ** 2
    np.testing.assert_allclose(r["drag_chassis"][fast], expect[fast], rtol=0.01)
    assert np.all(r["drag_chassis"][fast] > 3 * base["drag_chassis"][fast])
    # rolling resistance mu1 N^(1/3) N (eq. 2.4): the multiplier scales Frr / N^(4/3) exactly
    # (tanh(v / v_reg) = 1 at these speeds)
    w = "wheel_running_fl_1"
    ok = fast & (r[f"{w}_N"] > 100) & (base[f"{w}_N"] > 100)
    ratio = (r[f"{w}_Frr"][ok] / r[f"{w}_N"][ok] ** (4 / 3)) / (base[f"{w}_Frr"][ok] / base[f"{w}_N"][ok] ** (4 / 3))
    np.testing.assert_allclose(ratio, 1.5, rtol=1e-9)
    # the gondola is held at its release angle on the lift
    assert abs(s["final_gondola_angle_rad"] - 1.0) < 0.01 and abs(base_s["final_gondola_angle_rad"]) < 0.01
    # energy: E(t) - E(0) = sum of the works, with the wind's work included, as in still air
    for x in (base, r):
        work = sum(x[f"W_{k}"] for k in ("rolling", "bearing", "drag", "control"))
        gap = abs((x["E_mech"][-1] - x["E_mech"][0]) - (work[-1] - work[0]))
        assert gap < 1e-3 * abs(x["W_control"][-1])


def test_per_seat_passenger_masses_enter_the_model():
    from coaster_mj.vehicle.definition import load_vehicle

    veh = load_vehicle(VEHICLE)
    v = cs.case_vehicle(veh, {"occupancy": "1010", "mass_seat1": 110.0, "mass_seat3": 40.0})
    assert v.occupied(1) == (1, 3)
    m, _, _ = v.rotating_part(1)
    assert m == pytest.approx(veh.bodies["gondola"].mass + 150.0, abs=1e-9)


# ------------------------------------------------------------------ the driver on Dask



@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The tiny sweep on one worker process (--workers 1)."""
    out = tmp_path_factory.mktemp("serial")
    r = run_sweep(TINY, out, workers=1, progress=False)
    assert (r.n_cases, r.n_run, r.n_ok) == (8, 8, 8)
    return out


@pytest.mark.slow
def test_two_workers_equal_serial(serial, client, tmp_path):
    r = run_sweep(TINY, tmp_path, client=client, progress=False)
    assert r.n_run == 8
    assert_same_cases(serial, tmp_path, 8)
    rows = pq.read_table(tmp_path / "cases.parquet").to_pylist()
    m = {r["case"]: r for r in rows}
    # 1100 at 100 kg: the empty car plus two passengers of 100 kg (per-seat masses in the model)
    case_1100_100 = next(r for r in rows if r["occupancy"] == "1100" and r["passenger_mass"] == 100.0)
    case_1100_80 = next(r for r in rows if r["occupancy"] == "1100" and r["passenger_mass"] == 80.0)
    assert case_1100_100["mass_kg"] - case_1100_80["mass_kg"] == pytest.approx(40.0, abs=1e-9)
    assert np.isnan(m[case_1100_80["case"]]["u_seat3"]) and m[case_1100_80["case"]]["u_seat1"] > 0


@pytest.mark.slow
def test_killed_worker_still_completes_every_case_identically(serial, client, tmp_path):
    killed = []

    def kill_one(row):
        if killed:
            return
        pids = client.run(os.getpid)
        busy = [w for w, keys in client.processing().items() if keys]
        victim = busy[0] if busy else next(iter(pids))
        os.kill(pids[victim], signal.SIGKILL)
        killed.append((victim, bool(busy)))

    r = run_sweep(TINY, tmp_path, client=client, progress=False, on_result=kill_one)
    assert killed and killed[0][1], "no worker was busy when one was killed"
    assert (r.n_ok, r.n_error) == (8, 0)
    assert_same_cases(serial, tmp_path, 8)


@pytest.mark.slow
def test_cases_are_in_flight_a_window_at_a_time(serial, client, tmp_path):
    """The client submits 2 x threads cases (2 workers: 4), one more per result: the scheduler
    never holds a task per case of the sweep (its and the client's memory flat in N)."""
    seen = []

    def count(row):
        seen.append(client.run_on_scheduler(lambda dask_scheduler: sum(
            1 for k in dask_scheduler.tasks if str(k).startswith("coaster-case-"))))

    r = run_sweep(TINY, tmp_path, client=client, progress=False, on_result=count, envelopes=False)
    assert r.n_ok == 8 and len(seen) == 8
    assert max(seen) <= 4 < 8, seen
    assert_same_cases(serial, tmp_path, 8)


@pytest.mark.slow
def test_interrupted_sweep_resumes_only_the_missing_cases(serial, client, tmp_path):
    first = run_sweep(TINY, tmp_path, client=client, progress=False, limit=3)
    assert (first.n_cases, first.n_run) == (3, 3)
    ran = []
    r = run_sweep(TINY, tmp_path, client=client, progress=False, on_result=lambda row: ran.append(row["case"]))
    assert (r.n_run, r.n_skipped) == (5, 3) and sorted(ran) == [4, 5, 6, 7, 8]
    assert_same_cases(serial, tmp_path, 8)
    again = run_sweep(TINY, tmp_path, client=client, progress=False, envelopes=False)
    assert again.n_run == 0


@pytest.mark.slow
def test_stall_on_the_lift_is_a_failed_case_with_its_reason(client, tmp_path):
    r = run_sweep(STALL, tmp_path, client=client, progress=False)
    rows = {x["chain_speed"]: x for x in pq.read_table(tmp_path / "cases.parquet").to_pylist()}
    assert (r.n_ok, r.n_failed) == (1, 1)
    assert rows[0.0]["status"] == "failed" and "lift cannot carry the car" in rows[0.0]["reason"]
    assert rows[4.0]["status"] == "ok" and rows[4.0]["reason"] == ""
    assert "Failed cases" in (tmp_path / "report.html").read_text()


@pytest.mark.slow
def test_envelope_contains_the_four_thesis_configurations(serial):
    """The thesis's configurations 1-4 (80 kg, nominal friction) run the ordinary way
    (configuration numbers of models/spinning_car.toml): their load samples lie inside the
    hulls of the sweep's optimized loadcases (force 3-D, torque 2-D)."""
    from coaster_mj.loads.loadcase_io import read_loadcases
    from coaster_mj.loads.sampling import read_ride, sample_ride
    from coaster_mj.sim.ride import RideOptions, load_ride_params, run_ride
    from coaster_mj.track import load_track
    from coaster_mj.vehicle.definition import load_vehicle

    opt = read_loadcases(serial / "envelope" / "optimized.csv").columns
    conv = read_loadcases(serial / "envelope" / "conventional.csv").columns
    hulls = {}
    for cols in (("F_x", "F_y", "F_z"), ("T_x", "T_y")):
        pts = np.column_stack([opt[c] for c in cols])
        hulls[cols] = (ConvexHull(pts), np.abs(pts).max())
    veh, track = load_vehicle(VEHICLE), load_track(TRACK)
    params = load_ride_params([VEHICLE.parent])
    spec = load_sweep(TINY)
    for config in (1, 2, 3, 4):
        with tempfile.TemporaryDirectory() as tmp:
            run_ride(veh, track, config, params, tmp, RideOptions(), t_end=spec.t_end)
            s = sample_ride(read_ride(Path(tmp) / "timeseries.parquet"), spec.sample_dt, veh.bodies["beam"].mass)
        for cols, (hull, scale) in hulls.items():
            x = np.column_stack([s[c] for c in cols])
            dist = x @ hull.equations[:, :-1].T + hull.equations[:, -1]
            assert dist.max() <= 1e-9 * scale, (config, cols, dist.max())
        for c in ("F_x", "F_z", "T_y"):
            assert conv[c].min() <= s[c].min() + 1e-9 and s[c].max() <= conv[c].max() + 1e-9


@pytest.mark.slow
def test_envelope_loadcases_feed_the_fe_and_governing_rides_rerun_exactly(serial, tmp_path):
    """The envelope files are what ``coaster-mj fem static`` reads (solved here on a coarse
    mesh), and the governing cases rerun as ride results equal their sweep rows bit for bit."""
    import shutil

    from coaster_mj.fem.drivers.static import run_static
    from coaster_mj.loads.sampling import find_timeseries, read_ride
    from coaster_mj.sweep.governing import write_governing_rides

    env = serial / "envelope"
    res = run_static([env / "conventional.csv", env / "optimized.csv"], VEHICLE, mesh_size=0.08)
    lc = json.loads((serial / "envelope.json").read_text())["loadcases"]
    assert res["n_loadcases"] == lc["n_conventional"] + lc["n_optimized"] and res["sigma_vm_max_pa"] > 1e6
    out = tmp_path / "sweep"
    shutil.copytree(serial, out)
    gov = write_governing_rides(plan(load_sweep(TINY)), out)
    rows = {r["case"]: r for r in pq.read_table(out / "cases.parquet").to_pylist()}
    n = gov["max_F_pivot_N"]
    assert rows[n]["max_F_pivot_N"] == max(r["max_F_pivot_N"] for r in rows.values())
    (ts,) = find_timeseries([out / "governing" / f"config_{n}"])
    ride = read_ride(ts)
    c = ride.columns
    assert ride.config == n
    assert float(np.sqrt(c["pivot_Fx"] ** 2 + c["pivot_Fy"] ** 2 + c["pivot_Fz"] ** 2).max()) == rows[n]["max_F_pivot_N"]


@pytest.mark.slow
def test_cli_bad_input_is_one_error_line_and_no_output(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text(f'[sweep]\ntrack = "{FIX / "sweep"}"\nvehicle = "{VEHICLE}"\n[factors]\npassenger_mass = 80\n')
    # an unreachable scheduler (port 1: refused; distributed retries until Dask's connect
    # timeout, set to 2 s here through Dask's own configuration variable)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1]), "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    for args, msg in (([str(bad)], "has no track.csv"), ([str(TINY), "--limit", "0"], "--limit"),
                      ([str(TINY), "--scheduler", "tcp://127.0.0.1:1"], "cannot connect")):
        p = subprocess.run([sys.executable, "-m", "coaster_mj.cli", "sweep", *args, "--out", str(tmp_path / "o")],
                           capture_output=True, text=True, env=env)
        assert p.returncode == 2 and msg in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_worst_seat_and_sensitivity_match_the_case_table(serial):
    """envelope.json against a hand computation from cases.parquet."""
    from scipy.stats import spearmanr

    rows = pq.read_table(serial / "cases.parquet").to_pylist()
    e = json.loads((serial / "envelope.json").read_text())
    for w in e["worst_per_seat"]:
        k = w["seat"]
        occ = [r for r in rows if r["occupancy"][k - 1] == "1"]
        best = max(occ, key=lambda r: r[f"u_seat{k}"])
        assert (w["case"], w["max_utilisation"], w["n_cases"]) == (best["case"], best[f"u_seat{k}"], len(occ))
    sens = {(s["factor"], s["response"]): s for s in e["sensitivity"]}
    F = np.array([r["max_F_pivot_N"] for r in rows])
    m = np.array([r["passenger_mass"] for r in rows])
    s = sens[("passenger_mass", "max_F_pivot_N")]
    assert s["levels"] == [80.0, 100.0]
    assert s["effect"] == pytest.approx(F[m == 100].mean() - F[m == 80].mean(), rel=1e-12)
    assert s["spearman"] == pytest.approx(spearmanr(m, F).statistic, rel=1e-12) and s["spearman"] > 0
    n_pass = np.array([r["occupancy"].count("1") for r in rows])
    assert sens[("occupancy", "max_F_pivot_N")]["spearman"] == pytest.approx(spearmanr(n_pass, F).statistic)
    assert sens[("occupancy", "max_F_pivot_N")]["spearman"] > 0.5     # more passengers, larger pivot force
