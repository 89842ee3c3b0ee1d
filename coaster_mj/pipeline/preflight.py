"""The parameter files of a pipeline run that no early stage reads, validated before the first stage.

A bad value in a file that a late stage reads is one ``error:`` line naming that file and
field at once, not after minutes of riding (SPEC §10): friction/drag/control.toml beside the
vehicle file (else the shipped ones; the ride stage reads them), the EN 13814 limits (accel)
and the fatigue data file (transient, fatigue). The track and the vehicle file with its
[beam_section] are the inputs of the first two stages (track, model), which refuse them
before any riding as a failed stage named in the report.
"""

from __future__ import annotations

from pathlib import Path

from coaster_mj.accel.limits import DEFAULT_LIMITS, load_limits
from coaster_mj.fem.fatigue import DEFAULT_FATIGUE_FILE, load_fatigue_file
from coaster_mj.sim.ride import load_ride_params


def check_parameter_files(vehicle: Path) -> dict[str, str]:
    """Load the late stages' parameter files (CoasterError on the first bad field); returns
    {role: path} of the files checked."""
    params = load_ride_params([Path(vehicle).parent])
    load_limits(DEFAULT_LIMITS)
    load_fatigue_file(DEFAULT_FATIGUE_FILE)
    return {**{k: str(v) for k, v in params.files.items()},
            "limits": str(DEFAULT_LIMITS), "fatigue": str(DEFAULT_FATIGUE_FILE)}
