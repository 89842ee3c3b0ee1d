"""Modal analysis of the constrained chassis beam (thesis §3.6.1, App. O.1).

Modes of a :class:`coaster_mj.fem.system.DynamicSystem` (reduced K, M, load channels).

Modes: K phi = omega^2 M phi by shift-invert Lanczos (ARPACK) on one sparse Cholesky/LDL^T
factorisation (PARDISO where available), mass-normalised (phi^T M phi = 1). Participation
factors Gamma_kd = phi_k^T M r_d with the rigid-body influence vectors r_d, available as
Gamma = -phi^T b_d from the inertial load vectors b_d = -M r_d (ACEL/DCGOMG of a unit
acceleration); effective masses m_eff = Gamma^2. Each mode gets a label (lateral bending,
vertical bending, torsion, axial, local) from a least-squares fit of a rigid cross-section
motion to its displacement field slice by slice along the beam (§3.6.1: modes 1-3 lateral
bending, vertical bending, torsion; mode 5 longitudinal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from coaster_mj.errors import CoasterError
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.system import ACCEL_CHANNELS, DynamicSystem

LABELS = ("axial", "lateral bending", "vertical bending", "torsion", "local")
DENSE_LIMIT = 800        # below this many DOFs a dense eigen-solution is cheaper and gives all modes


# --------------------------------------------------------------------------- eigenproblem
def solve_modes(K, M, n_modes: int, shift_hz: float = 0.0, factor: Factorization | None = None):
    """Lowest ``n_modes`` eigenpairs of K phi = w^2 M phi: (omega (m,), Phi (n, m)), mass-normalised.

    ``shift_hz`` > 0 factorises K + (2 pi shift)^2 M (for models with rigid-body modes).
    """
    n = K.shape[0]
    if n_modes < 1:
        raise CoasterError(f"modal: number of modes must be >= 1 (got {n_modes})")
    if n_modes > n:
        raise CoasterError(f"modal: {n_modes} modes requested but the model has only {n} degrees of freedom")
    sigma = -(2 * np.pi * shift_hz) ** 2
    if n <= DENSE_LIMIT or n_modes >= n - 1:
        w2, phi = sla.eigh(K.toarray(), M.toarray(), subset_by_index=[0, n_modes - 1])
    else:
        if factor is None:
            factor = Factorization(K - sigma * M if sigma else K)
        op = spla.LinearOperator((n, n), matvec=factor.solve, dtype=float)
        v0 = np.random.default_rng(0).standard_normal(n)            # reproducible start vector
        w2, phi = spla.eigsh(K, k=n_modes, M=M, sigma=sigma, which="LM", OPinv=op, v0=v0,
                             ncv=min(n, max(2 * n_modes + 1, 40)), tol=1e-12)
    order = np.argsort(w2)
    w2, phi = w2[order], phi[:, order]
    phi = phi / np.sqrt(np.einsum("ij,ij->j", phi, M @ phi))
    big = np.argmax(np.abs(phi), axis=0)
    phi = phi * np.sign(phi[big, np.arange(phi.shape[1])])       # largest entry positive
    return np.sqrt(np.clip(w2, 0.0, None)), phi


@dataclass
class ModalResult:
    """Modes of a DynamicSystem (mass-normalised shapes in reduced coordinates)."""

    omega: np.ndarray
    shapes: np.ndarray
    labels: list[str]
    label_fractions: np.ndarray           # (m, 5) share of each LABELS category
    participation: np.ndarray | None      # (m, 6) Gamma for ACCEL_CHANNELS, or None
    total_mass: float | None = None
    factor: Factorization | None = field(default=None, repr=False)   # of K, reused for static solves

    @property
    def freq_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)

    @property
    def n_modes(self) -> int:
        return self.omega.size

    @property
    def effective_mass(self) -> np.ndarray | None:
        return None if self.participation is None else self.participation ** 2

    def table(self) -> list[dict]:
        rows = []
        for k in range(self.n_modes):
            row = {"mode": k + 1, "f_hz": float(self.freq_hz[k]), "label": self.labels[k]}
            if self.participation is not None:
                for j, ch in enumerate(ACCEL_CHANNELS):
                    row[f"m_eff_{ch}"] = float(self.effective_mass[k, j])
            rows.append(row)
        return rows


def modal_analysis(system: DynamicSystem, n_modes: int = 13, f_max_hz: float | None = None,
                   shift_hz: float = 0.0, factor: Factorization | None = None) -> ModalResult:
    """Modes of the constrained beam: the first ``n_modes``, or all below ``f_max_hz``.

    ``factor``: a factorisation of ``system.K`` the caller already has (used when
    ``shift_hz`` is 0), so that one beam is factorised once for its static and modal analyses."""
    if shift_hz != 0.0 or system.n <= DENSE_LIMIT:
        factor = None
    if system.n > DENSE_LIMIT and factor is None:
        sigma = -(2 * np.pi * shift_hz) ** 2
        factor = Factorization(system.K - sigma * system.M if sigma else system.K)
    k = n_modes
    while True:
        omega, phi = solve_modes(system.K, system.M, min(k, system.n), shift_hz, factor)
        if f_max_hz is None or omega[-1] / (2 * np.pi) > f_max_hz or k >= system.n:
            break
        k = min(2 * k, system.n)
    if f_max_hz is not None:
        keep = omega / (2 * np.pi) <= f_max_hz
        omega, phi = omega[keep], phi[:, keep]
        if omega.size == 0:
            raise CoasterError(f"modal: no mode below {f_max_hz} Hz")
    labels, fractions = label_modes(system, phi)
    return ModalResult(omega, phi, labels, fractions, participation(system, phi), system.total_mass,
                       factor if shift_hz == 0.0 else None)


def participation(system: DynamicSystem, phi: np.ndarray) -> np.ndarray | None:
    """Participation factors Gamma (m, 6) of ACCEL_CHANNELS, or None without those channels."""
    if not all(ch in system.load_names for ch in ACCEL_CHANNELS):
        return None
    b = system.loads[:, system.load_index(ACCEL_CHANNELS)]
    return -(phi.T @ b)                # Gamma = phi^T M r, b = -M r


# --------------------------------------------------------------------------- mode labels
def _section_rigid_fit(p: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid motion u ~ t + theta x (p - c) of one slice: (t, theta), each (3, m)
    for the m fields u (n, 3, m) (one least-squares matrix, every field a right-hand side)."""
    c = p.mean(axis=0)
    r = p - c
    n = r.shape[0]
    A = np.zeros((3 * n, 6))
    A[0::3, 0] = A[1::3, 1] = A[2::3, 2] = 1.0
    # theta x r = (ty rz - tz ry, tz rx - tx rz, tx ry - ty rx)
    A[0::3, 4], A[0::3, 5] = r[:, 2], -r[:, 1]
    A[1::3, 3], A[1::3, 5] = -r[:, 2], r[:, 0]
    A[2::3, 3], A[2::3, 4] = r[:, 1], -r[:, 0]
    x, *_ = np.linalg.lstsq(A, u.reshape(3 * n, -1), rcond=None)
    return x[:3], x[3:]


def classify_shape(points: np.ndarray, u: np.ndarray, n_slices: int = 24) -> np.ndarray:
    """Shares (axial, lateral, vertical, torsion, local) of a nodal displacement field (N, 3),
    or (m, 5) of m fields (N, 3, m).

    The beam (x longitudinal, y lateral, z vertical) is cut into slices along x; in each slice
    a rigid cross-section motion is fitted. Axial: the mean u_x; lateral bending: u_y and the
    rotation about z; vertical bending: u_z and the rotation about y; torsion: the rotation
    about x; local: what the rigid sections do not explain (wall or plate modes).
    """
    single = u.ndim == 2
    u = u[:, :, None] if single else u
    x = points[:, 0]
    edges = np.linspace(x.min(), x.max(), n_slices + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_slices - 1)
    share = np.zeros((5, u.shape[2]))
    for s in range(n_slices):
        sel = idx == s
        if sel.sum() < 4:
            continue
        p, us = points[sel], u[sel]
        t, th = _section_rigid_fit(p, us)
        r = p - p.mean(axis=0)
        n = sel.sum()
        share[0] += n * t[0] ** 2
        share[1] += n * t[1] ** 2 + th[2] ** 2 * np.sum(r[:, 1] ** 2)
        share[2] += n * t[2] ** 2 + th[1] ** 2 * np.sum(r[:, 2] ** 2)
        share[3] += th[0] ** 2 * np.sum(r[:, 1] ** 2 + r[:, 2] ** 2)
        fit = t[None, :, :] + np.cross(th.T[None, :, :], r[:, None, :]).transpose(0, 2, 1)
        share[4] += np.sum((us - fit) ** 2, axis=(0, 1))
    total = share.sum(axis=0)
    out = np.where(total > 0, share / np.where(total > 0, total, 1.0), share).T
    return out[0] if single else out


def label_modes(system: DynamicSystem, phi: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Automatic label of each mode shape (column of phi) and the category shares."""
    if system.points is None or system.disp_matrix is None:
        return ["unlabelled"] * phi.shape[1], np.zeros((phi.shape[1], 5))
    d = system.disp(phi)
    fr = classify_shape(system.points, d.reshape(-1, 3, phi.shape[1]))    # every mode in one pass
    labels = [LABELS[4] if f[4] > 0.5 else LABELS[int(np.argmax(f[:4]))] for f in fr]
    return labels, fr
