"""``coaster-mj fem transient`` as a library call: the ride's load history on the beam
(thesis §3.5-§3.6, Tables 3.7-3.8 / O.1-O.2, Figs. 3.6 / 3.9).

Per configuration: the full HHT-alpha / Newmark transient (Krylov or direct), mode
superposition and mode acceleration with each mode count, their deviations from the full
transient, the per-step streams (``config_N/steps_<method>.parquet``) and the hot spot's
Miner damage per ride. The modes come from the modal stage when it ran on the same system.
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from coaster_mj.contract import config_key
from coaster_mj.errors import CoasterError
from coaster_mj.fem.drivers.modal import modal_summary
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.history import histories_couplings, read_histories
from coaster_mj.fem.krylov import KrylovSolution, full_transient_krylov
from coaster_mj.fem.modal import modal_analysis
from coaster_mj.fem.modal_io import load_modes, save_load_shapes, save_modes
from coaster_mj.fem.msup import RecoveryShapes, deviation_table_markdown, deviations, mode_superposition
from coaster_mj.fem.recording import write_fields, write_worst_field
from coaster_mj.fem.stress_field import (
    STRESS_BASIS_FILE,
    beam_identity,
    stress_basis,
    with_beam,
    write_stress_basis,
)
from coaster_mj.fem.summary import (
    Damping,
    Deviation,
    TransientConfig,
    TransientSummary,
    WorstField,
)
from coaster_mj.fem.system import DEFAULT_VEHICLE, build_system
from coaster_mj.fem.transient import augmented, full_transient
from coaster_mj.io.hashing import file_hash
from coaster_mj.io.outputs import atomic_output_dir, claim_output_dir
from coaster_mj.plotting import pyplot

METHODS = ("full", "msup", "msup-ma")


def run_transient(run_dir: str | Path, out: str | Path, dt: str | float = 0.25,
                  methods=("full", "msup", "msup-ma"), modes=(3, 7, 10, 13), vehicle=None,
                  mesh_size: float | None = None, variant: str | None = None, damping=None,
                  alpha: float = 0.0, solver: str = "krylov", rear_torque: str = "eq3.1",
                  configs: list[int] | None = None, plots: bool = True,
                  check_vehicle: bool = True, fields_every: int = 0, worst_field: bool = False,
                  modal_dir: str | Path | None = None, write_basis: bool = True, workers: int = 1,
                  n_modal: int = 0, write_modal: bool = False) -> dict:
    """``coaster-mj fem transient``: full transient, MSUP and mode acceleration of every
    configuration of a ride (§3.5-§3.6, Tables 3.7-3.8 / O.1-O.2), with the hot spot's stress
    history in ``config_N/steps_<method>.parquet``; its fatigue (rainflow, Miner, margins) is the
    fatigue stage's (:func:`coaster_mj.fem.drivers.fatigue.run_fatigue`), not computed here.

    ``methods``, ``modes``: sequences (the CLI parses its comma lists). ``modal_dir``: the modal
    stage's result directory; its ``modes.npz`` is reused when it belongs to this system and holds
    enough modes (:func:`coaster_mj.fem.modal_io.load_modes`), else the modes are solved here.

    ``write_basis``: write the beam's stress basis (:data:`STRESS_BASIS_FILE`, with the node
    numbers) that the fatigue margins and the replay read; off where nothing reads it.

    ``n_modal``: solve at least this many modes (when they are solved here). ``write_modal``:
    write the modes (``modes.npz``) and the beam's static load shapes K^-1 B (``load_shapes.npz``,
    :mod:`coaster_mj.fem.modal_io`), both on this stage's one factorisation of K, for a modal and
    a static analysis of the same beam that then factorise nothing.

    ``workers`` > 1: while the full transients run one after the other here (each configuration's
    Krylov space grows from the previous one's), each configuration's mode superpositions, tables,
    plots and fields run in a forked process of their own, at most ``workers`` - 1 at once: the
    same computations as with one worker, so the same results.

    ``fields_every`` > 0: also VTU fields of every that-many-th step of the reference method.
    ``worst_field``: the reference method's field at its largest von Mises stress
    (``config_N/field_worst_<step>.vtu`` and ``field_worst.pvd``; Krylov or modal solutions).
    """
    t_all = time.perf_counter()
    methods = [str(m) for m in methods]
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise CoasterError(f"--method: '{bad[0]}' is not one of {', '.join(METHODS)}")
    modes = sorted({int(k) for k in modes})
    if solver not in ("krylov", "direct"):
        raise CoasterError(f"--solver: '{solver}' is not 'krylov' or 'direct'")
    vpath = Path(vehicle) if vehicle else DEFAULT_VEHICLE
    inputs = [run_dir, vpath]
    claim_output_dir(out, "fem transient", inputs)   # before any work
    histories = read_histories(run_dir, dt, vpath, rear_torque, check_vehicle, configs)
    # a train car's ride carries its drawbar forces: its beam gets the coupling pilots
    model, system = build_system(vpath, mesh_size, variant, couplings=histories_couplings(histories))
    timings = {"build_s": system.meta["build_s"]}
    modal = None
    modes_reused = False
    msup_methods = [m for m in methods if m != "full"]
    if msup_methods or write_modal:
        if max(modes) > system.n:
            raise CoasterError(f"--modes: {max(modes)} modes requested but the model has only "
                               f"{system.n} degrees of freedom")
        t0 = time.perf_counter()
        n_solve = max(max(modes), int(n_modal))
        modal = load_modes(modal_dir, system, n_solve) if modal_dir is not None else None
        modes_reused = modal is not None
        if modal is None:
            modal = modal_analysis(system, n_solve)
        timings["modal_s"] = time.perf_counter() - t0
    factor = modal.factor if modal is not None else None
    space = None
    shapes = None
    results: dict = {}
    pending: list[_Forked] = []
    with atomic_output_dir(out, "fem transient", inputs) as tmp, _stopping(pending):
        tables = []
        for h in histories:
            cdir = tmp / f"config_{h.config}"
            cdir.mkdir()
            meta = {"config": h.config, "source": str(h.source), "dt_s": h.dt}
            B_aug, q_aug = augmented(system, h.q)
            if factor is None:
                t0 = time.perf_counter()
                factor = Factorization(system.K)
                timings["factor_s"] = time.perf_counter() - t0
            # the load basis B~ is the system's, not the history's: one set of static and modal
            # stress shapes serves every configuration (each history's hot spot is cached by it)
            if shapes is None and modal is not None:
                shapes = RecoveryShapes(system, modal, B_aug, factor, R=None if space is None else space.R)
            runs = {}
            hotspot = shapes.hotspot(q_aug) if shapes is not None else None
            if "full" in methods:
                if solver == "krylov":
                    # solved here (the factorisation and the growing space are this process's);
                    # its fields are reduced to per-step maxima in the configuration's tail
                    r = full_transient_krylov(system, h.t, h.q, damping=damping, alpha=alpha, hotspot=hotspot,
                                              meta=meta, factor=factor, space=space,
                                              static_shapes=None if shapes is None else shapes.R, record=False)
                    space = r.space
                else:
                    r = full_transient(system, h.t, h.q, damping=damping, alpha=alpha, hotspot=hotspot,
                                       recorder_path=cdir / "steps_full.parquet", meta=meta)
                runs["full"] = r
                hotspot = r.hotspot_node
            tail = functools.partial(_config_tail, system, modal, h, runs, hotspot, msup_methods, modes, damping,
                                     shapes, meta, cdir, plots, fields_every, worst_field)
            if workers > 1 and msup_methods and shapes is not None:
                shapes.fields(msup_methods[-1], max(modes))     # the shapes every worker slices, formed once
                # while full transients remain, this process solves the next one beside
                # workers - 1 tails; after the last, the tails may have every worker
                more = h is not histories[-1] and "full" in methods
                while len(pending) >= (workers - 1 if more else workers):
                    _collect(pending.pop(0), results, tables)
                pending.append(_Forked(h.config, tail))
            else:
                _collect(_Done(h.config, tail()), results, tables)
        for job in pending:
            _collect(job, results, tables)
        pending.clear()
        order = {h.config: k for k, h in enumerate(histories)}
        tables.sort(key=lambda row: order[row[0]])
        results = {config_key(h.config): results[config_key(h.config)] for h in histories}
        # the replay's beam frames, each one dense product of this basis (fem.stress_field)
        # its load columns are the stresses of K^-1 B the recovery shapes hold (K^-1 f0 is solved there)
        if write_basis:
            if factor is None:
                factor = Factorization(system.K)
            write_stress_basis(tmp / STRESS_BASIS_FILE, with_beam(stress_basis(
                model, system, None if shapes is None else shapes.stress_R[:, :system.loads.shape[1]],
                factor=factor), beam_identity(vpath, mesh_size, variant, histories_couplings(histories))))
        if write_modal:
            if factor is None:
                factor = Factorization(system.K)
            if not modes_reused:                      # another stage's modes are not copied
                save_modes(tmp, system, modal)
            save_load_shapes(tmp, system, factor.solve(np.asarray(system.loads, float)).reshape(system.n, -1))
        if tables:
            (tmp / "deviations.md").write_text("".join(f"## Configuration {c}\n\n{md}\n" for c, md in tables))
        wall = time.perf_counter() - t_all
        summary = TransientSummary(
            sigma_vm_max_pa=max(r.sigma_vm_max_pa for r in results.values()),
            disp_max_m=max(r.disp_max_m for r in results.values()),
            wall_s=wall, methods=methods, modes=modes, dt=str(dt), solver=solver,
            rear_torque=rear_torque, hht_alpha=alpha,
            damping=None if damping is None else Damping(alpha_m=damping.alpha_m, beta_k=damping.beta_k),
            n_dof=system.n, modes_reused=modes_reused, timings=timings, configurations=results,
            modal=None if modal is None else modal_summary(system, modal, timings["modal_s"]),
            input_hashes={vpath.name: file_hash(vpath),
                          **{config_key(h.config): file_hash(h.source) for h in histories}})
        summary.write(tmp)
    return summary.to_dict()


def _config_tail(system, modal, h, runs: dict, hotspot, msup_methods, modes, damping, shapes, meta, cdir: Path,
                 plots: bool, fields_every: int, worst_field: bool) -> tuple[TransientConfig, str | None]:
    """One configuration after its full transient: the mode superpositions with each mode count,
    the deviation table, the plot, the fields, and its summary (``runs``: {"full": ...} or empty)."""
    runs = dict(runs)
    if isinstance(runs.get("full"), KrylovSolution):
        runs["full"] = runs["full"].record(cdir / "steps_full.parquet", meta)
    for variant_ in msup_methods:
        for k in modes:
            r = mode_superposition(system, modal, h.t, h.q, k, variant=variant_, damping=damping,
                                   hotspot=hotspot, shapes=shapes, meta=meta,
                                   recorder_path=cdir / f"steps_{variant_}-{k}.parquet")
            runs[r.name] = r
            hotspot = r.hotspot_node
    ref = runs.get("full") or next(iter(runs.values()))
    rows = md = None
    if "full" in runs and len(runs) > 1:
        rows = [deviations(runs["full"], r) for name, r in runs.items() if name != "full"]
        md = deviation_table_markdown(runs["full"], rows)
        (cdir / "deviations.md").write_text(f"# Configuration {h.config}: deviation from the full "
                                            f"transient (Tables 3.7-3.8)\n\n" + md)
    if plots:
        plot_history(cdir / "stress_history.png", runs, h.config)
    if fields_every:
        write_fields(cdir, system, ref, fields_every, config=h.config)
    worst = WorstField.from_dict(write_worst_field(cdir, system, ref, h.config)) if worst_field else None
    return TransientConfig(
        n_steps=h.n_steps, dt_s=h.dt, reference=ref.name,
        wall_s=float(sum(r.wall_s for r in runs.values())),
        sigma_vm_max_pa=float(ref.sigma_vm_max.max()), disp_max_m=float(ref.disp_max.max()),
        hotspot_node=ref.hotspot_node, hotspot_point_m=system.points[ref.hotspot_node].tolist(),
        methods={name: r.summary() for name, r in runs.items()},
        deviations=None if rows is None else [Deviation.from_dict(d) for d in rows],
        worst_field=worst), md


class _Done:
    """A configuration's tail computed here."""

    def __init__(self, config: int, value):
        self.config, self.value = config, value

    def result(self):
        return self.value

    def stop(self) -> None:
        pass


class _Forked:
    """A configuration's tail in a forked process (its inputs inherited, not pickled); the
    result comes back through a pipe."""

    def __init__(self, config: int, fn):
        ctx = multiprocessing.get_context("fork")
        self.config = config
        self.conn, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_forked_main, args=(child, fn), name=f"transient config {config}")
        self.proc.start()
        child.close()

    def result(self):
        try:
            kind, value = self.conn.recv()
        except EOFError:
            self.proc.join()
            raise CoasterError(f"transient: the process of configuration {self.config} ended without a result "
                               f"(exit status {self.proc.exitcode})") from None
        self.proc.join()
        self.conn.close()
        if kind == "error":
            raise CoasterError(f"transient, configuration {self.config}: {value}")
        return value

    def stop(self) -> None:
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(10.0)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join()
        self.conn.close()


def _forked_main(conn, fn) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)           # the parent ends it
    try:
        value = ("ok", fn())
    except CoasterError as exc:
        value = ("error", str(exc))
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        value = ("error", f"{type(exc).__name__}: {exc}")
    conn.send(value)
    conn.close()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    os._exit(0)


def _collect(job, results: dict, tables: list) -> None:
    cfg, md = job.result()
    results[config_key(job.config)] = cfg
    if md is not None:
        tables.append((job.config, md))


@contextlib.contextmanager
def _stopping(pending: list):
    """Ends the configurations' processes still running when the transient stops early."""
    try:
        yield
    finally:
        for job in pending:
            job.stop()


def plot_history(path: Path, runs: dict, config: int) -> None:
    """Fig. 3.6 / 3.9: maximum von Mises stress and displacement vs time, full and MSUP."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name, r in runs.items():
        style = {"lw": 1.6, "color": "k"} if name == "full" else {"lw": 0.8}
        ax[0].plot(r.t, r.sigma_vm_max / 1e6, label=name, **style)
        ax[1].plot(r.t, r.disp_max * 1e3, label=name, **style)
    ax[0].set_ylabel("max von Mises [MPa]")
    ax[1].set_ylabel("max displacement [mm]")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title(f"Configuration {config}")
    ax[0].legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
