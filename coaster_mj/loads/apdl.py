"""Ansys Mechanical APDL command file for a loadcase set, the way thesis App. L builds it.

App. L (MATLAB writing APDL): pilot nodes 200000 (front spherical joint), 200001 (rear
revolute joint), 200002 (pivot) at the joint centres, each a TARGE170 pilot of a rigid
(bonded) CONTA174 contact surface on the joint's interface nodes; constraints of §3.2
(front UY = UZ = 0; rear UX = UY = UZ = ROTX = 0, MZ applied = T_z of eq. 3.1; pivot free
spin MY = 0); then per loadcase ``F`` on the pilots, ``ACEL = −a``, ``CGLOC`` at the beam CoM,
``DCGOMG = −alpha``, ``/SOLU``, ``ANTYPE,0``, ``SOLVE`` and ``/POST1`` printouts (PRRSOL
reactions, FLIST applied loads, PRNSOL stresses and displacements) into one file per loadcase.

The thesis's "expansion of the finite element model" (§5; docs/physics.md): the front joint's x force
``F_front_x`` goes onto the front pilot (free in x) as ``F,200000,FX``, and the force the ride
applies to the beam outside its joints (``Fe``: drive / chain / brake force, chassis drag, at the
beam CoM) as the equivalent uniform body load ``Fe / m_beam`` inside ``ACEL`` (resultant ``Fe``
at the CoM), given the beam mass; without it the force is written as a comment only. The beam's
angular velocity ``omega`` goes in as ``CGOMGA`` (rotation about CGLOC: Ansys then adds the
centrifugal load the thesis left out).

A train car (thesis §5, "Modelling an entire train"): its drawbar forces ``Fc_front_*`` / ``Fc_rear_*`` go onto a coupling
pilot node each (200003 front, 200004 rear) at the centre of the beam's front / rear end face,
rigidly coupled like the joint pilots to the end-face nodes (components COUPLING_FRONT_IF,
COUPLING_REAR_IF), unconstrained, loaded ``F,…,FX/FY/FZ``. Written only where the table carries
them: a single car's file is unchanged.

Everything is in the thesis/Ansys frame (x longitudinal, y vertical = pivot axis, z lateral),
metres; App. L's coordinates are the defaults. The beam geometry is not part of the file: the
interface-surface nodes must exist as node components FRONT_IF, REAR_IF, PIVOT_IF (App. L
selects them by node number ranges of its CAD mesh).

:func:`parse_apdl` reads a written file back (loadcases and their values) for the tests.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError

#: App. L joint centres and beam CoM, thesis/Ansys frame [m].
APP_L_POINTS = {
    "front": (2.74095, 0.1395, 0.13425),
    "rear": (0.40695, 0.13275, 0.13425),
    "pivot": (1.29375, 0.13275, 0.13425),
    "com": (1.68895, 0.13275, 0.13575),
}
NODES = {"front": 200000, "rear": 200001, "pivot": 200002}
#: coupling pilot nodes and their default points, the end-face centres of the
#: [beam_section] box of models/spinning_car.toml (length 3.58 m; App. L frame: x_a = x_fe,
#: y_a = z_fe = height / 2, z_a = -y_fe = width / 2); the loads stage passes the ride's points.
COUPLING_NODES = {"coupling_front": 200003, "coupling_rear": 200004}
COUPLING_POINTS = {"coupling_front": (3.58, 0.13275, 0.13425), "coupling_rear": (0.0, 0.13275, 0.13425)}


def table_couplings(table: dict) -> list[str]:
    """Coupling pilots ('coupling_front', 'coupling_rear') whose force columns the table holds."""
    return [f"coupling_{c}" for c in ("front", "rear") if all(f"Fc_{c}_{a}" in table for a in "xyz")]


def _f(v: float) -> str:
    v = float(v)
    if not np.isfinite(v):
        raise CoasterError(f"APDL export: non-finite load value {v}")
    return f"{v:.10g}"


def _preamble(set_name: str, points: dict, couplings: list[str] = ()) -> list[str]:
    out = [
        f"! coaster-mj loadcases: set {set_name}, thesis/Ansys frame (x longitudinal, y vertical, z lateral)",
        "! units: N, N*m, m/s^2, rad/s^2, m. Structure after thesis App. L.",
        "! Requires the meshed beam (SOLID186, mat 1) and node components FRONT_IF, REAR_IF, PIVOT_IF",
        "! holding the interface-surface nodes of the three joints.",
        "/PREP7",
        "ET,2,TARGE170",
        "ET,3,CONTA174",
        "KEYOPT,3,1,0",
        "KEYOPT,3,2,2",     # MPC contact algorithm (rigid bonded coupling)
        "KEYOPT,3,4,2",     # rigid surface constraint
        "KEYOPT,3,12,5",    # always bonded
    ]
    for real, joint in enumerate(("front", "rear", "pivot"), start=1):
        x, y, z = points[joint]
        n = NODES[joint]
        out += [f"! pilot node of the {joint} joint",
                f"CMSEL,S,{joint.upper()}_IF", "ESLN,S,0", f"REAL,{real}", "TYPE,3", "TSHAP,QUA8",
                "ESURF", f"N,{n},{_f(x)},{_f(y)},{_f(z)}", "TYPE,2", "TSHAP,PILO", f"E,{n}", "ALLSEL,ALL"]
    f, r, p = NODES["front"], NODES["rear"], NODES["pivot"]
    out += [
        "! front spherical joint: lateral and vertical translation fixed (§3.2)",
        f"D,{f},UY,0", f"D,{f},UZ,0",
        "! rear revolute joint: translations and rotation about x fixed, rotation about z by T_z (eq. 3.1)",
        f"D,{r},UX,0", f"D,{r},UY,0", f"D,{r},UZ,0", f"D,{r},ROTX,0",
        "! pivot: loads of the loadcase, spin about y free",
        f"F,{p},MY,0",
    ]
    for real, name in enumerate(couplings, start=4):     # unconstrained, loaded
        x, y, z = points[name]
        n = COUPLING_NODES[name]
        out += [f"! pilot node of the {name.replace('_', ' ')} (drawbar spherical joint, end-face centre)",
                f"CMSEL,S,{name.upper()}_IF", "ESLN,S,0", f"REAL,{real}", "TYPE,3", "TSHAP,QUA8",
                "ESURF", f"N,{n},{_f(x)},{_f(y)},{_f(z)}", "TYPE,2", "TSHAP,PILO", f"E,{n}", "ALLSEL,ALL"]
    return out


def external_lines(table: dict[str, np.ndarray], i: int, beam_mass: float | None) -> tuple[list[str], np.ndarray]:
    """Front-pilot F_x and the external force's equivalent body acceleration Fe / m (thesis frame)."""
    out, extra = [], np.zeros(3)
    if "F_front_x" in table:
        out.append(f"F,{NODES['front']},FX,{_f(table['F_front_x'][i])}")
    for name in table_couplings(table):
        c = name.split("_")[1]
        out += [f"F,{COUPLING_NODES[name]},F{a.upper()},{_f(table[f'Fc_{c}_{a}'][i])}" for a in "xyz"]
    fe = np.array([table.get(f"Fe_{k}", np.zeros(i + 1))[i] for k in "xyz"])
    if np.any(fe != 0):
        note = f"! external force on the beam Fe = ({_f(fe[0])}, {_f(fe[1])}, {_f(fe[2])}) N at the beam CoM"
        if beam_mass:
            extra = fe / beam_mass
            out.append(note + f": in ACEL as Fe / m_beam (m_beam = {_f(beam_mass)} kg)")
        else:
            out.append(note + ": NOT applied (no beam mass given)")
    return out, extra


def loadcase_block(table: dict[str, np.ndarray], i: int, set_name: str, points: dict,
                   beam_mass: float | None = None) -> list[str]:
    """APDL lines of loadcase row ``i`` (thesis frame table)."""
    lc = int(table["id"][i])
    r, p = NODES["rear"], NODES["pivot"]
    cg = points["com"]
    info = [f"{k}={table[k][i]:.6g}" for k in ("config", "t", "s") if np.isfinite(table[k][i])]
    tag = f"{set_name}_LC{lc}"
    ext, a_e = external_lines(table, i, beam_mass)
    return [
        f"! ---- loadcase {lc} ({set_name}{', ' + ', '.join(info) if info else ''})",
        "/PREP7",
        *ext,
        f"F,{r},MZ,{_f(table['T_rear'][i])}",
        f"F,{p},FX,{_f(table['F_x'][i])}",
        f"F,{p},FY,{_f(table['F_y'][i])}",
        f"F,{p},FZ,{_f(table['F_z'][i])}",
        f"F,{p},MX,{_f(table['T_x'][i])}",
        f"F,{p},MZ,{_f(table['T_z'][i])}",
        f"ACEL,{_f(-table['a_x'][i] - a_e[0])},{_f(-table['a_y'][i] - a_e[1])},{_f(-table['a_z'][i] - a_e[2])}",
        f"CGLOC,{_f(cg[0])},{_f(cg[1])},{_f(cg[2])}",
        f"DCGOMG,{_f(-table['alpha_x'][i])},{_f(-table['alpha_y'][i])},{_f(-table['alpha_z'][i])}",
        *([f"CGOMGA,{_f(table['omega_x'][i])},{_f(table['omega_y'][i])},{_f(table['omega_z'][i])}"]
          if "omega_x" in table else []),
        "FINISH", "/SOLU", "ANTYPE,0", "ALLSEL,ALL", "SOLVE", "FINISH", "/POST1", "SET,LAST",
        f"/OUTPUT,{tag}_ReactionF,TXT", "PRRSOL,F", "PRRSOL,M", "/OUT",
        f"/OUTPUT,{tag}_AppliedF,TXT", *(f"FLIST,{n}" for n in NODES.values()),
        *(f"FLIST,{COUPLING_NODES[c]}" for c in table_couplings(table)), "/OUT",
        f"/OUTPUT,{tag}_NodalS,TXT", "PRNSOL,S,PRIN", "/OUT",
        f"/OUTPUT,{tag}_NodalU,TXT", "PRNSOL,U,COMP", "/OUT",
        "FINISH",
    ]


def write_apdl(path: str | Path, table: dict[str, np.ndarray], set_name: str,
               points: dict | None = None, beam_mass: float | None = None) -> Path:
    """Write the APDL command file of a loadcase set given in the THESIS frame (``points['com']``:
    the beam CoM the loadcase accelerations refer to; ``beam_mass`` for the external force)."""
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", set_name):
        raise CoasterError(f"APDL export: set name {set_name!r} must be letters, digits, underscores")
    pts = {**APP_L_POINTS, **COUPLING_POINTS, **(points or {})}
    lines = _preamble(set_name, pts, table_couplings(table))
    for i in range(table["id"].size):
        lines += loadcase_block(table, i, set_name, pts, beam_mass)
    path = Path(path)
    path.write_text("\r\n".join(lines) + "\r\n")     # CRLF like App. L's files
    return path


_LC = re.compile(r"^! ---- loadcase (\d+)")


def parse_apdl(path: str | Path) -> dict[int, dict[str, float]]:
    """Read a command file back: per loadcase the applied values (thesis frame, loadcase signs).

    Checks the structure: every loadcase has one F per pilot load, ACEL, CGLOC, DCGOMG and
    exactly one SOLVE; every /OUTPUT is closed by /OUT. Raises CoasterError otherwise.
    """
    cases: dict[int, dict[str, float]] = {}
    cur: dict[str, float] | None = None
    solves = 0
    open_out = False
    keys = {("F", NODES["rear"], "MZ"): "T_rear", ("F", NODES["pivot"], "FX"): "F_x",
            ("F", NODES["pivot"], "FY"): "F_y", ("F", NODES["pivot"], "FZ"): "F_z",
            ("F", NODES["pivot"], "MX"): "T_x", ("F", NODES["pivot"], "MZ"): "T_z",
            ("F", NODES["front"], "FX"): "F_front_x",
            **{("F", n, f"F{a.upper()}"): f"Fc_{c.split('_')[1]}_{a}" for c, n in COUPLING_NODES.items() for a in "xyz"}}
    text = Path(path).read_text()
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        m = _LC.match(line)
        if m:
            if cur is not None and solves != 1:
                raise CoasterError(f"{path}:{n}: previous loadcase has {solves} SOLVE commands")
            cur, solves = {}, 0
            cases[int(m.group(1))] = cur
            continue
        if not line or line.startswith("!"):
            continue
        parts = [q.strip() for q in line.split(",")]
        cmd = parts[0].upper()
        if cmd == "/OUTPUT":
            if open_out:
                raise CoasterError(f"{path}:{n}: /OUTPUT before the previous one was closed")
            open_out = True
        elif cmd == "/OUT":
            open_out = False
        if cur is None:
            continue
        if cmd == "SOLVE":
            solves += 1
        elif cmd == "F" and len(parts) == 4:
            k = keys.get(("F", int(parts[1]), parts[2].upper()))
            if k is None:
                raise CoasterError(f"{path}:{n}: unexpected load {line!r}")
            cur[k] = float(parts[3])
        elif cmd in ("ACEL", "DCGOMG", "CGLOC"):
            if len(parts) != 4:
                raise CoasterError(f"{path}:{n}: {cmd} needs three values: {line!r}")
            v = [float(q) for q in parts[1:]]
            names = {"ACEL": ("a_x", "a_y", "a_z"), "DCGOMG": ("alpha_x", "alpha_y", "alpha_z"),
                     "CGLOC": ("cg_x", "cg_y", "cg_z")}[cmd]
            sign = 1.0 if cmd == "CGLOC" else -1.0     # ACEL = -a, DCGOMG = -alpha
            cur.update({k: sign * x for k, x in zip(names, v, strict=True)})
    if cur is not None and solves != 1:
        raise CoasterError(f"{path}: last loadcase has {solves} SOLVE commands")
    if open_out:
        raise CoasterError(f"{path}: an /OUTPUT is never closed")
    need = {"T_rear", "F_x", "F_y", "F_z", "T_x", "T_z", "a_x", "a_y", "a_z",
            "alpha_x", "alpha_y", "alpha_z", "cg_x"}
    for lc, v in cases.items():
        if need - set(v):
            raise CoasterError(f"{path}: loadcase {lc} lacks {', '.join(sorted(need - set(v)))}")
    return cases
