"""What a pipeline stage reads, and the key derived from it (the cache of ``runner.py``).

A stage declares the external files it reads by name (:data:`INPUTS`: ``track``, ``vehicle``,
``friction``, ...); :func:`declared_files` resolves the names for a run's track and vehicle
exactly as the stage's library resolves them, and :func:`stage_key` hashes

- the stage's settings, the content of every declared file, the output hashes of the stages
  it reads, the package version;
- its code: the source of its adapter (``graphs/``) and of every ``coaster_mj`` module in
  the transitive closure of the imports of that adapter (:func:`code_modules`, found by
  parsing the source, function-local imports and ``importlib`` names included), so an edit of
  any module a stage runs (e.g. ``loads/sampling.py`` for the transient) reruns it.

The ride parameter files, the limits and the S-N file are looked up beside the vehicle file
first and else in the shipped ``models/`` (the rule of :func:`coaster_mj.sim.ride.load_ride_params`),
so a vehicle directory holding its own ``friction.toml`` or ``fatigue.toml`` is honoured.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import inspect
import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaster_mj import __version__
from coaster_mj.io.hashing import code_hash
from coaster_mj.io.shipped import shipped_file
from coaster_mj.io.toml import read_toml
from coaster_mj.pipeline.libs import require
from coaster_mj.report.reference import REFERENCE_FILE

PACKAGE = "coaster_mj"
PACKAGE_ROOT = Path(__file__).resolve().parents[1]
_MODULE_NAME = re.compile(r"^coaster_mj(\.[A-Za-z_]\w*)*$")
# the orchestration (coaster_mj.pipeline and its modules): it runs a stage but computes none of
# its results (the adapters in stages.py are hashed one by one instead); following its imports
# would tie every stage to all
ORCHESTRATION = "coaster_mj.pipeline"


def is_orchestration(module: str) -> bool:
    return module == ORCHESTRATION or module.startswith(ORCHESTRATION + ".")


def track_files(track: Path) -> list[Path]:
    """The files :func:`coaster_mj.track.load_track` reads: the CSV and the sections.toml beside it."""
    csv = track / "track.csv" if track.is_dir() else track
    return [csv, csv.parent / "sections.toml"]


def model_file(vehicle: Path, relative: str) -> Path:
    """A parameter file beside the vehicle file if there is one, else the shipped default."""
    own = vehicle.parent / relative
    return own if own.is_file() else shipped_file(f"models/{relative}")


# name -> the files it stands for, given (track, vehicle); a stage lists the names it reads
INPUTS: dict[str, Callable[[Path, Path], list[Path]]] = {
    "track": lambda track, vehicle: track_files(track),
    "vehicle": lambda track, vehicle: [vehicle],
    "friction": lambda track, vehicle: [model_file(vehicle, "friction.toml")],
    "drag": lambda track, vehicle: [model_file(vehicle, "drag.toml")],
    "control": lambda track, vehicle: [model_file(vehicle, "control.toml")],
    # the dynamics stage's realistic car (compliant wheels) and the irregularity file it names
    "realistic_vehicle": lambda track, vehicle: [realistic_vehicle_file(vehicle)],
    "irregularity": lambda track, vehicle: realistic_irregularity_files(vehicle),
    "limits": lambda track, vehicle: [model_file(vehicle, "limits/en13814_base_case.toml")],
    "fatigue": lambda track, vehicle: [model_file(vehicle, "fatigue.toml")],
    # the flexible-beam parameters a rigid vehicle is compared with (the flexible stage,
    # coaster_mj.fem.flex_compare.flexible_vehicle): the variant beside the vehicle, else shipped
    "flexible_beam": lambda track, vehicle: [model_file(vehicle, "spinning_car_flexible.toml")],
    # a train file's car file, and the ride parameters beside it: the train's ride reads both
    "car": lambda track, vehicle: train_car_files(vehicle)[:1],
    "car_params": lambda track, vehicle: train_car_files(vehicle)[1:],
    # the thesis's reference values the report prints beside ours: always the shipped file
    "thesis_reference": lambda track, vehicle: [shipped_file(REFERENCE_FILE)],
    # the ASTM F2291 limits the accel stage reads beside EN 13814's (coaster_mj.accel.limits
    # STANDARD_FILES) and the steel strength of the report's verdict (coaster_mj.report.verdict):
    # always the shipped files, as the libraries read them
    "astm_limits": lambda track, vehicle: [shipped_file("models/limits/astm_f2291.toml")],
    "steel_strength": lambda track, vehicle: [shipped_file("models/limits/steel_strength.toml")],
}


REALISTIC_VEHICLE = "spinning_car_realistic.toml"


def realistic_vehicle_file(vehicle: Path) -> Path:
    """The realistic variant of the car (compliant wheels, irregular rails) the dynamics stage
    rides: ``spinning_car_realistic.toml`` beside the vehicle file, else the shipped one."""
    return model_file(Path(vehicle), REALISTIC_VEHICLE)


def realistic_irregularity_files(vehicle: Path) -> list[Path]:
    """The irregularity file the realistic vehicle's [contact] names (relative to it), or none."""
    real = realistic_vehicle_file(vehicle)
    name = read_toml(real).get("contact", {}).get("irregularity", "") if real.is_file() else ""
    return [real.parent / name] if isinstance(name, str) and name else []


def train_car_files(vehicle: Path) -> list[Path]:
    """The car file a train file names (``coaster_mj.vehicle.train``) and the ride's parameter
    files beside it (the train's ride reads them there: ``sim.train_run.simulate_train``); none
    for a single car."""
    is_train_file = require("ride", "coaster_mj.vehicle.train", "is_train_file")
    if not is_train_file(vehicle):
        return []
    car = Path(require("ride", "coaster_mj.vehicle.train", "load_train")(vehicle).car_path)
    return [car, *(model_file(car, name) for name in ("friction.toml", "drag.toml", "control.toml"))]


# the input of the sweep stages (``pipeline --sweep``): the sweep file and every file its cases
# read, resolved from the sweep file itself (its [sweep] track, vehicle, models, limits)
SWEEP_INPUT = "sweep"


def sweep_files(sweep: Path) -> list[Path]:
    """The sweep file and the files its cases read (:func:`coaster_mj.sweep.case.input_files`)."""
    # the sweep's libraries load only for a sweep run (libs.py)
    load_sweep = require("sweep", "coaster_mj.sweep.spec", "load_sweep")
    input_files = require("sweep", "coaster_mj.sweep.case", "input_files")
    spec = load_sweep(sweep, check_inputs=False)   # the files are hashed here; the run validates them
    return [spec.path, *(p for ps in input_files(spec).values() for p in ps)]


def input_file(name: str, track: Path, vehicle: Path) -> Path:
    """The one file a single-file input name stands for (what the adapter passes its library)."""
    files = INPUTS[name](Path(track), Path(vehicle))
    if len(files) != 1:
        raise ValueError(f"input '{name}' is {len(files)} files")
    return files[0]


def declared_files(reads: tuple[str | Path, ...], track: Path, vehicle: Path,
                   sweep: Path | None = None) -> dict[str, list[Path]]:
    """Every declared input name of a stage with the files it resolves to (``sweep``: the
    sweep file of the run, for the input name :data:`SWEEP_INPUT`); files declared by path
    come under ``"files"``."""
    names = [r for r in reads if isinstance(r, str)]
    paths = [Path(r) for r in reads if not isinstance(r, str)]
    unknown = [r for r in names if r not in INPUTS and r != SWEEP_INPUT]
    if unknown:
        raise ValueError(f"unknown stage input(s) {unknown} (known: {', '.join(INPUTS)}, {SWEEP_INPUT})")
    if SWEEP_INPUT in names and sweep is None:
        raise ValueError(f"a stage reading '{SWEEP_INPUT}' needs the run's sweep file")
    files = {r: sweep_files(Path(sweep)) if r == SWEEP_INPUT else INPUTS[r](Path(track), Path(vehicle))
             for r in names}
    if paths:
        files["files"] = paths
    return files


# ------------------------------------------------------------------------------ code closure
def module_path(name: str, root: Path = PACKAGE_ROOT) -> Path | None:
    """The source file of module ``name`` (``coaster_mj.x.y``) below ``root``, if it exists."""
    parts = name.split(".")[1:]
    base = root.joinpath(*parts)
    for cand in (base / "__init__.py", base.with_suffix(".py")) if parts else (root / "__init__.py",):
        if cand.is_file():
            return cand
    return None


def _names_in(tree: ast.AST, module: str, is_package: bool, root: Path) -> set[str]:
    """The coaster_mj modules a piece of source imports (anywhere in it) or names as a string."""
    return {m for m in _candidates(tree, module, is_package) if module_path(m, root)}


def _candidates(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """What :func:`_names_in` finds before the check that each name is a module of the tree
    (a function of the source alone, so it can be remembered by the source's hash)."""
    found: set[str] = set()
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if _MODULE_NAME.match(a.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if not _MODULE_NAME.match(base):
                continue
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)     # a submodule, if it is one
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and _MODULE_NAME.match(node.value):
            found.add(node.value)       # importlib.import_module("coaster_mj.x") and the like
    return found


def _with_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts) + 1)}


def import_closure(modules: set[str], root: Path = PACKAGE_ROOT, file_hash: Callable[[Path], str] | None = None,
                   memo: dict[str, list[str]] | None = None) -> set[str]:
    """Every coaster_mj module that importing ``modules`` runs (packages' ``__init__`` included).

    ``memo`` (with ``file_hash``): the imports found in a source file, by module name and the
    file's SHA-256, kept between runs (the pipeline's hash cache), so that an unchanged
    package is not parsed again.
    """
    seen: set[str] = set()
    where: dict[str, Path | None] = {}          # module_path of this closure, each name once

    def path_of(name: str) -> Path | None:
        if name not in where:
            where[name] = module_path(name, root)
        return where[name]

    todo = [p for m in modules for p in _with_parents(m)]
    while todo:
        m = todo.pop()
        if m in seen or is_orchestration(m):
            continue
        path = path_of(m)
        if path is None:
            continue
        seen.add(m)
        for dep in _deps(path, m, root, file_hash, memo, path_of):
            todo.extend(_with_parents(dep) - seen)
    return seen


def _deps(path: Path, module: str, root: Path, file_hash, memo, path_of) -> frozenset[str]:
    if memo is None or file_hash is None:
        return _module_deps(str(path), path.stat().st_mtime_ns, module, str(root))
    package = path.name == "__init__.py"     # relative imports resolve from the package itself
    key = f"{module}:{int(package)}:{file_hash(path)}"
    found = memo.get(key)
    if found is None:
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        found = memo[key] = sorted(_candidates(tree, module, package))
    return frozenset(m for m in found if path_of(m))


@functools.lru_cache(maxsize=1024)
def _module_deps(path: str, mtime_ns: int, module: str, root: str) -> frozenset[str]:
    """The coaster_mj modules one source file imports (memoised by file and mtime)."""
    tree = ast.parse(Path(path).read_text(encoding="utf-8"), path)
    return frozenset(_names_in(tree, module, Path(path).name == "__init__.py", Path(root)))


def _source(f: Callable) -> str | None:
    """``inspect.getsource(f)`` (None where there is none), read once per version of its file:
    every stage's key asks for its adapter's source three times."""
    try:
        path = inspect.getsourcefile(f)
        stamp = os.stat(path).st_mtime_ns if path else None
    except (OSError, TypeError):
        return None
    return _source_at(f, path, stamp)


@functools.lru_cache(maxsize=256)
def _source_at(f: Callable, path: str | None, stamp: int | None) -> str | None:
    try:
        return inspect.getsource(f)
    except (OSError, TypeError):
        return None


@functools.lru_cache(maxsize=256)
def _tree_of(src: str) -> ast.AST | None:
    try:
        return ast.parse(src.lstrip())
    except SyntaxError:
        return None


def _adapter_functions(fn: Callable) -> list[Callable]:
    """``fn`` and the helper functions of the orchestration that it calls (``_track_inputs``, ...,
    also those of another graph module: a train's adapter calls the single car's helpers)."""
    out, todo = [], [fn]
    while todo:
        f = todo.pop()
        if f in out:
            continue
        out.append(f)
        src = _source(f)
        tree = _tree_of(src) if src is not None else None
        if tree is None:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Name):
                g = f.__globals__.get(node.id)
                if inspect.isfunction(g) and is_orchestration(g.__module__ or "") and g not in out:
                    todo.append(g)
    return out


def adapter_sources(fn: Callable) -> list[str]:
    """The source text of a stage's adapter and of the helpers it calls."""
    srcs = []
    for f in _adapter_functions(fn):
        src = _source(f)
        srcs.append(src if src is not None else getattr(f, "__qualname__", repr(f)))
    return srcs


def code_modules(run: Callable, extra: tuple[str, ...] = (), root: Path = PACKAGE_ROOT,
                 file_hash: Callable[[Path], str] | None = None, memo: dict[str, list[str]] | None = None) -> list[str]:
    """The coaster_mj modules a stage's adapter runs: what its source imports or names (and the
    modules of the package objects it uses, e.g. ``write_summary`` -> ``coaster_mj.io``), closed
    over imports."""
    start = set(extra)
    for f in _adapter_functions(run):
        mod = f.__module__ or ""
        if _MODULE_NAME.match(mod):
            start.add(mod)
        src = _source(f)
        tree = _tree_of(src) if src is not None else None
        if tree is None:
            continue
        start |= _names_in(tree, mod, False, root)
        for node in ast.walk(tree):
            if isinstance(node, ast.Name):
                g = f.__globals__.get(node.id)
                gm = getattr(g, "__module__", None) if not inspect.ismodule(g) else getattr(g, "__name__", None)
                if isinstance(gm, str) and _MODULE_NAME.match(gm):
                    start.add(gm)
    return sorted(import_closure(start, root, file_hash, memo))


# ------------------------------------------------------------------------------ the key
def stage_key(stage: Any, track: Path, vehicle: Path, settings: dict[str, Any], dep_hashes: dict[str, str],
              file_hash: Callable[[Path], str], root: Path = PACKAGE_ROOT,
              imports: dict[str, list[str]] | None = None) -> str:
    """The content hash that decides whether ``stage`` (a ``pipeline.Stage``) must run;
    ``track`` and ``vehicle``: those the stage reads (``Stage.inputs``).

    ``settings``: the run's settings as a dict (its ``sweep``: the sweep file); ``file_hash``: SHA-256 of a file (the pipeline
    passes its hash cache); a declared file that does not exist hashes as ``None``; ``imports``:
    the memo of :func:`import_closure` (the pipeline keeps it in its hash cache).
    Paths do not enter the key (only names and contents), so a moved directory keeps its cache.
    """
    files = declared_files(stage.reads, track, vehicle, settings.get("sweep"))
    payload = {
        "stage": stage.name,
        "version": __version__,
        "settings": {k: settings[k] for k in stage.settings},
        "inputs": {name: [[p.name, file_hash(p) if p.is_file() else None] for p in paths]
                   for name, paths in files.items()},
        "deps": dep_hashes,
        **({"params": stage.params} if stage.params else {}),
        "adapter": hashlib.sha256("\n".join(adapter_sources(stage.run)).encode()).hexdigest(),
        "code": code_hash([module_path(m, root) for m in code_modules(stage.run, stage.code, root, file_hash, imports)],
                          root, file_hash),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()
