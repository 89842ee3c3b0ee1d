"""Vehicle definition: typed, validated objects loaded from ``models/spinning_car.toml``.

Bodies and masses are thesis Table 2.1, joints Table 2.2, wheel radii Table E.1, joint centres
App. L, passengers and occupancy §2.7/Fig. 2.15, rotating-part inertia App. H.4 (thesis §2.2, Tables 2.1-2.2).
Every point is given in the vehicle (beam) frame at the nominal pose (straight level track,
gondola angle 0): x forward, y left, z up, origin on the heartline below the pivot axis.
Bad input raises :class:`CoasterError` naming the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.toml import read_toml
from coaster_mj.params import REQUIRED, Fields
from coaster_mj.vehicle.beam_section import load_beam_params, mass_properties

JOINT_TYPES = ("free", "revolute", "spherical", "prismatic")
# Table 2.2 body topology the MJCF generator and the loads extraction rely on.
REQUIRED_BODIES = ("gondola", "beam", "front_axle", "rear_axle")
REQUIRED_JOINTS = {"pivot": ("beam", "gondola"), "front": ("beam", "front_axle"),
                   "rear": ("beam", "rear_axle")}
BOGIE_KEYS = ("fl", "fr", "rl", "rr")


@dataclass(frozen=True)
class Body:
    """A rigid body: mass [kg], CoM and inertia about the CoM (vehicle axes, nominal pose)."""
    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray          # (3, 3) symmetric positive definite
    notes: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Joint:
    name: str
    type: str                    # free | revolute | spherical | prismatic
    parent: str
    child: str
    anchor: np.ndarray           # joint centre (vehicle frame)
    axis: np.ndarray | None      # unit axis for revolute / prismatic
    note: str = ""


@dataclass(frozen=True)
class Bogie:
    """A wheel carrier (§2.3.1): two wheel stations, each with running, guide and upstop wheel."""
    key: str                     # fl, fr, rl, rr
    body: str
    side: int                    # +1 left rail, -1 right rail
    wheel_x: tuple[float, float]
    running_wheel_bodies: tuple[str, ...]   # () when the running wheels are fixed to the bogie


@dataclass(frozen=True)
class Wheels:
    running_radius: float
    guide_radius: float
    upstop_radius: float
    rail_tube_radius: float
    width: float


@dataclass(frozen=True)
class Passenger:
    mass: float
    com: np.ndarray              # passenger frame (x facing, y left, z up), from the seat point
    inertia: np.ndarray          # (3, 3) about its CoM, passenger frame
    pmp: np.ndarray              # passenger measurement point, passenger frame


@dataclass(frozen=True)
class Seat:
    index: int
    position: np.ndarray         # seat reference point, vehicle frame, gondola angle 0
    facing: float                # yaw of the passenger x axis about vehicle z [rad]

    def rotation(self) -> np.ndarray:
        """Passenger-frame axes as columns in vehicle (gondola) axes."""
        c, s = math.cos(self.facing), math.sin(self.facing)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Follower:
    """A follower point (§2.3.1): running-wheel contact projected onto the rail heartline."""
    name: str                    # e.g. follower_fl_1
    bogie: str                   # fl, fr, rl, rr
    body: str                    # body carrying it (bogie or sliding running wheel)
    side: int                    # +1 left rail, -1 right rail
    point: np.ndarray            # vehicle frame, nominal pose (on the rail centre line)


@dataclass(frozen=True)
class ConstraintParams:
    timestep: float
    timeconst: float
    dampratio: float
    impedance: float
    anchor_distance: float
    max_drift: float
    reanchor_every: int = 1


CONTACT_MODELS = ("rigid", "compliant")


@dataclass(frozen=True)
class ContactSpec:
    """Wheel-rail contact of the vehicle file: ``rigid`` (the thesis's point-on-curve rows,
    §2.3) or ``compliant`` (Hertz + Hunt-Crossley per wheel, coaster_mj/sim/contact.py). Plays
    per wheel set (bogie key, station 1-based) [m]: between running and up-stop wheel
    (vertical) and between the guide wheels and their rails (lateral, total per station)."""

    model: str = "rigid"
    play_vertical: dict = field(default_factory=dict)
    play_lateral: dict = field(default_factory=dict)
    hunt_crossley_alpha: float = 0.0     # [s/m]
    stiffness_scale: float = 1.0         # factor on the Hertz constant K (sweep factor)
    irregularity: str = ""               # the rails' irregularity file, relative to the vehicle file ("": design rails)


BEAM_MODELS = ("rigid", "flexible")


@dataclass(frozen=True)
class FlexibleBeamSpec:
    """The chassis beam in the ride: ``rigid`` (the thesis's multibody beam, §2.2) or
    ``flexible`` (its Craig–Bampton reduced FE in the floating frame, docs/flexible_beam.md):
    the reduction's frequency cut-off [Hz], the elastic modes' damping ratio, the FE mesh size
    [m] the reduction is made on, and optionally ``reduced_beam``: a reduced-beam file (or a
    modal stage directory) to ride with instead of reducing the [beam_section] FE."""

    model: str = "rigid"
    cutoff_hz: float = 0.0
    damping_ratio: float = 0.0
    mesh_size: float = 0.0
    reduced_beam: str = ""               # absolute path, or "" (reduce the [beam_section] FE)

    @property
    def flexible(self) -> bool:
        return self.model == "flexible"


@dataclass(frozen=True)
class Vehicle:
    """The whole vehicle definition (thesis §2.2, Tables 2.1-2.2)."""
    name: str
    source: str
    sha256: str
    joint_height: float
    gauge: float
    wheels: Wheels
    bodies: dict[str, Body]
    joints: dict[str, Joint]
    bogies: dict[str, Bogie]
    passenger: Passenger
    seats: dict[int, Seat]
    occupancy: dict[int, tuple[int, ...]]
    constraints: ConstraintParams
    # seat -> passenger mass [kg] where it differs from [passenger] mass (operating-case
    # sweeps); the passenger's inertia scales with its mass (same body shape, other density)
    seat_mass: dict[int, float] = field(default_factory=dict)
    beam_source: str = ""        # where the beam body's mass properties come from
    contact: ContactSpec = field(default_factory=ContactSpec)
    beam_model: FlexibleBeamSpec = field(default_factory=FlexibleBeamSpec)

    # ---- derived geometry -----------------------------------------------------------------
    @property
    def empty_mass(self) -> float:
        return sum(b.mass for b in self.bodies.values())

    def followers(self) -> list[Follower]:
        """Eight follower points, two per bogie, in bogie order fl, fr, rl, rr."""
        out = []
        for key in BOGIE_KEYS:
            b = self.bogies[key]
            for i, x in enumerate(b.wheel_x):
                body = b.running_wheel_bodies[i] if b.running_wheel_bodies else b.body
                out.append(Follower(f"follower_{key}_{i + 1}", key, body, b.side,
                                    np.array([x, b.side * 0.5 * self.gauge, 0.0])))
        return out

    def wheel_centres(self, bogie: str) -> dict[str, np.ndarray]:
        """Wheel centres of a bogie (vehicle frame): running on top of the rail tube, guide on
        its outer side, upstop underneath (radii Table E.1)."""
        b, w = self.bogies[bogie], self.wheels
        y = b.side * 0.5 * self.gauge
        out = {}
        for i, x in enumerate(b.wheel_x):
            out[f"running_{bogie}_{i + 1}"] = np.array([x, y, w.rail_tube_radius + w.running_radius])
            out[f"guide_{bogie}_{i + 1}"] = np.array([x, y + b.side * (w.rail_tube_radius + w.guide_radius), 0.0])
            out[f"upstop_{bogie}_{i + 1}"] = np.array([x, y, -(w.rail_tube_radius + w.upstop_radius)])
        return out

    def passenger_com(self, seat: int) -> np.ndarray:
        st = self.seats[seat]
        return st.position + st.rotation() @ self.passenger.com

    def pmp_point(self, seat: int) -> np.ndarray:
        st = self.seats[seat]
        return st.position + st.rotation() @ self.passenger.pmp

    def passenger_mass(self, seat: int) -> float:
        return float(self.seat_mass.get(seat, self.passenger.mass))

    def passenger_inertia(self, seat: int) -> np.ndarray:
        """Inertia about the passenger CoM, passenger frame, scaled with the seat's mass."""
        if seat not in self.seat_mass:
            return self.passenger.inertia
        return self.passenger.inertia * (self.seat_mass[seat] / self.passenger.mass)

    def occupied(self, config: int) -> tuple[int, ...]:
        if config not in self.occupancy:
            raise CoasterError(f"{self.source}: occupancy configuration {config} is not defined "
                               f"(known: {sorted(self.occupancy)})")
        return self.occupancy[config]

    def rotating_part(self, config: int) -> tuple[float, np.ndarray, np.ndarray]:
        """Mass, CoM (vehicle frame) and inertia about that CoM of gondola + passengers (§2.8.1)."""
        g = self.bodies["gondola"]
        parts = [(g.mass, g.com, g.inertia)]
        for k in self.occupied(config):
            r = self.seats[k].rotation()
            parts.append((self.passenger_mass(k), self.passenger_com(k), r @ self.passenger_inertia(k) @ r.T))
        m = sum(q[0] for q in parts)
        c = sum(q[0] * q[1] for q in parts) / m
        inertia = np.zeros((3, 3))
        for mi, ci, ii in parts:
            d = ci - c
            inertia += ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
        return m, c, inertia

    def spin_inertia(self, config: int) -> float:
        """Rotating-part moment of inertia about the pivot axis (vehicle z through the pivot)."""
        m, c, inertia = self.rotating_part(config)
        d = c - self.joints["pivot"].anchor
        return float(inertia[2, 2] + m * (d[0] ** 2 + d[1] ** 2))


# ---- loading and validation ---------------------------------------------------------------

# the smallest principal moment of inertia of a body [kg m^2]: the lightest bodies of the car,
# the 6.4 kg running wheels, have 0.0308 (Table 2.1, solid disc); 1e-6 is a 10 g, 1 cm body
MIN_PRINCIPAL_MOMENT = 1e-6


class _Reader(Fields):
    """Field access with one clear error naming the file and the dotted field (params.Fields,
    with the vehicle file's own vectors and inertias)."""

    def number(self, d: dict, key: str, where: str, positive: bool = False, default=None) -> float:
        return super().number(d, key, where, REQUIRED if default is None else float(default),
                              gt=0.0 if positive else None)

    def vector(self, d: dict, key: str, where: str, n: int = 3) -> np.ndarray:
        v = d.get(key)
        if v is None:
            self.fail(f"{where}.{key}", "missing value")
        try:
            a = np.asarray(v, dtype=float) if isinstance(v, list) and not any(isinstance(x, bool) for x in v) \
                else np.array([None])
        except (TypeError, ValueError, OverflowError):
            self.fail(f"{where}.{key}", f"must be a list of {n} numbers, got {v!r}")
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            self.fail(f"{where}.{key}", f"must be a list of {n} finite numbers, got {v!r}")
        for i, x in enumerate(v):
            self.physical(f"{where}.{key}[{i}]", x)
        return a

    def inertia(self, d: dict, key: str, where: str) -> np.ndarray:
        v = d.get(key)
        if v is None:
            self.fail(f"{where}.{key}", "missing value")
        try:
            a = np.asarray(v, dtype=float) if isinstance(v, list) and not any(isinstance(x, bool) for x in v) \
                else np.array([])
        except (TypeError, ValueError, OverflowError):
            a = np.array([])
        for i, x in enumerate(v if a.shape in ((3,), (6,)) and np.all(np.isfinite(a)) else ()):
            self.physical(f"{where}.{key}[{i}]", x)
        if a.shape == (3,):
            full = np.diag(a)
        elif a.shape == (6,):
            xx, yy, zz, xy, xz, yz = a
            full = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        else:
            self.fail(f"{where}.{key}", f"must be [Ixx, Iyy, Izz] or [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], got {v!r}")
        ev = np.linalg.eigvalsh(full) if np.all(np.isfinite(full)) else np.array([-1.0])
        if ev.min() <= 0:
            self.fail(f"{where}.{key}", f"inertia must be positive definite (eigenvalues {np.round(ev, 6).tolist()})")
        if ev.min() < MIN_PRINCIPAL_MOMENT:
            self.fail(f"{where}.{key}", f"smallest principal moment {ev.min():.3g} kg m^2 is below "
                      f"{MIN_PRINCIPAL_MOMENT:g} kg m^2 (no body of a car is a needle: a 6.4 kg wheel has 0.03)")
        a1, a2, a3 = np.sort(ev)
        if a1 + a2 < a3 * (1 - 1e-9):
            self.fail(f"{where}.{key}", f"principal moments {np.round(ev, 6).tolist()} violate the triangle "
                      "inequality (no physical body has them)")
        return full


def load_vehicle(path: str | Path) -> Vehicle:
    """Load and validate a vehicle TOML (see models/spinning_car.toml for the layout)."""
    path = Path(path)
    if not path.is_file():
        raise CoasterError(f"{path}: vehicle file not found")
    raw = read_toml(path, "vehicle file")
    r = _Reader(str(path), "vehicle")
    _check_keys(r, raw)
    veh = r.table(raw, "vehicle", "")
    ti = r.table(raw, "track_interface", "")
    gauge = r.number(ti, "gauge", "track_interface", positive=True)
    jh = r.number(veh, "joint_height", "vehicle", positive=True)
    wheels = _wheels(r, r.table(raw, "wheels", ""))
    bodies = _bodies(r, r.table(raw, "bodies", ""))
    joints = _joints(r, r.table(raw, "joints", ""), bodies)
    beam_source = _beam_from_section(r, raw, path, bodies, joints)
    bogies = _bogies(r, r.table(raw, "bogies", ""), bodies, joints)
    passenger = _passenger(r, r.table(raw, "passenger", ""))
    seats = _seats(r, r.table(raw, "seats", ""))
    occupancy = _occupancy(r, r.table(raw, "occupancy", ""), seats)
    cons = _constraints(r, r.table(raw, "constraints", ""))
    contact = _contact(r, raw, veh, bogies)
    beam_model = _beam_model(r, raw, veh, path)
    v = Vehicle(r.string(veh, "name", "vehicle", path.stem), str(path), file_hash(path), jh, gauge, wheels, bodies,
                joints, bogies, passenger, seats, occupancy, cons, beam_source=beam_source, contact=contact,
                beam_model=beam_model)
    _check_wheel_geometry(r, v)
    return v


# Keys each table may hold (besides provenance notes: any key ending in "note"). A typo is
# refused with the nearest name instead of silently keeping a default. [beam_section] belongs
# to the beam FE model, which checks its own keys (coaster_mj.fem.beam).
TOP_TABLES = ("vehicle", "track_interface", "wheels", "bodies", "joints", "bogies", "passenger", "seats",
              "occupancy", "constraints", "beam_section", "contact", "flexible_beam",
              "fatigue")   # [[fatigue.welds]]: read and checked by coaster_mj.fem.fatigue.load_welds
TABLE_KEYS = {
    "vehicle": ("name", "joint_height", "contact", "beam"),
    "track_interface": ("gauge",),
    "wheels": ("running_radius", "guide_radius", "upstop_radius", "rail_tube_radius", "width"),
    "passenger": ("mass", "com", "inertia", "pmp"),
    "constraints": ("timestep", "timeconst", "dampratio", "impedance", "anchor_distance", "max_drift",
                    "reanchor_every"),
}
ENTRY_KEYS = {   # tables of named entries: [bodies.X], [joints.X], ...
    "bodies": ("mass", "com", "inertia", "mass_properties"),
    "joints": ("type", "parent", "child", "anchor", "axis"),
    "bogies": ("body", "side", "wheel_x", "running_wheel_bodies"),
    "seats": ("position", "facing_deg"),
    "occupancy": ("seats",),
}


def _check_keys(r: _Reader, raw: dict) -> None:
    r.only(raw, TOP_TABLES)
    for name, keys in TABLE_KEYS.items():
        if isinstance(raw.get(name), dict):
            r.only(raw[name], keys, name, notes=True)
    for name, keys in ENTRY_KEYS.items():
        entries = raw.get(name)
        if not isinstance(entries, dict):
            continue
        if name == "bogies":
            r.only(entries, BOGIE_KEYS, name)
        for key, entry in entries.items():
            if isinstance(entry, dict):
                r.only(entry, keys, f"{name}.{key}", notes=True)


CONTACT_KEYS = ("play_vertical", "play_lateral", "hunt_crossley_alpha", "stiffness_scale", "wheel_sets",
                "irregularity")
PLAY_MAX_MM = 50.0    # a clearance beyond 5 cm is no wheel set: the up-stop would not hold the car


def _model_table(r: _Reader, raw: dict, veh: dict, field: str, table: str, choices, keys, what: str,
                 needs: str) -> dict | None:
    """[vehicle] ``field`` (default 'rigid') and the table of its other model: None for 'rigid'
    (a [``table``] is then refused), else [``table``], required, holding only ``keys``."""
    model = Fields.string(r, veh, field, "vehicle", "rigid", choices=choices)
    t = raw.get(table)
    if model == "rigid":
        if t is not None:
            r.fail(table, f"holds {what} parameters but vehicle.{field} = 'rigid'")
        return None
    if not isinstance(t, dict):
        r.fail(table, f"missing table: vehicle.{field} = '{model}' needs {needs}")
    r.only(t, keys, table, notes=True)
    return t


def _contact(r: _Reader, raw: dict, veh: dict, bogies: dict) -> ContactSpec:
    """[vehicle] contact and, for ``compliant``, the [contact] table (plays in mm)."""
    c = _model_table(r, raw, veh, "contact", "contact", CONTACT_MODELS, CONTACT_KEYS, "compliant-contact",
                     "the plays and the damping")
    if c is None:
        return ContactSpec()
    mm = {"ge": 0.0, "le": PLAY_MAX_MM, "unit": "mm"}
    pv = Fields.number(r, c, "play_vertical", "contact", **mm)
    pl = Fields.number(r, c, "play_lateral", "contact", **mm)
    alpha = Fields.number(r, c, "hunt_crossley_alpha", "contact", ge=0.0, le=10.0, unit="s/m")
    scale = Fields.number(r, c, "stiffness_scale", "contact", 1.0, gt=0.0, le=1.0e6)
    irregularity = Fields.string(r, c, "irregularity", "contact", "")
    sets = {(b, i + 1): (pv, pl) for b in BOGIE_KEYS if b in bogies for i in range(len(bogies[b].wheel_x))}
    ws = r.table(c, "wheel_sets", "contact", required=False)
    names = {f"{b}_{i}": (b, i) for b, i in sets}
    r.only(ws, names, "contact.wheel_sets")
    for name, entry in ws.items():
        where = f"contact.wheel_sets.{name}"
        if not isinstance(entry, dict):
            r.fail(where, "must be a table")
        r.only(entry, ("play_vertical", "play_lateral"), where, notes=True)
        key = names[name]
        sets[key] = (Fields.number(r, entry, "play_vertical", where, sets[key][0], **mm),
                     Fields.number(r, entry, "play_lateral", where, sets[key][1], **mm))
    return ContactSpec("compliant", {k: v[0] * 1e-3 for k, v in sets.items()},
                       {k: v[1] * 1e-3 for k, v in sets.items()}, alpha, scale, irregularity)


FLEXIBLE_KEYS = ("cutoff_hz", "damping_ratio", "mesh_size", "reduced_beam")


def _beam_model(r: _Reader, raw: dict, veh: dict, path: Path) -> FlexibleBeamSpec:
    """[vehicle] beam and, for ``flexible``, the [flexible_beam] table (docs/flexible_beam.md)."""
    f = _model_table(r, raw, veh, "beam", "flexible_beam", BEAM_MODELS, FLEXIBLE_KEYS, "flexible-beam",
                     "the cut-off, the damping and the mesh")
    if f is None:
        return FlexibleBeamSpec()
    cutoff = Fields.number(r, f, "cutoff_hz", "flexible_beam", gt=0.0, unit="Hz")
    zeta = Fields.number(r, f, "damping_ratio", "flexible_beam", gt=0.0, lt=1.0)
    mesh = Fields.number(r, f, "mesh_size", "flexible_beam", gt=0.0, le=0.5, unit="m")
    rb = Fields.string(r, f, "reduced_beam", "flexible_beam", "")
    if rb:
        rb = str((path.parent / rb).resolve())
    return FlexibleBeamSpec("flexible", cutoff, zeta, mesh, rb)


def _wheels(r: _Reader, d: dict) -> Wheels:
    keys = ("running_radius", "guide_radius", "upstop_radius", "rail_tube_radius")
    vals = [r.number(d, k, "wheels", positive=True) for k in keys]
    return Wheels(*vals, width=r.number(d, "width", "wheels", positive=True, default=0.1))


BEAM_FROM_SECTION = "beam_section"


def _bodies(r: _Reader, d: dict) -> dict[str, Body]:
    out = {}
    for name, b in d.items():
        where = f"bodies.{name}"
        if not isinstance(b, dict):
            r.fail(where, "must be a table")
        if "mass_properties" in b:
            if name != "beam" or b["mass_properties"] != BEAM_FROM_SECTION:
                r.fail(f"{where}.mass_properties", f"only bodies.beam takes mass_properties = '{BEAM_FROM_SECTION}'")
            given = [k for k in ("mass", "com", "inertia") if k in b]
            if given:
                r.fail(f"{where}.{given[0]}", f"comes from [beam_section] (mass_properties = '{BEAM_FROM_SECTION}'): "
                       "give no second value that could differ")
            out[name] = Body(name, 1.0, np.zeros(3), np.eye(3), {k: v for k, v in b.items() if k.endswith("note")})
            continue
        out[name] = Body(name, r.number(b, "mass", where, positive=True), r.vector(b, "com", where),
                         r.inertia(b, "inertia", where),
                         {k: v for k, v in b.items() if k.endswith("note")})
    for name in REQUIRED_BODIES:
        if name not in out:
            r.fail(f"bodies.{name}", "missing body (Table 2.1)")
    return out


def _beam_from_section(r: _Reader, raw: dict, path: Path, bodies: dict, joints: dict) -> str:
    """Replace the beam body's mass properties by those of ``[beam_section]`` (one beam).

    The FE beam frame (App. L origin) and the vehicle frame share their axes; the offset is that
    of the joint centres, which must agree for every joint both files name.
    """
    b = raw.get("bodies", {}).get("beam", {})
    if b.get("mass_properties") != BEAM_FROM_SECTION:
        if "beam_section" in raw:
            r.fail("bodies.beam", f"with a [beam_section] the beam's mass properties must come from it: set "
                   f"mass_properties = '{BEAM_FROM_SECTION}' instead of mass, com and inertia")
        return "explicit [bodies.beam] values (no [beam_section])"
    if "beam_section" not in raw:
        r.fail("bodies.beam.mass_properties", "no [beam_section] table to take them from")
    p = load_beam_params(path)
    offset = section_offset(p, joints, r)
    mp = mass_properties(p)
    old = bodies["beam"]
    bodies["beam"] = Body("beam", mp.mass, mp.com + offset, mp.inertia.copy(), old.notes)
    return mp.source


def section_offset(p, joints: dict, r: _Reader | None = None) -> np.ndarray:
    """Vehicle-frame position of the [beam_section] origin: joint anchor minus FE joint point."""
    shared = [j for j in p.joints if j.name in joints]
    if not shared:
        (r.fail if r else _raise)("beam_section.joints", "names none of the vehicle's joints (pivot, front, rear)")
    offs = np.array([joints[j.name].anchor - np.asarray(j.point) for j in shared])
    for j, o in zip(shared, offs, strict=True):
        if np.abs(o - offs[0]).max() > 1e-6:
            msg = (f"joint '{j.name}' at {list(j.point)} does not map onto joints.{j.name}.anchor "
                   f"{joints[j.name].anchor.tolist()} with the offset {np.round(offs[0], 6).tolist()} of "
                   f"joint '{shared[0].name}' (the two frames differ by a translation only)")
            (r.fail if r else _raise)(f"beam_section.joints.{j.name}.point", msg)
    return offs[0]


def _raise(where: str, what: str):
    raise CoasterError(f"{where}: {what}")


def _joints(r: _Reader, d: dict, bodies: dict) -> dict[str, Joint]:
    out = {}
    children = set()
    for name, j in d.items():
        where = f"joints.{name}"
        if not isinstance(j, dict):
            r.fail(where, "must be a table")
        jt = r.string(j, "type", where, choices=JOINT_TYPES)
        parent, child = r.string(j, "parent", where), r.string(j, "child", where)
        if parent != "world" and parent not in bodies:
            r.fail(f"{where}.parent", f"unknown body {parent!r}")
        if child not in bodies:
            r.fail(f"{where}.child", f"unknown body {child!r}")
        if child in children:
            r.fail(f"{where}.child", f"body {child!r} already has a joint to its parent (tree topology)")
        children.add(child)
        axis = None
        if jt in ("revolute", "prismatic"):
            axis = r.vector(j, "axis", where)
            n = np.linalg.norm(axis)
            if n < 1e-12:
                r.fail(f"{where}.axis", "must be a non-zero vector")
            axis = axis / n
        if (jt == "free") != (parent == "world"):
            r.fail(f"{where}.type", "only the floating base (parent 'world') has a free joint")
        out[name] = Joint(name, jt, parent, child, r.vector(j, "anchor", where), axis, str(j.get("note", "")))
    for name, (parent, child) in REQUIRED_JOINTS.items():
        if name not in out or (out[name].parent, out[name].child) != (parent, child):
            r.fail(f"joints.{name}", f"Table 2.2 needs a joint '{name}' from {parent} to {child}")
    missing = [b for b in bodies if b not in children]
    if missing:
        r.fail("joints", f"bodies without a joint to a parent: {', '.join(missing)}")
    roots = [j for j in out.values() if j.parent == "world"]
    if len(roots) != 1 or roots[0].child != "beam":
        r.fail("joints", "exactly one free joint from 'world' to 'beam' (the floating base) is required")
    return out


def _bogies(r: _Reader, d: dict, bodies: dict, joints: dict) -> dict[str, Bogie]:
    out = {}
    for key in BOGIE_KEYS:
        where = f"bogies.{key}"
        b = r.table(d, key, "bogies")
        body = r.string(b, "body", where)
        if body not in bodies:
            r.fail(f"{where}.body", f"unknown body {body!r}")
        side = {"left": 1, "right": -1}[r.string(b, "side", where, choices=("left", "right"))]
        wx = r.vector(b, "wheel_x", where, n=2)
        rw = r.strings(b, "running_wheel_bodies", where, ())
        if len(rw) not in (0, 2):
            r.fail(f"{where}.running_wheel_bodies", "must list 0 or 2 bodies")
        for w in rw:
            if w not in bodies:
                r.fail(f"{where}.running_wheel_bodies", f"unknown body {w!r}")
            j = next((q for q in joints.values() if q.child == w), None)
            if j is None or j.type != "prismatic" or j.parent != body:
                r.fail(f"{where}.running_wheel_bodies", f"{w!r} must hang on a prismatic joint from {body!r}")
        out[key] = Bogie(key, body, side, (float(wx[0]), float(wx[1])), rw)
    return out


def _passenger(r: _Reader, d: dict) -> Passenger:
    w = "passenger"
    return Passenger(r.number(d, "mass", w, positive=True), r.vector(d, "com", w), r.inertia(d, "inertia", w),
                     r.vector(d, "pmp", w))


def _seats(r: _Reader, d: dict) -> dict[int, Seat]:
    out = {}
    for k, s in d.items():
        where = f"seats.{k}"
        if not str(k).isdigit():
            r.fail(where, "seat keys must be integers 1, 2, ...")
        if not isinstance(s, dict):
            r.fail(where, "must be a table")
        out[int(k)] = Seat(int(k), r.vector(s, "position", where),
                           math.radians(r.number(s, "facing_deg", where)))
    if not out:
        r.fail("seats", "no seats defined")
    return out


def _occupancy(r: _Reader, d: dict, seats: dict) -> dict[int, tuple[int, ...]]:
    if not d:
        r.fail("occupancy", "no configurations: give at least [occupancy.1] seats = [...] (Fig. 2.15)")
    out = {}
    for k, o in d.items():
        where = f"occupancy.{k}"
        if not str(k).isdigit():
            r.fail(where, "configuration keys must be integers 1, 2, ...")
        lst = o.get("seats") if isinstance(o, dict) else None
        if not isinstance(lst, list) or not lst:
            r.fail(f"{where}.seats", "must be a non-empty list of seat numbers")
        for s in lst:
            if isinstance(s, bool) or not isinstance(s, int) or s not in seats:
                r.fail(f"{where}.seats", f"unknown seat {s!r} (seats: {sorted(seats)})")
        if len(set(lst)) != len(lst):
            r.fail(f"{where}.seats", "a seat is listed twice")
        out[int(k)] = tuple(int(s) for s in lst)
    return out


def _constraints(r: _Reader, d: dict) -> ConstraintParams:
    w = "constraints"
    p = ConstraintParams(*(r.number(d, k, w, positive=True) for k in
                           ("timestep", "timeconst", "dampratio", "impedance", "anchor_distance", "max_drift")),
                         reanchor_every=r.integer(d, "reanchor_every", w, 1, ge=1))
    if p.timestep > 1e-3:
        r.fail(f"{w}.timestep", f"must be <= 0.001 s (the time-step study's validated range), got {p.timestep}")
    if not p.impedance < 1.0:
        r.fail(f"{w}.impedance", f"must lie in (0, 1), got {p.impedance}")
    return p


def _check_wheel_geometry(r: _Reader, v: Vehicle, tol: float = 1e-3) -> None:
    """Running wheels must sit on the rail tubes at +/- gauge/2 (Table E.1 radii, App. C)."""
    for key, b in v.bogies.items():
        centres = v.wheel_centres(key)
        for i, w in enumerate(b.running_wheel_bodies):
            c = centres[f"running_{key}_{i + 1}"]
            if np.linalg.norm(v.bodies[w].com - c) > tol:
                r.fail(f"bodies.{w}.com", f"running-wheel centre {v.bodies[w].com.tolist()} is not on the rail: "
                       f"expected {np.round(c, 5).tolist()} from track_interface.gauge = {v.gauge} and "
                       "wheels.running_radius + rail_tube_radius")
        hinge = next((j for j in v.joints.values() if j.child == b.body), None)
        if hinge is not None and abs(hinge.anchor[1] - b.side * 0.5 * v.gauge) > 0.25 * v.gauge:
            r.fail(f"joints.{hinge.name}.anchor", f"bogie {key} hinge y = {hinge.anchor[1]} is not above its "
                   f"rail at y = {b.side * 0.5 * v.gauge} (gauge {v.gauge})")
