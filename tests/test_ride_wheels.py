"""Wheel normal forces by wheel type (App. J, eq. J.3-J.5): unilateral, on the wheel that touches."""

import numpy as np

from coaster_mj.sim.wheels import assignment_matrix, follower_names, wheel_normal_forces, wheel_set

SIDE = {"fl": 1, "fr": -1, "rl": 1, "rr": -1}


def setup():
    ws = wheel_set()
    fo = follower_names()
    return ws, fo, assignment_matrix(ws, fo, SIDE)


def n_of(ws, N, name):
    return N[ws.names.index(name)]


def test_weight_goes_to_running_wheels_and_lift_off_to_upstops():
    ws, fo, G = setup()
    r = np.zeros((8, 2))
    r[:, 1] = 3128.0                       # rails push up: car at rest
    r[fo.index("follower_rr_2"), 1] = -500.0   # airtime at one station: rail pulls down
    N = wheel_normal_forces(G, r)
    assert n_of(ws, N, "running_fl_1") == 3128.0
    assert n_of(ws, N, "upstop_fl_1") == 0.0
    assert n_of(ws, N, "running_rr_2") == 0.0 and n_of(ws, N, "upstop_rr_2") == 500.0
    assert np.all(N >= 0.0)
    # vertical load is conserved: running - upstop = sum of the up reactions
    run = np.array([t == "running" for t in ws.types])
    up = np.array([t == "upstop" for t in ws.types])
    assert N[run].sum() - N[up].sum() == r[:, 1].sum()


def test_lateral_load_on_the_guide_wheel_that_touches():
    ws, fo, G = setup()
    r = np.zeros((8, 2))
    # the rails push the car to the left (+y) at the front: only the left-bogie followers
    # carry it (the front-right running wheels slide laterally), 900 N at station 1
    r[fo.index("follower_fl_1"), 0] = 900.0
    # and to the right at the rear, seen on the rear-right followers: -400 N at station 2
    r[fo.index("follower_rr_2"), 0] = -400.0
    # sensed on the wrong bogie (the §2.3.3 artefact): rear-left station 1 pushes right
    r[fo.index("follower_rl_1"), 0] = -250.0
    N = wheel_normal_forces(G, r)
    # +y push comes from the left rail on the guide wheel outside it: FL guide
    assert n_of(ws, N, "guide_fl_1") == 900.0 and n_of(ws, N, "guide_fr_1") == 0.0
    # -y push: the guide wheel outside the right rail
    assert n_of(ws, N, "guide_rr_2") == 400.0 and n_of(ws, N, "guide_rl_2") == 0.0
    assert n_of(ws, N, "guide_rr_1") == 250.0 and n_of(ws, N, "guide_rl_1") == 0.0
    # lateral reactions do not load running or upstop wheels
    assert n_of(ws, N, "running_fl_1") == 0.0 and n_of(ws, N, "upstop_fl_1") == 0.0


def test_lateral_sum_over_both_rails_and_no_pulling():
    ws, fo, G = setup()
    r = np.zeros((8, 2))
    r[fo.index("follower_fl_2"), 0] = 300.0
    r[fo.index("follower_fr_2"), 0] = -100.0       # net +200 N to the left at front station 2
    N = wheel_normal_forces(G, r)
    assert n_of(ws, N, "guide_fl_2") == 200.0 and n_of(ws, N, "guide_fr_2") == 0.0
    rng = np.random.default_rng(0)
    for _ in range(20):
        r = rng.normal(0, 2000, (8, 2))
        N = wheel_normal_forces(G, r)
        assert np.all(N >= 0)
        guide = np.array([t == "guide" for t in ws.types])
        # each axle station: exactly one guide wheel loaded, with the net lateral reaction
        assert np.isclose(N[guide].sum(), sum(abs(r[fo.index(f"follower_{a}_{i}"), 0] + r[fo.index(f"follower_{b}_{i}"), 0])
                                              for a, b in (("fl", "fr"), ("rl", "rr")) for i in (1, 2)))
