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


def test_units_per_field_and_in_pandas_attrs_and_t_on_the_output_grid(tmp_path):
    """Units reach every reader: pyarrow field metadata and pandas df.attrs; t is k * dt_out
    exactly even when the ride's clock accumulates float error; no absolute path in metadata."""
    import pandas as pd

    units = {"t": "s", "s": "m", "v": "m/s", "pivot_Fz": "N"}
    dt = 0.01
    src = tmp_path / "ride" / "track.csv"
    w = TimeseriesWriter(tmp_path / "ts.parquet", units, {"config": 2, "dt_out": dt, "source": str(src)},
                         rows_per_group=500)
    clock = 0.0
    for _ in range(14013):           # a 140 s ride, the clock summed step by step
        w.row()[:] = (clock, 1.0, 2.0, 3.0)
        w.commit()
        last = clock
        clock += dt
    w.close()
    assert abs(last - 140.12) > 1e-12          # the accumulated clock is off the grid ...
    path = tmp_path / "ts.parquet"
    schema = pq.read_schema(path)
    for name, unit in units.items():
        assert schema.field(name).metadata[b"unit"] == unit.encode()
    df = pd.read_parquet(path)
    assert df.attrs["units"] == units and df.attrs["config"] == 2
    t = df["t"].to_numpy()
    k = np.arange(t.size)
    assert np.array_equal(t, k * dt)                # ... the written one is on it, bit for bit
    assert t[-1] == 140.12
    # the source path is relative to the file's directory, no absolute path of this machine
    assert schema.metadata[b"source"] == b"ride/track.csv" and df.attrs["source"] == "ride/track.csv"
    assert str(tmp_path).encode() not in b"".join(schema.metadata.values())
    # the reader's metadata is unchanged by the pandas copy
    _, u, meta = read_timeseries(path)
    assert u == units and "PANDAS_ATTRS" not in meta and meta["dt_out"] == "0.01"


def test_rows_off_the_grid_keep_their_recorded_time(tmp_path):
    """Rows not taken every dt_out (here every 0.013 s) are not moved onto the 0.01 grid."""
    w = TimeseriesWriter(tmp_path / "ts.parquet", {"t": "s"}, {"dt_out": 0.01})
    for i in range(10):
        w.row()[:] = (0.013 * i,)
        w.commit()
    w.close()
    t = pq.read_table(tmp_path / "ts.parquet")["t"].to_numpy()
    np.testing.assert_array_equal(t[1:4], [0.013, 0.026, 0.039])
