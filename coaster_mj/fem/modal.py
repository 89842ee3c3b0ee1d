"""Modal analysis of the constrained chassis beam (thesis §3.6.1, App. O.1).

The generic linear system the dynamics modules work on (:class:`DynamicSystem`): reduced
stiffness K and consistent mass M (pilot-node couplings and supports already eliminated),
a basis of load vectors (one column per load channel: pivot forces and torques, rear torque,
unit linear and angular accelerations of the beam's CoM), and linear recovery operators from
the reduced DOF vector to nodal displacements and nodal stresses. The load of an instant is
f(t) = f0 + B q(t), so every analysis works on the few channels q(t) instead of full vectors.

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

import ctypes
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from coaster_mj.errors import CoasterError

STRESS_COMPONENTS = ("xx", "yy", "zz", "xy", "yz", "zx")
ACCEL_CHANNELS = ("a_x", "a_y", "a_z", "alpha_x", "alpha_y", "alpha_z")
LABELS = ("axial", "lateral bending", "vertical bending", "torsion", "local")
DENSE_LIMIT = 800        # below this many DOFs a dense eigen-solution is cheaper and gives all modes


# --------------------------------------------------------------------------- the system
@dataclass
class DynamicSystem:
    """Reduced linear model: M u'' + C u' + K u = f0 + B q(t), with recovery operators.

    ``stress_matrix`` (6N x n, rows node-major xx,yy,zz,xy,yz,zx) and ``disp_matrix``
    (3N x n, rows node-major x,y,z) map the reduced DOFs to the N recovery nodes at
    ``points`` (N, 3) in the vehicle frame (x forward, y left, z up). Instead of a matrix a
    callable ``U (n, k) -> (N*6, k)`` may be given as ``stress_fn``. ``cells`` (meshio cell
    blocks over ``points``) are used for VTU output only. ``stress_mask`` (bool, N): the nodes
    over which stress maxima and the hot spot are taken (default all; the beam leaves out the
    rigid coupling zones, whose patch edges are stress singularities, as its static analysis).
    """

    K: sp.csr_matrix
    M: sp.csr_matrix
    loads: np.ndarray
    load_names: list[str]
    stress_matrix: sp.csr_matrix | None = None
    disp_matrix: sp.csr_matrix | None = None
    points: np.ndarray | None = None
    f0: np.ndarray | None = None
    stress_fn: Callable[[np.ndarray], np.ndarray] | None = None
    cells: list | None = None
    total_mass: float | None = None
    stress_mask: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.K.shape[0]

    @property
    def n_nodes(self) -> int:
        return 0 if self.points is None else self.points.shape[0]

    def stress(self, U: np.ndarray) -> np.ndarray:
        """Nodal stresses (N*6, k) of reduced displacement columns U (n, k)."""
        U = np.asarray(U).reshape(self.n, -1)
        if self.stress_fn is not None:
            return np.asarray(self.stress_fn(U)).reshape(-1, U.shape[1])
        if self.stress_matrix is None:
            raise CoasterError("dynamics: the model has no stress recovery operator")
        return np.asarray(self.stress_matrix @ U)

    def disp(self, U: np.ndarray) -> np.ndarray:
        """Nodal displacements (N*3, k) of reduced displacement columns U (n, k)."""
        U = np.asarray(U).reshape(self.n, -1)
        if self.disp_matrix is None:
            raise CoasterError("dynamics: the model has no displacement recovery operator")
        return np.asarray(self.disp_matrix @ U)

    def load_index(self, names) -> list[int]:
        missing = [x for x in names if x not in self.load_names]
        if missing:
            raise CoasterError(f"dynamics: load channel(s) {', '.join(missing)} not in the model "
                               f"(has {', '.join(self.load_names)})")
        return [self.load_names.index(x) for x in names]


# --------------------------------------------------------------------------- factorisation
class SparseFactor:
    """One factorisation of a sparse symmetric positive definite matrix, reused for every solve.

    MKL PARDISO (real SPD, upper triangle, METIS ordering) through the library that pypardiso
    loads, called directly so that a solve costs only the forward/backward substitution
    (pypardiso re-converts the index arrays and compares the matrix on every call, and
    iterates refinement steps a factor of an SPD matrix does not need). SuperLU otherwise.
    """

    def __init__(self, A: sp.spmatrix):
        A = sp.csr_matrix(A, dtype=float)
        self.n = A.shape[0]
        self._lib = _mkl_pardiso()
        if self._lib is None:                     # pragma: no cover - pypardiso is a dependency on x86_64
            self._lu = spla.splu(A.tocsc())
            return
        up = sp.triu(A, format="csr")
        up.sort_indices()
        self._a = np.ascontiguousarray(up.data, dtype=float)
        self._ia = (up.indptr + 1).astype(np.int32)
        self._ja = (up.indices + 1).astype(np.int32)
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        self._lib.pardisoinit(self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
                              ctypes.byref(ctypes.c_int32(2)),
                              self._iparm.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)))
        self._iparm[7] = 0          # iparm(8): no iterative refinement (SPD Cholesky is exact enough)
        self._iparm[24] = 2         # iparm(25): parallel forward/backward substitution
        self._call(12, np.zeros(self.n))
        if self._iparm[29] != 0:    # iparm(30): a zero or negative pivot
            raise CoasterError("dynamics: the matrix to factorise is not positive definite "
                               "(is the model free to move as a rigid body?)")

    def _call(self, phase: int, b: np.ndarray) -> np.ndarray:
        b = np.asfortranarray(b, dtype=float)
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        self._lib.pardiso(
            self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(ctypes.c_int32(1)),
            ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(2)),
            ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
            self._a.ctypes.data_as(ctypes.c_void_p), self._ia.ctypes.data_as(i32),
            self._ja.ctypes.data_as(i32), None,
            ctypes.byref(ctypes.c_int32(1 if b.ndim == 1 else b.shape[1])),
            self._iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),
            b.ctypes.data_as(ctypes.c_void_p), x.ctypes.data_as(ctypes.c_void_p), ctypes.byref(err))
        if err.value == -4:
            raise CoasterError("dynamics: the matrix to factorise is not positive definite "
                               "(is the model free to move as a rigid body?)")
        if err.value != 0:
            raise CoasterError(f"dynamics: PARDISO error {err.value}")
        return x

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        if self._lib is None:
            return self._lu.solve(b)
        return np.ascontiguousarray(self._call(33, b))

    def __del__(self):
        if getattr(self, "_lib", None) is not None and hasattr(self, "_pt"):
            try:
                self._call(-1, np.zeros(self.n))
            except Exception:      # noqa: BLE001 - releasing memory at exit must not raise
                pass


def _mkl_pardiso():
    """The MKL runtime with pardiso/pardisoinit prototypes, or None without pypardiso."""
    global _MKL
    if _MKL is not False:
        return _MKL
    try:
        from pypardiso import PyPardisoSolver
        lib = PyPardisoSolver().libmkl
    except (ImportError, OSError):         # pragma: no cover
        _MKL = None
        return None
    vp, i32 = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32)
    lib.pardiso.argtypes = [ctypes.POINTER(ctypes.c_int64), i32, i32, i32, i32, i32, vp, i32, i32, i32,
                            i32, i32, i32, vp, vp, i32]
    lib.pardiso.restype = None
    lib.pardisoinit.argtypes = [ctypes.POINTER(ctypes.c_int64), i32, i32]
    lib.pardisoinit.restype = None
    _MKL = lib
    return lib


_MKL = False


# --------------------------------------------------------------------------- eigenproblem
def solve_modes(K, M, n_modes: int, shift_hz: float = 0.0, factor: SparseFactor | None = None):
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
            factor = SparseFactor(K - sigma * M if sigma else K)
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
    factor: SparseFactor | None = field(default=None, repr=False)   # of K, reused for static solves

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
                   shift_hz: float = 0.0) -> ModalResult:
    """Modes of the constrained beam: the first ``n_modes``, or all below ``f_max_hz``."""
    factor = None
    if system.n > DENSE_LIMIT:
        sigma = -(2 * np.pi * shift_hz) ** 2
        factor = SparseFactor(system.K - sigma * system.M if sigma else system.K)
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
    participation = None
    if all(ch in system.load_names for ch in ACCEL_CHANNELS):
        b = system.loads[:, system.load_index(ACCEL_CHANNELS)]
        participation = -(phi.T @ b)                # Gamma = phi^T M r, b = -M r
    labels, fractions = label_modes(system, phi)
    return ModalResult(omega, phi, labels, fractions, participation, system.total_mass,
                       factor if shift_hz == 0.0 else None)


# --------------------------------------------------------------------------- mode labels
def _section_rigid_fit(p: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid motion u ~ t + theta x (p - c) of one slice: (t, theta)."""
    c = p.mean(axis=0)
    r = p - c
    n = r.shape[0]
    A = np.zeros((3 * n, 6))
    A[0::3, 0] = A[1::3, 1] = A[2::3, 2] = 1.0
    # theta x r = (ty rz - tz ry, tz rx - tx rz, tx ry - ty rx)
    A[0::3, 4], A[0::3, 5] = r[:, 2], -r[:, 1]
    A[1::3, 3], A[1::3, 5] = -r[:, 2], r[:, 0]
    A[2::3, 3], A[2::3, 4] = r[:, 1], -r[:, 0]
    x, *_ = np.linalg.lstsq(A, u.reshape(-1), rcond=None)
    return x[:3], x[3:]


def classify_shape(points: np.ndarray, u: np.ndarray, n_slices: int = 24) -> np.ndarray:
    """Shares (axial, lateral, vertical, torsion, local) of a nodal displacement field (N, 3).

    The beam (x longitudinal, y lateral, z vertical) is cut into slices along x; in each slice
    a rigid cross-section motion is fitted. Axial: the mean u_x; lateral bending: u_y and the
    rotation about z; vertical bending: u_z and the rotation about y; torsion: the rotation
    about x; local: what the rigid sections do not explain (wall or plate modes).
    """
    x = points[:, 0]
    edges = np.linspace(x.min(), x.max(), n_slices + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_slices - 1)
    share = np.zeros(5)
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
        fit = t + np.cross(th, r)
        share[4] += np.sum((us - fit) ** 2)
    total = share.sum()
    return share / total if total > 0 else share


def label_modes(system: DynamicSystem, phi: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Automatic label of each mode shape (column of phi) and the category shares."""
    if system.points is None or system.disp_matrix is None:
        return ["unlabelled"] * phi.shape[1], np.zeros((phi.shape[1], 5))
    d = system.disp(phi)
    fr = np.array([classify_shape(system.points, d[:, k].reshape(-1, 3)) for k in range(phi.shape[1])])
    labels = [LABELS[4] if f[4] > 0.5 else LABELS[int(np.argmax(f[:4]))] for f in fr]
    return labels, fr


# --------------------------------------------------------------------------- output
def write_modes(out: Path, system: DynamicSystem, modal: ModalResult, vtu: bool = True) -> list[Path]:
    """modes.csv (frequency, label, effective masses), one VTU per mode shape and modes.pvd
    (the modes as ParaView time steps 1..n; ``coaster_mj.fem.vtk_io``)."""
    out = Path(out)
    rows = modal.table()
    keys = list(rows[0])
    lines = [",".join(keys)] + [",".join(_fmt(r[k]) for k in keys) for r in rows]
    paths = [out / "modes.csv"]
    paths[0].write_text("\n".join(lines) + "\n")
    if vtu and system.points is not None and system.cells is not None:
        from coaster_mj.fem.vtk_io import write_pvd, write_vtu
        disp = system.disp(modal.shapes)
        datasets = []
        for k in range(modal.n_modes):
            p = write_vtu(out / f"mode_{k + 1:02d}.vtu", system.points, system.cells,
                          {"mode_shape_per_sqrt_kg": disp[:, k].reshape(-1, 3)},   # mass-normalised
                          {"mode_number": k + 1, "frequency_hz": float(modal.freq_hz[k])})
            datasets.append({"file": p.name, "timestep": k + 1, "group": "modes",
                             "name": f"mode {k + 1}: {modal.freq_hz[k]:.1f} Hz"})
            paths.append(p)
        paths.append(write_pvd(out / "modes.pvd", datasets))
    return paths


def _fmt(v) -> str:
    return f"{v:.9g}" if isinstance(v, float) else str(v)


def beam_system(model) -> DynamicSystem:
    """The :class:`DynamicSystem` of a :class:`coaster_mj.fem.model.BeamModel` (docs/interfaces.md).

    Reduced free DOFs (pilot couplings and supports eliminated), consistent mass, the 13 load
    parameters of LOAD_PARAMS as load channels, displacements of every mesh node through the
    coupling matrix and the element-averaged nodal stresses of the static analysis.
    """
    from coaster_mj.fem.model import LOAD_PARAMS

    Tf = model.T[:, model.free].tocsr()
    n_nodes = model.mesh.n_nodes

    def stress_fn(U: np.ndarray) -> np.ndarray:
        return model.nodal_stress(Tf @ U).reshape(n_nodes * 6, -1)

    return DynamicSystem(K=model.Kff, M=model.Mff, loads=np.asarray(model.Bf), load_names=list(LOAD_PARAMS),
                         disp_matrix=Tf, points=model.mesh.nodes, stress_fn=stress_fn,
                         cells=[("hexahedron20", model.mesh.elements)], total_mass=model.beam_mass,
                         stress_mask=np.asarray(model.stress_mask, bool),
                         meta={"n_nodes": n_nodes, "n_elements": model.mesh.n_elements,
                               "stress_exclusion_m": float(getattr(model, "stress_exclusion", 0.0))})
