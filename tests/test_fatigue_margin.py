"""Fatigue margins against a hand computation on the EN 1993-1-9 curve.

Detail category 71 (models/fatigue.toml): dsC = 71 MPa at 2e6, m1 = 3 down to dsD at 5e6
cycles, dsD = 71 (2/5)^(1/3) = 52.32 MPa; m2 = 5 down to dsL at 1e8, dsL = dsD (5e6/1e8)^(1/5)
= 28.73 MPa; gamma_Mf = 1.15, gamma_Ff = 1.0.
"""

import numpy as np
import pytest

from coaster_mj.fem.fatigue import SNCurve, load_sn_curve
from coaster_mj.fem.fatigue_margin import assess_history, margins, range_hotspot, uncut_cycles_to_failure

EC3 = SNCurve("EC3_71", 71e6, gamma_Mf=1.15)


def test_curve_limits_by_hand():
    assert EC3.delta_sigma_D == pytest.approx(71e6 * 0.4 ** (1 / 3), rel=1e-12)
    assert EC3.delta_sigma_D == pytest.approx(52.32e6, rel=1e-3)
    assert EC3.delta_sigma_L == pytest.approx(52.32e6 * 0.05 ** 0.2, rel=1e-3)
    assert EC3.delta_sigma_L == pytest.approx(28.73e6, rel=1e-3)
    shipped = load_sn_curve()
    assert (shipped.delta_sigma_C, shipped.gamma_Mf) == (71e6, 1.15)


def test_synthetic_history_above_dsD_against_hand_computation():
    """Repeating history: 3 cycles of 60 MPa, 10 of 30 MPa, 50 of 10 MPa per ride."""
    big, mid, small = 60e6, 30e6, 10e6
    x = []
    for _ in range(3):
        x += [0.0, big]
    for _ in range(10):
        x += [0.0, mid]
    for _ in range(50):
        x += [20e6, 20e6 + small]
    x += [0.0]
    r = assess_history(np.array(x), EC3, rides_per_year=1000.0)
    g = 1.15
    dsD, dsL = EC3.delta_sigma_D, EC3.delta_sigma_L
    # hand: design ranges 69.0, 34.5, 11.5 MPa; 69 >= dsD (m1), 34.5 in [dsL, dsD) (m2), 11.5 < dsL
    N1 = 2e6 * (71e6 / (g * big)) ** 3
    N2 = 5e6 * (dsD / (g * mid)) ** 5
    N3 = 5e6 * (dsD / (g * small)) ** 5             # only on the uncut curve
    assert r["max_range_pa"] == pytest.approx(big)
    assert r["utilisation_D"] == pytest.approx(g * big / dsD, rel=1e-12)
    assert r["utilisation_D"] == pytest.approx(69.0 / 52.32, rel=1e-3)
    assert r["utilisation_L"] == pytest.approx(g * big / dsL, rel=1e-12)
    assert r["reserve_factor"] == pytest.approx(dsD / (g * big), rel=1e-12)
    assert r["damage_code"] == pytest.approx(3 / N1 + 10 / N2, rel=1e-9)
    assert r["damage_uncut"] == pytest.approx(3 / N1 + 10 / N2 + 50 / N3, rel=1e-9)
    assert r["damage_uncut"] > r["damage_code"] > 0
    assert r["damage_uncut_per_year"] == pytest.approx(1000.0 * r["damage_uncut"])


def test_below_dsD_the_code_damage_is_zero_but_the_margin_is_reported():
    cyc = np.array([[6.3e6, 0.0, 1.0], [2e6, 0.0, 40.0]])      # the largest range: 6.3 MPa
    m = margins(cyc, EC3)
    assert m["damage_code"] == 0.0
    assert m["utilisation_D"] == pytest.approx(1.15 * 6.3 / 52.32, rel=1e-3)       # 0.138
    assert m["reserve_factor"] == pytest.approx(52.32 / (1.15 * 6.3), rel=1e-3)   # 7.2
    n = uncut_cycles_to_failure(cyc[:, 0], EC3)
    assert m["damage_uncut"] == pytest.approx(1 / n[0] + 40 / n[1], rel=1e-12) and m["damage_uncut"] > 0


def test_range_hotspot_is_the_node_of_the_largest_range_not_of_the_peak():
    """Node 0: steady 100 MPa with 5 MPa ripple (peak); node 1: +-40 MPa reversal (range 80)."""
    S = np.zeros((2 * 6, 2))
    S[0, 0] = 1.0                 # node 0 sigma_xx = p0
    S[6, 1] = 1.0                 # node 1 sigma_xx = p1
    t = np.linspace(0, 1, 201)
    Y = np.vstack([100e6 + 5e6 * np.sin(2 * np.pi * 3 * t), 40e6 * np.sin(2 * np.pi * t)])
    node, rng, peak = range_hotspot(S, Y)
    assert peak == 0 and node == 1
    assert rng == pytest.approx(80e6, rel=1e-3)


def test_principal_range_bound_holds_and_the_hot_spot_is_the_exhaustive_one():
    """Gershgorin's bound of a principal-stress range is never below the range (random tensor
    histories), and range_hotspot, which skips nodes by it, finds the node an evaluation of
    every node finds, with the same range."""
    from coaster_mj.fem.fatigue import stress_measure
    from coaster_mj.fem.fatigue_margin import principal_range_bound
    rng = np.random.default_rng(7)
    n, r, ns = 300, 5, 80
    S = rng.standard_normal((6 * n, r)) * rng.uniform(0.1, 3.0, (6 * n, 1)) * 1e6
    Y = rng.standard_normal((r, ns))
    T = (S.reshape(n, 6, r) @ Y)                                   # (n, 6, ns)
    for measure in ("principal", "max_principal"):
        h = stress_measure(T.transpose(0, 2, 1).reshape(-1, 6), measure).reshape(n, ns)
        rng_true = h.max(axis=1) - h.min(axis=1)
        assert np.all(principal_range_bound(T) >= rng_true * (1 - 1e-12))
        node, best, _ = range_hotspot(S, Y, measure=measure)
        assert node == int(np.argmax(rng_true)) and best == pytest.approx(rng_true.max(), rel=1e-12)
