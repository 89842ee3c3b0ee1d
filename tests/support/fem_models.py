"""Small solid models for the dynamics tests, assembled here with scikit-fem (no test functions).

A hollow rectangular box beam of 20-node hexahedra (ElementHexS2, like SOLID186), constrained
by removing DOFs, with a vertex stress-recovery matrix (element-corner stresses averaged) and
the inertial load vectors -M r of unit rigid-body accelerations. The dynamics modules take
exactly these objects (K, M, load basis, recovery operators) from the beam FE.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from skfem import Basis, BilinearForm, ElementHexS2, ElementVector, MeshHex, asm
from skfem.helpers import ddot, dot, sym_grad, trace

from coaster_mj.fem.system import DynamicSystem

E, NU, RHO = 200e9, 0.3, 7500.0          # thesis §3.2 steel


@dataclass
class BoxBeam:
    system: DynamicSystem
    basis: Basis
    free: np.ndarray
    K_full: sp.csr_matrix
    M_full: sp.csr_matrix
    length: float
    b: float
    h: float
    t: float


def box_mesh(length, b, h, t, nx, nwall=1, ncore=2):
    """Hex mesh of a hollow box (x along the length, y width b, z height h, wall t)."""
    def axis(w):
        inner = np.linspace(t, w - t, ncore + 1)
        return np.unique(np.concatenate([np.linspace(0, t, nwall + 1), inner, np.linspace(w - t, w, nwall + 1)]))
    ys, zs = axis(b), axis(h)
    m = MeshHex.init_tensor(np.linspace(0, length, nx + 1), ys, zs)
    c = m.p[:, m.t].mean(axis=1)
    hollow = (c[1] > t) & (c[1] < b - t) & (c[2] > t) & (c[2] < h - t)
    return m.remove_elements(np.nonzero(hollow)[0])


def _elasticity():
    lam, mu = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))

    @BilinearForm
    def stiffness(u, v, w):
        eu, ev = sym_grad(u), sym_grad(v)
        return lam * trace(eu) * trace(ev) + 2 * mu * ddot(eu, ev)

    @BilinearForm
    def mass(u, v, w):
        return RHO * dot(u, v)

    return stiffness, mass, lam, mu


def vertex_stress_matrix(mesh, lam, mu):
    """Sparse S (6 Nv x ndof): element-corner stresses averaged at each vertex (xx,yy,zz,xy,yz,zx)."""
    e = ElementVector(ElementHexS2())
    corners = ElementHexS2().doflocs[:8].T
    bc = Basis(mesh, e, quadrature=(corners, np.ones(8)))
    ne = mesh.t.shape[1]
    rows, cols, vals = [], [], []
    for i in range(bc.Nbfun):
        g = bc.basis[i][0].grad                       # (3 u-comp, 3 dir, ne, 8 corners)
        div = g[0, 0] + g[1, 1] + g[2, 2]
        comps = [lam * div + 2 * mu * g[0, 0], lam * div + 2 * mu * g[1, 1], lam * div + 2 * mu * g[2, 2],
                 mu * (g[0, 1] + g[1, 0]), mu * (g[1, 2] + g[2, 1]), mu * (g[2, 0] + g[0, 2])]
        for k, s in enumerate(comps):
            rows.append((mesh.t * 6 + k).T.ravel())    # (ne, 8) -> vertex row
            cols.append(np.repeat(bc.element_dofs[i], 8))
            vals.append(s.ravel())
    S = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(6 * mesh.p.shape[1], bc.N)).tocsr()
    count = np.bincount(mesh.t.ravel(), minlength=mesh.p.shape[1]).astype(float)
    return sp.diags(np.repeat(1.0 / count, 6)) @ S, ne


def box_beam(length=2.0, b=0.1, h=0.1, t=0.01, nx=20, fixed=None, nwall=1, ncore=2, ref_point=None):
    """Assembled box beam; ``fixed(basis) -> dof indices`` removes DOFs (default: none)."""
    mesh = box_mesh(length, b, h, t, nx, nwall, ncore)
    basis = Basis(mesh, ElementVector(ElementHexS2()), intorder=4)
    stiffness, mass, lam, mu = _elasticity()
    K, M = asm(stiffness, basis).tocsr(), asm(mass, basis).tocsr()
    fixed_dofs = np.unique(np.asarray(fixed(basis) if fixed else [], dtype=int))
    free = np.setdiff1d(np.arange(basis.N), fixed_dofs)
    S, _ = vertex_stress_matrix(mesh, lam, mu)
    nd = basis.nodal_dofs                              # (3, Nv): vertex DOFs
    T = sp.coo_matrix((np.ones(nd.size), (np.arange(nd.size), nd.T.ravel())),
                      shape=(nd.size, basis.N)).tocsr()
    # inertial load vectors of unit rigid accelerations about ref_point: f = -M r (ACEL / DCGOMG)
    x = basis.doflocs                                   # (3, N) dof locations
    comp = np.zeros(basis.N, dtype=int)
    comp[basis.nodal_dofs[1]] = 1
    comp[basis.nodal_dofs[2]] = 2
    comp[basis.edge_dofs[1]] = 1
    comp[basis.edge_dofs[2]] = 2
    rp = np.array(ref_point if ref_point is not None else [length / 2, b / 2, h / 2])
    r = np.zeros((basis.N, 6))
    for d in range(3):
        r[comp == d, d] = 1.0
    rel = x - rp[:, None]
    for d in range(3):                                 # rotation about axis d: e_d x rel
        w = np.zeros(3)
        w[d] = 1.0
        v = np.cross(w, rel.T).T
        r[:, 3 + d] = v[comp, np.arange(basis.N)]
    inertial = -(M @ r)
    sysm = DynamicSystem(
        K=K[free][:, free].tocsr(), M=M[free][:, free].tocsr(),
        loads=inertial[free], load_names=["a_x", "a_y", "a_z", "alpha_x", "alpha_y", "alpha_z"],
        stress_matrix=S[:, free].tocsr(), disp_matrix=T[:, free].tocsr(),
        points=mesh.p.T.copy(), total_mass=float(r[:, 0] @ (M @ r[:, 0])),
    )
    return BoxBeam(sysm, basis, free, K, M, length, b, h, t)


def simply_supported(length):
    """End diaphragms: u_y = u_z = 0 on both end faces (fork supports); x left free."""
    def fixed(basis):
        x = basis.doflocs[0]
        ends = np.isclose(x, 0.0) | np.isclose(x, length)
        d = np.arange(basis.N)
        comp_y = np.isin(d, np.concatenate([basis.nodal_dofs[1], basis.edge_dofs[1]]))
        comp_z = np.isin(d, np.concatenate([basis.nodal_dofs[2], basis.edge_dofs[2]]))
        return d[ends & (comp_y | comp_z)]
    return fixed


def cantilever():
    """All DOFs at x = 0 fixed."""
    def fixed(basis):
        return np.nonzero(np.isclose(basis.doflocs[0], 0.0))[0]
    return fixed


def spring_chain(k, m, stress_per_m=1.0e9):
    """Analytic MDOF system: n masses m_i in a chain of springs k_i, fixed at one end.

    One recovery node per mass: displacement (u_i, 0, 0), stress sigma_xx = stress_per_m * u_i.
    Load channels: a unit force on each mass.
    """
    k, m = np.asarray(k, dtype=float), np.asarray(m, dtype=float)
    n = k.size
    K = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    S = sp.coo_matrix((np.full(n, stress_per_m), (6 * np.arange(n), np.arange(n))), shape=(6 * n, n))
    T = sp.coo_matrix((np.ones(n), (3 * np.arange(n), np.arange(n))), shape=(3 * n, n))
    return DynamicSystem(K=sp.csr_matrix(K), M=sp.diags(m).tocsr(), loads=np.eye(n),
                         load_names=[f"F{i}" for i in range(n)], stress_matrix=S.tocsr(),
                         disp_matrix=T.tocsr(), points=np.column_stack([np.arange(n), np.zeros((n, 2))]))
