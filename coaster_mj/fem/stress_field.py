"""The beam's von Mises field on its outer surface, per frame of a load history.

The beam is linear and its loads are f(t) = f0 + B q(t) (thesis §3.5: 13 load parameters per
instant, Table K.3 conventions), so the quasi-static displacement u = K⁻¹ f(t) is a fixed
combination of the static solutions of the load columns, R = K⁻¹ [B f0], and so is every
nodal stress: σ(t) = S [q(t), 1] with S the stresses of R (``stress.StressRecovery``, the
nodal averaging of the static analysis). The transient stage forms S anyway (its fatigue
margins use it), so it keeps S on the outer surface in one small file
(:data:`SURFACE_STRESS_FILE`); a frame is then one dense product and a von Mises, with no
factorisation and no solve.

The loads vary slowly against the beam's first period (hundreds of Hz against the ride's
seconds, thesis §5), so this field is the transient's up to its small dynamic part (the
pipeline's replay states the measured difference of the frames' maxima to the full transient's
per-step maximum).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError
from coaster_mj.fem.modal import SparseFactor, beam_system
from coaster_mj.fem.model import build_beam_model
from coaster_mj.fem.stress import von_mises

SURFACE_STRESS_FILE = "surface_stress.npz"   # beside the transient stage's config_N/ directories

# corner faces of a hexahedron (VTK / C3D20 order: the 8 corners come first), outward normals
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def surface_triangles(elements: np.ndarray) -> np.ndarray:
    """Triangles (k, 3) of the outer surface of a hexahedral mesh: faces used by one element."""
    quads = elements[:, :8][:, HEX_FACES].reshape(-1, 4)
    key = np.sort(quads, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    outer = quads[counts[inv.ravel()] == 1]
    return np.vstack([outer[:, [0, 1, 2]], outer[:, [0, 2, 3]]])


@dataclass(frozen=True)
class SurfaceStress:
    """Nodal stresses of the static solutions of the load columns, on the outer surface.

    ``basis`` (m, 6, nb + 1): stress components (xx, yy, zz, xy, yz, zx) [Pa] at the m surface
    nodes per unit load parameter, the last column that of f0 (zeros where the model has none).
    ``points`` (m, 3) [m]: the nodes in FE coordinates (vehicle axes, App. L origin);
    ``triangles`` (k, 3): the surface, indices into ``points``; ``in_mask`` (m,): the nodes over
    which maxima are taken (``DynamicSystem.stress_mask``: not the rigid coupling zones).
    ``pilots``: name -> FE point [m] of each joint's pilot node (where the MJCF joints sit).
    """

    points: np.ndarray
    triangles: np.ndarray
    basis: np.ndarray
    in_mask: np.ndarray
    pilots: dict[str, np.ndarray]

    @property
    def n_loads(self) -> int:
        return self.basis.shape[2] - 1

    def von_mises(self, q: np.ndarray) -> np.ndarray:
        """Von Mises stress (m, ns) [Pa] at the surface nodes for load rows q (ns, nb)."""
        q = np.atleast_2d(np.asarray(q, float))
        if q.shape[1] != self.n_loads:
            raise CoasterError(f"surface stress: {q.shape[1]} load parameters per row, the beam has {self.n_loads}")
        m = self.points.shape[0]
        coef = np.vstack([q.T, np.ones(q.shape[0])])                            # (nb + 1, ns)
        s = (self.basis.reshape(m * 6, -1) @ coef).reshape(m, 6, -1)
        return von_mises(s)

    def maxima(self, vm: np.ndarray) -> np.ndarray:
        """Largest von Mises (ns,) over the masked surface nodes of fields vm (m, ns)."""
        return vm[self.in_mask].max(axis=0)


def surface_stress(model, system, stress_of_loads: np.ndarray | None = None, factor=None) -> SurfaceStress:
    """The surface stress basis of a beam model (``model.BeamModel``: mesh and pilots) and its
    DynamicSystem (``modal.beam_system``: loads, stress recovery, mask).

    ``stress_of_loads`` (6N, nb): the stresses of K⁻¹ B where the caller has them (the transient
    stage); otherwise they are solved with ``factor`` (a factorisation of K), one multi-RHS solve.
    """
    tri = surface_triangles(np.asarray(model.mesh.elements))
    used = np.unique(tri)
    remap = np.full(system.n_nodes, -1)
    remap[used] = np.arange(used.size)

    def solved(rhs):
        if factor is None:
            raise CoasterError("surface stress: static solutions needed but no factorisation of K given")
        return system.stress(factor.solve(rhs))

    S = solved(np.asarray(system.loads, float)) if stress_of_loads is None else np.asarray(stress_of_loads, float)
    f0 = solved(np.asarray(system.f0, float)[:, None]) if system.f0 is not None else np.zeros((S.shape[0], 1))
    S = np.hstack([S, f0])
    basis = S.reshape(system.n_nodes, 6, -1)[used]
    mask = system.stress_mask if system.stress_mask is not None else np.ones(system.n_nodes, bool)
    return SurfaceStress(points=np.asarray(system.points, float)[used], triangles=remap[tri], basis=basis,
                         in_mask=np.asarray(mask, bool)[used],
                         pilots={p.name: np.asarray(p.point, float) for p in model.pilots})


def write_surface_stress(path: str | Path, field: SurfaceStress) -> Path:
    """The basis as one uncompressed .npz (float64: the frames' maxima keep full precision)."""
    path = Path(path)
    names = sorted(field.pilots)
    np.savez(path, points=field.points, triangles=field.triangles.astype(np.int32), basis=field.basis,
             in_mask=field.in_mask, pilot_names=np.array(names), pilot_points=np.array([field.pilots[n] for n in names]))
    return path


def read_surface_stress(path: str | Path) -> SurfaceStress:
    """What :func:`write_surface_stress` wrote; a CoasterError names a missing or unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise CoasterError(f"{path}: no surface stress of the beam (written by the transient stage, "
                           "`coaster-mj fem transient`)")
    try:
        with np.load(path) as z:
            pilots = {str(n): p for n, p in zip(z["pilot_names"], z["pilot_points"], strict=True)}
            return SurfaceStress(points=z["points"], triangles=z["triangles"], basis=z["basis"],
                                 in_mask=z["in_mask"].astype(bool), pilots=pilots)
    except (OSError, KeyError, ValueError) as exc:
        raise CoasterError(f"{path}: not a surface stress file ({exc})") from None


def solve_surface_stress(vehicle: str | Path, mesh_size: float | None = None) -> SurfaceStress:
    """The basis where no transient stage ran (``coaster-mj replay`` of a bare ride, tests):
    the vehicle's beam model, one factorisation of K, one solve with the load columns."""
    model = build_beam_model(Path(vehicle), mesh_size=mesh_size)
    system = beam_system(model)
    return surface_stress(model, system, factor=SparseFactor(system.K))
