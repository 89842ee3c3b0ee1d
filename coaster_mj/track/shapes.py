"""Analytic node sets for tests and quick studies: circle, helix, heartline roll, vertical loop.

Each function returns ``(pos, front, left, up)`` world-frame arrays (n, 3) ready for
:meth:`coaster_mj.track.Track.from_frames`. The frame follows the NL2 convention
(Front × Left = Up); ``bank`` rotates Left towards Up about Front (left rail raised).
"""

from __future__ import annotations

import numpy as np

_EZ = np.array([0.0, 0.0, 1.0])


def frames_from_tangent(tangent: np.ndarray, bank=0.0, up_hint: np.ndarray | None = None):
    """(front, left, up) from unit tangents and a bank angle [rad] about the tangent.

    Unbanked Left is horizontal (ẑ × T normalised) unless ``up_hint`` (n, 3) gives the
    unbanked Up direction (for loops, where the tangent turns vertical).
    """
    t = tangent / np.linalg.norm(tangent, axis=1, keepdims=True)
    if up_hint is None:
        l0 = np.cross(_EZ, t)
    else:
        l0 = np.cross(up_hint, t)
    l0 /= np.linalg.norm(l0, axis=1, keepdims=True)
    u0 = np.cross(t, l0)
    b = np.broadcast_to(np.asarray(bank, float), (len(t),))[:, None]
    left = np.cos(b) * l0 + np.sin(b) * u0
    up = np.cross(t, left)
    return t, left, up


def circle(radius: float, n: int = 200, z: float = 0.0, bank=0.0):
    """Horizontal circle of ``radius`` about the origin, counter-clockwise (left turn)."""
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    pos = np.c_[radius * np.cos(th), radius * np.sin(th), np.full(n, z)]
    tan = np.c_[-np.sin(th), np.cos(th), np.zeros(n)]
    return (pos, *frames_from_tangent(tan, bank))


def helix(radius: float, rise_per_turn: float, turns: float, n: int = 300, bank=0.0):
    """Helix about the z axis, counter-clockwise, climbing ``rise_per_turn`` per turn (open)."""
    th = np.linspace(0.0, 2 * np.pi * turns, n)
    c = rise_per_turn / (2 * np.pi)
    pos = np.c_[radius * np.cos(th), radius * np.sin(th), c * th]
    tan = np.c_[-radius * np.sin(th), radius * np.cos(th), np.full(n, c)]
    return (pos, *frames_from_tangent(tan, bank))


def heartline_roll(length: float = 60.0, n: int = 121, turns: float = 1.0):
    """Straight along x with a full 360° roll (smoothstep in s): the track goes upside down."""
    s = np.linspace(0.0, length, n)
    x = s / length
    bank = 2 * np.pi * turns * x * x * (3 - 2 * x)
    pos = np.c_[s, np.zeros(n), np.zeros(n)]
    tan = np.tile([1.0, 0.0, 0.0], (n, 1))
    return (pos, *frames_from_tangent(tan, bank))


def vertical_loop(radius: float = 10.0, n: int = 200, lead: float = 20.0):
    """Straight lead-in, a circular vertical loop (inverted at its top), straight lead-out.

    The lead-out is offset sideways by 2 m over the loop so the curve does not cross itself.
    """
    nl = max(int(lead), 4)
    s_in = np.linspace(-lead, 0.0, nl, endpoint=False)
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    s_out = np.linspace(0.0, lead, nl)
    y_loop = 2.0 * th / (2 * np.pi)
    pos = np.vstack([
        np.c_[s_in, np.zeros(nl), np.zeros(nl)],
        np.c_[radius * np.sin(th), y_loop, radius * (1 - np.cos(th))],
        np.c_[s_out, np.full(nl, 2.0), np.zeros(nl)],
    ])
    tan = np.vstack([
        np.tile([1.0, 0.0, 0.0], (nl, 1)),
        np.c_[radius * np.cos(th), np.full(n, 2.0 / (2 * np.pi)), radius * np.sin(th)],
        np.tile([1.0, 0.0, 0.0], (nl, 1)),
    ])
    up_hint = np.vstack([
        np.tile(_EZ, (nl, 1)),
        np.c_[-np.sin(th), np.zeros(n), np.cos(th)],
        np.tile(_EZ, (nl, 1)),
    ])
    return (pos, *frames_from_tangent(tan, 0.0, up_hint))
