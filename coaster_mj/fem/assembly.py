"""Vectorised assembly of the linear-elastic stiffness and consistent mass (thesis §3.2, SOLID186).

scikit-fem's ``CellBasis`` with ``ElementHexS2`` (20-node serendipity hexahedron) supplies the
shape-function gradients and ``w·detJ`` at the quadrature points; the element matrices are
formed with batched numpy products instead of scikit-fem's per-DOF-pair form loop (which costs
18 s for 112 k DOFs with 27 points, issue text). Stiffness: 2×2×2 Gauss points by default —
the reduced integration SOLID186 and CalculiX C3D20R use — or 3×3×3 (``intorder=5``).
Mass: 3×3×3 points, exact for the serendipity products (the consistent mass, needed by the
inertial loads and the modal/transient analyses). DOF numbering: ``3*node + component``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from skfem import CellBasis, ElementHexS2

from coaster_mj.fem.mesh import BeamMesh

REDUCED = 3  # skfem intorder 3 -> 2x2x2 Gauss points (SOLID186 / C3D20R)
FULL = 5     # intorder 5 -> 3x3x3 Gauss points


@dataclass
class Quadrature:
    """Shape-function gradients at the quadrature points of every element."""

    grad: np.ndarray     # (n_el, n_q, 20, 3) dN_a/dx_i, local order = skfem element DOFs
    dx: np.ndarray       # (n_el, n_q) weight * det J
    dofs: np.ndarray     # (n_el, 20) node ids in skfem local order
    points: np.ndarray   # (3, n_q) reference coordinates in [0, 1]^3


def lame(E: float, nu: float) -> tuple[float, float]:
    """Lamé constants of an isotropic material."""
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def quadrature(bm: BeamMesh, intorder: int = REDUCED) -> Quadrature:
    basis = CellBasis(bm.mesh, ElementHexS2(), intorder=intorder)
    grad = np.stack([basis.basis[a][0].grad for a in range(20)])      # (20, 3, n_el, n_q)
    if not np.allclose(basis.doflocs.T, bm.nodes):
        raise RuntimeError("skfem DOF order differs from the mesh node order")  # internal invariant
    return Quadrature(grad=np.ascontiguousarray(grad.transpose(2, 3, 0, 1)), dx=basis.dx,
                      dofs=basis.element_dofs.T.astype(np.int64), points=basis.X)


def _scatter(dofs_e: np.ndarray, vals: np.ndarray, n: int) -> sp.csr_matrix:
    """Sum element matrices vals (n_el, m, m) at global indices dofs_e (n_el, m)."""
    m = dofs_e.shape[1]
    rows = np.repeat(dofs_e, m, axis=1).ravel()
    cols = np.tile(dofs_e, (1, m)).ravel()
    return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(n, n))


def stiffness(bm: BeamMesh, E: float, nu: float, q: Quadrature | None = None,
              chunk: int = 1500) -> sp.csr_matrix:
    """Global stiffness K (3n x 3n) of isotropic linear elasticity."""
    q = q or quadrature(bm)
    lam, mu = lame(E, nu)
    n_el = len(q.dofs)
    eye3 = np.eye(3)
    K = sp.csr_matrix((3 * bm.n_nodes, 3 * bm.n_nodes))
    for s in range(0, n_el, chunk):
        G = q.grad[s:s + chunk]                                  # (c, n_q, 20, 3)
        w = q.dx[s:s + chunk]                                    # (c, n_q)
        Ke = np.zeros((len(G), 20, 3, 20, 3))
        for k in range(G.shape[1]):
            g = G[:, k]                                          # (c, 20, 3)
            wk = w[:, k, None, None, None, None]
            outer = np.einsum("cai,cbj->caibj", g, g)            # G_ai G_bj
            gram = np.einsum("cak,cbk->cab", g, g)               # G_a . G_b
            Ke += wk * (lam * outer + mu * outer.transpose(0, 1, 4, 3, 2))
            Ke += wk * mu * gram[:, :, None, :, None] * eye3[None, None, :, None, :]
        dofs = (3 * q.dofs[s:s + chunk, :, None] + np.arange(3)).reshape(len(G), 60)
        K = K + _scatter(dofs, Ke.reshape(len(G), 60, 60), 3 * bm.n_nodes)
    return K


def mass(bm: BeamMesh, rho: float) -> sp.csr_matrix:
    """Consistent mass M (3n x 3n), 3x3x3 Gauss points."""
    basis = CellBasis(bm.mesh, ElementHexS2(), intorder=FULL)
    N = np.stack([np.asarray(basis.basis[a][0]) for a in range(20)])    # (20, n_el, n_q)
    Me = rho * np.einsum("aeq,beq,eq->eab", N, N, basis.dx)
    Ms = _scatter(basis.element_dofs.T.astype(np.int64), Me, bm.n_nodes)
    return sp.kron(Ms, sp.eye(3), format="csr")
