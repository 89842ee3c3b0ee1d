"""Passenger accelerations against EN 13814 (thesis §2.7, App. I; SPEC §6).

Limits are data (``models/limits/*.toml``, read by :func:`load_limits`); the assessment of
one passenger is :func:`assess_passenger`; whole ride results :func:`check_runs`.
"""

from coaster_mj.accel.assess import PassengerAssessment, assess_axis, assess_passenger
from coaster_mj.accel.check import CheckResult, assess_ride, check_runs, write_results
from coaster_mj.accel.events import Events, sign_events
from coaster_mj.accel.limits import DEFAULT_LIMITS, Limits, load_limits
from coaster_mj.accel.ride_data import G0, RideAccelerations, read_ride

__all__ = [
    "DEFAULT_LIMITS", "G0", "CheckResult", "Events", "Limits", "PassengerAssessment",
    "RideAccelerations", "assess_axis", "assess_passenger", "assess_ride", "check_runs",
    "load_limits", "read_ride", "sign_events", "write_results",
]
