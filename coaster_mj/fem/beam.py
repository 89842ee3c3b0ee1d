"""Parameters of the main chassis beam FE model, read from ``[beam_section]`` (thesis §3.2, App. L).

The thesis meshes a CAD part; ours is a parametric hollow rectangular box (webs and flanges of
``wall_thickness``) closed by end plates, with a transverse diaphragm and thickened flanges at
each of the three joints (front spherical, rear revolute, gondola pivot). Every dimension is a
TOML value; this module only reads and validates them. Frame: vehicle (x forward, y left, z up),
the beam occupying x in [0, length], y in [-width, 0], z in [0, height].
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.io import read_toml
from coaster_mj.params import Fields, finite_number

PILOT_DOFS = ("ux", "uy", "uz", "rx", "ry", "rz")
FACES = ("top", "bottom", "left", "right")


@dataclass(frozen=True)
class Joint:
    """A pilot node (App. L) rigidly coupled to interface patches on the given flange faces."""

    name: str
    point: tuple[float, float, float]
    faces: tuple[str, ...] = ("top", "bottom")
    fixed: tuple[str, ...] = ()


@dataclass(frozen=True)
class BeamParams:
    """All inputs of the beam FE model (SI units). See models/spinning_car.toml for the reasons."""

    length: float = 3.378
    height: float = 0.2655
    width: float = 0.2685
    wall_thickness: float = 0.034
    end_plate_thickness: float = 0.025
    diaphragm_thickness: float = 0.03
    pad_length: float = 0.2
    pad_thickness: float = 0.02
    interface_size: float = 0.11
    stress_exclusion: float = 0.03
    mesh_size: float = 0.025
    refine_factor: int = 2
    refine_radius: float = 0.15
    E: float = 200e9
    nu: float = 0.3
    rho: float = 7500.0
    accel_ref_point: tuple[float, float, float] = (1.68895, -0.13575, 0.13275)
    joints: tuple[Joint, ...] = field(default_factory=tuple)
    source: str = "<defaults>"

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise CoasterError(f"{self.source}: [beam_section.joints] has no joint '{name}'")

    def with_(self, **changes) -> BeamParams:
        """A copy with some values changed, validated again (e.g. ``mesh_size``)."""
        return validate(replace(self, **{k: v for k, v in changes.items() if v is not None}))


_FLOAT_KEYS = ("length", "height", "width", "wall_thickness", "end_plate_thickness",
               "diaphragm_thickness", "pad_length", "pad_thickness", "interface_size", "stress_exclusion", "mesh_size",
               "refine_radius", "E", "nu", "rho")


def load_beam_params(path: str | Path = "models/spinning_car.toml", variant: str | None = None,
                     **overrides) -> BeamParams:
    """Read ``[beam_section]`` of a vehicle TOML; ``variant`` applies ``[beam_section.variants.X]``."""
    path = Path(path)
    data = read_toml(path, "vehicle file")
    sec = data.get("beam_section")
    if not isinstance(sec, dict):
        raise CoasterError(f"{path}: no [beam_section] table")
    f = Fields(path)
    f.only(sec, (*_FLOAT_KEYS, "refine_factor", "accel_ref_point", "variants", "joints"), "beam_section")
    joint_tables = f.table(sec, "joints", "beam_section", required=False)
    for name in joint_tables:
        f.only(f.table(joint_tables, name, "beam_section.joints"), ("point", "faces", "fixed"),
               f"beam_section.joints.{name}")
    variants = f.table(sec, "variants", "beam_section", required=False)
    for name in variants:
        var = f.table(variants, name, "beam_section.variants")
        f.only(var, _FLOAT_KEYS, f"beam_section.variants.{name}")
        for key in var:     # every variant checked now, not only when it is asked for
            f.number(var, key, f"beam_section.variants.{name}", **({"gt": 0.0, "lt": 0.5} if key == "nu" else {"gt": 0.0}))
    values: dict = {}
    for key in _FLOAT_KEYS:
        if key in sec:
            values[key] = _number(sec[key], path, key)
    if "refine_factor" in sec:
        values["refine_factor"] = int(_number(sec["refine_factor"], path, "refine_factor"))
    if "accel_ref_point" in sec:
        values["accel_ref_point"] = _point(sec["accel_ref_point"], path, "accel_ref_point")
    if variant:
        var = sec.get("variants", {}).get(variant)
        if var is None:
            known = ", ".join(sec.get("variants", {})) or "none"
            raise CoasterError(f"{path}: [beam_section.variants] has no variant '{variant}' (known: {known})")
        for key, val in var.items():
            if key not in _FLOAT_KEYS:
                raise CoasterError(f"{path}: [beam_section.variants.{variant}].{key} is not a beam dimension")
            values[key] = _number(val, path, f"variants.{variant}.{key}")
    joints = []
    for name, j in sec.get("joints", {}).items():
        where = f"joints.{name}"
        if "point" not in j:
            raise CoasterError(f"{path}: [beam_section.{where}] has no 'point'")
        joints.append(Joint(name, _point(j["point"], path, f"{where}.point"),
                            f.strings(j, "faces", f"beam_section.{where}", ("top", "bottom"), choices=FACES),
                            f.strings(j, "fixed", f"beam_section.{where}", (), choices=PILOT_DOFS)))
    values.update({k: v for k, v in overrides.items() if v is not None})
    return validate(BeamParams(joints=tuple(joints), source=f"{path} [beam_section]", **values))


def _number(v, path, key) -> float:
    if not finite_number(v):
        raise CoasterError(f"{path}: [beam_section].{key} = {str(v)[:40]} is not a finite number")
    return float(v)


def _point(v, path, key) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise CoasterError(f"{path}: [beam_section].{key} must be a list of 3 numbers [m]")
    return tuple(_number(x, path, key) for x in v)


def section_box(p: BeamParams) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the beam's outer box."""
    return np.array([0.0, -p.width, 0.0]), np.array([p.length, 0.0, p.height])


def validate(p: BeamParams) -> BeamParams:
    """Reject dimensions that cannot make a beam, or joints that fall outside it (one message each)."""
    src = p.source
    for key in _FLOAT_KEYS:
        if getattr(p, key) <= 0 and key != "nu":
            raise CoasterError(f"{src}: {key} = {getattr(p, key)} must be > 0")
    if not 0 < p.nu < 0.5:
        raise CoasterError(f"{src}: nu = {p.nu} must be in (0, 0.5)")
    t = p.wall_thickness
    if 2 * (t + p.pad_thickness) >= min(p.height, p.width):
        raise CoasterError(f"{src}: wall_thickness + pad_thickness = {t + p.pad_thickness} m leaves no hollow "
                           f"inside a {p.width} x {p.height} m section")
    if 2 * p.end_plate_thickness >= p.length:
        raise CoasterError(f"{src}: end_plate_thickness = {p.end_plate_thickness} m is too thick for length {p.length} m")
    if p.refine_factor < 1:
        raise CoasterError(f"{src}: refine_factor = {p.refine_factor} must be >= 1")
    if p.interface_size >= min(p.width, p.height):
        raise CoasterError(f"{src}: interface_size = {p.interface_size} m does not fit on a flange")
    lo, hi = section_box(p)
    names = [j.name for j in p.joints]
    if len(set(names)) != len(names):
        raise CoasterError(f"{src}: duplicate joint names {names}")
    for j in p.joints:
        pt = np.array(j.point)
        if np.any(pt < lo - 1e-12) or np.any(pt > hi + 1e-12):
            raise CoasterError(f"{src}: joint '{j.name}' at {list(j.point)} m lies outside the beam "
                               f"(x 0..{p.length}, y {-p.width}..0, z 0..{p.height})")
        half = p.interface_size / 2
        if j.point[0] - half < p.end_plate_thickness or j.point[0] + half > p.length - p.end_plate_thickness:
            raise CoasterError(f"{src}: joint '{j.name}' at x = {j.point[0]} m: its interface patch "
                               f"(±{half} m) falls outside the beam between the end plates")
        for f in j.faces:
            if f not in FACES:
                raise CoasterError(f"{src}: joint '{j.name}': unknown face '{f}' (known: {', '.join(FACES)})")
        for d in j.fixed:
            if d not in PILOT_DOFS:
                raise CoasterError(f"{src}: joint '{j.name}': unknown fixed DOF '{d}' (known: {', '.join(PILOT_DOFS)})")
        if not j.faces:
            raise CoasterError(f"{src}: joint '{j.name}' has no interface faces")
    xs = sorted(j.point[0] for j in p.joints)
    for a, b in zip(xs, xs[1:], strict=False):
        if b - a < p.interface_size:
            raise CoasterError(f"{src}: joints at x = {a} and {b} m are closer than interface_size; their patches overlap")
    return p
