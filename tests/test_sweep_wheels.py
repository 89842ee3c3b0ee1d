"""The compliant wheels' sweep factors (sweep/spec.py, sweep/case.py): wheel stiffness scale,
plays and irregularity amplitude scale reach the models, bad values are refused before any case
runs, and a tiny sweep of the realistic car on Dask moves its results the way Hertz says."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.pipeline.sweep import run_sweep
from coaster_mj.sim.contact import contact_params, hertz_constant, static_penetration
from coaster_mj.sim.options import load_ride_params
from coaster_mj.sweep import case as cs
from coaster_mj.sweep.driver import plan
from coaster_mj.sweep.spec import load_sweep
from coaster_mj.track.irregularity import generate, load_irregularity, scaled
from coaster_mj.track.track import load_track
from coaster_mj.vehicle.definition import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures"
WHEELS = FIX / "sweep" / "wheels.toml"
TRACK = FIX / "pipeline_track"
REALISTIC = ROOT / "models" / "spinning_car_realistic.toml"
RIGID = ROOT / "models" / "spinning_car.toml"


def _sweep_file(tmp_path: Path, factors: str, vehicle: Path = REALISTIC) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(f'[sweep]\ntrack = "{TRACK}"\nvehicle = "{vehicle}"\n[factors]\n{factors}\n')
    return p


def test_wheel_stiffness_and_plays_reach_the_ride_contact():
    """The case's vehicle carries the factors into the contact the ride attaches
    (contact_loop.attach_ride -> contact.contact_params): K = scale x Hertz (Table E.1), every
    wheel set's play in m."""
    veh = load_vehicle(REALISTIC)
    fr = load_ride_params([ROOT / "models"]).friction
    v = cs.case_vehicle(veh, {"wheel_stiffness_scale": 2.5, "play_vertical": 7.0, "play_lateral": 1.5})
    cp = contact_params(v, fr)
    for t in ("running", "guide", "upstop"):
        assert cp.K[t] == pytest.approx(2.5 * hertz_constant(fr.wheel_radius[t], fr.tyre.rail_radius, fr.tyre.E_ef),
                                        rel=1e-12)
    assert set(cp.play_vertical) == set(veh.contact.play_vertical)          # every wheel set
    assert all(p == pytest.approx(7.0e-3, abs=1e-15) for p in cp.play_vertical.values())
    assert all(p == pytest.approx(1.5e-3, abs=1e-15) for p in cp.play_lateral.values())
    # no factor: the vehicle file's contact as it is
    assert cs.case_vehicle(veh, {"occupancy": "1100"}).contact == veh.contact
    # the static tyre deflection follows Hertz, delta ~ K^(-2/3) at the same load
    K1 = contact_params(veh, fr).K["running"]
    assert static_penetration(cp.K["running"], 3130.0) / static_penetration(K1, 3130.0) == \
        pytest.approx(2.5 ** (-2.0 / 3.0), rel=1e-12)


def test_irregularity_scale_scales_every_amplitude_of_the_same_rails():
    """irregularity_scale k: the vehicle's irregularity file with the spectrum's scale and the
    joints' step and kink times k, generated from the same seed = k x the file's rails (random
    profile and joint defects alike; the generator is linear in them), 0 = the design rails."""
    veh = load_vehicle(REALISTIC)
    track = load_track(TRACK)
    spec = load_irregularity(ROOT / "models" / "irregularity.toml")
    base = generate(spec, track.length)
    irr = cs.case_irregularity(veh, track, {"irregularity_scale": 2.5})
    assert irr.spec.scale == pytest.approx(2.5 * spec.scale) and irr.spec.joints.step == pytest.approx(2.5 * spec.joints.step)
    for rail in ("left", "right"):
        for d in ("lateral", "vertical"):
            a, b = irr.deviation(rail, d), base.deviation(rail, d)
            assert np.abs(b).max() > 1e-4                              # a real profile, not zeros
            np.testing.assert_allclose(a, 2.5 * b, rtol=0, atol=1e-12 * np.abs(b).max())
            np.testing.assert_allclose(irr.joint[(rail, d)], 2.5 * base.joint[(rail, d)], rtol=0,
                                       atol=1e-12 * np.abs(b).max())
    flat = generate(scaled(spec, 0.0), track.length)
    assert all(not np.any(flat.deviation(r, d)) for r in ("left", "right") for d in ("lateral", "vertical"))
    assert cs.case_irregularity(veh, track, {"wheel_stiffness_scale": 2.0}) is None   # the file's own rails


def test_case_key_follows_each_wheel_factor_and_the_irregularity_file():
    spec = load_sweep(WHEELS)
    keys = [t["key"] for t in plan(spec)]
    assert len(set(keys)) == 2 and keys == [t["key"] for t in plan(spec)]    # unchanged: the same keys
    files = cs.input_files(spec)
    assert files["irregularity"] == [ROOT / "models" / "irregularity.toml"]
    st, inputs, code = cs.settings(spec), cs.input_hashes(spec), cs.code_hash()
    f = {"wheel_stiffness_scale": 1.0, "play_vertical": 3.0, "play_lateral": 4.0, "irregularity_scale": 1.0}
    k0 = cs.case_key(f, st, inputs, code)
    assert cs.case_key(dict(f), st, inputs, code) == k0
    for name in f:
        assert cs.case_key({**f, name: f[name] + 0.5}, st, inputs, code) != k0, name
    assert cs.case_key(f, st, {**inputs, "irregularity": "0" * 64}, code) != k0


@pytest.mark.parametrize("factors, vehicle, field, what", [
    ("wheel_stiffness_scale = [0.5, 2.0]", RIGID, "factors.wheel_stiffness_scale", "vehicle.contact = 'rigid'"),
    ("play_lateral = 2.0", RIGID, "factors.play_lateral", "vehicle.contact = 'rigid'"),
    ("irregularity_scale = 2.0", RIGID, "factors.irregularity_scale", "vehicle.contact = 'rigid'"),
    ("wheel_stiffness_scale = [0.5, 20.0]", REALISTIC, "factors.wheel_stiffness_scale[1]", "outside [0.1, 10]"),
    ("wheel_stiffness_scale = 0.05", REALISTIC, "factors.wheel_stiffness_scale", "outside [0.1, 10]"),
    ("play_vertical = { min = 0, max = 60, levels = 2 }", REALISTIC, "factors.play_vertical.max", "outside [0, 50]"),
    ("play_lateral = [-1.0]", REALISTIC, "factors.play_lateral[0]", "outside [0, 50]"),
    ("irregularity_scale = [-0.5, 1.0]", REALISTIC, "factors.irregularity_scale[0]", "outside [0, 10]"),
])
def test_bad_wheel_factor_names_the_file_and_factor(tmp_path, factors, vehicle, field, what):
    with pytest.raises(CoasterError) as e:
        load_sweep(_sweep_file(tmp_path, factors, vehicle))
    msg = str(e.value)
    assert msg.startswith(str(tmp_path / "s.toml")) and field in msg and what in msg, msg


def test_irregularity_scale_needs_the_vehicle_to_name_an_irregularity(tmp_path):
    text = REALISTIC.read_text()
    assert 'irregularity = "irregularity.toml"' in text
    smooth = tmp_path / "smooth_car.toml"
    smooth.write_text(text.replace('irregularity = "irregularity.toml"', 'irregularity = ""'))
    with pytest.raises(CoasterError, match=r"factors\.irregularity_scale: .*names no irregularity file"):
        load_sweep(_sweep_file(tmp_path, "irregularity_scale = [1.0, 2.0]", smooth))
    load_sweep(_sweep_file(tmp_path, "wheel_stiffness_scale = [1.0, 2.0]", smooth))   # the other factors ride


def test_irregularity_scale_keeps_the_files_amplitudes_in_their_range(tmp_path):
    """The scaled amplitudes are held to the irregularity file's own ranges (spectrum.scale
    <= 10): a file at scale 5 takes a factor up to 2, not 3."""
    irr = (ROOT / "models" / "irregularity.toml").read_text()
    assert "scale = 0.5\n" in irr
    (tmp_path / "rough.toml").write_text(irr.replace("scale = 0.5\n", "scale = 5.0\n"))
    car = tmp_path / "rough_car.toml"
    car.write_text(REALISTIC.read_text().replace('irregularity = "irregularity.toml"', 'irregularity = "rough.toml"'))
    load_sweep(_sweep_file(tmp_path, "irregularity_scale = [0.5, 2.0]", car))
    with pytest.raises(CoasterError, match=r"factors\.irregularity_scale: 3 x spectrum\.scale = 5 .* is 15, beyond"):
        load_sweep(_sweep_file(tmp_path, "irregularity_scale = [0.5, 3.0]", car))


@pytest.mark.slow
def test_cli_refuses_a_wheel_factor_on_a_rigid_car_in_one_line(tmp_path):
    bad = _sweep_file(tmp_path, "wheel_stiffness_scale = [0.5, 2.0]", RIGID)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-m", "coaster_mj.cli", "sweep", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, env=env)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    assert "factors.wheel_stiffness_scale" in lines[0] and str(bad) in lines[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_softer_tyres_deflect_more_in_a_sweep_on_dask(tmp_path):
    """Two cases of the realistic car (2 s from the station, irregular rails) through the sweep
    driver on Dask: tyres at 0.5 x and 2 x the Hertz stiffness. The softer tyres deflect more
    (the row's max_follower_drift_m of a compliant car is its largest tyre deflection); each
    deflection lies above the static Hertz deflection of an equal share of the weight on the
    running wheels (the car's weight is not shared equally, and it moves), and below the 10 mm
    max_drift guard."""
    r = run_sweep(WHEELS, tmp_path, workers=1, progress=False, envelopes=False)
    assert (r.n_cases, r.n_ok) == (2, 2)
    rows = pq.read_table(tmp_path / "cases.parquet").to_pylist()
    by = {row["wheel_stiffness_scale"]: row for row in rows}
    soft, hard = by[0.5]["max_follower_drift_m"], by[2.0]["max_follower_drift_m"]
    assert soft > hard
    veh = load_vehicle(REALISTIC)
    K1 = contact_params(veh, load_ride_params([ROOT / "models"]).friction).K["running"]
    share = by[0.5]["mass_kg"] * 9.81 / 8.0                            # 8 running wheels
    assert soft > static_penetration(0.5 * K1, share) and hard > static_penetration(2.0 * K1, share)
    assert soft < veh.constraints.max_drift
