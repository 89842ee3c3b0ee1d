"""Compliant wheel-rail contact law (coaster_mj/sim/contact.py) against hand computation."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.special import ellipe, ellipk

from coaster_mj.errors import CoasterError
from coaster_mj.sim.contact import (
    alpha_from_loss_factor,
    contact_params,
    hertz_constant,
    linear_stiffness,
    static_penetration,
    wheel_force,
    wheel_forces,
    wheel_set_penetrations,
)
from coaster_mj.sim.friction import hertz_semi_axes_exact, load_friction_params
from coaster_mj.vehicle.definition import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
FRICTION = ROOT / "models" / "friction.toml"
E_EF = 2.0 / ((1 - 0.48**2) / 55.0e6 + (1 - 0.30**2) / 200.0e9)    # eq. E.1, Table E.1


def test_sphere_limit_is_classical_hertz():
    """R_x = R_z = R: crossed cylinders of equal radii touch as a sphere of radius R on a
    flat (gap r^2 / (2 R)), N = 4/3 E* sqrt(R) delta^1.5 (Johnson eq. 4.23)."""
    R = 0.1
    K = hertz_constant(R, R, E_EF)
    assert K == pytest.approx(4 / 3 * (E_EF / 2) * math.sqrt(R), rel=1e-12)
    # and the elliptic branch tends to it
    assert hertz_constant(R * (1 + 1e-6), R, E_EF) == pytest.approx(K, rel=1e-5)


def test_running_wheel_against_hand_computation():
    """Running tyre (R_x = 0.12625 m) on the tube (R_z = 0.0675 m): the approach from Johnson
    §4.2 worked by hand at N = 2600 N, and the semi-axes of friction.py's exact solution."""
    Rx, Rz, N = 0.12625, 0.0675, 2600.0
    K = hertz_constant(Rx, Rz, E_EF)
    delta = static_penetration(K, N)
    # hand: semi-axes from the independent friction.py solver, delta = 3 N K(e) / (2 pi c E*)
    d_minor, c_major = hertz_semi_axes_exact(N, Rx, Rz, E_EF)
    m = 1 - (d_minor / c_major) ** 2
    delta_hand = 3 * N * ellipk(m) / (2 * math.pi * c_major * E_EF / 2)
    assert delta == pytest.approx(delta_hand, rel=1e-9)
    # and the geometric identity of the Hertz gap: delta = A c^2 + ... (Johnson eq. 4.40)
    E, Kk = ellipe(m), ellipk(m)
    A = 1 / (2 * Rx)
    assert A == pytest.approx((3 * N / (2 * math.pi * c_major * d_minor)) / (E_EF / 2) * d_minor
                              / (m * c_major**2) * (Kk - E), rel=1e-9)
    # a few mm under a quarter of the car's weight: the scale of a polyurethane tyre
    assert 1.0e-3 < delta < 3.0e-3
    assert linear_stiffness(K, N) == pytest.approx(1.5 * N / delta, rel=1e-12)


def test_hunt_crossley_force_by_hand():
    K, alpha = 3.0e7, 0.3
    assert wheel_force(0.002, 0.01, K, alpha) == pytest.approx(K * 0.002**1.5 * (1 + 1.5 * 0.3 * 0.01), rel=1e-14)
    assert wheel_force(0.002, 0.0, K, alpha) == pytest.approx(K * 0.002**1.5, rel=1e-14)
    assert wheel_force(-1e-4, -5.0, K, alpha) == 0.0           # not touching
    assert wheel_force(0.0, 1.0, K, alpha) == 0.0
    assert wheel_force(0.001, -10.0, K, alpha) == 0.0          # separating faster than 1 / (1.5 alpha): no pull
    d = np.array([-1e-3, 0.0, 1e-3, 2e-3])
    v = np.array([0.1, 0.1, -0.1, 0.2])
    np.testing.assert_array_equal(wheel_forces(d, v, K, alpha), [wheel_force(a, b, K, alpha) for a, b in zip(d, v, strict=True)])


def test_hunt_crossley_dissipation_equals_loss_factor():
    """alpha from tan(delta): the linearised damping c = 3/2 alpha N0 equals eta k / omega."""
    K, N0, eta, omega = 3.0e7, 2600.0, 0.045, 80.0
    alpha = alpha_from_loss_factor(eta, K, N0, omega)
    assert 1.5 * alpha * N0 == pytest.approx(eta * linear_stiffness(K, N0) / omega, rel=1e-12)


def test_wheel_set_penetrations_and_play():
    out = np.zeros((3, 2))
    pv, pl = 0.004, 0.006
    wheel_set_penetrations(-0.002, 0.1, 0.0, 0.0, 1.0, pv, pl, out)        # 2 mm into the running wheel
    np.testing.assert_allclose(out, [[0.002, -0.1], [-0.006, 0.1], [-0.003, 0.0]])
    wheel_set_penetrations(0.005, 0.0, -0.004, -0.2, 1.0, pv, pl, out)      # lifted through the play, moved right
    np.testing.assert_allclose(out[1], [0.001, 0.0])
    np.testing.assert_allclose(out[2], [0.001, 0.2])                       # left rail: guide outside, touches
    wheel_set_penetrations(0.0, 0.0, -0.004, -0.2, -1.0, pv, pl, out)       # right rail: moving away
    np.testing.assert_allclose(out[2], [-0.007, -0.2])


def _compliant_file(tmp_path, contact: str, vehicle_extra: str = 'contact = "compliant"') -> Path:
    text = (ROOT / "models" / "spinning_car.toml").read_text()
    text = text.replace('name = "spinning_car"', f'name = "spinning_car"\n{vehicle_extra}', 1)
    p = tmp_path / "car.toml"
    p.write_text(text + "\n" + contact)
    return p


CONTACT = """[contact]
play_vertical = 4.0
play_lateral = 6.0
hunt_crossley_alpha = 0.3
[contact.wheel_sets.rr_2]
play_vertical = 8.0
"""


def test_vehicle_file_contact(tmp_path):
    rigid = load_vehicle(ROOT / "models" / "spinning_car.toml")
    assert rigid.contact.model == "rigid"
    v = load_vehicle(_compliant_file(tmp_path, CONTACT))
    c = v.contact
    assert c.model == "compliant" and len(c.play_vertical) == 8
    assert c.play_vertical[("fl", 1)] == pytest.approx(0.004)
    assert c.play_vertical[("rr", 2)] == pytest.approx(0.008)
    assert c.play_lateral[("rr", 2)] == pytest.approx(0.006)
    p = contact_params(v, load_friction_params(FRICTION))
    assert p.K["running"] == pytest.approx(hertz_constant(0.12625, 0.0675, E_EF), rel=1e-12)
    assert p.K["upstop"] == pytest.approx(hertz_constant(0.1, 0.0675, E_EF), rel=1e-12)


@pytest.mark.parametrize("contact, field", [
    (CONTACT.replace("play_vertical = 4.0", "play_vertical = -1.0"), "contact.play_vertical"),
    (CONTACT.replace("play_vertical = 8.0", "play_vertical = -0.5"), "contact.wheel_sets.rr_2.play_vertical"),
    (CONTACT.replace("hunt_crossley_alpha = 0.3", "hunt_crossley_alpha = 0.3\nstiffness_scale = 0.0"),
     "contact.stiffness_scale"),
    (CONTACT.replace("rr_2", "rr_3"), "contact.wheel_sets"),
    (CONTACT.replace("play_lateral = 6.0\n", ""), "contact.play_lateral"),
    ("", "contact"),
])
def test_bad_contact_input_names_the_field(tmp_path, contact, field):
    with pytest.raises(CoasterError) as e:
        load_vehicle(_compliant_file(tmp_path, contact))
    msg = str(e.value)
    assert "\n" not in msg and f": {field}" in msg, msg


def test_unknown_contact_model(tmp_path):
    with pytest.raises(CoasterError, match=r"vehicle\.contact: unknown value 'springy'"):
        load_vehicle(_compliant_file(tmp_path, "", 'contact = "springy"'))


def _realistic_copy(tmp_path, irregularity=None, replace=()):
    """The shipped realistic vehicle beside its irregularity file in tmp_path, edited."""
    text = (ROOT / "models" / "spinning_car_realistic.toml").read_text()
    for a, b in replace:
        assert a in text
        text = text.replace(a, b)
    (tmp_path / "car.toml").write_text(text)
    irr = (ROOT / "models" / "irregularity.toml").read_text()
    for a, b in irregularity or ():
        assert a in irr
        irr = irr.replace(a, b)
    (tmp_path / "irregularity.toml").write_text(irr)
    return tmp_path / "car.toml"


@pytest.mark.parametrize("irregularity, replace, field", [
    ((('class = "german_low"', 'class = "swiss_medium"'),), (), "spectrum.class"),
    ((("lambda_max = 20.0", "lambda_max = 5000.0"),), (), "spectrum.lambda_max"),
    ((), (("play_vertical = 3.0", "play_vertical = -1.0"),), "contact.play_vertical"),
    ((), (("stiffness_scale = 1.0\n", "stiffness_scale = 0.0\n"),), "contact.stiffness_scale"),
])
def test_the_ride_names_a_bad_contact_field(tmp_path, irregularity, replace, field):
    """coaster-mj simulate of a compliant vehicle: bad contact or irregularity input is one line
    naming the field, exit status 2, no output (an unknown class, a PSD band longer than the
    sampled track, a negative play, a zero stiffness)."""
    import subprocess
    import sys

    car = _realistic_copy(tmp_path, irregularity, replace)
    r = subprocess.run([sys.executable, "-m", "coaster_mj.cli", "simulate", "--vehicle", str(car), "--config", "1",
                        "--out", str(tmp_path / "out"), "--quiet"], capture_output=True, text=True)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and field in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out" / "summary.json").exists()
