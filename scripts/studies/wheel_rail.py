#!/usr/bin/env python3
"""Wheel-rail study: the car on compliant wheels (coaster_mj/sim/contact_loop.py, in the one compiled ride loop) against theory and against
the rigid ride, and the irregularity generator (coaster_mj/track/irregularity.py).

    python -m scripts.studies.wheel_rail [--short] [--vehicle models/spinning_car_realistic.toml] [--out DIR]

Checks, each printed and gathered in the last-line JSON:

- ``psd_band_err_pct_max``: Welch PSD of a generated 2 km profile of models/irregularity.toml
  against the target, worst octave band of the modelled band, over its three components.
- ``bounce_hz_theory`` / ``bounce_hz_decay``: the heave frequency from the running wheels'
  linearised Hertz stiffness at their static loads and the car's mass, against a free decay
  (straight level track, car released 0.3 mm below its static position).
- ``transmissibility_err_pct``: straight level track, 0.5 mm harmonic vertical irregularity on
  both rails at excitation frequencies 0.5, 1 and 2 times the bounce frequency: the beam CoM's
  steady vertical acceleration amplitude against the 1-DOF base-excitation transmissibility
  (linearised stiffness, linearised Hunt-Crossley damping). The wavelength 1/6 m puts all eight
  wheel sets in phase (wheel stations 0.5 m and 2.334 m apart: 3 and 14.004 wavelengths), so
  the car is excited in heave only; the speed sets the frequency. The bare car runs free (no
  speed control), so the power its tyres dissipate slows it: the response is fitted at the
  phase of the base motion its wheels actually see, 2 pi s(t) / lambda of a wheel set's rail
  s, and the theory taken at the fit window's measured frequency ratio
  (``transmissibility_detail``: ``ratio_measured``, ``speed_change_pct``). A fit at the start
  speed's fixed frequency cancels over a window whose phase has slipped by cycles (at 1x the car
  loses ~20 % of its speed in 6 s). ``transmissibility_linear`` says per ratio whether the
  linear theory can hold at all (``why_not_linear``, :func:`_not_linear`): the tyre is not
  linear at this amplitude. At 1x the theory's 7.4 g response cannot be transmitted by running
  wheels that cannot pull, and its 11 mm relative motion is beyond the 3 mm up-stop play, so
  the car lifts off and strikes its up-stops (vibro-impact: no linear resonance to measure). At
  2x the base motion modulates the Hertz stiffness (k ~ delta^1/2: eps = z / (2 delta0) =
  15 % for the 0.67 mm relative motion on the 2.26 mm static penetration) at twice the bounce
  frequency, beyond the 4 zeta = 9 % threshold of a principal parametric (Mathieu) resonance:
  the free bounce grows over seconds beside the forced response. The 2x case is therefore also
  run at 0.1 mm (eps 3 %: linear), ``transmissibility_err_pct_2x_at_0.1mm``.
- ``liftoff_newton_rms_pct`` / ``play_travel_err_pct``: a Gaussian crest whose top puts -0.5 g
  on the car: the car's Newton balance (momentum change per step against every wheel force
  and gravity, RMS), and the wheel set's travel between running-wheel and up-stop contact
  (follower height over the rail from the track API, less both Hertz penetrations) against
  the play.
- ``energy_balance_err_pct``: straight level track with the shipped irregularity, 15 m/s, no
  friction or drag: the energy lost against the contact and slide damping work.

The bare car above is the ride's own compiled loop without its ride forces
(coaster_mj.sim.compliant.CompliantCar). The ride comparisons are full cycles of the ride
(section control, friction, drag, pivot friction) on tracks/spinner, config 1, all through the one
compiled ride loop in one process, each compared with the rigid ride at the same heartline s
while the car moves (the rides' timing differs by milliseconds from the start on the tyres):

- ``stiff_limit_speed_pct`` / ``stiff_limit_pivot_rms_pct``: tyre stiffness x 1000, no play
  (the rigid rows have none), the Hunt-Crossley alpha x 10 (the damping ratio kept, c ~ sqrt(k m)),
  design rails, dt = STIFF_DT = 0.25 ms: the 6.4 kg running wheels on their slides carry the
  guide contacts, whose stiff-tyre mode (~850 Hz) leaves RK4's stable range at 0.5 ms (the car
  chattered and stalled there). ``stiff_limit_cause`` (:func:`stiff_limit_cause`) gives what
  separates the two in this limit. Both cars measure each wheel against the same rail curves
  (the RailSet both the rows and the contact project onto), whose gauge is constant to
  ``rail_gauge_range_mm``. The car itself does not fit curved rails exactly: each bogie's two
  wheel stations, 0.5 m apart, sit on a chord of its rail, and the chords of the inner and
  outer rail are inset by different sagittas a^2 / (2 R), a^2 (g / 2) kappa^2 less distance
  between the bogie hinges (a = 0.25 m, g = 0.9 m: 0.38 mm at the track's tightest R = 8.6 m).
  The thesis's lateral slides of the front-right and rear-left running wheels (§2.3.1) take
  this up freely in the rigid ride (``rigid_slide_travel_max_mm``: its slides follow kappa^2
  with 26-33 mm m^2 against a^2 g / 2 = 28 mm m^2, 59-68 % of their variance, the rest from the
  vertical curvature and twist), and its rows guide each axle on one rail, bilaterally. The
  compliant car's guide wheels are unilateral, one outside each rail; the slide-side guide wheel
  pushes through its slide, whose spring (contact_loop.SLIDE_STIFFNESS, 1e6 N/m) must carry
  that side's guide load. With no play and stiff tyres the slide's travel therefore becomes a
  spring preload of both guide wheels of the station (up to 1e6 N/m x 0.5 mm), and the pair
  alternates between clamping and one wheel (``guide_pair_both_loaded_fraction``), a contact
  that opens and closes on stiff tyres; its rolling and bearing resistance adds to the guide
  wheels' (``extra_wheel_resistance_N``, running wheels unchanged), which costs the speed, and
  the pivot differences sit mostly above 2 Hz. The two models differ in this limit by their
  guide mechanism, not by an error of either. The slide spring sets the preload and the slide
  side's guidance together (the cycle's first 60 s): 1e7 N/m clamps 0.44-0.56 kN mean per pair
  and loses 2.7 % speed RMS, the guide wheels' extra friction work predicting the speed gap at
  s = 100 m to 1 % (-0.289 against -0.286 m/s measured); 1e5 N/m all but removes the preload
  (1-6 N mean) but guides the slide side softly: speed 0.97 %, pivot 15.7 % RMS; the nominal
  lateral play lets the stiff guide wheels impact;
- ``smooth_mean_pivot_pct``: nominal tyres, design rails: the mean pivot force;
- ``ratio_compliant_to_rigid_wall``: the realistic ride's (nominal tyres, the shipped
  irregularity) stepping wall time over the rigid ride's, both at the vehicle files' dt = 1 ms;
- ``amplification`` (peak factors, realistic / rigid: coaster_mj.loads.dynamics) and
  ``sweep_factors``: the same with every irregularity amplitude x 0.5 / x 2, the tyre stiffness
  x 0.5 / x 2 and the play 1 / 6 mm.

Result (models/spinning_car_realistic.toml, tracks/spinner): PSD worst octave 10.1 %; bounce
12.848 Hz (theory) / 12.807 Hz (decay); transmissibility at 0.5x -0.09 %, at 1x -24 % against
the theory at the measured ratio 0.884 (not linear: lift-off and up-stop strikes, see above;
a fit at the start speed's fixed frequency reads -99.96 %), at 2x +19 % at 0.5 mm (parametric resonance) and
+0.9 % at 0.1 mm; lift-off Newton 0.0009 % RMS, play travel -0.40 %; energy 0.27 %; stiff
limit over the full cycle: speed 0.36 % RMS (0.43 % max), pivot 1.35 % RMS, mean pivot 0.04 %,
above the 0.1 % and 1 % asked, by the guide mechanism (``stiff_limit_cause``; over the cycle's
first 60 s: rail gauge constant to 0.049 mm, rigid slide travel up to 0.50 mm, guide-pair
preload 34 N mean and 416 N peak, both wheels of a pair loaded 20 % of the time, +1.93 N guide
resistance, running wheels -0.02 N; the speed gap it predicts at s = 100 m, -0.0175 m/s, is
the measured -0.0163 m/s; the pivot difference 2.1 % RMS there, 0.5 % below 2 Hz); smooth mean
pivot 0.045 %. Amplification, full cycle: peak pivot 1.04, front 1.06, rear 1.04, running
wheel load 1.18, EN 13814 utilisation 1.00 (its 0.1 g levels), all below EN 13814's 1.44; the
running wheel loads' RMS about their mean 867 N, above 5 Hz 272 N (rigid 18 N), dominant at
10.2 Hz. Wall times: docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from coaster_mj.loads import dynamics
from coaster_mj.sim.compliant import CompliantCar
from coaster_mj.sim.contact import ContactParams, contact_params, linear_stiffness, static_penetration
from coaster_mj.sim.friction import load_friction_params
from coaster_mj.sim.options import load_ride_params
from coaster_mj.track.irregularity import COMPONENTS, band_errors, generate, load_irregularity
from coaster_mj.track.irregularity import scaled as scaled_irregularity
from coaster_mj.track.shapes import frames_from_tangent
from coaster_mj.track.track import Track, load_track
from coaster_mj.vehicle.definition import load_vehicle

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = ROOT / "models" / "spinning_car_realistic.toml"
FRICTION = ROOT / "models" / "friction.toml"
IRREGULARITY = ROOT / "models" / "irregularity.toml"
SPINNER = ROOT / "tracks" / "spinner"
G = 9.81
STIFF_DT = 2.5e-4     # s: the stiff limit's step (module text)
SHORT_RIDE_S = 10.0  # s: the --short smoke run rides the station exit and the lift's foot only


def straight_track(length: float = 200.0) -> Track:
    n = int(length) + 1
    x = np.linspace(0.0, length, n)
    pos = np.c_[x, np.zeros(n), np.zeros(n)]
    return Track.from_frames(pos, *frames_from_tangent(np.tile([1.0, 0.0, 0.0], (n, 1))), gauge=0.9)


def crest_track(height: float, sigma: float, length: float = 120.0) -> Track:
    """Level, a Gaussian crest z = H exp(-(x - L/2)^2 / (2 sigma^2)), level again."""
    n = int(length * 4) + 1
    x = np.linspace(0.0, length, n)
    u = (x - 0.5 * length) / sigma
    z = height * np.exp(-0.5 * u**2)
    dz = -u / sigma * z
    pos = np.c_[x, np.zeros(n), z]
    tan = np.c_[np.ones(n), np.zeros(n), dz]
    return Track.from_frames(pos, *frames_from_tangent(tan), gauge=0.9, ds=0.5)


def scaled(cp: ContactParams, factor: float) -> ContactParams:
    return ContactParams({k: v * factor for k, v in cp.K.items()}, cp.alpha, cp.play_vertical, cp.play_lateral,
                         cp.stiffness_scale * factor)


# ------------------------------------------------------------------------------------------
def psd_check(length: float = 2000.0) -> dict:
    spec = load_irregularity(IRREGULARITY)
    irr = generate(spec, length)
    worst = {c: max(abs(b["err_pct"]) for b in band_errors(irr.components[c], irr.spec.ds, c, irr.spec))
             for c in COMPONENTS}
    return {"psd_band_err_pct_max": max(worst.values()), "psd_band_err_pct": worst}


def _settled(veh, track, cp, v0, s0=50.0, irregularity=None, irr_ds=1.0, t_settle=0.0, **kw) -> CompliantCar:
    irr = None if irregularity is None else (irregularity, irr_ds, track.length)
    car = CompliantCar(veh, track, cp, config=1, s0=s0, v0=v0, irregularity=irr, **kw)
    car.run(int(round(t_settle / car.dt)))
    return car


def bounce_check(veh, cp, short: bool) -> dict:
    track = straight_track()
    car = _settled(veh, track, cp, 0.0, t_settle=1.0 if short else 3.0)
    N0 = car.step_N[:, 0].copy()
    k = sum(linear_stiffness(cp.K["running"], n) for n in N0)
    m = car.car_mass()
    f_theory = math.sqrt(k / m) / (2 * math.pi)
    b = car._b_beam
    qa = car.index.joint_qpos["base"]
    car.data.qpos[qa + 2] -= 3.0e-4
    car.data.qvel[:] = 0.0
    z = []
    for _ in range(int(1.0 / car.dt)):
        car.step()
        z.append(car.data.xipos[b][2])
    z = np.array(z) - np.mean(z[len(z) // 2:])
    i = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
    tc = (i - z[i] / (z[i + 1] - z[i])) * car.dt
    f_decay = 1.0 / float(np.mean(np.diff(tc[:8])))
    c = 1.5 * cp.alpha * float(N0.sum())
    zeta = c / (2 * math.sqrt(k * m))
    return {"bounce_hz_theory": f_theory, "bounce_hz_decay": f_decay, "bounce_zeta": zeta,
            "static_running_loads_N": N0.round(1).tolist(), "k_heave_N_per_m": k, "mass_kg": m}


def _relative_motion(r: float, zeta: float, Y: float) -> float:
    """Linear amplitude of the car's motion relative to its rail [m] under base motion Y at the
    frequency ratio r: Y r^2 / sqrt((1 - r^2)^2 + (2 zeta r)^2)."""
    return Y * r * r / math.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2)


def _not_linear(r: float, f_n: float, zeta: float, Y: float, lam: float, play: float, delta0: float) -> list[str]:
    """Why the 1-DOF linear base-excitation theory cannot hold for the tyres at ratio r (empty:
    it can): (1) its acceleration amplitude above 1 g, which the running wheels, unable to pull,
    cannot transmit (they unload); (2) its relative motion beyond the vertical play (the up-stop
    wheels strike); (3) near r = 2, the Hertz stiffness k ~ delta^(1/2) modulated by
    eps = z / (2 delta0) beyond 4 zeta, the threshold of the principal parametric (Mathieu)
    resonance, whose instability tongue is r = 2 (1 +/- eps / 4) (small eps)."""
    w = 2 * math.pi * r * f_n
    acc = w * w * Y * math.sqrt(1 + (2 * zeta * r) ** 2) / math.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
    rel = _relative_motion(r, zeta, Y)
    eps = rel / (2.0 * delta0)
    out = []
    if acc > G:
        out.append(f"theory {acc / G:.2f} g > 1 g: the running wheels lift off")
    if rel > play:
        out.append(f"relative motion {rel * 1e3:.1f} mm > the {play * 1e3:g} mm play: the up-stops strike")
    if abs(r - 2.0) < 0.5 * min(eps, 1.0) and eps > 4 * zeta:
        out.append(f"stiffness modulation {100 * eps:.1f} % > 4 zeta = {400 * zeta:.1f} % at twice the bounce "
                   "frequency: parametric resonance")
    return out


def transmissibility_check(veh, cp, f_n: float, zeta: float, short: bool, ratios=(0.5, 1.0, 2.0),
                           amplitude: float = 5.0e-4) -> dict:
    lam, Y = 1.0 / 6.0, amplitude
    track = straight_track(120.0)
    ds = lam / 60.0
    n = int(round(track.length / ds))
    s = np.arange(n) * ds
    prof = np.zeros((2, 2, n))
    prof[:, 1, :] = Y * np.sin(2 * math.pi * s / lam)
    out, measured, theory, detail = [], [], [], []
    play = min(cp.play_vertical.values())
    delta0 = None
    for r in ratios:
        v = r * f_n * lam
        car = _settled(veh, track, cp, v, s0=20.0, irregularity=prof, irr_ds=ds)
        if delta0 is None:      # the running tyres' static penetration under an equal share of the weight
            delta0 = static_penetration(cp.K["running"], car.car_mass() * G / len(car.sites))
        T_settle = 2.0 if short else 4.0
        T_fit = 1.0 if short else 2.0
        car.run(int(T_settle / car.dt))
        a, s_w, v_w, run_N, up_N = [], [], [], [], []
        for _ in range(int(T_fit / car.dt)):
            car.step()
            car.forward()
            a.append(car.beam_specific_force()[2])
            s_w.append(float(car.wheels.arrays.s[0]))      # wheel set 0's rail s: the phase its rail imposes
            v_w.append(car.speed)
            run_N.append(float(car.step_N[:, 0].sum()))
            up_N.append(float(car.step_N[:, 1].sum()))
        a, s_w, v_w, run_N, up_N = map(np.array, (a, s_w, v_w, run_N, up_N))
        # the base motion the wheels see, Y sin(2 pi s(t) / lam): at the car's own travel, not
        # at the start speed's frequency (the bare car runs free; what its tyres dissipate slows it)
        ph = 2 * math.pi * s_w / lam
        coef = np.linalg.lstsq(np.c_[np.sin(ph), np.cos(ph), np.ones_like(ph)], a, rcond=None)[0]
        amp = float(math.hypot(coef[0], coef[1]))
        r_eff = float(v_w.mean()) / (f_n * lam)
        w = 2 * math.pi * r_eff * f_n
        T = math.sqrt(1 + (2 * zeta * r_eff) ** 2) / math.sqrt((1 - r_eff**2) ** 2 + (2 * zeta * r_eff) ** 2)
        amp_th = w * w * Y * T
        why = [f"at the asked ratio {r:g}: {w_}" for w_ in _not_linear(r, f_n, zeta, Y, lam, play, delta0)]
        why += [f"at the measured ratio {r_eff:.3f}: {w_}" for w_ in _not_linear(r_eff, f_n, zeta, Y, lam, play, delta0)]
        measured.append(amp)
        theory.append(amp_th)
        out.append(100.0 * (amp - amp_th) / amp_th)
        detail.append({"ratio": r, "ratio_measured": r_eff, "speed_change_pct": 100.0 * (v_w[-1] / v - 1.0),
                       "linear": not why, "why_not_linear": "; ".join(why),
                       "running_unloaded_fraction": float(np.mean(run_N < 1.0)), "upstop_max_N": float(up_N.max()),
                       "theory_relative_motion_mm": 1e3 * _relative_motion(r_eff, zeta, Y)})
    return {"transmissibility_err_pct": out, "transmissibility_measured_m_s2": measured,
            "transmissibility_theory_m_s2": theory, "transmissibility_ratios": list(ratios),
            "transmissibility_amplitude_m": Y, "transmissibility_wavelength_m": lam,
            "transmissibility_linear": [d["linear"] for d in detail], "transmissibility_detail": detail}


def liftoff_check(veh, cp, short: bool) -> dict:
    v_top, sigma = 10.0, 5.0
    H = 1.5 * G * sigma**2 / v_top**2          # v^2 H / sigma^2 = 1.5 g: specific force -0.5 g at the top
    track = crest_track(H, sigma)
    v0 = math.sqrt(v_top**2 + 2 * G * H)
    car = _settled(veh, track, cp, v0, s0=20.0, t_settle=0.5)
    rail_of = {0: track.left_rail, 1: track.right_rail}
    mass = car.car_mass()
    g = car.model.opt.gravity.copy()
    res, ref = [], []
    heights, run_N, up_N = [], [], []
    P0 = car.momentum()
    t_end = (0.5 * track.length + 15.0 - 20.0) / v_top
    for _ in range(int(t_end / car.dt)):
        car.step()
        P1 = car.momentum()
        F = car.step_force.sum(axis=0) + mass * g
        res.append((P1 - P0) / car.dt - F)
        ref.append(car.step_force.sum(axis=0))
        P0 = P1
        i = 0     # wheel set fl_1
        p = car.data.site_xpos[car.sites[i]]
        spl = rail_of[int(car.rail[i])]
        s_i = spl.project(p[None, :])[0][0]
        fr = spl.frame(s_i)
        heights.append(float((p - spl.position(s_i)) @ fr[:, 2]))
        run_N.append(car.step_N[i, 0])
        up_N.append(car.step_N[i, 1])
    res, ref = np.array(res), np.array(ref)
    newton = 100.0 * float(np.sqrt((res**2).sum(1).mean()) / np.sqrt((ref**2).sum(1).mean()))
    heights, run_N, up_N = map(np.array, (heights, run_N, up_N))
    K_run, K_up = cp.K["running"], cp.K["upstop"]
    play = cp.play_vertical[("fl", 1)]
    loaded_up = np.flatnonzero(up_N > 0.0)
    if loaded_up.size == 0:
        return {"liftoff_newton_rms_pct": newton, "play_travel_err_pct": None,
                "liftoff_note": "the up-stop wheel never touched"}
    k_up = int(loaded_up[np.argmax(up_N[loaded_up])])
    before = np.flatnonzero(run_N[:k_up] > 0.0)
    k_run = int(before[-1]) if before.size else 0
    # heights measured at the two contact states, less the Hertz penetrations from the forces
    top = heights[k_up] - static_penetration(K_up, up_N[k_up])
    bottom = heights[k_run] + static_penetration(K_run, run_N[k_run])
    travel = top - bottom
    return {"liftoff_newton_rms_pct": newton, "play_travel_err_pct": 100.0 * (travel - play) / play,
            "liftoff_travel_m": travel, "liftoff_play_m": play, "liftoff_min_running_N": float(run_N.min()),
            "liftoff_max_upstop_N": float(up_N.max()), "crest_height_m": H}


def energy_check(veh, cp, short: bool) -> dict:
    track = straight_track(200.0)
    irr = generate(load_irregularity(IRREGULARITY), track.length)
    dev = np.stack([np.stack([irr.deviation(r, d) for d in ("lateral", "vertical")]) for r in ("left", "right")])
    car = _settled(veh, track, cp, 15.0, s0=20.0, irregularity=dev, irr_ds=irr.spec.ds)
    E0, W0 = car.energy(), car.damping_work
    car.run(int((1.0 if short else 4.0) / car.dt))
    E1, W1 = car.energy(), car.damping_work
    lost, work = E0 - E1, W1 - W0
    return {"energy_balance_err_pct": 100.0 * abs(lost - work) / abs(work), "energy_lost_J": lost,
            "damping_work_J": work}


def _moving(r: dynamics.Ride, names) -> tuple[np.ndarray, np.ndarray]:
    """(s, columns) of a ride's rows after the start's SETTLE while the car moves (v > 0.5 m/s),
    s strictly increasing (rows of a stopped car dropped) for interpolation."""
    c = r.columns
    t, s, v = np.asarray(c["t"]), np.asarray(c["s"]), np.asarray(c["v"])
    keep = (v > 0.5) & (t >= t[0] + dynamics.SETTLE)
    keep &= np.r_[True, np.diff(s) > 0]
    return s[keep], np.column_stack([np.asarray(c[n])[keep] for n in names])


def _on_s(rig: dynamics.Ride, car: dynamics.Ride, names) -> tuple[np.ndarray, np.ndarray]:
    """The columns ``names`` of both rides at the same heartline s (the rigid ride's rows over
    the s both cover while moving): a car that runs a few ms late is compared where it is, so
    that the comparison is of the loads along the track, not of the rides' timing."""
    sa, a = _moving(rig, names)
    sb, b = _moving(car, names)
    keep = (sa >= sb[0]) & (sa <= sb[-1])
    sa, a = sa[keep], a[keep]
    return a, np.column_stack([np.interp(sa, sb, b[:, k]) for k in range(b.shape[1])])


def _speed_compare(rig: dynamics.Ride, car: dynamics.Ride) -> tuple[float, float]:
    """(RMS, max) speed difference at the same s, in % of the rigid ride's RMS / max speed."""
    a, b = _on_s(rig, car, ("v",))
    return (100.0 * float(np.sqrt(np.mean((b - a) ** 2)) / np.sqrt(np.mean(a**2))),
            100.0 * float(np.max(np.abs(b - a)) / np.max(np.abs(a))))


def _pivot_compare(rig: dynamics.Ride, car: dynamics.Ride) -> tuple[float, float]:
    """(RMS pivot-force difference, mean pivot-force difference) at the same s, in % of the
    rigid ride's RMS / mean pivot force (vectors, beam frame)."""
    a, b = _on_s(rig, car, ("pivot_Fx", "pivot_Fy", "pivot_Fz"))
    rms = 100.0 * float(np.sqrt(((b - a) ** 2).sum(1).mean()) / np.sqrt((a**2).sum(1).mean()))
    mean = 100.0 * float(np.linalg.norm(b.mean(0) - a.mean(0)) / np.linalg.norm(a.mean(0)))
    return rms, mean


def rail_gauge_range(track, step: float = 0.05) -> tuple[float, float]:
    """(min, max) distance [m] of the left rail's points from the right rail's curve (the
    track's own gauge; the rails' closest points, vehicle.rails.RailSet)."""
    from coaster_mj.vehicle.rails import RailSet

    s = np.arange(0.0, track.length, step)
    left = np.array([track.left_rail.position(x) for x in s]).reshape(len(s), 3)
    rs = RailSet(track)
    right = np.ones(len(s), dtype=np.intp)
    s_r = s.copy()
    for _ in range(3):
        s_r, r, *_ = rs.project(right, left, s_r, iters=5)
    d = np.linalg.norm(left - r, axis=1)
    return float(d.min()), float(d.max())


GUIDE_PAIRS = tuple((a, b, i) for a, b in (("fl", "fr"), ("rl", "rr")) for i in (1, 2))   # an axle station's two guide wheels


def stiff_limit_cause(rig: dynamics.Ride, sti: dynamics.Ride, track) -> dict:
    """What separates the stiff compliant ride from the rigid one (module text): the track's
    gauge, the rigid ride's slide travel (the car's own kinematic mismatch on curved rails,
    which the thesis's lateral slides take up, §2.3.1), the preload it puts on both guide wheels
    of a station when the compliant car's slides are held by their springs (the lesser wheel
    load of each pair), and the guide wheels' extra rolling and bearing resistance beside the
    other wheels' at the same s."""
    g_min, g_max = rail_gauge_range(track)
    slides = [n for n in rig.columns if n.startswith("slide_")]
    travel = max(float(np.abs(np.asarray(rig.columns[n])).max()) for n in slides)
    travel_rms = max(float(np.sqrt(np.mean(np.asarray(rig.columns[n]) ** 2))) for n in slides)
    c = sti.columns
    pre = [np.minimum(np.asarray(c[f"wheel_guide_{a}_{i}_N"]), np.asarray(c[f"wheel_guide_{b}_{i}_N"]))
           for a, b, i in GUIDE_PAIRS]
    extra = {}
    for kind in ("running", "guide", "upstop"):
        names = [n for n in c if n.startswith(f"wheel_{kind}_") and (n.endswith("_Frr") or n.endswith("_Fbr"))]
        a, b = _on_s(rig, sti, names)
        extra[kind] = float((b.sum(1) - a.sum(1)).mean())
    both = float(np.mean([np.mean(p > 1.0) for p in pre]))
    return {"rail_gauge_range_mm": 1e3 * (g_max - g_min), "rigid_slide_travel_max_mm": 1e3 * travel,
            "rigid_slide_travel_rms_mm": 1e3 * travel_rms,
            "guide_pair_preload_mean_N": float(np.mean([p.mean() for p in pre])),
            "guide_pair_preload_max_N": float(max(p.max() for p in pre)),
            "guide_pair_both_loaded_fraction": both,
            "extra_wheel_resistance_N": extra}


def rigid_vs_compliant(rigid_veh, veh, cp, short: bool, work: Path) -> dict:
    """The realistic, smooth and stiff compliant rides against the rigid one: full cycles of the
    ride (section control, friction, drag, pivot friction) on tracks/spinner, config 1, all
    through the one compiled ride loop in this process (compiled first by a short ride of each,
    so that the wall times are the stepping's)."""
    track = load_track(SPINNER)
    params = load_ride_params([ROOT / "models"])
    t_end = SHORT_RIDE_S if short else None
    smooth = dynamics.design_rails(track.length)
    zero = {k: 0.0 for k in cp.play_vertical}
    # stiff limit: K x 1000 (linear stiffness x 100), no play (the rigid rows have none), the
    # Hunt-Crossley alpha x 10 to keep the damping ratio (c ~ sqrt(k m)), design rails, and
    # dt = STIFF_DT (module text)
    stiff = scaled(cp, 1000.0)
    stiff = ContactParams(stiff.K, 10.0 * cp.alpha, zero, zero, stiff.stiffness_scale)
    for v in (rigid_veh, veh):           # compile (or load) the loop's kernels of both cars
        dynamics.ride(v, track, 1, params, work / "warm", t_end=0.05)
    rig = dynamics.ride(rigid_veh, track, 1, params, work / "rigid", t_end=t_end)
    rea = dynamics.ride(veh, track, 1, params, work / "realistic", t_end=t_end)
    smo = dynamics.ride(veh, track, 1, params, work / "smooth", irregularity=smooth, t_end=t_end)
    sti = dynamics.ride(veh, track, 1, params, work / "stiff", contact=stiff, irregularity=smooth,
                        timestep=STIFF_DT, t_end=t_end)
    out = {"cycle": "full" if t_end is None else f"first {t_end:g} s",
           "wall_rigid_s": rig.wall_s, "wall_realistic_s": rea.wall_s, "wall_smooth_s": smo.wall_s,
           "wall_stiff_s": sti.wall_s, "dt_stiff_s": STIFF_DT,
           "duration_s": {n: float(r.columns["t"][-1]) for n, r in
                          (("rigid", rig), ("realistic", rea), ("smooth", smo), ("stiff", sti))},
           "completed": {n: bool(r.summary.get("completed_cycle")) for n, r in
                         (("rigid", rig), ("realistic", rea), ("smooth", smo), ("stiff", sti))}}
    for name, r in (("stiff", sti), ("smooth", smo), ("realistic", rea)):
        out[f"{name}_speed_pct"], out[f"{name}_speed_max_pct"] = _speed_compare(rig, r)
        out[f"{name}_pivot_rms_pct"], out[f"{name}_mean_pivot_pct"] = _pivot_compare(rig, r)
    out["stiff_limit_cause"] = stiff_limit_cause(rig, sti, track)
    return {"stiff_limit_speed_pct": out["stiff_speed_pct"], "stiff_limit_pivot_rms_pct": out["stiff_pivot_rms_pct"],
            "stiff_limit_cause": out["stiff_limit_cause"],
            "smooth_mean_pivot_pct": out["smooth_mean_pivot_pct"],
            "ratio_compliant_to_rigid_wall": rea.wall_s / rig.wall_s, "rigid_vs_compliant": out,
            "_rides": (rig, rea)}


def amplification_check(rig: dynamics.Ride, rea: dynamics.Ride, veh, cp, short: bool, work: Path) -> dict:
    """The dynamics table (coaster_mj.loads.dynamics) of the realistic against the rigid ride of
    rigid_vs_compliant, and the sweep factors: irregularity amplitude scale, tyre stiffness
    scale, play (each a ride of config 1 with one factor changed)."""
    track = load_track(SPINNER)
    params = load_ride_params([ROOT / "models"])
    t_end = SHORT_RIDE_S if short else None
    spec = load_irregularity(IRREGULARITY)
    base = dynamics.compare(rig, rea)

    def factors(res):
        tab = res["table"]
        return {q: round(tab[q]["peak_factor"], 4) for q in ("pivot_force", "front_force", "rear_force",
                                                             "running_wheel_load", "en13814_utilisation")}

    sweep = []
    cases = [("irregularity_scale", 0.5), ("irregularity_scale", 2.0), ("stiffness_scale", 0.5),
             ("stiffness_scale", 2.0), ("play_mm", 1.0), ("play_mm", 6.0)]
    for name, value in (cases[::2] if short else cases):
        sp, c = spec, cp
        if name == "irregularity_scale":
            sp = scaled_irregularity(spec, value)     # every amplitude, as the sweep's irregularity_scale
        elif name == "stiffness_scale":
            c = scaled(cp, value)
        else:
            play = {k: value * 1e-3 for k in cp.play_vertical}
            c = ContactParams(cp.K, cp.alpha, play, play, cp.stiffness_scale)
        r = dynamics.ride(veh, track, 1, params, work / f"sweep_{name}_{value:g}", contact=c,
                          irregularity=generate(sp, track.length), t_end=t_end)
        sweep.append({"factor": name, "value": value, "peak_factors": factors(dynamics.compare(rig, r))})
    return {"amplification": factors(base),
            "wheel_load_dominant_hz": base["wheel_load_spectrum"]["realistic"]["dominant_hz"],
            "wheel_load_dynamic_rms_N": base["wheel_load_spectrum"]["realistic"]["dynamic_rms_N"],
            "wheel_load_vibration_rms_N": {k: base["wheel_load_spectrum"][k]["vibration_rms_N"]
                                           for k in ("rigid", "realistic")},
            "en13814_practice": dynamics.EN13814_PRACTICE, "sweep_factors": sweep}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", action="store_true", help="shorter runs (a smoke check of the script)")
    ap.add_argument("--vehicle", default=str(VEHICLE))
    ap.add_argument("--rigid-vehicle", default=str(ROOT / "models" / "spinning_car.toml"))
    ap.add_argument("--out", default=None, help="keep the rides there (default: a temporary directory)")
    a = ap.parse_args(argv)
    veh = load_vehicle(a.vehicle)
    cp = contact_params(veh, load_friction_params(FRICTION))
    res = {"vehicle": a.vehicle, "short": a.short}
    for name, fn in (("psd", lambda: psd_check()),
                     ("bounce", lambda: bounce_check(veh, cp, a.short))):
        res.update(fn())
        print(name, {k: v for k, v in res.items() if not isinstance(v, (list, dict))}, flush=True)
    res.update(transmissibility_check(veh, cp, res["bounce_hz_theory"], res["bounce_zeta"], a.short))
    print("transmissibility", res["transmissibility_err_pct"], flush=True)
    small = transmissibility_check(veh, cp, res["bounce_hz_theory"], res["bounce_zeta"], a.short, ratios=(2.0,),
                                   amplitude=1.0e-4)
    res["transmissibility_err_pct_2x_at_0.1mm"] = small["transmissibility_err_pct"][0]
    print("transmissibility 2x at 0.1 mm", small["transmissibility_err_pct"], flush=True)
    res.update(liftoff_check(veh, cp, a.short))
    print("liftoff", res["liftoff_newton_rms_pct"], res["play_travel_err_pct"], flush=True)
    res.update(energy_check(veh, cp, a.short))
    print("energy", res["energy_balance_err_pct"], flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(a.out) if a.out else Path(tmp)
        rides = rigid_vs_compliant(load_vehicle(a.rigid_vehicle), veh, cp, a.short, work)
        rig, rea = rides.pop("_rides")
        res.update(rides)
        print("rigid vs compliant", res["rigid_vs_compliant"], flush=True)
        res.update(amplification_check(rig, rea, veh, cp, a.short, work))
    print("amplification", res["amplification"], flush=True)
    for row in res["sweep_factors"]:
        print("  sweep", row, flush=True)
    print(json.dumps(res, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
