"""Arc-length cubic splines of the heartline and the rails (thesis §2.1, §2.3.2, App. C).

The thesis parameterises each rail by piece-wise cubic interpolation of control points
spaced Δs = 1 m along the track (§2.3.2: the best ratio of CPU time to track oscillation,
Table 2.3). A C2 cubic spline keeps position, tangent and curvature continuous at the
control points (§2.1). Here every curve (heartline, left rail, right rail) is a C2 cubic in
the *heartline* arc length s on a uniform knot grid s_j = j·h, so that a query at any s
costs one floor division and a Horner evaluation, and the closest-point projection is a
few vectorised Newton steps.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

_EZ = np.array([0.0, 0.0, 1.0])


class UniformCubic:
    """Piecewise cubic r(s) on uniform knots s_j = j·h, j = 0..m (m segments), vector valued.

    Built from knot values with scipy's CubicSpline (periodic for a closed curve, not-a-knot
    otherwise); the coefficients are stored per segment so evaluation is a gather + Horner.
    """

    def __init__(self, values: np.ndarray, h: float, closed: bool):
        values = np.asarray(values, dtype=float)
        self.h = float(h)
        self.closed = bool(closed)
        if closed:
            vals = np.vstack([values, values[:1]])
            bc = "periodic"
        else:
            vals = values
            bc = "not-a-knot"
        knots = np.arange(len(vals)) * self.h
        cs = CubicSpline(knots, vals, bc_type=bc, axis=0)
        c = np.moveaxis(cs.c, 0, 1)  # (m, 4, dim), highest power first
        self.m = c.shape[0]
        self.dim = c.shape[2]
        self.length = self.m * self.h
        self._inv_h = 1.0 / self.h
        # One (4, 3·dim) matrix per segment: [t³ t² t 1] @ D = [r, r', r''] (Horner-free).
        a0, a1, a2, a3 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
        z = np.zeros_like(a0)
        d = np.stack([
            np.concatenate([a0, z, z], axis=1),
            np.concatenate([a1, 3 * a0, z], axis=1),
            np.concatenate([a2, 2 * a1, 6 * a0], axis=1),
            np.concatenate([a3, a2, 2 * a1], axis=1),
        ], axis=1)  # (m, 4, 3·dim)
        # One padding segment m, so that s = length (rounding, or the open end) needs no
        # index clipping: closed -> segment 0 again; open -> segment m-1 re-expanded at its end.
        if closed:
            pad = d[:1]
        else:
            a = c[-1]
            hh = self.h
            e0 = ((a[0] * hh + a[1]) * hh + a[2]) * hh + a[3]
            e1 = (3 * a[0] * hh + 2 * a[1]) * hh + a[2]
            e2 = 6 * a[0] * hh + 2 * a[1]
            b = np.stack([a[0], 0.5 * e2 - 0 * a[0], e1, e0])
            b[1] = 3 * a[0] * hh + a[1]
            zz = np.zeros_like(b[0])
            pad = np.stack([
                np.concatenate([b[0], zz, zz]),
                np.concatenate([b[1], 3 * b[0], zz]),
                np.concatenate([b[2], 2 * b[1], 6 * b[0]]),
                np.concatenate([b[3], b[2], 2 * b[1]]),
            ])[None]
        self._d = np.concatenate([d, pad], axis=0)
        self._pow = np.array([3.0, 2.0, 1.0, 0.0])

    def wrap(self, s: np.ndarray) -> np.ndarray:
        """Map s into the domain: modulo the length when closed, clipped when open."""
        if self.closed:
            return np.mod(s, self.length)
        return np.clip(s, 0.0, self.length)

    def eval3(self, s: np.ndarray) -> np.ndarray:
        """r, dr/ds, d²r/ds² at the 1-D array s (already wrapped): array (n, 3·dim)."""
        k = (s * self._inv_h).astype(np.intp)
        t = s - k * self.h
        return np.matmul((t[:, None] ** self._pow)[:, None, :], self._d[k])[:, 0, :]


def _eval_rows(c: UniformCubic, dmat, s, offset):
    """Rows r, r', r'' of the curve(s) at s, (n, 3, 3); ``offset`` selects a stacked curve."""
    k = (s * c._inv_h).astype(np.intp)
    t = s - k * c.h
    return np.matmul((t[:, None] ** c._pow)[:, None, :], dmat[k + offset]).reshape(len(s), 3, 3)


def newton_project(c: UniformCubic, p, s, offset=0, tol=1e-5, max_iter=30, dmat=None):
    """Closest point by Newton on f(s) = (r(s) − p)·r'(s), vectorised: returns (s, dist).

    The hot path of the simulation (8 follower points per step): ~15 numpy calls per
    iteration whatever n. ``dmat``/``offset`` let several curves on the same knots (both rails)
    be projected in one call: ``dmat`` their stacked segment matrices, ``offset`` (n,) the
    first segment of each point's curve.
    """
    h, length, closed = c.h, c.length, c.closed
    dmat = c._d if dmat is None else dmat
    m = None
    step = np.zeros(len(p))
    for _ in range(max_iter):
        m = _eval_rows(c, dmat, s, offset)                  # rows r, r', r''
        m[:, 0] -= p                                       # rows d = r − p, r', r''
        gram = np.matmul(m, m.transpose(0, 2, 1))          # all their dot products
        g = gram[:, 1, 1]
        fp = np.maximum(g + gram[:, 0, 2], 0.2 * g)        # f' = |r'|² + d·r'' (gradient step if not convex)
        step = gram[:, 0, 1] / fp                          # f / f'
        amax = np.abs(step).max()
        if amax > h:                                       # at most one knot interval
            step = np.clip(step, -h, h)
        if closed:
            s = np.mod(s - step, length)
        else:
            s_new = np.minimum(np.maximum(s - step, 0.0), length)
            step = s - s_new                               # the step taken (clipped at an open end)
            s = s_new
            amax = np.abs(step).max()
        if amax < tol:
            break
    else:  # not converged within max_iter: evaluate the distance exactly
        m = _eval_rows(c, dmat, s, offset)
        m[:, 0] -= p
        step[:] = 0.0
    # Distance at the final s: r(s − step) ≈ r − step·r' (error step²|r''|/2 < 1e-10 m once
    # converged; exact at a clipped end, where the last step is 0).
    d = m[:, 0] - step[:, None] * m[:, 1]
    return s, np.sqrt(np.einsum("ij,ij->i", d, d))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class RailSpline:
    """One curve of the track (heartline or a rail), parametrised by the heartline arc length s.

    ``left_ref`` is the interpolated NoLimits Left vector: the track frame is built from it
    (not from the Frenet frame), so straights and inversions keep a defined, continuous frame.
    Queries accept a scalar or an array s and return arrays of shape ``np.shape(s) + (...)``.
    """

    def __init__(self, curve: UniformCubic, left_ref: UniformCubic, name: str = "curve"):
        self._c = curve
        self._l = left_ref
        self.name = name
        self.length = curve.length
        self.closed = curve.closed
        self.h = curve.h

    # -- evaluation helpers -------------------------------------------------------------
    def _prep(self, s):
        s = np.asarray(s, dtype=float)
        return s.shape, self._c.wrap(s.reshape(-1))

    def _derivs(self, s):
        e = self._c.eval3(s)
        return e[:, 0:3], e[:, 3:6], e[:, 6:9]

    # -- public queries -----------------------------------------------------------------
    def position(self, s) -> np.ndarray:
        """Point r(s) on this curve [m]."""
        shape, s = self._prep(s)
        return self._derivs(s)[0].reshape(shape + (3,))

    def tangent(self, s) -> np.ndarray:
        """Unit tangent dr/dσ of this curve (σ its own arc length)."""
        shape, s = self._prep(s)
        return _unit(self._derivs(s)[1]).reshape(shape + (3,))

    def curvature(self, s) -> np.ndarray:
        """Curvature vector d²r/dσ² of this curve, σ its own arc length (|k| = 1/R) [1/m].

        From the s-derivatives: k = (r'' − (r''·T)T) / |r'|², T = r'/|r'|.
        """
        shape, s = self._prep(s)
        _, r1, r2 = self._derivs(s)
        sp2 = np.einsum("ij,ij->i", r1, r1)
        t = r1 / np.sqrt(sp2)[:, None]
        k = (r2 - np.einsum("ij,ij->i", r2, t)[:, None] * t) / sp2[:, None]
        return k.reshape(shape + (3,))

    def frame(self, s) -> np.ndarray:
        """Track frame, columns (tangent, left, up): tangent of this curve, left from the NL2
        Left vector made orthogonal to it (Gram–Schmidt), up = tangent × left."""
        shape, s = self._prep(s)
        t = _unit(self._derivs(s)[1])
        lref = self._l.eval3(s)[:, 0:3]
        left = _unit(lref - np.einsum("ij,ij->i", lref, t)[:, None] * t)
        up = np.cross(t, left)
        return np.stack([t, left, up], axis=-1).reshape(shape + (3, 3))

    def roll(self, s) -> np.ndarray:
        """Bank angle [rad]: rotation of the frame about the tangent from the unbanked frame
        (left horizontal), positive when the left rail is raised; ±π upside down."""
        f = self.frame(s)
        t, left = f[..., 0], f[..., 1]
        l0 = np.cross(_EZ, t)
        n0 = np.linalg.norm(l0, axis=-1, keepdims=True)
        # Vertical tangent: the unbanked frame is undefined; use the up axis' heading instead.
        l0 = np.where(n0 > 1e-9, l0 / np.maximum(n0, 1e-300), left)
        u0 = np.cross(t, l0)
        return np.arctan2(np.sum(left * u0, axis=-1), np.sum(left * l0, axis=-1))

    def project(self, points, s0=None, tol: float = 1e-5, max_iter: int = 30):
        """Closest point of this curve to each point: returns (s, dist).

        Newton on f(s) = (r(s) − p)·r'(s) = 0, f' = |r'|² + (r − p)·r'', step limited to one
        knot interval. Near the root the error after a step δ is ≈ C δ² with
        C = |f''/2f'| ≲ |κ| (< 0.2 1/m on a coaster), so stopping once every |δ| < tol = 1e-5 m
        leaves < 1e-10 m. With a warm start ``s0`` (the previous step's s) that takes two
        iterations; without, the nearest knots seed the search.
        """
        p = np.asarray(points, dtype=float)
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        if s0 is None:
            s = self._seed(p)
        else:
            s = np.asarray(s0, dtype=float).reshape(-1)
            s = self._c.wrap(s if len(s) == len(p) else np.full(len(p), s[0]))
        return self._newton(p, s, tol, max_iter, shape)

    def _newton(self, p, s, tol, max_iter, shape):
        s, dist = newton_project(self._c, p, s, 0, tol, max_iter)
        return s.reshape(shape), dist.reshape(shape)

    def _seed(self, p: np.ndarray) -> np.ndarray:
        """Cold start: Newton from the three nearest knots, keep the best result."""
        knots = np.arange(self._c.m + (0 if self.closed else 1)) * self.h
        kp = self._derivs(self._c.wrap(knots))[0]
        d2 = ((p[:, None, :] - kp[None, :, :]) ** 2).sum(-1)
        ncand = min(3, len(knots))
        cand = np.argpartition(d2, ncand - 1, axis=1)[:, :ncand]
        best_s = np.zeros(len(p))
        best_d = np.full(len(p), np.inf)
        for j in range(ncand):
            sj, dj = self.project(p, knots[cand[:, j]])
            better = dj < best_d
            best_s[better] = sj[better]
            best_d[better] = dj[better]
        return best_s
