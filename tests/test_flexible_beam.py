"""The reduced beam against a peer code, Exudyn (test-only dependency), and the modal stage's
reduced-beam output; the study script's last-line JSON."""

import json

import numpy as np
import pytest

from coaster_mj.fem.drivers.modal import run_modal
from coaster_mj.fem.reduction import craig_bampton
from coaster_mj.fem.system import build_system
from coaster_mj.vehicle.reduced_beam import REDUCED_BEAM_FILE, load_reduced

MESH = 0.1


@pytest.fixture(scope="module")
def beam():
    model, system = build_system(None, mesh_size=MESH)
    return model, system, craig_bampton(model, 1000.0, source_key=system.key())


@pytest.mark.slow
def test_pivot_step_response_agrees_with_exudyn(beam):
    """Pinned at the axle pilots, a step load of the ride's order at the pivot: our reduced beam's
    exact step response and Exudyn's ObjectFFRFreducedOrder (its own Craig–Bampton modes of the
    same scikit-fem M and K, generalized-alpha without numerical damping) over 0.2 s."""
    pytest.importorskip("exudyn")
    from scripts.studies.flexible_beam import exudyn_comparison

    model, _, rb = beam
    r = exudyn_comparison(model, rb, t_end=0.2, dt=2e-5)
    assert r["n_steps"] == 10001
    assert 0.1 < r["pivot_peak_mm"] < 1.0                     # a quarter of a millimetre: not zero
    assert r["exudyn_rms_err_pct"] < 2.0
    # the static deflection the response oscillates about is the FE's (the step's mean)
    assert r["exudyn_pivot_peak_mm"] == pytest.approx(r["pivot_peak_mm"], rel=0.01)


@pytest.mark.slow
def test_step_response_rings_at_the_first_modes(beam):
    """The pinned beam's step response oscillates at its first vertical bending frequency."""
    from scripts.studies.flexible_beam import PIVOT_STEP_N, step_response

    _, _, rb = beam
    dt = 5e-5
    t = np.arange(0, 0.4, dt)
    uz = step_response(rb, PIVOT_STEP_N, t, beta=0.0)[:, rb.pilot_index("pivot")[2]]
    spec = np.abs(np.fft.rfft(uz - uz.mean()))
    f = np.fft.rfftfreq(len(t), dt)
    f_peak = f[np.argmax(spec)]
    f_modes = rb.frequencies_hz(
        {"rear": ("ux", "uy", "uz", "rx"), "front": ("uy", "uz")})
    assert np.min(np.abs(f_modes - f_peak)) <= 1 / t[-1]      # within the FFT's resolution


@pytest.mark.slow
def test_modal_stage_writes_the_reduced_beam(tmp_path):
    s = run_modal(tmp_path / "modal", None, n_modes=10, mesh_size=MESH, vtu=False, reduce_cutoff_hz=1500.0)
    rb = load_reduced(tmp_path / "modal")
    assert (tmp_path / "modal" / REDUCED_BEAM_FILE).is_file()
    blk = s["reduced_beam"]
    assert blk["interface"] == ["rear", "pivot", "front"] and blk["n_coordinates"] == rb.n
    assert blk["frequency_err_pct_max"] < 1.0
    assert blk["frequencies_hz"][0] == pytest.approx(s["frequencies_hz"][0], rel=1e-3)
    assert json.loads((tmp_path / "modal" / "summary.json").read_text())["reduced_beam"]["cutoff_hz"] == 1500.0


@pytest.mark.slow
def test_study_prints_its_figures(capsys):
    from scripts.studies import flexible_beam

    assert flexible_beam.main(["--mesh-size", "0.1", "--cutoff", "1000", "--no-exudyn", "--ride-t-end", "1"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("rigid_limit_pivot_rms_pct", "static_deflection_err_pct", "modal_err_pct_max", "exudyn_rms_err_pct",
              "mode_convergence_pct", "ratio_flexible_to_rigid_wall"):
        assert k in out
    # the reduced beam against the full FE outside the ride
    assert out["fe_static_deflection_err_pct"] < 1e-6
    assert out["fe_modal_err_pct_max"] < 1.0
    # ... and as it sits in the MuJoCo car (the acceptance keys)
    assert out["static_deflection_err_pct"] < 2.0
    assert out["modal_err_pct_max"] < 1.0
    assert out["rigid_limit_pivot_rms_pct"] < 0.5
    assert out["mode_convergence_pct"] is not None and out["ratio_flexible_to_rigid_wall"] > 0
