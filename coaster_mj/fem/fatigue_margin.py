"""How far the chassis beam is from fatigue failure (EN 1993-1-9:2005 §7-8).

A damage of zero under the code's cut-off says nothing about the margin. Per stress history
this module reports, with the design range ``ds = gamma_Ff * gamma_Mf * range`` (§3, §8):

- ``utilisation_D = ds_max / dsD`` and ``utilisation_L = ds_max / dsL``: the largest design
  range against the constant-amplitude fatigue limit (5e6 cycles) and the cut-off (1e8); below
  1 every cycle is harmless under §8(4) (all ranges below dsD) or Fig. 7.1 (below dsL);
- ``reserve_factor = dsD / ds_max``: the factor on every stress of the history that would bring
  its largest range to the constant-amplitude limit, where the code starts counting damage;
- the Miner damage with the code's rules (``damage_code``: constant-amplitude limit and cut-off)
  and without them (``damage_uncut``: slope m1 above dsD, m2 below it without any cut-off, as an
  indicator of how much damage the curve's extrapolation would give);
- the hot spot: the node of the largest damage-relevant range (the rainflow range of a repeating
  history is at most max − min of the signed stress, reached by its largest cycle), chosen over
  the quasi-static stress history (static stress shapes times the load parameters: the beam's
  first mode lies two orders above the load frequencies, thesis §3.5-§3.6), besides the node of
  the peak stress the transient analysis follows.

Both the 0.25 s samples of the thesis (§3.1) and the ride's native 0.01 s history are assessed
(thesis §5 recommends "a shorter sample time"): the finer history sees ranges the coarse misses.
"""

from __future__ import annotations

import numpy as np

from coaster_mj.contract import config_key
from coaster_mj.fem import fatigue as fat
from coaster_mj.fem.beam_model import BeamModel
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.fatigue import SNCurve, miner_damage, rainflow, stress_measure
from coaster_mj.fem.history import check_system, histories_couplings, read_histories
from coaster_mj.fem.summary import QuasiStaticFatigue, QuasiStaticMargin
from coaster_mj.fem.system import DynamicSystem, build_system

BLOCK = 256
RANGE_BATCH = 64    # nodes whose principal-stress histories are evaluated at once (64 x 583 steps x 3 x 3)


def uncut_cycles_to_failure(ranges: np.ndarray, curve: SNCurve) -> np.ndarray:
    """Endurance on the full curve: m1 above dsD, m2 below it, no cut-off (inf only at 0)."""
    ds = curve.design_range(ranges)
    n = np.full(ds.shape, np.inf)
    hi = ds >= curve.delta_sigma_D
    lo = (~hi) & (ds > 0.0)
    n[hi] = curve.N_C * (curve.delta_sigma_C / ds[hi]) ** curve.m1
    n[lo] = curve.N_D * (curve.delta_sigma_D / ds[lo]) ** curve.m2
    return n


def margins(cycles: np.ndarray, curve: SNCurve) -> dict:
    """Utilisations, reserve factor and damage with and without the cut-off of rainflow cycles."""
    cycles = np.asarray(cycles, float).reshape(-1, 3)
    r_max = float(cycles[:, 0].max()) if cycles.size else 0.0
    ds = float(curve.design_range(np.array([r_max]))[0])
    d_uncut = float(np.sum(cycles[:, 2] / uncut_cycles_to_failure(cycles[:, 0], curve))) if cycles.size else 0.0
    dsL = curve.delta_sigma_L
    return {"max_range_pa": r_max, "design_range_max_pa": ds,
            "delta_sigma_D_pa": curve.delta_sigma_D, "delta_sigma_L_pa": dsL,
            "utilisation_D": ds / curve.delta_sigma_D,
            "utilisation_L": ds / dsL if dsL > 0 else None,
            "reserve_factor": curve.delta_sigma_D / ds if ds > 0 else None,
            "damage_code": miner_damage(cycles, curve), "damage_uncut": d_uncut,
            "n_cycles": float(cycles[:, 2].sum()) if cycles.size else 0.0}


def assess_history(stress: np.ndarray, curve: SNCurve, rides_per_year: float,
                   measure: str = "principal") -> dict:
    """``margins`` of one ride cycle's (n, 6) tensor history, counted as a repeating history."""
    s = np.asarray(stress, float)
    scalar = s if s.ndim == 1 else stress_measure(s, measure)
    out = margins(rainflow(scalar, repeating=True), curve)
    out["damage_uncut_per_year"] = out["damage_uncut"] * rides_per_year
    out["rides_to_failure_uncut"] = 1.0 / out["damage_uncut"] if out["damage_uncut"] > 0 else None
    return out


def _vm(t: np.ndarray) -> np.ndarray:
    """Von Mises of (..., 6, ns) tensors (xx, yy, zz, xy, yz, zx)."""
    xx, yy, zz, xy, yz, zx = (t[..., k, :] for k in range(6))
    return np.sqrt(0.5 * ((xx - yy) ** 2 + (yy - zz) ** 2 + (zz - xx) ** 2) + 3.0 * (xy ** 2 + yz ** 2 + zx ** 2))


PRINCIPAL_MEASURES = ("principal", "max_principal")   # measures that are principal stresses


def principal_range_bound(T: np.ndarray) -> np.ndarray:
    """Upper bound of the range of any principal stress over a history, per node.

    ``T``: (k, 6, ns) tensors (xx, yy, zz, xy, yz, zx). Gershgorin's circle theorem puts every
    eigenvalue of a symmetric 3x3 tensor in [min_i (s_ii - R_i), max_i (s_ii + R_i)], R_i the
    row's off-diagonal absolute sum, so max_t p3 - min_t p1 is at most the spread of those.
    """
    xx, yy, zz = T[:, 0], T[:, 1], T[:, 2]
    a_xy, a_yz, a_zx = np.abs(T[:, 3]), np.abs(T[:, 4]), np.abs(T[:, 5])
    r = np.stack([a_xy + a_zx, a_xy + a_yz, a_yz + a_zx])
    d = np.stack([xx, yy, zz])
    return (d + r).max(axis=0).max(axis=1) - (d - r).min(axis=0).min(axis=1)


def range_hotspot(stress_shapes: np.ndarray, Y: np.ndarray, mask: np.ndarray | None = None,
                  measure: str = "principal") -> tuple[int, float, int]:
    """Node of the largest range (max − min) of the signed stress over the history.

    ``stress_shapes``: (6 n, r) nodal stress per load parameter; ``Y``: (r, ns) the history.
    Cheap bound first: a node's range is at most twice its peak von Mises, so only nodes whose
    2 max VM reaches the range of the peak-VM node are evaluated with principal stresses.
    Returns (node, range [Pa], peak-von-Mises node).
    """
    n = stress_shapes.shape[0] // 6
    S = stress_shapes.reshape(n, 6, -1)
    keep = np.arange(n) if mask is None else np.nonzero(np.asarray(mask, bool))[0]
    peak = np.zeros(keep.size)
    for s in range(0, keep.size, 4096):
        idx = keep[s:s + 4096]
        for b in range(0, Y.shape[1], BLOCK):
            peak[s:s + 4096] = np.maximum(peak[s:s + 4096], _vm(S[idx] @ Y[:, b:b + BLOCK]).max(axis=1))
    order = np.argsort(peak)[::-1]

    def tensors(ks: np.ndarray) -> np.ndarray:
        return np.matmul(S[keep[ks]], Y)                            # (k, 6, ns)

    def ranges(T: np.ndarray) -> np.ndarray:
        h = stress_measure(T.transpose(0, 2, 1).reshape(-1, 6), measure).reshape(T.shape[0], -1)
        return h.max(axis=1) - h.min(axis=1)

    best_k, best = int(order[0]), float(ranges(tensors(order[:1]))[0])
    peak_node = int(keep[order[0]])
    # the nodes in falling peak order, a batch at a time, until no later node can have a
    # larger range (range <= 2 peak von Mises); the first of equal ranges wins, as one by one.
    # Within that, a node whose Gershgorin bound of its principal-stress range cannot exceed
    # the best range so far is not evaluated (it could not replace it): the same node as
    # evaluating every one, for a fraction of the eigenvalue problems.
    for s in range(1, order.size, RANGE_BATCH):
        ks = order[s:s + RANGE_BATCH]
        ks = ks[2.0 * peak[ks] >= best]
        if ks.size == 0:
            break
        T = tensors(ks)
        if measure in PRINCIPAL_MEASURES:
            live = principal_range_bound(T) * (1.0 + 1e-9) > best
            ks, T = ks[live], T[live]
            if ks.size == 0:
                continue
        r = ranges(T)
        j = int(np.argmax(r))
        if r[j] > best:
            best_k, best = int(ks[j]), float(r[j])
    return int(keep[best_k]), best, peak_node


def quasi_static_fatigue(run_dir, vehicle=None, mesh_size: float | None = None, variant: str | None = None,
                         dt: float = 0.25, fatigue_file=None, configs: list[int] | None = None,
                         built: tuple[BeamModel, DynamicSystem] | None = None,
                         factor: Factorization | None = None,
                         load_shapes: np.ndarray | None = None) -> QuasiStaticFatigue:
    """Fatigue margins of a beam (e.g. a variant) on a ride's loads, quasi-statically.

    Per configuration: the node of the largest range on the ``dt`` history, its margins on that
    history and on the native one. Used for the calibrated beam beside the default's transient.
    ``built`` (with ``factor``, of its system's K, or ``load_shapes``, its K^-1 B): the
    ``build_system`` of ``vehicle``, ``mesh_size`` and ``variant`` the caller already has.
    """
    histories = read_histories(run_dir, dt, vehicle, configs=configs)
    model, system = built if built is not None else build_system(vehicle, mesh_size, variant,
                                                                 couplings=histories_couplings(histories))
    check_system(system, histories)
    curve = fat.load_sn_curve(fatigue_file)
    fdef = fat.fatigue_defaults(fatigue_file)
    measure = fdef.get("stress_measure", "principal")
    rpy = float(fdef.get("rides_per_year", 0.0))
    if load_shapes is not None and built is not None:
        Q = load_shapes                        # K^-1 B of this system, solved by another stage
    else:
        factor = factor if built is not None and factor is not None else Factorization(system.K)
        Q = factor.solve(np.asarray(system.loads, float))
    stress = system.stress(Q)
    S = stress.reshape(-1, 6, stress.shape[1])
    out = {}
    natives = {h.config: h for h in read_histories(run_dir, "native", vehicle, configs=configs)}
    for h in histories:
        Y = np.asarray(h.q, float).T
        node, rng, peak = range_hotspot(stress, Y, system.stress_mask, measure)
        nat = natives[h.config]
        res = {"range_hotspot_node": node, "range_hotspot_point_m": system.points[node].tolist(),
               "peak_stress_node": peak, "dt_s": h.dt, "native_dt_s": nat.dt,
               "range_hotspot": assess_history((S[node] @ Y).T, curve, rpy, measure),
               "range_hotspot_native": assess_history((S[node] @ np.asarray(nat.q, float).T).T, curve, rpy,
                                                      measure)}
        res["governing"] = governing(res)
        out[config_key(h.config)] = QuasiStaticMargin.from_dict(res, f"configuration {h.config}")
    return QuasiStaticFatigue(curve=curve.name, gamma_Ff=curve.gamma_Ff, gamma_Mf=curve.gamma_Mf,
                              stress_measure=measure, beam_mass_kg=model.beam_mass, configurations=out)


def governing(res: dict) -> dict:
    """The margins of the history (sampled or native step) of the larger utilisation_D."""
    worst = max(("range_hotspot", "range_hotspot_native"), key=lambda k: res[k]["utilisation_D"])
    out = {k: res[worst][k] for k in ("utilisation_D", "utilisation_L", "reserve_factor", "damage_code",
                                      "damage_uncut")}
    out["history"] = worst
    return out
