"""Beam FE static analysis: verification against beam theory, statics, the thesis relations, bad input.

Coarse meshes only (the default mesh is for scripts/bench/fem.py and scripts/studies/mesh_convergence.py).
"""

from pathlib import Path

import numpy as np
import pytest
from support.tolerances import residual_atol

from coaster_mj.errors import CoasterError
from coaster_mj.fem.beam import load_beam_params
from coaster_mj.fem.beam_model import BeamModel, PilotSpec, build_beam_model, loads_matrix
from coaster_mj.fem.mesh import structured_hex20
from coaster_mj.fem.static import solve_static
from coaster_mj.loads.loadcase_io import read_loadcases

ROOT = Path(__file__).parents[1]
TOML = ROOT / "models" / "spinning_car.toml"
FIX = ROOT / "tests" / "fixtures"
E, NU = 200e9, 0.3


def box_beam(L=3.0, B=0.2, H=0.2, t=0.02, hx=0.05, hs=0.04):
    """A straight hollow box beam x in [0, L], y in [-B/2, B/2], z in [-H/2, H/2], walls t."""
    xs = np.linspace(0, L, int(round(L / hx)) + 1)
    ys = np.concatenate([[-B / 2], np.linspace(-B / 2 + t, B / 2 - t, int(np.ceil((B - 2 * t) / hs)) + 1), [B / 2]])
    zs = np.concatenate([[-H / 2], np.linspace(-H / 2 + t, H / 2 - t, int(np.ceil((H - 2 * t) / hs)) + 1), [H / 2]])
    return structured_hex20(xs, ys, zs, lambda x, y, z: (np.abs(y) > B / 2 - t) | (np.abs(z) > H / 2 - t))


def test_simply_supported_box_beam_matches_timoshenko_and_mc_over_i():
    """(a) Mid-span load P on a simply supported box beam (verification against beam theory, thesis §3.2-3.6).

    Timoshenko: w = P L^3 / (48 E I) + P L / (4 G A_s), A_s = 2 (H - t) t (the webs carry the
    vertical shear of a thin-walled box); bending stress sigma = M c / I at quarter span.
    """
    L, B, H, t, P = 3.0, 0.2, 0.2, 0.02, 10e3
    bm = box_beam(L, B, H, t)
    X = bm.nodes
    ends = [np.nonzero(np.isclose(X[:, 0], x))[0] for x in (0.0, L, L / 2)]
    pilots = [PilotSpec("rear", (0, 0, 0), ends[0], ("ux", "uy", "uz", "rx")),
              PilotSpec("front", (L, 0, 0), ends[1], ("uy", "uz")),
              PilotSpec("pivot", (L / 2, 0, 0), ends[2], ())]
    model = BeamModel.assemble(bm, E, NU, 7850.0, pilots)
    res = solve_static(model, loads_matrix({"F_z": [-P]}), keep_fields=True)
    w_fe = -res.Q[model.pilot("pivot").q_index[2], 0]
    I = (B * H**3 - (B - 2 * t) * (H - 2 * t) ** 3) / 12
    G = E / (2 * (1 + NU))
    w_th = P * L**3 / (48 * E * I) + P * L / (4 * G * 2 * (H - t) * t)
    print(f"Timoshenko: w_fe / w_th = {w_fe / w_th:.4f}")
    assert w_fe == pytest.approx(w_th, rel=0.02)
    # bending stress at the top fibre at quarter span, flange centre (away from the load)
    top = np.nonzero(np.isclose(X[:, 0], L / 4) & np.isclose(X[:, 2], H / 2) & np.isclose(X[:, 1], 0.0))[0]
    S = model.nodal_stress(res.U[:, 0])
    sigma_th = -(P / 2) * (L / 4) * (H / 2) / I     # compression on top
    print(f"bending stress: sigma_fe / (M c / I) = {S[top, 0].mean() / sigma_th:.4f}")
    assert S[top, 0].mean() == pytest.approx(sigma_th, rel=0.02)
    # reactions: P/2 at each support, upward, to the rounding of the solve: the reactions K_cf q
    # carry its residual, sqrt(n) eps |K| |q| (backward stability; PARDISO's threaded Cholesky
    # leaves ~1e-10 P here, SuperLU ~1e-11, neither bitwise reproducible)
    atol = residual_atol(model.Kff, res.Q[model.free])
    assert atol < 1e-6 * P                     # still resolves the split of the load
    assert res.reactions["rear"][2, 0] == pytest.approx(P / 2, rel=0, abs=atol)
    assert res.reactions["front"][2, 0] == pytest.approx(P / 2, rel=0, abs=atol)


@pytest.fixture(scope="module")
def chassis():
    return build_beam_model(TOML, mesh_size=0.08)


@pytest.mark.slow
def test_default_beam_mass_and_pilots(chassis):
    p = load_beam_params(TOML)
    assert chassis.beam_mass == pytest.approx(955.3, rel=0.10)          # Table 2.1 +- 10 %
    assert [q.name for q in chassis.pilots] == ["rear", "pivot", "front"]
    for q in chassis.pilots:
        assert np.allclose(q.point, p.joint(q.name).point)
        assert len(q.nodes) > 10


@pytest.mark.slow
def test_rigid_body_inertial_load_is_balanced_by_the_reactions(chassis):
    """(b) Pure inertial load: the pilot reactions sum to m a (+ m alpha x (c - ref)) within 0.1 %."""
    cols = {"a_x": [1.5, -2.0], "a_y": [0.7, 3.0], "a_z": [-9.80665, -17.6],
            "alpha_x": [0.0, 1.3], "alpha_y": [0.0, -0.8], "alpha_z": [0.0, 0.5]}
    L = loads_matrix(cols)
    res = solve_static(chassis, L)
    m, c, ref = chassis.beam_mass, chassis.center_of_mass, chassis.accel_ref_point
    for k in range(2):
        a, al = L[7:10, k], L[10:13, k]
        body = m * (a + np.cross(al, c - ref))               # resultant body force rho (a + alpha x r)
        total = sum(R[:3, k] for R in res.reactions.values())
        assert np.linalg.norm(total + body) <= 1e-3 * np.linalg.norm(body)
        # moment balance about the origin: pilot reactions' moments + body moment = 0
        mom = sum(np.cross(q.point, res.reactions[q.name][:3, k]) + res.reactions[q.name][3:, k]
                  for q in chassis.pilots)
        f = chassis.M @ chassis.inertial_field(a, al)
        body_mom = np.cross(chassis.mesh.nodes, f.reshape(-1, 3)).sum(0)
        assert np.linalg.norm(mom + body_mom) <= 1e-3 * np.linalg.norm(body_mom)


@pytest.mark.slow
def test_pilot_loads_reach_the_supports(chassis):
    """Statics of the isostatic supports (thesis §3.2-3.6): a vertical pivot force splits by the lever rule."""
    res = solve_static(chassis, loads_matrix({"F_z": [-10e3], "T_rear": [0.0]}))
    xr, xp, xf = (chassis.pilot(n).point[0] for n in ("rear", "pivot", "front"))
    assert res.reactions["front"][2, 0] == pytest.approx(10e3 * (xp - xr) / (xf - xr), rel=1e-6)
    assert res.reactions["rear"][2, 0] == pytest.approx(10e3 * (xf - xp) / (xf - xr), rel=1e-6)
    # a rear torque about y (eq. 3.1) is carried by a vertical couple
    res = solve_static(chassis, loads_matrix({"T_rear": [1000.0]}))
    xr, xf = chassis.pilot("rear").point[0], chassis.pilot("front").point[0]
    assert res.reactions["front"][2, 0] == pytest.approx(1000.0 / (xf - xr), rel=1e-6)


@pytest.mark.slow
def test_thesis_relation_optimized_below_conventional(chassis):
    """Thesis eq. 3.4: the optimized set's sigma_max and d_max lie below the conventional set's."""
    conv = read_loadcases(FIX / "thesis_conventional.csv")
    opt = read_loadcases(FIX / "thesis_optimized.csv")
    r = solve_static(chassis, np.hstack([loads_matrix(conv.columns), loads_matrix(opt.columns)]))
    n = len(conv)
    d_sigma = (r.sigma_vm_max[n:].max() - r.sigma_vm_max[:n].max()) / r.sigma_vm_max[:n].max()
    d_disp = (r.disp_max[n:].max() - r.disp_max[:n].max()) / r.disp_max[:n].max()
    print(f"optimized vs conventional: sigma {100 * d_sigma:+.1f} %, d {100 * d_disp:+.1f} % (thesis -9.9, -8.8)")
    assert d_sigma < 0 and d_disp < 0


@pytest.mark.slow
def test_reaction_check_against_tables_k4_k6(chassis):
    """Eq. 3.2-3.3: our FE reactions vs the kinematic model's (S, Tables K.4-K.6).

    The thesis approves its Ansys model with average RPDs (> 5) of F_y,front 5.70 %, F_z,front
    4.41 %, F_y,rear 2.80 %, F_z,rear 1.44 %, T_x,rear 0.03 % (Table 3.2, thesis frame); we hold
    every force component to the thesis's approval level (<= 5.70 %) and T_x,rear to 0.5 % (our
    box has its CoM on the centre line, App. L's is 1.5 mm off it: 15 N·m of ~5 kN·m). F_x,total
    is not comparable: the kinematic model's includes drive/brake forces the FE does not carry (§3.3).
    A wrong sign of the angular-acceleration load would put F_y (lateral) near 15 %.
    """
    from coaster_mj.fem.reactions import reaction_check

    opt = read_loadcases(FIX / "thesis_optimized.csv")
    res = solve_static(chassis, loads_matrix(opt.columns))
    rows = {r["reaction"]: r for r in reaction_check(opt.columns, res.reactions)}
    # vehicle-frame names of the thesis components: F_y,t -> F_z,v ; F_z,t -> F_y,v (sign flip)
    got = {k: rows[k]["avg_rpd_gt5"] for k in ("front_Fz", "front_Fy", "rear_Fz", "rear_Fy", "rear_Tx")}
    print("avg RPD (>5):", got)
    for k in ("front_Fz", "front_Fy", "rear_Fz", "rear_Fy"):
        assert got[k] <= 0.057, (k, got[k])
    assert got["rear_Tx"] <= 0.005


@pytest.mark.slow
def test_less_robust_variant_is_one_parameter_away():
    base = load_beam_params(TOML)
    weak = load_beam_params(TOML, variant="less_robust")
    changed = [k for k in base.__dataclass_fields__ if getattr(base, k) != getattr(weak, k)]
    assert changed == ["wall_thickness"] and weak.wall_thickness < base.wall_thickness
    a = solve_static(build_beam_model(base, 0.1), loads_matrix({"F_z": [-10e3]}))
    b = solve_static(build_beam_model(weak, 0.1), loads_matrix({"F_z": [-10e3]}))
    assert b.disp_max[0] > a.disp_max[0] and b.sigma_vm_max[0] > a.sigma_vm_max[0]


@pytest.mark.slow
def test_constraints_leaving_a_rigid_body_mode_are_rejected():
    p = load_beam_params(TOML)
    joints = tuple(j if j.name != "rear" else type(j)(j.name, j.point, j.faces, ("ux", "uy", "uz"))
                   for j in p.joints)
    with pytest.raises(CoasterError, match=r"rigid-body mode.*rotation about x.*singular"):
        build_beam_model(p.with_(joints=joints, mesh_size=0.08))


def test_disconnected_mesh_gives_a_singular_stiffness_error():
    """A floating block (no pilot holds it): the residual check reports the singular stiffness."""
    xs = np.linspace(0, 1.0, 11)
    ys = zs = np.linspace(0, 0.1, 3)
    bm = structured_hex20(xs, ys, zs, lambda x, y, z: (x < 0.45) | (x > 0.55))
    X = bm.nodes
    left = np.nonzero(np.isclose(X[:, 0], 0))[0]
    model = BeamModel.assemble(bm, E, NU, 7850.0, [PilotSpec("rear", (0, 0.05, 0.05), left,
                                                             ("ux", "uy", "uz", "rx", "ry", "rz"))])
    with pytest.raises(CoasterError, match="singular"):
        solve_static(model, loads_matrix({"a_z": [-9.81]}))


def test_joint_outside_the_beam_and_bad_dimensions(tmp_path):
    text = TOML.read_text()
    bad = tmp_path / "car.toml"
    bad.write_text(text.replace("point = [2.74095, -0.13425, 0.1395]", "point = [3.9, -0.13425, 0.1395]"))
    with pytest.raises(CoasterError, match="joint 'front' at \\[3.9.*lies outside the beam"):
        load_beam_params(bad)
    p = load_beam_params(TOML)
    with pytest.raises(CoasterError, match="wall_thickness"):
        p.with_(wall_thickness=0.2)
    with pytest.raises(CoasterError, match="mesh size"):
        build_beam_model(p, mesh_size=0.5)


@pytest.mark.slow
def test_default_beam_has_13_modes_below_1000_hz(chassis):
    """Deliver 1: first modes in the thesis range (§3.6.1: 13 modes below 1000 Hz, f13 = 986.7 Hz;
    modes 1-3 lateral bending, vertical bending, torsion)."""
    import scipy.sparse.linalg as spla

    from coaster_mj.fem.factor import Factorization

    fac = Factorization(chassis.Kff)
    op = spla.LinearOperator(chassis.Kff.shape, matvec=fac.solve, dtype=float)
    w, v = spla.eigsh(chassis.Kff, k=15, M=chassis.Mff, sigma=0.0, OPinv=op)
    order = np.argsort(w)
    f = np.sqrt(w[order]) / (2 * np.pi)
    assert int(np.sum(f < 1000.0)) == 13, f
    X = chassis.mesh.nodes
    sl = np.unique(np.round(X[:, 0], 6), return_inverse=True)[1]       # cross-section slices
    n_sl = np.bincount(sl)
    kinds = []
    for k in order[:3]:
        U = chassis.expand(v[:, k]).reshape(-1, 3)
        c = np.stack([np.bincount(sl, X[:, i]) / n_sl for i in (1, 2)], 1)[sl]   # slice centres
        y, z = (X[:, 1:] - c).T
        ty, tz = (np.bincount(sl, U[:, i]) / n_sl for i in (1, 2))               # section translations
        th = np.bincount(sl, y * U[:, 2] - z * U[:, 1]) / np.bincount(sl, y**2 + z**2)   # section rotation
        r = np.sqrt(np.bincount(sl, y**2 + z**2) / n_sl)
        e = {"lateral": np.sum(n_sl * ty**2), "vertical": np.sum(n_sl * tz**2), "torsion": np.sum(n_sl * (th * r) ** 2)}
        kinds.append(max(e, key=e.get))
    assert kinds[2] == "torsion" and sorted(kinds[:2]) == ["lateral", "vertical"], (kinds, f[:3])


def test_reaction_rpd_of_eq_3_2_and_the_synthesised_total():
    """RPD of eq. 3.2 by hand (Table K.4 LC 1: S = -2520.2, A = -2663.6 -> 5.53 %) and F_x,total from
    per-joint S columns."""
    from coaster_mj.fem.reactions import reaction_check, rpd

    assert 100 * rpd(-2520.2, -2663.6) == pytest.approx(5.53, abs=0.005)
    assert rpd(1.0, -1.0) == pytest.approx(2.0)
    cols = {"R_front_Fx": np.array([100.0, 2.0]), "R_rear_Fx": np.array([-300.0, 1.0])}
    R = {"front": np.zeros((6, 2)), "rear": np.zeros((6, 2))}
    R["rear"][0] = [-200.0, 3.2]
    rows = {r["reaction"]: r for r in reaction_check(cols, R)}
    assert np.allclose(rows["total_Fx"]["S"], [-200.0, 3.0])
    assert rows["total_Fx"]["rpd"][0] == 0.0 and rows["total_Fx"]["n_counted"] == 1   # eq. 3.3: 3.1 < 5


@pytest.mark.slow
def test_static_from_saved_load_shapes_equals_a_factorised_solve(tmp_path):
    """The static analysis on K^-1 B saved by another stage (the pipeline's transient, on its
    factorisation) gives the loadcases' maxima and reactions of a solve on its own
    factorisation, to round-off, and factorises nothing; another beam's shapes are not taken."""
    from coaster_mj import counters
    from coaster_mj.fem.drivers.static import run_static
    from coaster_mj.fem.factor import Factorization
    from coaster_mj.fem.modal_io import save_load_shapes
    from coaster_mj.fem.system import build_system

    lc = ROOT / "tests" / "fixtures" / "thesis_conventional.csv"
    _, system = build_system(TOML, 0.08)
    save_load_shapes(tmp_path, system, Factorization(system.K).solve(np.asarray(system.loads)).reshape(system.n, -1))
    a = run_static([lc], TOML, mesh_size=0.08)
    before = counters.snapshot()
    b = run_static([lc], TOML, mesh_size=0.08, load_shapes=tmp_path)
    assert counters.since(before).get("factorizations", 0) == 0
    for x, y in zip(a["loadcases"], b["loadcases"], strict=True):
        assert y["sigma_vm_max_pa"] == pytest.approx(x["sigma_vm_max_pa"], rel=1e-9)
        assert y["disp_max_m"] == pytest.approx(x["disp_max_m"], rel=1e-9)
        for p, comp in x["reactions"].items():
            for c, v in comp.items():
                assert y["reactions"][p][c] == pytest.approx(v, rel=1e-7, abs=1e-6)
    before = counters.snapshot()
    c = run_static([lc], TOML, mesh_size=0.1, load_shapes=tmp_path)
    assert counters.since(before).get("factorizations", 0) == 1 and c["loadcases"][0]["sigma_vm_max_pa"] > 0
