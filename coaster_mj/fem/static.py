"""Static analysis of many loadcases: one factorisation, all right-hand sides at once (thesis §3.4).

Per loadcase: maximum nodal (element-averaged) von Mises stress and its node, maximum nodal
displacement magnitude and its node, pilot reactions (thesis Table M.1, K.4–K.6). The stress
maximum is reported twice: over every node, and outside the singular zones (nodes farther than
``stress_exclusion`` from a rigid interface patch or a sharp re-entrant plate junction), where
the idealisation (rigid patches, sharp corners: stresses that grow without bound under mesh
refinement) does not act — the converged, mesh-independent figure (python -m scripts.studies.mesh_convergence). A residual
check after the solve turns a singular stiffness into a clear error instead of garbage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.fem.beam_model import BeamModel
from coaster_mj.fem.factor import SINGULAR_MSG, Factorization
from coaster_mj.fem.stress import von_mises


@dataclass
class StaticResult:
    """Results of the static solve of m loadcases (arrays over loadcases)."""

    sigma_vm_max: np.ndarray        # (m,) [Pa] outside the coupling zones (model.stress_mask)
    sigma_vm_node: np.ndarray       # (m,) node id of the maximum
    sigma_vm_max_all: np.ndarray    # (m,) [Pa] over every node, rigid-patch edges included
    sigma_vm_node_all: np.ndarray   # (m,)
    disp_max: np.ndarray            # (m,) [m]
    disp_node: np.ndarray           # (m,)
    reactions: dict[str, np.ndarray]  # pilot -> (6, m): Fx, Fy, Fz, Tx, Ty, Tz on the beam
    Q: np.ndarray                   # (n_q, m) reduced solution
    timings: dict = field(default_factory=dict)
    U: np.ndarray | None = None     # (3n, m) if kept
    vm: np.ndarray | None = None    # (n_nodes, m) if kept
    L: np.ndarray | None = None     # (n_params, m) the load parameters solved for


def solve_static(model: BeamModel, L: np.ndarray, method: str = "auto", keep_fields: bool = False,
                 factorization: Factorization | None = None, chunk: int = 8,
                 load_shapes: np.ndarray | None = None) -> StaticResult:
    """Solve K q = B L for every column of L (13, m) and post-process each loadcase.

    ``load_shapes``: K^-1 B of this model where the caller has it (the modal stage's,
    ``coaster_mj.fem.modal_io``): q = (K^-1 B) L, checked by the same residual, no factorisation."""
    L = np.atleast_2d(np.asarray(L, float))
    if L.shape[0] != model.B.shape[1]:
        raise CoasterError(f"load matrix has {L.shape[0]} rows, expected {model.B.shape[1]} "
                           f"({', '.join(model.load_names[26:]) or 'no'} coupling force parameters: "
                           "loads_matrix(columns, model.couplings))")
    if not np.all(np.isfinite(L)):
        raise CoasterError("loadcase values contain NaN or infinity")
    m = L.shape[1]
    t0 = time.perf_counter()
    fac = None if load_shapes is not None else factorization or Factorization(model.Kff, method)
    t1 = time.perf_counter()
    F = model.Bf @ L
    qf = load_shapes @ L if fac is None else fac.solve(F).reshape(F.shape)
    t2 = time.perf_counter()
    Kff = model.Kff
    res = np.linalg.norm(Kff @ qf - F, axis=0)
    scale = np.maximum(np.linalg.norm(F, axis=0), 1e-300)
    if not np.all(np.isfinite(qf)) or np.any(res > 1e-6 * scale):
        raise CoasterError(f"{SINGULAR_MSG} (relative residual {float(np.nanmax(res / scale)):.2e})")
    Q = np.zeros((model.T.shape[1], m))
    Q[model.free] = qf
    out = {k: np.zeros(m, int if k.endswith("node") else float)
           for k in ("vm_max", "vm_node", "vm_all", "vm_all_node", "d_max", "d_node")}
    mask = model.stress_mask
    idx = np.nonzero(mask)[0]
    U_all = np.zeros((model.T.shape[0], m)) if keep_fields else None
    vm_all = np.zeros((model.mesh.n_nodes, m)) if keep_fields else None
    for s in range(0, m, chunk):
        U = model.T @ Q[:, s:s + chunk]
        d = np.linalg.norm(U.reshape(model.mesh.n_nodes, 3, -1), axis=1)
        vm = von_mises(model.nodal_stress(U))
        out["d_node"][s:s + chunk] = np.argmax(d, axis=0)
        out["d_max"][s:s + chunk] = d.max(axis=0)
        out["vm_all_node"][s:s + chunk] = np.argmax(vm, axis=0)
        out["vm_all"][s:s + chunk] = vm.max(axis=0)
        out["vm_node"][s:s + chunk] = idx[np.argmax(vm[idx], axis=0)]
        out["vm_max"][s:s + chunk] = vm[idx].max(axis=0)
        if keep_fields:
            U_all[:, s:s + chunk] = U
            vm_all[:, s:s + chunk] = vm
    t3 = time.perf_counter()
    timings = {"factorization_s": t1 - t0, "solve_s": t2 - t1, "postprocess_s": t3 - t2,
               "solver": "load shapes" if fac is None else fac.method}
    return StaticResult(sigma_vm_max=out["vm_max"], sigma_vm_node=out["vm_node"],
                        sigma_vm_max_all=out["vm_all"], sigma_vm_node_all=out["vm_all_node"], disp_max=out["d_max"],
                        disp_node=out["d_node"], reactions=model.reactions(Q, L), Q=Q, timings=timings,
                        U=U_all, vm=vm_all, L=L)
