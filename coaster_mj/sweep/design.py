"""Case generation of a sweep: full factorial or Latin hypercube (issue 18).

Full factorial: every combination of the factors' listed values (ranges given as levels),
the first factor varying slowest. Latin hypercube: ``samples`` cases from
``scipy.stats.qmc.LatinHypercube`` seeded with ``[sweep] seed`` (McKay, Beckman & Conover
1979: one stratum per case in every factor's marginal); a unit coordinate u becomes a listed
value by index floor(u n), a range by min + u (max - min), a normal by its inverse CDF
(clipped to min/max where given). A factor with a single value takes no dimension.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import norm, qmc

from coaster_mj.sweep.spec import Factor, SweepSpec


def _from_unit(f: Factor, u: np.ndarray) -> list:
    if f.listed:
        idx = np.minimum((u * len(f.values)).astype(int), len(f.values) - 1)
        return [f.values[i] for i in idx]
    if f.distribution == "uniform":
        return (f.low + u * (f.high - f.low)).tolist()
    x = norm.ppf(u, loc=f.mean, scale=f.std)
    lo = -np.inf if f.low is None else f.low
    hi = np.inf if f.high is None else f.high
    return np.clip(x, lo, hi).tolist()


def generate_cases(spec: SweepSpec) -> list[dict]:
    """The sweep's cases in a fixed order: [{"case": 1, "factors": {name: value}}, ...]."""
    names = spec.factor_names()
    if spec.design == "factorial":
        combos = list(itertools.product(*(f.values for f in spec.factors)))
        rows = [dict(zip(names, c, strict=True)) for c in combos]
    else:
        varying = [f for f in spec.factors if not (f.listed and len(f.values) == 1)]
        u = qmc.LatinHypercube(d=max(len(varying), 1), rng=spec.seed).random(spec.samples)
        cols = {f.name: _from_unit(f, u[:, j]) for j, f in enumerate(varying)}
        rows = []
        for i in range(spec.samples):
            rows.append({f.name: (cols[f.name][i] if f.name in cols else f.values[0]) for f in spec.factors})
    return [{"case": i + 1, "factors": r} for i, r in enumerate(rows)]
