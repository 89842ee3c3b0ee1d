"""Craig–Bampton reduction of the chassis beam at its pilot nodes (Craig & Bampton 1968).

Craig, R. R. & Bampton, M. C. C. (1968), "Coupling of substructures for dynamic analyses",
AIAA Journal 6(7), 1313-1319; the same reduction as Exudyn's
``FEMinterface.ComputeHurtyCraigBamptonModes`` (RBE2 interfaces) and Project Chrono's
``ChModalAssembly`` (Craig–Bampton). The beam FE (``coaster_mj.fem.beam_model``) already couples
every pilot's interface patch rigidly to the pilot's 6 DOFs (thesis §3.2, u = T q); the pilots
are the interface ("boundary") DOFs b, every other reduced DOF q is interior, i. On the
free-free q system (K_q = T^T K T, M_q = T^T M T) the basis is

    q = V x,   V = [[I, 0], [Psi, Phi]]   (rows b, i; columns u_b, eta)

    Psi = -K_ii^-1 K_ib          constraint modes: the static shape of a unit motion of one
                                 interface DOF with the others held (rigid-body motions exact)
    K_ii Phi = M_ii Phi Omega^2  fixed-interface normal modes, mass-normalised, every mode up to
                                 the frequency cut-off

so that K_r = V^T K_q V = diag(K_bb + K_bi Psi, Omega^2) and M_r = V^T M_q V (full). Loads at
the interface pilots are reproduced exactly in statics (the constraint modes are the exact
static solution of interface loads); body loads (inertia) converge with the cut-off.

The supports (the FE's static pilot constraints, or any other) are applied after the reduction
by removing interface coordinates (``ReducedBeam.constrained``), so one reduced beam serves the
FE's constrained beam, the pinned beam of the Exudyn check and the floating beam of the ride.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from coaster_mj.errors import CoasterError
from coaster_mj.fem.beam_model import BeamModel
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.modal import solve_modes
from coaster_mj.fem.system import DynamicSystem, build_system
from coaster_mj.vehicle.definition import load_vehicle
from coaster_mj.vehicle.reduced_beam import ReducedBeam

#: modal damping ratio of the beam's elastic modes: EN 1991-1-4:2005 Annex F, Table F.2, gives
#: the structural logarithmic decrement of welded steel structures delta_s = 0.02, i. e.
#: zeta = delta_s / (2 pi) = 0.0032 (the thesis's FE is undamped, §3.6)
DAMPING_RATIO = 0.02 / (2 * np.pi)
DAMPING_NOTE = ("EN 1991-1-4:2005 Annex F Table F.2: welded steel, logarithmic decrement 0.02 "
                "(zeta = 0.02 / 2 pi); the thesis's beam FE is undamped")


def interface_pilots(model: BeamModel, pilots=None) -> tuple[str, ...]:
    """The interface pilots: ``pilots`` (each a pilot of the beam model, given once) or all of them."""
    names = [p.name for p in model.pilots]
    if pilots is None:
        return tuple(names)
    pilots = tuple(pilots)
    bad = [p for p in pilots if p not in names]
    if bad:
        raise CoasterError(f"reduced beam: '{bad[0]}' is not a pilot of the beam model "
                           f"(pilots: {', '.join(names)})")
    if len(set(pilots)) != len(pilots) or not pilots:
        raise CoasterError(f"reduced beam: interface pilots {list(pilots)}: give each pilot once, at least one")
    return pilots


def craig_bampton(model: BeamModel, cutoff_hz: float, pilots=None, damping_ratio: float = DAMPING_RATIO,
                  damping_note: str = DAMPING_NOTE, max_modes: int = 400, source_key: str = "") -> ReducedBeam:
    """The Craig–Bampton reduced beam of ``model`` (module docstring).

    ``cutoff_hz``: every fixed-interface normal mode at or below it is kept (refused below the
    first one); ``pilots``: the interface pilots (default every pilot: front, rear, pivot and a
    train car's couplings); ``damping_ratio`` (> 0): the elastic modes' modal damping
    (``ReducedBeam.damping_matrix``)."""
    if not np.isfinite(damping_ratio) or damping_ratio <= 0:
        raise CoasterError(f"reduced beam: damping ratio must be > 0 (got {damping_ratio})")
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise CoasterError(f"reduced beam: frequency cut-off must be a positive number of Hz (got {cutoff_hz})")
    t0 = time.perf_counter()
    pilots = interface_pilots(model, pilots)
    b = np.concatenate([model.pilot(p).q_index for p in pilots])
    i = np.setdiff1d(np.arange(model.T.shape[1]), b)
    Kq, Mq = model.Kq, model.Mq
    Kii = Kq[i][:, i].tocsr()
    Mii = Mq[i][:, i].tocsr()
    Kib = Kq[i][:, b].toarray()
    fac = Factorization(Kii)
    Psi = -fac.solve(Kib)
    omega, Phi = _modes_below(Kii, Mii, cutoff_hz, fac, max_modes)
    nb, ne = len(b), omega.size
    V = np.zeros((model.T.shape[1], nb + ne))
    V[b, np.arange(nb)] = 1.0
    V[np.ix_(i, np.arange(nb))] = Psi
    V[np.ix_(i, nb + np.arange(ne))] = Phi
    Kr = _sym(V.T @ (Kq @ V))
    Mr = _sym(V.T @ (Mq @ V))
    U = model.T @ V                                             # (3N, n) nodal displacements
    S = model.nodal_stress(U).reshape(model.mesh.n_nodes * 6, -1) if model.recovery is not None else None
    supports = {p.name: tuple(p.fixed) for p in model.pilots if p.name in pilots and p.fixed}
    lost = [p.name for p in model.pilots if p.fixed and p.name not in pilots]
    if lost:
        raise CoasterError(f"reduced beam: the supported pilot '{lost[0]}' must be an interface pilot")
    return ReducedBeam(M=Mr, K=Kr, interface=pilots, points=np.array([model.pilot(p).point for p in pilots]),
                       supports=supports, omega_fixed=omega, cutoff_hz=float(cutoff_hz),
                       damping_ratio=float(damping_ratio), damping_note=damping_note,
                       nodes=model.mesh.nodes.copy(), disp=U, stress=S,
                       stress_mask=np.asarray(model.stress_mask, bool), loads=V.T @ model.B,
                       load_names=tuple(model.load_names), source_key=source_key,
                       meta={"wall_s": time.perf_counter() - t0, "n_interior": int(len(i)),
                             "mesh_size_m": float(model.mesh.size)})


def _sym(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + A.T)


def _modes_below(Kii, Mii, cutoff_hz: float, fac: Factorization, max_modes: int):
    """Every fixed-interface mode up to ``cutoff_hz``: (omega, Phi), mass-normalised."""
    n = Kii.shape[0]
    k = min(16, n)
    while True:
        omega, phi = solve_modes(Kii, Mii, k, factor=fac)
        f = omega / (2 * np.pi)
        if f[0] > cutoff_hz:
            raise CoasterError(f"reduced beam: frequency cut-off {cutoff_hz:g} Hz is below the first "
                               f"fixed-interface mode ({f[0]:.1f} Hz)")
        if f[-1] > cutoff_hz or k >= n:
            break
        if k >= max_modes:
            raise CoasterError(f"reduced beam: more than {max_modes} fixed-interface modes below "
                               f"{cutoff_hz:g} Hz; lower the cut-off")
        k = min(2 * k, n, max_modes)
    keep = f <= cutoff_hz
    return omega[keep], phi[:, keep]


def reduced_system(rb: ReducedBeam, supports: dict[str, tuple[str, ...]] | None = None) -> DynamicSystem:
    """The reduced beam with ``supports`` (default: the FE's static supports) as a
    :class:`~coaster_mj.fem.system.DynamicSystem`: the same load channels as the FE beam, nodal
    displacements and stresses from the reduced coordinates, so that every dynamics analysis
    (``fem.transient.full_transient``: the one-way transient of a ride's loads) runs on it as on
    the full beam."""
    K, M, keep = rb.constrained(supports)
    if rb.loads is None or rb.stress is None or rb.disp is None:
        raise CoasterError("reduced beam: the file holds no load vectors or recovery matrices")
    mass = None
    if rb.nodes is not None:
        e = np.zeros(rb.n)
        e[[rb.dof_index(p, "ux") for p in rb.interface]] = 1.0      # a unit rigid translation in x
        mass = float(e @ rb.M @ e)
    return DynamicSystem(K=sp.csr_matrix(K), M=sp.csr_matrix(M), loads=np.asarray(rb.loads[keep]),
                         load_names=list(rb.load_names), stress_matrix=np.asarray(rb.stress[:, keep], float),
                         disp_matrix=np.asarray(rb.disp[:, keep], float), points=rb.nodes, total_mass=mass,
                         stress_mask=rb.stress_mask, meta={"reduced_beam": rb.key(), "n_coordinates": len(keep)})


def vehicle_reduced_beam(vehicle_path, couplings=(), cutoff_hz: float | None = None) -> ReducedBeam:
    """The reduced beam a flexible vehicle file rides with: its [beam_section] FE at
    ``flexible_beam.mesh_size`` (a train car's ``couplings`` pilots among the interface),
    reduced at ``flexible_beam.cutoff_hz`` (or ``cutoff_hz``) with ``flexible_beam.damping_ratio``
    on every elastic mode (the vehicle file gives the source of the ratio beside it)."""
    veh = load_vehicle(vehicle_path)
    spec = veh.beam_model
    if not spec.flexible:
        raise CoasterError(f"{vehicle_path}: vehicle.beam is 'rigid': no reduced beam to build")
    model, system = build_system(vehicle_path, mesh_size=spec.mesh_size, couplings=tuple(couplings))
    note = f"{vehicle_path} flexible_beam.damping_ratio"
    return craig_bampton(model, spec.cutoff_hz if cutoff_hz is None else cutoff_hz,
                         damping_ratio=spec.damping_ratio, damping_note=note, source_key=system.key())
