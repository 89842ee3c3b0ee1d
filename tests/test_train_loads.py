"""The loads stage of a train car: coupling forces in the samples, loadcases, exports and
the §2.8 Newton–Euler validation.

The rides are the real MuJoCo ride segment of tests/fixtures/loads_real_ride (single car,
configuration 2) with coupling columns of the train contract added:
``coupling_<c>_F*`` (force ON the beam at the coupling point, beam frame) and the car's
summary.json ``coupling_points_m``.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.loads import apdl, ccx_steps
from coaster_mj.loads.build import make_loadcases, to_thesis, write_results
from coaster_mj.loads.loadcase_io import read_loadcases
from coaster_mj.loads.sampling import read_ride
from coaster_mj.loads.validation import coupling_points, validate_rides
from coaster_mj.vehicle.definition import load_vehicle

FIX = Path(__file__).parent / "fixtures" / "loads_real_ride"
#: the beam's end-face centres in the vehicle frame (x_fe = x_v + 1.29375, beam length 3.58 m)
END_POINTS = {"front": [2.28625, 0.0, 0.30], "rear": [-1.29375, 0.0, 0.30]}


def known_force(t: np.ndarray) -> dict[str, np.ndarray]:
    """A drawbar-like force history [N]: mostly axial, varying over the segment."""
    return {"coupling_front_Fx": -3000.0 - 1000.0 * np.sin(0.7 * t), "coupling_front_Fy": 200.0 * np.cos(t),
            "coupling_front_Fz": 50.0 * np.sin(2.0 * t),
            "coupling_rear_Fx": 2500.0 + 800.0 * np.cos(0.4 * t), "coupling_rear_Fy": -150.0 * np.sin(1.3 * t),
            "coupling_rear_Fz": -40.0 + 10.0 * t}


def car_ride(root: Path, columns=known_force, points=END_POINTS, relabel_front: bool = False,
             where: str = "config") -> Path:
    """The fixture ride as a train car's ride directory ``root`` (config_2 + summary.json).

    ``where`` the coupling points are written: "config" (``config_2/summary.json``, as
    coaster_mj.sim.train_run writes them), "car" (``summary.json``, ``configurations.config_2``)
    or "top" (``summary.json`` top level).
    ``columns(t)`` -> the coupling columns to add. ``relabel_front``: the front joint's force is
    moved into a front coupling force (front_F* set to zero), the same physics under another name.
    """
    shutil.rmtree(root, ignore_errors=True)
    (root / "config_2").mkdir(parents=True)
    shutil.copy(FIX / "config_2" / "bodies.parquet", root / "config_2")
    src = FIX / "config_2" / "timeseries.parquet"
    tab = pq.read_table(src)
    t = tab.column("t").to_numpy()
    add = columns(t) if columns else {}
    if relabel_front:
        add = {f"coupling_front_F{a}": tab.column(f"front_F{a}").to_numpy() for a in "xyz"}
        for a in "xyz":
            i = tab.column_names.index(f"front_F{a}")
            tab = tab.set_column(i, f"front_F{a}", pa.array(np.zeros(t.size)))
    for k, v in add.items():
        tab = tab.append_column(k, pa.array(np.asarray(v, float)))
    pq.write_table(tab.replace_schema_metadata(pq.read_schema(src).metadata), root / "config_2" / "timeseries.parquet")
    if points is not None:
        entry = {"train": {"car": 2, "n_cars": 3}, "coupling_points_m": points}
        if where == "config":
            (root / "config_2" / "summary.json").write_text(json.dumps(entry))
        else:
            top = {"configurations": {"config_2": entry}} if where == "car" else entry
            (root / "summary.json").write_text(json.dumps(top))
    return root


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(FIX / "vehicle.toml")


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    return car_ride(tmp_path_factory.mktemp("train_car") / "car_2")


def test_samples_carry_exactly_the_coupling_force(car, vehicle):
    m_b = vehicle.bodies["beam"].mass
    res = make_loadcases([car], 0.25, beam_mass=m_b)
    base = make_loadcases([FIX], 0.25, beam_mass=m_b)
    s = res.samples
    assert res.rides[0].couplings == ("front", "rear")
    want = known_force(s["t"])
    for c in ("front", "rear"):
        for a in "xyz":
            np.testing.assert_allclose(s[f"Fc_{c}_{a}"], want[f"coupling_{c}_F{a}"], rtol=1e-12, atol=1e-9)
    # every other sample column is that of the single car, bit for bit
    assert set(s) - set(base.samples) == {f"Fc_{c}_{a}" for c in ("front", "rear") for a in "xyz"}
    for k, v in base.samples.items():
        np.testing.assert_array_equal(s[k], v, err_msg=k)
    np.testing.assert_array_equal(res.conventional["F_x"], base.conventional["F_x"])


def test_loadcase_sets_carry_the_coupling_force(car, vehicle):
    res = make_loadcases([car], 0.25, beam_mass=vehicle.bodies["beam"].mass)
    s, conv, opt = res.samples, res.conventional, res.optimized
    assert conv["id"].size == 12
    for k in [f"Fc_{c}_{a}" for c in ("front", "rear") for a in "xyz"]:
        # conventional corners: the coupling component's extreme on the side tied to the pivot force
        assert set(np.unique(conv[k])) == {s[k].min(), s[k].max()}, k
        # optimized: each loadcase is a sample with its own coupling force
        idx = opt["sample_id"].astype(int) - 1
        np.testing.assert_array_equal(opt[k], s[k][idx])
    # the samples on each coupling force cloud's hull are loadcases (deduplicated by value)
    for c in ("coupling_front", "coupling_rear"):
        assert res.boundary[c].size >= 4
        assert set(res.boundary[c]) <= set(res.boundary["union"]) | set(np.flatnonzero(
            np.isin(s["id"], opt["sample_id"])))
    base = make_loadcases([FIX], 0.25, beam_mass=vehicle.bodies["beam"].mass)
    assert opt["id"].size >= base.optimized["id"].size


def test_files_carry_the_coupling_force(car, vehicle, tmp_path):
    res = make_loadcases([car], 0.25, beam_mass=vehicle.bodies["beam"].mass)
    summary = write_results(res, tmp_path, plots=False, vehicle=vehicle)
    cpl = summary["couplings"]
    assert cpl["couplings"] == ["front", "rear"] and cpl["points_m"] == END_POINTS
    assert cpl["samples"]["Fc_front_x"]["min"] == pytest.approx(res.samples["Fc_front_x"].min())
    for name, table in (("conventional", res.conventional), ("optimized", res.optimized)):
        for frame in ("", "_thesis"):
            back = read_loadcases(tmp_path / f"{name}{frame}.csv").columns      # read back in the vehicle frame
            for k in [f"Fc_{c}_{a}" for c in ("front", "rear") for a in "xyz"]:
                np.testing.assert_allclose(back[k], table[k], rtol=1e-15, err_msg=f"{name}{frame} {k}")
        steps = ccx_steps.parse_ccx_steps(tmp_path / f"{name}_steps.inp")
        mac = apdl.parse_apdl(tmp_path / f"{name}.mac")
        th = to_thesis(table)
        for i, lc in enumerate(table["id"].astype(int)):
            for k in [f"Fc_{c}_{a}" for c in ("front", "rear") for a in "xyz"]:
                assert steps[i][k] == pytest.approx(table[k][i], rel=1e-9, abs=1e-6)
                assert mac[lc][k] == pytest.approx(th[k][i], rel=1e-9, abs=1e-6)   # thesis frame
    text = (tmp_path / "optimized.mac").read_text()
    # coupling pilots at the end-face centres (App. L frame: x_a = x_v + 1.29375)
    assert "N,200003,3.58,0.13275,0.13425" in text and "N,200004,0,0.13275,0.13425" in text


def test_single_car_files_have_no_coupling(vehicle, tmp_path):
    res = make_loadcases([FIX], 0.25, beam_mass=vehicle.bodies["beam"].mass)
    summary = write_results(res, tmp_path, plots=False, vehicle=vehicle)
    assert "couplings" not in summary
    assert "Fc_" not in (tmp_path / "optimized.csv").read_text()
    assert "COUPLING" not in (tmp_path / "optimized_steps.inp").read_text()
    assert "200003" not in (tmp_path / "optimized.mac").read_text()


def test_incomplete_coupling_columns_are_refused(tmp_path):
    root = car_ride(tmp_path / "car", columns=lambda t: {"coupling_rear_Fx": np.ones(t.size)})
    with pytest.raises(CoasterError, match="coupling_rear_Fy"):
        read_ride(root / "config_2" / "timeseries.parquet")


def test_newton_euler_includes_the_coupling_force_and_its_moment(vehicle, tmp_path):
    """The front joint's force renamed a front coupling force applied at the front joint's anchor:
    the §2.8 balances (eq. 2.12, rear moment balance) must come out exactly as for the ride as
    simulated; leaving the coupling force out, or applying it at another point, must fail them."""
    ref = validate_rides([read_ride(FIX / "config_2" / "timeseries.parquet")], vehicle)["2"]
    anchor = list(vehicle.joints["front"].anchor)
    root = car_ride(tmp_path / "car", columns=None, points={"front": anchor, "rear": None}, relabel_front=True)
    ride = read_ride(root / "config_2" / "timeseries.parquet")
    assert ride.couplings == ("front",)
    got = validate_rides([ride], vehicle)["2"]
    for q in ("axles_Fx", "axles_Fy", "axles_Fz", "rear_Tx_full", "rear_Ty_full"):
        assert got[q]["rms_error_pct"] <= 1.0, q
        # the balance's residual (measured - calculated) is that of the simulated ride to round-off
        (m, c), (m0, c0) = got["_series"][q], ref["_series"][q]
        np.testing.assert_allclose(m - c, m0 - c0, rtol=1e-9, atol=1e-6 * np.abs(m0).max(), err_msg=q)
    # the same force at the beam's front end face: its moment about the rear joint is wrong
    root2 = car_ride(tmp_path / "car2", columns=None, points={"front": END_POINTS["front"]}, relabel_front=True)
    off = validate_rides([read_ride(root2 / "config_2" / "timeseries.parquet")], vehicle)["2"]
    assert off["rear_Ty_full"]["rms_error_pct"] > 5.0
    # without the coupling force in the balance, eq. 2.12 misses the whole front axle load
    ride.columns = {k: v for k, v in ride.columns.items() if not k.startswith("coupling_")}
    none = validate_rides([ride], vehicle)["2"]
    assert none["axles_Fz"]["rms_error_pct"] > 20.0


def test_coupling_points_are_required_for_the_validation(vehicle, tmp_path):
    root = car_ride(tmp_path / "car", points=None)
    ride = read_ride(root / "config_2" / "timeseries.parquet")
    with pytest.raises(CoasterError, match="coupling_points_m"):
        validate_rides([ride], vehicle)
    root = car_ride(tmp_path / "car3", points={"front": [1.0, 2.0], "rear": END_POINTS["rear"]})
    with pytest.raises(CoasterError, match=r"coupling_points_m\.front"):
        validate_rides([read_ride(root / "config_2" / "timeseries.parquet")], vehicle)
    # the car's summary.json: per configuration or at its top level
    for where in ("car", "top"):
        root = car_ride(tmp_path / f"car_{where}", points=END_POINTS, where=where)
        pts = coupling_points(read_ride(root / "config_2" / "timeseries.parquet"))
        np.testing.assert_array_equal(pts["coupling_front"], END_POINTS["front"])
