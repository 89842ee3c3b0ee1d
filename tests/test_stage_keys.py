"""Stage keys cover every file a stage reads and the code it runs.

The table names, for every file shipped under models/ and tracks/spinner/, the stages that
read it. The test enumerates both directories, so a new file without a row fails here. Each
case edits one file of a temporary copy and computes every stage's key with the pipeline's
real key function and the stages' real declarations: exactly the stages of the row change
(the stages after them rerun in a real run only if their inputs' outputs change, through the
dependency hashes). A real short pipeline run then shows skip / rerun end to end, and that no
stage opened an input file it does not declare.
"""

import json
import shutil
from pathlib import Path

import pytest

from coaster_mj.pipeline import keys
from coaster_mj.pipeline.graph import Settings
from coaster_mj.pipeline.graphs import car as stage_defs
from coaster_mj.pipeline.graphs import sweep as sweep_defs
from coaster_mj.pipeline.run import run_pipeline
from coaster_mj.pipeline.runner import RECORD, HashCache, Reporter, stage_key

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = Path(__file__).parent / "fixtures" / "pipeline_track"
GRAPH = stage_defs.STAGES + [stage_defs.REPORT]

# file (relative to the repository) -> the stages whose library opens it
READERS = {
    # fatigue: it builds the beam for the margins' quasi-static stresses (moved out of transient)
    # flexible: the rigid-vs-flexible comparison rides the car again (its key holds them even
    # when --flexible is off: the stage then writes only why it did not run)
    "models/spinning_car.toml": {"model", "ride", "loadcases", "static", "modal", "transient", "fatigue",
                                 "calibrated", "dynamics", "replay", "flexible"},
    # dynamics: the realistic rides beside the rigid ones; flexible: the coupled rides beside the
    # rigid ones (both opt-in, but keyed by what they would read)
    "models/friction.toml": {"ride", "dynamics", "flexible"},
    "models/drag.toml": {"ride", "dynamics", "flexible"},
    "models/control.toml": {"ride", "dynamics", "flexible"},
    "models/limits/en13814_base_case.toml": {"accel", "replay", "dynamics"},     # replay: the limit lines
    "models/fatigue.toml": {"fatigue", "calibrated", "dynamics", "flexible"},   # S-N curve: damage, Miner, margins (not the transient)
    "tracks/spinner/track.csv": {"track", "model", "ride", "replay", "dynamics", "flexible"},
    "tracks/spinner/sections.toml": {"track", "model", "ride", "replay", "dynamics", "flexible"},
    # the flexible-beam variant: its [flexible_beam] parameters for the comparison stage
    "models/spinning_car_flexible.toml": {"flexible"},
    "tracks/spinner/layout.toml": set(),      # the builder's input: no stage reads it
    "tracks/spinner/summary.json": set(),     # the builder's report: no stage reads it
    "models/sweeps/spinner_operating_cases.toml": set(),   # only read with --sweep (SWEEP_READERS)
    "models/sweeps/spinner_train_cases.toml": set(),       # only read with --sweep of it (a train sweep)
    "models/sweeps/spinner_wheel_wear.toml": set(),        # only read with --sweep of it
    # the thesis's values beside ours: the report reads the installed copy (report.reference), not
    # one beside the vehicle, so editing this copy changes no key; the report declares the installed
    # file (keys.INPUTS "thesis_reference": tests/test_summaries_ride.py checks it)
    "models/thesis_reference.toml": set(),
    # the standards' reading beside EN 13814 (accel) and the steel of the verdict (report): as
    # the thesis's values, the libraries read the installed copies, not one beside the vehicle,
    # so editing this copy changes no key; accel and report declare the installed files
    # (keys.INPUTS astm_limits, steel_strength; test_installed_standard_files_are_declared)
    "models/limits/astm_f2291.toml": set(),
    "models/limits/steel_strength.toml": set(),
    # the compliant-wheel variant and the rails' irregularity it names: the dynamics stage's
    "models/spinning_car_realistic.toml": {"dynamics"},
    "models/irregularity.toml": {"dynamics"},
    "models/spinning_train.toml": set(),      # only read with a train file as --vehicle (TRAIN_READERS)
}

# pipeline --sweep models/sweeps/spinner_operating_cases.toml: the sweep stage reads the sweep
# file and, through it, the track, the vehicle, the ride parameters and the limits (the case
# key's inputs, sweep/case.py); the FE stages read the vehicle (and the S-N file) as before
SWEEP = "models/sweeps/spinner_operating_cases.toml"
SWEEP_GRAPH = sweep_defs.SWEEP_STAGES + [sweep_defs.SWEEP_REPORT]
SWEEP_READERS = {
    "models/spinning_car.toml": {"sweep", "static", "modal", "transient", "fatigue"},
    "models/friction.toml": {"sweep"},
    "models/drag.toml": {"sweep"},
    "models/control.toml": {"sweep"},
    "models/limits/en13814_base_case.toml": {"sweep"},
    "models/fatigue.toml": {"fatigue"},
    "tracks/spinner/track.csv": {"track", "sweep"},
    "tracks/spinner/sections.toml": {"track", "sweep"},
    "tracks/spinner/layout.toml": set(),
    "tracks/spinner/summary.json": set(),
    SWEEP: {"sweep"},
    "models/sweeps/spinner_train_cases.toml": set(),       # another sweep file: not this sweep's input
    "models/sweeps/spinner_wheel_wear.toml": set(),        # another sweep file: not this sweep's input
    "models/thesis_reference.toml": set(),
    "models/limits/astm_f2291.toml": set(),      # installed copies (see READERS)
    "models/limits/steel_strength.toml": set(),
    # the compliant-wheel variant and the rails' irregularity: the car graph's dynamics stage only
    "models/spinning_car_realistic.toml": set(),
    "models/irregularity.toml": set(),
    "models/spinning_train.toml": set(),
    "models/spinning_car_flexible.toml": set(),      # no sweep stage rides the flexible beam
}

# pipeline --vehicle models/spinning_train.toml: the train's ride reads the train file, the
# car file it names and the ride parameters beside that; every car's stages read the car file, the
# modal analysis (once per beam) the train (its cars' couplings) and the car file; the train's report
# reads the track too (each car's ride sheet)
TRAIN = "models/spinning_train.toml"
CARS = [f"car_{k}" for k in range(1, 5)]
PER_CAR = {f"cars/{c}/{s}" for c in CARS for s in ("loadcases", "static", "transient", "fatigue")}
TRAIN_READERS = {
    # flexible: the coupled train ride of the comparison stage (its key holds them with --flexible off)
    "models/spinning_car.toml": {"model", "ride", "modal", "replay", "flexible", *PER_CAR},
    "models/friction.toml": {"ride", "flexible"},
    "models/drag.toml": {"ride", "flexible"},
    "models/control.toml": {"ride", "flexible"},
    "models/limits/en13814_base_case.toml": {"accel", "replay"},
    "models/fatigue.toml": {"flexible", *(f"cars/{c}/fatigue" for c in CARS)},
    "tracks/spinner/track.csv": {"track", "model", "ride", "replay", "report", "flexible"},
    "tracks/spinner/sections.toml": {"track", "model", "ride", "replay", "report", "flexible"},
    "tracks/spinner/layout.toml": set(),
    "tracks/spinner/summary.json": set(),
    SWEEP: set(),
    "models/sweeps/spinner_train_cases.toml": set(),       # a sweep file: read only with --sweep
    "models/sweeps/spinner_wheel_wear.toml": set(),        # a sweep file: read only with --sweep
    "models/thesis_reference.toml": set(),
    "models/limits/astm_f2291.toml": set(),      # installed copies (see READERS)
    "models/limits/steel_strength.toml": set(),
    # the compliant-wheel variant and the rails' irregularity: the car graph's dynamics stage only
    "models/spinning_car_realistic.toml": set(),
    "models/irregularity.toml": set(),
    "models/spinning_car_flexible.toml": {"flexible"},   # the comparison's [flexible_beam] parameters
    # the per-car transient, fatigue and the replay: the FE's load-history check reads the train file
    TRAIN: {"model", "ride", "modal", "replay", "flexible", *(f"cars/{c}/{s}" for c in CARS for s in ("transient", "fatigue"))},
}


def _shipped_files() -> set[str]:
    return {str(p.relative_to(ROOT)) for d in ("models", "tracks/spinner") for p in (ROOT / d).rglob("*")
            if p.is_file()}


def test_the_table_covers_every_shipped_file():
    assert _shipped_files() == set(READERS) == set(SWEEP_READERS) == set(TRAIN_READERS)


def _copy(tmp_path: Path) -> tuple[Path, Path]:
    shutil.copytree(ROOT / "models", tmp_path / "models")
    shutil.copytree(ROOT / "tracks" / "spinner", tmp_path / "tracks" / "spinner")
    return tmp_path / "tracks" / "spinner", tmp_path / "models" / "spinning_car.toml"


def _keys(track: Path, vehicle: Path, cache: HashCache, root: Path = keys.PACKAGE_ROOT,
          sweep: Path | None = None) -> dict[str, str]:
    graph = GRAPH if sweep is None else SWEEP_GRAPH
    settings = Settings(sweep=None if sweep is None else str(sweep))
    deps = {s.name: f"output-of-{s.name}" for s in graph}      # outputs held fixed: direct reads only
    return {s.name: stage_key(s, track, vehicle, settings, {d: deps[d] for d in s.deps}, cache, root)
            for s in graph}


@pytest.mark.parametrize("rel", sorted(READERS))
def test_editing_a_file_changes_the_keys_of_its_readers_only(tmp_path, rel):
    track, vehicle = _copy(tmp_path)
    cache = HashCache(tmp_path / "cache.json")
    before = _keys(track, vehicle, cache)
    assert _keys(track, vehicle, cache) == before            # unchanged: every stage would skip
    path = tmp_path / rel
    path.write_bytes(path.read_bytes() + b"\n# edited\n")
    after = _keys(track, vehicle, cache)
    assert {n for n in before if before[n] != after[n]} == READERS[rel]


@pytest.mark.slow
@pytest.mark.parametrize("rel", sorted(SWEEP_READERS))
def test_with_sweep_editing_a_file_changes_the_keys_of_its_readers_only(tmp_path, rel):
    """The same with ``--sweep`` on the shipped example (its track and vehicle: the copies)."""
    track, vehicle = _copy(tmp_path)
    sweep = tmp_path / SWEEP
    cache = HashCache(tmp_path / "cache.json")
    before = _keys(track, vehicle, cache, sweep=sweep)
    assert _keys(track, vehicle, cache, sweep=sweep) == before
    path = tmp_path / rel
    path.write_bytes(path.read_bytes() + b"\n# edited\n")
    after = _keys(track, vehicle, cache, sweep=sweep)
    assert {n for n in before if before[n] != after[n]} == SWEEP_READERS[rel]


def _train_keys(track: Path, train: Path, cache: HashCache) -> dict[str, str]:
    """Every stage's key of a train's graph, each with the vehicle file it reads (its ``sources``: the runner's rule)."""
    from coaster_mj.pipeline.run import stage_graph
    from coaster_mj.pipeline.train import train_run

    graph = stage_graph(False, None, train_run(train))
    settings = Settings(configs=(1, 2))
    deps = {s.name: f"output-of-{s.name}" for s in graph}
    return {s.name: stage_key(s, track, train, settings, {d: deps[d] for d in s.deps}, cache)
            for s in graph}


@pytest.mark.slow
@pytest.mark.parametrize("rel", sorted(TRAIN_READERS))
def test_with_a_train_editing_a_file_changes_the_keys_of_its_readers_only(tmp_path, rel):
    """The same for the shipped train file: its ride, per-car stages, modal once."""
    track, _ = _copy(tmp_path)
    train = tmp_path / TRAIN
    cache = HashCache(tmp_path / "cache.json")
    before = _train_keys(track, train, cache)
    assert set(before) == {"track", "model", "ride", "accel", "modal", "replay", "flexible", "report", *PER_CAR}
    assert _train_keys(track, train, cache) == before
    path = tmp_path / rel
    path.write_bytes(path.read_bytes() + b"\n# edited\n")
    after = _train_keys(track, train, cache)
    assert {n for n in before if before[n] != after[n]} == TRAIN_READERS[rel]


def test_the_sweep_inputs_are_the_files_its_cases_hash(tmp_path):
    """What keys the sweep stage is what keys its cases (sweep.case.input_hashes), plus the file."""
    from coaster_mj.io.hashing import file_hash
    from coaster_mj.sweep.case import input_hashes
    from coaster_mj.sweep.spec import load_sweep

    _copy(tmp_path)
    spec = load_sweep(tmp_path / SWEEP)
    files = keys.sweep_files(tmp_path / SWEEP)
    assert files[0] == spec.path and set(files[1:]) == {
        tmp_path / "tracks/spinner/track.csv", tmp_path / "tracks/spinner/sections.toml",
        tmp_path / "models/spinning_car.toml", tmp_path / "models/friction.toml", tmp_path / "models/drag.toml",
        tmp_path / "models/control.toml", tmp_path / "models/limits/en13814_base_case.toml"}
    h = input_hashes(spec)
    assert {h["vehicle"], h["friction.toml"], h["limits"]} <= {file_hash(p) for p in files}


def test_declared_inputs_resolve_to_the_files_the_libraries_open(tmp_path):
    """The names resolve as the libraries resolve them: ride parameter files beside the vehicle
    (else shipped, sim.ride.load_ride_params), the track's CSV and sections.toml."""
    from coaster_mj.sim.ride import load_ride_params, track_files

    track, vehicle = _copy(tmp_path)
    params = load_ride_params([vehicle.parent])
    for name, p in params.files.items():
        assert keys.input_file(name.removesuffix(".toml"), track, vehicle) == p
    assert [p for p in keys.track_files(track) if p.is_file()] == track_files(track)
    # a vehicle without its own parameter files gets the shipped ones, as the ride does
    lone = tmp_path / "lone" / "car.toml"
    lone.parent.mkdir()
    shutil.copy(vehicle, lone)
    params = load_ride_params([lone.parent])
    assert keys.input_file("friction", track, lone) == params.files["friction.toml"]
    assert keys.input_file("fatigue", track, lone) == ROOT / "models" / "fatigue.toml"


def test_an_edit_of_any_imported_module_changes_the_key(tmp_path):
    """The transient reads its loads through loads/sampling.py, which its adapter never names:
    the import closure finds it. An edit reruns exactly the stages whose code imports it."""
    root = tmp_path / "coaster_mj"
    shutil.copytree(keys.PACKAGE_ROOT, root, ignore=shutil.ignore_patterns("__pycache__"))
    cache = HashCache(tmp_path / "cache.json")
    before = _keys(ROOT / "tracks" / "spinner", ROOT / "models" / "spinning_car.toml", cache, root)
    sampling = root / "loads" / "sampling.py"
    sampling.write_text(sampling.read_text() + "\n# edited\n")
    after = _keys(ROOT / "tracks" / "spinner", ROOT / "models" / "spinning_car.toml", cache, root)
    changed = {n for n in before if before[n] != after[n]}
    assert {"transient", "loadcases", "fatigue"} <= changed
    assert not changed & {"track", "model", "ride", "accel"}
    assert "coaster_mj.loads.sampling" in keys.code_modules(stage_defs.run_transient)
    # the ride's closure holds the friction law and the compiled step, not the FE
    ride = keys.code_modules(stage_defs.run_ride)
    assert {"coaster_mj.sim.friction", "coaster_mj.sim.mjc", "coaster_mj.jit"} <= set(ride)
    assert not [m for m in ride if m.startswith(("coaster_mj.fem", "coaster_mj.report.build"))]


def _statuses(out: Path) -> dict[str, str]:
    return json.loads((out / "summary.json").read_text())["stage_status"]


@pytest.mark.slow
def test_short_real_pipeline_skips_and_reruns(tmp_path):
    """Track, model, one ride on the short fixture circuit and the EN 13814 check, for real."""
    shutil.copytree(ROOT / "models", tmp_path / "models")
    shutil.copytree(FIXTURE, tmp_path / "trk", ignore=shutil.ignore_patterns("*.py"))
    track, vehicle, out = tmp_path / "trk", tmp_path / "models" / "spinning_car.toml", tmp_path / "out"
    s = Settings(configs=(1,), replay=False)

    def run():
        run_pipeline(track, vehicle, out, s, until="accel", reporter=Reporter(lambda line: None))
        return _statuses(out)

    assert run() == {"track": "done", "model": "done", "ride": "done", "accel": "done", "report": "done"}
    for name in ("track", "model", "ride", "accel"):
        assert json.loads((out / name / RECORD).read_text())["undeclared_reads"] == []
    assert set(run().values()) == {"skipped"}                 # nothing changed: nothing runs

    limits = tmp_path / "models" / "limits" / "en13814_base_case.toml"
    limits.write_text(limits.read_text() + "\n# edited\n")
    assert run() == {"track": "skipped", "model": "skipped", "ride": "skipped", "accel": "done",
                     "report": "done"}

    friction = tmp_path / "models" / "friction.toml"
    friction.write_text(friction.read_text() + "\n# edited\n")
    st = run()
    assert st["track"] == st["model"] == "skipped" and st["ride"] == "done"


@pytest.mark.parametrize("jobs", [1, 2])
def test_the_read_audit_names_an_undeclared_read(tmp_path, jobs):
    """A stage that opens a file beside the vehicle without declaring it is caught, in a
    stage's own process too (a parallel run)."""
    from coaster_mj.io.summary import write_summary
    from coaster_mj.pipeline.graph import Stage
    from coaster_mj.pipeline.runner import run_stages

    track = tmp_path / "trk"
    track.mkdir()
    (track / "track.csv").write_text("x\n")
    vehicle = tmp_path / "car" / "car.toml"
    vehicle.parent.mkdir()
    vehicle.write_text("# vehicle\n")
    (vehicle.parent / "secret.toml").write_text("k = 1\n")

    def sneaky(ctx):
        value = len((ctx.vehicle.parent / "secret.toml").read_text()) + len(ctx.vehicle.read_text())
        write_summary(ctx.work, {"value": value})

    out = tmp_path / "out"
    res = run_stages([Stage(name="a", run=sneaky, reads=("vehicle",))], track, vehicle, out, Settings(),
                     reporter=Reporter(lambda line: None), jobs=jobs)
    assert res[0].status == "done"
    record = json.loads((out / "a" / RECORD).read_text())
    assert record["undeclared_reads"] == [str((vehicle.parent / "secret.toml").resolve())]


def test_installed_standard_files_are_declared():
    """The accel stage keys the ASTM F2291 limits and the report the steel strength it reads:
    the installed files of coaster_mj.accel.limits and coaster_mj.report.verdict."""
    from coaster_mj.accel.limits import STANDARD_FILES
    from coaster_mj.report.verdict import STRENGTH_FILE

    by = {s.name: s for s in GRAPH}
    assert "astm_limits" in by["accel"].reads and "steel_strength" in by["report"].reads
    files = {n: keys.INPUTS[n](FIXTURE, ROOT / "models" / "spinning_car.toml") for n in ("astm_limits", "steel_strength")}
    assert [p.resolve() for p in files["astm_limits"]] == [Path(STANDARD_FILES["astm-f2291"]).resolve()]
    assert [p.resolve() for p in files["steel_strength"]] == [Path(STRENGTH_FILE).resolve()]
