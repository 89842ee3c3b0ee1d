"""Every script of scripts/bench/ and scripts/studies/ run on a tiny input (a script that
nothing runs rots).

Each test calls the script's ``main(argv)`` in this process with options that make it small
(the short fixture circuit, a coarse mesh, one configuration, a few steps or cases) and checks
its exit status and its last printed line, the JSON object of its figures: the keys the docs
name, and values that make sense for that input. The figures themselves are benchmarks
(scripts print them; tests do not time them). One test runs a script as the docs name it,
``python -m scripts.bench.<name>``; one writes a row of the performance table.
"""

from __future__ import annotations

import ast
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from scripts.bench import accel as bench_accel
from scripts.bench import fem as bench_fem
from scripts.bench import fem_dynamics as bench_fem_dynamics
from scripts.bench import guards as bench_guards
from scripts.bench import record
from scripts.bench import ride as bench_ride
from scripts.bench import sim as bench_sim
from scripts.bench import sweep as bench_sweep
from scripts.bench import track as bench_track
from scripts.bench import train as bench_train
from scripts.studies import (
    beam_calibration,
    ccx_modal,
    loads_acceptance,
    mesh_convergence,
    timestep,
    train_car_checks,
    wheel_rail,
)

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
TRACK = FIXTURES / "pipeline_track"          # a 40 s cycle, against the spinner's 140 s
COARSE = "0.12"                              # m: the coarsest mesh the beam section allows (< 0.133)


def run_main(module, argv, capsys, rc=0) -> tuple[dict, str]:
    """``module.main(argv)``: its exit status must be ``rc``; returns (last line as JSON, stdout)."""
    got = module.main([str(a) for a in argv])
    out = capsys.readouterr().out
    assert got == rc, out[-2000:]
    return json.loads(out.strip().splitlines()[-1]), out


def _python(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """This Python on ``args`` in the repository root, this checkout first on the path."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_every_script_is_smoke_tested():
    """Every module of scripts/bench/ and scripts/studies/ is run by a test (its dotted name or
    ``from scripts.<kind> import <name>`` appears in a test file); a new script without one
    fails here. Helpers that other scripts import (the baseline, the table) count as run."""
    sources = [p.read_text() for p in (ROOT / "tests").glob("test_*.py")]
    imported = {(node.module, alias.name) for src in sources for node in ast.walk(ast.parse(src))
                if isinstance(node, ast.ImportFrom) for alias in node.names}
    for kind in ("bench", "studies"):
        for p in (ROOT / "scripts" / kind).glob("*.py"):
            name = p.stem
            if name == "__init__" or (kind, name) == ("bench", "baseline"):
                continue
            run = (f"scripts.{kind}", name) in imported or any(f"scripts.{kind}.{name}" in src for src in sources)
            assert run, f"scripts/{kind}/{name}.py has no test"
            assert "sys.path.insert" not in p.read_text(), p.name
    assert not list((ROOT / "scripts").glob("bench_*.py")), "benchmarks live in scripts/bench/"


def test_run_as_module():
    r = _python("-m", "scripts.bench.accel", "--repeat", "1")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["bench"] == "accel"


def test_benchmarks_write_their_row_of_the_performance_table(capsys, tmp_path):
    """``--record MD``: the benchmark's row is replaced, the other rows kept, the command as run."""
    md = tmp_path / "performance.md"
    md.write_text("# Performance\n\nintro\n\n" + "\n".join(
        [record.BEGIN, *record.HEADER, "| zzz | `x` | a 1 | 2026-01-01 00:00 | m |", record.END]) + "\n\nafter\n")
    for _ in range(2):                       # twice: one row, not two
        assert bench_guards.main(["--calls", "100", "--record", str(md)]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    text = md.read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln not in record.HEADER]
    assert [r.split("|")[1].strip() for r in rows] == ["guards", "zzz"]
    assert "`python -m scripts.bench.guards --calls 100`" in rows[0]
    assert f"us_per_rk4_step {res['us_per_rk4_step']:.3g}" in rows[0]
    assert text.startswith("# Performance\n\nintro\n") and text.endswith("\nafter\n")


def test_bench_accel(capsys):
    res, _ = run_main(bench_accel, ["--repeat", 1], capsys)
    assert res["samples"] == 10001 and res["passengers"] == 4        # 100 s at 100 Hz
    assert res["events"] > 100 and res["target_s"] == 0.5
    assert 0 < res["assess_s"] <= res["read_and_assess_s"] + 1.0
    assert res["passed"] == (res["assess_s"] < 0.5)


def test_bench_track(capsys):
    res, _ = run_main(bench_track, [TRACK, "--steps", 200], capsys)
    assert res["projection_us"] > 0 and res["step_8_points_us"] == pytest.approx(8 * res["projection_us"], rel=1e-2)
    assert res["warm_cold_diff_m"] < 1e-6                          # the warm start finds the same point
    assert 100 < res["track_length_m"] < 1000


def test_bench_guards(capsys):
    res, out = run_main(bench_guards, ["--calls", 1000], capsys)
    assert "stage_fault:" in out and "ns per stage" in out and "1000 calls each" in out
    assert res["calls"] == 1000 and res["stage_fault_ns"] > 0 and res["position_fault_ns"] > 0
    assert res["us_per_rk4_step"] == pytest.approx((4 * res["stage_fault_ns"] + res["position_fault_ns"]) / 1e3)


@pytest.mark.slow
def test_bench_sim(capsys):
    res, _ = run_main(bench_sim, ["--steps", 30, "--repeat", 1], capsys)
    assert res["dt"] == 1e-3 and res["loads_every"] == 10
    assert res["real_time_factor"] > 0 and res["us_bare_step"] > 0
    assert res["ratio_to_bare_step"] == pytest.approx(res["us_per_step"] / res["us_bare_step"])


@pytest.mark.slow
def test_bench_ride_step_and_one_configuration(capsys, tmp_path):
    res, out = run_main(bench_ride, ["--track", TRACK, "--out", tmp_path, "--piece", 0.05, "--repeat", 1,
                                     "--cycle-repeat", 1, "--skip-all"], capsys)
    for key in ("ratio_ride_to_bare_step", "us_per_ride_step", "us_bare_step", "real_time_factor",
                "single_wall_s", "single_cpu_real_time_factor", "us_bare_step_timers_off",
                "ratio_full_cycle_to_bare_step"):
        assert res[key] > 0, key
    assert "config 1:" in out and (tmp_path / "single" / "config_1" / "timeseries.parquet").is_file()


@pytest.mark.slow
def test_bench_train_step_costs(capsys):
    res, out = run_main(bench_train, ["--piece", 0.05, "--repeat", 1, "--cars", "1,2", "--skip-full"], capsys)
    assert res["ratio_1_cars"] == 1.0 and res["us_per_step_2_cars"] > 0 and res["us_per_step_1_cars"] > 0
    assert res["targets_met"] == (res["ratio_2_cars"] <= 2.4)
    assert "2 cars" in out and "target <= 2.4" in out


def test_bench_ride_report_checks_every_configuration(capsys):
    """The table of section 3 on a summary of two configurations, one of them off target."""
    ok = {"completed_cycle": True, "stop_offset_m": 0.1, "final_gondola_angle_rad": 0.01,
          "lift_speed_max_dev_rel": 0.01, "brake_exit_speed_mps": 0.5, "energy_gravity_run": {"mismatch_rel": 1e-3},
          "duration_s": 40.0, "mean_rolling_friction_coeff_running": 0.0066,
          "mean_rolling_friction_coeff_guide": 0.0039, "max_follower_drift_m": 1e-4, "wall_s": 5.0,
          "real_time_factor": 8.0}
    assert bench_ride.report({"configurations": {"config_1": ok}})
    far = dict(ok, stop_offset_m=1.5)
    assert not bench_ride.report({"configurations": {"config_1": ok, "config_2": far}})
    rows = capsys.readouterr().out.splitlines()
    assert rows[-2].startswith("config_2") and rows[-2].endswith("FAIL")


@pytest.mark.slow
def test_calibrate_beam_check(capsys):
    assert beam_calibration.main(["--check", "--mesh", COARSE]) == 0
    out = capsys.readouterr().out
    assert "thesis_calibrated" in out and "mass 955.3" in out          # Table 2.1 mass kept
    assert "conventional" in out and "optimized" in out and "correlation with Table M.1" in out


@pytest.mark.slow
def test_fem_convergence(capsys):
    res, _ = run_main(mesh_convergence, ["--sizes", "0.13,0.12"], capsys)
    a, b = res["meshes"]
    assert b["n_dofs"] > a["n_dofs"] and a["beam_mass_kg"] == pytest.approx(b["beam_mass_kg"], rel=1e-9)
    assert 0 < b["sigma_opt_pa"] < b["sigma_conv_pa"] <= b["sigma_all_conv_pa"]
    assert res["finest_sigma_change_pct"] == pytest.approx(100 * (b["sigma_conv_pa"] / a["sigma_conv_pa"] - 1))
    assert res["converged_3pct"] == (abs(res["finest_sigma_change_pct"]) < 3)


@pytest.mark.slow
def test_bench_fem(capsys):
    res, _ = run_main(bench_fem, ["--mesh-size", COARSE, "--solvers", "superlu"], capsys)
    assert res["n_loadcases"] == 51 and res["mesh_size_m"] == float(COARSE)     # 12 + 39 thesis loadcases
    assert res["beam_mass_kg"] == pytest.approx(955.3, rel=1e-6)
    assert 0 < res["disp_max_m"] < 1e-3 and 1e6 < res["sigma_vm_max_pa"] < 1e8
    assert res["solvers"]["superlu"]["max_rel_diff_to_first"] == 0.0


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")
def test_ccx_modal_check(capsys):
    res, _ = run_main(ccx_modal, ["--mesh-size", COARSE, "--modes", 3], capsys)
    assert len(res["freq_hz"]) == len(res["freq_ccx_hz"]) == 3
    assert res["max_abs_dev_rel"] <= 0.01                             # the acceptance of the peer check


@pytest.mark.slow
def test_bench_fem_dynamics(capsys):
    res, _ = run_main(bench_fem_dynamics, ["--mesh-size", COARSE, "--duration", 0.5], capsys)
    assert res["steps_native"] == 51 and res["steps_401"] == 3          # 0.5 s at 0.01 s and at 0.25 s
    assert res["full_native_residual"] < 1e-6 and res["full_401_residual"] < 1e-6
    assert abs(res["msup-ma_10_sigma_dev_pct"]) < abs(res["msup_10_sigma_dev_pct"]) + 1e-9
    assert res["modal_13_s"] > 0 and res["msup_10_native_s"] > 0


@pytest.mark.slow
def test_loads_acceptance(capsys):
    ride = FIXTURES / "loads_real_ride"
    res, _ = run_main(loads_acceptance, [ride, "--vehicle", ride / "vehicle.toml"], capsys)
    assert res["n_conventional"] == 12                                # thesis §3.1: 12 conventional loadcases
    assert res["n_samples"] == sum(int(d / 0.25) + 1 for d in res["durations_s"].values())
    assert res["max_force_abs_n"]["optimized"] <= res["max_force_abs_n"]["conventional"]
    assert res["max_rms_error_pct"] and all(v <= 1.0 for v in res["max_rms_error_pct"].values())


@pytest.mark.slow
def test_train_car_checks(capsys):
    res, _ = run_main(train_car_checks, ["--t-end", "3", "--mesh-size", COARSE], capsys)
    assert set(res["cars"]) == {"car_1", "car_2"}
    for car in res["cars"].values():
        assert car["ne_rms_error_pct"]["axles_Fx"] <= 1.0 < car["ne_without_coupling_axles_Fx_pct"]
        assert all(v is None or v >= 0 for v in car["fe_reaction_avg_rpd_gt5_pct"].values())


@pytest.mark.slow
def test_track_memory():
    """In a process of its own: the peak RSS of a forked child counts the parent's pages that it
    held before exec (a pytest process with MuJoCo and scikit-fem loaded is larger than 500 MB)."""
    r = _python("-m", "scripts.studies.track_memory", "--length", "400")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["length_m"] == pytest.approx(400, rel=0.01) and res["within_target"]
    assert res["min_clearance_m"] == pytest.approx(res["expected_clearance_m"], rel=0.02)


def test_timestep_study(capsys, tmp_path):
    res, _ = run_main(timestep, ["--configs", 1, "--variants", "1:2", "2:2", "--t-end", 0.5, "--skip-ne",
                                       "--workers", 1, "--out", tmp_path], capsys)
    assert res["reference"] == {"dt_ms": 1.0, "reanchor_every": 2}
    ref, other = res["rows"]
    assert ref["diff_to_reference"] is None and other["dt_ms"] == 2.0
    assert ref["duration_s"] == pytest.approx(0.5) and other["drift_max_mm"] < 1.0
    # half a second of a ride at 1 and 2 ms: the pivot loads agree to a few per cent
    assert other["diff_to_reference"]["ride"]["pivot_F"]["rms_diff_rel"] < 0.05


@pytest.mark.slow
def test_bench_sweep(capsys):
    res, _ = run_main(bench_sweep, ["--cases", 2, "--t-end", 0.5, "--mem-cases", 1, 2, "--mem-t-end", 0.3,
                                     "--repeat", 1], capsys)
    assert res["cases"] == 2 and res["wall_1_worker_s"] > 0 and res["wall_2_workers_s"] > 0
    assert res["speedup_2_vs_1"] == pytest.approx(res["wall_1_worker_s"] / res["wall_2_workers_s"])
    assert 0 < res["mean_ride_wall_s"] and set(res["client_peak_MiB"]) == {"1", "2"}
    assert "client_peak_growth_KiB_per_case" in res
    assert res["targets"]["speedup_2_vs_1"] == ">= 1.8"


@pytest.mark.slow
def test_bench_pipeline_prints_the_fresh_run_its_stages_and_the_rerun(capsys, tmp_path):
    """scripts/bench/pipeline.py on the fixture circuit, one configuration, coarse mesh: the
    fresh run's wall, every stage's wall and CPU time, the stages at once, the rerun."""
    from scripts.bench import pipeline as bench_pipeline

    res, out = run_main(bench_pipeline, ["--track", TRACK, "--configs", 1, "--mesh-size", COARSE, "--out",
                                         tmp_path / "out", "--json", tmp_path / "bench.json", "--modes", 3,
                                         "--n-modal", 3, "--jobs", 2], capsys)
    assert res["bench"] == "pipeline" and res["complete"] and res["jobs"] == 2
    stages = res["stage_wall_s"]
    assert set(stages) == {"track", "model", "ride", "accel", "loadcases", "static", "modal", "transient",
                           "fatigue", "calibrated", "dynamics", "replay", "flexible", "report"}
    assert all(v is not None and v >= 0 for v in stages.values())
    assert all(res["stage_cpu_s"][k] >= 0 for k in stages)
    # two jobs: stages ran side by side (e.g. the transient beside accel and loadcases)
    assert res["max_stages_at_once"] == 2
    assert res["wall_s"] < sum(stages.values())
    assert res["factorizations"] >= 1 and res["rerun_all_skipped"] and res["rerun_unchanged_wall_s"] > 0
    assert "most stages at once" in out
    saved = json.loads((tmp_path / "bench.json").read_text())
    assert saved["fresh"]["complete"] and math.isclose(saved["fresh"]["wall_s"], res["wall_s"])


@pytest.mark.slow
def test_study_wheel_rail_short(capsys, tmp_path):
    """The wheel-rail study's --short run (minutes): every acceptance key in its last line."""
    res, _ = run_main(wheel_rail, ["--short", "--out", tmp_path], capsys)
    for key in ("psd_band_err_pct_max", "bounce_hz_theory", "bounce_hz_decay", "transmissibility_err_pct",
                "liftoff_newton_rms_pct", "play_travel_err_pct", "energy_balance_err_pct", "stiff_limit_speed_pct",
                "stiff_limit_pivot_rms_pct", "smooth_mean_pivot_pct", "ratio_compliant_to_rigid_wall",
                "amplification", "sweep_factors"):
        assert res[key] is not None, key
    assert res["bounce_hz_decay"] == pytest.approx(res["bounce_hz_theory"], rel=0.03)
    assert res["ratio_compliant_to_rigid_wall"] > 0
