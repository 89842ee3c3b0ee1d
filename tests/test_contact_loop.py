"""The compliant wheel-rail contact inside the ride's compiled loop (coaster_mj/sim/contact_loop.py):
each wheel's own load for the friction laws, and the ride of a compliant vehicle file with its
section control, friction and drag against statics and the rigid ride."""

from pathlib import Path

import numpy as np
import pytest

from coaster_mj.loads import dynamics
from coaster_mj.sim.contact import contact_params, static_penetration
from coaster_mj.sim.options import load_ride_params
from coaster_mj.sim.wheels import assignment_matrix, follower_names, wheel_normal_forces, wheel_set
from coaster_mj.track.track import load_track
from coaster_mj.vehicle.definition import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
SIDE = {"fl": 1, "fr": -1, "rl": 1, "rr": -1}


def test_each_wheel_gets_its_own_contact_force():
    """Follower reactions as the contact step writes them (lateral = side x guide force, up =
    running - up-stop force) give back every wheel's own force through the compliant G; the
    rigid rows' G shares an axle station's lateral load between its two guide wheels instead."""
    ws, names = wheel_set(), follower_names()
    rng = np.random.default_rng(3)
    run = rng.uniform(0.0, 4000.0, 8) * (rng.random(8) < 0.7)
    up = np.where(run > 0.0, 0.0, rng.uniform(0.0, 3000.0, 8))       # a set's running and up-stop never both
    guide = rng.uniform(0.0, 2000.0, 8)
    side = np.array([SIDE[n.split("_")[1]] for n in names], float)
    ff = np.c_[side * guide, run - up]
    N = wheel_normal_forces(assignment_matrix(ws, names, SIDE, own=True), ff)
    own = {}
    for k, n in enumerate(names):
        b, i = n.split("_")[1:]
        own[f"running_{b}_{i}"], own[f"upstop_{b}_{i}"], own[f"guide_{b}_{i}"] = run[k], up[k], guide[k]
    assert N.tolist() == [own[w] for w in ws.names]


@pytest.fixture(scope="module")
def station_rides(tmp_path_factory):
    veh = load_vehicle(ROOT / "models" / "spinning_car_realistic.toml")
    track = load_track(ROOT / "tracks" / "spinner")
    params = load_ride_params([ROOT / "models"])
    tmp = tmp_path_factory.mktemp("ride")
    rig = dynamics.ride(load_vehicle(ROOT / "models" / "spinning_car.toml"), track, 1, params, tmp / "rigid", t_end=3.0)
    r = dynamics.ride(veh, track, 1, params, tmp / "compliant", irregularity=dynamics.design_rails(track.length),
                      t_end=3.0)
    return veh, params, rig, r


def _wheels(c, kind, q="N"):
    return np.column_stack([c[n] for n in c if n.startswith(f"wheel_{kind}_") and n.endswith(f"_{q}")])


@pytest.mark.slow
def test_the_compliant_ride_stands_on_its_tyres(station_rides):
    """Station and lift's foot (design rails), 1-3 s after the start (the settling on the tyres
    left out): the running wheels carry what the rigid car's rail rows carry, 0.5 % (the
    track's dip into the lift: 25.0-26.4 kN), at the Hertz deflection of each wheel's own load;
    the up-stop and guide wheels free in their play; each running wheel's rolling resistance
    from its own load."""
    veh, params, rig, r = station_rides
    c, cr = r.columns, rig.columns
    k, kr = (c["t"] > 1.0), (cr["t"] > 1.0)
    run = _wheels(c, "running")[k]
    assert run.sum(axis=1).mean() == pytest.approx(_wheels(cr, "running")[kr].sum(axis=1).mean(), rel=5e-3)
    for t in ("upstop", "guide"):
        assert np.abs(_wheels(c, t)[k]).max() < 1.0
    K = contact_params(veh, params.friction).K["running"]
    # the rows' follower drift of a compliant car: its largest tyre deflection
    assert np.median(c["follower_drift"][k]) == pytest.approx(static_penetration(K, np.median(run.max(axis=1))),
                                                              rel=0.02)
    assert np.all(_wheels(c, "running", "Frr")[k][c["v"][k] > 0.2] > 0.0)
    assert float(r.summary["max_follower_drift_m"]) < veh.constraints.max_drift
