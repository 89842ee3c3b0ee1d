"""The Track: heartline and rails as arc-length splines, plus sections (thesis §2.1, App. C).

Construction (``Track.from_frames``):

1. Validate the nodes (unit, orthogonal, right-handed frames; no repeated nodes or jumps).
2. Fit a C2 cubic through the nodes on the chord-length parameter and integrate its true
   arc length (5-point Gauss–Legendre per interval).
3. Resample at uniform arc length Δs = length / round(length / ds) (§2.3.2: Δs = 1 m by
   default), the NL2 Left vector interpolated to the same places and made orthogonal to
   the tangent, and fit the final splines on s: the heartline, the rails at ±gauge/2 along
   Left (App. C, eq. C.1: r_OA = r_OP + R^OP r_PA with r_PA = (±gauge/2, 0, 0) along Left),
   and the Left vector itself for the track frame.

A closed circuit (the end meets the start) uses periodic splines, so s wraps modulo the
length and the circuit has no seam.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from coaster_mj.errors import CoasterError
from coaster_mj.track.nl2 import TrackNodes, read_nl2_csv, validate_nodes
from coaster_mj.track.sections import Section, read_sections_file, section_index, validate_sections
from coaster_mj.track.spline import RailSpline, UniformCubic, newton_project

DEFAULT_GAUGE = 0.9   # m, rail spacing of the spinning coaster (thesis App. C)
DEFAULT_DS = 1.0      # m, control-point increment (thesis §2.3.2, Table 2.3)
CLOSE_GAP = 2.0       # a closing gap up to 2x the median node spacing is a closed circuit
CLOSE_SAME = 1e-3     # m: a last node this close to the first is the same node repeated

_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)


def _arc_lengths(cs: CubicSpline, u: np.ndarray) -> np.ndarray:
    """Cumulative arc length of the spline at the parameter values u (Gauss–Legendre)."""
    a, b = u[:-1], u[1:]
    x = 0.5 * (b - a)[:, None] * _GL_X[None, :] + 0.5 * (a + b)[:, None]
    speed = np.linalg.norm(cs(x, 1), axis=-1)
    seg = 0.5 * (b - a) * (speed * _GL_W).sum(axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _detect_closed(pos: np.ndarray, front: np.ndarray) -> tuple[bool, bool]:
    """(closed, last node repeats the first)."""
    gap = np.linalg.norm(pos[-1] - pos[0])
    if gap < CLOSE_SAME:
        return True, True
    med = np.median(np.linalg.norm(np.diff(pos, axis=0), axis=1))
    if gap > CLOSE_GAP * med:
        return False, False
    toward = (pos[0] - pos[-1]) / gap
    return bool(toward @ front[-1] > 0.9 and front[-1] @ front[0] > 0.9), False


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class Track:
    """A track: heartline and rail splines in heartline arc length s, and its sections.

    Attributes: ``length`` [m], ``closed``, ``gauge`` [m], ``ds`` (knot spacing) [m],
    ``heartline``, ``left_rail``, ``right_rail`` (:class:`RailSpline`), ``sections``,
    ``source`` (where it came from).
    """

    def __init__(self, heartline: RailSpline, left_rail: RailSpline, right_rail: RailSpline,
                 gauge: float, sections: list[Section], source: str):
        self.heartline = heartline
        self.left_rail = left_rail
        self.right_rail = right_rail
        self.length = heartline.length
        self.closed = heartline.closed
        self.ds = heartline.h
        self.gauge = float(gauge)
        self.source = source
        if sections is None:
            # No section file: the whole track is one gravity run (no drives, no brakes).
            sections = [Section("gravity", 0.0, self.length, {})]
        self.sections = validate_sections(list(sections), self.length, source)

    # ------------------------------------------------------------------------------------
    @classmethod
    def from_frames(cls, pos, front, left, up, gauge: float = DEFAULT_GAUGE, ds: float = DEFAULT_DS,
                    closed: bool | None = None, sections: list[Section] | None = None,
                    source: str = "<frames>") -> Track:
        """Build a track from world-frame (z up) node arrays (n, 3) of position and the unit
        Front, Left, Up vectors. ``closed=None`` detects a closed circuit (end meets start)."""
        nodes = TrackNodes(np.asarray(pos, float), np.asarray(front, float), np.asarray(left, float),
                           np.asarray(up, float), source=source)
        return cls.from_nodes(nodes, gauge=gauge, ds=ds, closed=closed, sections=sections)

    @classmethod
    def from_nodes(cls, nodes: TrackNodes, gauge: float = DEFAULT_GAUGE, ds: float = DEFAULT_DS,
                   closed: bool | None = None, sections: list[Section] | None = None) -> Track:
        validate_nodes(nodes)
        if not (np.isfinite(gauge) and gauge > 0):
            raise CoasterError(f"{nodes.source}: gauge must be positive, got {gauge}")
        if not (np.isfinite(ds) and ds > 0):
            raise CoasterError(f"{nodes.source}: ds must be positive, got {ds}")
        pos, left = nodes.pos, nodes.left
        auto_closed, repeated = _detect_closed(pos, nodes.front)
        if closed is None:
            closed = auto_closed
        if closed and repeated:
            pos, left = pos[:-1], left[:-1]
        elif closed and not auto_closed:
            gap = np.linalg.norm(pos[-1] - pos[0])
            med = np.median(np.linalg.norm(np.diff(pos, axis=0), axis=1))
            if gap > 10 * med:
                raise CoasterError(f"{nodes.source}: closed=True but the end is {gap:.3g} m from the start "
                                   f"(median node spacing {med:.3g} m)")
        s_knots, p_k, l_k = _resample(pos, left, ds, closed)
        h = s_knots[1] - s_knots[0]
        heart = UniformCubic(p_k, h, closed)
        t_k = _unit(heart.eval3(s_knots)[:, 3:6])
        l_k = _unit(l_k - np.einsum("ij,ij->i", l_k, t_k)[:, None] * t_k)
        lspl = UniformCubic(l_k, h, closed)
        half = 0.5 * gauge
        rails = [UniformCubic(p_k + sgn * half * l_k, h, closed) for sgn in (1.0, -1.0)]
        return cls(RailSpline(heart, lspl, "heartline"), RailSpline(rails[0], lspl, "left_rail"),
                   RailSpline(rails[1], lspl, "right_rail"), gauge, sections, nodes.source)

    # ------------------------------------------------------------------------------------
    def section_at(self, s: float) -> Section:
        """The section holding arc length s (wrapped on a closed circuit)."""
        s = float(np.mod(s, self.length)) if self.closed else float(np.clip(s, 0.0, self.length))
        return self.sections[section_index(self.sections, s)]

    def knots(self) -> np.ndarray:
        """Arc lengths of the spline knots (the resampled control points)."""
        n = round(self.length / self.ds) + (0 if self.closed else 1)
        return np.arange(n) * self.ds

    def nodes(self) -> TrackNodes:
        """The heartline knots with their frames, as NL2-style nodes (for the CSV writer)."""
        s = self.knots()
        f = self.heartline.frame(s)
        return TrackNodes(self.heartline.position(s), f[..., 0], f[..., 1], f[..., 2], source=self.source)

    def project_rails(self, points, rail, s0):
        """Project points onto their rails in ONE vectorised call (the simulation's 8 followers):
        ``rail`` (n,) 0 = left, 1 = right; warm start ``s0`` (n,). Returns (s, dist) like
        :meth:`RailSpline.project`; half the cost of one call per rail."""
        c = self.left_rail._c
        if not hasattr(self, "_rails_d"):
            self._rails_d = np.concatenate([self.left_rail._c._d, self.right_rail._c._d])
            self._rails_m = self.left_rail._c._d.shape[0]
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        s = c.wrap(np.asarray(s0, dtype=float).reshape(-1) * np.ones(len(p)))
        off = np.asarray(rail, dtype=np.intp).reshape(-1) * self._rails_m
        return newton_project(c, p, s, off, dmat=self._rails_d)

    def rail(self, side: str) -> RailSpline:
        if side not in ("left", "right"):
            raise CoasterError(f"rail side must be 'left' or 'right', got {side!r}")
        return self.left_rail if side == "left" else self.right_rail

    def __repr__(self) -> str:
        return (f"Track({self.source!r}, length={self.length:.3f} m, closed={self.closed}, "
                f"gauge={self.gauge} m, ds={self.ds:.4f} m, {len(self.sections)} sections)")


def _resample(pos, left, ds, closed):
    """Knots at uniform arc length: (s_knots, positions, Left vectors) on the nodes' cubic."""
    if closed:
        pts = np.vstack([pos, pos[:1]])
        lv = np.vstack([left, left[:1]])
        bc = "periodic"
    else:
        pts, lv, bc = pos, left, "not-a-knot"
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    cs = CubicSpline(u, pts, bc_type=bc, axis=0)
    cl = CubicSpline(u, lv, bc_type=bc, axis=0)
    s_nodes = _arc_lengths(cs, u)
    length = s_nodes[-1]
    m = max(int(round(length / ds)), 4)
    h = length / m
    targets = np.arange(m + (0 if closed else 1)) * h
    # u(s): start from linear interpolation between nodes, then Newton on arc length.
    ut = np.interp(targets, s_nodes, u)
    idx = np.clip(np.searchsorted(u, ut, side="right") - 1, 0, len(u) - 2)
    for _ in range(4):
        x = (ut - u[idx])[:, None] * (0.5 * _GL_X[None, :] + 0.5) + u[idx][:, None]
        speed = np.linalg.norm(cs(x, 1), axis=-1)
        partial = s_nodes[idx] + 0.5 * (ut - u[idx]) * (speed * _GL_W).sum(axis=1)
        ut = ut - (partial - targets) / np.linalg.norm(cs(ut, 1), axis=-1)
        ut = np.clip(ut, u[idx], u[idx + 1])
    return targets, cs(ut), cl(ut)


def load_track(path: str | os.PathLike, gauge: float | None = None, ds: float = DEFAULT_DS,
               closed: bool | None = None) -> Track:
    """Load a track: a directory holding ``track.csv`` (NL2 export) and ``sections.toml``, or
    a CSV path (a ``sections.toml`` beside it is used if present). ``gauge=None`` takes the
    gauge from sections.toml [track] if given, else 0.9 m."""
    p = Path(path)
    if p.is_dir():
        csv = p / "track.csv"
        if not csv.exists():
            raise CoasterError(f"{p}: directory has no track.csv")
    elif p.exists():
        csv = p
    else:
        raise CoasterError(f"{p}: no such file or directory")
    nodes = read_nl2_csv(csv)
    sec_path = csv.parent / "sections.toml"
    sections, meta = (read_sections_file(sec_path) if sec_path.exists() else (None, {}))
    if gauge is None:
        gauge = meta.get("gauge", DEFAULT_GAUGE)
    track = Track.from_nodes(nodes, gauge=gauge, ds=ds, closed=closed, sections=None)
    if sections is not None:
        track.sections = validate_sections(sections, track.length, str(sec_path))
    track.source = str(csv)
    return track
