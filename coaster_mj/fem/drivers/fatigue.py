"""``coaster-mj fem fatigue`` as a library call: fatigue of the beam's hot spot (thesis §5: recommended,
not made in the thesis; EN 1993-1-9, ASTM E1049 rainflow, Palmgren-Miner).

Reads the transient stage's per-step hot-spot stress streams (``config_N/steps_<method>.parquet``).
Given the ride results as well, it adds the fatigue margins (utilisation, reserve
factor, damage with and without the cut-off at the transient's hot spot and at the node of the
largest quasi-static range, on the sampled and on the native steps).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from coaster_mj.contract import config_key, config_number
from coaster_mj.errors import CoasterError
from coaster_mj.fem import fatigue as fat
from coaster_mj.fem import fatigue_margin as fm
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.history import LoadHistory, histories_couplings, read_histories
from coaster_mj.fem.stress_field import STRESS_BASIS_FILE, StressBasis, beam_identity, read_stress_basis
from coaster_mj.fem.summary import FatigueConfig, FatigueMargin, FatigueSummary, TransientSummary
from coaster_mj.fem.system import DEFAULT_VEHICLE, STRESS_COMPONENTS, DynamicSystem, build_system
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.outputs import atomic_output_dir, claim_output_dir


@dataclass(frozen=True)
class StaticStress:
    """The beam's quasi-static stress per load parameter (K^-1 B, the transient's static shapes)
    at the nodes the margins search: ``stress`` (6 m, nb) rows node-major, ``nodes`` (m,) their
    mesh node numbers, ``points`` (m, 3) [m], ``mask`` the rows searched (None: all)."""

    stress: np.ndarray
    nodes: np.ndarray
    points: np.ndarray
    mask: np.ndarray | None = None

    def row(self, node: int) -> int:
        hit = np.nonzero(self.nodes == int(node))[0]
        if hit.size == 0:
            raise CoasterError(f"fatigue margins: node {node} is not a node of the beam's stress basis")
        return int(hit[0])

    @classmethod
    def of_system(cls, system: DynamicSystem) -> StaticStress:
        """Solved: one factorisation of K, one multi-right-hand-side solve."""
        stress = system.stress(Factorization(system.K).solve(np.asarray(system.loads, float)))
        return cls(stress, np.arange(system.n_nodes), np.asarray(system.points, float),
                   None if system.stress_mask is None else np.asarray(system.stress_mask, bool))

    @classmethod
    def of_basis(cls, basis: StressBasis, n_loads: int) -> StaticStress:
        """Read: the transient's stress basis at the nodes of its stress mask (its first rows)."""
        S = np.asarray(basis.basis[:basis.n_max, :, :n_loads], float)
        return cls(S.reshape(-1, n_loads), np.asarray(basis.nodes[:basis.n_max]),
                   np.asarray(basis.node_points[:basis.n_max], float))


class MarginContext:
    """What the margins of every configuration share: the beam's quasi-static stress per load
    parameter and the transient's sampling (dt, rear torque). The stresses are the transient
    stage's stress basis where it holds them for the same beam (no factorisation here), else
    the beam is built and solved (:meth:`StaticStress.of_system`)."""

    def __init__(self, transient_dir: Path, ride_dir, vpath: Path, mesh_size, variant, check_vehicle: bool,
                 curve, fdef: dict):
        tsum = TransientSummary.read(transient_dir)
        self.dt, self.rear_torque = tsum.dt, tsum.rear_torque
        self.ride_dir, self.vpath, self.check_vehicle = Path(ride_dir), vpath, check_vehicle
        self.curve, self.fdef = curve, fdef
        self.histories = {h.config: h for h in read_histories(ride_dir, self.dt, vpath, self.rear_torque,
                                                              check_vehicle)}
        n_loads = {np.asarray(h.q).shape[1] for h in self.histories.values()}
        basis_file = Path(transient_dir) / STRESS_BASIS_FILE
        basis = read_stress_basis(basis_file) if basis_file.is_file() else None
        couplings = histories_couplings(list(self.histories.values()))
        same_beam = (basis is not None and basis.nodes is not None and n_loads == {basis.n_loads}
                     and basis.beam == beam_identity(vpath, mesh_size, variant, couplings))
        if same_beam:
            self.static = StaticStress.of_basis(basis, basis.n_loads)
            self.source = f"the transient's stress basis ({STRESS_BASIS_FILE})"
        else:
            _, system = build_system(vpath, mesh_size, variant, couplings=couplings)
            self.static = StaticStress.of_system(system)
            self.source = "solved (K^-1 B)"

    def margin(self, config: int, hotspot_node: int, hotspot_stress: np.ndarray) -> FatigueMargin:
        if config not in self.histories:
            raise CoasterError(f"{self.ride_dir}: no configuration {config} in the ride results "
                               "the transient ran on")
        return fatigue_margin(self.static, self.histories[config], hotspot_node,
                              hotspot_stress, self.curve, self.fdef, self.ride_dir, self.vpath,
                              self.rear_torque, self.check_vehicle)

    def welds(self, config: int, welds, curves, rpy: float, duty, ride_s) -> dict[str, dict]:
        """EN 1993-1-9 at each weld of the vehicle file: the quasi-static stress tensor history,
        on the transient's steps, of the nearest node the stresses are known at (every mesh node
        when solved here; the stress mask's nodes when read from the transient's basis, which
        leaves out only the rigid coupling zones) (fem.fatigue.assess_weld)."""
        st = self.static
        S = st.stress.reshape(-1, 6, st.stress.shape[1])
        Y = np.asarray(self.histories[config].q, float).T
        out = {}
        for w in welds:
            row = int(np.argmin(np.linalg.norm(st.points - np.asarray(w.point_m), axis=1)))
            res = fat.assess_weld((S[row] @ Y).T, w, curves, rpy, duty, ride_s).summary()
            out[w.name] = {**res, "node": int(st.nodes[row]), "node_point_m": st.points[row].tolist()}
        return out

    def inputs(self) -> dict[str, str]:
        out = {self.vpath.name: file_hash(self.vpath)}
        out.update({f"ride_config_{c}": file_hash(h.source) for c, h in self.histories.items()})
        return out


def run_fatigue(transient_dir: str | Path, out: str | Path, method: str = "full",
                measure: str | None = None, curve_name: str | None = None, fatigue_file=None,
                rides_per_year: float | None = None, ride_dir=None, vehicle=None,
                mesh_size: float | None = None, variant: str | None = None, check_vehicle: bool = True) -> dict:
    """``coaster-mj fem fatigue``: rainflow + Miner of each configuration's hot-spot history.

    With ``ride_dir`` (the ride results the transient ran on) also the fatigue margins of each
    configuration (``configurations.config_N.fatigue_margin``, :func:`fatigue_margin`): the beam of ``vehicle``
    (``mesh_size``, ``variant``) is built for its quasi-static stresses, on the transient's
    sampling step and rear-torque choice (read from its summary.json).
    """
    fdef = fat.fatigue_defaults(fatigue_file)        # the S-N file refused before any work
    curve = fat.load_sn_curve(fatigue_file, curve_name)
    tdir = Path(transient_dir)
    vpath = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    inputs = [tdir, *([fatigue_file] if fatigue_file else []), *([ride_dir, vpath] if ride_dir else [])]
    claim_output_dir(out, "fem fatigue", inputs)   # before any work
    files = sorted(tdir.glob(f"config_*/steps_{method}.parquet"))
    if not files:
        raise CoasterError(f"{tdir}: no config_N/steps_{method}.parquet (run 'coaster-mj fem transient' "
                           f"with --method {method.split('-')[0]} first)")
    measure = measure or fdef.get("stress_measure", "principal")
    duty = fat.Duty.from_defaults(fdef)
    _, all_curves = fat.load_fatigue_file(fatigue_file)
    welds = fat.load_welds(vpath, all_curves) if ride_dir is not None else []
    rpy = float(rides_per_year if rides_per_year is not None else fdef.get("rides_per_year", 0.0))
    if rpy < 0:
        raise CoasterError(f"--rides-per-year must be >= 0 (got {rpy})")
    margins = MarginContext(tdir, ride_dir, vpath, mesh_size, variant, check_vehicle, curve, fdef) \
        if ride_dir is not None else None
    results = {}
    with atomic_output_dir(out, "fem fatigue", inputs) as tmp:
        for f in files:
            tab = pq.read_table(f)
            cfg = f.parent.name.split("_")[-1]
            missing = [f"hotspot_s{c}" for c in STRESS_COMPONENTS if f"hotspot_s{c}" not in tab.column_names]
            if missing:
                raise CoasterError(f"{f}: missing column(s) {', '.join(missing)}")
            s = np.column_stack([tab.column(f"hotspot_s{c}").to_numpy() for c in STRESS_COMPONENTS])
            t = tab.column("t").to_numpy() if "t" in tab.column_names else None
            ride_s = None if t is None or t.size < 2 else float(t[-1] - t[0] + (t[1] - t[0]))
            r = fat.assess(s, curve, rpy, measure, duty, ride_s)
            np.savetxt(tmp / f"cycles_config_{cfg}.csv", r.cycles, delimiter=",",
                       header="range_pa,mean_pa,count", comments="")
            md = tab.schema.metadata or {}
            node = int(md.get(b"hotspot_node", b"-1"))
            results[config_key(cfg)] = FatigueConfig(
                **r.summary(), hotspot_node=node,
                fatigue_margin=None if margins is None else margins.margin(int(cfg), node, s),
                welds=None if not welds else margins.welds(int(cfg), welds, all_curves, rpy, duty, ride_s))
        worst = max(results, key=lambda c: results[c].damage_per_cycle)
        hashes = {config_key(f.parent.name.split('_')[-1]): file_hash(f) for f in files}
        if margins is not None:
            hashes.update(margins.inputs())
        summary = FatigueSummary(
            method=method, curve=curve.name, curve_source=curve.source,
            gamma_Ff=curve.gamma_Ff, gamma_Mf=curve.gamma_Mf,
            delta_sigma_C_pa=curve.delta_sigma_C, delta_sigma_D_pa=curve.delta_sigma_D,
            delta_sigma_L_pa=curve.delta_sigma_L, stress_measure=measure, rides_per_year=rpy,
            damage_per_cycle={c: r.damage_per_cycle for c, r in results.items()},
            worst_config=config_number(worst),
            damage_per_year_worst=results[worst].damage_per_year,
            damage_design_life_worst=results[worst].damage_design_life, design_life_h=duty.design_life_h,
            cycles_to_failure_worst=results[worst].cycles_to_failure,
            configurations=results, input_hashes=hashes)
        summary.write(tmp)
    return summary.to_dict()


def fatigue_margin(static: StaticStress, h: LoadHistory, hotspot_node: int,
                   hotspot_stress: np.ndarray, curve, fdef: dict, run_dir, vpath, rear_torque: str,
                   check_vehicle: bool) -> FatigueMargin:
    """EN 1993-1-9 margins (coaster_mj.fem.fatigue_margin): utilisation, reserve factor and damage
    with and without the cut-off, at the transient's peak-stress hot spot (its node and stress
    history ``hotspot_stress`` (n, 6) from the transient's step stream) and at the node of the
    largest quasi-static range, on this history's steps and on the ride's native steps."""
    measure = fdef.get("stress_measure", "principal")
    rpy = float(fdef.get("rides_per_year", 0.0))
    Y = np.asarray(h.q, float).T
    row, rng, peak_row = fm.range_hotspot(static.stress, Y, static.mask, measure)
    node = int(static.nodes[row])
    S = static.stress.reshape(-1, 6, static.stress.shape[1])
    native = read_histories(run_dir, "native", vpath, rear_torque, check_vehicle, [h.config])[0]
    Yn = np.asarray(native.q, float).T
    hot = static.row(hotspot_node)
    out = {"stress_measure": measure, "curve": curve.name, "gamma_Ff": curve.gamma_Ff, "gamma_Mf": curve.gamma_Mf,
           "range_hotspot_node": node, "range_hotspot_point_m": static.points[row].tolist(),
           "peak_stress_node_quasi_static": int(static.nodes[peak_row]), "transient_hotspot_node": int(hotspot_node),
           "dt_s": h.dt, "native_dt_s": native.dt,
           "transient_hotspot": fm.assess_history(hotspot_stress, curve, rpy, measure),
           "range_hotspot": fm.assess_history((S[row] @ Y).T, curve, rpy, measure),
           "range_hotspot_native": fm.assess_history((S[row] @ Yn).T, curve, rpy, measure),
           "transient_hotspot_native_quasi_static":
               fm.assess_history((S[hot] @ Yn).T, curve, rpy, measure)}
    out["governing"] = fm.governing(out)
    return FatigueMargin.from_dict(out, f"fatigue margin, configuration {h.config}")
