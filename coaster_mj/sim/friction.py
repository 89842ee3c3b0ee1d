"""Wheel rolling friction (Hertz contact with hysteresis) and SKF bearing friction.

Rolling: thesis §2.4.1, App. E, P = alpha_r 3/16 N/R b = mu N (eq. 2.3-2.4, E.1-E.11).
Bearings: thesis §2.4.2, App. F, SKF M = M_rr + M_sl (eq. 2.5, F.1-F.12, Tables F.1-F.2), in
SKF's units inside, SI outside. Each law is one compiled scalar function, called by the step
loop and, as a numpy ufunc of the same function (:func:`coaster_mj.jit.ufunc`), from Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from coaster_mj.io.toml import read_toml
from coaster_mj.jit import njit, ufunc
from coaster_mj.params import Fields

WHEEL_TYPES = ("running", "guide", "upstop")


# -- Hertz elliptic contact (App. E) -------------------------------------------------------

def effective_modulus(E1: float, nu1: float, E2: float, nu2: float) -> float:
    """E_ef of eq. E.1: 1/E_ef = (1-nu1^2)/(2 E1) + (1-nu2^2)/(2 E2) [Pa]."""
    return 1.0 / ((1.0 - nu1**2) / (2.0 * E1) + (1.0 - nu2**2) / (2.0 * E2))


def effective_radius(Rx: float, Rz: float) -> float:
    """R_ef of eq. E.2: 1/R_ef = 1/R_x + 1/R_z [m] (flat tyre, straight rail, eq. E.3-E.4)."""
    return 1.0 / (1.0 / Rx + 1.0 / Rz)


def ellipticity(Rx: float, Rz: float) -> float:
    """kappa = a/b of the contact ellipse, approximation of eq. E.7 (lambda = min ratio)."""
    lam = min(Rx / Rz, Rz / Rx)
    inv = 1.0 + math.sqrt(math.log(16.0 / lam) / (2.0 * lam)) - math.sqrt(math.log(4.0) + 0.16 * math.log(lam))
    return 1.0 / inv


def semi_axis_factors(Rx: float, Rz: float) -> tuple[float, float]:
    """(a*, b*) of eq. E.5-E.6 for the ellipticity of eq. E.7."""
    k = ellipticity(Rx, Rz)
    a_star = k * math.cbrt(1.0 + 2.0 * (1.0 - k**2) / (math.pi * k**2) - 0.25 * math.log(k))
    return a_star, a_star / k


def hertz_semi_axes(N, Rx: float, Rz: float, E_ef: float):
    """Semi-axes (a, b) [m] of the contact ellipse, b the longest (eq. E.5-E.7):
    a = a* (3 N R_ef / E_ef)^(1/3), b = b* (3 N R_ef / E_ef)^(1/3), N [N] >= 0."""
    a_star, b_star = semi_axis_factors(Rx, Rz)
    c = np.cbrt(3.0 * np.asarray(N, dtype=float) * effective_radius(Rx, Rz) / E_ef)
    return a_star * c, b_star * c


def hertz_semi_axes_exact(N, Rx: float, Rz: float, E_ef: float):
    """Semi-axes (a, b) [m], b the longest, of the exact Hertz solution, the reference for eq.
    E.5-E.7. Johnson, Contact Mechanics (1985) §4.2: gap A x^2 + B y^2, A = 1/(2 R_max),
    B = 1/(2 R_min); e^2 = 1 - (a/b)^2, B/A = ((b/a)^2 E(e) - K(e)) / (K(e) - E(e)),
    b^3 = 3 N (K - E) / (2 pi E* A e^2), E* = E_ef/2 (eq. E.1 carries the factor 2)."""
    A, B = 1.0 / (2.0 * max(Rx, Rz)), 1.0 / (2.0 * min(Rx, Rz))
    if math.isclose(A, B):
        a = np.cbrt(3.0 * np.asarray(N, float) * effective_radius(Rx, Rz) / E_ef)
        return a, a

    def ratio(m):  # m = e^2 (scipy's parameter convention)
        K, E = ellipk(m), ellipe(m)
        return (E / (1.0 - m) - K) / (K - E) - B / A

    m = brentq(ratio, 1e-12, 1.0 - 1e-14, xtol=1e-15, rtol=1e-14)
    K, E = ellipk(m), ellipe(m)
    b = np.cbrt(3.0 * np.asarray(N, float) * (K - E) / (2.0 * math.pi * (E_ef / 2.0) * A * m))
    return b * math.sqrt(1.0 - m), b


def log_decrement(tan_delta: float) -> float:
    """Logarithmic decrement lambda_s from the loss factor tan(delta), solving eq. E.11."""
    return brentq(lambda lam: lam / math.pi / (1.0 - lam**2 / (4.0 * math.pi**2)) - tan_delta,
                  0.0, math.pi, xtol=1e-16, rtol=1e-15)


def hysteresis_loss_factor(lambda_s: float, f_rs: float) -> float:
    """alpha_r = f_rs * alpha_s, alpha_s = (1 - e^-lambda_s) / (1 + e^-lambda_s) (eq. E.10)."""
    return f_rs * (1.0 - math.exp(-lambda_s)) / (1.0 + math.exp(-lambda_s))


@dataclass(frozen=True)
class Tyre:
    """Tyre and rail properties of Table E.1 (polyurethane PPDI on a steel tube)."""

    E1: float = 55.0e6
    nu1: float = 0.48
    E2: float = 200.0e9
    nu2: float = 0.30
    tan_delta: float = 0.045
    f_rs: float = 2.5
    rail_radius: float = 0.0675
    contact_model: str = "thesis"

    @property
    def E_ef(self) -> float:
        return effective_modulus(self.E1, self.nu1, self.E2, self.nu2)

    @property
    def alpha_r(self) -> float:
        return hysteresis_loss_factor(log_decrement(self.tan_delta), self.f_rs)


def rolling_friction_coeff(N, Rx: float, tyre: Tyre = Tyre()):
    """Rolling friction coefficient mu = alpha_r * 3/16 * b / R_x (eq. 2.4, E.9); 0 where N <= 0."""
    N = np.maximum(np.asarray(N, dtype=float), 0.0)
    semi = hertz_semi_axes_exact if tyre.contact_model == "exact" else hertz_semi_axes
    _, b = semi(N, Rx, tyre.rail_radius, tyre.E_ef)
    return tyre.alpha_r * 3.0 / 16.0 * b / Rx


def rolling_friction(N, Rx: float, tyre: Tyre = Tyre()):
    """Rolling resistance P = mu N [N] of one wheel under normal load N [N] (eq. 2.4)."""
    N = np.maximum(np.asarray(N, dtype=float), 0.0)
    return rolling_friction_coeff(N, Rx, tyre) * N


# -- SKF bearing friction (App. F) ---------------------------------------------------------

@dataclass(frozen=True)
class Bearing:
    """Tapered roller bearing, Tables F.1-F.2 (d, D in mm; SKF constants)."""

    name: str
    d: float
    D: float
    R1: float
    R2: float
    S1: float
    S2: float
    Y: float

    @property
    def dm(self) -> float:
        """Mean diameter d_m = 0.5 (d + D) [mm] (eq. F.5)."""
        return 0.5 * (self.d + self.D)


@dataclass(frozen=True)
class Lubrication:
    """Lubricant and SKF model constants of App. F."""

    viscosity: float = 30.0     # mm^2/s
    K_rs: float = 3.0e-8
    K_Z: float = 6.0
    mu_bl: float = 0.12
    mu_EHL: float = 0.002


def wheel_speed_rpm(v, Rx: float):
    """Rotational speed n [r/min] of a wheel of radius R_x rolling at v [m/s] (eq. F.4)."""
    return 60.0 * np.abs(np.asarray(v, dtype=float)) / (2.0 * math.pi * Rx)


# Each SKF formula once, compiled: called by the step loop and, on arrays, through numpy ufuncs
# of the same functions (jit.ufunc); a bearing and the lubricant as records.
BEARING = np.dtype([(n, "f8") for n in ("d", "D", "R1", "R2", "S1", "S2", "Y")])
LUBRICANT = np.dtype([(n, "f8") for n in ("nu", "K_rs", "K_Z", "mu_bl", "mu_EHL")])
@njit
def speed_factors(n, d, D, nu, K_rs, K_Z, mu_bl, mu_EHL):
    """Load-independent SKF factors at speed n [r/min]: (phi_ish phi_rs (nu n)^0.6 [-], mu_sl [-])
    (eq. F.3, F.6, F.10, F.11)."""
    dm = 0.5 * (d + D)
    n = abs(n)
    phi_ish = 1.0 / (1.0 + 1.84e-9 * (n * dm) ** 1.28 * nu**0.64)                       # eq. F.3
    phi_rs = math.exp(-K_rs * nu * n * (d + D) * math.sqrt(K_Z / (2.0 * (D - d))))     # eq. F.6
    phi_bl = math.exp(-2.6e-8 * (n * nu) ** 1.4 * dm)                                  # eq. F.11
    return phi_ish * phi_rs * (nu * n) ** 0.6, phi_bl * mu_bl + (1.0 - phi_bl) * mu_EHL  # eq. F.10


@njit
def bearing_moment_of(Fr, Fa, n, d, D, R1, R2, S1, S2, Y, nu, K_rs, K_Z, mu_bl, mu_EHL):
    """Frictional moment M = M_rr + M_sl [N*m] of one tapered roller bearing (eq. 2.5, F.12).

    Fr, Fa: radial and axial load [N]; n: speed [r/min].
    M_rr = phi_ish phi_rs G_rr (nu n)^0.6, G_rr = R1 dm^2.38 (Fr + R2 Y Fa)^0.31 (F.2, F.7);
    M_sl = G_sl mu_sl, G_sl = S1 dm^0.82 (Fr + S2 Y Fa) (F.8, F.9). SKF gives N*mm.
    """
    Fr, Fa = abs(Fr), abs(Fa)
    rr_speed, mu_sl = speed_factors(n, d, D, nu, K_rs, K_Z, mu_bl, mu_EHL)
    dm = 0.5 * (d + D)
    G_rr = R1 * dm**2.38 * (Fr + R2 * Y * Fa) ** 0.31
    G_sl = S1 * dm**0.82 * (Fr + S2 * Y * Fa)
    return 1e-3 * (rr_speed * G_rr + G_sl * mu_sl)


@njit
def pivot_moment_of(F_radial, F_axial, omega, n_bearings, d, D, R1, R2, S1, S2, Y, nu, K_rs, K_Z, mu_bl, mu_EHL):
    """Frictional moment at the gondola pivot [N*m] (SKF 32922 pair, App. F) at spin rate omega
    [rad/s]: the radial load shared by the n_bearings bearings, the axial one carried by one of
    them (a face-to-face tapered pair: each bearing takes the thrust of one direction)."""
    n, Fr = 60.0 * abs(omega) / (2.0 * math.pi), abs(F_radial) / n_bearings
    loaded = bearing_moment_of(Fr, F_axial, n, d, D, R1, R2, S1, S2, Y, nu, K_rs, K_Z, mu_bl, mu_EHL)
    others = (n_bearings - 1) * bearing_moment_of(Fr, 0.0, n, d, D, R1, R2, S1, S2, Y, nu, K_rs, K_Z, mu_bl,
                                                  mu_EHL)
    return loaded + others


@njit
def pivot_moment_scalar(F_radial, F_axial, omega, brg, lub, n_bearings):
    """:func:`pivot_moment_of` of a BEARING and a LUBRICANT record."""
    return pivot_moment_of(F_radial, F_axial, omega, n_bearings, brg.d, brg.D, brg.R1, brg.R2, brg.S1, brg.S2,
                           brg.Y, lub.nu, lub.K_rs, lub.K_Z, lub.mu_bl, lub.mu_EHL)


@njit
def wheel_bearing_ab(v, Rx, nb, d, D, R1, S1, nu, K_rs, K_Z, mu_bl, mu_EHL):
    """(A, B) of a wheel of radius Rx at car speed v [m/s]: its bearings' resistance at the tyre
    A N^0.31 + B N [N] (eq. F.7, F.9 with F_a = 0, divided by R_x): nb bearings at N/nb each,
    so the sum of G_rr ~ nb^(1-0.31) N^0.31, of G_sl ~ N."""
    dm = 0.5 * (d + D)
    rr_speed, mu_sl = speed_factors(60.0 * abs(v) / (2.0 * math.pi * Rx), d, D, nu, K_rs, K_Z, mu_bl, mu_EHL)
    return 1e-3 * rr_speed * R1 * dm**2.38 * nb ** (1.0 - 0.31) / Rx, 1e-3 * S1 * dm**0.82 * mu_sl / Rx


@njit
def wheel_bearing_coeffs(v, brgs, radius, lub, nb, tidx, A, B):
    """:func:`wheel_bearing_ab` per wheel into A, B: brgs (3,) the BEARING of each wheel type
    (WHEEL_TYPES), radius (3,) their radii, lub the LUBRICANT, tidx each wheel's type."""
    a3 = np.empty(3)
    b3 = np.empty(3)
    for j in range(3):
        b = brgs[j]
        a3[j], b3[j] = wheel_bearing_ab(v, radius[j], nb, b.d, b.D, b.R1, b.S1, lub.nu, lub.K_rs, lub.K_Z,
                                        lub.mu_bl, lub.mu_EHL)
    for w in range(len(tidx)):
        A[w] = a3[tidx[w]]
        B[w] = b3[tidx[w]]


def bearing_vector(b: Bearing) -> np.ndarray:
    """The bearing as a (1,) BEARING record."""
    return np.array([(b.d, b.D, b.R1, b.R2, b.S1, b.S2, b.Y)], dtype=BEARING)


def lubrication_vector(lub: Lubrication) -> np.ndarray:
    """The lubricant as a (1,) LUBRICANT record."""
    return np.array([(lub.viscosity, lub.K_rs, lub.K_Z, lub.mu_bl, lub.mu_EHL)], dtype=LUBRICANT)


def bearing_moment(Fr, Fa, n, brg: Bearing, lub: Lubrication = Lubrication()):
    """:func:`bearing_moment_of` over arrays [N*m] (Fr, Fa [N], n [r/min])."""
    return ufunc(bearing_moment_of)(Fr, Fa, n, *bearing_vector(brg)[0], *lubrication_vector(lub)[0])


def wheel_bearing_force(N, v, Rx: float, brg: Bearing, lub: Lubrication = Lubrication(),
                        n_bearings: int = 2):
    """Bearing resistance at the tyre [N]: the moment of the wheel's bearings / R_x, the radial
    load N shared by its n_bearings bearings (App. F: two tapered roller bearings), no axial load."""
    N = np.maximum(np.asarray(N, dtype=float), 0.0)
    M = n_bearings * bearing_moment(N / n_bearings, 0.0, wheel_speed_rpm(v, Rx), brg, lub)
    return M / Rx


def pivot_bearing_moment(F_radial, F_axial, omega, brg: Bearing, lub: Lubrication = Lubrication(),
                         n_bearings: int = 2):
    """:func:`pivot_moment_of` over arrays [N*m]."""
    return ufunc(pivot_moment_of)(F_radial, F_axial, omega, float(n_bearings), *bearing_vector(brg)[0],
                                             *lubrication_vector(lub)[0])


# -- parameters and the per-wheel laws -----------------------------------------------------

@dataclass(frozen=True)
class FrictionParams:
    """Everything in models/friction.toml."""

    tyre: Tyre
    lubrication: Lubrication
    wheel_radius: dict[str, float]
    wheel_bearing: dict[str, Bearing]
    bearings_per_wheel: int
    pivot_bearing: Bearing
    bearings_at_pivot: int
    v_reg: float
    omega_reg: float


TYRE_RANGES = {   # Table E.1 quantities and the range where eq. E.1-E.11 hold
    "E1": {"gt": 0.0, "unit": "Pa"},           # moduli: eq. E.1 divides by them
    "nu1": {"gt": 0.0, "lt": 0.5},              # Poisson ratio of an isotropic solid (compressible)
    "E2": {"gt": 0.0, "unit": "Pa"},
    "nu2": {"gt": 0.0, "lt": 0.5},
    "tan_delta": {"ge": 0.0, "le": 4.0 / 3.0},  # eq. E.11 solved for lambda_s in [0, pi]
    "f_rs": {"gt": 0.0},                        # empirical compensating factor (App. E), positive
    "rail_radius": {"gt": 0.0, "unit": "m"},
}
CONTACT_MODELS = ("thesis", "exact")
BEARING_KEYS = ("d", "D", "R1", "R2", "S1", "S2", "Y")
LUBRICATION_RANGES = {
    "viscosity": {"gt": 0.0, "unit": "mm^2/s"},
    "K_rs": {"ge": 0.0}, "K_Z": {"gt": 0.0},     # eq. F.6: sqrt(K_Z / ...)
    "mu_bl": {"ge": 0.0}, "mu_EHL": {"ge": 0.0},  # sliding coefficients (eq. F.10)
}


def load_friction_params(path: str | Path) -> FrictionParams:
    """Read and validate models/friction.toml: known tables and keys, every value where its
    formula holds (App. E, F); a bad one is a CoasterError naming the file and the field."""
    f = Fields(path, "friction")
    raw = read_toml(path, "friction parameter file")
    f.only(raw, ("tyre", "wheel", "lubrication", "bearing", "mounting"))
    bearings = {name: _bearing(f, b, f"bearing.{name}", name)
                for name, b in f.table(raw, "bearing").items()}
    tyre = _tyre(f, f.table(raw, "tyre"))
    lt = f.table(raw, "lubrication")
    f.only(lt, LUBRICATION_RANGES, "lubrication")
    lub = Lubrication(**{k: f.number(lt, k, "lubrication", **r) for k, r in LUBRICATION_RANGES.items()})
    wheels = f.table(raw, "wheel")
    f.only(wheels, WHEEL_TYPES, "wheel")
    radius, wheel_brg = {}, {}
    for w in WHEEL_TYPES:
        where = f"wheel.{w}"
        wt = f.table(wheels, w, "wheel")
        f.only(wt, ("radius", "bearing"), where)
        radius[w] = f.number(wt, "radius", where, gt=0.0, unit="m")
        wheel_brg[w] = bearings[f.string(wt, "bearing", where, choices=bearings)]
        _check_contact(f, f"{where}.radius", radius[w], tyre)
    mnt = f.table(raw, "mounting")
    f.only(mnt, ("bearings_per_wheel", "pivot_bearing", "bearings_at_pivot", "v_reg", "omega_reg"), "mounting")
    return FrictionParams(tyre, lub, radius, wheel_brg,
                          # App. F: two tapered roller bearings per axle; beyond 8 is no wheel
                          f.integer(mnt, "bearings_per_wheel", "mounting", ge=1, le=8),
                          bearings[f.string(mnt, "pivot_bearing", "mounting", choices=bearings)],
                          f.integer(mnt, "bearings_at_pivot", "mounting", ge=1, le=8),
                          f.number(mnt, "v_reg", "mounting", gt=0.0, unit="m/s"),
                          f.number(mnt, "omega_reg", "mounting", gt=0.0, unit="rad/s"))


def _tyre(f: Fields, t: dict) -> Tyre:
    f.only(t, (*TYRE_RANGES, "contact_model"), "tyre")
    vals = {k: f.number(t, k, "tyre", **r) for k, r in TYRE_RANGES.items()}
    tyre = Tyre(**vals, contact_model=f.string(t, "contact_model", "tyre", "thesis", choices=CONTACT_MODELS))
    # alpha_r is the fraction of the deformation work not regained (App. E): at most 1
    if not tyre.alpha_r <= 1.0:
        f.fail("tyre.f_rs", f"f_rs x alpha_s = {tyre.alpha_r:.4g} > 1 with tan_delta = {tyre.tan_delta:g}: "
               "the hysteresis loss factor alpha_r (eq. E.10) is a fraction of the work")
    return tyre


def _bearing(f: Fields, b: Any, where: str, name: str) -> Bearing:
    if not isinstance(b, dict):
        f.fail(where, "must be a table")
    f.only(b, BEARING_KEYS, where)
    v = {k: f.number(b, k, where, gt=0.0) for k in BEARING_KEYS}   # SKF constants and sizes are positive
    if not v["D"] > v["d"]:
        f.fail(f"{where}.D", f"outside diameter D = {v['D']:g} mm must exceed the bore d = {v['d']:g} mm")
    return Bearing(name=name, **v)


def _check_contact(f: Fields, field: str, Rx: float, tyre: Tyre) -> None:
    """The ellipticity approximation of eq. E.7 holds only for radius ratios it can take."""
    try:
        ab = semi_axis_factors(Rx, tyre.rail_radius)
        ok = all(isinstance(x, float) and math.isfinite(x) and x > 0 for x in ab)
    except (ValueError, ZeroDivisionError, OverflowError):
        ok = False
    if not ok:
        f.fail(field, f"R_x = {Rx:g} m with rail_radius R_z = {tyre.rail_radius:g} m is outside the range "
               "of the contact ellipse approximation of eq. E.5-E.7")


@njit
def wheel_rolling_coeff(mu1, N):
    """mu = mu1 N^(1/3) (eq. 2.4 with b ~ N^(1/3), eq. E.5-E.6); mu1: mu at N = 1 N; 0 for N <= 0."""
    return mu1 * np.cbrt(N) if N > 0.0 else 0.0


@njit
def wheel_bearing_resistance(A, B, N):
    """A N^0.31 + B N [N] (eq. F.7, F.9 with F_a = 0: SKF moment of the wheel's bearings / R_x)."""
    return A * N**0.31 + B * N if N > 0.0 else 0.0


class WheelFrictionModel:
    """Rolling and bearing resistance of a set of wheels (``wheel_types``: WHEEL_TYPES names).

    :func:`rolling_friction` and :func:`wheel_bearing_force` rearranged: b ~ N^(1/3) (eq.
    E.5-E.6) gives P = k_rr N^(4/3); the wheel's SKF moment is A(n) N^0.31 + B(n) N (eq. F.7,
    F.9 with F_a = 0), A and B of the speed only. The step loop's compiled laws, on arrays.
    """

    def __init__(self, wheel_types, params: FrictionParams):
        self.params = params
        self.types = tuple(wheel_types)
        tyre = params.tyre
        self.radius = np.array([params.wheel_radius[t] for t in self.types])
        # mu at N = 1 N, so that mu(N) = mu1 * N^(1/3)
        self.mu1 = np.array([float(rolling_friction_coeff(1.0, params.wheel_radius[t], tyre))
                             for t in self.types])
        self._tidx = np.array([WHEEL_TYPES.index(t) for t in self.types], dtype=np.intp)
        # the bearing and radius of each wheel type (WHEEL_TYPES order), the lubricant: records
        self.brgs = np.concatenate([bearing_vector(params.wheel_bearing[t]) for t in WHEEL_TYPES])
        self.type_radius = np.array([params.wheel_radius[t] for t in WHEEL_TYPES])
        self.lub = lubrication_vector(params.lubrication)

    def rolling(self, N):
        """(mu, P) per wheel for normal loads N (n_wheels,)."""
        N = np.maximum(N, 0.0)
        mu = ufunc(wheel_rolling_coeff)(self.mu1, N)
        return mu, mu * N

    def bearing_coeffs(self, v: float):
        """(A, B) per wheel at car speed v [m/s]: bearing resistance A N^0.31 + B N [N]."""
        A, B = np.zeros(len(self.types)), np.zeros(len(self.types))
        nb = float(self.params.bearings_per_wheel)
        wheel_bearing_coeffs(float(v), self.brgs, self.type_radius, self.lub[0], nb, self._tidx, A, B)
        return A, B

    def bearing(self, N, v: float):
        """Bearing resistance at the tyre per wheel [N] at car speed v [m/s]."""
        A, B = self.bearing_coeffs(v)
        return ufunc(wheel_bearing_resistance)(A, B, np.maximum(N, 0.0))
