"""The beam mesh coloured by von Mises stress along the ride, for the pipeline's recording
(drawn by ``coaster_mj.viz.replay.log_beam_stress`` on each configuration's beam body).

The transient stage keeps no stress fields (per step only the maxima and the hot-spot tensor,
by design: the thesis's 40 GB per configuration is the anti-goal). For the replay, the field of
each displayed instant is recomputed with the stage's own model and load history
(``coaster_mj.fem.history``): one factorisation of K and one solve per frame, i.e. the
quasi-static response u = K⁻¹ f(t). The loads vary slowly against the beam's first period
(hundreds of Hz against the ride's seconds, thesis §5), so this field is the transient's up to
the small dynamic part; the recording states the measured difference between the frames'
maxima and the full transient's per-step maximum (``max_rel_diff_to_transient``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaster_mj.errors import CoasterError

# corner faces of a hexahedron (VTK / C3D20 order: the 8 corners come first), outward normals
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def surface_triangles(elements: np.ndarray) -> np.ndarray:
    """Triangles (k, 3) of the outer surface of a hexahedral mesh: faces used by one element."""
    quads = elements[:, :8][:, HEX_FACES].reshape(-1, 4)
    key = np.sort(quads, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    outer = quads[counts[inv.ravel()] == 1]
    return np.vstack([outer[:, [0, 1, 2]], outer[:, [0, 2, 3]]])


def fe_to_beam_offset(model, vehicle) -> np.ndarray:
    """Translation from the FE mesh's coordinates to the MJCF beam body frame (3,).

    Both use vehicle axes (x forward, y left, z up), but the FE mesh keeps the App. L origin
    (rear end of the beam, models/spinning_car.toml [beam_section]) while the beam body's
    origin is the vehicle origin under the pivot: the offset is that of the joints, each FE
    pilot point against its joint anchor (pivot, front, rear); they must agree (1e-6 m)."""
    d = np.array([np.asarray(vehicle.joints[p.name].anchor, float) - np.asarray(p.point, float)
                  for p in model.pilots if p.name in vehicle.joints])
    if d.size == 0 or np.ptp(d, axis=0).max() > 1e-6:
        raise CoasterError(f"{vehicle.source}: the beam FE joints do not sit at the MJCF joint anchors "
                           f"by one translation (offsets {d.round(6).tolist()})")
    return d.mean(axis=0)


def beam_stress_frames(ride_dir: Path, vehicle: Path, mesh_size: float | None, configs: list[int],
                       every_s: float, chunk: int = 25) -> list[dict]:
    """Surface mesh and nodal von Mises stress of every frame (every ``every_s`` seconds) of
    each configuration: one model, one factorisation, right-hand sides in chunks (memory).
    ``points`` are FE coordinates; ``to_beam`` shifts them into the beam body frame."""
    from coaster_mj.fem.factor import Factorization
    from coaster_mj.fem.history import read_histories
    from coaster_mj.fem.stress import von_mises
    from coaster_mj.fem.system import build_system
    from coaster_mj.fem.transient import load_vectors
    from coaster_mj.vehicle.definition import load_vehicle

    model, system = build_system(vehicle, mesh_size)
    offset = fe_to_beam_offset(model, load_vehicle(vehicle))
    factor = Factorization(system.K)
    tri = surface_triangles(model.mesh.elements)
    used = np.unique(tri)
    remap = np.full(system.n_nodes, -1)
    remap[used] = np.arange(used.size)
    mask = system.stress_mask if system.stress_mask is not None else np.ones(system.n_nodes, bool)
    frames = []
    for hist in read_histories(ride_dir, dt=every_s, vehicle=vehicle, configs=configs):
        vm_used, vm_max = [], []
        for a in range(0, hist.t.size, chunk):
            U = factor.solve(load_vectors(system, hist.q[a:a + chunk]))
            vm = von_mises(system.stress(U).reshape(system.n_nodes, 6, -1))   # (N, k)
            vm_used.append(vm[used])
            vm_max.append(vm[mask].max(axis=0))
        frames.append({"t": hist.t, "points": system.points[used], "triangles": remap[tri],
                       "vm": np.hstack(vm_used).astype(np.float32), "vm_max": np.concatenate(vm_max),
                       "config": hist.config, "to_beam": offset})
    return frames


def compare_to_transient(frames: dict, steps_parquet: Path) -> float | None:
    """Largest |frame maximum − full transient's per-step maximum| / the transient's maximum."""
    import pyarrow.parquet as pq

    if not steps_parquet.is_file():
        return None
    tab = pq.read_table(steps_parquet, columns=["t", "sigma_vm_max_pa"])
    t, s = tab.column("t").to_numpy(), tab.column("sigma_vm_max_pa").to_numpy()
    ref = np.interp(frames["t"], t, s)
    return float(np.max(np.abs(frames["vm_max"] - ref)) / np.max(s))
