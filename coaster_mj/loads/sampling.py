"""Read ride results and sample the joint loads every ``dt`` seconds (thesis §3.1).

The thesis solves its kinematic model at a fixed 0.01 s step and samples the load data every
0.25 s: a 100 s ride gives 401 samples per occupancy configuration, 1604 for all four (§3.1).
Every sample keeps what a loadcase needs (pivot forces and torques, beam-CoM accelerations,
the rear-axle angle θ of eq. 2.13 and the applied rear torque of eq. 3.1) and the simulated
front and rear joint reactions for the FE reaction check (§3.3).

Ride results layout (docs/interfaces.md): ``RUN_DIR/config_N/timeseries.parquet`` with schema
metadata ``units``, ``config``, ``vehicle_hash``, ``track_hash``.

Acceleration convention of the loadcases. The thesis's Tables 3.1 and K.2 list the beam-CoM
"acceleration" as the body-force acceleration ``a = g − a_kin`` (at rest a = g, i.e. −9.8 m/s²
along the vertical axis; the pivot force is ≈ m_rot·a, e.g. Table 3.1: F_y = −14602 N with
a_y = −17.63 m/s²; Ansys gets ACEL = −a, App. L). The ride writes the kinematic acceleration
``beam_a*`` (no gravity), so the gravity vector in the beam frame is needed: from
``beam_gx, beam_gy, beam_gz`` columns when the ride writes them, from the beam's orientation
in ``bodies.parquet``, or else from Newton's law for the beam (:func:`gravity_in_beam_frame`). The angular acceleration
follows the same body-force sign, ``alpha = −α_kin``: App. L applies ``DCGOMG = −alpha`` just
as ``ACEL = −a``, so the body force per unit mass at r from the CoM is ``a + alpha × r`` (the
centripetal term ω×(ω×r) of the slowly rotating beam left out, as in the thesis).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from coaster_mj.constants import G0
from coaster_mj.errors import CoasterError

AXES = ("x", "y", "z")
LOAD_COMPONENTS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")

#: Columns every ride results file must hold for the loadcases (docs/interfaces.md).
REQUIRED_COLUMNS = (
    ["t", "s"]
    + [f"pivot_{c}" for c in LOAD_COMPONENTS]
    + [f"front_{c}" for c in LOAD_COMPONENTS]
    + [f"rear_{c}" for c in LOAD_COMPONENTS]
    + ["beam_ax", "beam_ay", "beam_az", "beam_alx", "beam_aly", "beam_alz", "theta_rear"]
)
GRAVITY_COLUMNS = ("beam_gx", "beam_gy", "beam_gz")
#: Optional ride columns of the force applied to the beam outside its joints: the
#: ride's own sum (beam frame, at the beam CoM), else its parts (control force along x, chassis drag).
EXTERNAL_COLUMNS = ("beam_ext_Fx", "beam_ext_Fy", "beam_ext_Fz")
EXTERNAL_PARTS = ("ctrl_F", "drag_chassis", "v")
#: Optional: the beam's angular velocity (beam frame) for the FE's centrifugal load.
OMEGA_COLUMNS = ("beam_wx", "beam_wy", "beam_wz")
#: A train car (thesis §5, "Modelling an entire train"; docs/physics.md): the drawbar force ON this car's beam at its front / rear coupling
#: point, beam frame; a car has the columns of the couplings it has (lead car:
#: rear only, last car: front only, a single car: none, its files unchanged).
COUPLINGS = ("front", "rear")
COUPLING_COLUMNS = {c: tuple(f"coupling_{c}_F{a}" for a in AXES) for c in COUPLINGS}
#: loadcase-table columns of the coupling forces (docs/interfaces.md, "Loadcase files")
COUPLING_LOADCASE_COLUMNS = {c: tuple(f"Fc_{c}_{a}" for a in AXES) for c in COUPLINGS}

#: Loadcase table columns (docs/interfaces.md, "Loadcase files"), then the reactions.
LOADCASE_COLUMNS = (
    ["id", "config", "t", "s"]
    + [f"F_{a}" for a in AXES] + [f"T_{a}" for a in AXES]
    + [f"a_{a}" for a in AXES] + [f"alpha_{a}" for a in AXES]
    + ["T_rear", "theta"]
)
REACTION_COLUMNS = [f"R_{j}_{c}" for j in ("front", "rear") for c in LOAD_COMPONENTS]



@dataclass
class Ride:
    """One configuration's ride results as read from ``timeseries.parquet``."""

    path: Path
    config: int
    vehicle_hash: str
    track_hash: str
    columns: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    gravity_source: str = ""
    external_source: str = ""
    omega_source: str = ""

    @property
    def couplings(self) -> tuple[str, ...]:
        """The couplings whose force columns this ride holds ('front', 'rear'; none: a single car)."""
        return coupling_names(self.columns)

    @property
    def duration(self) -> float:
        t = self.columns["t"]
        return float(t[-1] - t[0])


def _meta(md: dict[bytes, bytes], key: str) -> str | None:
    v = md.get(key.encode())
    return None if v is None else v.decode()


def coupling_names(columns) -> tuple[str, ...]:
    """The couplings ('front', 'rear') whose three ``coupling_<c>_F*`` columns are all present."""
    return tuple(c for c in COUPLINGS if all(k in columns for k in COUPLING_COLUMNS[c]))


def coupling_forces(ride: Ride) -> dict[str, np.ndarray]:
    """Coupling name -> force ON the beam at that coupling point, (n, 3) beam frame [N]."""
    return {c: np.column_stack([ride.columns[k] for k in COUPLING_COLUMNS[c]]) for c in ride.couplings}


def find_timeseries(paths: list[str | Path]) -> list[Path]:
    """Timeseries files under each path: a ``config_N`` dir, a run dir or a parquet file."""
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_file() and p.suffix == ".parquet":
            found.append(p)
        elif (p / "timeseries.parquet").is_file():
            found.append(p / "timeseries.parquet")
        elif p.is_dir():
            sub = sorted(p.glob("config_*/timeseries.parquet"))
            if not sub:
                raise CoasterError(f"{p}: no config_N/timeseries.parquet found (is it a ride results dir?)")
            found.extend(sub)
        else:
            raise CoasterError(f"{p}: no such ride results directory or file")
    return found


def read_ride(path: str | Path) -> Ride:
    """Read one ``timeseries.parquet``; checks columns, metadata and values."""
    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except Exception as exc:  # pyarrow raises several types for a broken file
        raise CoasterError(f"{path}: not a readable parquet file ({exc})") from exc
    md = schema.metadata or {}
    names = set(schema.names)
    missing = [c for c in REQUIRED_COLUMNS if c not in names]
    if missing:
        raise CoasterError(f"{path}: missing column(s) {', '.join(missing)}")
    for key in ("vehicle_hash", "track_hash"):
        if _meta(md, key) is None:
            raise CoasterError(f"{path}: schema metadata lacks '{key}'")
    config = _meta(md, "config")
    if config is None:
        m = re.search(r"config_(\d+)", str(path))
        if m is None:
            raise CoasterError(f"{path}: schema metadata lacks 'config'")
        config = m.group(1)
    try:
        config_n = int(config)
    except ValueError:
        raise CoasterError(f"{path}: metadata 'config' = {config!r} is not an integer") from None
    part = [c for cols in COUPLING_COLUMNS.values() for c in cols if c in names]
    if part and len(coupling_names(part)) * 3 != len(part):
        have = [c for c in COUPLINGS if any(k in part for k in COUPLING_COLUMNS[c])]
        miss = [k for c in have for k in COUPLING_COLUMNS[c] if k not in names]
        raise CoasterError(f"{path}: coupling force incomplete: missing column(s) {', '.join(miss)}")
    wanted = list(REQUIRED_COLUMNS) + [c for c in GRAVITY_COLUMNS + EXTERNAL_COLUMNS + EXTERNAL_PARTS
                                       + OMEGA_COLUMNS if c in names] + part
    table = pq.read_table(path, columns=wanted)      # only what the loadcases need
    cols = {c: table.column(c).to_numpy(zero_copy_only=False).astype(float) for c in wanted}
    for c, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise CoasterError(f"{path}: column '{c}' has a non-finite value at row {bad[0]}")
    t = cols["t"]
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise CoasterError(f"{path}: column 't' must hold at least two strictly increasing times")
    units = json.loads(_meta(md, "units") or "{}")
    return Ride(path, config_n, _meta(md, "vehicle_hash"), _meta(md, "track_hash"), cols, units)


def check_consistent(rides: list[Ride]) -> None:
    """All rides of one loadcase set must share the vehicle, the track and the couplings (one car
    of a train: the same coupling columns in every configuration); configs unique."""
    if not rides:
        raise CoasterError("no ride results given")
    ref = rides[0]
    for r in rides[1:]:
        if r.couplings != ref.couplings:
            raise CoasterError(f"{r.path}: coupling force columns {list(r.couplings) or 'none'} differ from "
                               f"{list(ref.couplings) or 'none'} of {ref.path}: rides of different cars "
                               "cannot be mixed")
    for r in rides[1:]:
        for key in ("vehicle_hash", "track_hash"):
            if getattr(r, key) != getattr(ref, key):
                raise CoasterError(
                    f"{r.path}: {key} {getattr(r, key)[:12]} differs from {getattr(ref, key)[:12]} "
                    f"of {ref.path}: runs from different {key.split('_')[0]}s cannot be mixed")
    seen: dict[int, Path] = {}
    for r in rides:
        if r.config in seen:
            raise CoasterError(f"{r.path}: configuration {r.config} given twice (also {seen[r.config]})")
        seen[r.config] = r.path


def gravity_from_bodies(ride: Ride) -> np.ndarray | None:
    """Gravity in the beam frame from the beam's world orientation in ``bodies.parquet``.

    The ride writes the world pose of every body beside the timeseries (docs/interfaces.md,
    MuJoCo ``xquat`` = (w, x, y, z), body → world); the beam's body frame has the vehicle axes.
    g_beam = Rᵀ·(0, 0, −g0), i.e. −g0 times the third row of R. ``None`` when absent.
    """
    p = ride.path.parent / "bodies.parquet"
    if not p.is_file():
        return None
    names = ["t", "beam_qw", "beam_qx", "beam_qy", "beam_qz"]
    try:
        if not set(names) <= set(pq.read_schema(p).names):
            return None
        tab = pq.read_table(p, columns=names)
    except Exception as exc:  # pyarrow raises several types for a broken file
        raise CoasterError(f"{p}: not a readable parquet file ({exc})") from exc
    v = {n: tab.column(n).to_numpy(zero_copy_only=False).astype(float) for n in names}
    t = ride.columns["t"]
    if v["t"].size != t.size or np.max(np.abs(v["t"] - t)) > 1e-9:
        raise CoasterError(f"{p}: its rows do not match the times of {ride.path.name}")
    w, x, y, z = (v[f"beam_q{k}"] for k in "wxyz")
    nrm = np.sqrt(w * w + x * x + y * y + z * z)
    if np.any(~np.isfinite(nrm)) or np.any(np.abs(nrm - 1.0) > 1e-3):
        raise CoasterError(f"{p}: beam quaternion not of unit length")
    w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
    row3 = np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    return -G0 * row3


def gravity_in_beam_frame(ride: Ride, beam_mass: float | None) -> tuple[np.ndarray, str]:
    """Gravity vector in the beam frame per output row, (n, 3) [m/s²], and its source.

    In this order: the ride's ``beam_g*`` columns; the beam orientation of ``bodies.parquet``
    (:func:`gravity_from_bodies`); Newton's law for the beam (thesis eq. 2.12 rearranged):
    m·a_kin = F_pivot + F_front + F_rear + F_applied + m·g, so
    g + F_applied/m = a_kin − (F_pivot + F_front + F_rear)/m. The forces applied to the beam
    itself (drive, brake, friction resultants, chassis drag: the x-terms of eq. 2.12) are not in
    the joint loads; this "gravity" then holds them as well, which is the body load the FE's
    supports must balance to reproduce the simulated joint reactions (§3.3). A train car's
    coupling forces are forces on the beam like the joints': they join the sum.
    """
    c = ride.columns
    if all(k in c for k in GRAVITY_COLUMNS):
        return np.column_stack([c[k] for k in GRAVITY_COLUMNS]), "columns"
    g = gravity_from_bodies(ride)
    if g is not None:
        return g, "bodies.parquet"
    if beam_mass is None:
        raise CoasterError(f"{ride.path}: no beam_gx/beam_gy/beam_gz columns, no bodies.parquet "
                           "and no beam mass given to recover gravity from the beam's force balance")
    a_kin = np.column_stack([c[f"beam_a{a}"] for a in AXES])
    f = sum(np.column_stack([c[f"{j}_F{a}"] for a in AXES]) for j in ("pivot", "front", "rear"))
    for fc in coupling_forces(ride).values():
        f = f + fc
    return a_kin - f / beam_mass, "force balance"


def angular_velocity(ride: Ride) -> tuple[np.ndarray, str]:
    """Beam angular velocity per output row, (n, 3), beam frame [rad/s], and its source.

    The ride's ``beam_w*`` columns; else from the beam quaternion of ``bodies.parquet``,
    w = 2 Im(q* dq/dt) with central differences (second order in the output step); else zeros.
    """
    c = ride.columns
    if all(k in c for k in OMEGA_COLUMNS):
        return np.column_stack([c[k] for k in OMEGA_COLUMNS]), "columns"
    p = ride.path.parent / "bodies.parquet"
    names = ["t", "beam_qw", "beam_qx", "beam_qy", "beam_qz"]
    if p.is_file() and set(names) <= set(pq.read_schema(p).names):
        tab = pq.read_table(p, columns=names)
        t = tab.column("t").to_numpy().astype(float)
        q = np.column_stack([tab.column(k).to_numpy().astype(float) for k in names[1:]])
        if t.size == c["t"].size and t.size >= 3:
            q /= np.linalg.norm(q, axis=1)[:, None]
            flip = np.concatenate([[1.0], np.sign(np.sum(q[1:] * q[:-1], axis=1))])
            q *= np.cumprod(np.where(flip == 0, 1.0, flip))[:, None]      # one hemisphere
            dq = np.gradient(q, t, axis=0)
            w0, v = q[:, 0], -q[:, 1:]                                        # conjugate
            dw, dv = dq[:, 0], dq[:, 1:]
            # Im(q* x dq) = w0 dv + dw v + v x dv
            om = 2.0 * (w0[:, None] * dv + dw[:, None] * v + np.cross(v, dv))
            return om, "bodies.parquet (quaternion derivative)"
    return np.zeros((c["t"].size, 3)), "none (no beam_w columns, no bodies.parquet)"


def external_force(ride: Ride) -> tuple[np.ndarray, str]:
    """Force on the beam outside its joints per output row, (n, 3), beam frame, at the beam CoM.

    The ride's ``beam_ext_F*`` (drive / chain / brake force along the beam x axis plus the
    chassis drag against the CoM's velocity, ride.py item 4-5: the only forces the ride applies
    to the beam body itself; the wheel friction acts on the bogies and wheels and reaches the
    beam through the axle joints, the pivot bearing moment through the pivot); from rides written before them,
    ``ctrl_F`` along x minus the chassis drag taken along −x·sign(v) (its small y, z parts
    missing); zeros when the ride wrote neither.
    """
    c = ride.columns
    n = c["t"].size
    if all(k in c for k in EXTERNAL_COLUMNS):
        return np.column_stack([c[k] for k in EXTERNAL_COLUMNS]), "beam_ext columns"
    if "ctrl_F" in c:
        drag = c.get("drag_chassis", np.zeros(n)) * np.sign(c.get("v", np.ones(n)))
        return np.column_stack([c["ctrl_F"] - drag, np.zeros(n), np.zeros(n)]), "ctrl_F - drag_chassis along x"
    return np.zeros((n, 3)), "none (the ride wrote no applied-force columns)"


def sample_times(t: np.ndarray, dt: float, path: Path | str = "") -> np.ndarray:
    """Sample times t0, t0+dt, … ≤ t_end: 401 for a 100 s ride at 0.25 s (§3.1)."""
    if not np.isfinite(dt) or dt <= 0:
        raise CoasterError(f"sample time {dt} s must be positive")
    duration = float(t[-1] - t[0])
    if dt > duration:
        raise CoasterError(f"{path}: sample time {dt} s is longer than the ride ({duration:.3f} s)")
    n = int(np.floor(duration / dt + 1e-9)) + 1
    return t[0] + dt * np.arange(n)


def _interp_rows(t: np.ndarray, ts: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Linear interpolation of v (n, k) at times ts: exact where ts hits output times."""
    i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, t.size - 2)
    w = (ts - t[i]) / (t[i + 1] - t[i])
    # snap round-off so that a sample on an output time takes that row's value exactly
    w = np.where(np.abs(w) < 1e-9, 0.0, np.where(np.abs(w - 1.0) < 1e-9, 1.0, w))[:, None]
    return v[i] * (1.0 - w) + v[i + 1] * w


def _sample_s(t: np.ndarray, s: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """s at the sample times; where s wraps (closed track: a jump back to 0) between two
    output rows, the earlier row's s is taken instead of an interpolation across the lap."""
    i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, t.size - 2)
    lin = _interp_rows(t, ts, s[:, None])[:, 0]
    jump = np.abs(s[i + 1] - s[i]) > 0.5 * max(np.ptp(s), 1e-9)
    return np.where(jump, s[i], lin)


def sample_ride(ride: Ride, dt: float = 0.25, beam_mass: float | None = None) -> dict[str, np.ndarray]:
    """Samples of one ride as loadcase-table columns (LOADCASE_COLUMNS + REACTION_COLUMNS).

    ``a_*`` is the body-force acceleration g − a_kin, ``alpha_*`` = −α_kin (module docstring),
    ``T_rear = −T_x,pivot·sin θ`` (eq. 3.1) with the sample's θ. A train car's coupling forces
    (``coupling_<c>_F*``) become ``Fc_<c>_x..z`` (force on the beam at the coupling
    point, beam frame), after the other columns; a single car's table is unchanged.
    """
    c = ride.columns
    ts = sample_times(c["t"], dt, ride.path)
    g, ride.gravity_source = gravity_in_beam_frame(ride, beam_mass)
    names = ["s"] + [f"pivot_{k}" for k in LOAD_COMPONENTS] + [f"beam_al{a}" for a in AXES] \
        + ["theta_rear"] + [f"{j}_{k}" for j in ("front", "rear") for k in LOAD_COMPONENTS]
    fe, ride.external_source = external_force(ride)
    if ride.gravity_source == "force balance":     # that "gravity" holds F_applied / m: take Fe out again
        g = g - fe / beam_mass
    w, ride.omega_source = angular_velocity(ride)
    cpl = ride.couplings
    raw = np.column_stack([c[n] for n in names] + [g - np.column_stack([c[f"beam_a{a}"] for a in AXES]), fe, w]
                          + [c[k] for j in cpl for k in COUPLING_COLUMNS[j]])
    v = _interp_rows(c["t"], ts, raw)
    vc, v = v[:, v.shape[1] - 3 * len(cpl):], v[:, :v.shape[1] - 3 * len(cpl)]
    col = dict(zip(names + ["a_x", "a_y", "a_z", "Fe_x", "Fe_y", "Fe_z", "omega_x", "omega_y", "omega_z"], v.T,
                   strict=True))
    col["s"] = _sample_s(c["t"], c["s"], ts)
    out: dict[str, np.ndarray] = {"config": np.full(ts.size, float(ride.config)), "t": ts, "s": col["s"]}
    for k, a in zip(("F", "T"), ("F", "T"), strict=True):
        for ax in AXES:
            out[f"{k}_{ax}"] = col[f"pivot_{a}{ax}"]
    for ax in AXES:
        out[f"a_{ax}"] = col[f"a_{ax}"]
    for ax in AXES:
        out[f"alpha_{ax}"] = -col[f"beam_al{ax}"]     # body-force sign (module docstring)
    out["theta"] = col["theta_rear"]
    out["T_rear"] = rear_torque(out["T_x"], out["theta"])
    # the loads the FE needs beyond the pivot: the front joint's x force (its pilot is
    # free in x) and the external force at the beam CoM (point relative to the CoM: zero)
    out["F_front_x"] = col["front_Fx"]
    for ax in AXES:
        out[f"Fe_{ax}"] = col[f"Fe_{ax}"]
    for ax in AXES:
        out[f"rext_{ax}"] = np.zeros(ts.size)
    for ax in AXES:      # the beam's angular velocity: centrifugal load rho w x (r x w) (0: not written)
        out[f"omega_{ax}"] = col[f"omega_{ax}"]
    for j in ("front", "rear"):
        for k in LOAD_COMPONENTS:
            out[f"R_{j}_{k}"] = col[f"{j}_{k}"]
    for m, name in enumerate(k for j in cpl for k in COUPLING_LOADCASE_COLUMNS[j]):
        out[name] = vc[:, m]
    return out


def rear_torque(t_x_pivot: np.ndarray, theta: np.ndarray | float) -> np.ndarray:
    """Applied torque at the rear pilot node, eq. 3.1: T = −T_x,pivot·sin θ."""
    return -np.asarray(t_x_pivot) * np.sin(theta)


def concat(tables: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Stack several column tables and number the rows 1..n in the ``id`` column."""
    keys = list(tables[0])
    out = {k: np.concatenate([t[k] for t in tables]) for k in keys}
    n = out[keys[0]].size
    return {"id": np.arange(1, n + 1, dtype=float), **out}


def load_samples(paths: list[str | Path], dt: float = 0.25,
                 beam_mass: float | None = None) -> tuple[dict[str, np.ndarray], list[Ride]]:
    """Read every configuration's ride under ``paths``, check them, sample every ``dt``."""
    rides = [read_ride(p) for p in find_timeseries(paths)]
    check_consistent(rides)
    rides.sort(key=lambda r: r.config)
    return concat([sample_ride(r, dt, beam_mass) for r in rides]), rides
