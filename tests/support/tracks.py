"""Tracks built in code for the simulation tests."""

import numpy as np

from coaster_mj.track import Track
from coaster_mj.track.shapes import circle, frames_from_tangent


def flat_circle(radius=20.0, right=False):
    """A flat closed circle of ``radius`` [m] (400 nodes, gauge 0.9 m); ``right``: clockwise."""
    pos, front, left, up = circle(radius, 400)
    if right:      # mirror y: a right-hand (clockwise) turn
        pos, front = pos * [1, -1, 1], front * [1, -1, 1]
        front, left, up = frames_from_tangent(front)
    return Track.from_frames(pos, front, left, up, gauge=0.9, ds=1.0, closed=True)


def from_profile(s, heading_curv, slope, bank=None):
    """Open track from arc-length profiles: heading curvature [1/m], slope angle, bank [rad]."""
    ds = np.diff(s, prepend=s[0])
    psi = np.cumsum(heading_curv * ds)
    tan = np.stack([np.cos(slope) * np.cos(psi), np.cos(slope) * np.sin(psi), np.sin(slope)], axis=1)
    pos = np.cumsum(tan * ds[:, None], axis=0)
    front, left, up = frames_from_tangent(tan, 0.0 if bank is None else bank)
    return Track.from_frames(pos, front, left, up, gauge=0.9, ds=1.0, closed=False)


def smooth_box(s, a, b, ramp):
    """0 -> 1 -> 0 over [a, b] with smoothstep ramps of length ramp (C1)."""
    def st(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)
    return st((s - a) / ramp) * (1 - st((s - b + ramp) / ramp))


def valley_track():
    """Straight 15 deg incline, valley with a flat bottom, straight 15 deg climb (open)."""
    s = np.arange(0.0, 190.0, 0.25)
    theta = np.radians(15.0)
    slope = -theta * (1 - smooth_box(s, 40.0, 150.0, 25.0)) * (s < 95) + theta * (1 - smooth_box(s, 40.0, 150.0, 25.0)) * (s >= 95)
    return from_profile(s, np.zeros_like(s), slope)
