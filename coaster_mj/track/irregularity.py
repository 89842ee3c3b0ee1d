"""Track irregularities: each rail's lateral and vertical deviation from the design spline.

The thesis idealises the rails as perfect curves (§5, "Modelling wheel-rail contact", and the
safety-factor discussion naming "track irregularities due to production inaccuracies"). This
module is the model of the imperfect track: per rail (left, right) a lateral deviation (along
the track's Left vector) and a vertical one (along its Up vector) as functions of the heartline
arc length s, made of two parts.

1. A stationary Gaussian random profile with a one-sided power spectral density S(Omega) in
   m^2/(rad/m) of the spatial angular frequency Omega = 2 pi / wavelength [rad/m], so that the
   variance is the integral of S over Omega. The form is the German track spectrum used in
   railway vehicle dynamics (ORE/DB spectra for low and high disturbance; W. Zhai, Vehicle-Track
   Coupled Dynamics, Springer 2020, §2.7 "Track irregularity", eq. 2.7.x and its parameter
   table; also Claus & Schiehlen, Vehicle System Dynamics 29 (1998) 1-28 for the same form):

       vertical profile   S_v(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))
       alignment          S_a(Omega) = A_a Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))
       cross level        S_c(Omega) = (A_v / b^2) Omega_c^2 Omega^2
                                       / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2)(Omega^2 + Omega_s^2))

   with S_c the spectrum of the cross-level angle and b half the rail spacing of the spectrum's
   fit. Here the cross level is used as the height difference between the rails,
   dz = 2 b x angle, whose spectrum (2b)^2 S_c no longer depends on b. The rails are then
   left/right vertical = z_v +/- dz/2, lateral = y_a on both (the gauge is not varied: no gauge
   spectrum amplitude is carried here that could be cited; the guide wheels see the alignment).

   A roller-coaster rail tube is a fabricated steel part, far more accurate than ballasted
   railway track; no published coaster irregularity spectrum is known to us. The class is
   therefore a railway spectrum scaled by ``scale`` (amplitudes; the PSD scales with its
   square), and the chosen scale is named as assumed with its reason in the file that sets it.

   Generation: spectral representation with deterministic amplitudes and random phases
   (Shinozuka & Deodatis, Appl. Mech. Rev. 44 (1991) 191-204): on N samples of spacing ds,
   x(s) = sum_k sqrt(2 S(Omega_k) dOmega) cos(Omega_k s + phi_k), Omega_k = k dOmega,
   dOmega = 2 pi / (N ds), phi_k uniform in [0, 2 pi), only inside the modelled band
   [2 pi / lambda_max, 2 pi / lambda_min]. The profile is periodic over N ds (a closed circuit
   has no seam).

2. Discrete defects at the segment joints of the fabricated track: the track is made of
   segments of length L_seg starting at s0; each segment i is surveyed into place with both its
   ends within +/- step/2 of the design line (independently, uniform), per rail and direction,
   and may in addition be tilted about its centre by theta_i ~ U(-kink/2, kink/2) (an angular
   misfit of its flanges). The deviation is then piecewise linear with a jump (the step,
   |step_j| <= step + kink L_seg / 2) and a slope change (the kink,
   |kink_j| <= kink + 2 step / L_seg) exactly at every joint s0 + j L_seg, and nowhere else. A welded or sleeved joint is ground
   out: with ``ramp`` > 0 the two segments' lines are blended over that length centred on the
   joint with the weight (1 - cos(pi u)) / 2, u from 0 to 1 (the profile and its slope stay
   continuous, so a stiff tyre crossing it needs no tiny time step).

Everything is drawn from one ``numpy.random.SeedSequence(seed)``: the same seed gives the same
profile, bit for bit, and the same CSV bytes.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coaster_mj.io import read_toml
from coaster_mj.params import Fields

RAILS = ("left", "right")
DIRECTIONS = ("lateral", "vertical")


@dataclass(frozen=True)
class SpectrumClass:
    """Parameters of the German track spectrum (Zhai 2020, §2.7, table of the German
    high-speed spectra): Omega in rad/m, A in m rad, b in m."""

    name: str
    A_v: float
    A_a: float
    Omega_c: float
    Omega_r: float
    Omega_s: float
    b: float
    note: str


IRREGULARITY_CLASSES = {
    "german_low": SpectrumClass("german_low", A_v=4.032e-7, A_a=2.119e-7, Omega_c=0.8246,
                                Omega_r=0.0206, Omega_s=0.4380, b=0.75,
                                note="German spectrum, low disturbance (Zhai 2020 §2.7)"),
    "german_high": SpectrumClass("german_high", A_v=1.080e-6, A_a=6.125e-7, Omega_c=0.8246,
                                 Omega_r=0.0206, Omega_s=0.4380, b=0.75,
                                 note="German spectrum, high disturbance (Zhai 2020 §2.7)"),
}

COMPONENTS = ("vertical", "alignment", "cross_level")


def psd(component: str, Omega, cls: SpectrumClass, scale: float = 1.0):
    """One-sided target PSD [m^2/(rad/m)] of a component at Omega [rad/m], amplitude ``scale``.

    ``cross_level`` is the rail height difference dz = 2 b x (cross-level angle)."""
    W = np.asarray(Omega, dtype=float) ** 2
    base = cls.Omega_c**2 / ((W + cls.Omega_r**2) * (W + cls.Omega_c**2))
    if component == "vertical":
        out = cls.A_v * base
    elif component == "alignment":
        out = cls.A_a * base
    elif component == "cross_level":
        out = 4.0 * cls.A_v * base * W / (W + cls.Omega_s**2)
    else:
        raise ValueError(f"unknown irregularity component {component!r}")
    return scale**2 * out


@dataclass(frozen=True)
class JointDefects:
    spacing: float        # L_seg [m]
    offset: float         # s0, arc length of the first joint [m]
    step: float           # segment placement tolerance: each end within +/- step/2 [m]
    kink: float           # further segment tilt tolerance: tilts in +/- kink/2 [rad]
    ramp: float = 0.0     # length over which a step is ground out, centred on the joint [m]


@dataclass(frozen=True)
class IrregularitySpec:
    """What the irregularity file holds (see :func:`load_irregularity`)."""

    spectrum: SpectrumClass
    scale: float
    lambda_min: float     # shortest modelled wavelength [m]
    lambda_max: float     # longest modelled wavelength [m]
    ds: float             # sampling step of the profile [m]
    seed: int
    joints: JointDefects | None
    source: str = ""


@dataclass(frozen=True)
class Irregularity:
    """A sampled irregularity of a track of length ``length``: ``s`` (N,) and the deviations
    per rail and direction, each (N,), periodic over the length (s wraps)."""

    spec: IrregularitySpec
    length: float
    s: np.ndarray
    random: dict[tuple[str, str], np.ndarray]     # the spectral part per (rail, direction)
    joint: dict[tuple[str, str], np.ndarray]      # the segment-joint part per (rail, direction)
    components: dict[str, np.ndarray]             # vertical, alignment, cross_level (random part)

    def deviation(self, rail: str, direction: str) -> np.ndarray:
        return self.random[(rail, direction)] + self.joint[(rail, direction)]

    def at(self, rail: str, direction: str, s) -> tuple[np.ndarray, np.ndarray]:
        """(deviation [m], its slope d/ds [-]) at arc lengths s, linear between the samples
        (wrapped on the profile's period)."""
        d = self.deviation(rail, direction)
        ds = self.spec.ds
        x = np.mod(np.asarray(s, dtype=float), self.length) / ds
        i = np.floor(x).astype(int) % len(d)
        j = (i + 1) % len(d)
        f = x - np.floor(x)
        slope = (d[j] - d[i]) / ds
        return d[i] + f * (d[j] - d[i]), slope

    def joint_positions(self) -> np.ndarray:
        j = self.spec.joints
        if j is None:
            return np.zeros(0)
        return np.arange(j.offset, self.length, j.spacing)

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write ``s, rail, lateral, vertical`` (m) for every sample and rail; atomically."""
        path = Path(path)
        lines = ["s_m,rail,lateral_m,vertical_m"]
        for rail in RAILS:
            lat, ver = self.deviation(rail, "lateral"), self.deviation(rail, "vertical")
            lines += [f"{s:.6f},{rail},{a:.9e},{b:.9e}" for s, a, b in zip(self.s, lat, ver, strict=True)]
        tmp = path.with_name(path.name + ".partial")
        tmp.write_text("\n".join(lines) + "\n", encoding="ascii")
        tmp.replace(path)
        return path


def _check_band(f: Fields, spec: IrregularitySpec, length: float) -> None:
    """The modelled band must lie inside what the sampled track can hold."""
    if not spec.lambda_min < spec.lambda_max:
        f.fail("spectrum.lambda_min", f"must be < lambda_max = {spec.lambda_max:g} m, got {spec.lambda_min:g}")
    if spec.lambda_min < 4.0 * spec.ds:
        f.fail("spectrum.lambda_min", f"{spec.lambda_min:g} m is shorter than 4 samples of ds = {spec.ds:g} m "
               "(the sampled profile cannot carry it)")
    if spec.lambda_max > length:
        f.fail("spectrum.lambda_max", f"{spec.lambda_max:g} m is longer than the track ({length:.6g} m): "
               "the band lies outside the sampled track")
    if spec.joints is not None and spec.joints.spacing > length:
        f.fail("joints.spacing", f"{spec.joints.spacing:g} m is longer than the track ({length:.6g} m)")


def load_irregularity(path: str | os.PathLike) -> IrregularitySpec:
    """Read and validate an irregularity file (models/irregularity*.toml).

    [spectrum] class, scale, lambda_min, lambda_max, ds; seed; optional [joints] spacing,
    offset, step, kink. A bad value is one CoasterError naming the file and field."""
    f = Fields(path)
    raw = read_toml(path, "irregularity file")
    return spec_from_dict(raw, f)


def spec_from_dict(raw: dict, f: Fields) -> IrregularitySpec:
    f.only(raw, ("seed", "spectrum", "joints"), notes=True)
    sp = f.table(raw, "spectrum")
    f.only(sp, ("class", "scale", "lambda_min", "lambda_max", "ds"), "spectrum", notes=True)
    cls = IRREGULARITY_CLASSES[f.string(sp, "class", "spectrum", choices=IRREGULARITY_CLASSES)]
    joints = None
    jt = f.table(raw, "joints", required=False)
    if jt:
        f.only(jt, ("spacing", "offset", "step", "kink", "ramp"), "joints", notes=True)
        joints = JointDefects(f.number(jt, "spacing", "joints", gt=0.0, unit="m"),
                              f.number(jt, "offset", "joints", 0.0, ge=0.0, unit="m"),
                              f.number(jt, "step", "joints", ge=0.0, le=LIMITS["joints.step"], unit="m"),
                              f.number(jt, "kink", "joints", ge=0.0, le=LIMITS["joints.kink"], unit="rad"),
                              f.number(jt, "ramp", "joints", 0.0, ge=0.0, le=2.0, unit="m"))
        if joints.ramp >= joints.spacing:
            f.fail("joints.ramp", f"{joints.ramp:g} m must be shorter than the segment spacing {joints.spacing:g} m")
    return IrregularitySpec(
        spectrum=cls,
        scale=f.number(sp, "scale", "spectrum", ge=0.0, le=LIMITS["spectrum.scale"]),
        lambda_min=f.number(sp, "lambda_min", "spectrum", gt=0.0, unit="m"),
        lambda_max=f.number(sp, "lambda_max", "spectrum", gt=0.0, unit="m"),
        ds=f.number(sp, "ds", "spectrum", 0.05, gt=0.0, le=1.0, unit="m"),
        seed=f.integer(raw, "seed", "", ge=0, le=2**63 - 1),
        joints=joints, source=f.source)


#: upper bounds of an irregularity file's amplitudes (the loader's; a scaled profile is held to
#: them too, :func:`scaled_beyond`): 10 x the railway spectrum, 50 mm steps, 50 mrad kinks, far
#: beyond any track a car should run on
LIMITS = {"spectrum.scale": 10.0, "joints.step": 0.05, "joints.kink": 0.05}


def scaled_beyond(spec: IrregularitySpec, factor: float) -> str | None:
    """The first amplitude of ``scaled(spec, factor)`` beyond :data:`LIMITS` as a sentence, or None."""
    vals = {"spectrum.scale": spec.scale}
    if spec.joints is not None:
        vals.update({"joints.step": spec.joints.step, "joints.kink": spec.joints.kink})
    for name, v in vals.items():
        if factor * v > LIMITS[name]:
            return (f"{factor:g} x {name} = {v:g} of {spec.source or 'the irregularity file'} is "
                    f"{factor * v:g}, beyond its range (<= {LIMITS[name]:g})")
    return None


def scaled(spec: IrregularitySpec, factor: float) -> IrregularitySpec:
    """The irregularity ``spec`` with every amplitude times ``factor`` (a sweep's
    ``irregularity_scale``): the spectrum's amplitude scale and the joints' step and kink
    tolerances; wavelengths, spacing, ramp and seed unchanged. The generated profile is linear
    in all three (deterministic spectral amplitudes with seeded phases, uniform draws within the
    tolerances), so :func:`generate` of the result is ``factor`` times the profile of ``spec``
    from the same random numbers, to round-off; 0 gives the design rails."""
    if not (math.isfinite(factor) and factor >= 0.0):
        raise ValueError(f"irregularity amplitude factor must be finite and >= 0, got {factor!r}")
    j = spec.joints
    joints = None if j is None else JointDefects(j.spacing, j.offset, factor * j.step, factor * j.kink, j.ramp)
    return IrregularitySpec(spec.spectrum, factor * spec.scale, spec.lambda_min, spec.lambda_max, spec.ds,
                            spec.seed, joints, spec.source)


def _random_component(rng: np.random.Generator, n: int, ds: float, spec: IrregularitySpec,
                      component: str) -> np.ndarray:
    dOmega = 2.0 * math.pi / (n * ds)
    k = np.arange(n // 2 + 1)
    Omega = k * dOmega
    inband = (Omega >= 2.0 * math.pi / spec.lambda_max * (1 - 1e-12)) & \
             (Omega <= 2.0 * math.pi / spec.lambda_min * (1 + 1e-12)) & (k > 0) & (k < n / 2)
    amp = np.zeros(len(k))
    amp[inband] = np.sqrt(2.0 * psd(component, Omega[inband], spec.spectrum, spec.scale) * dOmega)
    phase = rng.uniform(0.0, 2.0 * math.pi, len(k))      # drawn for every k: fixed stream use
    X = 0.5 * n * amp * np.exp(1j * phase)
    return np.fft.irfft(X, n=n)


def _joint_part(rng: np.random.Generator, s: np.ndarray, length: float, j: JointDefects) -> np.ndarray:
    edges = np.arange(j.offset, length, j.spacing)
    starts = np.concatenate([[0.0], edges]) if edges.size == 0 or edges[0] > 0.0 else edges
    ends = np.concatenate([starts[1:], [length]])
    a = rng.uniform(-0.5 * j.step, 0.5 * j.step, len(starts))     # segment start, placed within tolerance
    b = rng.uniform(-0.5 * j.step, 0.5 * j.step, len(starts))     # segment end
    tilt = rng.uniform(-0.5 * j.kink, 0.5 * j.kink, len(starts))  # the segment's own angular misfit
    centre = 0.5 * (starts + ends)
    e = 0.5 * (a + b)
    th = (b - a) / (ends - starts) + tilt
    seg = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    y = e[seg] + th[seg] * (s - centre[seg])
    if j.ramp > 0.0:     # the step blended over the ramp length centred on the joint, C1
        for k in range(1, len(starts)):
            near = np.abs(s - starts[k]) < 0.5 * j.ramp
            w = 0.5 * (1.0 - np.cos(np.pi * (s[near] - starts[k] + 0.5 * j.ramp) / j.ramp))
            before = e[k - 1] + th[k - 1] * (s[near] - centre[k - 1])
            after = e[k] + th[k] * (s[near] - centre[k])
            y[near] = (1.0 - w) * before + w * after
    return y


def generate(spec: IrregularitySpec, length: float) -> Irregularity:
    """The sampled irregularity of a track of ``length`` [m] (validated against the band)."""
    f = Fields(spec.source or "irregularity")
    if not (math.isfinite(length) and length > 0.0):
        f.fail("length", f"track length must be > 0 m, got {length!r}")
    _check_band(f, spec, length)
    n = max(int(round(length / spec.ds)), 8)
    ds = length / n
    spec = IrregularitySpec(spec.spectrum, spec.scale, spec.lambda_min, spec.lambda_max, ds, spec.seed,
                            spec.joints, spec.source)
    s = np.arange(n) * ds
    seqs = np.random.SeedSequence(spec.seed).spawn(len(COMPONENTS) + 2 * len(DIRECTIONS))
    comp = {c: _random_component(np.random.default_rng(q), n, ds, spec, c)
            for c, q in zip(COMPONENTS, seqs, strict=False)}
    random = {}
    for rail, sgn in zip(RAILS, (1.0, -1.0), strict=True):
        random[(rail, "vertical")] = comp["vertical"] + sgn * 0.5 * comp["cross_level"]
        random[(rail, "lateral")] = comp["alignment"].copy()
    joint = {}
    jseqs = seqs[len(COMPONENTS):]
    for q, key in zip(jseqs, [(r, d) for r in RAILS for d in DIRECTIONS], strict=True):
        joint[key] = (_joint_part(np.random.default_rng(q), s, length, spec.joints)
                      if spec.joints is not None else np.zeros(n))
    return Irregularity(spec, length, s, random, joint, comp)


def octave_bands(lambda_min: float, lambda_max: float) -> list[tuple[float, float]]:
    """Octave bands [f_lo, f_hi] in cycles/m from 1/lambda_max up to 1/lambda_min (the last
    band is cut at 1/lambda_min when the ratio is not a power of two)."""
    lo, top = 1.0 / lambda_max, 1.0 / lambda_min
    out = []
    while lo < top * (1 - 1e-9):
        out.append((lo, min(2.0 * lo, top)))
        lo *= 2.0
    return out


def band_errors(x: np.ndarray, ds: float, component: str, spec: IrregularitySpec,
                nperseg: int | None = None) -> list[dict]:
    """Welch PSD of ``x`` integrated over each octave band of the modelled band, against the
    target's integral: [{f_lo, f_hi, measured, target, err_pct}], variances in m^2."""
    from scipy.integrate import quad
    from scipy.signal import welch

    if nperseg is None:   # resolve the longest wavelength with >= 8 bins in the lowest octave
        nperseg = int(2 ** math.ceil(math.log2(8.0 * spec.lambda_max / ds)))
    f, Pf = welch(x, fs=1.0 / ds, window="hann", nperseg=min(nperseg, len(x)), detrend=False)
    out = []
    for lo, hi in octave_bands(spec.lambda_min, spec.lambda_max):
        m = (f >= lo) & (f < hi)
        measured = float(Pf[m].sum() * (f[1] - f[0]))
        target = quad(lambda fr: 2 * math.pi * float(psd(component, 2 * math.pi * fr, spec.spectrum, spec.scale)),
                      lo, hi, limit=200)[0]
        out.append({"f_lo": lo, "f_hi": hi, "measured": measured, "target": target,
                    "err_pct": 100.0 * (measured - target) / target})
    return out
