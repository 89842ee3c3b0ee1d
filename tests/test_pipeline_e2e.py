"""End-to-end: the whole pipeline on the short fixture circuit with a coarse beam mesh.

Every stage runs for real (MuJoCo rides, EN 13814, loadcases, scikit-fem static, modal,
transient, mode superposition, fatigue, replay, report); the test checks each stage's
summary.json, the report naming every stage, the pipeline summary's keys, that ``--jobs 1``
gives the parallel run's results, that an edit reruns exactly the stages that read the file,
and that a run with nothing changed skips everything.
"""

import json
import time
from pathlib import Path

import pytest
from support.results import differences

from coaster_mj.pipeline.graph import Settings
from coaster_mj.pipeline.graphs.car import STAGES
from coaster_mj.pipeline.run import run_pipeline
from coaster_mj.pipeline.runner import Reporter
from coaster_mj.report.build import ORDER

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

FIXTURE = Path(__file__).parent / "fixtures" / "pipeline_track"
COARSE = 0.06   # m, FE element size: a coarse mesh keeps the FE stages to seconds
CONFIGS = (1, 2)   # two occupancies: the stages that run per configuration, side by side


def _check_run(out: Path, summary: dict, lines: list[str], wall: float) -> None:
    """The fresh run's outputs: every stage's summary and read audit, the report, the replay,
    the ParaView files and the pipeline summary's keys."""
    assert summary["complete"], lines
    for st in STAGES:
        s = json.loads((out / st.name / "summary.json").read_text())
        assert s["coaster_mj_version"]
        # every input file the stage opened is one its key covers (keys.py)
        assert json.loads((out / st.name / ".stage.json").read_text())["undeclared_reads"] == [], st.name
    for cfg in CONFIGS:
        assert (out / "ride" / f"config_{cfg}" / "timeseries.parquet").is_file()
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    for key, stage, _, _ in ORDER:
        assert f"({key})" in html and f"({key})" in md
        assert f"Stage {stage} did not finish" not in html
    # the replay: rides and the beam's stress mesh in one recording, read back with rerun's reader
    import rerun.chunk as rc

    ents = {ch.entity_path for ch in rc.RrdReader(str(out / "ride.rrd")).store().stream()}
    for cfg in CONFIGS:
        assert f"/config_{cfg}/car/beam" in ents and f"/config_{cfg}/car/beam/stress" in ents
    # ParaView: the governing static fields (largest sigma and d per set) and the transient's worst instant
    from coaster_mj.fem.vtk_io import read_pvd

    static = read_pvd(out / "static" / "vtu" / "static.pvd")
    assert {e["group"] for e in static} == {"conventional", "optimized"} and 2 <= len(static) <= 4
    assert all(e["path"].is_file() for e in static)
    for cfg in CONFIGS:
        worst = read_pvd(out / "transient" / f"config_{cfg}" / "field_worst.pvd")
        assert len(worst) == 1 and worst[0]["path"].is_file()
    rep = json.loads((out / "replay" / "summary.json").read_text())
    # the quasi-static field shown per frame follows the full transient's per-step maximum
    assert max(rep["max_rel_diff_to_transient"].values()) < 0.02
    top = json.loads((out / "summary.json").read_text())
    assert isinstance(top["accel_passed"], bool)
    assert top["n_conventional"] == 12 and top["n_optimized"] >= 4
    assert top["sigma_vm_max_optimized_pa"] <= top["sigma_vm_max_conventional_pa"]
    assert set(top["sigma_vm_max_transient_pa"]) == {f"config_{c}" for c in CONFIGS}
    assert top["fatigue_damage_per_cycle"] is not None
    assert set(top["stage_wall_s"]) >= {s.name for s in STAGES}
    print(f"end-to-end pipeline, --jobs 2: {wall:.1f} s;", {k: round(v or 0, 1) for k, v in top["stage_wall_s"].items()})


def _results(out: Path) -> dict:
    """Every summary.json below ``out`` (the pipeline's and each stage's), with the run's own
    directory written as OUT and the run's shape (``max_stages_at_once``) left out; measured
    times are left out by the comparison (tests.support.results)."""

    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if k not in ("max_stages_at_once", "finished_utc")}
        return [strip(x) for x in v] if isinstance(v, list) else v

    return {str(p.relative_to(out)): strip(json.loads(p.read_text().replace(str(out), "OUT")))
            for p in sorted(out.rglob("summary.json")) if ".pipeline" not in p.parts}


@pytest.mark.slow
def test_pipeline_end_to_end_in_parallel_and_in_one_job(tmp_path):
    """A fresh parallel run (--jobs 2) on the fixture circuit and its outputs; the same run with
    --jobs 1: every summary value of every stage and of the pipeline to 1e-12 relative; then, in
    the parallel run's directory, an edit of the S-N file reruns exactly the stages that read it
    and the report, and a run with nothing changed skips everything, fast."""
    import shutil

    models = tmp_path / "models"
    shutil.copytree(Path(__file__).parents[1] / "models", models)
    vehicle = models / "spinning_car.toml"
    settings = Settings(configs=CONFIGS, mesh_size=COARSE)
    lines: list[str] = []
    t0 = time.perf_counter()
    two = run_pipeline(FIXTURE, vehicle, tmp_path / "two", settings, reporter=Reporter(lines.append), jobs=2)
    _check_run(tmp_path / "two", two, lines, time.perf_counter() - t0)
    quiet = Reporter(lambda line: None)
    one = run_pipeline(FIXTURE, vehicle, tmp_path / "one", settings, reporter=quiet, jobs=1)
    assert one["complete"]
    assert one["max_stages_at_once"] == 1 and two["max_stages_at_once"] == 2
    a, b = _results(tmp_path / "one"), _results(tmp_path / "two")
    assert set(a) == set(b) and len(a) > 12
    diff = differences(a, b, 1e-12)
    assert diff == [], "\n".join(diff)
    # the fatigue stage reads the transient's stress basis: no factorisation of its own
    records = {s.name: json.loads((tmp_path / "two" / s.name / ".stage.json").read_text()) for s in STAGES}
    assert records["fatigue"]["counts"].get("factorizations", 0) == 0
    # the beam's K is factorised once, by the transient (the modes and the static load shapes
    # come from it); the calibrated beam's K once, by its own stage
    assert {n: r["counts"].get("factorizations", 0) for n, r in records.items() if r["counts"].get("factorizations")} \
        == {"transient": 1, "calibrated": 1}
    assert two["counts"]["factorizations"] == sum(r["counts"].get("factorizations", 0) for r in records.values())
    assert all(r["undeclared_reads"] == [] for r in records.values())

    fatigue = models / "fatigue.toml"
    fatigue.write_text(fatigue.read_text() + "\n# edited\n")
    again = run_pipeline(FIXTURE, vehicle, tmp_path / "two", settings, reporter=quiet, jobs=2)
    # flexible: the comparison stage declares the S-N file (its fatigue figures; off here, it
    # reruns only to write that it did not run)
    rerun = {"fatigue", "calibrated", "dynamics", "flexible", "report"}   # the stages that declare the S-N file
    assert {k for k, v in again["stage_status"].items() if v == "done"} == rerun
    assert {v for k, v in again["stage_status"].items() if k not in rerun} == {"skipped"}
    t0 = time.perf_counter()
    unchanged = run_pipeline(FIXTURE, vehicle, tmp_path / "two", settings, reporter=quiet, jobs=2)
    wall = time.perf_counter() - t0
    assert set(unchanged["stage_status"].values()) == {"skipped"} and unchanged["counts"] == {"factorizations": 0}
    assert wall < 10
    print(f"unchanged parallel rerun: {wall:.2f} s")
