"""Rolling (App. E) and bearing (App. F) friction against hand computation and exact Hertz theory.

Hand values (calculator, SI): running wheel R_x = 0.12625 m on the R_z = 0.0675 m tube,
E_ef = 1/((1-0.48^2)/(2*55e6) + (1-0.3^2)/(2*200e9)) = 1.428849e8 Pa (eq. E.1),
R_ef = 1/(1/0.12625 + 1/0.0675) = 0.0439839 m (eq. E.2), lambda = 0.0675/0.12625 = 0.534653,
1/kappa = 1 + sqrt(ln(16/lambda)/(2 lambda)) - sqrt(ln 4 + 0.16 ln lambda) -> kappa = 0.606521,
a* = 0.791094, b* = 1.304316 (eq. E.5-E.7), alpha_r = 2.5 tanh(0.1413/2) = 0.176332 (E.10).
At N = 3128 N (a 2551.5 kg car on 8 running wheels): (3 N R_ef/E_ef)^(1/3) = 0.0142417 m,
a = 0.0112666 m, b = 0.0185758 m, mu = 0.176332 * 3/16 * b / R_x = 0.0048646 (eq. 2.4).
"""

import math

import numpy as np
import pytest

from coaster_mj.sim import friction as fr

MODELS = __import__("pathlib").Path(__file__).resolve().parents[1] / "models"


def test_effective_modulus_radius_and_ellipticity_by_hand():
    assert fr.effective_modulus(55e6, 0.48, 200e9, 0.30) == pytest.approx(1.428849e8, rel=1e-6)
    assert fr.effective_radius(0.12625, 0.0675) == pytest.approx(0.0439839, rel=1e-5)
    assert fr.ellipticity(0.12625, 0.0675) == pytest.approx(0.606521, rel=1e-5)
    a_s, b_s = fr.semi_axis_factors(0.12625, 0.0675)
    assert (a_s, b_s) == (pytest.approx(0.791094, rel=1e-5), pytest.approx(1.304316, rel=1e-5))


def test_log_decrement_and_loss_factor():
    # the thesis quotes lambda_s = 0.141300172376344 for tan(delta) = 0.045 (eq. E.11)
    assert fr.log_decrement(0.045) == pytest.approx(0.141300172376344, rel=1e-12)
    assert fr.hysteresis_loss_factor(0.141300172376344, 2.5) == pytest.approx(0.176332, rel=1e-5)


def test_semi_axes_and_coefficient_running_wheel_by_hand():
    tyre = fr.Tyre()
    a, b = fr.hertz_semi_axes(3128.0, 0.12625, 0.0675, tyre.E_ef)
    assert a == pytest.approx(0.0112666, rel=1e-5) and b == pytest.approx(0.0185758, rel=1e-5)
    assert fr.rolling_friction_coeff(3128.0, 0.12625) == pytest.approx(0.0048646, rel=1e-4)
    # mu grows as N^(1/3): 1000 N and 10000 N (hand: 0.0033263, 0.0071663)
    mu = fr.rolling_friction_coeff(np.array([1000.0, 10000.0]), 0.12625)
    np.testing.assert_allclose(mu, [0.0033263, 0.0071663], rtol=1e-4)
    assert fr.rolling_friction(3128.0, 0.12625) == pytest.approx(0.0048646 * 3128.0, rel=1e-4)
    # a wheel that does not touch carries no load and has no friction (never negative)
    assert fr.rolling_friction(-50.0, 0.12625) == 0.0


def test_thesis_ellipse_against_exact_hertz_elliptic_integrals():
    tyre = fr.Tyre()
    for Rx in (0.12625, 0.1025, 0.1):
        a, b = fr.hertz_semi_axes(3000.0, Rx, 0.0675, tyre.E_ef)
        ae, be = fr.hertz_semi_axes_exact(3000.0, Rx, 0.0675, tyre.E_ef)
        # the contact area of the approximation is within 1.2 % of Hertz, the long axis within 5 %
        assert a * b == pytest.approx(ae * be, rel=0.012)
        assert b == pytest.approx(be, rel=0.05)
        assert b > a and be > ae
    # circular contact (R_x = R_z = R: crossed cylinders = sphere on a flat): a = (3 N R/(4 E*))^(1/3)
    E_star = tyre.E_ef / 2.0
    a_exact = (3 * 3000.0 * 0.1 / (4 * E_star)) ** (1 / 3)
    ae, be = fr.hertz_semi_axes_exact(3000.0, 0.1, 0.1, tyre.E_ef)
    a, b = fr.hertz_semi_axes(3000.0, 0.1, 0.1, tyre.E_ef)
    assert ae == pytest.approx(a_exact, rel=1e-12) and a == pytest.approx(a_exact, rel=1e-12)
    # the exact ellipse satisfies Hertz's B/A relation: long axis in the direction of the larger radius
    ae, be = fr.hertz_semi_axes_exact(3000.0, 0.12625, 0.0675, tyre.E_ef)
    assert 0.6 < ae / be < 0.7


def test_skf_bearing_moment_by_hand_running_wheel():
    """SKF 32912 at F_r = 1564 N (half a running-wheel load), v = 10 m/s on R_x = 0.12625 m.

    n = 600/(2 pi 0.12625) = 756.38 r/min, d_m = 72.5 mm; phi_ish = 0.981462 (F.3),
    phi_rs = 0.966385 (F.6), G_rr = 2.31e-6 * 72.5^2.38 * 1564^0.31 = 0.604547 (F.7),
    M_rr = 235.489 N mm (F.2); phi_bl = 0.0941100 (F.11), mu_sl = 0.0131050 (F.10),
    M_sl = 0.009 * 72.5^0.82 * 1564 * mu_sl = 6.18576 N mm (F.8-F.9); M = 241.674 N mm.
    """
    brg = fr.Bearing("SKF 32912", 60, 85, 2.31e-6, 10.9, 0.009, 2, 1.8)
    n = fr.wheel_speed_rpm(10.0, 0.12625)
    assert n == pytest.approx(756.380, rel=1e-5)
    assert fr.bearing_moment(1564.0, 0.0, n, brg) == pytest.approx(0.241674, rel=1e-5)
    # the wheel: two bearings at N/2 each, resistance at the tyre = M_total / R_x
    assert fr.wheel_bearing_force(3128.0, 10.0, 0.12625, brg) == pytest.approx(2 * 0.241674 / 0.12625, rel=1e-5)
    # at rest only the sliding term with mu_bl = 0.12 remains: 0.009*72.5^0.82*1564*0.12 = 56.6419 N mm
    assert fr.bearing_moment(1564.0, 0.0, 0.0, brg) == pytest.approx(0.0566419, rel=1e-5)


def test_skf_pivot_with_axial_load_by_hand():
    """SKF 32922 pair, F_r = 3000 N total, F_a = 8000 N on one bearing, omega = 1 rad/s.

    Hand (F.2-F.12, d_m = 120 mm, n = 9.5493 r/min): 1.94400 N m in total.
    """
    brg = fr.Bearing("SKF 32922", 110, 130, 2.31e-6, 10.9, 0.009, 2, 1.7)
    assert fr.pivot_bearing_moment(3000.0, 8000.0, 1.0, brg) == pytest.approx(1.94400, rel=1e-5)
    # symmetric in the sign of the spin and of the loads
    assert fr.pivot_bearing_moment(-3000.0, -8000.0, -1.0, brg) == pytest.approx(1.94400, rel=1e-5)


def test_params_file_and_fast_evaluator_match_plain_functions():
    p = fr.load_friction_params(MODELS / "friction.toml")
    assert p.tyre.E1 == 55e6 and p.pivot_bearing.name == "SKF 32922"
    types = ["running", "running", "guide", "upstop", "guide"]
    model = fr.WheelFrictionModel(types, p)
    N = np.array([3128.0, 0.0, 812.0, 15.0, -40.0])
    mu, P = model.rolling(N)
    for i, t in enumerate(types):
        Rx = p.wheel_radius[t]
        assert P[i] == pytest.approx(float(fr.rolling_friction(N[i], Rx, p.tyre)), rel=1e-12, abs=1e-14)
        for v in (0.0, 3.7, 18.0):
            F = model.bearing(N, v)[i]
            ref = fr.wheel_bearing_force(N[i], v, Rx, p.wheel_bearing[t], p.lubrication, 2)
            assert F == pytest.approx(float(ref), rel=1e-12, abs=1e-14)
    assert P[4] == 0.0 and mu[1] == 0.0


def test_bad_friction_file_names_the_field(tmp_path):
    from coaster_mj.errors import CoasterError
    bad = tmp_path / "friction.toml"
    bad.write_text((MODELS / "friction.toml").read_text().replace('bearing = "SKF 32009"', 'bearing = "SKF 99"', 1))
    with pytest.raises(CoasterError, match="SKF 99"):
        fr.load_friction_params(bad)
    with pytest.raises(CoasterError, match="not found"):
        fr.load_friction_params(tmp_path / "nope.toml")


def test_bearing_resistance_small_next_to_rolling():
    # §2.4.2: bearing friction is small against rolling friction (here ~25 % at a running wheel)
    p = fr.load_friction_params(MODELS / "friction.toml")
    m = fr.WheelFrictionModel(["running"], p)
    _, P = m.rolling(np.array([3128.0]))
    F = m.bearing(np.array([3128.0]), 10.0)
    assert 0.1 < F[0] / P[0] < 0.4
    assert math.isfinite(F[0])
