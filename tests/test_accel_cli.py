"""``coaster-mj accel`` on synthetic ride results written as parquet (docs/interfaces.md)."""

import json
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from coaster_mj.accel import G0
from coaster_mj.cli import main

FS = 100.0


def write_config(cdir, seats, T=6.0, t=None, extra=None, config=None):
    """A config dir with timeseries.parquet; ``seats`` maps k -> (n, 3) signal in g."""
    cdir.mkdir(parents=True, exist_ok=True)
    if t is None:
        t = np.arange(int(round(T * FS)) + 1) / FS
    cols = {"t": t, "s": 10.0 * t, "v": np.full(t.size, 10.0)}
    for k, fn in seats.items():
        acc = fn(t) * G0                       # the file holds m/s²
        for c, name in enumerate("xyz"):
            cols[f"pmp{k}_{name}"] = acc[:, c]
    cols.update(extra or {})
    pq.write_table(pa.table(cols), cdir / "timeseries.parquet")
    if config is not None:
        (cdir / "summary.json").write_text(json.dumps({"config": config, "occupied_seats": list(seats)}))
    return cdir


def seated(t):
    """Passenger at rest on a level track: z = +1 g."""
    a = np.zeros((t.size, 3))
    a[:, 2] = 1.0
    return a


def braking(level, T=1.0, start=2.0):
    """At rest, then x = ``level`` g on [start, start+T)."""
    def f(t):
        a = seated(t)
        a[(t >= start - 1e-9) & (t < start + T - 1e-9), 0] = level
        return a
    return f


@pytest.fixture
def run_dir(tmp_path):
    """config_1: two seats passing; config_2: one seat braking at -1.6 g for 1 s (fails on x)."""
    root = tmp_path / "ride"
    write_config(root / "config_1", {1: seated, 3: braking(-1.2)}, config=1)
    write_config(root / "config_2", {1: braking(-1.6)}, config=2)
    return root


def run(capsys, *args):
    try:
        rc = main(["accel", *map(str, args)])
    except SystemExit as exc:          # --fail-on-violation leaves through SystemExit(1)
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_json_verdicts_per_config_and_passenger(run_dir, capsys):
    rc, out, _ = run(capsys, run_dir, "--json")
    assert rc == 0                                     # a failing ride is no error by default
    s = json.loads(out)
    assert s["passed"] is False
    c1, c2 = s["configurations"]["config_1"], s["configurations"]["config_2"]
    assert c1["passed"] is True and set(c1["passengers"]) == {"pmp1", "pmp3"}
    assert c1["config"] == 1
    p3 = c1["passengers"]["pmp3"]
    assert p3["max_utilisation"]["x"] == pytest.approx(1.2 / 1.5)     # -1.5 g after 0.5 s
    assert p3["max_utilisation"]["z"] == pytest.approx(1 / 3)         # 1 g vs 3 g at 5-6 s
    assert set(p3["max_combined"]) == {"xy", "xz", "zy"}
    p = c2["passengers"]["pmp1"]
    assert c2["passed"] is False and p["criteria"]["x"] == "fail"
    assert p["max_utilisation"]["x"] == pytest.approx(1.6 / 1.5)
    # Worst: x-z, radial utilisation sqrt((1.6/1.5)² + (1/4)²) (z = 1 g against 4 g at d = 2-4 s),
    # first at d_x = 0.5 s after the crossing, which lies on the last x = 0 sample (1.99 s):
    # t = 2.49 s, s = 10 m/s · t = 24.9 m.
    w = p["worst"]
    assert w["criterion"] == "xz"
    assert w["value"] == pytest.approx(np.hypot(1.6 / 1.5, 0.25))
    assert (w["t"], w["s"]) == pytest.approx((2.49, 24.9))


def test_fail_on_violation_sets_exit_status(run_dir, tmp_path, capsys):
    r = subprocess.run([sys.executable, "-m", "coaster_mj.cli", "accel", str(run_dir), "--fail-on-violation"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "config_2 pmp1: FAIL x" in r.stdout
    assert run(capsys, run_dir, "--fail-on-violation")[0] == 1
    assert run(capsys, run_dir / "config_1", "--fail-on-violation")[0] == 0   # a config dir itself
    rc, out, _ = run(capsys, run_dir / "config_1")
    assert rc == 0 and "PASS" in out


def test_out_writes_plots_and_summary(run_dir, tmp_path, capsys):
    out = tmp_path / "accel"
    rc, _, _ = run(capsys, run_dir / "config_2", "--out", out)
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["passed"] is False
    assert "coaster_mj_version" in s and len(s["input_hashes"]) == 2   # limits + parquet
    p = s["configurations"]["config_2"]["passengers"]["pmp1"]
    assert p["max_utilisation"]["x"] == pytest.approx(1.6 / 1.5)
    assert set(p["max_combined"]) == {"xy", "xz", "zy"}
    assert sorted(s["plots"]) == ["config_2_pmp1_accelerations.png", "config_2_pmp1_combined.png"]
    for name in s["plots"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _bad(capsys, tmp_path, cdir, *match):
    out = tmp_path / "out"
    rc, stdout, err = run(capsys, cdir, "--out", out)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err
    for m in match:
        assert m in lines[0]
    assert not out.exists()                           # nothing half-written
    return lines[0]


def test_missing_pmp_columns(tmp_path, capsys):
    cdir = write_config(tmp_path / "config_1", {})
    _bad(capsys, tmp_path, cdir, "timeseries.parquet", "no passenger columns pmp")


def test_incomplete_pmp_triple(tmp_path, capsys):
    cdir = write_config(tmp_path / "config_1", {1: seated})
    table = pq.read_table(cdir / "timeseries.parquet").drop_columns(["pmp1_y"])
    pq.write_table(table, cdir / "timeseries.parquet")
    _bad(capsys, tmp_path, cdir, "column pmp1_y is missing")


def test_non_increasing_time(tmp_path, capsys):
    t = np.arange(601) / FS
    t[300], t[301] = t[301], t[300]
    cdir = write_config(tmp_path / "config_1", {1: seated}, t=t)
    _bad(capsys, tmp_path, cdir, "column t is not increasing at row 301", "t = 3 s")


def test_non_uniform_time(tmp_path, capsys):
    t = np.arange(601) / FS
    t[400:] += 0.004
    cdir = write_config(tmp_path / "config_1", {1: seated}, t=t)
    _bad(capsys, tmp_path, cdir, "column t is not uniformly sampled at t = 4.004 s")


def test_nan_sample(tmp_path, capsys):
    def with_nan(t):
        a = seated(t)
        a[250, 1] = np.nan
        return a
    cdir = write_config(tmp_path / "config_1", {2: with_nan})
    _bad(capsys, tmp_path, cdir, "column pmp2_y", "nan", "t = 2.5 s")


def test_no_results_here(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    _bad(capsys, tmp_path, tmp_path / "empty", "no timeseries.parquet")


def test_several_run_dirs_and_config_id(run_dir, tmp_path, capsys):
    """A parent and a config dir together; the same config name twice is keyed by its path;
    without summary.json the config id comes from the directory name."""
    other = write_config(tmp_path / "other" / "config_7", {2: seated})
    rc, out, _ = run(capsys, run_dir, run_dir / "config_1", other, "--json")
    s = json.loads(out)["configurations"]
    assert list(s) == ["config_1", "config_2", str(run_dir / "config_1"), "config_7"]
    assert s["config_7"]["config"] == 7 and list(s["config_7"]["passengers"]) == ["pmp2"]


def test_pmp_units_must_be_si(tmp_path, capsys):
    """A file declaring its PMP columns in g (schema metadata, as the ride writer does) is
    refused: the check divides m/s² by 9.80665 and would under-read by that factor."""
    cdir = write_config(tmp_path / "config_4", {1: seated})
    table = pq.read_table(cdir / "timeseries.parquet")
    units = {c: ("g" if c == "pmp1_z" else "m/s^2") for c in table.column_names}
    pq.write_table(table.replace_schema_metadata({"units": json.dumps(units), "config": "4"}),
                   cdir / "timeseries.parquet")
    _bad(capsys, tmp_path, cdir, "column pmp1_z has unit 'g'")
    units["pmp1_z"] = "m/s^2"
    pq.write_table(table.replace_schema_metadata({"units": json.dumps(units), "config": "4"}),
                   cdir / "timeseries.parquet")
    rc, out, _ = run(capsys, cdir, "--json")
    assert rc == 0 and json.loads(out)["configurations"]["config_4"]["config"] == 4
