"""``coaster-mj fem modal`` as a library call: the beam's modes with the static pilot
constraints (thesis §3.6.1, App. O.1: 13 modes below 1000 Hz, Fig. O.1).

Besides the CSV and VTU output the result directory holds ``modes.npz`` (the modes with the
system's key, :mod:`coaster_mj.fem.modal_io`), which the transient stage reuses, and with a
cut-off the Craig–Bampton reduced beam ``reduced_beam.npz`` (:mod:`coaster_mj.fem.reduction`,
format :mod:`coaster_mj.vehicle.reduced_beam`) that a flexible vehicle's ride reads.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.modal import ModalResult, modal_analysis
from coaster_mj.fem.modal_io import load_modes, save_modes, write_modes
from coaster_mj.fem.reduction import DAMPING_RATIO, craig_bampton
from coaster_mj.fem.summary import ModalSummary, Modes, ReducedBeamSummary
from coaster_mj.fem.system import DEFAULT_VEHICLE, DynamicSystem, build_system
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.outputs import atomic_output_dir, claim_output_dir
from coaster_mj.vehicle.reduced_beam import REDUCED_BEAM_FILE, ReducedBeam, save_reduced

#: the reduced beam's frequencies are compared with the full FE's up to this fraction of the cut-off
COMPARED_FRACTION = 1 / 3


def reduced_summary(rb: ReducedBeam, fe_hz) -> ReducedBeamSummary:
    """The reduced beam's block of modal/summary.json: its frequencies with the FE's supports
    against the full FE's ``fe_hz``, over the modes up to a third of the cut-off (Craig–Bampton
    practice keeps the fixed-interface modes up to 1.5-2 times the highest frequency of interest;
    on this beam the axial mode converges slowest and needs 3: 2.5 % at 367 Hz with 1000 Hz,
    0.11 % with 2000 Hz, mesh 0.1 m)."""
    f = rb.frequencies_hz()
    fe = np.asarray(fe_hz, float)
    m = min(f.size, fe.size)
    sel = fe[:m] <= rb.cutoff_hz * COMPARED_FRACTION
    err = float(np.max(np.abs(f[:m][sel] / fe[:m][sel] - 1)) * 100) if sel.any() else float("nan")
    return ReducedBeamSummary(file=REDUCED_BEAM_FILE, cutoff_hz=rb.cutoff_hz, interface=list(rb.interface),
                              n_coordinates=rb.n, n_fixed_interface_modes=rb.n_modes,
                              fixed_interface_hz=(rb.omega_fixed / (2 * np.pi)).tolist(),
                              frequencies_hz=f[:m].tolist(), frequency_err_pct_max=err,
                              damping_ratio=rb.damping_ratio, damping_note=rb.damping_note,
                              wall_s=float(rb.meta["wall_s"]))


def modal_summary(system: DynamicSystem, modal: ModalResult, wall: float, cls: type = Modes, **extra) -> Modes:
    """The summary of a modal analysis (``cls``: :class:`~coaster_mj.fem.summary.ModalSummary`
    for modal/summary.json, the transient's ``modal`` block by default)."""
    eff = modal.effective_mass
    frac = None
    if eff is not None and system.total_mass:
        frac = {ch: float(eff[:, j].sum() / system.total_mass) for j, ch in enumerate(("a_x", "a_y", "a_z"))}
    return cls(n_modes=modal.n_modes, frequencies_hz=modal.freq_hz.tolist(), labels=modal.labels,
               wall_s=wall, n_dof=system.n, n_nodes=system.n_nodes, effective_mass_fraction_cumulative=frac,
               **extra)


def run_modal(out: str | Path, vehicle=None, n_modes: int = 13, f_max_hz: float | None = None,
              mesh_size: float | None = None, variant: str | None = None, vtu: bool = True,
              system: DynamicSystem | None = None, factor: Factorization | None = None,
              couplings=(), reduce_cutoff_hz: float | None = None,
              damping_ratio: float = DAMPING_RATIO, modes_dir: str | Path | None = None) -> dict:
    """``coaster-mj fem modal``: modes of the beam with the static pilot constraints (§3.6.1).

    ``system`` (with ``factor``, a factorisation of its K): the beam of ``vehicle``, ``mesh_size``
    and ``variant`` already built by the caller (the calibrated stage shares one build and one
    factorisation between its static, modal and fatigue analyses). ``couplings`` ('front',
    'rear'): a train car's beam with its coupling pilots, the system its transient uses.
    ``reduce_cutoff_hz``: also write the Craig–Bampton reduced beam, interface = every pilot, the
    fixed-interface modes up to this frequency, modal damping ``damping_ratio``.
    ``modes_dir``: a directory holding ``modes.npz`` of this beam (the pipeline's transient stage,
    which solves them on its factorisation of K): those modes are written out instead of being
    solved again, when they belong to this system and are enough (else they are solved here)."""
    vpath = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    claim_output_dir(out, "fem modal", [vpath])   # before any work
    model = None
    if system is None or reduce_cutoff_hz is not None:
        model, system = build_system(vpath, mesh_size, variant, couplings=couplings)
        factor = None
    t0 = time.perf_counter()
    modal = None
    if modes_dir is not None and f_max_hz is None and reduce_cutoff_hz is None:
        modal = load_modes(modes_dir, system, n_modes)
    if modal is None:
        modal = modal_analysis(system, n_modes, f_max_hz, factor=factor)
    wall = time.perf_counter() - t0
    reduced, rb_summary = None, None
    if reduce_cutoff_hz is not None:
        reduced = craig_bampton(model, reduce_cutoff_hz, damping_ratio=damping_ratio, source_key=system.key())
        rb_summary = reduced_summary(reduced, modal.freq_hz)
    summary = modal_summary(system, modal, wall, ModalSummary, build_s=system.meta["build_s"],
                            mesh_size_m=system.meta["mesh_size_m"], input_hashes={vpath.name: file_hash(vpath)},
                            reduced_beam=rb_summary)
    with atomic_output_dir(out, "fem modal", [vpath]) as tmp:
        write_modes(tmp, system, modal, vtu=vtu)
        save_modes(tmp, system, modal)
        if reduced is not None:
            save_reduced(tmp, reduced)
        summary.write(tmp)
    return summary.to_dict()
