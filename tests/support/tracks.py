"""Tracks built in code for the simulation tests."""

from coaster_mj.track import Track
from coaster_mj.track.shapes import circle, frames_from_tangent


def flat_circle(radius=20.0, right=False):
    """A flat closed circle of ``radius`` [m] (400 nodes, gauge 0.9 m); ``right``: clockwise."""
    pos, front, left, up = circle(radius, 400)
    if right:      # mirror y: a right-hand (clockwise) turn
        pos, front = pos * [1, -1, 1], front * [1, -1, 1]
        front, left, up = frames_from_tangent(front)
    return Track.from_frames(pos, front, left, up, gauge=0.9, ds=1.0, closed=True)
