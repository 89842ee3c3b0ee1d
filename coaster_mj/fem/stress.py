"""Stress recovery: Gauss-point stresses extrapolated to the nodes and averaged over elements.

As Ansys PRNSOL and CalculiX do for 20-node bricks with 2×2×2 integration: the stresses at the
8 Gauss points are extrapolated to the element's nodes with the trilinear field through them
(mid-edge nodes get the mean of their two corners), then every nodal stress component is the
arithmetic mean over the elements sharing the node; the equivalent stress is computed from the
averaged components (von Mises, σ_eq = sqrt(½[(σx−σy)² + (σy−σz)² + (σz−σx)²] + 3(τxy² + τyz² + τzx²))).
Component order: xx, yy, zz, xy, yz, zx.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from skfem import ElementHexS2

from coaster_mj.fem.assembly import Quadrature, lame


def _trilinear(pts: np.ndarray) -> np.ndarray:
    x, y, z = pts
    return np.stack([np.ones_like(x), x, y, z, x * y, y * z, x * z, x * y * z], axis=-1)


def extrapolation_matrix(q: Quadrature) -> np.ndarray:
    """(20, 8): element-node values of the trilinear field through the 8 Gauss-point values."""
    if q.points.shape[1] != 8:
        raise ValueError("stress extrapolation needs the 2x2x2 Gauss points")
    A = _trilinear(q.points)                          # (8 gp, 8 monomials)
    P = _trilinear(ElementHexS2().doflocs.T)          # (20 nodes, 8 monomials)
    return P @ np.linalg.inv(A)


def averaging_operator(q: Quadrature, n_nodes: int) -> sp.csr_matrix:
    """(n_nodes, n_el*20) sparse mean over the elements sharing each node."""
    cols = np.arange(q.dofs.size)
    rows = q.dofs.ravel()
    count = np.bincount(rows, minlength=n_nodes).astype(float)
    count[count == 0] = 1.0
    return sp.csr_matrix((1.0 / count[rows], (rows, cols)), shape=(n_nodes, q.dofs.size))


class StressRecovery:
    """``StressRecovery(q, E, nu, n_nodes).nodal(U)`` -> (n_nodes, 6, m) averaged nodal stresses.

    The element-node stress operator (20·6 x 60) is formed once per element shape class
    (``Quadrature.classes``) and applied to the elements of the class with one matrix product.
    """

    def __init__(self, q: Quadrature, E: float, nu: float, n_nodes: int):
        self.q = q
        self.lam, self.mu = lame(E, nu)
        self.E = extrapolation_matrix(q)
        self.avg = averaging_operator(q, n_nodes)
        self.n_nodes = n_nodes
        rep, inv = q.classes()
        eye = np.eye(60).reshape(60, 20, 3).transpose(1, 2, 0)         # unit element displacements
        self.ops = [self._element_nodal(q.grad[r][None], eye[None]).reshape(120, 60) for r in rep]
        self.members = [np.nonzero(inv == c)[0] for c in range(len(rep))]

    def nodal(self, U: np.ndarray, chunk: int = 8) -> np.ndarray:
        """U: full displacement (3n,) or (3n, m). Returns (n_nodes, 6) or (n_nodes, 6, m)."""
        single = U.ndim == 1
        U = U.reshape(self.n_nodes, 3, -1)
        out = np.empty((self.n_nodes, 6, U.shape[2]))
        for s in range(0, U.shape[2], chunk):
            out[:, :, s:s + chunk] = self._nodal(U[:, :, s:s + chunk])
        return out[:, :, 0] if single else out

    def _nodal(self, U: np.ndarray) -> np.ndarray:
        m = U.shape[2]
        se = np.empty((len(self.q.dofs), 120, m))
        for op, e in zip(self.ops, self.members, strict=True):
            ue = U[self.q.dofs[e]].reshape(len(e), 60, m)
            se[e] = np.matmul(op, ue)
        return (self.avg @ se.reshape(-1, 6 * m)).reshape(self.n_nodes, 6, m)

    def _element_nodal(self, grad: np.ndarray, ue: np.ndarray) -> np.ndarray:
        """Nodal stresses (e, 20, 6, m) of element displacements ue (e, 20, 3, m), gradients (e, q, 20, 3)."""
        H = np.einsum("eaim,eqaj->eqijm", ue, grad, optimize=True)        # du_i/dx_j at Gauss points
        eps = 0.5 * (H + H.transpose(0, 1, 3, 2, 4))
        tr = eps[:, :, 0, 0] + eps[:, :, 1, 1] + eps[:, :, 2, 2]
        s = np.stack([self.lam * tr + 2 * self.mu * eps[:, :, 0, 0],
                      self.lam * tr + 2 * self.mu * eps[:, :, 1, 1],
                      self.lam * tr + 2 * self.mu * eps[:, :, 2, 2],
                      2 * self.mu * eps[:, :, 0, 1], 2 * self.mu * eps[:, :, 1, 2],
                      2 * self.mu * eps[:, :, 2, 0]], axis=2)              # (e, q, 6, m)
        return np.einsum("nq,eqkm->enkm", self.E, s, optimize=True)       # (e, 20, 6, m)


def von_mises(s: np.ndarray) -> np.ndarray:
    """Von Mises equivalent stress of stress components along axis 1 (or the last axis of a (6,) array)."""
    if s.ndim == 1:
        s = s[None, :]
        return von_mises(s)[0]
    xx, yy, zz, xy, yz, zx = (s[:, k] for k in range(6))
    return np.sqrt(0.5 * ((xx - yy) ** 2 + (yy - zz) ** 2 + (zz - xx) ** 2) + 3 * (xy ** 2 + yz ** 2 + zx ** 2))


_SQ2 = np.sqrt(2.0)


def vm_space(s: np.ndarray) -> np.ndarray:
    """Map stress rows (..., 6, k) to a space where von Mises is the Euclidean norm.

The same formula as :func:`von_mises`, vectorised for the dynamics: ``|vm_space(s)|`` over
the component axis equals ``von_mises(s)``, and being linear the map lets a field spanned by
few shapes bound its maxima (:class:`coaster_mj.fem.recording.ReducedField`).

    vm^2 = 3/2 s:s with s the deviator: w = sqrt(3/2) (s_xx, s_yy, s_zz, sqrt2 xy, sqrt2 yz,
    sqrt2 zx), a linear map, so vm(sum y_j sigma_j) <= sum |y_j| vm(sigma_j).
    """
    m = (s[..., 0, :] + s[..., 1, :] + s[..., 2, :]) / 3.0
    w = np.empty_like(s)
    w[..., 0, :], w[..., 1, :], w[..., 2, :] = s[..., 0, :] - m, s[..., 1, :] - m, s[..., 2, :] - m
    w[..., 3:, :] = _SQ2 * s[..., 3:, :]
    return np.sqrt(1.5) * w


