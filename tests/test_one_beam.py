"""One beam for the multibody model and the FE, external loads in the loadcases, and the
reaction check of thesis §3.3 (eq. 3.2-3.3, Table 3.2) on a real MuJoCo ride.

The ride: a short flat circle with every section type (station drive, chain lift, gravity run,
brake, station stop; ~38 s simulated, configuration 3, the largest imbalance), sampled every
0.25 s; the optimized loadcases (§3.1) go to the FE at a coarse mesh. With the beam's mass
properties from one source and the external force applied, the FE pilots must reproduce the
ride's joint loads to 1 % (average RPD, eq. 3.3 filter), the rear F_x to 2 %.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from coaster_mj.cli import main
from coaster_mj.fem.beam_model import LOAD_PARAMS, build_beam_model, loads_matrix
from coaster_mj.fem.reactions import applied_loads, model_constraints, reaction_check
from coaster_mj.fem.static import solve_static
from coaster_mj.loads.build import make_loadcases
from coaster_mj.vehicle.beam_section import load_beam_params, mass_properties
from coaster_mj.vehicle.definition import load_vehicle

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

ROOT = Path(__file__).resolve().parents[1]
VEHICLE = ROOT / "models" / "spinning_car.toml"
MESH = 0.06      # coarse: the mass properties are exact at any size, the reactions nearly so


@pytest.mark.parametrize("variant", [None, "less_robust", "thesis_calibrated"])
def test_multibody_and_fe_beam_share_mass_properties(variant):
    """Mass, CoM and inertia of the multibody beam body = those of the FE mass matrix (1e-9)."""
    p = load_beam_params(VEHICLE, variant=variant)
    mp = mass_properties(p)
    model = build_beam_model(p, mesh_size=MESH)
    assert model.beam_mass == pytest.approx(mp.mass, rel=1e-9)
    assert np.abs(model.center_of_mass - mp.com).max() <= 1e-9 * np.linalg.norm(mp.com)
    assert np.abs(model.inertia_about_com - mp.inertia).max() <= 1e-9 * np.abs(mp.inertia).max()
    np.testing.assert_allclose(model.accel_ref_point, mp.com, rtol=0, atol=1e-12)
    if variant != "less_robust":                               # thesis §5: a lighter beam by design
        assert mp.mass == pytest.approx(955.3, rel=5e-3)      # Table 2.1, non-structural mass included
    if variant is None:
        veh = load_vehicle(VEHICLE)
        b = veh.bodies["beam"]
        offset = veh.joints["pivot"].anchor - np.asarray(p.joint("pivot").point)
        assert b.mass == mp.mass and np.array_equal(b.inertia, mp.inertia)   # the same numbers
        np.testing.assert_allclose(b.com, mp.com + offset, rtol=0, atol=1e-15)
        assert "[beam_section]" in veh.beam_source
        # the Table 2.1 mass is reached only through the listed non-structural masses
        assert mp.mass - mp.structural_mass == pytest.approx(sum(m.mass for m in p.masses), abs=1e-9)


def test_external_wrench_columns_have_their_resultant():
    """F_front_x on the front pilot, Fe at the CoM: the supports balance them (statics)."""
    model = build_beam_model(VEHICLE, mesh_size=MESH)
    cols = {"F_front_x": [1200.0, 0.0], "Fe_x": [0.0, 8100.0], "Fe_y": [0.0, 150.0], "Fe_z": [0.0, -40.0],
            "rext_x": [0.0, 0.5], "rext_y": [0.0, 0.0], "rext_z": [0.0, -0.1]}
    L = loads_matrix(cols)
    assert L.shape == (len(LOAD_PARAMS), 2)
    res = solve_static(model, L)
    c = model.center_of_mass
    for k in range(2):
        fe = L[14:17, k]
        ff = np.array([L[13, k], 0.0, 0.0])
        total = sum(R[:3, k] for R in res.reactions.values())
        np.testing.assert_allclose(total, -(fe + ff), atol=1e-6 * (1 + np.linalg.norm(fe + ff)))
        r_ext = np.array([cols[f"rext_{a}"][k] for a in "xyz"])
        mom = sum(np.cross(q.point, res.reactions[q.name][:3, k]) + res.reactions[q.name][3:, k]
                  for q in model.pilots)
        applied = np.cross(c + r_ext, fe) + np.cross(model.pilot("front").point, ff)
        np.testing.assert_allclose(mom, -applied, atol=1e-6 * (1 + np.linalg.norm(applied)))


@pytest.fixture(scope="module")
def ride(tmp_path_factory, circle_cycle_track):
    root = tmp_path_factory.mktemp("one_beam")
    tdir, track = circle_cycle_track(root, 10.0)
    out = root / "run"
    assert main(["simulate", "--track", str(tdir), "--vehicle", str(VEHICLE), "--config", "3", "--out", str(out),
                 "--quiet"]) == 0
    assert math.isclose(track.length, 2 * math.pi * 10.0, abs_tol=0.1)
    return out


def test_reaction_check_on_a_ride_within_1_percent(ride):
    veh = load_vehicle(VEHICLE)
    res = make_loadcases([ride], 0.25, beam_mass=veh.bodies["beam"].mass)
    assert res.rides[0].external_source == "beam_ext columns"
    opt = res.optimized
    # the drive, chain and brake forces are in the loadcases (kN, both signs)
    assert opt["Fe_x"].max() > 500.0 and opt["Fe_x"].min() < -500.0
    model = build_beam_model(VEHICLE, mesh_size=MESH)
    L = loads_matrix(opt)
    st = solve_static(model, L)
    held, _ = model_constraints(model)
    assert held == {"rear": ("Fx", "Fy", "Fz", "Tx"), "pivot": (), "front": ("Fy", "Fz")}
    rows = {r["reaction"]: r for r in reaction_check(opt, st.reactions, held, applied_loads(model, L))}
    assert set(rows) == {"front_Fx", "front_Fy", "front_Fz", "rear_Fx", "rear_Fy", "rear_Fz", "rear_Tx",
                         "total_Fx"}
    avg = {k: 100 * r["avg_rpd_gt5"] for k, r in rows.items()}
    print("average RPD (> 5) [%]:", {k: round(v, 4) for k, v in avg.items()})
    for k in ("front_Fy", "front_Fz", "rear_Fy", "rear_Fz", "rear_Tx", "total_Fx"):
        assert avg[k] <= 1.0, (k, avg[k])
        assert rows[k]["n_counted"] >= 0.8 * len(opt["id"])          # eq. 3.3 keeps most of them
    assert avg["front_Fx"] <= 2.0 and avg["rear_Fx"] <= 2.0
    assert rows["front_Fx"]["kind"] == "applied" and rows["total_Fx"]["kind"] == "sum"


def test_thesis_calibrated_beam_reproduces_table_3_3_displacements():
    """On the thesis's own loadcases the calibrated beam's d_max is within
    5 % of Table 3.3 (0.238 / 0.217 mm) and its mass 955.3 kg +- 0.5 % (scripts/studies/beam_calibration.py
    prints the same at the fit's mesh)."""
    from scripts.studies import beam_calibration as cb

    r = cb.check(0.05)
    print(r)
    assert r["mass_kg"] == pytest.approx(955.3, rel=5e-3)
    assert r["d_max_mm"]["conventional"] == pytest.approx(0.238, rel=0.05)
    assert r["d_max_mm"]["optimized"] == pytest.approx(0.217, rel=0.05)
    assert r["corr_d"] > 0.9                            # the loads are applied right, loadcase by loadcase
