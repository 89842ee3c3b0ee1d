"""``coaster-mj fem static`` as a library call: loadcase files -> one model, one solve -> result files.

Thesis §3.3–§3.4: all loadcases of all given files are solved with one assembly and one
factorisation; the summary holds per loadcase σ_max and d_max (Table M.1), per set the maxima
(Table 3.3), the optimized-vs-conventional differences (eq. 3.4) and the reaction check
(Table 3.2) where the files carry simulated reactions.
"""

from __future__ import annotations

import csv
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.fem.beam_model import (
    LOAD_PARAMS,
    BeamModel,
    build_beam_model,
    columns_couplings,
    loads_matrix,
)
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.modal_io import load_load_shapes
from coaster_mj.fem.reactions import applied_loads, model_constraints, reaction_check
from coaster_mj.fem.static import StaticResult, solve_static
from coaster_mj.fem.stress import von_mises
from coaster_mj.fem.summary import (
    LoadcaseMaxima,
    ReactionCheck,
    SetDifference,
    StaticSummary,
    StressSet,
    VtuFiles,
)
from coaster_mj.fem.system import beam_system
from coaster_mj.fem.vtk_io import write_pvd, write_vtu
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.outputs import atomic_output_dir, claim_output_dir
from coaster_mj.loads.loadcase_io import LoadcaseSet, read_loadcases

COMP = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")


def run_static(loadcase_files: list[str | Path], model_file: str | Path = "models/spinning_car.toml",
               mesh_size: float | None = None, variant: str | None = None, solver: str = "auto",
               vtu: bool | str = False, out: str | Path | None = None, model: BeamModel | None = None,
               factorization: Factorization | None = None, load_shapes: str | Path | None = None) -> dict:
    """Solve every loadcase of the files; write ``out`` (summary.json, CSVs, VTU) if given.

    ``vtu``: False; True or "all" (a VTU per loadcase); "governing" (per set the loadcases of
    the largest sigma_vm and the largest displacement, recovered from the kept reduced solution).
    ``model`` (with ``factorization``, of its ``Kff``): the beam of ``model_file``, ``mesh_size``
    and ``variant`` already built by the caller, so it is not assembled and factorised again.
    A train car's loadcases (``Fc_<c>_*`` columns) get the beam with those coupling
    pilots (:func:`sets_couplings`); a given ``model`` must have them.
    ``load_shapes``: a directory holding ``load_shapes.npz`` (the pipeline's transient stage) or
    the file; its K^-1 B is used
    when it belongs to this beam (the same system key), else the beam is factorised here.
    """
    if vtu not in (False, True, "all", "governing"):
        raise CoasterError(f"vtu: '{vtu}' is not one of False, True, 'all', 'governing'")
    if not loadcase_files:
        raise CoasterError("no loadcase file given (--loadcases FILE)")
    if out is not None:   # refuse a location it may not write before any work
        claim_output_dir(out, "fem static", [*loadcase_files, model_file])
    t_start = time.perf_counter()
    sets = [read_loadcases(f) for f in loadcase_files]
    if model is None:
        model = build_beam_model(model_file, mesh_size=mesh_size, variant=variant, couplings=sets_couplings(sets))
    L = np.hstack([loads_matrix(s.columns, model.couplings) for s in sets])
    shapes = None
    if load_shapes is not None and factorization is None:
        shapes = load_load_shapes(load_shapes, beam_system(model).key())
    res = solve_static(model, L, method=solver, keep_fields=vtu in (True, "all"), factorization=factorization,
                       load_shapes=shapes)
    summary = replace(summarize(model, sets, res), wall_s=time.perf_counter() - t_start)
    if out is not None:
        inputs = {str(f): file_hash(f) for f in loadcase_files}
        inputs[str(model_file)] = file_hash(model_file)
        with atomic_output_dir(out, "fem static", [*loadcase_files, model_file]) as tmp:
            write_tables(tmp, model, sets, res)
            if vtu:
                summary = replace(summary, vtu=VtuFiles.from_dict(write_fields(tmp, model, sets, res,
                                                                               governing=vtu == "governing")))
            summary = replace(summary, input_hashes=inputs)
            summary.write(tmp)
    return summary.to_dict()


def sets_couplings(sets: list[LoadcaseSet]) -> tuple[str, ...]:
    """The couplings whose forces any of the loadcase sets carries (() for a single car)."""
    have = {c for s in sets for c in columns_couplings(s.columns)}
    return tuple(c for c in ("front", "rear") if c in have)


def _labels(sets: list[LoadcaseSet]) -> list[tuple[str, int]]:
    out = []
    for k, s in enumerate(sets):
        name = s.set_name or f"set{k + 1}"
        out += [(name, int(i)) for i in s.ids]
    return out


def summarize(model: BeamModel, sets: list[LoadcaseSet], res: StaticResult) -> StaticSummary:
    """summary.json content (keys documented in the README block stage:fem)."""
    nodes = model.mesh.nodes
    labels = _labels(sets)
    per = []
    for k, (name, i) in enumerate(labels):
        per.append(LoadcaseMaxima(
            set=name, id=i, sigma_vm_max_pa=float(res.sigma_vm_max[k]), sigma_vm_node=int(res.sigma_vm_node[k]),
            sigma_vm_xyz_m=nodes[res.sigma_vm_node[k]].tolist(),
            sigma_vm_max_all_pa=float(res.sigma_vm_max_all[k]),
            disp_max_m=float(res.disp_max[k]), disp_node=int(res.disp_node[k]),
            disp_xyz_m=nodes[res.disp_node[k]].tolist(),
            reactions={p: dict(zip(COMP, R[:, k].tolist(), strict=True)) for p, R in res.reactions.items()}))
    by_set: dict[str, StressSet] = {}
    start = 0
    for k, s in enumerate(sets):
        name = s.set_name or f"set{k + 1}"
        sl = slice(start, start + len(s))
        start += len(s)
        checks = set_checks(model, s, res, sl)
        by_set[name] = StressSet(
            n_loadcases=len(s), sigma_vm_max_pa=float(res.sigma_vm_max[sl].max()),
            sigma_vm_mean_pa=float(res.sigma_vm_max[sl].mean()),
            sigma_vm_min_pa=float(res.sigma_vm_max[sl].min()),
            disp_max_m=float(res.disp_max[sl].max()), disp_mean_m=float(res.disp_max[sl].mean()),
            disp_min_m=float(res.disp_max[sl].min()),
            reaction_check={c["reaction"]: ReactionCheck(**{key: c[key] for key in (
                "kind", "min_rpd", "avg_rpd_all", "avg_rpd_gt5", "max_rpd", "n_counted")})
                for c in checks} if checks else None)
    diff = None
    if "conventional" in by_set and "optimized" in by_set:
        c, o = by_set["conventional"], by_set["optimized"]
        diff = SetDifference(       # eq. 3.4; the thesis's figures are the report's (models/thesis_reference.toml)
            sigma_vm_max_pct=100 * (o.sigma_vm_max_pa - c.sigma_vm_max_pa) / c.sigma_vm_max_pa,
            disp_max_pct=100 * (o.disp_max_m - c.disp_max_m) / c.disp_max_m)
    return StaticSummary(
        n_loadcases=len(labels), n_dofs=model.n_dofs, n_nodes=model.mesh.n_nodes,
        n_elements=model.mesh.n_elements, mesh_size_m=model.mesh.size,
        beam_mass_kg=model.beam_mass, beam_com_m=model.center_of_mass.tolist(),
        sigma_vm_max_pa=float(res.sigma_vm_max.max()),
        sigma_vm_max_all_pa=float(res.sigma_vm_max_all.max()),
        stress_exclusion_m=model.stress_exclusion,
        disp_max_m=float(res.disp_max.max()),
        assembly_s=model.timings.get("assembly_s"), factorization_s=res.timings["factorization_s"],
        solve_s=res.timings["solve_s"], postprocess_s=res.timings["postprocess_s"],
        solver=res.timings["solver"], frame="vehicle", sets=by_set, loadcases=per,
        optimized_vs_conventional=diff)


def set_checks(model: BeamModel, s: LoadcaseSet, res: StaticResult, sl: slice) -> list[dict]:
    """Reaction check of one set: every constrained component, the front F_x load, the F_x sum."""
    held, _ = model_constraints(model)
    L = loads_matrix(s.columns, model.couplings) if res.L is None else res.L[:, sl]
    return reaction_check(s.columns, {p: R[:, sl] for p, R in res.reactions.items()}, held,
                          applied_loads(model, L))


def write_tables(out: Path, model: BeamModel, sets: list[LoadcaseSet], res: StaticResult) -> None:
    """results.csv (per loadcase maxima and reactions) and reaction_check.csv (eq. 3.2 per loadcase)."""
    labels = _labels(sets)
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        rcols = [f"R_{p}_{c}" for p in res.reactions for c in COMP]
        w.writerow(["set", "id", "sigma_vm_max_pa", "sigma_vm_node", "sigma_vm_max_all_pa", "disp_max_m",
                    "disp_node", *rcols])
        for k, (name, i) in enumerate(labels):
            r = [f"{res.reactions[p][j, k]:.6g}" for p in res.reactions for j in range(6)]
            w.writerow([name, i, f"{res.sigma_vm_max[k]:.6g}", res.sigma_vm_node[k],
                        f"{res.sigma_vm_max_all[k]:.6g}", f"{res.disp_max[k]:.6g}", res.disp_node[k], *r])
    rows = []
    start = 0
    for k, s in enumerate(sets):
        sl = slice(start, start + len(s))
        start += len(s)
        for c in set_checks(model, s, res, sl):
            for n, i in enumerate(s.ids):
                rows.append([s.set_name or f"set{k + 1}", int(i), c["reaction"], f"{c['S'][n]:.6g}",
                             f"{c['A'][n]:.6g}", f"{100 * c['rpd'][n]:.3f}", int(c["counted"][n])])
    if rows:
        with open(out / "reaction_check.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["set", "id", "reaction", "S", "A", "rpd_pct", "counted_eq_3_3"])
            w.writerows(rows)
        (out / "reaction_check.md").write_text(reaction_table(model, sets, res))


def reaction_table(model: BeamModel, sets: list[LoadcaseSet], res: StaticResult) -> str:
    """Markdown table like thesis Table 3.2 (RPD of eq. 3.2; average (> 5) per eq. 3.3), vehicle
    frame: every component the FE constrains, the front F_x (applied: the pilot is free in x) and
    the F_x sum (the thesis's figures beside them are the report's: its static section)."""
    lines = []
    start = 0
    for k, s in enumerate(sets):
        sl = slice(start, start + len(s))
        start += len(s)
        checks = set_checks(model, s, res, sl)
        if not checks:
            continue
        lines += [f"### {s.set_name or f'set{k + 1}'}: FE (A) vs the loadcase file's joint loads (S)", "",
                  "| reaction (vehicle frame) | kind | minimum RPD | average RPD (all) | average RPD (> 5) | "
                  "maximum RPD |",
                  "|---|---|---|---|---|---|"]
        for c in checks:
            avg5 = "–" if c["avg_rpd_gt5"] is None else f"{100 * c['avg_rpd_gt5']:.2f} %"
            kind = {"applied": "applied at the pilot (= S)", "sum": "front load + rear reaction"}.get(c["kind"],
                                                                                                    "reaction")
            lines.append(f"| {c['reaction']} | {kind} | {100 * c['min_rpd']:.2f} % | {100 * c['avg_rpd_all']:.2f} % | "
                         f"{avg5} | {100 * c['max_rpd']:.2f} % |")
        lines.append("")
    return "\n".join(lines)


def governing_loadcases(sets: list[LoadcaseSet], res: StaticResult) -> dict[int, list[str]]:
    """Column -> reasons ("sigma", "disp"): per set the loadcase of the largest sigma_vm (outside
    the singular zones, as Table 3.3) and the one of the largest displacement."""
    out: dict[int, list[str]] = {}
    start = 0
    for s in sets:
        sl = np.arange(start, start + len(s))
        start += len(s)
        out.setdefault(int(sl[np.argmax(res.sigma_vm_max[sl])]), []).append("sigma")
        out.setdefault(int(sl[np.argmax(res.disp_max[sl])]), []).append("disp")
    return dict(sorted(out.items()))


def write_fields(out: Path, model: BeamModel, sets: list[LoadcaseSet], res: StaticResult,
                 governing: bool = False) -> dict:
    """VTU of every loadcase (or of the governing ones) and ``vtu/static.pvd`` stepping through
    them in order: displacement_m, displacement_magnitude_m, von_mises_pa at the nodes; field
    data loadcase_set_index (order of the files given), loadcase_id, the loadcase's maxima and
    governs_sigma / governs_disp. Returns what was written (for the summary)."""
    d = out / "vtu"
    d.mkdir()
    n = model.mesh.n_nodes
    labels = _labels(sets)
    set_index = {name: k for k, name in enumerate(dict.fromkeys(name for name, _ in labels))}
    cols = governing_loadcases(sets, res) if governing else {k: [] for k in range(len(labels))}
    datasets = []
    for step, (k, why) in enumerate(cols.items()):
        name, i = labels[k]
        if res.U is not None:
            U, vm = res.U[:, k], res.vm[:, k]
        else:   # recovered from the reduced solution, as solve_static post-processes it
            U = model.T @ res.Q[:, k]
            vm = von_mises(model.nodal_stress(U[:, None]))[:, 0]
        u = U.reshape(n, 3)
        f = f"{name}_{i:03d}.vtu"
        write_vtu(d / f, model.mesh.nodes, [("hexahedron20", model.mesh.elements)],
                  {"displacement_m": u, "displacement_magnitude_m": np.linalg.norm(u, axis=1), "von_mises_pa": vm},
                  {"loadcase_set_index": set_index[name], "loadcase_id": i,
                   "sigma_vm_max_pa": float(res.sigma_vm_max[k]), "disp_max_m": float(res.disp_max[k]),
                   "governs_sigma": int("sigma" in why), "governs_disp": int("disp" in why)})
        datasets.append({"file": f, "timestep": step, "group": name, "part": 0,
                         "name": f"{name} loadcase {i}" + (f" (largest {', '.join(why)})" if why else "")})
    write_pvd(d / "static.pvd", datasets)
    return {"collection": "vtu/static.pvd", "which": "governing" if governing else "all",
            "sets": list(set_index), "files": [x["file"] for x in datasets]}


__all__ = ["LOAD_PARAMS", "run_static", "sets_couplings", "summarize"]
