"""Ride results files: the timeseries.parquet schema of docs/interfaces.md ("Ride results"),
streamed to disk; units per field and in the schema metadata (:func:`coaster_mj.io.parquet_schema`);
``t`` is row index x ``dt_out``. Columns beyond the contract: :data:`EXTRA_UNITS`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from coaster_mj.errors import CoasterError
from coaster_mj.io.parquet import ParquetStream
from coaster_mj.io.timegrid import on_time_grid

JOINTS = ("pivot", "front", "rear")
HINGES = ("fl", "fr", "rl", "rr")
COMPONENTS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")

EXTRA_UNITS = {
    "section": "-",            # index into summary.json "sections" (0 = station_exit ...)
    "v_ref": "m/s",            # speed the drives/brakes track (brake: the profile's upper bound); nan: rolling free
    "pivot_Mbr": "N*m",        # pivot bearing frictional moment (SKF 32922 pair)
    "E_mech": "J",             # kinetic + potential energy of the car
    "E_kin": "J",              # kinetic energy of the car
    "W_rolling": "J",          # cumulative work of the rolling resistance (<= 0)
    "W_bearing": "J",          # cumulative work of wheel and pivot bearing friction (<= 0)
    "W_drag": "J",             # cumulative work of the air drag (<= 0)
    "W_control": "J",          # cumulative work of drives, brakes and the gondola torque
    "follower_drift": "m",     # largest follower distance from its rail heartline
}


def ride_columns(wheel_names, seats, sliders=()) -> dict[str, str]:
    """Ordered {column: unit} of a ride of a car with these wheels, occupied seats and prismatic
    followers (a column per prismatic joint, named as the joint, ``slide_<bogie>_<i>``: its
    travel from its nominal position)."""
    cols = {"t": "s", "s": "m", "v": "m/s", "gondola_angle": "rad", "gondola_rate": "rad/s"}
    for j in (*JOINTS, *(f"hinge_{h}" for h in HINGES)):
        for c in COMPONENTS:
            cols[f"{j}_{c}"] = "N" if c[0] == "F" else "N*m"
    cols.update({"beam_ax": "m/s^2", "beam_ay": "m/s^2", "beam_az": "m/s^2",
                 "beam_alx": "rad/s^2", "beam_aly": "rad/s^2", "beam_alz": "rad/s^2",
                 "theta_rear": "rad",
                 # rotating-part CoM specific force a - g, beam frame: the Fig. 2.18 check
                 "rot_ax": "m/s^2", "rot_ay": "m/s^2", "rot_az": "m/s^2"})
    for w in wheel_names:
        for q in ("N", "Frr", "Fbr"):
            cols[f"wheel_{w}_{q}"] = "N"
    cols.update({"drag_gondola": "N", "drag_chassis": "N", "ctrl_F": "N", "ctrl_T": "N*m"})
    # the force the ride applies to the beam outside its joints (drive / chain / brake
    # force + chassis drag), beam frame, acting at the beam CoM; the loadcases carry it to the FE
    cols.update({"beam_ext_Fx": "N", "beam_ext_Fy": "N", "beam_ext_Fz": "N"})
    # the beam's angular velocity, beam frame: the FE's centrifugal body load (docs/physics.md)
    cols.update({"beam_wx": "rad/s", "beam_wy": "rad/s", "beam_wz": "rad/s"})
    for j in sliders:
        cols[j] = "m"          # the joint names read slide_<bogie>_<i> already
    for k in seats:
        for a in "xyz":
            cols[f"pmp{k}_{a}"] = "m/s^2"
    cols.update(EXTRA_UNITS)
    return cols


class TimeseriesWriter:
    """Rows of float64 buffered and written to parquet a row group at a time (streaming)."""

    def __init__(self, path: str | Path, units: dict[str, str], metadata: dict[str, str],
                 rows_per_group: int = 2000):
        self.path = Path(path)
        self.names = list(units)
        self.index = {n: i for i, n in enumerate(self.names)}
        # t written as k * dt_out at flush (the ride's time accumulates float error): joins on t work
        self.t_col = self.index.get("t")
        self.t_step = float(metadata.get("dt_out") or 0.0)
        # no dictionary encoding: a simulation's float columns hardly repeat, and it slows the writes
        self.stream = ParquetStream(self.path, [(n, pa.float64()) for n in self.names], units, metadata,
                                    compression="zstd", use_dictionary=False)
        self.schema = self.stream.schema
        self.buf = np.empty((rows_per_group, len(self.names)))
        self.n = 0
        self.rows = 0

    def row(self) -> np.ndarray:
        """The next row to fill in place (a view); committed by :meth:`commit`."""
        return self.buf[self.n]

    def commit(self) -> None:
        self.n += 1
        self.rows += 1
        if self.n == len(self.buf):
            self.flush()

    def flush(self) -> None:
        if self.n:
            if self.t_col is not None and self.t_step > 0:
                self.buf[: self.n, self.t_col] = on_time_grid(self.buf[: self.n, self.t_col], self.t_step)
            self.stream.write([self.buf[: self.n, i] for i in range(len(self.names))])
            self.n = 0

    def close(self) -> None:
        self.flush()
        self.stream.close()


def read_timeseries(path: str | Path):
    """(pyarrow Table, units dict, metadata dict) of a timeseries.parquet."""
    path = Path(path)
    if not path.is_file():
        raise CoasterError(f"{path}: ride timeseries not found (run `coaster-mj simulate` first)")
    table = pq.read_table(path)
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    units = json.loads(meta.pop("units", "{}"))
    meta.pop("PANDAS_ATTRS", None)     # the same units and metadata again, for pandas
    return table, units, meta
