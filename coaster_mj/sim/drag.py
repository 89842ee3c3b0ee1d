"""Air drag on the chassis and the spinning gondola (thesis §2.5, App. G; docs/physics.md §3).

F_D = 1/2 rho C_D v^2 A (eq. 2.6, G.1). Chassis: C_D = 0.8, A = 0.386 m^2 (§2.5.1). Gondola:
C_D(v) at 0 and 90 deg from Table 2.4 (not-a-knot splines, App. G.2, G.6), blended as
C_0 + (C_90 - C_0)(3t^2 - 2t^3), t = alpha/90 deg (§2.5.3); A(alpha) from Table G.1, mirrored
about 90 deg. Beyond the tabulated 20 m/s the coefficient is held (App. G.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline

from coaster_mj.io.toml import read_toml
from coaster_mj.jit import njit
from coaster_mj.params import Fields


class PiecewiseCubic:
    """A scipy CubicSpline's pieces (knots ``xa``, per interval [c3, c2, c1, c0] ``ca``) for
    :func:`cubic_at` (clamped to its range), on scalars and arrays."""

    def __init__(self, x, y, bc_type="not-a-knot"):
        spline = CubicSpline(np.asarray(x, float), np.asarray(y, float), bc_type=bc_type)
        self.xa = np.array(spline.x, dtype=float)
        self.ca = np.ascontiguousarray(spline.c.T, dtype=float)

    def __call__(self, x):
        return _each(lambda v: cubic_at(self.xa, self.ca, v), x)


def _each(fn, *args):
    """fn over the elements of the (broadcast) arguments: a float for scalars, else an array."""
    if not any(np.ndim(a) for a in args):
        return fn(*(float(a) for a in args))
    return np.vectorize(fn, otypes=[float])(*args)


@njit
def cubic_at(xs, cs, x):
    """The piecewise cubic (knots xs, coefficients cs) at x, clamped to [xs[0], xs[-1]]."""
    n = len(xs)
    x = min(max(x, xs[0]), xs[n - 1])
    i = 0
    while i < n and xs[i] <= x:      # bisect_right
        i += 1
    i = min(max(i - 1, 0), n - 2)
    h = x - xs[i]
    return ((cs[i, 0] * h + cs[i, 1]) * h + cs[i, 2]) * h + cs[i, 3]


@njit
def folded_deg(alpha):
    """Angle in [0, 90] deg equivalent to alpha [rad] under the gondola's two symmetry planes."""
    a = (alpha * (180.0 / math.pi)) % 180.0
    return 180.0 - a if a > 90.0 else a


@njit
def drag_force(v, cd, area, rho=1.2):
    """F_D = 1/2 rho C_D v^2 A [N] (eq. 2.6), a magnitude; it acts against the travel."""
    return 0.5 * rho * cd * v * v * area


@njit
def gondola_cd(x0, c0, x90, c90, v, alpha):
    """C_D(v, alpha) of the gondola (Table 2.4, §2.5.3): C_0 + (C_90 - C_0)(3t^2 - 2t^3),
    t = the folded angle / 90 deg, C_0 and C_90 the splines over |v|."""
    t = folded_deg(alpha) / 90.0
    w = t * t * (3.0 - 2.0 * t)
    va = abs(v)
    k0, k90 = cubic_at(x0, c0, va), cubic_at(x90, c90, va)
    return k0 + (k90 - k0) * w


@njit
def drag_forces(x0, c0, x90, c90, xa, ca, rho, cd_chassis, area_chassis, v_g, alpha, v_c):
    """(gondola, chassis) drag magnitudes [N] (eq. 2.6): the gondola's at speed v_g and angle
    alpha to the flow (C_D(v, alpha), A(alpha) of Table G.1), the chassis' at v_c."""
    cd = gondola_cd(x0, c0, x90, c90, v_g, alpha)
    return (drag_force(v_g, cd, cubic_at(xa, ca, folded_deg(alpha)), rho),
            drag_force(v_c, cd_chassis, area_chassis, rho))


@dataclass
class DragModel:
    """Drag of chassis and gondola; parameters from models/drag.toml."""

    rho: float
    cd_chassis: float
    area_chassis: float
    cd_0: PiecewiseCubic
    cd_90: PiecewiseCubic
    area: PiecewiseCubic

    def gondola_cd(self, v, alpha):
        """C_D(v, alpha), alpha [rad] the gondola angle to the direction of travel."""
        t = self.kernel_args()
        return _each(lambda a, b: gondola_cd(t.x0, t.c0, t.x90, t.c90, a, b), v, alpha)

    def gondola_area(self, alpha):
        """Frontal area A(alpha) [m^2] (Table G.1, mirrored about 90 deg, period 180 deg)."""
        return self.area(folded_angle(alpha))

    def gondola_force(self, v, alpha):
        """Gondola drag magnitude [N] (eq. 2.6)."""
        t = self.kernel_args()
        return _each(lambda a, b: drag_forces(*t, a, b, 0.0)[0], v, alpha)

    def chassis_force(self, v):
        """Chassis + bogies drag magnitude [N] (eq. 2.6, constant C_D and A)."""
        return drag_force(v, self.cd_chassis, self.area_chassis, self.rho)

    def kernel_args(self) -> DragTable:
        """The arguments of :func:`drag_forces` before the speeds and angle."""
        return DragTable(self.cd_0.xa, self.cd_0.ca, self.cd_90.xa, self.cd_90.ca, self.area.xa, self.area.ca,
                         self.rho, self.cd_chassis, self.area_chassis)


class DragTable(NamedTuple):
    """The drag tables and constants as :func:`drag_forces` takes them (its first arguments)."""

    x0: np.ndarray          # C_D at 0 deg: knots, cubic coefficients
    c0: np.ndarray
    x90: np.ndarray         # C_D at 90 deg
    c90: np.ndarray
    xa: np.ndarray          # frontal area over the angle
    ca: np.ndarray
    rho: float
    cd_chassis: float
    area_chassis: float


def folded_angle(alpha):
    """:func:`folded_deg` of a scalar or an array [deg]."""
    return _each(folded_deg, alpha)


MIN_KNOT_STEP = {"v": 0.1, "alpha_deg": 1.0}   # m/s, deg: the finest spacing of a measured C_D table


def load_drag_model(path: str | Path) -> DragModel:
    """Read and validate models/drag.toml (eq. 2.6: rho > 0, every C_D and area >= 0, so drag never
    turns into thrust; tables on increasing v >= 0 and alpha in [0, 90] deg); a bad field is a
    CoasterError naming the file and the field."""
    f = Fields(path, "drag")
    raw = read_toml(path, "drag parameter file")
    f.only(raw, ("rho", "chassis", "gondola"))
    rho = f.number(raw, "rho", "", gt=0.0, unit="kg/m^3")
    ch = f.table(raw, "chassis")
    f.only(ch, ("cd", "area"), "chassis")
    cd = f.number(ch, "cd", "chassis", ge=0.0)
    area = f.number(ch, "area", "chassis", ge=0.0, unit="m^2")
    g = f.table(raw, "gondola")
    f.only(g, ("v", "cd_0", "cd_90", "alpha_deg", "area"), "gondola")
    # a not-a-knot cubic (App. G.2) needs at least two points; speeds and angles increase
    v = f.numbers(g, "v", "gondola", min_len=2, ge=0.0, increasing=True, unit="m/s")
    alpha = f.numbers(g, "alpha_deg", "gondola", min_len=2, ge=0.0, le=90.0, increasing=True, unit="deg")
    # knots closer than a measurement's resolution make the not-a-knot cubic (App. G.2) blow up
    # between them; the thesis's wind-tunnel points lie 3-4 m/s and 15 deg apart (Table 2.4)
    for key, knots, step, unit in (("v", v, MIN_KNOT_STEP["v"], "m/s"), ("alpha_deg", alpha, MIN_KNOT_STEP["alpha_deg"], "deg")):
        if np.any(np.diff(knots) < step):
            f.fail(f"gondola.{key}", f"knots must lie at least {step:g} {unit} apart (a measured table), got {knots.tolist()}")
    tables = {}
    for key, ref, n in (("cd_0", "v", len(v)), ("cd_90", "v", len(v)), ("area", "alpha_deg", len(alpha))):
        vals = f.numbers(g, key, "gondola", ge=0.0)
        if len(vals) != n:
            f.fail(f"gondola.{key}", f"has {len(vals)} values, gondola.{ref} has {n}")
        tables[key] = vals
    return DragModel(float(rho), float(cd), float(area), PiecewiseCubic(v, tables["cd_0"]),
                     PiecewiseCubic(v, tables["cd_90"]), PiecewiseCubic(alpha, tables["area"]))
