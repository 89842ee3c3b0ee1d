"""The bare car on compliant wheels (coaster_mj/sim/compliant.py: the ride's compiled loop, coaster_mj/sim/contact_loop.py)
against theory.

Each case runs the real MuJoCo car (rail rows off, the contact law at every RK4 stage); the
checks are the wheel-rail study's (scripts/studies/wheel_rail.py), shortened. The ride with
friction, drag and control on compliant wheels: tests/test_contact_loop.py.
"""

from pathlib import Path

import numpy as np
import pytest

from coaster_mj.sim.compliant import CompliantCar
from coaster_mj.sim.contact import contact_params
from coaster_mj.sim.friction import load_friction_params
from coaster_mj.vehicle.definition import load_vehicle
from scripts.studies import wheel_rail as study

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(ROOT / "models" / "spinning_car_realistic.toml")


@pytest.fixture(scope="module")
def contact(vehicle):
    return contact_params(vehicle, load_friction_params(ROOT / "models" / "friction.toml"))


def test_shipped_car_stays_rigid():
    assert load_vehicle(ROOT / "models" / "spinning_car.toml").contact.model == "rigid"


@pytest.mark.slow
def test_static_loads_carry_the_weight_and_rows_are_off(vehicle, contact):
    car = CompliantCar(vehicle, study.straight_track(), contact, s0=50.0, v0=0.0)
    assert not car.data.eq_active[:car.sim.n_rows].any()
    assert car.data.nefc == 0
    car.run(1500)
    N = car.step_N
    weight = car.car_mass() * 9.81
    assert N[:, 0].sum() == pytest.approx(weight, rel=2e-3)      # residual heave of the settling
    assert np.all(N[:, 1] == 0.0) and np.all(N[:, 2] == 0.0)     # up-stops and guides in their play


@pytest.mark.slow
def test_bounce_frequency_against_theory(vehicle, contact):
    r = study.bounce_check(vehicle, contact, short=True)
    assert r["bounce_hz_decay"] == pytest.approx(r["bounce_hz_theory"], rel=0.03)
    assert 0.02 < r["bounce_zeta"] < 0.025        # tan_delta / 2 by construction of alpha


@pytest.mark.slow
def test_liftoff_newton_balance_and_play(vehicle, contact):
    r = study.liftoff_check(vehicle, contact, short=True)
    assert r["liftoff_min_running_N"] == 0.0 and r["liftoff_max_upstop_N"] > 1000.0
    assert r["liftoff_newton_rms_pct"] <= 0.5
    assert abs(r["play_travel_err_pct"]) <= 5.0


@pytest.mark.slow
def test_energy_lost_equals_damping_work(vehicle, contact):
    r = study.energy_check(vehicle, contact, short=False)     # 4 s: the work well above the start's residue
    assert r["damping_work_J"] > 1.0             # the irregular rails do make the tyres work
    assert r["energy_balance_err_pct"] <= 1.0


@pytest.mark.slow
def test_base_excitation_in_the_linear_range(vehicle, contact):
    """1-DOF base-excitation transmissibility: 0.5 mm at half the bounce frequency, and 0.1 mm
    at twice it (at 0.5 mm the modulated Hertz stiffness drives a parametric resonance of the
    bounce, scripts/studies/wheel_rail.py)."""
    b = study.bounce_check(vehicle, contact, short=True)
    low = study.transmissibility_check(vehicle, contact, b["bounce_hz_theory"], b["bounce_zeta"], short=False,
                                       ratios=(0.5,))
    high = study.transmissibility_check(vehicle, contact, b["bounce_hz_theory"], b["bounce_zeta"], short=False,
                                        ratios=(2.0,), amplitude=1.0e-4)
    assert abs(low["transmissibility_err_pct"][0]) <= 5.0, low
    assert abs(high["transmissibility_err_pct"][0]) <= 5.0, high
    assert low["transmissibility_linear"] == [True] and high["transmissibility_linear"] == [True]


def test_where_the_linear_base_excitation_theory_cannot_hold():
    """The study's linear-range criteria against hand computation (bounce 12.85 Hz, zeta 0.0225,
    3 mm play, 2.26 mm static penetration, wavelength 1/6 m): at resonance 0.5 mm gives
    w^2 Y / (2 zeta) = 72.4 m/s^2 = 7.4 g (> 1 g: lift-off) and Y / (2 zeta) = 11.1 mm of
    relative motion (> 3 mm: up-stop strikes); at 2x the relative motion 4 Y / sqrt(9 + 0.0081)
    = 0.666 mm modulates k ~ delta^1/2 by 0.666 / 4.52 = 14.7 % > 4 zeta = 9 % (parametric
    resonance), 0.1 mm by 3.0 % (linear); at 0.5x, 0.5 mm is linear (0.11 g, 0.17 mm)."""
    f, z, lam, play, d0 = 12.85, 0.0225, 1.0 / 6.0, 3.0e-3, 2.26e-3
    res = study._not_linear(1.0, f, z, 5e-4, lam, play, d0)
    assert len(res) == 2 and "7.39 g" in res[0] and "lift off" in res[0] and "11.1 mm" in res[1], res
    assert (2 * np.pi * f) ** 2 * 5e-4 / (2 * z) / 9.81 == pytest.approx(7.39, abs=0.01)
    res = study._not_linear(2.0, f, z, 5e-4, lam, play, d0)
    assert len(res) == 1 and "14.7 %" in res[0] and "parametric" in res[0], res
    assert study._not_linear(2.0, f, z, 1e-4, lam, play, d0) == []
    assert study._not_linear(0.5, f, z, 5e-4, lam, play, d0) == []
    assert study._relative_motion(1.0, z, 5e-4) == pytest.approx(5e-4 / (2 * z), rel=1e-12)
