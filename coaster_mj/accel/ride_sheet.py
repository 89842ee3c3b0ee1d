"""The ride sheet: the numbers a coaster designer reads first, per configuration and seat.

Track part (geometry of the heartline, :class:`coaster_mj.track.Track`): length, height
(highest minus lowest heartline point), the largest drop (a continuous descent of the
heartline, from a crest to the next low point) and the steepest angle in it, the number of
inversions (stretches where the track's up axis points below the horizon).

Ride part (one configuration's ride results, t [s], s [m], v [m/s]): ride duration, the time
in the gravity run (sections of type ``gravity``, thesis Table 2.5: no drive, no brake), top
speed and the arc length where it is reached, and the largest roll rate the car sees: the
rate of rotation of the track frame about its tangent, (dLeft/ds · Up) · v [deg/s] (the body's
angular velocity about its longitudinal axis: bank changes, and also the twist of a turn
that climbs or falls, yaw rate × sin(pitch)).

Seat part (PMP specific force a - g in the passenger frame, in g: thesis §2.7, EN 13814
axes x forward, y lateral, z up through the seat; +1 g in z at rest): the time with n_z < 0
(ejector airtime) and with n_z < 0.2 g (the airtime industry usage counts, "floater" included),
minimum and maximum per axis and the largest |n_y| (lateral g).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from coaster_mj.accel.ride_data import RideAccelerations, config_dirs, read_ride
from coaster_mj.errors import CoasterError
from coaster_mj.sim.summary import ride_track
from coaster_mj.track import load_track

AIRTIME_G = 0.2          # g: the "below 0.2 g" airtime threshold of the issue (industry usage)
DESCENT_TOL = 1e-3       # m: a rise smaller than this does not end a drop (spline round-off)
SAMPLE_DS = 0.05         # m: heartline sampling for the geometry (well below a knot spacing)


# --------------------------------------------------------------------------- track geometry
def _track_samples(track) -> np.ndarray:
    n = max(int(math.ceil(track.length / SAMPLE_DS)), 8)
    return np.linspace(0.0, track.length, n, endpoint=not track.closed)


def _runs(mask: np.ndarray, closed: bool) -> list[tuple[int, int]]:
    """(start, end) index pairs of the True stretches of ``mask``, end exclusive; on a closed
    circuit a stretch over the seam (end and start) counts once."""
    m = np.asarray(mask, bool)
    if not m.any():
        return []
    if m.all():
        return [(0, len(m))]
    d = np.diff(np.r_[0, m.astype(np.int8), 0])
    runs = list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))
    if closed and len(runs) > 1 and runs[0][0] == 0 and runs[-1][1] == len(m):
        runs = runs[1:-1] + [(runs[-1][0], len(m) + runs[0][1])]   # [c, len) and [0, b): one stretch
    return runs


def largest_drop(track) -> dict:
    """Largest continuous descent of the heartline (m) and the steepest angle in it (deg below
    horizontal), with the arc lengths where the drop starts and ends."""
    s = _track_samples(track)
    hl = track.heartline
    z = hl.position(s)[:, 2]
    tz = hl.tangent(s)[:, 2]
    if track.closed:                       # start at the highest point: no drop is cut in two
        k0 = int(np.argmax(z))
        z, tz, s = np.roll(z, -k0), np.roll(tz, -k0), np.roll(s, -k0)
        z, tz, s = np.r_[z, z[0]], np.r_[tz, tz[0]], np.r_[s, s[0]]
    best = {"drop_m": 0.0, "drop_angle_deg": 0.0, "drop_s_start_m": float(s[0]), "drop_s_end_m": float(s[0])}
    i, n = 0, len(z)
    while i < n - 1:
        j, low = i, i
        # descend from crest i; a rise of more than DESCENT_TOL above the lowest point ends it
        while j + 1 < n and z[j + 1] <= z[low] + DESCENT_TOL:
            j += 1
            if z[j] < z[low]:
                low = j
        if z[i] - z[low] > best["drop_m"]:
            ang = math.degrees(math.asin(float(np.clip(-tz[i:low + 1].min(), -1.0, 1.0))))
            best = {"drop_m": float(z[i] - z[low]), "drop_angle_deg": ang,
                    "drop_s_start_m": float(s[i]), "drop_s_end_m": float(s[low])}
        i = low if low > i else i + 1       # the next crest lies beyond this drop's low point
    return best


def roll_rate_per_m(track, s: np.ndarray) -> np.ndarray:
    """Rate of rotation of the track frame about its tangent [rad/m]: dLeft/ds · Up.

    Unlike the derivative of the bank angle it stays defined where the tangent is vertical
    (a loop's flanks) and is 0 through an unbanked loop, whose frame turns about Left only.
    """
    h = 0.5 * SAMPLE_DS
    lo, hi = s - h, s + h
    if not track.closed:
        lo, hi = np.clip(lo, 0.0, track.length), np.clip(hi, 0.0, track.length)
    fl, fh, f = track.heartline.frame(lo), track.heartline.frame(hi), track.heartline.frame(s)
    dl = (fh[..., 1] - fl[..., 1]) / (hi - lo)[:, None]
    return np.einsum("ij,ij->i", dl, f[..., 2])


def track_sheet(track) -> dict:
    """Geometry rows of the ride sheet (the same for every configuration)."""
    s = _track_samples(track)
    z = track.heartline.position(s)[:, 2]
    up_z = track.heartline.frame(s)[:, 2, 2]
    inversions = len(_runs(up_z < 0.0, track.closed))
    return {"track_length_m": float(track.length), "max_height_m": float(z.max() - z.min()),
            "z_max_m": float(z.max()), **largest_drop(track), "inversions": inversions}


# --------------------------------------------------------------------------- the ride
def _weights(t: np.ndarray) -> np.ndarray:
    """Time each sample stands for (half the interval to each neighbour)."""
    if t.size < 2:
        return np.zeros_like(t)
    dt = np.diff(t)
    return 0.5 * (np.r_[dt, 0.0] + np.r_[0.0, dt])


def _along(track, s: np.ndarray) -> np.ndarray:
    return np.mod(s, track.length) if track.closed else np.clip(s, 0.0, track.length)


def _in_type(track, s: np.ndarray, kind: str) -> np.ndarray:
    starts = np.array([x.s_start for x in track.sections])
    idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    types = np.array([x.type for x in track.sections])
    return types[idx] == kind


def time_below(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """Time [s] during which y < level, the crossings interpolated linearly between samples
    (counting samples would be off by up to one step per crossing)."""
    a, b, dt = y[:-1] - level, y[1:] - level, np.diff(t)
    frac = np.where((a < 0) & (b < 0), 1.0, 0.0)
    cross = (a < 0) != (b < 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(a < 0, a / (a - b), b / (b - a))      # the part of the step below the level
    frac = np.where(cross, share, frac)
    return float(np.sum(frac * dt))


def seat_sheet(t: np.ndarray, n: np.ndarray) -> dict:
    """Seat rows from one PMP's (n, 3) specific force in g."""
    nz = n[:, 2]
    return {"airtime_negative_s": time_below(t, nz, 0.0),
            "airtime_below_0p2g_s": time_below(t, nz, AIRTIME_G),
            **{f"n{a}_min_g": float(n[:, k].min()) for k, a in enumerate("xyz")},
            **{f"n{a}_max_g": float(n[:, k].max()) for k, a in enumerate("xyz")},
            "max_lateral_g": float(np.abs(n[:, 1]).max())}


def ride_sheet(t, s, v, passengers: dict[str, np.ndarray], track) -> dict:
    """The ride sheet of one configuration: track rows, ride rows and one block per seat.

    ``t``, ``s`` (heartline arc length of the car, may run past the length on a circuit),
    ``v`` [m/s] of the ride; ``passengers`` {"pmp1": (n, 3) specific force in g}.
    """
    t, s, v = (np.asarray(x, dtype=float) for x in (t, s, v))
    if not (t.size == s.size == v.size) or t.size < 2:
        raise CoasterError(f"ride sheet: t, s and v must be equally long time series (got {t.size}, "
                           f"{s.size}, {v.size})")
    w = _weights(t)
    sa = _along(track, s)
    k = int(np.argmax(np.abs(v)))
    rate = np.degrees(roll_rate_per_m(track, sa)) * v
    j = int(np.argmax(np.abs(rate)))
    ride = {"ride_duration_s": float(t[-1] - t[0]),
            "gravity_run_s": float(w[_in_type(track, sa, "gravity")].sum()),
            "top_speed_mps": float(abs(v[k])), "top_speed_s_m": float(sa[k]), "top_speed_t_s": float(t[k]),
            "max_roll_rate_deg_s": float(abs(rate[j])), "max_roll_rate_s_m": float(sa[j])}
    return {**track_sheet(track), **ride,
            "seats": {name: seat_sheet(t, np.asarray(n, float)) for name, n in passengers.items()}}


def ride_sheet_of(config_dir: str | Path, track) -> dict:
    """The ride sheet of one configuration directory (timeseries.parquet) on ``track``."""
    ride: RideAccelerations = read_ride(config_dir)
    if ride.s is None:
        raise CoasterError(f"{ride.path}: column s is missing (the ride sheet needs the arc length)")
    if "v" not in pq.read_schema(ride.path).names:
        raise CoasterError(f"{ride.path}: column v is missing (the ride sheet needs the speed)")
    v = pq.read_table(ride.path, columns=["v"]).column(0).to_numpy()
    return {"config": ride.config, **ride_sheet(ride.t, ride.s, v, ride.passengers, track)}


# rows of the printed and reported sheet: (key, label, digits); seat rows follow
RIDE_ROWS = [("track_length_m", "track length [m]", 4), ("max_height_m", "max height [m]", 3),
             ("drop_m", "max drop [m]", 3), ("drop_angle_deg", "drop angle [deg]", 3),
             ("inversions", "inversions", 0), ("ride_duration_s", "ride duration [s]", 4),
             ("gravity_run_s", "gravity run [s]", 4), ("top_speed_mps", "top speed [m/s]", 3),
             ("top_speed_s_m", "top speed at s [m]", 4), ("max_roll_rate_deg_s", "max roll rate [deg/s]", 3)]
SEAT_ROWS = [("airtime_negative_s", "airtime n_z < 0 [s]", 3),
             ("airtime_below_0p2g_s", "airtime n_z < 0.2 g [s]", 3),
             ("nx_min_g", "n_x min [g]", 3), ("nx_max_g", "n_x max [g]", 3),
             ("ny_min_g", "n_y min [g]", 3), ("ny_max_g", "n_y max [g]", 3),
             ("nz_min_g", "n_z min [g]", 3), ("nz_max_g", "n_z max [g]", 3),
             ("max_lateral_g", "max lateral |n_y| [g]", 3)]


def sheet_rows(sheets: dict[str, dict]) -> tuple[list[str], list[list]]:
    """(header, rows) of the sheet: one column per configuration and seat, one row per quantity
    (transposed: a designer reads one ride down a column, and it fits a page)."""
    cols = [(c, p) for c, sh in sheets.items() for p in sh["seats"]]
    header = ["quantity"] + [f"{c} {p}" for c, p in cols]
    rows = [[label] + [(sheets[c][key], digits) for c, _ in cols] for key, label, digits in RIDE_ROWS]
    rows += [[label] + [(sheets[c]["seats"][p][key], digits) for c, p in cols] for key, label, digits in SEAT_ROWS]
    return header, rows


def render_text(sheets: dict[str, dict]) -> str:
    """The sheet as a plain text table (the CLI's output)."""
    header, rows = sheet_rows(sheets)
    cells = [header] + [[r[0]] + [f"{v:.{d}g}" if d and isinstance(v, float) else f"{v}" for v, d in r[1:]]
                        for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = ["Ride sheet"]
    for r in cells:
        lines.append("  " + "  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(r)))
    return "\n".join(lines)


def track_of_run(run_dir: str | Path) -> Path:
    """The track a ride ran on, as its summary.json names it (RUN_DIR or its parent)."""
    track = ride_track(run_dir)
    if track:
        return Path(track)
    raise CoasterError(f"{run_dir}: summary.json names no track; give the track with --track")


def ride_sheets(run_dirs: list[str | Path], track_path: str | Path | None = None) -> dict[str, dict]:
    """Ride sheets of every configuration below the RUN_DIRs, keyed like the EN 13814 check."""
    sheets: dict[str, dict] = {}
    tracks: dict[Path, object] = {}
    for run_dir in run_dirs:
        path = Path(track_path) if track_path is not None else track_of_run(run_dir)
        if path not in tracks:
            tracks[path] = load_track(path)
        for cdir in config_dirs(run_dir):
            key = cdir.resolve().name if cdir.resolve().name not in sheets else str(cdir)
            sheets[key] = ride_sheet_of(cdir, tracks[path])
    return sheets
