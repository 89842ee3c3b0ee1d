"""The one validation of a ride's inputs, run by ``simulate``, the pipeline's pre-check and
every sweep case alike (docs/parameters.md): each file's loader checks its own fields; this
adds the rules across files (the control loops' k dt <= 1 and the force interval within
[ride] t_max, :func:`coaster_mj.sim.control.check_timestep`; a time step given outside the
files within the range of the same quantity in a file).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from coaster_mj.params import check_option
from coaster_mj.sim.control import check_timestep
from coaster_mj.sim.options import RideParams, load_ride_params
from coaster_mj.track import Track, load_track
from coaster_mj.vehicle.definition import Vehicle, load_vehicle
from coaster_mj.vehicle.train import Train, is_train_file, load_train


@dataclass(frozen=True)
class RideInputs:
    """What a ride reads, loaded and checked: the vehicle (a Vehicle, or a Train for a train
    file), the track (None when not asked for) and the ride's parameter files."""

    vehicle: Vehicle | Train
    track: Track | None
    params: RideParams

    @property
    def car(self) -> Vehicle:
        """The vehicle of one car (a train's car file)."""
        return self.vehicle.car if isinstance(self.vehicle, Train) else self.vehicle


def check_ride_settings(params: RideParams, car: Vehicle, timestep: float | None = None) -> None:
    """The cross-field rules of a ride at its time step (``timestep``, else the car file's)."""
    check_option("timestep", timestep, "timestep")
    check_timestep(params.control, timestep or car.constraints.timestep, params.files["control.toml"])


def check_ride_inputs(vehicle_path: str | Path, track_path: str | Path | None = None, params_dirs=(),
                      timestep: float | None = None) -> RideInputs:
    """Load and check everything a ride of ``vehicle_path`` (a car or a train file) reads: the
    vehicle, the track, the friction/drag/control files (from ``params_dirs``, else beside the
    car file, else shipped: :func:`coaster_mj.sim.options.load_ride_params`) and the rules
    across them. The first bad field is one CoasterError naming its file."""
    vehicle: Vehicle | Train = load_train(vehicle_path) if is_train_file(vehicle_path) else load_vehicle(vehicle_path)
    car_file = Path(vehicle.car_path if isinstance(vehicle, Train) else vehicle_path)
    params = load_ride_params([*map(Path, params_dirs), car_file.parent])
    inputs = RideInputs(vehicle, load_track(track_path) if track_path is not None else None, params)
    check_ride_settings(params, inputs.car, timestep)
    return inputs
