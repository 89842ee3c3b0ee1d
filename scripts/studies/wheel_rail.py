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
  the car is excited in heave only; the speed sets the frequency. The tyre is not linear at
  this amplitude: at 1x the theory's 7.4 g response lifts the car off its wheels (unilateral
  contact: no linear resonance), and at 2x the base motion modulates the Hertz stiffness
  (k ~ delta^1/2: +/- 11 % for 0.5 mm on the 2.26 mm static penetration) at twice the bounce
  frequency, more than the 2 zeta = 4.5 % that damps a principal parametric (Mathieu)
  resonance: the free bounce grows over seconds beside the forced response. The 2x case is
  therefore also run at 0.1 mm (modulation 2 %: linear), ``transmissibility_err_pct_2x_at_0.1mm``.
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
  chattered and stalled there);
- ``smooth_mean_pivot_pct``: nominal tyres, design rails: the mean pivot force;
- ``ratio_compliant_to_rigid_wall``: the realistic ride's (nominal tyres, the shipped
  irregularity) stepping wall time over the rigid ride's, both at the vehicle files' dt = 1 ms;
- ``amplification`` (peak factors, realistic / rigid: coaster_mj.loads.dynamics) and
  ``sweep_factors``: the same with the irregularity amplitude x 0.5 / x 2, the tyre stiffness
  x 0.5 / x 2 and the play 1 / 6 mm.

Result (full run, models/spinning_car_realistic.toml, tracks/spinner): PSD worst octave 10.1 %;
bounce 12.848 Hz (theory) / 12.807 Hz (decay); transmissibility at 0.5x +0.4 %, at 1x -99.96 %
(the car hops: no linear resonance), at 2x -37 % at 0.5 mm (parametric resonance, see above)
and +0.9 % at 0.1 mm; lift-off Newton 0.0009 % RMS, play travel -0.40 %; energy 0.27 %; stiff
limit over the full cycle: speed 0.36 % RMS (0.43 % max), pivot 1.35 % RMS, mean pivot 0.04 %
(above the 0.1 % and 1 % asked: with no lateral play and stiff tyres an axle's two guide wheels
are squeezed across the track-width variation the running-wheel slides take up (their springs),
while the rigid rows' guide load (eq. J.3-J.5) is the lateral sum over the axle, one wheel of
the pair; the extra guide rolling and bearing resistance, +2.5 N on the lift, costs the speed;
softer slide springs (1e4, 1e5 N/m) or a stiffer one (1e7 N/m), or the nominal lateral play,
were worse over the first 60 s); smooth mean pivot 0.045 %; wall ratio 1.04 and 0.74 in two
runs (a shared, busy machine). Amplification, full cycle: peak pivot 1.04, front 1.06, rear
1.04, running wheel load 1.18, EN 13814 utilisation 1.00 (its 0.1 g levels), all below EN
13814's 1.44; the running wheel loads' RMS about their mean 867 N, above 5 Hz 272 N (rigid
18 N), dominant at 10.2 Hz.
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


def transmissibility_check(veh, cp, f_n: float, zeta: float, short: bool, ratios=(0.5, 1.0, 2.0),
                           amplitude: float = 5.0e-4) -> dict:
    lam, Y = 1.0 / 6.0, amplitude
    track = straight_track(120.0)
    ds = lam / 60.0
    n = int(round(track.length / ds))
    s = np.arange(n) * ds
    prof = np.zeros((2, 2, n))
    prof[:, 1, :] = Y * np.sin(2 * math.pi * s / lam)
    out, measured, theory = [], [], []
    for r in ratios:
        v = r * f_n * lam
        car = _settled(veh, track, cp, v, s0=20.0, irregularity=prof, irr_ds=ds)
        T_settle = 2.0 if short else 4.0
        T_fit = 1.0 if short else 2.0
        car.run(int(T_settle / car.dt))
        t, a = [], []
        for _ in range(int(T_fit / car.dt)):
            car.step()
            car.forward()
            t.append(car.data.time)
            a.append(car.beam_specific_force()[2])
        t, a = np.array(t), np.array(a)
        w = 2 * math.pi * v / lam
        A = np.c_[np.sin(w * t), np.cos(w * t), np.ones_like(t)]
        coef = np.linalg.lstsq(A, a, rcond=None)[0]
        amp = float(math.hypot(coef[0], coef[1]))
        T = math.sqrt(1 + (2 * zeta * r) ** 2) / math.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
        amp_th = w * w * Y * T
        measured.append(amp)
        theory.append(amp_th)
        out.append(100.0 * (amp - amp_th) / amp_th)
    return {"transmissibility_err_pct": out, "transmissibility_measured_m_s2": measured,
            "transmissibility_theory_m_s2": theory, "transmissibility_ratios": list(ratios),
            "transmissibility_amplitude_m": Y, "transmissibility_wavelength_m": lam}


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


def rigid_vs_compliant(rigid_veh, veh, cp, short: bool, work: Path) -> dict:
    """The realistic, smooth and stiff compliant rides against the rigid one: full cycles of the
    ride (section control, friction, drag, pivot friction) on tracks/spinner, config 1, all
    through the one compiled ride loop in this process (compiled first by a short ride of each,
    so that the wall times are the stepping's)."""
    track = load_track(SPINNER)
    params = load_ride_params([ROOT / "models"])
    t_end = 30.0 if short else None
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
    return {"stiff_limit_speed_pct": out["stiff_speed_pct"], "stiff_limit_pivot_rms_pct": out["stiff_pivot_rms_pct"],
            "smooth_mean_pivot_pct": out["smooth_mean_pivot_pct"],
            "ratio_compliant_to_rigid_wall": rea.wall_s / rig.wall_s, "rigid_vs_compliant": out,
            "_rides": (rig, rea)}


def amplification_check(rig: dynamics.Ride, rea: dynamics.Ride, veh, cp, short: bool, work: Path) -> dict:
    """The dynamics table (coaster_mj.loads.dynamics) of the realistic against the rigid ride of
    rigid_vs_compliant, and the sweep factors: irregularity amplitude scale, tyre stiffness
    scale, play (each a ride of config 1 with one factor changed)."""
    import dataclasses

    track = load_track(SPINNER)
    params = load_ride_params([ROOT / "models"])
    t_end = 30.0 if short else None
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
            sp = dataclasses.replace(spec, scale=spec.scale * value)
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
