"""Mode superposition and mode acceleration (thesis §3.6.2, Tables 3.7-3.8, O.1-O.2).

Modal coordinates eta (u ~ Phi eta, Phi mass-normalised) obey uncoupled equations
eta_k'' + 2 zeta_k w_k eta_k' + w_k^2 eta_k = phi_k^T f(t) = p_k(t). The load channels are
linear between samples, so each equation is integrated exactly for piecewise-linear load
(Nigam & Jennings 1969; Chopra, Dynamics of Structures §5.2): the step maps (eta, eta') by the
free response of the deviation from the particular solution of the linear load,
x_p = p/w^2 - 2 zeta p'/w^3. An HHT/Newmark option on the same modal equations reproduces the
full direct integration exactly when all modes are kept (a check of both codes).

Plain truncation (``msup``) misses the static contribution of the discarded modes, which
hurts stresses most (§3.6.2: 3 modes -30 % on sigma_max). The mode-acceleration method
(``msup-ma``; Williams 1945, Craig & Kurdila §13.6) adds it back exactly:
u = Phi eta + [K^-1 f(t) - Phi W^-2 Phi^T f(t)], with the residual static shapes computed once
per load channel, so the cost per step stays that of a few modes.

Stresses and displacements are recovered from modal stress and displacement shapes
(:class:`coaster_mj.fem.transient.ReducedField`), never as fields per step.
"""

from __future__ import annotations

import hashlib
import time

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.modal import ModalResult
from coaster_mj.fem.recording import ReducedField, TransientResult, record_reduced
from coaster_mj.fem.system import DynamicSystem
from coaster_mj.fem.transient import (
    Damping,
    augmented,
    check_times,
    hotspot_node,
    integrate_hht,
    static_solutions,
    step_sizes,
)

VARIANTS = ("msup", "msup-ma")


# --------------------------------------------------------------------------- modal integrators
def integrate_exact(omega: np.ndarray, zeta: np.ndarray, t: np.ndarray, P: np.ndarray,
                    x0: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """Exact response of unit-mass modes to piecewise-linear modal loads P (ns, m): eta (ns, m)."""
    omega = np.asarray(omega, dtype=float)
    zeta = np.broadcast_to(np.asarray(zeta, dtype=float), omega.shape)
    if np.any(omega <= 0.0):
        raise CoasterError("msup: modes with zero frequency (rigid-body modes) cannot be superposed")
    if np.any(zeta < 0.0):
        raise CoasterError("msup: modal damping ratios must be >= 0")
    dt = step_sizes(t)[:, None]
    # damped frequency, imaginary for overdamped modes (stiffness-proportional damping of high
    # modes). e^{-zeta w dt} cos(wd dt) from two complex exponentials, which never overflow;
    # e^{-zeta w dt} sin(wd dt)/wd the same way, or as e dt sinc near critical damping (wd dt < 1)
    wd = omega * np.sqrt(1.0 - zeta ** 2 + 0j)
    ep, em = np.exp((-zeta * omega + 1j * wd) * dt), np.exp((-zeta * omega - 1j * wd) * dt)
    ec = (0.5 * (ep + em)).real
    small = np.abs(wd * dt) < 1.0
    wd_safe = np.where(small, 1.0, wd)
    es_wd = np.where(small, (np.exp(-zeta * omega * dt) * dt * np.sinc(wd * dt / np.pi)),
                     (ep - em) / (2j * wd_safe)).real
    a11, a12 = ec + zeta * omega * es_wd, es_wd
    a21, a22 = -omega ** 2 * es_wd, ec - zeta * omega * es_wd
    slope = np.diff(P, axis=0) / dt
    w2 = omega ** 2
    shift = 2 * zeta * slope / omega ** 3
    xp0, xp1, vp = P[:-1] / w2 - shift, P[1:] / w2 - shift, slope / w2
    X = np.empty_like(P, dtype=float)
    x, v = np.array(x0, dtype=float), np.array(v0, dtype=float)
    X[0] = x
    for i in range(P.shape[0] - 1):
        dx, dv = x - xp0[i], v - vp[i]
        x = a11[i] * dx + a12[i] * dv + xp1[i]
        v = a21[i] * dx + a22[i] * dv + vp[i]
        X[i + 1] = x
    return X


# --------------------------------------------------------------------------- the analysis
def mode_superposition(system: DynamicSystem, modal: ModalResult, t: np.ndarray, q: np.ndarray,
                       n_modes: int, variant: str = "msup", damping: Damping | None = None,
                       integrator: str = "exact", alpha: float = 0.0, initial: str = "static",
                       hotspot: int | None = None, recorder_path=None, meta: dict | None = None,
                       static_factor: Factorization | None = None,
                       shapes: RecoveryShapes | None = None) -> TransientResult:
    """Mode superposition (``msup``) or mode acceleration (``msup-ma``) of a load history.

    ``shapes``: the :class:`RecoveryShapes` of this system, modal result and load basis, to share
    between several mode counts and variants (built here otherwise, with ``static_factor`` or
    the modal analysis's factor of K for the static shapes).
    """
    t_start = time.perf_counter()
    if variant not in VARIANTS:
        raise CoasterError(f"msup: variant '{variant}' is not one of {', '.join(VARIANTS)}")
    if integrator not in ("exact", "hht"):
        raise CoasterError(f"msup: integrator '{integrator}' is not 'exact' or 'hht'")
    if initial not in ("static", "rest"):
        raise CoasterError(f"msup: initial condition '{initial}' is not 'static' or 'rest'")
    if n_modes > system.n:
        raise CoasterError(f"msup: {n_modes} modes requested but the model has only {system.n} "
                           "degrees of freedom")
    if n_modes > modal.n_modes:
        raise CoasterError(f"msup: {n_modes} modes requested but the modal analysis has only "
                           f"{modal.n_modes} (run it with at least {n_modes} modes)")
    if n_modes < 1:
        raise CoasterError(f"msup: number of modes must be >= 1 (got {n_modes})")
    if variant == "msup-ma" and initial == "rest":
        raise CoasterError("msup: the mode-acceleration method assumes the static start (initial='static')")
    t = check_times(t)
    q = np.asarray(q, dtype=float).reshape(t.size, -1)
    damping = damping or Damping()
    phi, omega = modal.shapes[:, :n_modes], modal.omega[:n_modes]
    zeta = damping.zeta(omega)
    B_aug, q_aug = augmented(system, q)
    Pb = phi.T @ B_aug                                   # modal load per channel (m, nb+1)
    P = q_aug @ Pb.T                                     # (ns, m)
    if initial == "static":
        x0, v0, a0 = P[0] / omega ** 2, np.zeros(n_modes), np.zeros(n_modes)
    else:
        x0, v0, a0 = np.zeros(n_modes), np.zeros(n_modes), P[0].copy()
    X = (integrate_exact(omega, zeta, t, P, x0, v0) if integrator == "exact"
         else integrate_hht(omega, zeta, t, P, x0, v0, a0, alpha))
    t_integrate = time.perf_counter() - t_start
    if shapes is None:
        shapes = RecoveryShapes(system, modal, B_aug, static_factor)
    hs = shapes.hotspot(q_aug) if hotspot is None else int(hotspot)
    if variant == "msup-ma":
        # u = Phi eta + (R - Phi W^-2 Phi^T B~) q~ = R q~ + Phi (eta - W^-2 Phi^T B~ q~): the static
        # solution plus the modal dynamic deviation (same field, tighter bounds for the maxima)
        Y = np.vstack([q_aug.T, (X - P / omega ** 2).T])
    else:
        Y = X.T
    rec = record_reduced(system, None, None, Y, t, hs, recorder_path, meta, fields=shapes.fields(variant, n_modes))
    wall = time.perf_counter() - t_start
    res = TransientResult(variant, n_modes, t, rec.vm, rec.vm_node, rec.disp, rec.disp_node, hs,
                          rec.tensor, wall, {"integrator": integrator, "integrate_s": t_integrate,
                                             "f_max_hz": float(omega[-1] / (2 * np.pi))})
    phi_k = phi
    res.basis = ((np.column_stack([shapes.R, phi_k]) if variant == "msup-ma" else phi_k), Y)
    return res


class RecoveryShapes:
    """Stress and displacement shapes of the modes and of the static load shapes, computed once.

    Static shapes R = K^-1 B~ (one per load channel, with the factor of the modal analysis)
    serve the hot-spot choice and the mode-acceleration correction; the modal stress shapes
    are what every mode count slices. Built lazily, so plain MSUP with a given hot spot never
    pays for R.
    """

    def __init__(self, system: DynamicSystem, modal: ModalResult, B_aug: np.ndarray,
                 factor: Factorization | None = None, R: np.ndarray | None = None):
        self.system, self.modal, self.B_aug = system, modal, B_aug
        self.factor = factor or getattr(modal, "factor", None)
        self._cache: dict = {} if R is None else {"R": R}

    def _get(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    @property
    def R(self) -> np.ndarray:
        return self._get("R", lambda: static_solutions(self.system, self.B_aug, factor=self.factor))

    @property
    def stress_R(self) -> np.ndarray:
        return self._get("sR", lambda: self.system.stress(self.R))

    @property
    def disp_R(self) -> np.ndarray:
        return self._get("dR", lambda: self.system.disp(self.R))

    @property
    def stress_phi(self) -> np.ndarray:
        return self._get("sP", lambda: self.system.stress(self.modal.shapes))

    @property
    def disp_phi(self) -> np.ndarray:
        return self._get("dP", lambda: self.system.disp(self.modal.shapes))

    def fields(self, variant: str, n_modes: int) -> tuple[ReducedField, ReducedField]:
        """The stress and displacement fields of ``variant`` with ``n_modes`` modes: columns
        [R, Phi_k] (mode acceleration) or Phi_k (MSUP) of one field of [R, Phi] mapped once."""
        def wide():
            fs = ReducedField(np.column_stack([self.stress_R, self.stress_phi]), 6, von_mises=True,
                              mask=self.system.stress_mask)
            return fs, ReducedField(np.column_stack([self.disp_R, self.disp_phi]), 3, von_mises=False)

        fs, fd = self._get("fields", wide)
        nr = self.B_aug.shape[1]
        cols = (np.r_[0:nr, nr:nr + n_modes] if variant == "msup-ma" else slice(nr, nr + n_modes))
        return fs.columns(cols), fd.columns(cols)

    def hotspot(self, q_aug: np.ndarray) -> int:
        key = ("hs", hashlib.sha1(np.ascontiguousarray(q_aug)).hexdigest())     # one per history
        return self._get(key, lambda: hotspot_node(self.system, self.R, q_aug, self.stress_R))


# --------------------------------------------------------------------------- deviation tables
def deviations(full: TransientResult, other: TransientResult) -> dict:
    """One row of Tables 3.7/3.8 (O.1/O.2): deviation of ``other`` from the full transient."""
    if full.t.shape != other.t.shape or not np.allclose(full.t, other.t):
        raise CoasterError("msup: deviations need the same time steps as the full transient")
    ds = np.abs(other.sigma_vm_max - full.sigma_vm_max)
    dd = np.abs(other.disp_max - full.disp_max)
    s_full, s_oth = float(full.sigma_vm_max.max()), float(other.sigma_vm_max.max())
    d_full, d_oth = float(full.disp_max.max()), float(other.disp_max.max())
    return {
        "method": other.method, "n_modes": other.n_modes,
        "dsigma_mean_pa": float(ds.mean()), "dsigma_max_pa": float(ds.max()),
        "ddisp_mean_m": float(dd.mean()), "ddisp_max_m": float(dd.max()),
        "sigma_vm_max_pa": s_oth, "sigma_vm_max_dev_pct": 100.0 * (s_oth - s_full) / s_full,
        "disp_max_m": d_oth, "disp_max_dev_pct": 100.0 * (d_oth - d_full) / d_full,
        "wall_s": other.wall_s, "wall_dev_pct": 100.0 * (other.wall_s - full.wall_s) / full.wall_s,
    }


def deviation_table_markdown(full: TransientResult, rows: list[dict]) -> str:
    """Tables 3.7 and 3.8 in one: mean/max deviation of the per-step maxima and the maxima."""
    head = ("| method | modes | mean Δσ [MPa] | max Δσ [MPa] | mean Δd [mm] | max Δd [mm] | "
            "σ_max [MPa] | d_max [mm] | wall [s] |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = [f"| full | – | – | – | – | – | {full.sigma_vm_max.max() / 1e6:.3f} | "
             f"{full.disp_max.max() * 1e3:.4f} | {full.wall_s:.2f} |"]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['n_modes']} | {r['dsigma_mean_pa'] / 1e6:.3f} | {r['dsigma_max_pa'] / 1e6:.3f} | "
            f"{r['ddisp_mean_m'] * 1e3:.5f} | {r['ddisp_max_m'] * 1e3:.5f} | "
            f"{r['sigma_vm_max_pa'] / 1e6:.3f} ({r['sigma_vm_max_dev_pct']:+.2f} %) | "
            f"{r['disp_max_m'] * 1e3:.4f} ({r['disp_max_dev_pct']:+.2f} %) | "
            f"{r['wall_s']:.2f} ({r['wall_dev_pct']:+.1f} %) |")
    return head + "\n".join(lines) + "\n"
