"""The full HHT-alpha transient solved in a block Krylov space of one factorisation of K (thesis §3.5, App. N).

The step equations of all DOFs are those of :func:`coaster_mj.fem.transient.full_transient`
(Hilber, Hughes & Taylor 1977; Chopra, Dynamics of Structures, Table 16.3.1); instead of one
forward/backward substitution per step they are solved by Galerkin projection on the Krylov
space of (c0 K^-1 M, K^-1 B~), on which the recursion runs in the eigen-coordinates of the
projected pencil (:func:`coaster_mj.fem.transient.integrate_hht`), with the error of the
steps measured on the full system and the space enriched until it is below a target.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.recording import TransientResult, record_reduced
from coaster_mj.fem.system import DynamicSystem
from coaster_mj.fem.transient import (
    Damping,
    augmented,
    check_times,
    hht_parameters,
    hotspot_node,
    integrate_hht,
    step_sizes,
)

_VERBOSE = False    # print the Krylov enrichment rounds (benchmarks)


def krylov_basis(system: DynamicSystem, factor: Factorization, B_aug: np.ndarray, c0: float,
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

    def __init__(self, system: DynamicSystem, factor: Factorization, B_aug: np.ndarray, c0: float,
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
                          meta: dict | None = None, factor: Factorization | None = None,
                          space: KrylovSpace | None = None, static_shapes: np.ndarray | None = None,
                          tol: float = 1e-12, res_tol: float = 1e-5, res_target: float = 1e-9,
                          n_checks: int | None = None, max_rounds: int = 8,
                          record: bool = True) -> TransientResult | KrylovSolution:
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
    ``static_shapes``: K^-1 B~ when already known. ``record`` False: the
    :class:`KrylovSolution`, whose :meth:`~KrylovSolution.record` gives the result.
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
            factor = Factorization(system.K)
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
    hs = hotspot_node(system, space.R, q_aug, stress_V @ C) if hotspot is None else int(hotspot)
    info = dict(space.info)
    info.update({"solver": "krylov", "hht_alpha": alpha, "factor_s": t_factor, "steps_s": t_steps,
                 "residual_max": res, "residual_checks": int(checks.size), "krylov_rounds": rounds,
                 "krylov_dim": space.dim, "n_dof": system.n})
    solution = KrylovSolution(system=system, t=t, q_aug=q_aug, X=X, CR=CR, Z=Z, C=C, R=space.R, psi=psi,
                              stress_V=stress_V, disp_V=disp_V, hotspot=hs, info=info, space=space,
                              seconds=time.perf_counter() - t_start)
    return solution if not record else solution.record(recorder_path, meta)


@dataclass
class KrylovSolution:
    """A full transient solved in its Krylov space, before its fields are reduced to the per-step
    maxima (:meth:`record`): the solve needs the factorisation, the recording only these arrays,
    so the two can run in different processes."""

    system: DynamicSystem
    t: np.ndarray
    q_aug: np.ndarray
    X: np.ndarray                   # (n_steps, r) the recursion's coordinates
    CR: np.ndarray                  # psi^T M R
    Z: np.ndarray                   # V -> Ritz vectors
    C: np.ndarray                   # R = V C
    R: np.ndarray                   # K^-1 B~
    psi: np.ndarray                 # Ritz vectors V Z
    stress_V: np.ndarray            # stress and displacement shapes of V
    disp_V: np.ndarray
    hotspot: int
    info: dict
    space: KrylovSpace
    seconds: float                  # the solve's wall time

    @property
    def hotspot_node(self) -> int:
        return self.hotspot

    def record(self, recorder_path: Path | None = None, meta: dict | None = None) -> TransientResult:
        """The per-step maxima and hot-spot tensors of the fields u = R q~ + psi d (streamed)."""
        t0 = time.perf_counter()
        shapes_stress = np.column_stack([self.stress_V @ self.C, self.stress_V @ self.Z])
        shapes_disp = np.column_stack([self.disp_V @ self.C, self.disp_V @ self.Z])
        Y = np.vstack([self.q_aug.T, (self.X - self.q_aug @ self.CR.T).T])
        rec = record_reduced(self.system, shapes_stress, shapes_disp, Y, self.t, self.hotspot, recorder_path, meta)
        wall = self.seconds + time.perf_counter() - t0
        result = TransientResult("full", None, self.t, rec.vm, rec.vm_node, rec.disp, rec.disp_node,
                                 self.hotspot, rec.tensor, wall, dict(self.info))
        result.space = self.space
        result.basis = (np.column_stack([self.R, self.psi]), Y)        # u_k = basis @ Y[:, k]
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
