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
