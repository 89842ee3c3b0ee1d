"""Rerun recording of a ride: track, moving bodies, force arrows and time-series panels.

``write_replay(run_dir)`` reads the results of ``coaster-mj simulate`` (one config directory
or a parent with config_* directories: timeseries.parquet, bodies.parquet, model.xml) and
writes one .rrd file:

- ``track/heartline``, ``track/left_rail``, ``track/right_rail``: static line strips, and the
  section boundaries as labelled points;
- ``config_N/car/<body>``: the world pose of every moving body on the ``ride`` timeline
  (MuJoCo body frames from bodies.parquet) with its MJCF geoms as static shapes;
- ``config_N/car/beam/forces/{pivot,front,rear}``: the load on the beam at the joint centres
  (beam frame, 1 m of arrow per ``FORCE_SCALE`` N);
- ``config_N/plots/...``: speed, gondola angle, pivot forces and torques, passenger
  accelerations (in g) as scalar series on the same timeline.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import mujoco
import numpy as np
import pyarrow.parquet as pq

from coaster_mj.errors import CoasterError

FORCE_SCALE = 10000.0          # N per metre of arrow
G = 9.80665
TIMELINE = "ride"


def rides_dir(run_dir: str | Path) -> Path:
    """Where the rides of ``run_dir`` are: itself, or ``run_dir/ride`` for a pipeline directory."""
    run_dir = Path(run_dir)
    if not list(run_dir.glob("config_*")) and (run_dir / "ride").is_dir():
        return run_dir / "ride"
    return run_dir


def config_dirs(run_dir: str | Path) -> list[Path]:
    """The config directories of a run: run_dir itself if it holds a timeseries, else its config_*."""
    run_dir = Path(run_dir)
    if (run_dir / "timeseries.parquet").is_file():
        return [run_dir]
    run_dir = rides_dir(run_dir)
    found = sorted(p for p in run_dir.glob("config_*") if (p / "timeseries.parquet").is_file())
    if not run_dir.exists():
        raise CoasterError(f"{run_dir}: no such directory")
    if not found:
        raise CoasterError(f"{run_dir}: no ride results (timeseries.parquet or config_*/timeseries.parquet); "
                           "run `coaster-mj simulate --out` first")
    return found


def _geom_archetype(rr, m: mujoco.MjModel, g: int):
    """Rerun shape of a MuJoCo geom in its own frame, or None for types not drawn."""
    t, size = m.geom_type[g], m.geom_size[g]
    gt = mujoco.mjtGeom
    color = (np.clip(m.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
    if t == gt.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color])
    if t == gt.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=[color])
    if t == gt.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color])
    if t == gt.mjGEOM_CAPSULE:   # MuJoCo capsule: axis z, half length size[1]
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=[color])
    if t == gt.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color])
    return None


def _log_track(rr, rec, track, step: float = 0.5) -> None:
    """Track lines; ``track`` a Track or a path (a missing file is skipped: the car still shows)."""
    if not track:
        return
    if isinstance(track, (str, Path)):
        from coaster_mj.track import load_track
        try:
            track = load_track(track)
        except CoasterError:
            return
    n = max(int(np.ceil(track.length / step)), 2)
    s = np.linspace(0.0, track.length, n + 1)
    if track.closed:
        s[-1] = 0.0
    for name, spl, col in (("heartline", track.heartline, [120, 120, 120]),
                           ("left_rail", track.left_rail, [200, 200, 210]),
                           ("right_rail", track.right_rail, [200, 200, 210])):
        rec.log(f"track/{name}", rr.LineStrips3D([spl.position(s)], colors=[col]), static=True)
    if track.sections:
        pts = track.heartline.position(np.array([sec.s_start for sec in track.sections]))
        rec.log("track/sections", rr.Points3D(pts, labels=[sec.type for sec in track.sections], radii=0.15),
                static=True)


def _log_config(rr, rec, cdir: Path, every: int) -> dict:
    key = cdir.name if cdir.name.startswith("config_") else "config"
    ts = pq.read_table(cdir / "timeseries.parquet")
    cols = set(ts.column_names)
    t = ts["t"].to_numpy()
    idx = np.arange(0, len(t), every)
    tcol = rr.TimeColumn(TIMELINE, duration=t[idx])
    info = {"rows": len(t), "frames": len(idx)}

    def col(name):
        return ts[name].to_numpy()[idx]

    # bodies: poses and shapes
    if (cdir / "bodies.parquet").is_file() and (cdir / "model.xml").is_file():
        bt = pq.read_table(cdir / "bodies.parquet")
        m = mujoco.MjModel.from_xml_path(str(cdir / "model.xml"))
        bidx = np.arange(0, bt.num_rows, every)
        btc = rr.TimeColumn(TIMELINE, duration=bt["t"].to_numpy()[bidx])
        names = [c[:-3] for c in bt.column_names if c.endswith("_qw")]
        for name in names:
            pos = np.column_stack([bt[f"{name}_{a}"].to_numpy()[bidx] for a in "xyz"])
            q = np.column_stack([bt[f"{name}_{a}"].to_numpy()[bidx] for a in ("qx", "qy", "qz", "qw")])  # xyzw
            ent = f"{key}/car/{name}"
            rec.send_columns(ent, indexes=[btc], columns=rr.Transform3D.columns(translation=pos, quaternion=q))
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            for g in np.nonzero(m.geom_bodyid == b)[0] if b >= 0 else []:
                arch = _geom_archetype(rr, m, int(g))
                if arch is None:
                    continue
                gq = m.geom_quat[g]
                rec.log(f"{ent}/geom_{g}", rr.Transform3D(translation=m.geom_pos[g], quaternion=[*gq[1:], gq[0]]),
                        static=True)
                rec.log(f"{ent}/geom_{g}", arch, static=True)
        info["bodies"] = names
        # force arrows at the joint centres, in the beam frame
        for j in ("pivot", "front", "rear"):
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"joint_{j}")
            if sid < 0 or f"{j}_Fx" not in cols:
                continue
            # the joint site sits at the child body's origin; the child's pos is in the beam frame
            child = m.site_bodyid[sid]
            origin = m.body_pos[child] + m.site_pos[sid]
            F = np.column_stack([col(f"{j}_F{a}") for a in "xyz"])
            F = np.nan_to_num(F) / FORCE_SCALE
            rec.send_columns(f"{key}/car/beam/forces/{j}", indexes=[tcol],
                             columns=rr.Arrows3D.columns(vectors=F, origins=np.tile(origin, (len(F), 1))))
    # time series panels
    series = {"speed/v_mps": "v", "gondola/angle_rad": "gondola_angle", "gondola/rate_radps": "gondola_rate",
              "s_m": "s"}
    for comp in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"):
        series[f"pivot/{comp}"] = f"pivot_{comp}"
    for k in range(1, 5):
        for a in "xyz":
            series[f"pmp{k}/{a}_g"] = f"pmp{k}_{a}"
    logged = []
    for ent, c in series.items():
        if c not in cols:
            continue
        vals = col(c) / G if ent.endswith("_g") else col(c)
        rec.send_columns(f"{key}/plots/{ent}", indexes=[tcol], columns=rr.Scalars.columns(scalars=vals))
        logged.append(ent)
    info["series"] = logged
    return info


def write_replay(run_dir: str | Path, rrd: str | Path | None = None, every: int = 1, spawn: bool = False,
                 track=None, recording_id: str | None = None) -> Path:
    """Write the rerun recording of a ride run (default ``RUN_DIR/ride.rrd``); returns its path.

    ``run_dir``: a config directory, a directory of config_* (``simulate --out``) or a
    pipeline directory (rides under ``ride/``). ``every``: use every n-th row (1 = all).
    ``track``: a Track or track path (default: the one named in the run's summary.json).
    ``recording_id``: rerun recording id (default ``ride-<dir name>``), so other writers can
    add entities to the same recording. The file appears only when complete.
    """
    import rerun as rr

    run_dir = Path(run_dir)
    dirs = config_dirs(run_dir)
    rrd = Path(rrd) if rrd is not None else run_dir / "ride.rrd"
    rrd.parent.mkdir(parents=True, exist_ok=True)
    tmp = rrd.with_name(f".{rrd.name}.partial-{os.getpid()}")
    track_path = track
    for cdir in dirs:
        summ = cdir / "summary.json"
        if summ.is_file():
            track_path = track_path or json.loads(summ.read_text()).get("track")
    if track_path is None and (run_dir / "summary.json").is_file():
        track_path = json.loads((run_dir / "summary.json").read_text()).get("track")
    rec = rr.RecordingStream("coaster-mj", recording_id=recording_id or f"ride-{run_dir.name}")
    try:
        rec.save(str(tmp))
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_track(rr, rec, track_path)
        for cdir in dirs:
            _log_config(rr, rec, cdir, max(int(every), 1))
        rec.flush()
        rec.disconnect()
        os.replace(tmp, rrd)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if spawn:
        open_viewer(rrd)
    return rrd


def open_viewer(rrd: str | Path) -> None:
    """Open the rerun viewer on a recording (a separate process; returns at once)."""
    import subprocess
    import sys

    subprocess.Popen([sys.executable, "-m", "rerun", str(rrd)])
