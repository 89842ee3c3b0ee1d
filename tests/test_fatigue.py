"""Rainflow counting (ASTM E1049-85) and Palmgren-Miner damage with the EN 1993-1-9 S-N curve."""

import math
from collections import Counter

import numpy as np
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.fem.fatigue import (
    SNCurve,
    assess,
    load_sn_curve,
    miner_damage,
    rainflow,
    reversals,
    stress_measure,
)
from coaster_mj.fem.stress import von_mises

ASTM_HISTORY = [-2, 1, -3, 5, -1, 3, -4, 4, -2]      # ASTM E1049-85 Fig. 6(a)


def _counts(cycles):
    c = Counter()
    for rng, _mean, n in cycles:
        c[float(rng)] += float(n)
    return dict(c)


def test_rainflow_astm_e1049_example():
    # ASTM E1049-85 Table 4 (rainflow counting, Fig. 6): range -> cycles
    assert _counts(rainflow(ASTM_HISTORY)) == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}


def test_rainflow_repeating_history_hand_count():
    # §5.4.5: rearranged to start at 5 (largest magnitude): 5 -1 3 -4 4 -2 1 -3 5.
    # Hand count: (3,-1) range 4, (-2,1) range 3, (4,-3) range 7, (5,-4) range 9, all full cycles.
    assert _counts(rainflow(ASTM_HISTORY, repeating=True)) == {4.0: 1.0, 3.0: 1.0, 7.0: 1.0, 9.0: 1.0}


def _four_point_repeating(x):
    """Independent reference: four-point rainflow of a closed (repeating) history."""
    r = list(reversals(x))
    k = int(np.argmax(np.abs(np.array(r) - 0.5 * (max(r) + min(r)))))
    r = list(reversals(np.array(r[k:] + r[:k] + [r[k]])))
    out, st = [], []
    for p in r:
        st.append(p)
        while len(st) >= 4:
            a, b, c, d = st[-4:]
            inner = abs(c - b)
            if inner <= abs(b - a) and inner <= abs(d - c):
                out.append(round(inner, 9))
                del st[-3:-1]
            else:
                break
    for a, b in zip(st[:-1:2], st[1::2], strict=False):   # closed residue: pairs of equal ranges
        out.append(round(abs(b - a), 9))
    return Counter(out)


def test_rainflow_repeating_matches_four_point_reference():
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.normal(size=60).round(3)
        ours = Counter()
        for r, _, n in rainflow(x, repeating=True):
            ours[round(r, 9)] += n
        assert dict(ours) == {k: float(v) for k, v in _four_point_repeating(x).items()}


def test_constant_amplitude_damage_is_n_over_N():
    curve = SNCurve("t", delta_sigma_C=71e6)            # gamma = 1
    n, amp = 40, 60e6                                    # range 120 MPa > dsD
    t = np.linspace(0.0, n, 40 * n + 1)
    sigma = amp * np.sin(2 * np.pi * t)
    res = assess(sigma, curve, rides_per_year=100.0)
    N = 2e6 * (71e6 / 120e6) ** 3
    assert res.damage_per_cycle == pytest.approx(n / N, rel=1e-9)
    assert res.cycles_to_failure == pytest.approx(N / n, rel=1e-9)
    assert res.damage_per_year == pytest.approx(100.0 * n / N, rel=1e-9)


def test_sn_curve_knees_and_limits():
    c = load_sn_curve()                                   # EC3 detail 71, gamma_Mf 1.15
    assert c.delta_sigma_D == pytest.approx(71e6 * 0.4 ** (1 / 3), rel=1e-12)   # 0.737 dsC
    assert c.delta_sigma_L == pytest.approx(c.delta_sigma_D * 0.05 ** 0.2, rel=1e-12)  # 0.549 dsD
    dsD_nom = c.delta_sigma_D / c.gamma_Mf               # nominal range at the knee
    assert c.cycles_to_failure(np.array([dsD_nom]))[0] == pytest.approx(5e6, rel=1e-9)
    assert c.cycles_to_failure(np.array([0.999 * c.delta_sigma_L / c.gamma_Mf]))[0] == math.inf
    # below dsD the slope is 5
    n1, n2 = c.cycles_to_failure(np.array([0.9, 0.8]) * dsD_nom)
    assert n2 / n1 == pytest.approx((0.9 / 0.8) ** 5, rel=1e-9)
    # constant-amplitude limit: all ranges below dsD -> no damage; one above -> both slopes count
    below = np.array([[0.9 * dsD_nom, 0.0, 100.0]])
    assert miner_damage(below, c) == 0.0
    mixed = np.vstack([below, [[1.2 * dsD_nom, 0.0, 1.0]]])
    expect = 100.0 / n1 + 1.0 / (2e6 * (71e6 / (1.2 * c.delta_sigma_D)) ** 3)
    assert miner_damage(mixed, c) == pytest.approx(expect, rel=1e-9)


def test_signed_von_mises_and_principal():
    s = np.array([[100.0, 0, 0, 0, 0, 0], [-100.0, 0, 0, 0, 0, 0], [0, 0, 0, 50.0, 0, 0]])
    assert von_mises(s) == pytest.approx([100.0, 100.0, 50.0 * math.sqrt(3)])
    assert stress_measure(s, "signed_von_mises")[:2] == pytest.approx([100.0, -100.0])
    assert stress_measure(s, "max_principal") == pytest.approx([100.0, 0.0, 50.0])
    with pytest.raises(CoasterError, match="stress_measure"):
        stress_measure(s, "tresca")


def test_bad_curve_name(tmp_path):
    with pytest.raises(CoasterError, match=r"curves.nope"):
        load_sn_curve(name="nope")
    p = tmp_path / "f.toml"
    p.write_text("[curves.x]\ndelta_sigma_C = -1.0\n")
    with pytest.raises(CoasterError, match=r"curves\.x\.delta_sigma_C: must be > 0"):
        load_sn_curve(p, "x")
