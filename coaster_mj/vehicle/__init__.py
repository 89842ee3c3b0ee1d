"""Vehicle definition (Tables 2.1-2.2) and MJCF generation (thesis §2.2-§2.3)."""

from coaster_mj.vehicle.definition import Vehicle, load_vehicle
from coaster_mj.vehicle.mjcf import BuiltModel, build_model, build_spec

__all__ = ["BuiltModel", "Vehicle", "build_model", "build_spec", "load_vehicle"]
