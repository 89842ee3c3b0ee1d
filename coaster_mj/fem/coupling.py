"""Rigid pilot-node coupling by DOF elimination (thesis §3.2: TARGE170 pilot + CONTA174 bonded, rigid).

Each interface node s of a pilot p moves with the pilot as a rigid body (small rotations):

    u_s = u_p + theta_p x (x_s - x_p)

so the full displacement vector is ``u = T q`` where ``q`` holds the displacements of the
uncoupled nodes followed by the 6 DOFs (ux, uy, uz, rx, ry, rz) of every pilot. The reduced
stiffness ``T^T K T`` is exact for this multipoint constraint (Ansys KEYOPT(4)=2 rigid surface;
CalculiX *EQUATION with a rotation node). Pilot DOF j of pilot k is ``q[n_free_nodes*3 + 6k + j]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from coaster_mj.errors import CoasterError
from coaster_mj.fem.beam import PILOT_DOFS


@dataclass(frozen=True)
class Pilot:
    """A pilot node: position, the mesh nodes it drives, its fixed DOFs, its 6 indices in q."""

    name: str
    point: np.ndarray
    nodes: np.ndarray
    fixed: tuple[str, ...]
    q_index: np.ndarray     # (6,) positions of ux..rz in the reduced vector q


def coupling_matrix(nodes: np.ndarray, pilots_in: list[tuple[str, np.ndarray, np.ndarray, tuple[str, ...]]]
                    ) -> tuple[sp.csr_matrix, list[Pilot], np.ndarray]:
    """T (3n x n_q), the pilots, and for each full DOF its q index of the identity part (-1: coupled).

    ``pilots_in``: (name, point (3,), node ids, fixed DOF names) per pilot.
    """
    n = len(nodes)
    owner = np.full(n, -1)
    for k, (name, _, ids, _) in enumerate(pilots_in):
        clash = ids[owner[ids] >= 0]
        if len(clash):
            other = pilots_in[owner[clash[0]]][0]
            raise CoasterError(f"interface surfaces of joints '{other}' and '{name}' share {len(clash)} nodes")
        owner[ids] = k
    free_nodes = np.nonzero(owner < 0)[0]
    n_qn = 3 * len(free_nodes)
    qmap = np.full(3 * n, -1)
    qmap[(3 * free_nodes[:, None] + np.arange(3)).ravel()] = np.arange(n_qn)
    rows = [np.nonzero(qmap >= 0)[0]]
    cols = [qmap[rows[0]]]
    vals = [np.ones(n_qn)]
    pilots = []
    for k, (name, point, ids, fixed) in enumerate(pilots_in):
        base = n_qn + 6 * k
        r = nodes[ids] - np.asarray(point)                     # lever arms (m, 3)
        for i in range(3):                                      # translation part
            rows.append(3 * ids + i)
            cols.append(np.full(len(ids), base + i))
            vals.append(np.ones(len(ids)))
        # rotation part: (theta x r)_i = eps_ijk theta_j r_k
        for i, j, kk, sgn in [(0, 1, 2, 1), (0, 2, 1, -1), (1, 2, 0, 1), (1, 0, 2, -1), (2, 0, 1, 1), (2, 1, 0, -1)]:
            rows.append(3 * ids + i)
            cols.append(np.full(len(ids), base + 3 + j))
            vals.append(sgn * r[:, kk])
        pilots.append(Pilot(name, np.asarray(point, float), ids, tuple(fixed), base + np.arange(6)))
    T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(3 * n, n_qn + 6 * len(pilots_in)))
    return T, pilots, qmap


def fixed_dofs(pilots: list[Pilot]) -> np.ndarray:
    """q indices of every fixed pilot DOF, in pilot then ux..rz order."""
    out = [p.q_index[PILOT_DOFS.index(d)] for p in pilots for d in p.fixed]
    return np.array(sorted(out), dtype=np.int64)


def rigid_body_modes(pilots: list[Pilot], n_q: int, nodes: np.ndarray, qmap: np.ndarray) -> np.ndarray:
    """The 6 rigid-body motions of the whole beam in q coordinates (n_q, 6), about the origin."""
    R = np.zeros((n_q, 6))
    free = np.nonzero(qmap >= 0)[0]
    node, comp = free // 3, free % 3
    R[qmap[free], comp] = 1.0
    x = nodes[node]
    # rotation about axis a: theta_a e_a x x
    for a in range(3):
        e = np.zeros(3)
        e[a] = 1.0
        R[qmap[free], 3 + a] = np.cross(e, x)[np.arange(len(free)), comp]
    for p in pilots:
        R[p.q_index[:3], :3] = np.eye(3)
        for a in range(3):
            e = np.zeros(3)
            e[a] = 1.0
            R[p.q_index[:3], 3 + a] = np.cross(e, p.point)
            R[p.q_index[3 + a], 3 + a] = 1.0
    return R


def check_supports(R: np.ndarray, fixed: np.ndarray) -> None:
    """Raise if the fixed DOFs leave a rigid-body mode: the stiffness would be singular."""
    names = ["translation x", "translation y", "translation z", "rotation about x", "rotation about y",
             "rotation about z"]
    C = R[fixed]
    if C.shape[0] == 0:
        raise CoasterError("pilot constraints: no DOF is fixed; the beam is free in all 6 rigid-body modes "
                           "(singular stiffness)")
    _, s, vt = np.linalg.svd(C, full_matrices=True)
    rank = int(np.sum(s > 1e-9 * max(s.max(), 1.0)))
    if rank < 6:
        free_modes = vt[rank:]
        labels = [names[int(np.argmax(np.abs(v)))] for v in free_modes]
        raise CoasterError(f"pilot constraints leave {6 - rank} rigid-body mode(s) unrestrained "
                           f"({', '.join(labels)}): the stiffness is singular; fix more pilot DOFs "
                           f"in [beam_section.joints.*].fixed")
