"""Validation of the simulated joint loads against Newton–Euler relations (thesis §2.8).

Per configuration, the measured (simulated) joint loads are held against what the masses,
lever arms and accelerations give:

* pivot forces (Fig. 2.18): F_pivot = −m_rot·(a_rot − g), the rotating part's CoM specific
  force ``rot_a*`` (needs those ride columns);
* pivot torques eq. 2.11: T = −r × m_rot·(a_rot − g) with r the rotating part's CoM from the
  pivot, turned by the gondola angle (without ``rot_a*``: with the measured pivot force, as
  §2.8.2 does); the rotating part's own dH/dt is left out as in eq. 2.11; T_z = 0 by the
  nature of the joint (not compared: our pivot carries bearing friction and spin control);
* sum of axle forces eq. 2.12: F_front + F_rear = m_b·(a_b − g) − F_pivot − F_applied, with
  gravity from an independent source (``beam_g*`` columns or the beam orientation in
  ``bodies.parquet``) and F_applied = ``ctrl_F`` along x (drives and brakes; friction
  resultants applied at the beam, if any, are not in the files and show in x);
* rear torques eq. 2.13: T_x = −T_x,pivot·cos θ, T_y = −T_x,pivot·sin θ.

The relations are evaluated with the vehicle issue's functions (``coaster_mj.sim.newton_euler``:
``pivot_force``, ``pivot_torque``, ``axle_forces``, ``rear_torque_thesis``, ``rms_error``). Metrics: RMS error in % of the signal's RMS (the vehicle issue's ≤ 1 % criterion)
and the relative percentage difference RPD of eq. 3.2 with the eq.-3.3 condition
(|S| + |A|)/2 > 5, as Table 3.2 reports them (minimum, average of all, average > 5, maximum).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaster_mj.loads.sampling import AXES, Ride, gravity_in_beam_frame
from coaster_mj.sim import newton_euler as ne


def rms_error_pct(measured: np.ndarray, calculated: np.ndarray) -> float:
    """RMS(measured − calculated) in % of RMS(measured): the vehicle issue's
    ``newton_euler.rms_error`` in percent (0 for a zero signal matched exactly)."""
    m, c = np.asarray(measured, float), np.asarray(calculated, float)
    if not np.any(m):
        return 0.0 if not np.any(c) else float("inf")
    return 100.0 * ne.rms_error(c, m)


def rpd(s: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Relative percentage difference, eq. 3.2: |S − A| / ((|S| + |A|)/2), as a fraction (0–2)."""
    s, a = np.asarray(s, float), np.asarray(a, float)
    mean = 0.5 * (np.abs(s) + np.abs(a))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.abs(s - a) / mean
    return np.where(mean == 0, 0.0, r)


def rpd_stats(s: np.ndarray, a: np.ndarray, threshold: float = 5.0) -> dict[str, float | int | None]:
    """Table 3.2's columns [%]: minimum, average (all), average where eq. 3.3 holds, maximum."""
    r = 100.0 * rpd(s, a)
    keep = 0.5 * (np.abs(s) + np.abs(a)) > threshold          # eq. 3.3
    return {"min_pct": float(r.min()), "avg_all_pct": float(r.mean()),
            "avg_gt_threshold_pct": float(r[keep].mean()) if keep.any() else None,
            "max_pct": float(r.max()), "n": int(r.size), "n_gt_threshold": int(keep.sum())}


def _vec(c: dict, pre: str) -> np.ndarray:
    return np.column_stack([c[f"{pre}{a}"] for a in AXES])


def lever_arm_series(r0: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """The rotating part's CoM offset from the pivot, turned about z by the gondola angle."""
    c, s = np.cos(angle), np.sin(angle)
    return np.column_stack([c * r0[0] - s * r0[1], s * r0[0] + c * r0[1], np.full(angle.size, r0[2])])


def relations(ride: Ride, m_rot: float, r0: np.ndarray, m_beam: float,
              extra: dict[str, np.ndarray] | None = None,
              gravity: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{quantity: (measured, calculated)} of the §2.8 relations computable from the ride,
    evaluated with the vehicle issue's Newton–Euler functions (coaster_mj.sim.newton_euler).

    ``gravity``: gravity in the beam frame (n, 3) from an independent source (columns or the
    beam orientation); without it eq. 2.12 is not checked (the force-balance fallback of the
    sampling would make it circular).
    """
    c = {**ride.columns, **(extra or {})}
    f_piv = _vec(c, "pivot_F")
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if all(f"rot_a{a}" in c for a in AXES):                  # Fig. 2.18
        a_rot = _vec(c, "rot_a")
        calc = ne.pivot_force(m_rot, a_rot)
        for k, a in enumerate(AXES):
            out[f"pivot_F{a}"] = (f_piv[:, k], calc[:, k])
    else:                                                    # eq. 2.11 on the measured force
        a_rot = -f_piv / m_rot
    if "gondola_angle" in c:                                 # eq. 2.11
        lever = lever_arm_series(np.asarray(r0, float), c["gondola_angle"])
        t_calc = ne.pivot_torque(m_rot, a_rot, lever)
        for k, a in enumerate(AXES[:2]):
            out[f"pivot_T{a}"] = (c[f"pivot_T{a}"], t_calc[:, k])
    if gravity is not None:                                  # eq. 2.12
        applied = np.zeros_like(f_piv)
        if "ctrl_F" in c:
            applied[:, 0] = c["ctrl_F"]                      # drive/brake along the track ≈ beam x
        calc = ne.axle_forces(m_beam, _vec(c, "beam_a") - gravity, f_piv, applied)
        axles = _vec(c, "front_F") + _vec(c, "rear_F")
        for k, a in enumerate(AXES):
            out[f"axles_F{a}"] = (axles[:, k], calc[:, k])
    rt = ne.rear_torque_thesis(c["pivot_Tx"], c["theta_rear"])   # eq. 2.13
    out["rear_Tx"] = (c["rear_Tx"], rt[:, 0])
    out["rear_Ty"] = (c["rear_Ty"], rt[:, 1])
    return out


def _full_columns(ride: Ride) -> dict[str, np.ndarray]:
    """Columns the validation may use beyond those read for the loadcases."""
    import pyarrow.parquet as pq

    names = set(pq.read_schema(ride.path).names)
    want = [n for n in ("gondola_angle", "ctrl_F", "rot_ax", "rot_ay", "rot_az") if n in names]
    if not want:
        return {}
    t = pq.read_table(ride.path, columns=want)
    return {n: t.column(n).to_numpy(zero_copy_only=False).astype(float) for n in want}


def validate_rides(rides: list[Ride], vehicle=None, masses: dict | None = None) -> dict:
    """Validation tables per configuration: RMS error [%] and RPD statistics per quantity.

    Rotating-part mass and lever arm come from the vehicle definition (``rotating_part``),
    or from ``masses = {config: (m_rot, r0), "beam": m_beam}`` (tests, other vehicles).
    """
    table: dict = {}
    for r in rides:
        if masses is not None:
            m_rot, r0 = masses[r.config]
            m_beam = masses["beam"]
        else:
            m_rot, com, _ = vehicle.rotating_part(r.config)
            r0 = com - vehicle.joints["pivot"].anchor
            m_beam = vehicle.bodies["beam"].mass
        g, source = gravity_in_beam_frame(r, m_beam)
        rel = relations(r, m_rot, r0, m_beam, _full_columns(r),
                        gravity=None if source == "force balance" else g)
        table[str(r.config)] = {q: {"rms_error_pct": rms_error_pct(m, c), **rpd_stats(m, c)}
                                for q, (m, c) in rel.items()}
        table[str(r.config)]["_series"] = rel
    return table


def max_rms_error(table: dict) -> dict[str, float]:
    """Per quantity the worst configuration's RMS error [%]."""
    out: dict[str, float] = {}
    for cfg in table.values():
        for q, v in cfg.items():
            if q.startswith("_"):
                continue
            out[q] = max(out.get(q, 0.0), v["rms_error_pct"])
    return out


def write_report(table: dict, rides: list[Ride], out: Path) -> dict:
    """validation.md (RMS and RPD tables), overlay plots per configuration; returns the summary."""
    from coaster_mj.loads.plots import plot_overlay

    out = Path(out)
    lines = ["# Validation of the simulated joint loads (thesis §2.8)", "",
             "RMS error in % of the signal's RMS; RPD of eq. 3.2 over all output rows, "
             "average > 5 with the eq. 3.3 condition.", "",
             "| config | quantity | RMS error [%] | min RPD [%] | avg RPD all [%] | avg RPD > 5 [%] | max RPD [%] |",
             "|---|---|---|---|---|---|---|"]
    summary: dict = {}
    by_cfg = {str(r.config): r for r in rides}
    for cfg, rows in table.items():
        summary[cfg] = {}
        for q, v in rows.items():
            if q.startswith("_"):
                continue
            gt = v["avg_gt_threshold_pct"]
            lines.append(f"| {cfg} | {q} | {v['rms_error_pct']:.4f} | {v['min_pct']:.3f} | "
                         f"{v['avg_all_pct']:.3f} | {'—' if gt is None else f'{gt:.3f}'} | {v['max_pct']:.3f} |")
            summary[cfg][q] = {k: v[k] for k in ("rms_error_pct", "avg_gt_threshold_pct", "max_pct")}
        t = by_cfg[cfg].columns["t"]
        series = rows["_series"]
        groups = {"pivot_forces": ("Fig. 2.18", [q for q in series if q.startswith("pivot_F")]),
                  "pivot_torques": ("Fig. 2.19, eq. 2.11", [q for q in series if q.startswith("pivot_T")]),
                  "axle_forces": ("Fig. 2.21, eq. 2.12", [q for q in series if q.startswith("axles_")]),
                  "rear_torques": ("Fig. 2.22, eq. 2.13", [q for q in series if q.startswith("rear_T")])}
        for name, (fig, qs) in groups.items():
            if qs:
                plot_overlay(out / f"validation_{name}_config{cfg}.png", t,
                             [(q, *series[q]) for q in qs], f"Configuration {cfg}: {name.replace('_', ' ')} ({fig})")
    (out / "validation.md").write_text("\n".join(lines) + "\n")
    return {"per_config": summary, "max_rms_error_pct": max_rms_error(table),
            "quantities_not_checked": _not_checked(table)}


def _not_checked(table: dict) -> list[str]:
    have = {q for cfg in table.values() for q in cfg if not q.startswith("_")}
    want = [f"pivot_F{a}" for a in AXES] + ["pivot_Tx", "pivot_Ty"] + [f"axles_F{a}" for a in AXES] \
        + ["rear_Tx", "rear_Ty"]
    return [q for q in want if q not in have]
