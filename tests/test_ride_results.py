"""Ride results files: the column contract of docs/interfaces.md, units in the schema, streaming."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.sim.results import TimeseriesWriter, read_timeseries, ride_columns
from coaster_mj.sim.wheels import wheel_set


def test_columns_follow_the_interface_contract():
    cols = ride_columns(wheel_set().names, seats=(1, 2))
    names = list(cols)
    assert names[:5] == ["t", "s", "v", "gondola_angle", "gondola_rate"]
    for j in ("pivot", "front", "rear", "hinge_fl", "hinge_rr"):
        assert [f"{j}_{c}" in cols for c in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")] == [True] * 6
    assert cols["pivot_Fx"] == "N" and cols["pivot_Tz"] == "N*m" and cols["beam_alz"] == "rad/s^2"
    assert cols["wheel_running_fl_1_N"] == "N" and "wheel_guide_rr_2_Fbr" in cols
    assert sum(n.startswith("wheel_") for n in names) == 24 * 3
    assert "pmp1_x" in cols and "pmp2_z" in cols and "pmp3_x" not in cols   # occupied seats only
    for k in ("theta_rear", "drag_gondola", "drag_chassis", "ctrl_F", "ctrl_T", "beam_ax"):
        assert k in cols


def test_streaming_writer_roundtrip(tmp_path):
    units = {"t": "s", "s": "m", "v": "m/s"}
    w = TimeseriesWriter(tmp_path / "ts.parquet", units, {"config": 3, "track_hash": "abc"}, rows_per_group=7)
    for i in range(23):
        row = w.row()
        row[:] = (0.01 * i, 2.0 * i, -i)
        w.commit()
    w.close()
    table, u, meta = read_timeseries(tmp_path / "ts.parquet")
    assert u == units and meta["config"] == "3" and meta["track_hash"] == "abc"
    assert table.num_rows == 23 and pq.ParquetFile(tmp_path / "ts.parquet").num_row_groups == 4
    np.testing.assert_allclose(table["s"].to_numpy(), 2.0 * np.arange(23))
    assert json.loads(pq.read_schema(tmp_path / "ts.parquet").metadata[b"units"])["v"] == "m/s"
    with pytest.raises(CoasterError, match="not found"):
        read_timeseries(tmp_path / "missing.parquet")
