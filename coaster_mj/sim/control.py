"""Motion control per track section (SPEC §5, thesis §2.6, App. H).

The thesis's controllers were energy-balance force laws with PI gains tuned per section
(eq. H.1-H.5) and proved fragile (§5 "More robust motion control"). Here one design serves
every section, occupancy and track:

- Longitudinal: a speed tracker, F = m (a_ff + k_p e + k_i int e - g_t), e = v_ref - v, with
  the reference profile of the section (ramp of the station exit, chain speed of the lift,
  ramp down on the brake, stopping profile sqrt(2 a d) in the station), g_t the gravity
  acceleration along the track (the thesis's m g_x term of eq. H.1-H.4) and m the train mass.
  Every actuator saturates to push only its own way (drives forward, brakes backward,
  App. H.1-H.2) within a force limit per unit mass; conditional integration stops windup.
- Gondola: an angle hold with a rate-limited, time-optimal-like rate command
  omega_d = sign(e) min(k_a |e|, sqrt(2 alpha |e|), omega_max), a rate loop and an integral
  that carries a steady imbalance torque, torque limited per unit spin inertia. The brake
  section picks as target the next multiple of pi ahead of the stopping angle (the
  equilibrium orientations aligned with the track, App. H.4); the station brings it back to
  the nearest full turn (angle 0).

Gains are per unit mass and per unit spin inertia, both read from the generated model, so
no occupancy is tuned separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from coaster_mj.errors import CoasterError
from coaster_mj.io import read_toml
from coaster_mj.params import Fields


@dataclass(frozen=True)
class SpeedSettings:
    gain: float = 4.0
    integral_gain: float = 4.0
    drive_accel_max: float = 4.0
    chain_accel_max: float = 9.0
    chain_catch_accel: float = 2.0
    brake_decel_max: float = 8.0
    brake_exit_margin: float = 0.15
    brake_length_use: float = 0.75
    station_creep_speed: float = 0.6
    hold_gain: float = 20.0
    stop_speed: float = 0.005
    stall_speed: float = 0.05


@dataclass(frozen=True)
class SpinSettings:
    angle_gain: float = 2.0
    rate_gain: float = 10.0
    integral_gain: float = 4.0
    rate_max: float = 1.5
    decel_max: float = 1.0
    accel_max: float = 6.0
    settled_angle: float = 0.002
    settled_rate: float = 0.005


@dataclass(frozen=True)
class RideSettings:
    t_max: float = 400.0
    settle_time: float = 0.5
    force_interval: float = 0.005


@dataclass(frozen=True)
class ControlSettings:
    speed: SpeedSettings = SpeedSettings()
    spin: SpinSettings = SpinSettings()
    ride: RideSettings = RideSettings()


# Allowed range of every setting (the unit is in models/control.toml): gains, limits, rates and
# intervals are positive (a zero or negative one stops or reverses the loop); integral gains
# may be 0 (plain P control); margins and the stall speed may be 0.
RANGES = {
    "speed": {"gain": {"gt": 0.0}, "integral_gain": {"ge": 0.0}, "drive_accel_max": {"gt": 0.0},
              "chain_accel_max": {"gt": 0.0}, "chain_catch_accel": {"gt": 0.0}, "brake_decel_max": {"gt": 0.0},
              "brake_exit_margin": {"ge": 0.0}, "brake_length_use": {"gt": 0.0, "le": 1.0},
              "station_creep_speed": {"gt": 0.0}, "hold_gain": {"gt": 0.0}, "stop_speed": {"gt": 0.0},
              "stall_speed": {"ge": 0.0}},
    "spin": {"angle_gain": {"gt": 0.0}, "rate_gain": {"gt": 0.0}, "integral_gain": {"ge": 0.0},
             "rate_max": {"gt": 0.0}, "decel_max": {"gt": 0.0}, "accel_max": {"gt": 0.0},
             "settled_angle": {"gt": 0.0}, "settled_rate": {"gt": 0.0}},
    "ride": {"t_max": {"gt": 0.0}, "settle_time": {"gt": 0.0}, "force_interval": {"gt": 0.0}},
}
# Gains that act every time step as a first-order loop x' = -k x: the explicit update is
# stable only for k dt < 2; beyond 1 it overshoots every step. Refused above 1 (the shipped
# gains give k dt <= 0.02 at dt = 1 ms).
STEP_GAINS = (("speed", "gain"), ("speed", "hold_gain"), ("spin", "rate_gain"))


def load_control_settings(path: str | Path) -> ControlSettings:
    """Read and validate models/control.toml: known tables and keys only, every value a finite
    number within RANGES; a bad one is a CoasterError naming the file and the dotted field."""
    f = Fields(path)
    raw = read_toml(path, "control settings file")
    f.only(raw, RANGES)
    parts = {}
    for name, cls in (("speed", SpeedSettings), ("spin", SpinSettings), ("ride", RideSettings)):
        table = f.table(raw, name, required=False)
        f.only(table, [fl.name for fl in fields(cls)], name)
        parts[name] = cls(**{k: f.number(table, k, name, **RANGES[name][k]) for k in table})
    return ControlSettings(**parts)


def check_timestep(settings: ControlSettings, dt: float, source: str | Path) -> None:
    """Refuse settings the ride cannot run at time step ``dt`` [s] (before it starts)."""
    f = Fields(source)
    for table, key in STEP_GAINS:
        k = getattr(getattr(settings, table), key)
        if k * dt > 1.0:
            f.fail(f"{table}.{key}", f"{k:g} 1/s times the time step {dt:g} s is {k * dt:.3g} > 1: "
                   "the loop, updated every step, would overshoot every step (unstable beyond 2)")
    if settings.ride.force_interval > settings.ride.t_max:
        f.fail("ride.force_interval", f"{settings.ride.force_interval:g} s is longer than ride.t_max")


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class SpeedTracker:
    """Speed tracking with feed-forward, saturated to one actuator's direction (App. H.1-H.3)."""

    def __init__(self, s: SpeedSettings):
        self.kp, self.ki = s.gain, s.integral_gain
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def force(self, mass: float, v: float, v_ref: float, a_ff: float, g_t: float,
              f_min: float, f_max: float, dt: float, integrate: bool = True) -> float:
        """Force along the track [N]; f_min <= F <= f_max (0 on the side it cannot push)."""
        err = v_ref - v
        f = mass * (a_ff + self.kp * err + self.ki * self.integral - g_t)
        fc = _clip(f, f_min, f_max)
        if integrate and (fc == f or (f > f_max and err < 0.0) or (f < f_min and err > 0.0)):
            self.integral += err * dt   # conditional integration: no windup while saturated
        return fc


class SpinHold:
    """Gondola angle hold / spin-down by a torque on the pivot (App. H.4-H.7, one law for all)."""

    def __init__(self, s: SpinSettings, inertia: float):
        self.s, self.inertia = s, inertia
        self.target: float | None = None
        self.integral = 0.0
        self.rate_limit = s.rate_max

    def set_target(self, target: float, omega: float, reset_integral: bool = False) -> None:
        self.target = target
        # a gondola already spinning faster than the repositioning limit is slowed down along
        # the sqrt profile instead of being snapped to the limit
        self.rate_limit = max(self.s.rate_max, abs(omega))
        if reset_integral:
            self.integral = 0.0

    def release(self) -> None:
        self.target = None
        self.integral = 0.0

    def error(self, theta: float) -> float:
        return 0.0 if self.target is None else self.target - theta

    def torque(self, theta: float, omega: float, dt: float) -> float:
        if self.target is None:
            return 0.0
        s, e = self.s, self.target - theta
        self.rate_limit = max(s.rate_max, min(self.rate_limit, abs(omega)))
        wd = math.copysign(min(s.angle_gain * abs(e), math.sqrt(2.0 * s.decel_max * abs(e)), self.rate_limit), e)
        ew = wd - omega
        t_max = s.accel_max * self.inertia
        t = self.inertia * s.rate_gain * ew + self.integral
        tc = _clip(t, -t_max, t_max)
        if tc == t:
            self.integral = _clip(self.integral + self.inertia * s.integral_gain * ew * dt, -t_max, t_max)
        return tc


def brake_target(theta: float, omega: float, decel: float) -> float:
    """Equilibrium orientation (multiple of pi) the spin-down ends at (App. H.4, AngleFunc).

    The next multiple of pi at or beyond the stopping angle theta + omega|omega|/(2 decel),
    in the direction of the spin, so the gondola is never turned back.
    """
    if abs(omega) < 1e-3:
        return math.pi * round(theta / math.pi)
    stop = theta + omega * abs(omega) / (2.0 * decel)
    return math.pi * (math.ceil(stop / math.pi) if omega > 0 else math.floor(stop / math.pi))


@dataclass
class ControlOutput:
    force: float          # N along the track (+ = forward), applied at the beam
    torque: float         # N*m on the gondola spin (reaction on the beam)
    section: str
    done: bool = False
    v_ref: float = math.nan   # m/s: the speed the drives/brakes track; nan where the car rolls free


class RideController:
    """The whole cycle: station exit, lift, gravity run, brake, turnaround, station entry.

    ``sections``: list of coaster_mj.track.Section over [0, track_length); ``s`` given to
    :meth:`update` is the unwrapped heartline arc length of the beam CoM projection (it
    grows past the track length on the way back into the station).
    """

    def __init__(self, sections, track_length: float, s_start: float, mass: float,
                 spin_inertia: float, settings: ControlSettings = ControlSettings(),
                 theta_start: float = 0.0, moving_start: bool = False):
        self.sections = sorted(sections, key=lambda x: x.s_start)
        self.length, self.s0, self.mass = track_length, s_start, mass
        self.cfg = settings
        self.speed = SpeedTracker(settings.speed)
        self.spin = SpinHold(settings.spin, spin_inertia)
        self.s_stop = s_start + track_length
        first = self.section_at(s_start)
        if first.type != "station_exit" and not moving_start:   # a car placed moving may start anywhere
            raise CoasterError(f"sections.toml: the car starts at s = {s_start:.2f} m in a {first.type!r} "
                               "section; it must start in the station_exit section")
        self.current = None
        self.entry = {}          # values at the entry of the current section
        self.holding = False
        self.settled_since: float | None = None
        self.last_control = None  # the last controlled section passed (for messages)
        self.crest_passed = False  # the car has gone downhill since the last lift
        self.spin.set_target(2.0 * math.pi * round(theta_start / (2.0 * math.pi)), 0.0)

    def section_at(self, s: float):
        sw = s % self.length
        for sec in self.sections:
            if sec.s_start <= sw < sec.s_end:
                return sec
        return self.sections[-1]

    # -- per step -------------------------------------------------------------------------
    def update(self, t: float, dt: float, s: float, v: float, g_t: float,
               theta: float, omega: float) -> ControlOutput:
        sec = self.section_at(s)
        lap_done = s - self.s0 > 0.5 * self.length
        if sec is not self.current:
            self._enter(sec, t, s, v, theta, omega)
        if sec.type == "lift":
            self.crest_passed = False
        elif g_t > 0.5:            # going downhill: past a crest
            self.crest_passed = True
        self._check_stall(sec, t, s, v, lap_done)
        self.v_ref = math.nan
        f = self._force(sec, t, dt, s, v, g_t, lap_done)
        if sec.type == "gravity":
            self.spin.release()
        tq = self.spin.torque(theta, omega, dt)
        done = self._finished(t, sec, lap_done, v, theta, omega)
        return ControlOutput(f, tq, sec.type, done, self.v_ref)

    def _enter(self, sec, t, s, v, theta, omega) -> None:
        prev = self.current
        if prev is not None and prev.type != "gravity":
            self.last_control = prev
        self.current = sec
        self.entry = {"t": t, "s": s, "v": v}
        self.speed.reset()
        sp = self.cfg.spin
        if sec.type == "brake":
            self.spin.set_target(brake_target(theta, omega, sp.decel_max), omega, reset_integral=True)
        elif sec.type == "turnaround" and self.spin.target is None:
            self.spin.set_target(brake_target(theta, omega, sp.decel_max), omega, reset_integral=True)
        elif sec.type == "station_entry":
            self.spin.set_target(2.0 * math.pi * round(theta / (2.0 * math.pi)), omega)
        elif sec.type in ("station_exit", "lift") and self.spin.target is None:
            self.spin.set_target(2.0 * math.pi * round(theta / (2.0 * math.pi)), omega, reset_integral=True)
        a_b = float(sec.params.get("decel", 2.0))
        if sec.type == "brake":
            aim = max(float(sec.params.get("exit_speed", 1.0)) - self.cfg.speed.brake_exit_margin, 0.0)
            length = self.cfg.speed.brake_length_use * (sec.s_end - sec.s_start)
            need = (v * v - aim * aim) / (2.0 * length) if v > aim else 0.0
            # s of this lap where the aim speed is reached (s is unwrapped)
            s_aim = s + (sec.s_start + length - (s % self.length))
            self.entry.update(aim=aim, decel=max(a_b, need), s_aim=s_aim)

    def _force(self, sec, t, dt, s, v, g_t, lap_done) -> float:
        m, sp, typ = self.mass, self.cfg.speed, sec.type
        tau = t - self.entry["t"]
        if typ == "station_exit" and not lap_done:
            target = float(sec.params.get("target_speed", 4.0))
            acc = float(sec.params.get("accel", 2.0))
            v_ref = min(target, max(self.entry["v"], 0.0) + acc * tau)
            a_ff = acc if v_ref < target else 0.0
            self.v_ref = v_ref
            return self.speed.force(m, v, v_ref, a_ff, g_t, 0.0, m * sp.drive_accel_max, dt)
        if typ == "lift":
            chain = float(sec.params.get("chain_speed", 4.0))
            # bumpless catch: a car slower than the chain is brought up to it along a ramp
            v_ref = min(chain, max(self.entry["v"], 0.0) + sp.chain_catch_accel * tau)
            a_ff = sp.chain_catch_accel if v_ref < chain else 0.0
            self.v_ref = v_ref
            return self.speed.force(m, v, v_ref, a_ff, g_t, 0.0, m * sp.chain_accel_max, dt)
        if typ == "brake":
            # distance profile: decelerate at a_b so as to reach the aim speed at s_aim and hold
            # it to the end; a car slower than the profile rolls free (never stalls on the brake)
            aim, a_b = self.entry["aim"], self.entry["decel"]
            v_ref = math.sqrt(aim * aim + 2.0 * a_b * max(self.entry["s_aim"] - s, 0.0))
            a_ff = -a_b if (v_ref > aim and v >= v_ref) else 0.0
            self.v_ref = v_ref        # an upper bound: a slower car rolls free
            return self.speed.force(m, v, v_ref, a_ff, g_t, -m * sp.brake_decel_max, 0.0, dt)
        if typ == "station_entry" or (typ == "station_exit" and lap_done):
            return self._station_stop(sec, dt, s, v, g_t)
        return 0.0

    def _station_stop(self, sec, dt, s, v, g_t) -> float:
        """Station tyres: brake along sqrt(2 a d) to the stop at s_start, creep a slow car on."""
        m, sp = self.mass, self.cfg.speed
        d = self.s_stop - s
        if not self.holding and (d <= 0.0 or (abs(v) < sp.stop_speed and d < 0.05)):
            self.holding = True
        if self.holding:   # parking brake: opposes motion and the pull of gravity
            self.v_ref = 0.0
            return _clip(-m * (sp.hold_gain * v + g_t), -m * sp.brake_decel_max, m * sp.brake_decel_max)
        a_b = float(sec.params.get("decel", 2.0))
        v_prof = math.sqrt(2.0 * a_b * max(d, 0.0))
        self.v_ref = v_prof
        if v > v_prof:
            return self.speed.force(m, v, v_prof, -a_b, g_t, -m * sp.brake_decel_max, 0.0, dt, integrate=False)
        v_creep = min(v_prof, sp.station_creep_speed)
        if v < v_creep:
            self.v_ref = v_creep
            return self.speed.force(m, v, v_creep, 0.0, g_t, 0.0, m * sp.drive_accel_max, dt, integrate=False)
        return 0.0

    def _check_stall(self, sec, t, s, v, lap_done) -> None:
        sp = self.cfg.speed
        if sec.type == "station_entry" or (sec.type == "station_exit" and (lap_done or t - self.entry["t"] < 3.0)):
            return
        if v >= sp.stall_speed:
            return
        where = f"s = {s % self.length:.2f} m ({sec.type} section {sec.s_start:g}-{sec.s_end:g} m, t = {t:.1f} s)"
        if sec.type == "lift":
            raise CoasterError(f"the lift cannot carry the car to the crest: the car stalled at {where}; "
                               f"the chain force limit is {self.mass * sp.chain_accel_max:.0f} N")
        prev = self.last_control
        if sec.type == "gravity" and prev is not None and prev.type == "lift" and not self.crest_passed:
            raise CoasterError(f"the lift does not carry the car over the crest: the car stopped at {where}, "
                               f"after the lift section ended at s = {prev.s_end:g} m")
        raise CoasterError(f"the car stalled at {where}")

    def _finished(self, t, sec, lap_done, v, theta, omega) -> bool:
        sp = self.cfg.spin
        settled = (self.holding and abs(v) < self.cfg.speed.stop_speed
                   and abs(self.spin.error(theta)) < sp.settled_angle and abs(omega) < sp.settled_rate)
        if not settled:
            self.settled_since = None
            return False
        if self.settled_since is None:
            self.settled_since = t
        return t - self.settled_since >= self.cfg.ride.settle_time
