"""Reading ride results and sampling the joint loads every 0.25 s (thesis §3.1)."""

import numpy as np
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.loads.sampling import (
    gravity_in_beam_frame,
    load_samples,
    read_ride,
    sample_times,
)
from coaster_mj.loads.synthetic import M_BEAM, ride_columns, write_ride, write_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("run") / "rides", duration=100.0)


def test_401_samples_per_configuration_1604_in_all(run_dir):
    s, rides = load_samples([run_dir], dt=0.25)
    assert len(rides) == 4
    assert s["t"].size == 1604
    for c in (1, 2, 3, 4):
        sel = s["config"] == c
        assert sel.sum() == 401
        np.testing.assert_allclose(s["t"][sel], np.arange(401) * 0.25, atol=1e-12)
    np.testing.assert_array_equal(s["id"], np.arange(1, 1605))


def test_samples_keep_the_ride_values_at_the_sample_times(run_dir):
    s, rides = load_samples([run_dir], dt=0.25)
    r = rides[2]                                    # configuration 3
    c = r.columns
    k = 137                                         # sample at t = 34.25 s = output row 3425
    row = 3425
    sel = np.flatnonzero(s["config"] == 3)[k]
    assert s["t"][sel] == pytest.approx(c["t"][row])
    assert s["F_y"][sel] == c["pivot_Fy"][row]
    assert s["T_x"][sel] == c["pivot_Tx"][row]
    assert s["alpha_z"][sel] == -c["beam_alz"][row]     # body-force sign, as App. L's DCGOMG
    assert s["theta"][sel] == c["theta_rear"][row]
    assert s["R_front_Fz"][sel] == c["front_Fz"][row]
    assert s["R_rear_Ty"][sel] == c["rear_Ty"][row]
    # body-force acceleration a = g - a_kin (Tables 3.1/K.2 convention)
    assert s["a_z"][sel] == pytest.approx(c["beam_gz"][row] - c["beam_az"][row], abs=1e-12)
    # eq. 3.1 rear torque from the sample's own theta
    assert s["T_rear"][sel] == pytest.approx(-c["pivot_Tx"][row] * np.sin(c["theta_rear"][row]))


def test_interpolates_between_output_times(tmp_path):
    cols = ride_columns(1, duration=10.0, dt_out=0.1)
    p = write_ride(tmp_path, cols, 1)
    r = read_ride(p)
    from coaster_mj.loads.sampling import sample_ride
    s = sample_ride(r, dt=0.25)
    assert s["t"].size == 41
    # t = 0.25 lies midway between rows 2 and 3 (0.2, 0.3)
    assert s["F_x"][1] == pytest.approx(0.5 * (cols["pivot_Fx"][2] + cols["pivot_Fx"][3]), rel=1e-12)


def test_gravity_recovered_from_beam_force_balance(tmp_path):
    """Without beam_g* columns, g = a_kin − ΣF_joints/m_beam (eq. 2.12) gives the same gravity."""
    cols = ride_columns(2, duration=5.0)
    p = write_ride(tmp_path, cols, 2, drop=("beam_gx", "beam_gy", "beam_gz"))
    r = read_ride(p)
    g, src = gravity_in_beam_frame(r, M_BEAM)
    assert src == "force balance"
    np.testing.assert_allclose(g, np.column_stack([cols["beam_gx"], cols["beam_gy"], cols["beam_gz"]]),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 9.80665, rtol=1e-12)
    with pytest.raises(CoasterError, match="beam mass"):
        gravity_in_beam_frame(r, None)


def test_sample_times_count():
    t = np.arange(0, 100.0 + 1e-9, 0.01)
    assert sample_times(t, 0.25).size == 401
    assert sample_times(t, 0.01).size == 10001


# ---- bad input: one clear error each -------------------------------------------------------

def test_mixed_vehicles_is_an_error(tmp_path):
    write_ride(tmp_path / "a", ride_columns(1, 5.0), 1, vehicle_hash="aaaa")
    write_ride(tmp_path / "b", ride_columns(2, 5.0), 2, vehicle_hash="bbbb")
    with pytest.raises(CoasterError, match="vehicle_hash .* differs .* different vehicles"):
        load_samples([tmp_path / "a", tmp_path / "b"])


def test_mixed_tracks_is_an_error(tmp_path):
    write_ride(tmp_path / "a", ride_columns(1, 5.0), 1, track_hash="t1")
    write_ride(tmp_path / "b", ride_columns(2, 5.0), 2, track_hash="t2")
    with pytest.raises(CoasterError, match="track_hash .* different tracks"):
        load_samples([tmp_path / "a", tmp_path / "b"])


def test_same_configuration_twice_is_an_error(tmp_path):
    write_ride(tmp_path / "a", ride_columns(1, 5.0), 1)
    write_ride(tmp_path / "b", ride_columns(1, 5.0), 1)
    with pytest.raises(CoasterError, match="configuration 1 given twice"):
        load_samples([tmp_path / "a", tmp_path / "b"])


def test_missing_columns_is_an_error(tmp_path):
    p = write_ride(tmp_path, ride_columns(1, 5.0), 1, drop=("pivot_Tx", "theta_rear"))
    with pytest.raises(CoasterError, match=r"timeseries.parquet: missing column\(s\) pivot_Tx, theta_rear"):
        load_samples([p.parent])


def test_sample_time_longer_than_ride_is_an_error(tmp_path):
    write_ride(tmp_path, ride_columns(1, 5.0), 1)
    with pytest.raises(CoasterError, match=r"sample time 6.0 s is longer than the ride \(5.000 s\)"):
        load_samples([tmp_path], dt=6.0)
    with pytest.raises(CoasterError, match="must be positive"):
        load_samples([tmp_path], dt=0.0)


def test_nan_and_missing_dir_are_errors(tmp_path):
    cols = ride_columns(1, 5.0)
    cols["pivot_Fz"][7] = np.nan
    write_ride(tmp_path / "n", cols, 1)
    with pytest.raises(CoasterError, match="'pivot_Fz' has a non-finite value at row 7"):
        load_samples([tmp_path / "n"])
    with pytest.raises(CoasterError, match="no such ride results"):
        load_samples([tmp_path / "nothing"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(CoasterError, match="no config_N/timeseries.parquet"):
        load_samples([tmp_path / "empty"])


def test_s_wraps_on_a_closed_track(tmp_path):
    cols = ride_columns(1, duration=10.0, dt_out=0.1)
    cols["s"] = np.mod(cols["t"] * 7.0, 30.0)            # 30 m lap: wraps at t = 30/7 s
    r = read_ride(write_ride(tmp_path, cols, 1))
    from coaster_mj.loads.sampling import sample_ride
    s = sample_ride(r, dt=0.05)["s"]
    assert np.all((s >= 0) & (s < 30.0))
    assert np.count_nonzero(np.abs(np.diff(s)) > 1.0) == 2    # only the two wraps jump
    assert s[85] == pytest.approx(29.4)                      # t = 4.25 s: the row before the wrap


def test_broken_parquet_is_an_error(tmp_path):
    d = tmp_path / "config_1"
    d.mkdir()
    (d / "timeseries.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(CoasterError, match="timeseries.parquet: not a readable parquet file"):
        load_samples([tmp_path])


def test_gravity_from_bodies_parquet(tmp_path):
    """The beam's world orientation (bodies.parquet) gives gravity in the beam frame."""
    cols = ride_columns(3, duration=5.0)
    p = write_ride(tmp_path, cols, 3, drop=("beam_gx", "beam_gy", "beam_gz"), bodies=True)
    g, src = gravity_in_beam_frame(read_ride(p), None)
    assert src == "bodies.parquet"
    np.testing.assert_allclose(g, np.column_stack([cols["beam_gx"], cols["beam_gy"], cols["beam_gz"]]),
                               atol=1e-9)
    # a rest pose check by hand: identity quaternion -> g = (0, 0, -g0) in the beam frame
    import pyarrow as pa
    import pyarrow.parquet as pq

    from coaster_mj.loads.sampling import gravity_from_bodies
    n = cols["t"].size
    pq.write_table(pa.table({"t": cols["t"], "beam_qw": np.ones(n), "beam_qx": np.zeros(n),
                             "beam_qy": np.zeros(n), "beam_qz": np.zeros(n)}), p.parent / "bodies.parquet")
    np.testing.assert_allclose(gravity_from_bodies(read_ride(p)), np.tile([0, 0, -9.80665], (n, 1)))
    # 90 deg nose-down pitch about y (q = cos45 + sin45 j): gravity along +x of the beam
    s2 = np.sqrt(0.5)
    pq.write_table(pa.table({"t": cols["t"], "beam_qw": np.full(n, s2), "beam_qx": np.zeros(n),
                             "beam_qy": np.full(n, s2), "beam_qz": np.zeros(n)}), p.parent / "bodies.parquet")
    np.testing.assert_allclose(gravity_from_bodies(read_ride(p))[0], [9.80665, 0, 0], atol=1e-12)
