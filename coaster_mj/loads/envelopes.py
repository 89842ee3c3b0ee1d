"""Boundaries of load clouds: convex hull and alpha shape (thesis §3.1, Figs. 3.1–3.2).

The optimized method takes the samples on the boundary of the 3-D pivot-force cloud and of
the 2-D pivot-torque cloud as loadcases. The thesis used MATLAB ``boundary`` with shrink
factor 0, i.e. the convex hull; its vertices are the boundary samples. Points lying on a hull
facet or edge but not at a corner are not vertices: a load on a facet is a convex combination
of corner loads, and for a linear-elastic structure its stresses are bounded by theirs — that
is why the hull vertices are a sufficient set of loadcases.

Degenerate clouds (all points coplanar, collinear or identical) have no full-dimensional hull;
Qhull then fails. They are handled by reducing the points to their affine span (SVD) and
taking the hull there (a polygon, a segment's two ends, a single point).

Alpha shape (option, "tighter non-convex boundary"): Delaunay simplices whose circumradius is
at most ``alpha`` are kept; the boundary is made of the facets that belong to exactly one kept
simplex. Distances are measured after scaling the cloud by its largest coordinate range, so
``alpha`` is dimensionless (1 ≈ the convex hull for any cloud).
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError

from coaster_mj.errors import CoasterError


def _check(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[0] == 0:
        raise CoasterError(f"load cloud must be a non-empty (n, d) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise CoasterError("load cloud holds a non-finite value")
    return p


def affine_reduce(points: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Coordinates of the points in their affine span (n, k), k ≤ d, by SVD.

    A direction counts when its singular value exceeds ``rtol`` × the largest one (or when
    the cloud has any extent at all for the first direction).
    """
    p = _check(points)
    centred = p - p.mean(axis=0)
    if p.shape[0] == 1:
        return np.zeros((1, 0))
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    scale = max(np.abs(p).max(), 1.0)
    keep = sv > max(rtol * sv[0], 1e-12 * scale * np.sqrt(p.shape[0]))
    return centred @ vt[keep].T


def hull_vertices(points: np.ndarray) -> np.ndarray:
    """Indices (sorted) of the convex-hull vertices of a point cloud, any dimension ≥ 1.

    Identical points give one vertex (the lowest index). Points on facets or edges are not
    vertices. Works for degenerate clouds through :func:`affine_reduce`.
    """
    p = _check(points)
    # duplicates: keep the first of each identical point so one sample stands for them
    _, first = np.unique(p, axis=0, return_index=True)
    first = np.sort(first)
    q = affine_reduce(p[first])
    k = q.shape[1]
    if k == 0:
        return first[:1]
    if k == 1:
        x = q[:, 0]
        return np.unique(first[[int(np.argmin(x)), int(np.argmax(x))]])
    try:
        hull = ConvexHull(q)
    except QhullError as exc:  # should not happen after the reduction; say what failed
        raise CoasterError(f"convex hull of the load cloud failed: {exc}") from exc
    return np.sort(first[hull.vertices])


def _circumradius(simplex_pts: np.ndarray) -> np.ndarray:
    """Circumradius of each simplex (m, k+1, k) in k dimensions (k = 2 or 3)."""
    a = simplex_pts[:, 1:, :] - simplex_pts[:, :1, :]          # (m, k, k)
    rhs = 0.5 * np.einsum("mij,mij->mi", a, a)                 # |a_i|^2 / 2
    with np.errstate(all="ignore"):
        det = np.linalg.det(a)
        ok = np.abs(det) > 1e-14 * np.abs(a).max(axis=(1, 2)) ** a.shape[1]
        c = np.full(rhs.shape, np.inf)
        c[ok] = np.linalg.solve(a[ok], rhs[ok][..., None])[..., 0]
    return np.linalg.norm(c, axis=1)


def alpha_shape_vertices(points: np.ndarray, alpha: float | None = None) -> tuple[np.ndarray, float]:
    """Boundary vertices of the alpha shape of a 2-D or 3-D cloud, and the alpha used.

    ``alpha`` is the largest circumradius of a kept Delaunay simplex, in units of the cloud's
    largest coordinate range. ``None`` picks the critical alpha: the smallest value for which
    every point belongs to a kept simplex (no sample is left outside the shape), the tightest
    boundary that still encloses all loads, like MATLAB ``boundary``'s lower end.
    Degenerate clouds fall back to the convex hull.
    """
    p = _check(points)
    _, first = np.unique(p, axis=0, return_index=True)
    first = np.sort(first)
    q = p[first]
    d = q.shape[1]
    span = np.ptp(q, axis=0).max() if q.shape[0] > 1 else 0.0
    if d not in (2, 3) or q.shape[0] <= d + 1 or affine_reduce(q).shape[1] < d or span == 0:
        return hull_vertices(p), float("inf")
    q = (q - q.mean(axis=0)) / span
    tri = Delaunay(q)
    simp = tri.simplices
    r = _circumradius(q[simp])
    if alpha is None:
        # per point the smallest circumradius of a simplex holding it; the max of those
        rmin = np.full(q.shape[0], np.inf)
        np.minimum.at(rmin, simp.ravel(), np.repeat(r, d + 1))
        alpha = float(np.max(rmin[np.isfinite(rmin)])) if np.isfinite(rmin).any() else float("inf")
    kept = simp[r <= alpha * (1 + 1e-12)]
    if kept.shape[0] == 0:
        raise CoasterError(f"alpha {alpha} keeps no simplex of the load cloud; use a larger alpha")
    facets = np.concatenate([np.sort(kept[:, list(f)], axis=1)
                             for f in itertools.combinations(range(d + 1), d)])
    uniq, count = np.unique(facets, axis=0, return_counts=True)
    boundary = np.unique(uniq[count == 1])
    return np.sort(first[boundary]), float(alpha)
