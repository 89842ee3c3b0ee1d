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
    _pattern: BlockPattern | None = None
    _classes: tuple | None = None

    def pattern(self, n_nodes: int) -> BlockPattern:
        """The 3 x 3-block assembly plan (cached)."""
        if self._pattern is None:
            rep, inv = self.classes()
            self._pattern = block_pattern(self.dofs, n_nodes, inv, len(rep), 3)
        return self._pattern

    def classes(self) -> tuple[np.ndarray, np.ndarray]:
        if self._classes is None:
            self._classes = shape_classes(self)
        return self._classes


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


def shape_classes(q: Quadrature) -> tuple[np.ndarray, np.ndarray]:
    """Group elements with identical geometry (gradients and weights at every quadrature point).

    A structured mesh has only a few hundred distinct element shapes: their element matrices are
    computed once each. Returns (representative element per class, class of every element).
    """
    ne = len(q.dofs)
    g = q.grad.reshape(ne, -1)
    sig = np.hstack([np.round(g / np.abs(g).max(), 9), np.round(q.dx / np.abs(q.dx).max(), 9)])
    _, rep, inv = np.unique(sig, axis=0, return_index=True, return_inverse=True)
    return rep, inv.ravel()


def _element_stiffness(G: np.ndarray, w: np.ndarray, lam: float, mu: float) -> np.ndarray:
    """(c, 60, 60) element stiffness of c elements from gradients (c, n_q, 20, 3), weights (c, n_q)."""
    Ke = np.zeros((len(G), 20, 3, 20, 3))
    eye3 = np.eye(3)
    for k in range(G.shape[1]):
        g = G[:, k]                                          # (c, 20, 3)
        wk = w[:, k, None, None, None, None]
        outer = np.einsum("cai,cbj->caibj", g, g)            # G_ai G_bj
        gram = np.einsum("cak,cbk->cab", g, g)               # G_a . G_b
        Ke += wk * (lam * outer + mu * outer.transpose(0, 1, 4, 3, 2))
        Ke += wk * mu * gram[:, :, None, :, None] * eye3[None, None, :, None, :]
    return Ke.reshape(len(G), 60, 60)


@dataclass
class BlockPattern:
    """Assembly plan of a mesh's element shape classes into a CSR matrix with bs x bs node blocks.

    Computed once per mesh and block size, reused for K and M: ``S`` sums the class blocks into
    the distinct node-pair blocks (one sparse product), ``dest`` places the block entries at their
    CSR positions (rows sorted, columns sorted within a row).
    """

    S: sp.csr_matrix        # (n_pairs, n_classes * m * m)
    dest: np.ndarray        # (n_pairs * bs * bs,) CSR position of every block entry
    indices: np.ndarray
    indptr: np.ndarray
    n: int                  # matrix size bs * n_nodes


def block_pattern(node_ids: np.ndarray, n_nodes: int, inv: np.ndarray, n_classes: int, bs: int) -> BlockPattern:
    ne, m = node_ids.shape
    key = (node_ids[:, :, None].astype(np.int64) * n_nodes + node_ids[:, None, :]).ravel()
    order = np.argsort(key, kind="stable")
    ks = key[order]
    new = np.concatenate([[True], ks[1:] != ks[:-1]])
    pair = np.cumsum(new) - 1                                   # pair index of every sorted entry
    uk = ks[new]
    n_pairs = len(uk)
    mm = m * m
    src = inv[order // mm] * mm + order % mm                    # class-block entry of every sorted entry
    S = sp.csr_matrix((np.ones(len(order)), (pair, src)), shape=(n_pairs, n_classes * mm))
    rows, cols = uk // n_nodes, uk % n_nodes
    n_r = np.bincount(rows, minlength=n_nodes)
    a_r = np.concatenate([[0], np.cumsum(n_r)[:-1]])            # first pair of every node row
    p = np.arange(n_pairs)
    i = np.arange(bs)[None, :, None]
    j = np.arange(bs)[None, None, :]
    r = rows[:, None, None]
    dest = bs * bs * a_r[r] + i * bs * n_r[r] + (p[:, None, None] - a_r[r]) * bs + j
    indices = np.empty(n_pairs * bs * bs, np.int32)
    indices[dest.ravel()] = (bs * cols[:, None, None] + j + 0 * i).ravel()
    row_start = (bs * bs * a_r[:, None] + np.arange(bs)[None, :] * bs * n_r[:, None]).ravel()
    indptr = np.concatenate([row_start, [n_pairs * bs * bs]]).astype(np.int64)
    return BlockPattern(S, dest.ravel().astype(np.int64), indices, indptr, bs * n_nodes)


def block_assemble(pat: BlockPattern, blocks: np.ndarray) -> sp.csr_matrix:
    """Sum the class element matrices ``blocks`` (k, m, m, bs, bs) into the global CSR matrix."""
    k, m, _, bs, _ = blocks.shape
    data = pat.S @ blocks.reshape(k * m * m, bs * bs)           # (n_pairs, bs*bs) summed blocks
    vals = np.empty(data.size)
    vals[pat.dest] = data.ravel()
    A = sp.csr_matrix((vals, pat.indices, pat.indptr), shape=(pat.n, pat.n))
    A.has_sorted_indices = True
    return A


def stiffness(bm: BeamMesh, E: float, nu: float, q: Quadrature | None = None) -> sp.csr_matrix:
    """Global stiffness K (3n x 3n) of isotropic linear elasticity."""
    q = q or quadrature(bm)
    lam, mu = lame(E, nu)
    rep, inv = q.classes()
    Ke = _element_stiffness(q.grad[rep], q.dx[rep], lam, mu)          # (k, 60, 60)
    blocks = Ke.reshape(len(rep), 20, 3, 20, 3).transpose(0, 1, 3, 2, 4)
    return block_assemble(q.pattern(bm.n_nodes), np.ascontiguousarray(blocks))


def mass(bm: BeamMesh, rho, q: Quadrature | None = None) -> sp.csr_matrix:
    """Consistent mass M (3n x 3n), 3x3x3 Gauss points, computed once per element shape class.

    ``rho``: one density, or one per element (non-structural mass smeared over the steel).
    """
    q = q or quadrature(bm)
    rep, inv = q.classes()
    basis = CellBasis(bm.mesh, ElementHexS2(), intorder=FULL, elements=rep)
    N = np.stack([np.asarray(basis.basis[a][0]) for a in range(20)])    # (20, k, n_q)
    Me0 = np.einsum("aeq,beq,eq->eab", N, N, basis.dx)                 # per shape class, unit density
    rho_e = np.broadcast_to(np.asarray(rho, float), (len(bm.elements),))
    if np.all(rho_e == rho_e[0]):
        Me = rho_e[0] * Me0
    else:                                                               # classes do not share a density
        return _mass_per_element(bm, q, Me0, inv, rho_e)
    if not np.array_equal(basis.element_dofs.T, q.dofs[rep]):
        raise RuntimeError("skfem element DOFs of the mass basis differ")  # internal invariant
    return block_assemble(q.pattern(bm.n_nodes), Me[:, :, :, None, None] * np.eye(3))


def _mass_per_element(bm, q, Me0, inv, rho_e) -> sp.csr_matrix:
    """M with a density per element: the shape-class matrices scaled element by element."""
    dofs = q.dofs                                                       # (n_el, 20) node ids
    n = bm.n_nodes
    Me = Me0[inv] * rho_e[:, None, None]                                # (n_el, 20, 20)
    rows = np.repeat(dofs[:, :, None], 20, axis=2).ravel()
    cols = np.repeat(dofs[:, None, :], 20, axis=1).ravel()
    S = sp.csr_matrix((Me.ravel(), (rows, cols)), shape=(n, n))
    return sp.kron(S, sp.eye(3), format="csr")
