"""The beam FE of a train car: coupling pilot nodes at the end-face centres, loaded with the
drawbar force, in the static solve (hand statics, CalculiX peer), the static driver, the
transient and the fatigue stage. Coarse mesh (0.08 m) throughout: the checks are of load paths,
which do not depend on the mesh.
"""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from support.tolerances import residual_atol

from coaster_mj.errors import CoasterError
from coaster_mj.fem import ccx
from coaster_mj.fem.beam_model import LOAD_PARAMS, build_beam_model, load_params, loads_matrix
from coaster_mj.fem.drivers.static import run_static
from coaster_mj.fem.history import read_histories
from coaster_mj.fem.static import solve_static
from coaster_mj.fem.system import beam_system, build_system
from coaster_mj.fem.transient import full_transient
from coaster_mj.loads.loadcase_io import LoadcaseSet, read_loadcases, write_loadcases

sys.path.insert(0, str(Path(__file__).parent))
from test_train_loads import FIX, car_ride  # noqa: E402  (the train-car ride of the loads tests)

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

ROOT = Path(__file__).parents[1]
VEHICLE = ROOT / "models" / "spinning_car.toml"
H = 0.08
REAR, FRONT = np.array([0.40695, -0.13425, 0.13275]), np.array([2.74095, -0.13425, 0.1395])   # FE frame


@pytest.fixture(scope="module")
def model():
    return build_beam_model(VEHICLE, mesh_size=H, couplings=("front", "rear"))


def statics_by_hand(force: np.ndarray, point: np.ndarray) -> dict[str, np.ndarray]:
    """Reactions of the statically determinate supports (thesis §3.2-3.6) to a force at ``point``:
    front pilot u_y, u_z held; rear pilot u_x, u_y, u_z and the roll rotation held. Moment
    balance about the rear joint q with the front lever d = p_front - q (d_y = 0)."""
    d = FRONT - REAR
    mc = np.cross(point - REAR, force)
    rf_z = mc[1] / d[0]                               # y moment: -d_x R_fz + M_y = 0
    rf_y = -mc[2] / d[0]                              # z moment:  d_x R_fy + M_z = 0
    m_rx = d[2] * rf_y - mc[0] - d[1] * rf_z          # x moment: d_y R_fz - d_z R_fy + M_rx + M_x = 0
    return {"front": np.array([0.0, rf_y, rf_z, 0, 0, 0]),
            "rear": np.array([-force[0], -force[1] - rf_y, -force[2] - rf_z, m_rx, 0, 0])}


def test_coupling_pilots_sit_at_the_end_face_centres(model):
    names = {p.name: p for p in model.pilots}
    np.testing.assert_allclose(names["coupling_front"].point, [3.58, -0.13425, 0.13275])
    np.testing.assert_allclose(names["coupling_rear"].point, [0.0, -0.13425, 0.13275])
    for c, x in (("coupling_front", 3.58), ("coupling_rear", 0.0)):
        nodes = model.mesh.nodes[names[c].nodes]
        assert np.all(np.abs(nodes[:, 0] - x) < 1e-12) and names[c].fixed == ()
        # the whole end face: its four corners are coupled
        assert np.ptp(nodes[:, 1]) == pytest.approx(0.2685) and np.ptp(nodes[:, 2]) == pytest.approx(0.2655)
    assert model.load_names == load_params(("front", "rear"))
    assert model.B.shape[1] == len(LOAD_PARAMS) + 6


@pytest.mark.parametrize("coupling", ["front", "rear"])
def test_coupling_force_alone_is_balanced_by_the_supports_as_by_hand(model, coupling):
    force = np.array([-20e3, 1500.0, -800.0]) * (1 if coupling == "front" else -1)
    L = loads_matrix({f"Fc_{coupling}_{a}": [f] for a, f in zip("xyz", force, strict=True)}, model.couplings)
    res = solve_static(model, L)
    want = statics_by_hand(force, model.pilot(f"coupling_{coupling}").point)
    for p in ("front", "rear"):
        np.testing.assert_allclose(res.reactions[p][:, 0], want[p], rtol=1e-7, atol=1e-6 * 20e3, err_msg=p)
    total = sum(R[:3, 0] for R in res.reactions.values())
    # equal and opposite to the applied force, exactly but for the residual of the solve, sqrt(n)
    # eps |K| |q| (backward stability; the threaded PARDISO leaves ~3e-8 N of it here)
    atol = residual_atol(model.Kff, res.Q[model.free])
    assert atol < 1e-6 * np.abs(force).min()                      # still resolves every component
    np.testing.assert_allclose(total, -force, rtol=0, atol=atol)
    assert res.disp_max[0] > 1e-6 and np.isfinite(res.sigma_vm_max[0])


def test_a_coupling_force_without_a_coupling_pilot_is_refused():
    single = build_beam_model(VEHICLE, mesh_size=H)
    assert single.couplings == () and single.B.shape[1] == len(LOAD_PARAMS)
    with pytest.raises(CoasterError, match="coupling pilot"):
        loads_matrix({"F_x": [1.0], "Fc_rear_x": [1.0]}, single.couplings)
    assert loads_matrix({"F_x": [1.0]}).shape == (len(LOAD_PARAMS), 1)      # a single car: 26 rows as before
    with pytest.raises(CoasterError, match="rows"):
        solve_static(single, loads_matrix({"Fc_rear_x": [1.0]}))


@pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX 'ccx' not installed (apt-get install calculix-ccx)")
def test_calculix_agrees_with_a_coupling_loadcase(model, tmp_path):
    """The same deck writer as tests/test_fem_static_ccx.py with the two coupling pilots as
    *RIGID BODY end faces: a coupling-only loadcase (no body load) and a thesis loadcase with
    both drawbar forces; the bounds (1 % displacement, 3 % stress, 0.5 % reactions)."""
    opt = read_loadcases(ROOT / "tests" / "fixtures" / "thesis_optimized.csv")
    cols = {k: v.copy() for k, v in opt.subset([4]).columns.items()}
    cols.update({"Fc_front_x": np.array([-15e3]), "Fc_front_y": np.array([900.0]), "Fc_front_z": np.array([-400.0]),
                 "Fc_rear_x": np.array([12e3]), "Fc_rear_y": np.array([-700.0]), "Fc_rear_z": np.array([300.0])})
    only = {"Fc_front_x": np.array([-15e3]), "Fc_front_z": np.array([-2000.0]), "Fc_rear_y": np.array([1200.0])}
    L = np.hstack([loads_matrix(only, model.couplings), loads_matrix(cols, model.couplings)])
    deck = ccx.write_deck(tmp_path / "beam.inp", model, L, ["coupling_only", "o5_coupled"])
    assert "SCOUPLING_FRONT" in deck.read_text()
    cmp = ccx.compare_with_ccx(model, L, deck)
    print({k: cmp[k] for k in ("disp_rel_diff", "sigma_rel_diff", "sigma_outside_rel_diff", "reaction_rel_diff_max")})
    assert max(cmp["disp_rel_diff"]) <= 0.01
    assert max(cmp["sigma_rel_diff"]) <= 0.03
    assert max(cmp["sigma_outside_rel_diff"]) <= 0.03
    assert cmp["reaction_rel_diff_max"] <= 0.005


def test_static_driver_applies_the_coupling_forces_of_a_loadcase_file(tmp_path):
    """``fem static`` on a loadcase file with Fc columns builds the beam with both pilots, and each
    loadcase's reactions close the beam's force balance with the drawbar forces in it."""
    opt = read_loadcases(ROOT / "tests" / "fixtures" / "thesis_optimized.csv")
    cols = {k: v.copy() for k, v in opt.subset([0, 4, 35]).columns.items()}
    rng = np.random.default_rng(17)
    for c in ("front", "rear"):
        for a, scale in zip("xyz", (2e4, 1e3, 1e3), strict=True):
            cols[f"Fc_{c}_{a}"] = scale * rng.standard_normal(3)
    f = write_loadcases(tmp_path / "train_car.csv", LoadcaseSet.from_columns(cols, set_name="optimized"), "thesis")
    s = run_static([f], VEHICLE, mesh_size=H, out=tmp_path / "static")
    m = build_beam_model(VEHICLE, mesh_size=H, couplings=("front", "rear"))
    for k, lc in enumerate(s["loadcases"]):
        r = sum(np.array([lc["reactions"][p][q] for q in ("Fx", "Fy", "Fz")]) for p in lc["reactions"])
        applied = np.array([cols[f"F_{a}"][k] + cols[f"Fc_front_{a}"][k] + cols[f"Fc_rear_{a}"][k]
                            + (cols["F_front_x"][k] if a == "x" and "F_front_x" in cols else 0.0) for a in "xyz"])
        body = m.beam_mass * np.array([cols[f"a_{a}"][k] for a in "xyz"])       # body force rho a
        np.testing.assert_allclose(r + applied + body, 0.0, atol=1e-6 * np.abs(applied).max())
    assert "R_coupling_front_Fx" in (tmp_path / "static" / "results.csv").read_text().splitlines()[0]


def test_transient_follows_a_slow_coupling_force_quasi_statically(model):
    """Full HHT transient of the car beam under a drawbar force alone, ramped over 2 s (far
    below the first mode, ~100 Hz): the displacement follows the static solution of each instant."""
    system = beam_system(model)
    assert system.load_names[-6:] == ["Fc_front_x", "Fc_front_y", "Fc_front_z", "Fc_rear_x", "Fc_rear_y", "Fc_rear_z"]
    t = np.linspace(0.0, 2.0, 41)
    q = np.zeros((t.size, len(system.load_names)))
    ramp = np.sin(np.pi * t / 2.0) ** 2
    q[:, system.load_names.index("Fc_front_x")] = -25e3 * ramp
    q[:, system.load_names.index("Fc_rear_x")] = 10e3 * ramp
    q[:, system.load_names.index("Fc_rear_z")] = 2e3 * ramp
    r = full_transient(system, t, q)
    st = solve_static(model, q.T)
    big = ramp > 0.1
    np.testing.assert_allclose(r.disp_max[big], st.disp_max[big], rtol=0.01)
    assert r.disp_max.max() > 1e-5


def test_transient_and_fatigue_stages_run_on_a_train_car_ride(tmp_path):
    """The ride of a train car (coupling columns): the load history carries the drawbar force
    exactly; the transient stage builds the beam with its coupling pilots and solves exactly the
    history's loads (same HHT run by hand); the fatigue margins see the drawbar force; a car whose
    drawbar force is zero gives the single car's results (the rigid end faces barely stiffen it)."""
    from coaster_mj.fem.drivers.fatigue import run_fatigue
    from coaster_mj.fem.drivers.transient import run_transient

    zero = {f"coupling_{c}_F{a}": None for c in ("front", "rear") for a in "xyz"}
    rides = {"coupled": car_ride(tmp_path / "car_2"),
             "zero": car_ride(tmp_path / "car_0", columns=lambda t: {k: 0.0 * t for k in zero}), "single": FIX}
    # the fixture ride's own vehicle file predates [beam_section]: the shipped car's beam (same
    # vehicle, the hash check off) carries the loads
    vehicle = VEHICLE
    h = read_histories(rides["coupled"], 0.25, vehicle, check_vehicle=False)[0]
    assert h.couplings == ("front", "rear") and h.q.shape[1] == len(LOAD_PARAMS) + 6
    np.testing.assert_allclose(h.q[:, h.names.index("Fc_front_x")], -3000.0 - 1000.0 * np.sin(0.7 * h.t), rtol=1e-12)
    out = {}
    for name, ride in rides.items():
        t = run_transient(ride, tmp_path / f"transient_{name}", dt=0.25, methods=("full",), vehicle=vehicle,
                          mesh_size=H, plots=False, check_vehicle=False, solver="direct")
        f = run_fatigue(tmp_path / f"transient_{name}", tmp_path / f"fatigue_{name}", ride_dir=ride, vehicle=vehicle,
                        mesh_size=H, check_vehicle=False)
        out[name] = (t, t["configurations"]["config_2"], f["configurations"]["config_2"]["fatigue_margin"])
    _, system = build_system(vehicle, H, couplings=h.couplings)
    assert out["coupled"][0]["n_dof"] == system.n != out["single"][0]["n_dof"]
    by_hand = full_transient(system, h.t, h.q)
    assert out["coupled"][1]["disp_max_m"] == pytest.approx(by_hand.disp_max.max(), rel=1e-9)
    assert out["coupled"][1]["sigma_vm_max_pa"] == pytest.approx(by_hand.sigma_vm_max.max(), rel=1e-9)
    rng = {k: v[2]["range_hotspot"]["max_range_pa"] for k, v in out.items()}
    sig = {k: v[1]["sigma_vm_max_pa"] for k, v in out.items()}
    assert abs(rng["coupled"] / rng["zero"] - 1) > 0.01 and abs(sig["coupled"] / sig["zero"] - 1) > 0.01
    assert rng["zero"] == pytest.approx(rng["single"], rel=1e-4) and sig["zero"] == pytest.approx(sig["single"], rel=1e-4)
