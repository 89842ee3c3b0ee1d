"""Validation metrics and the §2.8 relations: RMS error, RPD (eq. 3.2–3.3) against Table 3.2."""


import numpy as np
import pytest

from coaster_mj.loads.build import make_loadcases, write_results
from coaster_mj.loads.sampling import read_ride
from coaster_mj.loads.synthetic import (
    I_ROT,
    M_BEAM,
    lever_arm,
    ride_columns,
    rotating_mass,
    write_ride,
    write_run,
)
from coaster_mj.loads.validation import Inertias, relations, rms_error_pct, rpd, rpd_stats, validate_rides

# Table 3.2 of the thesis: min, average (all), average (> 5), max RPD [%]
TABLE_3_2 = {"Fx_total": (0.54, 30.23, 30.23, 115.90), "Fy_front": (1.02, 5.70, 5.70, 28.67),
             "Fz_front": (0.09, 22.64, 4.41, 200.00), "Fy_rear": (0.12, 2.80, 2.80, 9.47),
             "Fz_rear": (0.14, 23.48, 1.44, 200.00), "Tx_rear": (0.00, 0.17, 0.03, 2.06)}


def test_rpd_eq_3_2_matches_tables_k4_k6(read_fixture):
    k = read_fixture("loads_thesis_k4_k6.csv")
    for q in TABLE_3_2:
        s, a, printed = k[f"{q}_S"], k[f"{q}_A"], k[f"{q}_rpd"]
        big = 0.5 * (np.abs(s) + np.abs(a)) > 100       # printed S, A rounded to 0.1: exact enough
        np.testing.assert_allclose(100 * rpd(s, a)[big], printed[big], atol=0.03)
    assert rpd(np.array([1.0, 0.0, -2.0]), np.array([-1.0, 0.0, 2.0])).tolist() == [2.0, 0.0, 2.0]


def test_rpd_statistics_with_eq_3_3_reproduce_table_3_2(read_fixture):
    k = read_fixture("loads_thesis_k4_k6.csv")
    for q, (mn, avg_all, avg_gt, mx) in TABLE_3_2.items():
        s, a, printed = k[f"{q}_S"], k[f"{q}_A"], k[f"{q}_rpd"]
        keep = 0.5 * (np.abs(s) + np.abs(a)) > 5         # eq. 3.3
        # Table 3.2 from the printed per-loadcase RPDs, split by eq. 3.3
        assert printed.mean() == pytest.approx(avg_all, abs=0.01), q
        assert printed[keep].mean() == pytest.approx(avg_gt, abs=0.01), q
        assert printed.min() == pytest.approx(mn, abs=0.005) and printed.max() == pytest.approx(mx, abs=0.005)
        # our statistics from S and A: equal where the rounding of small S, A does not matter
        st = rpd_stats(s, a)
        assert st["n_gt_threshold"] == keep.sum()
        if q != "Tx_rear":                               # T_x,rear: 0.03 % from values printed to 0.1
            assert st["avg_gt_threshold_pct"] == pytest.approx(avg_gt, abs=0.05), q


def test_rms_error():
    t = np.linspace(0, 10, 1001)
    m = np.sin(t)
    assert rms_error_pct(m, m) == 0
    assert rms_error_pct(m, 1.01 * m) == pytest.approx(1.0, rel=1e-12)


@pytest.fixture(scope="module")
def synthetic_rides(tmp_path_factory):
    d = tmp_path_factory.mktemp("val")
    write_run(d, configs=(1, 3), duration=20.0)
    return [read_ride(d / f"config_{c}" / "timeseries.parquet") for c in (1, 3)]


def masses(configs=(1, 3), inertia=I_ROT):
    return {**{c: Inertias(rotating_mass(c), lever_arm(c), M_BEAM, inertia) for c in configs}, "beam": M_BEAM}


def test_relations_hold_on_consistent_rides(synthetic_rides):
    table = validate_rides(synthetic_rides, masses=masses())
    for cfg in ("1", "3"):
        qs = {q for q in table[cfg] if not q.startswith("_")}
        assert qs == {"pivot_Fx", "pivot_Fy", "pivot_Fz", "pivot_Tx", "pivot_Ty",
                      "axles_Fx", "axles_Fy", "axles_Fz", "rear_Tx", "rear_Ty"}
        for q in qs:
            assert table[cfg][q]["rms_error_pct"] < 1e-9, (cfg, q)


def test_relations_detect_wrong_loads(tmp_path):
    cols = ride_columns(2, duration=20.0)
    cols["rear_Ty"] = cols["rear_Ty"] * 1.03             # 3 % too large rear torque
    cols["pivot_Fz"] = cols["pivot_Fz"] + 200.0          # pivot force offset
    ride = read_ride(write_ride(tmp_path, cols, 2))
    extra = {k: cols[k] for k in ("gondola_angle", "gondola_rate", "rot_ax", "rot_ay", "rot_az")}
    md = Inertias(rotating_mass(2), lever_arm(2), M_BEAM, I_ROT)
    rel = relations(ride, md, extra)
    assert rms_error_pct(*rel["rear_Ty"]) == pytest.approx(100 * 0.03 / 1.03, rel=1e-6)
    assert rms_error_pct(*rel["rear_Tx"]) < 1e-9
    assert rms_error_pct(*rel["pivot_Fz"]) > 1.0
    # a wrong lever arm shows in the eq. 2.11 torques
    md2 = Inertias(rotating_mass(2), lever_arm(2) * [1, 1, 1.05], M_BEAM, I_ROT)
    assert rms_error_pct(*relations(ride, md2, extra)["pivot_Tx"]) > 1.0
    # eq. 2.11 as printed (no dH/dt of the rotating part) misses the gondola's inertia torque
    md3 = Inertias(rotating_mass(2), lever_arm(2), M_BEAM)
    rel3 = relations(ride, md3, extra)
    assert rms_error_pct(*rel3["pivot_Tx"]) > 1.0 and rms_error_pct(*rel3["pivot_Ty"]) > 1.0
    assert rms_error_pct(*rel["pivot_Tx"]) < 1e-9 and rms_error_pct(*rel["pivot_Ty"]) < 1e-9


def test_report_files_and_summary(tmp_path):
    run = write_run(tmp_path / "r", configs=(1, 3), duration=20.0)
    res = make_loadcases([run], 0.25)
    out = tmp_path / "o"
    out.mkdir()
    s = write_results(res, out, plots=False, masses=masses())
    v = s["validation"]
    assert max(v["max_rms_error_pct"].values()) < 1e-9
    assert v["quantities_not_checked"] == ["rear_Tx_full", "rear_Ty_full"]   # no beam inertia data given
    assert (out / "validation.md").read_text().count("| 3 |") == 10
    for name in ("pivot_forces", "pivot_torques", "axle_forces", "rear_torques"):
        assert (out / f"validation_{name}_config1.png").is_file()
