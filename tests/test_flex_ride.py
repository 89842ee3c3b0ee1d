"""The flexible chassis beam in the ride (coaster_mj.sim.flex_ride): the vehicle file's switch
and its bad input, the coupled ride's checks against the full FE (static, frequencies as the
beam sits in the MuJoCo model), its rigid limit, a train's cars, the ride-side stresses."""

from pathlib import Path

import numpy as np
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.fem.flex_compare import (
    FlexibleSummary,
    compare_config,
    comparison_table,
    run_train_comparison,
)
from coaster_mj.fem.flex_stress import ride_stress
from coaster_mj.fem.reduction import craig_bampton, vehicle_reduced_beam
from coaster_mj.fem.system import build_system
from coaster_mj.pipeline.graph import Context, Settings
from coaster_mj.pipeline.graphs.car import run_flexible
from coaster_mj.sim import flex_ride
from coaster_mj.sim.configs import simulate_configs
from coaster_mj.sim.options import RideOptions, load_ride_params
from coaster_mj.sim.train_run import run_train_ride, simulate_train
from coaster_mj.track import load_track
from coaster_mj.vehicle.definition import load_vehicle
from coaster_mj.vehicle.reduced_beam import save_reduced
from coaster_mj.vehicle.train import load_train

ROOT = Path(__file__).resolve().parents[1]
FLEX = ROOT / "models" / "spinning_car_flexible.toml"
MESH = 0.1          # a coarse beam: the checks compare the coupled ride with the same FE
CUTOFF = 1000.0


@pytest.fixture(scope="module")
def fe():
    model, system = build_system(FLEX, mesh_size=MESH)
    zeta = load_vehicle(FLEX).beam_model.damping_ratio
    return model, craig_bampton(model, CUTOFF, damping_ratio=zeta, source_key=system.key())


def _variant(tmp_path, old: str, new: str) -> Path:
    text = FLEX.read_text()
    assert old in text
    p = tmp_path / "car.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def _two_car_train(tmp_path) -> Path:
    """The shipped train file cut to 2 cars of ``tmp_path``/car.toml, with the ride parameter
    files beside it; returns the train file."""
    text = (ROOT / "models" / "spinning_train.toml").read_text()
    train_file = tmp_path / "train.toml"
    train_file.write_text(text.replace('car = "spinning_car.toml"', 'car = "car.toml"').replace("cars = 4", "cars = 2")
                          .replace('"1111-1111-1111-1111", "1100-0000-1111-1000"', '"1111-1111", "1100-1000"'))
    for name in ("friction.toml", "drag.toml", "control.toml"):
        (tmp_path / name).write_text((ROOT / "models" / name).read_text())
    return train_file


# --------------------------------------------------------------------------- the vehicle file
def test_vehicle_file_chooses_the_beam():
    rigid = load_vehicle(ROOT / "models" / "spinning_car.toml")
    flex = load_vehicle(FLEX)
    assert rigid.beam_model.model == "rigid" and not rigid.beam_model.flexible
    assert flex.beam_model.flexible
    assert flex.beam_model.cutoff_hz == 2000.0 and flex.beam_model.mesh_size == 0.07
    assert flex.beam_model.damping_ratio == pytest.approx(0.02 / (2 * np.pi), rel=1e-5)   # EN 1991-1-4 F.2


@pytest.mark.parametrize("old, new, what", [
    ("damping_ratio = 0.0031831", "damping_ratio = 0.0", "flexible_beam.damping_ratio"),
    ("damping_ratio = 0.0031831", "damping_ratio = -0.01", "flexible_beam.damping_ratio"),
    ("cutoff_hz = 2000.0", "cutoff_hz = 0.0", "flexible_beam.cutoff_hz"),
    ('beam = "flexible"', 'beam = "rigid"', "flexible_beam"),
    ('beam = "flexible"', 'beam = "elastic"', "vehicle.beam"),
    ("mesh_size = 0.07", "mesh_sise = 0.07", "flexible_beam"),
])
def test_bad_flexible_input_is_one_clear_line(tmp_path, old, new, what):
    with pytest.raises(CoasterError) as e:
        load_vehicle(_variant(tmp_path, old, new))
    msg = str(e.value)
    assert what in msg and "\n" not in msg and str(tmp_path / "car.toml") in msg


def test_a_pilot_that_is_no_interface_node_is_refused(fe):
    model, _ = fe
    rb = craig_bampton(model, CUTOFF, pilots=("rear", "front"))       # the pivot left out
    with pytest.raises(CoasterError, match="'pivot' is not an interface node"):
        flex_ride.check_reduced(rb, None, "car.toml")


def test_a_cutoff_below_the_first_mode_is_refused(fe):
    model, _ = fe
    with pytest.raises(CoasterError, match="below the first fixed-interface mode"):
        craig_bampton(model, 50.0)


def test_the_reduced_beam_must_match_the_vehicle_file(fe):
    _, rb = fe
    with pytest.raises(CoasterError, match="cutoff_hz = 2000 Hz, the reduced beam's is 1000 Hz"):
        flex_ride.check_reduced(rb, load_vehicle(FLEX).beam_model, "car.toml")


def test_a_flexible_vehicle_without_its_reduced_beam_is_refused():
    with pytest.raises(CoasterError, match="needs its reduced beam"):
        flex_ride.reduced_beam_of(load_vehicle(FLEX))


def test_ride_stress_recovers_the_fe_stress(fe):
    """The ride-side recovery is the reduced beam's stress matrix applied to the coordinates:
    a pivot load's static solution gives the FE's nodal stresses (hand: sigma = S x)."""
    model, rb = fe
    K, _, keep = rb.constrained()
    f = np.zeros(rb.n)
    f[rb.pilot_index("pivot")[2]] = -1.0e4
    x = np.zeros(rb.n)
    x[keep] = np.linalg.solve(K, f[keep])
    r = ride_stress(rb, np.array([0.0, 1.0]), np.vstack([x, 2 * x]))
    assert r.vm_max[1] == pytest.approx(2 * r.vm_max[0], rel=1e-9)      # linear in x
    s_fe = rb.stress_of(x)[r.hot_node]
    assert r.hot_sigma[0] == pytest.approx(s_fe, rel=1e-9, abs=1e-6)
    assert 1e6 < r.sigma_max < 1e9                                       # MPa for 10 kN: not zero


# --------------------------------------------------------------------------- the coupled ride
@pytest.mark.slow
def test_standing_car_deflects_as_the_fe(fe, tmp_path):
    """Gravity only, the car standing on the level station: the coupled ride's pilot deflections
    (mean over the last second) equal the full FE's static solution for the same loads."""
    from scripts.studies.flexible_beam import static_in_ride

    model, rb = fe
    r = static_in_ride(model, rb, tmp_path)
    assert r["ride_static_deflection_err_pct"] < 2.0
    assert -0.2 < r["fe_pivot_uz_mm"] < -0.01                 # the gondola's weight bends it down


@pytest.mark.slow
def test_the_beam_in_mujoco_rings_at_the_fe_frequencies(fe, tmp_path):
    from scripts.studies.flexible_beam import modal_in_ride

    model, rb = fe
    r = modal_in_ride(model, rb, tmp_path, max_hz=200.0)
    assert r["ride_modal_n_compared"] >= 3
    assert r["ride_modal_err_pct_max"] < 1.0
    # the carried gondola lowers the beam's first mode far below the bare beam's (106 Hz)
    assert r["ring_hz"][0] < 60.0


@pytest.mark.slow
def test_rigid_limit_and_elastic_output(fe, tmp_path):
    """Stiffness x 1e4: the ride is the rigid ride (5 s: the launch out of the station)."""
    from scripts.studies.flexible_beam import rigid_limit

    _, rb = fe
    r = rigid_limit(rb, tmp_path, t_end=5.0)
    assert r["rigid_limit_pivot_rms_pct"] < 0.5
    assert r["rigid_limit_speed_pct"] < 0.1
    t, x, u, pl = flex_ride.read_elastic(tmp_path / "flex", rb)
    assert len(t) == 500 and np.all(np.diff(t) > 0)
    piv = rb.pilot_index("pivot")
    assert 1e-5 < np.abs(x[:, piv[2]]).max() < 1e-3           # a tenth of a millimetre
    assert np.all(x[:, rb.pilot_index("rear")[:3]] == 0.0)    # the frame's supports
    # the pilot load on the beam: the joint's, less the carried gondola's elastic inertia
    assert np.sqrt(np.mean((pl["pivot_Fz"] - u[:, 2]) ** 2)) < 0.2 * np.sqrt(np.mean(u[:, 2] ** 2))


@pytest.mark.slow
def test_every_car_of_a_train_carries_its_beam(tmp_path):
    """A train of flexible cars: each car's beam its own reduced beam (the lead car's with its
    rear coupling pilot, the last car's with its front one), each deflecting."""
    car = _variant(tmp_path, "mesh_size = 0.07", f"mesh_size = {MESH}")
    car.write_text(car.read_text().replace("cutoff_hz = 2000.0", f"cutoff_hz = {CUTOFF}"))
    train_file = _two_car_train(tmp_path)
    train = load_train(train_file)
    beams = {}

    def reduced(couplings):
        beams[couplings] = vehicle_reduced_beam(car, couplings)
        return beams[couplings]

    out = tmp_path / "ride"
    run_train_ride(train, load_track(ROOT / "tracks" / "spinner_train"), 1, load_ride_params([tmp_path]), out,
                   RideOptions(reduced_beam=reduced), t_end=1.0)
    assert set(beams) == {("rear",), ("front",)}
    for k, cpl in ((1, ("rear",)), (2, ("front",))):
        rb = beams[cpl]
        assert f"coupling_{cpl[0]}" in rb.interface
        t, x, u, _ = flex_ride.read_elastic(out / f"car_{k}", rb)
        assert len(t) == 100
        assert 1e-5 < np.abs(x[:, rb.pilot_index("pivot")[2]]).max() < 1e-3
        col = 18 if cpl == ("front",) else 21           # the drawbar force drives the coupling pilot
        assert np.abs(u[:, col:col + 3]).max() > 0.0


# --------------------------------------------------------------------------- the comparison stage
def test_the_comparison_stage_is_opt_in(tmp_path):
    ctx = Context(ROOT / "tracks" / "spinner", ROOT / "models" / "spinning_car.toml", tmp_path, Settings(), tmp_path)
    run_flexible(ctx)
    s = FlexibleSummary.read(tmp_path)
    assert not s.written and "--flexible" in s.reason


@pytest.mark.slow
def test_rigid_against_coupled_comparison(fe, tmp_path):
    """20 s of configuration 1 (the launch and the lift): the rigid ride's loads through the
    one-way transient on the same reduced beam, against the coupled ride's."""
    from scripts.studies.flexible_beam import FLEX_VEHICLE, RIGID_VEHICLE, ride

    _, rb = fe
    ride(RIGID_VEHICLE, tmp_path / "rigid", t_end=20.0)
    ride(FLEX_VEHICLE, tmp_path / "flex", rb, t_end=20.0)
    c = compare_config(tmp_path / "rigid", tmp_path / "flex", rb, RIGID_VEHICLE)
    piv = c["loads"]["pivot"]
    # the gondola's weight and the launch: the same mean loads, within a few per cent
    assert abs(piv["rms_diff_pct"]) < 2.0 and 5e3 < piv["rigid"]["rms_n"] < 2e4
    s = c["sigma_vm_max_mpa"]
    assert 0.5 < s["rigid_one_way"] / s["coupled"] < 2.0 and s["coupled"] > 0.5
    assert c["deflection_max_mm"]["coupled"] > 0.0 and c["rows"] == 2000
    assert c["rigid_body_assumption"]["largest_diff_pct"] >= 0.0
    assert "config_1" in comparison_table({"config_1": c})


def test_simulate_refuses_a_flexible_vehicle_without_its_reduced_beam(tmp_path):
    with pytest.raises(CoasterError, match="needs its reduced beam"):
        simulate_configs(ROOT / "tracks" / "spinner", FLEX, [1], tmp_path / "ride", progress=False)


@pytest.mark.slow
def test_simulate_rides_a_flexible_vehicle(fe, tmp_path):
    """The ride command's library (the pipeline's ride stage) with a flexible vehicle: the full
    cycle, its elastic coordinates beside the timeseries at the same rows."""
    _, rb = fe
    s = simulate_configs(ROOT / "tracks" / "spinner", FLEX, [1], tmp_path / "ride", progress=False, reduced_beam=rb)
    assert s.completed_all
    d = tmp_path / "ride" / "config_1"
    t, x, _, _ = flex_ride.read_elastic(d, rb)
    assert len(t) == s.configurations["config_1"].rows
    assert 1e-5 < np.abs(x[:, rb.pilot_index("pivot")[2]]).max() < 1e-3


def test_the_vehicle_file_may_name_its_reduced_beam(fe, tmp_path):
    _, rb = fe
    save_reduced(tmp_path / "rb.npz", rb)
    car = _variant(tmp_path, "cutoff_hz = 2000.0", f"cutoff_hz = {CUTOFF}")
    car.write_text(car.read_text().replace("mesh_size = 0.07", 'mesh_size = 0.1\nreduced_beam = "rb.npz"'))
    got = flex_ride.reduced_beam_of(load_vehicle(car))
    assert got.key() == rb.key()
    car.write_text(car.read_text().replace("damping_ratio = 0.0031831", "damping_ratio = 0.01"))
    with pytest.raises(CoasterError, match="damping_ratio = 0.01, the reduced beam's is 0.00318"):
        flex_ride.reduced_beam_of(load_vehicle(car))


@pytest.mark.slow
def test_the_train_comparison_covers_every_car(tmp_path):
    """A 2-car train (mesh 0.1 m, 1000 Hz) on the short fixture circuit: the rigid train ride
    against the coupled one, a row per car of the configuration, each car's beam with its own
    couplings."""
    variant = _variant(tmp_path, "mesh_size = 0.07", f"mesh_size = {MESH}")
    variant.write_text(variant.read_text().replace("cutoff_hz = 2000.0", f"cutoff_hz = {CUTOFF}"))
    variant = variant.rename(tmp_path / "spinning_car_flexible.toml")
    (tmp_path / "car.toml").write_text((ROOT / "models" / "spinning_car.toml").read_text())    # the rigid car
    train_file = _two_car_train(tmp_path)
    track = Path(__file__).parent / "fixtures" / "pipeline_track"     # a whole cycle in 40 s of ride
    simulate_train(track, train_file, [1], tmp_path / "ride", progress=False)
    s = run_train_comparison(tmp_path / "ride", tmp_path / "flexible", train_file, track, [1], variant=variant)
    assert set(s["configurations"]) == {"config_1/car_1", "config_1/car_2"}
    for c in s["configurations"].values():
        assert abs(c["loads"]["pivot"]["rms_diff_pct"]) < 5.0
        assert c["sigma_vm_max_mpa"]["coupled"] > 0.5
    assert "config_1/car_2" in (tmp_path / "flexible" / "comparison.md").read_text()
