"""Ride parameters and options: the three parameter files (friction, drag, control) and the
switches of one ride (:class:`RideOptions`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from coaster_mj.io.shipped import shipped_dir
from coaster_mj.sim.control import ControlSettings, load_control_settings
from coaster_mj.sim.drag import DragModel, load_drag_model
from coaster_mj.sim.friction import FrictionParams, load_friction_params

PARAM_FILES = ("friction.toml", "drag.toml", "control.toml")


@dataclass(frozen=True)
class RideParams:
    """Friction, drag and control parameters (models/friction.toml, drag.toml, control.toml)."""

    friction: FrictionParams
    drag: DragModel
    control: ControlSettings
    files: dict = field(default_factory=dict)     # name -> Path (for the input hashes)


def load_ride_params(search_dirs=()) -> RideParams:
    """Load the three parameter files from the first directory holding each, else the shipped
    models/ (package data, :func:`coaster_mj.io.shipped.shipped_dir`)."""
    dirs = [Path(d) for d in search_dirs] + [shipped_dir("models")]
    files = {}
    for name in PARAM_FILES:
        files[name] = next((d / name for d in dirs if (d / name).is_file()), dirs[-1] / name)
    return RideParams(load_friction_params(files["friction.toml"]), load_drag_model(files["drag.toml"]),
                      load_control_settings(files["control.toml"]), files)


@dataclass
class RideOptions:
    friction: bool = True          # rolling + bearing friction (wheels and pivot)
    drag: bool = True
    dt_out: float = 0.01           # s between recorded rows (the thesis's fixed step)
    s0: float | None = None        # start s of the beam's reference point; default: in station_exit
    v0: float = 0.0                # start speed (> 0: a car placed moving, e.g. a piece of the ride)
    progress: object = None        # callable(t, s) every ~0.1 s of simulated time
    timestep: float | None = None  # RK4 step [s]; default [constraints] timestep (1 ms: see
    #                                python -m scripts.studies.timestep for why the ride keeps it)
    reanchor_every: int | None = None  # default [constraints] reanchor_every
    # operating factors (EN 13814 operating cases: wind, wear); the defaults are the physical model as calibrated
    wind: tuple = (0.0, 0.0, 0.0)  # m/s: uniform air velocity, world frame; drag acts on the air-relative velocity
    head_wind: float = 0.0         # m/s: wind along the track against the car's x axis (+ head, - tail)
    rolling_scale: dict = field(default_factory=dict)  # wheel type -> multiplier on its rolling resistance
    bearing_scale: dict = field(default_factory=dict)  # wheel type or "pivot" -> multiplier on the bearing moment
    spin0: float = 0.0             # rad: gondola angle at the start, held on the lift, the angle at release
    callbacks: tuple = ()          # Python fn(ctx) per step (Simulation.add_callback): one step per call
    compiled_callback: tuple | None = None   # (numba cfunc, params array): Simulation.add_compiled_callback
    # a compliant vehicle (contact_loop.attach_ride): in place of its file's irregularity and contact (sweep factors)
    irregularity: object = None    # track.irregularity.Irregularity
    contact: object = None         # sim.contact.ContactParams
    # a flexible beam (vehicle.beam = "flexible", sim/flex_ride.py): the reduced beam to ride with
    # (a ReducedBeam, or fn(couplings) -> ReducedBeam for a train's cars; None: the file the
    # vehicle names) and a factor on its stiffness (the rigid-limit check: 1e4)
    reduced_beam: object = None
    beam_stiffness_scale: float = 1.0
    beam_state0: object = None     # initial [x; x'] of the elastic coordinates (default at rest, 0)
