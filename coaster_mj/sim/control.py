"""Motion control per track section (thesis §2.6, §5, App. H; docs/physics.md §3).

One speed tracker F = m (a_ff + k_p e + k_i int e - g_t) per section, each actuator saturated
to push only its own way (App. H.1-H.3), and one gondola angle hold with a rate-limited
command (App. H.4-H.7); gains per unit mass and per unit spin inertia, so no occupancy is
tuned separately. The per-step laws are compiled and run in place on named records.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.io.toml import read_toml
from coaster_mj.jit import njit
from coaster_mj.params import Fields
from coaster_mj.track.sections import SECTION_TYPES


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


# Allowed range of every setting: gains, limits, rates and intervals are positive (else the loop
# stops or reverses); integral gains may be 0 (plain P control), margins and the stall speed too.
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
# Gains that act every step as a first-order loop x' = -k x: the explicit update is stable for
# k dt < 2 and overshoots every step beyond 1, so refused above 1 (shipped: k dt <= 0.02 at 1 ms).
STEP_GAINS = (("speed", "gain"), ("speed", "hold_gain"), ("spin", "rate_gain"))


def load_control_settings(path: str | Path) -> ControlSettings:
    """Read and validate models/control.toml: known tables and keys only, every value a finite
    number within RANGES; a bad one is a CoasterError naming the file and the dotted field."""
    f = Fields(path, "control")
    raw = read_toml(path, "control settings file")
    f.only(raw, RANGES)
    classes = (("speed", SpeedSettings), ("spin", SpinSettings), ("ride", RideSettings))
    for name, cls in classes:     # what is given first, so a bad value is named before a missing one
        table = f.table(raw, name, required=False)
        f.only(table, [fl.name for fl in fields(cls)], name)
        for k in table:
            f.number(table, k, name, **RANGES[name][k])
    # a missing setting is refused, never defaulted (an empty file would ride on values nobody chose)
    parts = {}
    for name, cls in classes:
        table = f.table(raw, name)
        parts[name] = cls(**{fl.name: f.number(table, fl.name, name, **RANGES[name][fl.name]) for fl in fields(cls)})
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


# The per-step laws run in place on named records: the controller state (CONTROL), the sections
# (SECTION array), the settings (GAINS). None is NaN.
EXIT, LIFT, GRAVITY, BRAKE, TURN, ENTRY = range(6)
CONTROL = np.dtype([(n, "f8") for n in (
    "cur",                                   # current section (-1: none yet)
    "speed_i",                               # speed tracker integral
    "target", "spin_i", "rate_lim",          # spin hold: target angle (nan: none), integral, rate limit
    "t_enter", "s_enter", "v_enter",         # t, s, v where the section was entered
    "aim", "decel", "s_aim",                 # brake: aim speed, deceleration, s where it is reached
    "hold", "settled", "last_ctl", "crest",  # station hold on; t settled (nan); last controlled section; past a crest
    "v_ref", "force", "torque", "done")])    # this step's outputs
SECTION = np.dtype([(n, "f8") for n in (
    "type",                                  # index in SECTION_TYPES (-1: no controller)
    "start", "end", "target", "accel", "chain", "decel", "exit")])
GAINS = np.dtype([(n, "f8") for n in (
    "gain", "integral_gain", "drive_accel_max", "chain_accel_max", "chain_catch_accel", "brake_decel_max",
    "brake_exit_margin", "brake_length_use", "station_creep_speed", "hold_gain", "stop_speed", "stall_speed",
    "angle_gain", "rate_gain", "spin_integral_gain", "rate_max", "decel_max", "accel_max", "settled_angle",
    "settled_rate", "settle_time",
    "mass", "inertia",                       # control mass (a train's share: ride_loop.share_control_mass), spin inertia
    "length", "s0", "s_stop")])              # track length, start s, stop s (one lap on)
STALL_LIFT, STALL_CREST, STALL = 1, 2, 3        # codes of control_update


def control_state() -> np.ndarray:
    """A fresh (1,) CONTROL record: no section, no spin target, nothing settled."""
    st = np.zeros(1, CONTROL)
    st[0]["cur"] = st[0]["last_ctl"] = -1.0
    st[0]["target"] = st[0]["settled"] = st[0]["v_ref"] = np.nan
    return st


@njit
def _clip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


@njit
def speed_force(cs, kp, ki, mass, v, v_ref, a_ff, g_t, f_min, f_max, dt, integrate):
    """Speed tracker force [N] (App. H.1-H.3), integral in cs.speed_i; f_min <= F <= f_max."""
    err = v_ref - v
    f = mass * (a_ff + kp * err + ki * cs.speed_i - g_t)
    fc = _clip(f, f_min, f_max)
    if integrate and (fc == f or (f > f_max and err < 0.0) or (f < f_min and err > 0.0)):
        cs.speed_i += err * dt   # conditional integration: no windup while saturated
    return fc


@njit
def spin_set_target(cs, rate_max, target, omega, reset_integral):
    """Spin hold state (cs.target, cs.spin_i, cs.rate_lim)."""
    cs.target = target
    # a gondola already spinning faster than the repositioning limit is slowed down along
    # the sqrt profile instead of being snapped to the limit
    cs.rate_lim = max(rate_max, abs(omega))
    if reset_integral:
        cs.spin_i = 0.0


@njit
def spin_torque(cs, ag, rg, ig, rmax, dmax, amax, inertia, theta, omega, dt):
    """Gondola hold torque [N m] (App. H.4-H.7) from the spin hold state of cs; 0 without a target."""
    target = cs.target
    if np.isnan(target):
        return 0.0
    e = target - theta
    cs.rate_lim = max(rmax, min(cs.rate_lim, abs(omega)))
    wd = math.copysign(min(ag * abs(e), math.sqrt(2.0 * dmax * abs(e)), cs.rate_lim), e)
    ew = wd - omega
    t_max = amax * inertia
    t = inertia * rg * ew + cs.spin_i
    tc = _clip(t, -t_max, t_max)
    if tc == t:
        cs.spin_i = _clip(cs.spin_i + inertia * ig * ew * dt, -t_max, t_max)
    return tc


@njit
def brake_target(theta, omega, decel):
    """Equilibrium orientation the spin-down ends at (App. H.4, AngleFunc): the next multiple of
    pi at or beyond the stopping angle theta + omega|omega|/(2 decel) in the spin's direction,
    so the gondola is never turned back."""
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


def section_table(sections) -> np.ndarray:
    """SECTION array of the sorted sections: type code (-1: no controller), s range, parameters."""
    tab = np.zeros(len(sections), SECTION)
    for i, sec in enumerate(sections):
        p = sec.params
        tab[i] = (SECTION_TYPES.index(sec.type) if sec.type in SECTION_TYPES else -1, sec.s_start, sec.s_end,
                  float(p.get("target_speed", 4.0)), float(p.get("accel", 2.0)), float(p.get("chain_speed", 4.0)),
                  float(p.get("decel", 2.0)), float(p.get("exit_speed", 1.0)))
    return tab


def control_gains(cfg: ControlSettings, mass, inertia, length, s0) -> np.ndarray:
    """The (1,) GAINS record of the settings, the control mass and spin inertia, the track length and start s."""
    k = np.zeros(1, GAINS)       # GAINS lists the speed, then the spin settings in their order
    k[0] = (*astuple(cfg.speed), *astuple(cfg.spin), cfg.ride.settle_time, mass, inertia, length, s0,
            s0 + length)
    return k


@njit
def section_at(sec, length, s):
    sw = s % length
    for i in range(sec.shape[0]):
        if sec[i].start <= sw < sec[i].end:
            return i
    return sec.shape[0] - 1


@njit
def _enter(cs, sec, k, i, t, s, v, theta, omega):
    prev = int(cs.cur)
    if prev >= 0 and sec[prev].type != GRAVITY:
        cs.last_ctl = prev
    cs.cur = i
    cs.t_enter, cs.s_enter, cs.v_enter = t, s, v
    cs.speed_i = 0.0
    typ = sec[i].type
    free = np.isnan(cs.target)
    if typ == BRAKE or (typ == TURN and free):
        spin_set_target(cs, k.rate_max, brake_target(theta, omega, k.decel_max), omega, True)
    elif typ == ENTRY or ((typ == EXIT or typ == LIFT) and free):   # the nearest full turn
        spin_set_target(cs, k.rate_max, 2.0 * math.pi * round(theta / (2.0 * math.pi)), omega, typ != ENTRY)
    a_b = sec[i].decel
    if typ == BRAKE:
        aim = max(sec[i].exit - k.brake_exit_margin, 0.0)
        length = k.brake_length_use * (sec[i].end - sec[i].start)
        need = (v * v - aim * aim) / (2.0 * length) if v > aim else 0.0
        # s of this lap where the aim speed is reached (s is unwrapped)
        cs.aim, cs.decel = aim, max(a_b, need)
        cs.s_aim = s + (sec[i].start + length - (s % k.length))


@njit
def _speed(cs, k, m, v, v_ref, a_ff, g_t, f_min, f_max, dt, integrate):
    return speed_force(cs, k.gain, k.integral_gain, m, v, v_ref, a_ff, g_t, f_min, f_max, dt, integrate)


@njit
def _force(cs, sec, k, i, t, dt, s, v, g_t, lap_done):
    m, typ = k.mass, sec[i].type
    tau = t - cs.t_enter
    if (typ == EXIT and not lap_done) or typ == LIFT:
        # a ramp from the entry speed up to the section's (the lift: a bumpless catch by the chain)
        if typ == LIFT:
            target, acc, f_max = sec[i].chain, k.chain_catch_accel, m * k.chain_accel_max
        else:
            target, acc, f_max = sec[i].target, sec[i].accel, m * k.drive_accel_max
        v_ref = min(target, max(cs.v_enter, 0.0) + acc * tau)
        a_ff = acc if v_ref < target else 0.0
        cs.v_ref = v_ref
        return _speed(cs, k, m, v, v_ref, a_ff, g_t, 0.0, f_max, dt, True)
    if typ == BRAKE:
        # distance profile: decelerate at a_b so as to reach the aim speed at s_aim and hold
        # it to the end; a car slower than the profile rolls free (never stalls on the brake)
        aim, a_b = cs.aim, cs.decel
        v_ref = math.sqrt(aim * aim + 2.0 * a_b * max(cs.s_aim - s, 0.0))
        a_ff = -a_b if (v_ref > aim and v >= v_ref) else 0.0
        cs.v_ref = v_ref        # an upper bound: a slower car rolls free
        return _speed(cs, k, m, v, v_ref, a_ff, g_t, -m * k.brake_decel_max, 0.0, dt, True)
    if typ == ENTRY or (typ == EXIT and lap_done):
        return _station_stop(cs, sec, k, i, dt, s, v, g_t)
    return 0.0


@njit
def _station_stop(cs, sec, k, i, dt, s, v, g_t):
    """Station tyres: brake along sqrt(2 a d) to the stop at s_start, creep a slow car on."""
    m = k.mass
    d = k.s_stop - s
    if cs.hold == 0.0 and (d <= 0.0 or (abs(v) < k.stop_speed and d < 0.05)):
        cs.hold = 1.0
    if cs.hold != 0.0:   # parking brake: opposes motion and the pull of gravity
        cs.v_ref = 0.0
        return _clip(-m * (k.hold_gain * v + g_t), -m * k.brake_decel_max, m * k.brake_decel_max)
    a_b = sec[i].decel
    v_prof = math.sqrt(2.0 * a_b * max(d, 0.0))
    cs.v_ref = v_prof
    if v > v_prof:
        return _speed(cs, k, m, v, v_prof, -a_b, g_t, -m * k.brake_decel_max, 0.0, dt, False)
    v_creep = min(v_prof, k.station_creep_speed)
    if v < v_creep:
        cs.v_ref = v_creep
        return _speed(cs, k, m, v, v_creep, 0.0, g_t, 0.0, m * k.drive_accel_max, dt, False)
    return 0.0


@njit
def _stall(cs, sec, k, i, t, v, lap_done):
    typ = sec[i].type
    if typ == ENTRY or (typ == EXIT and (lap_done or t - cs.t_enter < 3.0)):
        return 0
    if v >= k.stall_speed:
        return 0
    if typ == LIFT:
        return STALL_LIFT
    prev = int(cs.last_ctl)
    if typ == GRAVITY and prev >= 0 and sec[prev].type == LIFT and cs.crest == 0.0:
        return STALL_CREST
    return STALL


@njit
def _finished(cs, k, t, v, theta, omega):
    err = 0.0 if np.isnan(cs.target) else cs.target - theta
    settled = (cs.hold != 0.0 and abs(v) < k.stop_speed and abs(err) < k.settled_angle and abs(omega) < k.settled_rate)
    if not settled:
        cs.settled = np.nan
        return False
    if np.isnan(cs.settled):
        cs.settled = t
    return t - cs.settled >= k.settle_time


@njit
def control_update(cs, sec, k, t, dt, s, v, g_t, theta, omega):
    """One step of the whole-cycle controller (state cs in place: force, torque, v_ref, done).
    Returns 0 or a STALL_* code (its message: :meth:`RideController.stall_message`)."""
    i = section_at(sec, k.length, s)
    lap_done = s - k.s0 > 0.5 * k.length
    if i != int(cs.cur):
        _enter(cs, sec, k, i, t, s, v, theta, omega)
    typ = sec[i].type
    if typ == LIFT:
        cs.crest = 0.0
    elif g_t > 0.5:            # going downhill: past a crest
        cs.crest = 1.0
    code = _stall(cs, sec, k, i, t, v, lap_done)
    if code:
        return code
    cs.v_ref = np.nan
    f = _force(cs, sec, k, i, t, dt, s, v, g_t, lap_done)
    if typ == GRAVITY:
        cs.target = np.nan
        cs.spin_i = 0.0
    tq = spin_torque(cs, k.angle_gain, k.rate_gain, k.spin_integral_gain, k.rate_max, k.decel_max, k.accel_max,
                     k.inertia, theta, omega, dt)
    done = _finished(cs, k, t, v, theta, omega)
    cs.force, cs.torque, cs.done = f, tq, 1.0 if done else 0.0
    return 0


class RideController:
    """The whole cycle: station exit, lift, gravity run, brake, turnaround, station entry.

    ``sections``: coaster_mj.track.Section over [0, track_length); ``s`` of :meth:`update` is the
    beam CoM's heartline s unwrapped (past the track length on the way back into the station).
    State ``state`` (CONTROL), sections ``table``, settings ``k``: the compiled ride loop steps
    them with the same :func:`control_update` as :meth:`update`.
    """

    def __init__(self, sections, track_length: float, s_start: float, mass: float,
                 spin_inertia: float, settings: ControlSettings = ControlSettings(),
                 theta_start: float = 0.0, moving_start: bool = False):
        self.sections = sorted(sections, key=lambda x: x.s_start)
        self.length, self.s0, self.mass = track_length, s_start, mass
        self.cfg = settings
        self.s_stop = s_start + track_length
        self.table = section_table(self.sections)
        self.k = control_gains(settings, float(mass), float(spin_inertia), float(track_length), float(s_start))
        first = self.section_at(s_start)
        if first.type != "station_exit" and not moving_start:   # a car placed moving may start anywhere
            raise CoasterError(f"sections.toml: the car starts at s = {s_start:.2f} m in a {first.type!r} "
                               "section; it must start in the station_exit section")
        self.state = control_state()
        self.state[0]["rate_lim"] = settings.spin.rate_max
        spin_set_target(self.state[0], settings.spin.rate_max,
                        2.0 * math.pi * round(theta_start / (2.0 * math.pi)), 0.0, False)

    def hold_angle(self, target: float) -> None:
        """Hold the gondola at ``target`` [rad] (not the nearest full turn) from the start until
        a section releases it (the gravity run): the release angle of an operating case."""
        spin_set_target(self.state[0], self.cfg.spin.rate_max, float(target), 0.0, True)

    def section_at(self, s: float):
        return self.sections[section_at(self.table, float(self.length), float(s))]

    @property
    def current(self):
        i = int(self.state[0]["cur"])
        return self.sections[i] if i >= 0 else None

    # -- per step -------------------------------------------------------------------------
    def update(self, t: float, dt: float, s: float, v: float, g_t: float,
               theta: float, omega: float) -> ControlOutput:
        st = self.state[0]
        code = control_update(st, self.table, self.k[0], float(t), float(dt), float(s), float(v), float(g_t),
                              float(theta), float(omega))
        if code:
            raise CoasterError(self.stall_message(code, t, s))
        return ControlOutput(float(st["force"]), float(st["torque"]), self.current.type, bool(st["done"]),
                             float(st["v_ref"]))

    def stall_message(self, code: int, t: float, s: float) -> str:
        """The error text of a STALL_* code of :func:`control_update` (state as it stopped)."""
        sp, sec = self.cfg.speed, self.current
        where = f"s = {s % self.length:.2f} m ({sec.type} section {sec.s_start:g}-{sec.s_end:g} m, t = {t:.1f} s)"
        if code == STALL_LIFT:
            return (f"the lift cannot carry the car to the crest: the car stalled at {where}; "
                    f"the chain force limit is {self.mass * sp.chain_accel_max:.0f} N")
        if code == STALL_CREST:
            prev = self.sections[int(self.state[0]["last_ctl"])]
            return (f"the lift does not carry the car over the crest: the car stopped at {where}, "
                    f"after the lift section ended at s = {prev.s_end:g} m")
        return f"the car stalled at {where}"
