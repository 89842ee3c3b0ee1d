"""Air drag (§2.5, App. G) against the thesis tables and hand computation."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from coaster_mj.errors import CoasterError
from coaster_mj.sim.drag import drag_force, folded_angle, load_drag_model

MODELS = Path(__file__).resolve().parents[1] / "models"
V = [0.0, 3.15, 6.3, 9.4, 13.15, 16.575, 20.0]
CD0 = [1.011, 1.066, 1.070, 1.075, 1.043, 1.124, 1.142]
CD90 = [1.499, 1.571, 1.613, 1.621, 1.636, 1.629, 1.619]
AREA = [1.816, 1.884, 1.969, 2.107, 2.153, 1.983, 1.666]


@pytest.fixture(scope="module")
def model():
    return load_drag_model(MODELS / "drag.toml")


def test_gondola_cd_through_table_2_4(model):
    for v, c0, c90 in zip(V, CD0, CD90, strict=True):
        assert model.gondola_cd(v, 0.0) == pytest.approx(c0, abs=1e-12)
        assert model.gondola_cd(v, math.pi / 2) == pytest.approx(c90, abs=1e-12)
        assert model.gondola_cd(-v, math.pi) == pytest.approx(c0, abs=1e-12)   # travelling backwards


def test_gondola_cd_between_orientations_by_hand(model):
    # cubic with zero slope at 0 and 180 deg: w(t) = 3t^2 - 2t^3, t = alpha/90 deg; at v = 6.3
    assert model.gondola_cd(6.3, math.radians(45)) == pytest.approx((1.070 + 1.613) / 2, abs=1e-12)
    assert model.gondola_cd(6.3, math.radians(30)) == pytest.approx(1.070 + 0.543 * (7 / 27), abs=1e-12)
    assert model.gondola_cd(6.3, math.radians(200)) == pytest.approx(1.070 + 0.543 * (12 / 81 - 16 / 729), abs=1e-12)
    assert model.gondola_cd(6.3, math.radians(135)) == pytest.approx(model.gondola_cd(6.3, math.radians(45)))
    # it is the clamped (zero end slope) cubic spline through 0, 90, 180 deg of §2.5.3
    clamped = CubicSpline([0, 90, 180], [1.070, 1.613, 1.070], bc_type="clamped")
    a = np.linspace(0, 180, 37)
    np.testing.assert_allclose(model.gondola_cd(6.3, np.radians(a)), clamped(a), atol=1e-12)


def test_frontal_area_table_g1_mirrored(model):
    for a, A in zip(range(0, 91, 15), AREA, strict=True):
        for alpha in (a, 180 - a, 180 + a, -a, 360 - a):
            assert model.gondola_area(math.radians(alpha)) == pytest.approx(A, abs=1e-12)
    # scalar and array evaluation agree, and the spline is continuous at the 90 deg mirror
    a = np.radians(np.linspace(-200, 400, 121))
    np.testing.assert_allclose(model.gondola_area(a), [model.gondola_area(float(x)) for x in a], atol=1e-12)
    assert model.gondola_area(math.radians(89.999)) == pytest.approx(model.gondola_area(math.radians(90.001)), abs=1e-4)


def test_drag_forces_reproduce_table_2_4_forces(model):
    # Table 2.4 forces from Ansys (eq. 2.7 gave the C_D): 497.75 N at 20 m/s, 0 deg; 647.21 N at 90 deg
    # (C_D is tabulated to 4 digits: rounding alone is up to 3e-4 of the force)
    assert model.gondola_force(20.0, 0.0) == pytest.approx(497.75, rel=4e-4)
    assert model.gondola_force(20.0, math.pi / 2) == pytest.approx(647.21, rel=4e-4)
    assert model.gondola_force(9.4, math.pi / 2) == pytest.approx(143.17, rel=2e-3)
    # chassis + bogies: 0.5 * 1.2 * 0.8 * 10^2 * 0.386 = 18.528 N
    assert model.chassis_force(10.0) == pytest.approx(18.528, rel=1e-12)
    assert drag_force(0.0, 1.0, 1.0) == 0.0


def test_beyond_table_speed_is_held(model):
    assert model.gondola_cd(25.0, 0.0) == pytest.approx(1.142)
    assert folded_angle(math.radians(100)) == pytest.approx(80.0)


def test_bad_drag_file(tmp_path):
    p = tmp_path / "drag.toml"
    p.write_text((MODELS / "drag.toml").read_text().replace("cd_90 = [1.499, ", "cd_90 = ["))
    with pytest.raises(CoasterError, match="cd_90"):
        load_drag_model(p)
