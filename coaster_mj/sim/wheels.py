"""Wheel normal forces by wheel type from the follower reactions (thesis §2.3.3, App. J.2).

N = max(0, G r): the follower reactions r (rail on car [N]) assigned to the wheels that touch
the rail by the matrix G of :func:`assignment_matrix` (eq. J.3-J.5; the guide wheels take the
lateral sum over both rails, docs/physics.md §3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOGIES = ("fl", "fr", "rl", "rr")
AXLE_PAIRS = (("fl", "fr"), ("rl", "rr"))     # (left bogie, right bogie) per axle


@dataclass(frozen=True)
class WheelSet:
    """The 24 wheels, in order: per bogie fl, fr, rl, rr, per station 1, 2: running, guide, upstop."""

    names: tuple[str, ...]          # e.g. running_fl_1 (the vehicle's wheel names)
    types: tuple[str, ...]          # running | guide | upstop
    bogie: tuple[str, ...]
    station: tuple[int, ...]


def wheel_set(stations_per_bogie: int = 2) -> WheelSet:
    names, types, bogie, station = [], [], [], []
    for b in BOGIES:
        for i in range(1, stations_per_bogie + 1):
            for t in ("running", "guide", "upstop"):
                names.append(f"{t}_{b}_{i}")
                types.append(t)
                bogie.append(b)
                station.append(i)
    return WheelSet(tuple(names), tuple(types), tuple(bogie), tuple(station))


def follower_names(stations_per_bogie: int = 2) -> list[str]:
    """Follower order of the vehicle model: follower_fl_1, follower_fl_2, follower_fr_1, ..."""
    return [f"follower_{b}_{i}" for b in BOGIES for i in range(1, stations_per_bogie + 1)]


def assignment_matrix(wheels: WheelSet, followers: list[str], side: dict[str, int],
                      own: bool = False) -> np.ndarray:
    """G (n_wheels, 2 n_followers) of N_w = max(0, (G r)_w), r the follower reactions [lat_0, up_0,
    lat_1, ...] (rail on car, rail frame); ``side``: bogie -> +1 (left rail) or -1 (right).
    ``own``: compliant wheels (contact_loop), each carrying its own contact force: a guide wheel
    takes its own follower's lateral reaction only (running and up-stop never both touch)."""
    col = {name: k for k, name in enumerate(followers)}
    G = np.zeros((len(wheels.names), 2 * len(followers)))
    for w, (t, b, i) in enumerate(zip(wheels.types, wheels.bogie, wheels.station, strict=True)):
        k = col[f"follower_{b}_{i}"]
        if t == "running":
            G[w, 2 * k + 1] = 1.0
        elif t == "upstop":
            G[w, 2 * k + 1] = -1.0
        elif own:  # guide, compliant: its own contact
            G[w, 2 * k] = float(side[b])
        else:  # guide: the lateral reactions of both rails at this axle station
            pair = next(p for p in AXLE_PAIRS if b in p)
            for other in pair:
                G[w, 2 * col[f"follower_{other}_{i}"]] = float(side[b])
    return G


def wheel_normal_forces(G: np.ndarray, reactions: np.ndarray) -> np.ndarray:
    """Normal force per wheel [N] (>= 0) from the follower reactions (n_followers, 2) [lat, up]."""
    return np.maximum(G @ reactions.reshape(-1), 0.0)


def wheel_normals(follower_forces: np.ndarray, names: list, sides) -> dict:
    """Wheel name -> normal force [N] (>= 0) from the follower reactions (n_followers, 2) [lat, up]
    of followers ``names`` (follower_<bogie>_<i>) on rail side ``sides`` (+1 left, -1 right)."""
    ws = wheel_set()
    side = {n.split("_")[1]: int(s) for n, s in zip(names, sides, strict=True)}
    G = assignment_matrix(ws, list(names), side)
    return dict(zip(ws.names, wheel_normal_forces(G, np.asarray(follower_forces)).tolist(), strict=True))
