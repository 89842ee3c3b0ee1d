"""Reaction check of the FE model against the kinematic model's joint loads (thesis §3.3, eq. 3.2–3.3).

RPD = |S − A| / ((|S| + |A|) / 2)    (eq. 3.2), averaged only where (|S| + |A|) / 2 > 5 (eq. 3.3)

S: the simulated reaction carried by the loadcase file (``R_<joint>_<comp>`` columns), A: the
FE pilot reaction. ``total`` sums a component over every pilot (Table K.4 F_x,total: the FE
splits F_x between front and rear differently from the kinematic model, §3.2).
The table is that of Table 3.2: minimum, average of all, average where eq. 3.3 holds, maximum.

Thesis §3.3 (eq. 3.2-3.3): given the components each pilot constrains (``constrained``) and the loads the FE
applies at the pilots (``applied``: the front joint's F_x, the front pilot being free in x), the
check covers every constrained component, the front F_x (applied: equal to S by construction,
listed so the x load path is visible) and the F_x sum, whose A then holds the whole x path of
the ride (front load + rear reaction, the external force balanced by the rear pilot).
"""

from __future__ import annotations

import numpy as np

from coaster_mj.fem.beam import PILOT_DOFS
from coaster_mj.fem.beam_model import LOAD_PARAMS
from coaster_mj.loads.loadcase_io import REACTION_RE

COMPONENTS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
THRESHOLD = 5.0   # eq. 3.3 [N or N·m]
# The thesis's Table 3.2 beside these checks is the report's (models/thesis_reference.toml [reactions]).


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


def reaction_check(columns: dict[str, np.ndarray], reactions: dict[str, np.ndarray],
                   constrained: dict[str, tuple[str, ...]] | None = None,
                   applied: dict[str, dict[str, np.ndarray]] | None = None) -> list[dict]:
    """One row per compared component: S and A per loadcase, RPD per loadcase and its statistics.

    Without ``constrained`` every ``R_*`` column is compared with the pilot reaction (0 where the
    FE does not constrain it) and F_x is summed over the pilots (the thesis's check). With it
    (pilot -> components held, e.g. ``{"rear": ("Fx", "Fy", "Fz", "Tx"), ...}``) only constrained
    components and the ``applied`` pilot loads are compared, plus the F_x sum of both.
    """
    columns = dict(columns)
    parts = [f"R_{j}_Fx" for j in reactions if f"R_{j}_Fx" in columns]
    if len(parts) >= 2 and "R_total_Fx" not in columns:
        columns["R_total_Fx"] = sum(columns[p] for p in parts)
    applied = applied or {}
    rows = []
    for name in sorted(c for c in columns if REACTION_RE.match(c)):
        joint, q, ax = REACTION_RE.match(name).groups()
        comp = f"{q}{ax}"
        kind = "reaction"
        if joint == "total":
            A = fe_reaction(reactions, joint, comp)
            if A is None:
                continue
            A = A + sum(applied.get(j, {}).get(comp, 0.0) for j in reactions)
            kind = "sum"
        elif comp in applied.get(joint, {}):
            A, kind = np.asarray(applied[joint][comp], float), "applied"
        elif constrained is not None and comp not in constrained.get(joint, ()):
            continue
        else:
            A = fe_reaction(reactions, joint, comp)
            if A is None:
                continue
        S = columns[name]
        A = np.broadcast_to(np.asarray(A, float), np.shape(S))
        r = rpd(S, A)
        ok = (np.abs(S) + np.abs(A)) / 2 > THRESHOLD
        rows.append({"reaction": name[2:], "kind": kind, "S": S, "A": A, "rpd": r, "counted": ok,
                     "min_rpd": float(r.min()), "avg_rpd_all": float(r.mean()),
                     "avg_rpd_gt5": float(r[ok].mean()) if ok.any() else None,
                     "max_rpd": float(r.max()), "n_counted": int(ok.sum())})
    return rows


def model_constraints(model) -> tuple[dict[str, tuple[str, ...]], dict[str, int]]:
    """Components each pilot holds (``COMPONENTS`` names) and the load-parameter rows applied at
    pilots that the check compares (the front pilot's x force)."""
    held = {p.name: tuple(COMPONENTS[PILOT_DOFS.index(d)] for d in p.fixed) for p in model.pilots}
    loads = {model.front_pilot: LOAD_PARAMS.index("F_front_x")} if model.front_pilot in held else {}
    return held, loads


def applied_loads(model, L: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """The pilot loads of ``model_constraints`` for the load matrix L (n_params, m)."""
    _, loads = model_constraints(model)
    return {j: {"Fx": L[row]} for j, row in loads.items()}
