"""Output of a modal analysis (thesis §3.6.1, App. O.1), apart from its computation.

- ``modes.csv`` (frequency, label, effective masses), one VTU per mode shape and ``modes.pvd``
  for ParaView (:func:`write_modes`);
- ``modes.npz``: frequencies and mass-normalised shapes in reduced coordinates with the
  :meth:`DynamicSystem.key <coaster_mj.fem.system.DynamicSystem.key>` of the system they belong
  to (:func:`save_modes`), so that the transient stage reuses the modal stage's modes instead
  of solving the eigenproblem again (:func:`load_modes`);
- ``load_shapes.npz``: the static displacements K^-1 B of the system's load channels (reduced
  coordinates, with the system's key), solved by the pipeline's transient stage on its
  factorisation of K (:func:`save_load_shapes`), so that the static stage combines them for its
  loadcases (u = (K^-1 B) L) instead of factorising the same K again (:func:`load_load_shapes`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaster_mj.fem.modal import ModalResult, label_modes, participation
from coaster_mj.fem.system import DynamicSystem
from coaster_mj.fem.vtk_io import write_pvd, write_vtu

MODES_FILE = "modes.npz"
LOAD_SHAPES_FILE = "load_shapes.npz"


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


def save_modes(out: Path, system: DynamicSystem, modal: ModalResult) -> Path:
    """``modes.npz``: omega [rad/s], shapes (n, m) and the system's key."""
    path = Path(out) / MODES_FILE
    with open(path, "wb") as fh:      # a file object: np.savez would append .npz to a str path
        np.savez(fh, omega=modal.omega, shapes=modal.shapes, key=np.array(system.key()))
    return path


def load_modes(path: Path, system: DynamicSystem, n_modes: int) -> ModalResult | None:
    """The first ``n_modes`` modes saved by :func:`save_modes` for this system, or None when the
    file is missing, holds fewer modes or belongs to another system (its key differs)."""
    path = Path(path)
    if path.is_dir():
        path = path / MODES_FILE
    if not path.is_file():
        return None
    with np.load(path) as z:
        if str(z["key"]) != system.key() or z["omega"].size < n_modes:
            return None
        omega, phi = z["omega"][:n_modes].copy(), z["shapes"][:, :n_modes].copy()
    labels, fractions = label_modes(system, phi)
    return ModalResult(omega, phi, labels, fractions, participation(system, phi), system.total_mass)


def save_load_shapes(out: Path, system: DynamicSystem, shapes: np.ndarray) -> Path:
    """``load_shapes.npz``: K^-1 B (n, n_loads) of ``system`` and its key."""
    path = Path(out) / LOAD_SHAPES_FILE
    with open(path, "wb") as fh:
        np.savez(fh, shapes=shapes, key=np.array(system.key()))
    return path


def load_load_shapes(path: Path, key: str) -> np.ndarray | None:
    """The K^-1 B saved by :func:`save_load_shapes` for the system of ``key``, or None when the
    file is missing or belongs to another system."""
    path = Path(path)
    if path.is_dir():
        path = path / LOAD_SHAPES_FILE
    if not path.is_file():
        return None
    with np.load(path) as z:
        return z["shapes"].copy() if str(z["key"]) == key else None
