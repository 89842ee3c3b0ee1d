"""End-to-end: the pipeline of a real 2-car train on the short fixture circuit.

Every stage runs for real: the train's MuJoCo ride (coupled cars), EN 13814 of every seat of
every car, modal once, per car loadcases, static, transient, fatigue, the train's replay and
report. The checks hold the aggregation against the per-car files and against numbers
recomputed here from the ride's own time series: the governing seat is the largest of the
cars' worst criteria, car 2 seats the train's pattern (1100) and not the car file's
configuration 1 (all four seats), the largest pivot force is that of the timeseries, and the
drawbar between the two cars pulls both beams with the same force (massless drawbar).
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from coaster_mj.accel.summary import AccelSummary, TrainAccelSummary
from coaster_mj.pipeline.graph import Settings
from coaster_mj.pipeline.run import run_pipeline
from coaster_mj.pipeline.runner import Reporter

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

FIXTURE = Path(__file__).parent / "fixtures" / "pipeline_track"
CAR = Path(__file__).parents[1] / "models" / "spinning_car.toml"
COARSE = 0.06   # m, FE element size: a coarse mesh keeps the FE stages to seconds
PER_CAR = ("loadcases", "static", "transient", "fatigue")


def _resultant(path: Path, joint: str) -> tuple[np.ndarray, np.ndarray]:
    tab = pq.read_table(path, columns=["t", *(f"{joint}_F{c}" for c in "xyz")])
    f = np.sqrt(sum(tab.column(f"{joint}_F{c}").to_numpy() ** 2 for c in "xyz"))
    return tab.column("t").to_numpy(), f


@pytest.fixture(scope="module")
def train_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    # the car file beside the train file: the read audit then watches both (one input directory)
    shutil.copy(CAR, root / CAR.name)
    train = root / "train2.toml"
    train.write_text(f'[train]\nname = "two cars"\ncar = "{CAR.name}"\ncars = 2\npitch = 4.5\n\n'
                     '[occupancy]\npatterns = ["1111-1100"]\n')
    out = root / "out"
    lines: list[str] = []
    summary = run_pipeline(FIXTURE, train, out, Settings(configs=(1,), mesh_size=COARSE),
                           reporter=Reporter(lines.append))
    return out, train, summary, lines


def test_train_pipeline_layout_and_records(train_run):
    out, _, summary, lines = train_run
    assert summary["complete"], lines
    for car in ("car_1", "car_2"):
        assert (out / "ride" / car / "config_1" / "timeseries.parquet").is_file()
        assert (out / "accel" / car / "summary.json").is_file()
        for st in PER_CAR:
            rec = json.loads((out / "cars" / car / st / ".stage.json").read_text())
            assert rec["undeclared_reads"] == [], (car, st)
        assert not (out / "cars" / car / "modal").exists()         # the beam is the car file's: not per car
        # each car's transient reuses the modes of its beam (with the car's coupling pilots)
        assert json.loads((out / "cars" / car / "transient" / "summary.json").read_text())["modes_reused"], car
    # modal once per beam: the lead car's (its rear coupling pilot) and the last car's (front)
    assert (out / "modal" / "modes.npz").is_file() and (out / "modal" / "couplings_front" / "modes.npz").is_file()
    assert not (out / "modal" / "couplings_front_rear").exists()          # no middle car in a 2-car train
    for st in ("track", "model", "ride", "accel", "modal", "replay", "flexible"):
        assert json.loads((out / st / ".stage.json").read_text())["undeclared_reads"] == [], st
    assert set(summary["stage_status"]) == {"track", "model", "ride", "accel", "modal", "replay", "flexible", "report",
                                            *(f"cars/car_{k}/{s}" for k in (1, 2) for s in PER_CAR)}


def test_train_accel_governs_over_every_seat_of_every_car(train_run):
    out, _, summary, _ = train_run
    top = TrainAccelSummary.read(out / "accel")
    cars = {c: AccelSummary.read(out / "accel" / c) for c in ("car_1", "car_2")}
    # the train's pattern 1111-1100: car 2 seats 1 and 2 in configuration 1
    assert set(cars["car_1"].configurations["config_1"].passengers) == {"pmp1", "pmp2", "pmp3", "pmp4"}
    assert set(cars["car_2"].configurations["config_1"].passengers) == {"pmp1", "pmp2"}
    worst = {(c, k, p): rec.worst.value for c, s in cars.items() for k, cfg in s.configurations.items()
             for p, rec in cfg.passengers.items()}
    (car, cfg, seat), value = max(worst.items(), key=lambda kv: kv[1])
    g = top.governing
    assert (g.car, g.config, g.seat) == (car, cfg, seat) and g.value == pytest.approx(value, rel=1e-12)
    assert top.passed == all(s.passed for s in cars.values())
    assert summary["train"]["governing_seat"]["car"] == car
    report = (out / "report.md").read_text()
    assert f"EN 13814 is governed by {car}, {cfg}, seat {seat}" in report


def test_train_forces_pivot_and_drawbar(train_run):
    out, _, summary, _ = train_run
    ts = {c: out / "ride" / c / "config_1" / "timeseries.parquet" for c in ("car_1", "car_2")}
    pivot = {c: float(_resultant(p, "pivot")[1].max()) for c, p in ts.items()}
    for c in ts:
        assert summary["train"]["cars"][c]["pivot_force_max_n"] == pytest.approx(pivot[c], rel=1e-12)
    assert summary["train"]["max_pivot_force_car"] == max(pivot, key=pivot.get)
    # car 1 has only a rear drawbar, car 2 only a front one: the same massless drawbar
    names1, names2 = (set(pq.read_schema(p).names) for p in ts.values())
    assert "coupling_rear_Fx" in names1 and "coupling_front_Fx" not in names1
    assert "coupling_front_Fx" in names2 and "coupling_rear_Fx" not in names2
    _, rear1 = _resultant(ts["car_1"], "coupling_rear")
    _, front2 = _resultant(ts["car_2"], "coupling_front")
    assert rear1.max() > 100.0                                     # the drawbar does carry the train
    np.testing.assert_allclose(rear1, front2, rtol=1e-6, atol=1e-6 * rear1.max())
    assert summary["train"]["max_coupling_force_drawbar"] == "car_1-car_2"
    assert summary["train"]["cars"]["car_2"]["coupling_force_max_n"] == pytest.approx(front2.max(), rel=1e-12)


def test_train_replay_and_report_show_every_car(train_run):
    import rerun.chunk as rc

    out, _, summary, _ = train_run
    ents = {ch.entity_path for ch in rc.RrdReader(str(out / "ride.rrd")).store().stream()}
    for car in ("car_1", "car_2"):
        assert f"/config_1/{car}/beam" in ents and f"/config_1/{car}/beam/stress" in ents
    md = (out / "report.md").read_text()
    for car in ("car_1", "car_2"):
        for key in ("ride", "accel", "loadcases", "static", "transient", "msup", "fatigue"):
            assert f"### {car}: " in md and f"({key})" in md
        assert f"cars/{car}/static/summary.json" in md
    assert "did not finish" not in md
    assert "Natural frequencies [Hz] of each beam of the train" in md       # modal/ and modal/couplings_front/
    for car, h in summary["train"]["cars"].items():
        assert h["sigma_vm_max_conventional_pa"] > 0 and h["n_conventional"] == 12, car


def test_unchanged_train_rerun_skips_everything(train_run):
    out, train, _, _ = train_run
    lines: list[str] = []
    again = run_pipeline(FIXTURE, train, out, Settings(configs=(1,), mesh_size=COARSE),
                         reporter=Reporter(lines.append))
    assert all(v == "skipped" for v in again["stage_status"].values()), lines


def test_train_graph_of_the_shipped_example_and_until():
    """The graph of models/spinning_train.toml (4 cars), no run: its configurations default the
    run's, every per-car stage reads its own car's directories, modal once per beam (lead,
    middle, last car), and ``--until static`` selects every car's static stage and what it needs."""
    from coaster_mj.pipeline.graphs.train import car_couplings, modal_dir
    from coaster_mj.pipeline.inputs import DEFAULT_TRAIN_TRACK, resolve_inputs
    from coaster_mj.pipeline.run import stage_graph
    from coaster_mj.pipeline.train import train_run

    track, vehicle, _ = resolve_inputs(None, Path("models/spinning_train.toml"))
    assert track.name == DEFAULT_TRAIN_TRACK.name
    train = train_run(vehicle)
    assert train.cars == ["car_1", "car_2", "car_3", "car_4"] and train.configs == (1, 2)
    assert train_run(CAR) is None                                    # a single car: today's graph
    graph = {s.name: s for s in stage_graph(False, None, train)}
    st = graph["cars/car_3/transient"]
    assert st.deps == ("ride", "modal") and st.sources["vehicle"] == CAR.resolve()
    assert st.aliases["ride"] == "ride/car_3" and st.aliases["transient"] == "cars/car_3/transient"
    assert vehicle in st.reads                       # the load histories' check reads the train file
    sets = car_couplings(train.cars)
    assert sets == {"car_1": ("rear",), "car_2": ("front", "rear"), "car_3": ("front", "rear"), "car_4": ("front",)}
    assert [modal_dir(sets[c], sets["car_1"]) for c in train.cars] == [
        "modal", "modal/couplings_front_rear", "modal/couplings_front_rear", "modal/couplings_front"]
    until = [s.name for s in stage_graph(False, "static", train)]
    # each car's static stage combines its transient's load shapes (K is factorised there once),
    # and the transient reuses its beam's modes
    assert until == ["track", "model", "ride", "modal", *(f"cars/car_{k}/{s}" for k in range(1, 5)
                                                          for s in ("loadcases", "transient", "static")), "report"]
