"""Full transient analysis of the chassis beam and the per-step result stream (thesis §3.5, App. N).

Direct time integration of M u'' + C u' + K u = f0 + B q(t) by the HHT-alpha method
(Hilber, Hughes & Taylor 1977; alpha = 0 is Newmark's average acceleration, beta = 1/4,
gamma = 1/2, unconditionally stable, no numerical damping; -1/3 <= alpha < 0 damps the
high modes), in the total form of Chopra, Dynamics of Structures, Table 16.3.1:

    Khat u_{n+1} = (1+a) f_{n+1} - a f_n + M(...) + K(...),
    Khat = c0 M + (1+a) c1 C + (1+a) K,  c0 = 1/(beta dt^2), c1 = gamma/(beta dt),

with one factorisation of Khat for every step of a constant step size. Damping is Rayleigh
C = a_M M + b_K K (default none, as the thesis). The ride starts from the static equilibrium
of its first load (the car standing in the station), or from rest.

Results are not held as fields: every block of steps is reduced at once to the per-step
maximum von Mises stress (and its node), the maximum displacement magnitude (thesis
"nodal displacement sum", and its node) and the stress tensor at the hot-spot node, which are
streamed to a parquet file (:class:`StepRecorder`). The hot-spot node is chosen before the
run as the node of the largest quasi-static von Mises stress of the whole history, so all
methods (full, MSUP, mode acceleration) record the same point for the fatigue assessment.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

from coaster_mj.errors import CoasterError
from coaster_mj.fem.modal import STRESS_COMPONENTS, DynamicSystem, SparseFactor

_VERBOSE = False    # print the Krylov enrichment rounds (benchmarks)
REDUCED_BLOCK = 32  # steps per bound of the reduced-field maxima (ReducedField)
BLOCK = 32          # steps reduced together (one sparse x dense product instead of 32 matvecs)


# --------------------------------------------------------------------------- damping
@dataclass(frozen=True)
class Damping:
    """Rayleigh damping C = alpha_m M + beta_k K; modal ratio zeta(w) = alpha_m/(2w) + beta_k w/2."""

    alpha_m: float = 0.0
    beta_k: float = 0.0

    @classmethod
    def from_ratio(cls, zeta: float, f1_hz: float, f2_hz: float) -> Damping:
        """Rayleigh coefficients giving the ratio ``zeta`` at two frequencies."""
        w1, w2 = 2 * np.pi * f1_hz, 2 * np.pi * f2_hz
        return cls(2 * zeta * w1 * w2 / (w1 + w2), 2 * zeta / (w1 + w2))

    def zeta(self, omega: np.ndarray) -> np.ndarray:
        omega = np.asarray(omega, dtype=float)
        return self.alpha_m / (2 * omega) + self.beta_k * omega / 2

    @property
    def none(self) -> bool:
        return self.alpha_m == 0.0 and self.beta_k == 0.0


def hht_parameters(alpha: float) -> tuple[float, float]:
    """(beta, gamma) of HHT-alpha; alpha = 0: average acceleration (1/4, 1/2)."""
    if not -1.0 / 3.0 - 1e-12 <= alpha <= 0.0:
        raise CoasterError(f"transient: HHT alpha must lie in [-1/3, 0] (got {alpha})")
    return (1 - alpha) ** 2 / 4, 0.5 - alpha


# --------------------------------------------------------------------------- measures
_SQ2 = np.sqrt(2.0)


def vm_space(s: np.ndarray) -> np.ndarray:
    """Map stress rows (..., 6, k) to a space where von Mises is the Euclidean norm.

    vm^2 = 3/2 s:s with s the deviator: w = sqrt(3/2) (s_xx, s_yy, s_zz, sqrt2 xy, sqrt2 yz,
    sqrt2 zx), a linear map, so vm(sum y_j sigma_j) <= sum |y_j| vm(sigma_j).
    """
    m = (s[..., 0, :] + s[..., 1, :] + s[..., 2, :]) / 3.0
    w = np.empty_like(s)
    w[..., 0, :], w[..., 1, :], w[..., 2, :] = s[..., 0, :] - m, s[..., 1, :] - m, s[..., 2, :] - m
    w[..., 3:, :] = _SQ2 * s[..., 3:, :]
    return np.sqrt(1.5) * w


def _block_max(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column max and argmax of a (N, L) array of nodal values."""
    i = np.argmax(v, axis=0)
    return v[i, np.arange(v.shape[1])], i


class ReducedField:
    """A nodal field spanned by few shapes: value(node, t) = shapes[node] @ y(t).

    Per-step maxima over all (allowed) nodes, exact, without forming the field of every node at
    every step. The values are norms (von Mises is the Euclidean norm of a linear map of the
    stress, :func:`vm_space`), so within a block of steps around its middle step m
    |value(n, t) - value(n, m)| <= delta_n = sum_j c_nj max_t |y_j(t) - y_j(m)|  (c_nj = |shape_nj|),
    a small bound because the loads change little from step to step. Only the nodes whose
    value(n, m) + delta_n reaches the largest value(n, m) - delta_n can hold a step's maximum;
    those few are evaluated at every step of the block.
    """

    def __init__(self, shapes: np.ndarray, ncomp: int, von_mises: bool, mask: np.ndarray | None = None):
        n_rows, r = shapes.shape
        self.ncomp = ncomp
        self.raw = shapes.reshape(n_rows // ncomp, ncomp, r)
        norm = vm_space(self.raw) if von_mises else self.raw
        keep = np.arange(n_rows // ncomp) if mask is None else np.nonzero(np.asarray(mask, bool))[0]
        self.keep = keep                                            # nodes that may hold a maximum
        self.norm2d = np.ascontiguousarray(norm[keep].reshape(keep.size * ncomp, r))
        self.col_bound = np.sqrt(np.einsum("ncr,ncr->nr", norm[keep], norm[keep]))

    def _exact(self, local: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Values (n, L) at the kept nodes ``local`` (indices into keep)."""
        if local.size == self.keep.size:
            z = self.norm2d @ Y
        else:
            rows = (local[:, None] * self.ncomp + np.arange(self.ncomp)).ravel()
            z = self.norm2d[rows] @ Y
        z = z.reshape(local.size, self.ncomp, -1)
        return np.sqrt(np.einsum("ncl,ncl->nl", z, z))

    def set_scale(self, Y: np.ndarray) -> None:
        """Column scales of the history (RMS step increments) for the spectral-norm bound."""
        inc = np.sqrt(np.mean(np.diff(Y, axis=1) ** 2, axis=1)) if Y.shape[1] > 1 else np.ones(Y.shape[0])
        self.scale = np.where(inc > 0, inc, 1.0)
        A = self.norm2d.reshape(self.keep.size, self.ncomp, -1) * self.scale
        G = np.einsum("ncr,ndr->ncd", A, A)                        # (n, c, c)
        self.spec = np.sqrt(np.clip(np.linalg.eigvalsh(G)[:, -1], 0.0, None))   # |A_n diag(s)|_2

    def block_max(self, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mid = Y.shape[1] // 2
        all_nodes = np.arange(self.keep.size)
        v_mid = self._exact(all_nodes, Y[:, mid:mid + 1])[:, 0]
        dY = Y - Y[:, mid:mid + 1]
        delta = self.col_bound @ np.abs(dY).max(axis=1)            # triangle inequality
        if getattr(self, "spec", None) is not None:                # |A dy| <= |A D|_2 |D^-1 dy|
            delta = np.minimum(delta, self.spec * np.linalg.norm(dY / self.scale[:, None], axis=0).max())
        lower = (v_mid - delta).max()                               # below every step's maximum
        cand = np.nonzero(v_mid + delta >= lower * (1 - 1e-12))[0]
        val = self._exact(cand, Y)
        vmax, i = _block_max(val)
        return vmax, self.keep[cand[i]]

    def at(self, node: int, Y: np.ndarray) -> np.ndarray:
        """The raw field vector at one node for each step: (L, ncomp)."""
        return (self.raw[node] @ Y).T


# --------------------------------------------------------------------------- the stream
STEP_COLUMNS = ["step", "t", "sigma_vm_max_pa", "vm_node", "disp_max_m", "disp_node"] + \
    [f"hotspot_s{c}" for c in STRESS_COMPONENTS]
# "-": a count or index (node numbers of the mesh, step index)
STEP_UNITS = {"step": "-", "t": "s", "sigma_vm_max_pa": "Pa", "vm_node": "-", "disp_max_m": "m", "disp_node": "-",
              **{f"hotspot_s{c}": "Pa" for c in STRESS_COMPONENTS}}


class StepRecorder:
    """Per-step results, streamed to ``path`` (parquet) block by block; small arrays kept."""

    def __init__(self, n_steps: int, hotspot: int, path: Path | None = None, meta: dict | None = None):
        self.hotspot = int(hotspot)
        self.path = Path(path) if path else None
        self.vm = np.full(n_steps, np.nan)
        self.vm_node = np.zeros(n_steps, dtype=np.int64)
        self.disp = np.full(n_steps, np.nan)
        self.disp_node = np.zeros(n_steps, dtype=np.int64)
        self.tensor = np.full((n_steps, 6), np.nan)
        self._writer = None
        self._meta = meta or {}

    def add(self, idx: np.ndarray, t: np.ndarray, vm, vm_node, disp, disp_node, tensor) -> None:
        self.vm[idx], self.vm_node[idx] = vm, vm_node
        self.disp[idx], self.disp_node[idx] = disp, disp_node
        self.tensor[idx] = tensor
        if self.path is not None:
            self._write(idx, t)

    def _write(self, idx, t) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        from coaster_mj.io import on_time_grid, parquet_schema

        # t as step index x dt_s where the steps are on that grid (exact, joinable on t)
        t = on_time_grid(np.asarray(t, dtype=float), float(self._meta.get("dt_s") or 0.0))
        cols = {"step": idx.astype(np.int64), "t": t,
                "sigma_vm_max_pa": self.vm[idx], "vm_node": self.vm_node[idx],
                "disp_max_m": self.disp[idx], "disp_node": self.disp_node[idx]}
        for k, c in enumerate(STRESS_COMPONENTS):
            cols[f"hotspot_s{c}"] = self.tensor[idx, k]
        if self._writer is None:
            self._schema = parquet_schema(
                [(k, pa.int64() if v.dtype.kind == "i" else pa.float64()) for k, v in cols.items()],
                STEP_UNITS, {"hotspot_node": self.hotspot, **self._meta}, base=self.path.parent)
            self._writer = pq.ParquetWriter(self.path, self._schema)
        self._writer.write_table(pa.table(cols, schema=self._schema))

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


@dataclass
class TransientResult:
    """Per-step maxima of one analysis (full, MSUP or mode acceleration)."""

    method: str
    n_modes: int | None
    t: np.ndarray
    sigma_vm_max: np.ndarray
    vm_node: np.ndarray
    disp_max: np.ndarray
    disp_node: np.ndarray
    hotspot_node: int
    hotspot_stress: np.ndarray        # (n_steps, 6)
    wall_s: float
    info: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.method if self.n_modes is None else f"{self.method}-{self.n_modes}"

    def summary(self) -> dict:
        i = int(np.argmax(self.sigma_vm_max))
        j = int(np.argmax(self.disp_max))
        return {"method": self.method, "n_modes": self.n_modes, "n_steps": int(self.t.size),
                "sigma_vm_max_pa": float(self.sigma_vm_max[i]), "t_sigma_vm_max_s": float(self.t[i]),
                "node_sigma_vm_max": int(self.vm_node[i]),
                "disp_max_m": float(self.disp_max[j]), "t_disp_max_s": float(self.t[j]),
                "hotspot_node": self.hotspot_node, "wall_s": self.wall_s, **self.info}


# --------------------------------------------------------------------------- helpers
def load_vectors(system: DynamicSystem, q: np.ndarray) -> np.ndarray:
    """f = f0 + B q for rows of q (k, nb): (n, k)."""
    f = system.loads @ np.atleast_2d(q).T
    if system.f0 is not None:
        f = f + system.f0[:, None]
    return f


def augmented(system: DynamicSystem, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Load basis with f0 as an extra column of coefficient 1: (B~ (n, nb+1), q~ (ns, nb+1))."""
    f0 = system.f0 if system.f0 is not None else np.zeros(system.n)
    return np.column_stack([system.loads, f0]), np.column_stack([q, np.ones(q.shape[0])])


def static_solutions(system: DynamicSystem, rhs: np.ndarray, factor: SparseFactor | None = None,
                     precond: SparseFactor | None = None) -> np.ndarray:
    """K^-1 rhs (n, k): with a factor of K, or by CG preconditioned with a factor of Khat.

    Khat = K + c0 M differs from K only by the mass term, which the stiff modes of the beam
    barely see (c0 << w1^2 at the ride's step sizes), so CG converges in a few iterations.
    """
    rhs = np.asarray(rhs, dtype=float).reshape(system.n, -1)
    if factor is not None:
        return factor.solve(rhs).reshape(rhs.shape)
    if precond is None:
        return SparseFactor(system.K).solve(rhs).reshape(rhs.shape)
    op = spla.LinearOperator(system.K.shape, matvec=precond.solve, dtype=float)
    out = np.zeros_like(rhs)
    for j in range(rhs.shape[1]):
        nb = np.linalg.norm(rhs[:, j])
        if nb == 0.0:
            continue
        x, info = spla.cg(system.K, rhs[:, j], M=op, rtol=1e-12, atol=0.0, maxiter=500)
        if info != 0:
            raise CoasterError("transient: static solution did not converge (CG preconditioned by Khat)")
        out[:, j] = x
    return out


def hotspot_node(system: DynamicSystem, R: np.ndarray, q_aug: np.ndarray,
                 stress_R: np.ndarray | None = None) -> int:
    """Node of the largest quasi-static von Mises stress over the history.

    R: static solutions K^-1 B~ (n, nb+1) (or their stresses ``stress_R``); q_aug: (ns, nb+1).
    """
    field_ = ReducedField(system.stress(R) if stress_R is None else stress_R, 6, von_mises=True,
                          mask=system.stress_mask)
    best, node = -1.0, 0
    for s in range(0, q_aug.shape[0], BLOCK):
        v, nodes = field_.block_max(q_aug[s:s + BLOCK].T)
        k = int(np.argmax(v))
        if v[k] > best:
            best, node = float(v[k]), int(nodes[k])
    return node


def check_times(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise CoasterError("transient: the load history needs at least two time points")
    bad = np.nonzero(np.diff(t) <= 0.0)[0]
    if bad.size:
        i = int(bad[0])
        raise CoasterError(f"transient: time steps must increase (t[{i}] = {t[i]:.9g} s, "
                           f"t[{i + 1}] = {t[i + 1]:.9g} s)")
    return t


def step_sizes(t: np.ndarray) -> np.ndarray:
    """Step sizes, snapped to a common value when they differ only by rounding (1e-9 relative)."""
    dt = np.diff(t)
    d0 = np.median(dt)
    return np.where(np.abs(dt - d0) <= 1e-9 * d0, d0, dt)


# --------------------------------------------------------------------------- full transient
def full_transient(system: DynamicSystem, t: np.ndarray, q: np.ndarray, damping: Damping | None = None,
                   alpha: float = 0.0, initial: str = "static", recorder_path: Path | None = None,
                   hotspot: int | None = None, meta: dict | None = None,
                   max_step_sizes: int = 4) -> TransientResult:
    """Direct HHT-alpha / Newmark integration of the full system, streamed per step."""
    t0_wall = time.perf_counter()
    t = check_times(t)
    q = np.asarray(q, dtype=float).reshape(t.size, -1)
    if initial not in ("static", "rest"):
        raise CoasterError(f"transient: initial condition '{initial}' is not 'static' or 'rest'")
    damping = damping or Damping()
    beta, gamma = hht_parameters(alpha)
    dts = step_sizes(t)
    uniq = np.unique(dts)
    if uniq.size > max_step_sizes:
        raise CoasterError(f"transient: {uniq.size} different step sizes; resample the history "
                           "to a constant step (--dt)")
    K, M = system.K, system.M
    am, bk = damping.alpha_m, damping.beta_k
    factors = {}
    for d in uniq:
        c0, c1 = 1 / (beta * d * d), gamma / (beta * d)
        khat = (c0 + (1 + alpha) * c1 * am) * M + (1 + alpha) * (1 + c1 * bk) * K
        factors[d] = SparseFactor(khat.tocsr())
    t_factor = time.perf_counter() - t0_wall
    B_aug, q_aug = augmented(system, q)
    R = static_solutions(system, B_aug, precond=factors[uniq[0]])            # quasi-static shapes
    hs = hotspot_node(system, R, q_aug) if hotspot is None else int(hotspot)
    u = R @ q_aug[0] if initial == "static" else np.zeros(system.n)
    v = np.zeros(system.n)
    f_prev = B_aug @ q_aug[0]
    a = np.zeros(system.n) if initial == "static" else SparseFactor(M).solve(f_prev - K @ u)
    rec = StepRecorder(t.size, hs, recorder_path, meta)
    Ublock, idx_block = [u.copy()], [0]
    for n in range(t.size - 1):
        d = dts[n]
        c0, c1, c2, c3 = 1 / (beta * d * d), gamma / (beta * d), 1 / (beta * d), 1 / (2 * beta) - 1
        g1, g2 = 1 - gamma / beta, d * (1 - gamma / (2 * beta))
        f_next = B_aug @ q_aug[n + 1]
        rhs = (1 + alpha) * f_next - alpha * f_prev
        mvec = c0 * u + c2 * v + c3 * a
        if am:
            mvec += (1 + alpha) * am * (c1 * u - g1 * v - g2 * a) + alpha * am * v
        kvec = alpha * u
        if bk:
            kvec = kvec + (1 + alpha) * bk * (c1 * u - g1 * v - g2 * a) + alpha * bk * v
        rhs += M @ mvec
        if alpha or bk:
            rhs += K @ kvec
        u_new = factors[d].solve(rhs)
        a_new = c0 * (u_new - u) - c2 * v - c3 * a
        v = v + d * ((1 - gamma) * a + gamma * a_new)
        u, a, f_prev = u_new, a_new, f_next
        Ublock.append(u.copy())
        idx_block.append(n + 1)
        if len(Ublock) == BLOCK or n == t.size - 2:
            _reduce_full(system, rec, np.array(idx_block), t, np.column_stack(Ublock))
            Ublock, idx_block = [], []
    rec.close()
    wall = time.perf_counter() - t0_wall
    return TransientResult("full", None, t, rec.vm, rec.vm_node, rec.disp, rec.disp_node, hs,
                           rec.tensor, wall, {"hht_alpha": alpha, "factor_s": t_factor,
                                              "n_dof": system.n})


def write_fields(out_dir: Path, system: DynamicSystem, result: TransientResult, every: int,
                 steps=None, prefix: str | None = None, config: int | None = None) -> list[Path]:
    """Full fields of every ``every``-th step (or of the given ``steps``) as VTU, only when
    asked: displacement_m, displacement_magnitude_m, von_mises_pa at the nodes; field data
    step, t_s (and config). ``prefix`` default ``field_<method>``; the file name ends in the
    step index.

    Needs a result in reduced coordinates (Krylov full transient, MSUP, mode acceleration).
    """
    from coaster_mj.fem.vtk_io import write_vtu

    basis = getattr(result, "basis", None)
    if basis is None or system.cells is None:
        raise CoasterError("transient: full fields need the Krylov or modal solution and a mesh")
    Ub, Y = basis
    out = []
    steps = range(0, result.t.size, max(1, int(every))) if steps is None else steps
    for k in steps:
        u = Ub @ Y[:, k]
        vm = np.linalg.norm(vm_space(system.stress(u).reshape(-1, 6, 1)), axis=1)[:, 0]
        d = system.disp(u).reshape(-1, 3)
        fd = {"step": int(k), "t_s": float(result.t[k])}
        if config is not None:
            fd["config"] = int(config)
        p = Path(out_dir) / f"{prefix or f'field_{result.name}'}_{k:05d}.vtu"
        out.append(write_vtu(p, system.points, system.cells,
                             {"displacement_m": d, "displacement_magnitude_m": np.linalg.norm(d, axis=1),
                              "von_mises_pa": vm}, fd))
    return out


def write_worst_field(out_dir: Path, system: DynamicSystem, result: TransientResult, config: int) -> dict:
    """The field at the step of the largest von Mises stress (the transient's worst instant):
    ``field_worst_<step>.vtu`` and ``field_worst.pvd`` (one time step at t of that instant)."""
    from coaster_mj.fem.vtk_io import write_pvd

    k = int(np.argmax(result.sigma_vm_max))
    p = write_fields(out_dir, system, result, 1, steps=[k], prefix="field_worst", config=config)[0]
    write_pvd(Path(out_dir) / "field_worst.pvd",
              [{"file": p.name, "timestep": float(result.t[k]), "group": f"config_{config}",
                "name": f"config {config}, {result.name}, worst instant t = {result.t[k]:.2f} s"}])
    return {"file": p.name, "collection": "field_worst.pvd", "step": k, "t_s": float(result.t[k]),
            "sigma_vm_max_pa": float(result.sigma_vm_max[k])}


def _reduce_full(system: DynamicSystem, rec: StepRecorder, idx: np.ndarray, t: np.ndarray,
                 U: np.ndarray) -> None:
    s = system.stress(U)                                         # (6N, L)
    L = U.shape[1]
    s3 = s.reshape(-1, 6, L)
    vm_all = np.linalg.norm(vm_space(s3), axis=1)
    if system.stress_mask is not None:
        vm_all[~system.stress_mask] = -np.inf
    vm, vm_node = _block_max(vm_all)
    d = np.linalg.norm(system.disp(U).reshape(-1, 3, L), axis=1)
    dmax, dnode = _block_max(d)
    rec.add(idx, t[idx], vm, vm_node, dmax, dnode, s3[rec.hotspot].T)


# --------------------------------------------------------------------------- reduced coordinates
def integrate_hht(omega: np.ndarray, zeta: np.ndarray, t: np.ndarray, P: np.ndarray,
                  x0: np.ndarray, v0: np.ndarray, a0: np.ndarray, alpha: float = 0.0,
                  states: bool = False):
    """HHT-alpha / Newmark on uncoupled unit-mass equations: the algebra of :func:`full_transient`.

    Returns X (ns, m), or (X, V, A) with ``states``.
    """
    beta, gamma = hht_parameters(alpha)
    omega = np.asarray(omega, dtype=float)
    cdamp = 2 * np.broadcast_to(np.asarray(zeta, dtype=float), omega.shape) * omega
    k = omega ** 2
    dts = step_sizes(t)
    X, V, A = (np.empty_like(P, dtype=float) for _ in range(3))
    x, v, a = (np.array(z, dtype=float) for z in (x0, v0, a0))
    X[0], V[0], A[0] = x, v, a
    for n in range(P.shape[0] - 1):
        d = dts[n]
        c0, c1, c2, c3 = 1 / (beta * d * d), gamma / (beta * d), 1 / (beta * d), 1 / (2 * beta) - 1
        g1, g2 = 1 - gamma / beta, d * (1 - gamma / (2 * beta))
        khat = c0 + (1 + alpha) * c1 * cdamp + (1 + alpha) * k
        rhs = ((1 + alpha) * P[n + 1] - alpha * P[n] + alpha * (k * x + cdamp * v)
               + c0 * x + c2 * v + c3 * a + (1 + alpha) * cdamp * (c1 * x - g1 * v - g2 * a))
        x_new = rhs / khat
        a_new = c0 * (x_new - x) - c2 * v - c3 * a
        v = v + d * ((1 - gamma) * a + gamma * a_new)
        x, a = x_new, a_new
        X[n + 1], V[n + 1], A[n + 1] = x, v, a
    return (X, V, A) if states else X


def record_reduced(system: DynamicSystem, stress_shapes: np.ndarray, disp_shapes: np.ndarray,
                   Y: np.ndarray, t: np.ndarray, hotspot: int, path=None, meta=None) -> StepRecorder:
    """Per-step maxima of the fields stress_shapes @ Y and disp_shapes @ Y, streamed."""
    fs = ReducedField(stress_shapes, 6, von_mises=True, mask=system.stress_mask)
    fd = ReducedField(disp_shapes, 3, von_mises=False)
    fs.set_scale(Y)
    fd.set_scale(Y)
    rec = StepRecorder(t.size, hotspot, path, meta)
    for s in range(0, t.size, REDUCED_BLOCK):
        idx = np.arange(s, min(s + REDUCED_BLOCK, t.size))
        Yb = Y[:, idx]
        vm, vm_node = fs.block_max(Yb)
        dmax, dnode = fd.block_max(Yb)
        rec.add(idx, t[idx], vm, vm_node, dmax, dnode, fs.at(hotspot, Yb))
    rec.close()
    return rec


# --------------------------------------------------------------------------- Krylov solver
def krylov_basis(system: DynamicSystem, factor: SparseFactor, B_aug: np.ndarray, c0: float,
                 tol: float = 1e-12, max_blocks: int = 60,
                 R: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """M-orthonormal block Krylov basis V of (A = c0 K^-1 M, K^-1 B~) and the static shapes K^-1 B~.

    Every Newmark/HHT iterate of a static start lies in span{A^j K^-1 B~}: the step operator is
    Khat^-1 = (K + c0 M)^-1 = sum_j (-A)^j K^-1 (c0 = 1/(beta dt^2)), a series that converges
    like (c0/w_1^2)^j when the step is long compared with the first period over pi, as the
    ride's 0.25 s and 0.01 s steps are for this beam. The powers A^j R (R = K^-1 B~, columns
    M-normalised) are generated and their part outside the space is added (M-orthonormalised)
    until it is below ``tol``: the space then holds every term of the series that matters.
    """
    R = factor.solve(B_aug).reshape(system.n, -1) if R is None else R
    M = system.M
    norms = np.sqrt(np.einsum("ij,ij->j", R, M @ R))
    W = R[:, norms > 0] / norms[norms > 0]
    V = np.zeros((system.n, 0))
    MV = np.zeros((system.n, 0))
    defect, blocks = np.inf, 0
    for blocks in range(1, max_blocks + 1):  # noqa: B007 - the count is reported
        X = _m_orthogonalize(W, V, MV)
        MX = M @ X
        lam, Q = np.linalg.eigh(0.5 * (X.T @ MX + (X.T @ MX).T))
        defect = float(np.sqrt(max(lam.max(), 0.0)))
        if defect < tol:
            break
        keep = lam > max(tol ** 2, 1e-26 * lam.max())
        Xn = _m_orthogonalize((X @ Q[:, keep]) / np.sqrt(lam[keep]), V, MV)   # again: round-off
        Xn = np.linalg.solve(np.linalg.cholesky(Xn.T @ (M @ Xn)), Xn.T).T      # M-orthonormal
        V = np.column_stack([V, Xn])
        MV = np.column_stack([MV, M @ Xn])
        if V.shape[1] >= system.n:                                           # the whole space
            defect = 0.0
            break
        W = c0 * factor.solve(M @ W).reshape(system.n, -1)                   # next power A^j R
    else:
        raise CoasterError(f"transient: the Krylov basis did not converge in {max_blocks} blocks "
                           f"(defect {defect:.2e}): the step is too short for it; use solver='direct'")
    return V, R, {"krylov_dim": int(V.shape[1]), "krylov_blocks": blocks, "krylov_defect": defect}


def _m_orthogonalize(X: np.ndarray, V: np.ndarray, MV: np.ndarray) -> np.ndarray:
    """X minus its M-projection on the M-orthonormal V, twice (Kahan-Parlett: twice is enough)."""
    for _ in range(2):
        X = X - V @ (MV.T @ X)
    return X


class KrylovSpace:
    """The Krylov space of one model, load basis and step size, reused for every configuration.

    It depends on K, M, the load channels and c0 only (not on the history), so the four
    configurations share it and its stress shapes; enrichments made for one history stay.
    """

    def __init__(self, system: DynamicSystem, factor: SparseFactor, B_aug: np.ndarray, c0: float,
                 tol: float = 1e-12, R: np.ndarray | None = None):
        self.system, self.factor, self.B_aug, self.c0 = system, factor, B_aug, c0
        self.V, self.R, self.info = krylov_basis(system, factor, B_aug, c0, tol, R=R)
        self._stress = np.zeros((0, 0))
        self._disp = np.zeros((0, 0))

    @property
    def dim(self) -> int:
        return self.V.shape[1]

    def enrich(self, E: np.ndarray) -> None:
        self.V = _enrich(self.system, self.V, E)

    def shapes(self) -> tuple[np.ndarray, np.ndarray]:
        """Stress (6N, r) and displacement (3N, r) shapes of V, computed once per column."""
        k = self._stress.shape[1] if self._stress.size else 0
        if k < self.dim:
            new = self.V[:, k:]
            s, d = self.system.stress(new), self.system.disp(new)
            self._stress = s if k == 0 else np.column_stack([self._stress, s])
            self._disp = d if k == 0 else np.column_stack([self._disp, d])
        return self._stress, self._disp


def full_transient_krylov(system: DynamicSystem, t: np.ndarray, q: np.ndarray,
                          damping: Damping | None = None, alpha: float = 0.0,
                          recorder_path: Path | None = None, hotspot: int | None = None,
                          meta: dict | None = None, factor: SparseFactor | None = None,
                          space: KrylovSpace | None = None, static_shapes: np.ndarray | None = None,
                          tol: float = 1e-12, res_tol: float = 1e-5, res_target: float = 1e-9,
                          n_checks: int | None = None, max_rounds: int = 8) -> TransientResult:
    """The full HHT/Newmark transient from the static start, every step solved in a Krylov space.

    The step equations of all DOFs are those of :func:`full_transient`; instead of one
    forward/backward substitution per step they are solved by Galerkin projection on a block
    Krylov space of the factorisation of K (:func:`krylov_basis`), on which the HHT recursion
    runs in the eigen-coordinates of the projected pencil (the same algebra). The error of the
    steps is then measured on the full system: at ``n_checks`` steps spread over the history
    and the last one, the residual r of the full step equation gives the energy-norm error
    |e| = sqrt(r^T K^-1 r) (an upper bound of the Khat-norm error) relative to |u| = sqrt(u^T rhs);
    while it exceeds ``res_target`` the space is enriched with these e and the recursion rerun
    (at most ``max_rounds`` times, or until two rounds gain less than a factor 2); an error
    above ``res_tol`` then is refused.
    ``info['residual_max']`` is the final error (measured on the default beam: ~1e-10 at the
    thesis's 0.25 s steps, a few 1e-6 at 0.01 s, where the Newmark response of the many modes
    with w dt ~ 10 is not quite in any small space; ``res_tol`` 1e-5 accepts that). ``space``: a :class:`KrylovSpace` to reuse;
    ``static_shapes``: K^-1 B~ when already known.
    """
    t_start = time.perf_counter()
    t = check_times(t)
    q = np.asarray(q, dtype=float).reshape(t.size, -1)
    damping = damping or Damping()
    beta, gamma = hht_parameters(alpha)
    dts = step_sizes(t)
    c0 = 1 / (beta * dts.min() ** 2)
    B_aug, q_aug = augmented(system, q)
    t_factor = 0.0
    if space is None or space.c0 < c0 or space.B_aug.shape != B_aug.shape:
        if factor is None:
            factor = SparseFactor(system.K)
            t_factor = time.perf_counter() - t_start
        space = KrylovSpace(system, factor, B_aug, c0, tol, R=static_shapes)
    factor = space.factor
    if n_checks is None:                     # 12 for the thesis's 401 steps, up to 32 for 0.01 s
        n_checks = int(np.clip(t.size // 300, 12, 32))
    checks = np.unique(np.linspace(1, t.size - 1, min(n_checks, t.size - 1)).astype(int))
    history: list[float] = []
    for rounds in range(1, max_rounds + 1):  # noqa: B007 - the count is reported
        V = space.V
        KV = system.K @ V
        w2, Z = np.linalg.eigh(0.5 * (V.T @ KV + (V.T @ KV).T))         # V^T M V = I
        omega = np.sqrt(np.clip(w2, 0.0, None))
        psi = V @ Z                                                       # Ritz vectors
        Pb = psi.T @ B_aug
        P = q_aug @ Pb.T
        X, Xd, Xdd = integrate_hht(omega, damping.zeta(omega), t, P, P[0] / w2, np.zeros(w2.size),
                                   np.zeros(w2.size), alpha, states=True)
        r, rhs = (np.column_stack(x) for x in zip(*[
            _step_residual(system, psi, X, Xd, Xdd, B_aug, q_aug, dts, n, alpha, beta, gamma, damping)
            for n in checks], strict=True))
        E = factor.solve(r).reshape(system.n, -1)           # error estimate K^-1 r >= Khat^-1 r
        U = psi @ X[checks].T
        # energy norms: |e|^2 = r^T Khat^-1 r <= r^T K^-1 r (conservative); |u|^2 = u^T Khat u = u^T rhs
        err = np.sqrt(np.abs(np.einsum("ij,ij->j", r, E))
                      / np.maximum(np.abs(np.einsum("ij,ij->j", U, rhs)), 1e-300))
        res = float(err.max())
        history.append(res)
        if _VERBOSE:
            print(f"krylov round {rounds}: dim {space.dim}, error {res:.2e}", flush=True)
        stalled = len(history) >= 3 and res > 0.5 * history[-3]       # no gain in two rounds
        if res <= res_target or rounds == max_rounds or (stalled and res <= res_tol):
            break
        space.enrich(E[:, err > res_target])
    if res > res_tol:
        raise CoasterError(f"transient: Krylov solution error {res:.1e} above {res_tol:g} after "
                           f"{rounds} rounds; use solver='direct'")
    t_steps = time.perf_counter() - t_start - t_factor
    # fields: u = R q~ + psi d, d = x - (psi^T M R) q~ = deviation from the quasi-static solution
    CR = Pb / w2[:, None]                                             # psi^T M R = W^-2 psi^T B~
    stress_V, disp_V = space.shapes()
    C = V.T @ (system.M @ space.R)                                    # R = V C
    stress_R, disp_R = stress_V @ C, disp_V @ C
    hs = hotspot_node(system, space.R, q_aug, stress_R) if hotspot is None else int(hotspot)
    shapes_stress = np.column_stack([stress_R, stress_V @ Z])
    shapes_disp = np.column_stack([disp_R, disp_V @ Z])
    Y = np.vstack([q_aug.T, (X - q_aug @ CR.T).T])
    rec = record_reduced(system, shapes_stress, shapes_disp, Y, t, hs, recorder_path, meta)
    wall = time.perf_counter() - t_start
    info = dict(space.info)
    info.update({"solver": "krylov", "hht_alpha": alpha, "factor_s": t_factor, "steps_s": t_steps,
                 "residual_max": res, "residual_checks": int(checks.size), "krylov_rounds": rounds,
                 "krylov_dim": space.dim, "n_dof": system.n})
    result = TransientResult("full", None, t, rec.vm, rec.vm_node, rec.disp, rec.disp_node, hs,
                             rec.tensor, wall, info)
    result.space = space
    result.basis = (np.column_stack([space.R, psi]), Y)        # u_k = basis @ Y[:, k]
    return result


def _enrich(system: DynamicSystem, V: np.ndarray, E: np.ndarray) -> np.ndarray:
    """V with the M-orthonormalised new directions E appended."""
    MV = system.M @ V
    X = _m_orthogonalize(E, V, MV)
    lam, Q = np.linalg.eigh(X.T @ (system.M @ X))
    keep = lam > 1e-24 * max(lam.max(), 1e-300)
    X = _m_orthogonalize((X @ Q[:, keep]) / np.sqrt(lam[keep]), V, MV)
    X = np.linalg.solve(np.linalg.cholesky(X.T @ (system.M @ X)), X.T).T
    return np.column_stack([V, X])


def _step_residual(system, psi, X, Xd, Xdd, B_aug, q_aug, dts, n, alpha, beta, gamma, damping):
    """Residual and right-hand side of the full HHT step equation n-1 -> n (Khat u_n = rhs)."""
    d = dts[n - 1]
    c0, c1, c2, c3 = 1 / (beta * d * d), gamma / (beta * d), 1 / (beta * d), 1 / (2 * beta) - 1
    g1, g2 = 1 - gamma / beta, d * (1 - gamma / (2 * beta))
    am, bk = damping.alpha_m, damping.beta_k
    u_new = psi @ X[n]
    u, v, a = psi @ X[n - 1], psi @ Xd[n - 1], psi @ Xdd[n - 1]
    M, K = system.M, system.K
    lhs = (c0 + (1 + alpha) * c1 * am) * (M @ u_new) + (1 + alpha) * (1 + c1 * bk) * (K @ u_new)
    mvec = c0 * u + c2 * v + c3 * a + (1 + alpha) * am * (c1 * u - g1 * v - g2 * a) + alpha * am * v
    kvec = alpha * u + (1 + alpha) * bk * (c1 * u - g1 * v - g2 * a) + alpha * bk * v
    rhs = (1 + alpha) * (B_aug @ q_aug[n]) - alpha * (B_aug @ q_aug[n - 1]) + M @ mvec + K @ kvec
    return lhs - rhs, rhs
