"""Every parameter file of a pipeline run, loaded and validated before the first stage runs.

A bad value in a file that a late stage reads (the control gains, the limits, the S-N curves,
the beam section) is one ``error:`` line naming that file and field at once, not after
minutes of riding (SPEC §10). The files are the ones the stages read: the vehicle file and
its [beam_section], friction/drag/control.toml beside it (else the shipped ones), the
EN 13814 limits and the fatigue data file.
"""

from __future__ import annotations

from pathlib import Path


def check_parameter_files(track: Path, vehicle: Path) -> dict[str, str]:
    """Load every input file of the pipeline (CoasterError on the first bad field); returns
    {role: path} of the files checked."""
    from coaster_mj.accel.limits import DEFAULT_LIMITS, load_limits
    from coaster_mj.fem.beam import load_beam_params
    from coaster_mj.fem.fatigue import DEFAULT_FATIGUE_FILE, load_fatigue_file
    from coaster_mj.sim.control import check_timestep
    from coaster_mj.sim.ride import load_ride_params
    from coaster_mj.track import load_track
    from coaster_mj.vehicle.definition import load_vehicle

    veh = load_vehicle(vehicle)
    load_beam_params(vehicle)
    params = load_ride_params([Path(vehicle).parent])
    check_timestep(params.control, veh.constraints.timestep, params.files["control.toml"])
    load_limits(DEFAULT_LIMITS)
    load_fatigue_file(DEFAULT_FATIGUE_FILE)
    load_track(track)
    return {"vehicle": str(vehicle), **{k: str(v) for k, v in params.files.items()},
            "limits": str(DEFAULT_LIMITS), "fatigue": str(DEFAULT_FATIGUE_FILE), "track": str(track)}
