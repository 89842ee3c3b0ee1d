"""Reaction check of the FE model against the kinematic model's joint loads (thesis §3.3, eq. 3.2–3.3).

RPD = |S − A| / ((|S| + |A|) / 2)    (eq. 3.2), averaged only where (|S| + |A|) / 2 > 5 (eq. 3.3)

S: the simulated reaction carried by the loadcase file (``R_<joint>_<comp>`` columns), A: the
FE pilot reaction. ``total`` sums a component over every pilot (Table K.4 F_x,total: the FE
splits F_x between front and rear differently from the kinematic model, §3.2).
The table is that of Table 3.2: minimum, average of all, average where eq. 3.3 holds, maximum.
"""

from __future__ import annotations

import numpy as np

from coaster_mj.loads.loadcase_io import REACTION_RE

COMPONENTS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
THRESHOLD = 5.0   # eq. 3.3 [N or N·m]


def rpd(S: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Relative percentage difference of eq. 3.2 as a fraction (0..2); 0 where both are 0."""
    S, A = np.asarray(S, float), np.asarray(A, float)
    den = (np.abs(S) + np.abs(A)) / 2
    return np.divide(np.abs(S - A), den, out=np.zeros_like(den), where=den > 0)


def fe_reaction(reactions: dict[str, np.ndarray], joint: str, comp: str) -> np.ndarray | None:
    """FE reaction of ``joint`` (a pilot name or 'total') and component, or None if unknown."""
    k = COMPONENTS.index(comp)
    if joint == "total":
        return sum(R[k] for R in reactions.values())
    if joint not in reactions:
        return None
    return reactions[joint][k]


def reaction_check(columns: dict[str, np.ndarray], reactions: dict[str, np.ndarray]) -> list[dict]:
    """One row per R_* column: component, S and A per loadcase, RPD per loadcase and its statistics."""
    rows = []
    columns = dict(columns)
    for q in COMPONENTS:   # the FE splits F_x between its supports differently (§3.2): compare the total too
        parts = [f"R_{j}_{q}" for j in reactions if f"R_{j}_{q}" in columns]
        if len(parts) >= 2 and f"R_total_{q}" not in columns and q == "Fx":
            columns[f"R_total_{q}"] = sum(columns[p] for p in parts)
    for name in sorted(c for c in columns if REACTION_RE.match(c)):
        joint, q, ax = REACTION_RE.match(name).groups()
        A = fe_reaction(reactions, joint, f"{q}{ax}")
        if A is None:
            continue
        S = columns[name]
        r = rpd(S, A)
        ok = (np.abs(S) + np.abs(A)) / 2 > THRESHOLD
        rows.append({"reaction": name[2:], "S": S, "A": A, "rpd": r, "counted": ok,
                     "min_rpd": float(r.min()), "avg_rpd_all": float(r.mean()),
                     "avg_rpd_gt5": float(r[ok].mean()) if ok.any() else None,
                     "max_rpd": float(r.max()), "n_counted": int(ok.sum())})
    return rows
