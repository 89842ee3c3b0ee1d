"""Wheel normal forces by wheel type, from the follower reactions (thesis §2.3.3, App. J).

The rails act on the car through 8 follower points (2 per bogie, §2.3.1), each with two rows
along the rail's normals (left, up). Their reactions are assigned to the 24 wheels that really
touch the rail (eq. J.3-J.5), unilaterally (a wheel never pulls):

- running wheel (on top of the tube) at follower k: N = max(0, R_up,k)       (eq. J.3)
- upstop wheel  (under the tube)     at follower k: N = max(0, -R_up,k)      (eq. J.3)
- guide wheels (outer side of each rail), per axle and wheel station i: the lateral
  reactions of the two followers of that station (left and right rail) add up to
  L_i = R_lat,left,i + R_lat,right,i; the left bogie's guide wheel (outside the left rail,
  pushed to +y by it) takes max(0, L_i), the right one's max(0, -L_i)        (eq. J.4-J.5)

The lateral sum over both rails fixes the §2.3.3 artefact: the running wheels of the
front-right and rear-left bogies sit on lateral prismatic joints, so their followers carry no
lateral load and the thesis saw negative guide forces on the wrong bogie; here each force
appears on the guide wheel that touches. R is the force of the rail ON the car [N].

The assignment is linear followed by a clip, N = max(0, G r), with G built once from the
vehicle's wheel list (:func:`assignment_matrix`).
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


def assignment_matrix(wheels: WheelSet, followers: list[str], side: dict[str, int]) -> np.ndarray:
    """G (n_wheels, 2 n_followers): wheel load before the clip, N_w = max(0, (G r)_w).

    ``r`` is the follower reactions flattened as [lat_0, up_0, lat_1, up_1, ...] (rail frame,
    force of the rail on the car); ``side`` maps a bogie to +1 (left rail) or -1 (right rail).
    """
    col = {name: k for k, name in enumerate(followers)}
    G = np.zeros((len(wheels.names), 2 * len(followers)))
    for w, (t, b, i) in enumerate(zip(wheels.types, wheels.bogie, wheels.station, strict=True)):
        k = col[f"follower_{b}_{i}"]
        if t == "running":
            G[w, 2 * k + 1] = 1.0
        elif t == "upstop":
            G[w, 2 * k + 1] = -1.0
        else:  # guide: the lateral reactions of both rails at this axle station
            pair = next(p for p in AXLE_PAIRS if b in p)
            for other in pair:
                G[w, 2 * col[f"follower_{other}_{i}"]] = float(side[b])
    return G


def wheel_normal_forces(G: np.ndarray, reactions: np.ndarray) -> np.ndarray:
    """Normal force per wheel [N] (>= 0) from the follower reactions (n_followers, 2) [lat, up]."""
    return np.maximum(G @ reactions.reshape(-1), 0.0)
