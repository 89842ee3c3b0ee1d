"""CalculiX ``*STEP`` blocks of a loadcase set, for a beam deck with pilot nodes (§3.2).

Self-contained steps to be included (``*INCLUDE``) after the model definition of a CalculiX
deck in which each joint's interface surface is tied to a pilot by ``*RIGID BODY, NSET=…,
REF NODE=…, ROT NODE=…``. CalculiX carries the pilot's translations on the reference node and
its rotations on the rotation node (dofs 1–3 of that node are rotations), so:

* pivot forces → ``*CLOAD`` on node set ``PIVOT_REF`` dofs 1–3, pivot torques → on
  ``PIVOT_ROT`` dofs 1–3 (the spin-axis torque too, normally ≈ 0: the pivot's spin must be
  held by the deck's boundary conditions or left out, App. L applies MY = 0);
* rear torque T_rear of eq. 3.1 → ``*CLOAD`` on ``REAR_ROT`` about the lateral axis;
* linear inertial load → ``*DLOAD, EALL, GRAV, |a|, a/|a|`` (CalculiX: body force ρ·|a|·n, so
  the direction is that of the body-force acceleration a = g − a_kin of the loadcase);
* angular acceleration: CalculiX has no body load for it (``CENTRIF`` is ω² only). Its
  inertial load ρ·(alpha × r) is written, when the deck's node coordinates and lumped nodal
  masses are given, as ``*CLOAD`` nodal forces on node set ``ALPHA_LOAD``'s nodes; otherwise
  only as a comment with the values (the thesis calls its effect minor, §3.1).

Measured with CalculiX 2.20 (tests/test_loads_ccx.py): the ``GRAV`` body force is not applied
on the dependent nodes of a ``*RIGID BODY`` (the interface-surface nodes): on a uniform
12-element box beam with both end faces tied, 1/12 of the inertial load is missing. A deck
comparing inertial loads with another code must add those nodes' share as ``*CLOAD`` on the
reference nodes or account for it.

The front joint's x force ``F_front_x`` → ``*CLOAD`` on ``FRONT_REF`` dof 1 (the
front pilot is free in x); the force applied to the beam outside its joints ``Fe`` (at the beam
CoM) → the equivalent uniform body load ``Fe / m_beam`` added to the ``GRAV`` acceleration when
the beam mass is given (else a comment with its values).

A train car (thesis §5): its drawbar forces ``Fc_front_*`` / ``Fc_rear_*`` → ``*CLOAD`` on
``COUPLING_FRONT_REF`` / ``COUPLING_REAR_REF`` dofs 1–3, the reference nodes of coupling pilots
tied to the beam's front / rear end face (only where the table carries them).

``OP=NEW`` resets the loads of the previous step. Each step requests the reactions of the
front and rear pilot nodes (``*NODE PRINT … RF``) and stresses and displacements to the .frd.
The steps are written in the frame of the table given (the deck's frame: vehicle by default).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError

LATERAL_DOF = {"vehicle": 2, "thesis": 3}    # rear torque about the lateral axis


def _g(v: float) -> str:
    v = float(v)
    if not np.isfinite(v):
        raise CoasterError(f"CalculiX export: non-finite load value {v}")
    return f"{v:.10g}"


def step_lines(table: dict[str, np.ndarray], i: int, set_name: str, frame: str = "vehicle",
               nodes: np.ndarray | None = None, nodal_mass: np.ndarray | None = None,
               com: np.ndarray | None = None, beam_mass: float | None = None) -> list[str]:
    """The ``*STEP`` … ``*END STEP`` lines of loadcase row ``i``."""
    lc = int(table["id"][i])
    a = np.array([table[f"a_{k}"][i] for k in "xyz"])
    fe = np.array([table[f"Fe_{k}"][i] if f"Fe_{k}" in table else 0.0 for k in "xyz"])
    al = np.array([table[f"alpha_{k}"][i] for k in "xyz"])
    cloads: list = [("PIVOT_REF", d, table[f"F_{k}"][i]) for d, k in enumerate("xyz", start=1)]
    cloads += [("PIVOT_ROT", d, table[f"T_{k}"][i]) for d, k in enumerate("xyz", start=1)]
    cloads.append(("REAR_ROT", LATERAL_DOF[frame], table["T_rear"][i]))
    if "F_front_x" in table:
        cloads.append(("FRONT_REF", 1, table["F_front_x"][i]))
    for c in ("front", "rear"):
        if all(f"Fc_{c}_{k}" in table for k in "xyz"):
            cloads += [(f"COUPLING_{c.upper()}_REF", d, table[f"Fc_{c}_{k}"][i]) for d, k in enumerate("xyz", start=1)]
    if np.any(fe != 0):
        note = f"** external force Fe = ({_g(fe[0])}, {_g(fe[1])}, {_g(fe[2])}) N at the beam CoM"
        if beam_mass:
            a = a + fe / beam_mass
            cloads.append(note + f": in GRAV as Fe / m_beam (m_beam = {_g(beam_mass)} kg)")
        else:
            cloads.append(note + ": NOT applied (no beam mass given)")
    w = np.array([table[f"omega_{k}"][i] if f"omega_{k}" in table else 0.0 for k in "xyz"])
    if nodes is not None and nodal_mass is not None and com is not None and (np.any(al) or np.any(w)):
        r = nodes[:, 1:4] - com
        f = nodal_mass[:, None] * (np.cross(al, r) + (w @ w) * r - np.outer(r @ w, w))
        cloads += [(int(n), d + 1, f[j, d]) for j, n in enumerate(nodes[:, 0]) for d in range(3) if f[j, d] != 0.0]
    else:
        cloads.append(f"** angular acceleration alpha = ({_g(al[0])}, {_g(al[1])}, {_g(al[2])}) rad/s^2 "
                      f"and velocity omega = ({_g(w[0])}, {_g(w[1])}, {_g(w[2])}) rad/s not applied "
                      "(no nodal masses given)")
    return static_step(cloads, a, REACTION_OUTPUT, [f"** loadcase {lc} ({set_name}, frame {frame})"])


#: reactions of the pilots this module's decks name, then the fields for the .frd
REACTION_OUTPUT = ["*NODE PRINT, NSET=FRONT_REF, TOTALS=YES", "RF", "*NODE PRINT, NSET=REAR_REF, TOTALS=YES", "RF",
                   "*NODE PRINT, NSET=REAR_ROT, TOTALS=YES", "RF", "*NODE FILE", "U", "*EL FILE", "S"]


def static_step(cloads: list, grav: np.ndarray, outputs: list[str], comments: list[str] = (),
                fmt=None, grav_placeholder: bool = False) -> list[str]:
    """One linear ``*STATIC`` step of CalculiX, the one step writer of coaster-mj (loadcase
    steps here, the FE peer deck of ``fem.ccx``).

    ``cloads``: ``(node or node set, dof, value)`` concentrated loads, or ``"** ..."`` comment
    lines kept in place; ``grav``: the body-force acceleration a (``*DLOAD GRAV``: body force
    rho |a| along a/|a|), omitted when zero unless ``grav_placeholder`` (a zero GRAV line, so
    the step holds a body load entry); ``OP=NEW`` replaces the previous step's loads.
    ``fmt``: number format (default ``%.10g`` with a finite check).
    """
    g = fmt or _g
    out = [*comments, "*STEP", "*STATIC", "*CLOAD, OP=NEW"]
    out += [c if isinstance(c, str) else f"{c[0]},{c[1]},{g(c[2])}" for c in cloads]
    out.append("*DLOAD, OP=NEW")
    na = float(np.linalg.norm(grav))
    if na > 0:
        n = np.asarray(grav, float) / na
        out.append(f"EALL,GRAV,{g(na)},{g(n[0])},{g(n[1])},{g(n[2])}")
    elif grav_placeholder:
        out.append("EALL,GRAV,0.,0.,0.,-1.")
    return out + [*outputs, "*END STEP"]


def write_ccx_steps(path: str | Path, table: dict[str, np.ndarray], set_name: str,
                    frame: str = "vehicle", **kw) -> Path:
    """Write one ``*STEP`` per loadcase (see module docstring) to ``path``."""
    if frame not in LATERAL_DOF:
        raise CoasterError(f"CalculiX export: unknown frame {frame!r} (vehicle or thesis)")
    lines = [f"** coaster-mj loadcases: set {set_name}, frame {frame}; units N, N*m, m/s^2, rad/s^2",
             "** node sets expected in the deck: PIVOT_REF, PIVOT_ROT, REAR_REF, REAR_ROT, FRONT_REF;",
             "** element set EALL (the beam's solid elements)"]
    cpl = [c.upper() for c in ("front", "rear") if all(f"Fc_{c}_{k}" in table for k in "xyz")]
    if cpl:
        lines.insert(2, "** and the coupling pilots' reference nodes " + ", ".join(f"COUPLING_{c}_REF" for c in cpl)
                     + " (drawbar forces);")
    for i in range(table["id"].size):
        lines += step_lines(table, i, set_name, frame, **kw)
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


def parse_ccx_steps(path: str | Path) -> list[dict[str, float]]:
    """Read the steps back: per step the pivot loads, rear torque and the GRAV body load."""
    steps: list[dict[str, float]] = []
    cur: dict[str, float] | None = None
    mode = ""
    for n, raw in enumerate(Path(path).read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("**"):
            continue
        up = line.upper()
        if up.startswith("*STEP"):
            if cur is not None:
                raise CoasterError(f"{path}:{n}: *STEP inside a step")
            cur = {}
        elif up.startswith("*END STEP"):
            if cur is None:
                raise CoasterError(f"{path}:{n}: *END STEP without *STEP")
            steps.append(cur)
            cur = None
        elif up.startswith("*"):
            mode = up.split(",")[0]
        elif cur is not None and mode in ("*CLOAD", "*DLOAD"):
            p = [q.strip() for q in line.split(",")]
            if mode == "*DLOAD" and p[1].upper() == "GRAV":
                m, d = float(p[2]), np.array([float(q) for q in p[3:6]])
                cur.update({f"a_{k}": m * d[j] for j, k in enumerate("xyz")})
            elif mode == "*CLOAD" and p[0] == "FRONT_REF" and p[1] == "1":
                cur["F_front_x"] = float(p[2])
            elif mode == "*CLOAD" and p[0] in ("COUPLING_FRONT_REF", "COUPLING_REAR_REF"):
                cur[f"Fc_{p[0].split('_')[1].lower()}_{'xyz'[int(p[1]) - 1]}"] = float(p[2])
            elif mode == "*CLOAD" and p[0] in ("PIVOT_REF", "PIVOT_ROT", "REAR_ROT"):
                k = {"PIVOT_REF": "F_{}", "PIVOT_ROT": "T_{}", "REAR_ROT": "T_rear{}"}[p[0]]
                ax = "xyz"[int(p[1]) - 1]
                cur[k.format(ax) if p[0] != "REAR_ROT" else "T_rear"] = float(p[2])
    if cur is not None:
        raise CoasterError(f"{path}: last *STEP is not closed by *END STEP")
    return steps
