"""Ride sheet on analytic tracks: a flat circle (lateral g = v²/(gR), no drop, no inversion),
a single hill of known drop and angle, a heartline roll (one inversion, known roll rate).

The rides are frictionless point-mass runs along the heartline, consistent with the track
geometry: s(t) from energy conservation, the specific force a - g from s̈ T + ṡ² k (k the
spline's curvature vector) expressed in the track frame (front, left, up), in g.
"""

import json
import math

import numpy as np
import pytest

from coaster_mj.accel.ride_data import G0
from coaster_mj.accel.ride_sheet import largest_drop, ride_sheet, seat_sheet
from coaster_mj.track import Track, shapes


def point_mass_ride(track: Track, v0: float, t_end: float, dt: float = 0.01, s0: float = 0.0):
    """A frictionless ride of a point on the heartline: (t, s, v, n (n, 3) in g)."""
    s_fine = np.linspace(0.0, track.length, 20001)
    z = track.heartline.position(s_fine)[:, 2]
    z0 = float(np.interp(s0, s_fine, z))
    v_s = np.sqrt(v0 ** 2 - 2 * G0 * (z - z0))                 # energy: v(s)
    t_s = np.r_[0.0, np.cumsum(np.diff(s_fine) * 0.5 * (1 / v_s[1:] + 1 / v_s[:-1]))]
    t_s -= np.interp(s0, s_fine, t_s)
    t = np.arange(0.0, min(t_end, t_s[-1]) + 1e-12, dt)
    s = np.interp(t, t_s, s_fine)
    v = np.interp(s, s_fine, v_s)
    frame = track.heartline.frame(s)
    tan = frame[..., 0]
    sdd = -G0 * tan[:, 2]                                       # s̈ = -g T_z without friction
    a = sdd[:, None] * tan + (v ** 2)[:, None] * track.heartline.curvature(s)
    f = a + np.array([0.0, 0.0, G0])                            # specific force a - g
    n = np.einsum("ij,ijk->ik", f, frame) / G0                  # components on front, left, up
    return t, s, v, n


def test_flat_circle_lateral_g_no_drop_no_inversion():
    R, v0 = 20.0, 10.0
    track = Track.from_frames(*shapes.circle(R, n=400))
    assert track.closed
    lap = 2 * math.pi * R / v0
    t, s, v, n = point_mass_ride(track, v0, lap)
    sh = ride_sheet(t, s, v, {"pmp1": n}, track)
    assert sh["track_length_m"] == pytest.approx(2 * math.pi * R, rel=1e-5)
    seat = sh["seats"]["pmp1"]
    assert seat["max_lateral_g"] == pytest.approx(v0 ** 2 / (G0 * R), rel=1e-3)     # 0.5099 g
    assert seat["nz_min_g"] == pytest.approx(1.0, abs=1e-6) and seat["nz_max_g"] == pytest.approx(1.0, abs=1e-6)
    assert seat["airtime_negative_s"] == 0.0 and seat["airtime_below_0p2g_s"] == 0.0
    assert sh["inversions"] == 0
    assert sh["max_height_m"] < 1e-9 and sh["drop_m"] < 1e-9
    assert sh["top_speed_mps"] == pytest.approx(v0, rel=1e-9)
    assert sh["ride_duration_s"] == pytest.approx(t[-1])
    # no sections: the whole circuit is one gravity run
    assert sh["gravity_run_s"] == pytest.approx(sh["ride_duration_s"], abs=1e-9)
    assert sh["max_roll_rate_deg_s"] < 1e-3                     # flat: the frame turns about Up only
    json.dumps(sh)                                               # JSON-ready


def _smootherstep(u):
    """6u⁵ - 15u⁴ + 10u³ and its derivative: slope and curvature 0 at both ends (C2 joins)."""
    return u ** 3 * (10 - 15 * u + 6 * u ** 2), 30 * u ** 2 * (1 - u) ** 2


def hill(H: float, D: float, W1: float, W2: float, lead: float = 10.0, n: int = 600):
    """Flat lead-in at z = 0, a rise to H over W1, a drop to -D over W2, flat run-out; the
    pieces join with continuous curvature, so the track's cubic spline follows them closely."""
    x = np.linspace(0.0, lead + W1 + W2 + lead, n)
    z, dz = np.zeros_like(x), np.zeros_like(x)
    r = (x > lead) & (x <= lead + W1)
    f, df = _smootherstep((x[r] - lead) / W1)
    z[r], dz[r] = H * f, H * df / W1
    d = (x > lead + W1) & (x <= lead + W1 + W2)
    f, df = _smootherstep((x[d] - lead - W1) / W2)
    z[d], dz[d] = H - (H + D) * f, -(H + D) * df / W2
    z[x > lead + W1 + W2] = -D
    pos = np.c_[x, np.zeros_like(x), z]
    tan = np.c_[np.ones_like(x), np.zeros_like(x), dz]
    return (pos, *shapes.frames_from_tangent(tan))


def test_single_hill_drop_height_and_angle_from_the_geometry():
    H, D, W1, W2 = 10.0, 5.0, 20.0, 15.0
    track = Track.from_frames(*hill(H, D, W1, W2), closed=False)
    drop = largest_drop(track)
    # 15 m; 5 mm: the track's cubic spline (1 m knots) wiggles by a few mm at the joins
    assert drop["drop_m"] == pytest.approx(H + D, abs=5e-3)
    # steepest slope of the drop, at its middle: dz/dx = 1.875 (H + D) / W2 -> 61.9 deg
    assert drop["drop_angle_deg"] == pytest.approx(math.degrees(math.atan(1.875 * (H + D) / W2)), abs=0.05)
    assert drop["drop_s_start_m"] < drop["drop_s_end_m"]
    t, s, v, n = point_mass_ride(track, 16.0, 1e3)
    sh = ride_sheet(t, s, v, {"pmp1": n, "pmp2": n}, track)
    assert sh["max_height_m"] == pytest.approx(H + D, abs=5e-3)
    assert sh["inversions"] == 0
    # top speed: energy from the start (z = 0, 16 m/s) down to z = -D, reached after the drop
    assert sh["top_speed_mps"] == pytest.approx(math.sqrt(16.0 ** 2 + 2 * G0 * D), rel=1e-4)
    assert sh["top_speed_s_m"] >= drop["drop_s_end_m"] - 0.5
    # light over the crest, heavy in the valley after the drop; no roll on a straight hill
    seat = sh["seats"]["pmp1"]
    assert seat["nz_min_g"] < 1.0 < seat["nz_max_g"] and sh["max_roll_rate_deg_s"] < 1e-3
    assert sh["seats"]["pmp2"] == seat


def test_heartline_roll_one_inversion_and_its_roll_rate():
    L, v0 = 60.0, 8.0
    track = Track.from_frames(*shapes.heartline_roll(L, n=241), closed=False)
    t, s, v, n = point_mass_ride(track, v0, 1e3)
    sh = ride_sheet(t, s, v, {"pmp1": n}, track)
    assert sh["inversions"] == 1
    # smoothstep bank 2π (3x² - 2x³): steepest 1.5 · 2π / L rad/m at mid-roll, times v
    assert sh["max_roll_rate_deg_s"] == pytest.approx(math.degrees(1.5 * 2 * math.pi / L) * v0, rel=5e-3)
    assert sh["max_roll_rate_s_m"] == pytest.approx(L / 2, abs=1.0)
    # upside down at mid-roll: gravity pulls the passenger out of the seat, n_z = -1
    assert sh["seats"]["pmp1"]["nz_min_g"] == pytest.approx(-1.0, abs=1e-3)


def test_vertical_loop_is_one_inversion():
    track = Track.from_frames(*shapes.vertical_loop(10.0), closed=False)
    t, s, v, n = point_mass_ride(track, 20.0, 1e3)
    assert ride_sheet(t, s, v, {"pmp1": n}, track)["inversions"] == 1


def test_airtime_seconds_of_a_known_signal():
    """n_z = cos(2π t) for 10 s: below 0 half the time, below 0.2 g a share 1 - acos(0.2)/π."""
    t = np.arange(0.0, 10.0 + 1e-12, 1e-2)
    n = np.c_[np.zeros_like(t), 0.3 * np.sin(t), np.cos(2 * np.pi * t)]
    seat = seat_sheet(t, n)
    # crossings interpolated between samples: far better than counting samples (± dt each)
    assert seat["airtime_negative_s"] == pytest.approx(5.0, abs=1e-4)
    assert seat["airtime_below_0p2g_s"] == pytest.approx(10 * (1 - math.acos(0.2) / math.pi), abs=1e-3)
    assert seat["max_lateral_g"] == pytest.approx(0.3, abs=1e-6)
    assert seat["nz_min_g"] == pytest.approx(-1.0) and seat["nz_max_g"] == pytest.approx(1.0)


def test_accel_cli_prints_and_writes_the_ride_sheet(tmp_path, capsys):
    """`coaster-mj accel RUN --ride-sheet --track DIR --json --out OUT`: the sheet of a
    point-mass lap of the pipeline fixture circuit, as the library computes it."""
    from pathlib import Path

    from coaster_mj.accel.ride_sheet import ride_sheets
    from coaster_mj.cli import main
    from coaster_mj.sim.results import TimeseriesWriter
    from coaster_mj.track import load_track

    track_dir = Path(__file__).parent / "fixtures" / "pipeline_track"
    track = load_track(track_dir)
    t, s, v, n = point_mass_ride(track, 12.0, 1e3, s0=1.0)
    cdir = tmp_path / "ride" / "config_2"
    cdir.mkdir(parents=True)
    units = {"t": "s", "s": "m", "v": "m/s", **{f"pmp1_{a}": "m/s^2" for a in "xyz"}}
    w = TimeseriesWriter(cdir / "timeseries.parquet", units, {"config": 2, "dt_out": 0.01})
    for row in np.c_[t, s, v, n * G0]:
        w.row()[:] = row
        w.commit()
    w.close()
    out = tmp_path / "acc"
    assert main(["accel", str(tmp_path / "ride"), "--ride-sheet", "--track", str(track_dir), "--json",
                 "--out", str(out)]) == 0
    sheet = json.loads(capsys.readouterr().out)["ride_sheet"]["config_2"]
    assert sheet["track_length_m"] == pytest.approx(track.length)
    assert sheet["ride_duration_s"] == pytest.approx(t[-1], abs=1e-9)
    assert sheet["top_speed_mps"] == pytest.approx(v.max(), rel=1e-9)
    assert json.loads((out / "ride_sheet.json").read_text())["config_2"] == sheet
    lib = ride_sheets([tmp_path / "ride"], track_dir)["config_2"]
    assert lib["seats"]["pmp1"]["nz_max_g"] == pytest.approx(sheet["seats"]["pmp1"]["nz_max_g"])
    # text form: one column per configuration and seat
    assert main(["accel", str(tmp_path / "ride"), "--ride-sheet", "--track", str(track_dir)]) == 0
    text = capsys.readouterr().out
    assert "Ride sheet" in text and "config_2 pmp1" in text and "airtime n_z < 0.2 g [s]" in text
    # no track named anywhere: one error line, exit status 2
    assert main(["accel", str(tmp_path / "ride"), "--ride-sheet"]) == 2
    assert "names no track" in capsys.readouterr().err
