"""Direct HHT-alpha transient of the chassis beam and its shared step algebra (thesis §3.5, App. N).

Direct time integration of M u'' + C u' + K u = f0 + B q(t) by the HHT-alpha method
(Hilber, Hughes & Taylor 1977; alpha = 0 is Newmark's average acceleration, beta = 1/4,
gamma = 1/2, unconditionally stable, no numerical damping; -1/3 <= alpha < 0 damps the
high modes), in the total form of Chopra, Dynamics of Structures, Table 16.3.1:

    Khat u_{n+1} = (1+a) f_{n+1} - a f_n + M(...) + K(...),
    Khat = c0 M + (1+a) c1 C + (1+a) K,  c0 = 1/(beta dt^2), c1 = gamma/(beta dt),

with one factorisation of Khat for every step of a constant step size. Damping is Rayleigh
C = a_M M + b_K K (default none, as the thesis). The ride starts from the static equilibrium
of its first load (the car standing in the station), or from rest.
:func:`integrate_hht` runs the same algebra on uncoupled unit-mass (modal or Ritz) equations.

The results are reduced per step by :mod:`coaster_mj.fem.recording`. The hot-spot node is
chosen before the run as the node of the largest quasi-static von Mises stress of the whole
history (:func:`hotspot_node`), so all methods (full, Krylov, MSUP, mode acceleration) record
the same point for the fatigue assessment. The Krylov-space solution of the same step
equations is :mod:`coaster_mj.fem.krylov`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

from coaster_mj.errors import CoasterError
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.recording import ReducedField, StepRecorder, TransientResult, reduce_full
from coaster_mj.fem.system import DynamicSystem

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


def static_solutions(system: DynamicSystem, rhs: np.ndarray, factor: Factorization | None = None,
                     precond: Factorization | None = None) -> np.ndarray:
    """K^-1 rhs (n, k): with a factor of K, or by CG preconditioned with a factor of Khat.

    Khat = K + c0 M differs from K only by the mass term, which the stiff modes of the beam
    barely see (c0 << w1^2 at the ride's step sizes), so CG converges in a few iterations.
    """
    rhs = np.asarray(rhs, dtype=float).reshape(system.n, -1)
    if factor is not None:
        return factor.solve(rhs).reshape(rhs.shape)
    if precond is None:
        return Factorization(system.K).solve(rhs).reshape(rhs.shape)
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
        factors[d] = Factorization(khat.tocsr())
    t_factor = time.perf_counter() - t0_wall
    B_aug, q_aug = augmented(system, q)
    R = static_solutions(system, B_aug, precond=factors[uniq[0]])            # quasi-static shapes
    hs = hotspot_node(system, R, q_aug) if hotspot is None else int(hotspot)
    u = R @ q_aug[0] if initial == "static" else np.zeros(system.n)
    v = np.zeros(system.n)
    f_prev = B_aug @ q_aug[0]
    a = np.zeros(system.n) if initial == "static" else Factorization(M).solve(f_prev - K @ u)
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
            reduce_full(system, rec, np.array(idx_block), t, np.column_stack(Ublock))
            Ublock, idx_block = [], []
    rec.close()
    wall = time.perf_counter() - t0_wall
    return TransientResult("full", None, t, rec.vm, rec.vm_node, rec.disp, rec.disp_node, hs,
                           rec.tensor, wall, {"hht_alpha": alpha, "factor_s": t_factor,
                                              "n_dof": system.n})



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


