"""The stage graph: run settings, what a stage adapter gets (``Context``), a stage's
declaration (``Stage``: its inputs, the stages it reads, the settings and code that key it),
and the selection of a sub-graph (``--until``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from coaster_mj.errors import CoasterError
from coaster_mj.pipeline import keys


@dataclasses.dataclass
class Settings:
    """Run settings of the pipeline; defaults follow the thesis (reason next to each)."""

    configs: tuple[int, ...] = (1, 2, 3, 4)    # the four occupancies of §2.7.1
    sample_dt: float = 0.25                    # loadcase and transient sampling, §3.1 / §3.5
    modes: tuple[int, ...] = (3, 7, 10, 13)    # mode counts of Tables 3.7-3.8
    n_modal: int = 13                          # 13 modes below 1000 Hz, §3.6.1
    mesh_size: float | None = None             # None: the vehicle file's default mesh
    workers: int = 0                           # 0: one process per core, at most one per ride
    replay: bool = True                        # write OUT/ride.rrd
    replay_frame_s: float = 1.0                # beam stress frames in the replay: one per second
                                               # keeps the recording small (surface x frames colours)
    dynamics: bool = False                     # --dynamics: the realistic rides beside the rigid ones
                                               # (opt-in: one more full ride per configuration)
    flexible: bool = False                     # --flexible: the rigid-vs-flexible comparison stage, opt-in
                                               # (a second, coupled ride of every configuration)
    sweep: str | None = None                   # --sweep: the sweep file run in place of the configurations
                                               # (its content keys the sweep stage, not its path)

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


@dataclasses.dataclass
class Context:
    """What an adapter gets: where its inputs are and where it writes (``work``)."""

    track: Path
    vehicle: Path
    out: Path
    settings: Settings
    work: Path                                  # the stage's temporary directory
    progress: Callable[[float | None, str], None] = lambda frac, text: None
    deps: tuple[str, ...] = ()                  # stages it may read (finished in this run)
    aliases: Mapping[str, str] = dataclasses.field(default_factory=dict)   # Stage.aliases
    cores: int = 1                              # the cores this stage may use (its share of --jobs)

    def stage_dir(self, name: str) -> Path:
        """The finished directory of an earlier stage: OUT/<name>, or where the stage's
        ``aliases`` put it (a train's per-car stage: ``ride`` -> OUT/ride/car_K)."""
        return self.out / self.aliases.get(name, name)

    def input_sweep(self) -> Path:
        """The sweep file of ``--sweep`` (the input name ``keys.SWEEP_INPUT``)."""
        if self.settings.sweep is None:
            raise CoasterError("this stage needs a sweep file (pipeline --sweep)")
        return Path(self.settings.sweep)

    def input(self, name: str) -> Path:
        """The file a declared input name stands for (``keys.INPUTS``), e.g. ``"limits"``."""
        return keys.input_file(name, self.track, self.vehicle)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Stage:
    """One node of the graph, built by keyword: what it runs, what it reads, what keys it.

    The runner knows nothing of what a stage computes: it calls ``run(ctx, **params)`` in a
    process of its own once every stage of ``deps`` is done, and keys it by ``reads``,
    ``settings``, ``params``, the output hashes of ``deps`` and its code (``keys.stage_key``).
    """

    name: str                       # directory below OUT (and the name in the graph)
    run: Callable[..., None]        # adapter: run(ctx, **params) writes ctx.work (incl. summary.json)
    title: str = ""                 # what the report and the progress display call it
    deps: tuple[str, ...] = ()      # stages whose directories it reads
    reads: tuple[str | Path, ...] = ("track", "vehicle")   # external inputs: keys.INPUTS names, or
    #                                 files by path (keyed and audited as the named ones)
    settings: tuple[str, ...] = ()  # Settings fields that change its result
    code: tuple[str, ...] = ()      # extra coaster_mj modules whose source enters the key (the
    #                                 adapter's imports are found by keys.code_modules)
    needs_all: bool = True          # False: runs on the deps that finished (the report)
    sources: Mapping[str, Path] = dataclasses.field(default_factory=dict)   # the run's "track" or
    #                                 "vehicle" replaced for this stage (its ctx.track / ctx.vehicle)
    aliases: Mapping[str, str] = dataclasses.field(default_factory=dict)    # name -> directory below
    #                                 OUT that ctx.stage_dir(name) opens, where it is not OUT/<name>
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)     # keyword arguments of
    #                                 run (JSON values: they enter the key)
    cost: float = 1.0               # its work relative to the others': of the stages ready at once,
    #                                 those with the most work ahead of them start first

    def inputs(self, track: Path, vehicle: Path) -> tuple[Path, Path]:
        """The track and vehicle this stage reads in a run of ``track`` and ``vehicle``."""
        return Path(self.sources.get("track", track)), Path(self.sources.get("vehicle", vehicle))


def check_graph(stages: list[Stage]) -> None:
    seen: set[str] = set()
    for st in stages:
        missing = [d for d in st.deps if d not in seen]
        if missing:
            raise CoasterError(f"pipeline stage '{st.name}' depends on {missing}, which do not run before it")
        seen.add(st.name)


def select(stages: list[Stage], until: str | None) -> list[Stage]:
    """The stages up to and including ``until`` together with what they need."""
    if until is None:
        return stages
    names = [s.name for s in stages]
    if until not in names:
        raise CoasterError(f"--until: unknown stage '{until}' (stages: {', '.join(names)})")
    by_name = {s.name: s for s in stages}
    need: set[str] = set()
    todo = [until]
    while todo:
        n = todo.pop()
        if n not in need:
            need.add(n)
            todo.extend(by_name[n].deps)
    return [s for s in stages if s.name in need]

