"""The beam's elastic coordinates for the ride: the Craig–Bampton reduced beam in the floating frame.

The reduced beam (Craig & Bampton 1968; ``coaster_mj.vehicle.reduced_beam``, computed by the FE's
modal stage) is read as data. Its floating frame is the FE's support set (thesis §3.2: rear pilot
ux, uy, uz, rx; front pilot uy, uz — isostatic), which the multibody beam body carries; the
remaining coordinates x (the other pilot DOFs and the fixed-interface modes) are the elastic
part, ``ReducedBeam.constrained()``:

    M x'' + C x' + K x = f(t)     f = pilot wrenches on the interface coordinates
                                      + the frame's inertial body loads (rb.loads columns)

C: the reduced beam's free-free modal damping (``ReducedBeam.damping_matrix``: the ratio on every
elastic mode of the free beam, none on its rigid motion, so the damping forces have no resultant)
restricted to these coordinates; the modes on the frame's supports then have about that ratio.

The ride's RK4 at 1 ms cannot carry these modes (RK4 is stable to |lambda dt| <= 2.8, i. e.
about 440 Hz at 1 ms; the modes reach the cut-off), so they are advanced by the exact discrete
propagator of a load held over the step (zero-order hold):

    s_{k+1} = Phi s_k + G f_k,   s = [x; x'],  Phi = e^{A dt},  G = A^-1 (Phi - I) [0; M^-1]

unconditionally stable and exact for the held load.

Back onto the multibody beam body (the frame, which carries the whole beam's rigid mass and
receives the joint forces): the momentum of the elastic motion, R^T M_r [0; x'], changes with
x'', so the frame gets the elastic inertia wrench ``-R^T M_r[:, elastic] x''`` (R: the six
rigid-body motions in reduced coordinates, exact in the constraint modes), :meth:`inertia_wrench`.
``support_reactions`` gives the forces the frame's supports exert on the elastic beam (the
removed rows of the free-free equation: the FE's reactions in statics); for a held frame the
two are tied by the beam's momentum balance R^T (r + f) = R^T M_r x'' (tests/test_elastic_beam.py).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from coaster_mj.errors import CoasterError
from coaster_mj.vehicle.reduced_beam import ReducedBeam


class ElasticBeam:
    """The elastic state of one car's beam, advanced by :meth:`step` (module docstring).

    ``stiffness_scale`` multiplies the reduced stiffness (the rigid-limit check: x 1e4); the
    damping matrix scales with the frequencies (its square root), the modal ratios stay.
    ``added_mass`` (rb.n x rb.n, free-free coordinates): the rigid mass of bodies carried at the
    interface pilots (a ride's gondola and axles, coaster_mj.sim.flex_ride), added to the beam's
    reduced mass in the elastic equation and in the inertia wrench; the damping stays the beam's.
    """

    def __init__(self, rb: ReducedBeam, dt: float, stiffness_scale: float = 1.0,
                 added_mass: np.ndarray | None = None):
        if not np.isfinite(dt) or dt <= 0:
            raise CoasterError(f"elastic beam: time step must be > 0 (got {dt})")
        if not np.isfinite(stiffness_scale) or stiffness_scale <= 0:
            raise CoasterError(f"elastic beam: stiffness scale must be > 0 (got {stiffness_scale})")
        self.rb = rb
        self.dt = float(dt)
        K, M, keep = rb.constrained()
        self.M_full = rb.M if added_mass is None else rb.M + np.asarray(added_mass, float)
        M = self.M_full[np.ix_(keep, keep)]
        self.K, self.M, self.keep = stiffness_scale * K, M, keep
        self.omega = np.sqrt(np.clip(sla.eigh(self.K, self.M, eigvals_only=True), 0.0, None))
        C_full = np.sqrt(stiffness_scale) * rb.damping_matrix()    # free-free: scales with omega
        self.C = C_full[np.ix_(keep, keep)]
        n = len(keep)
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])
        self.Phi = sla.expm(A * self.dt)
        self.G = np.linalg.solve(A, (self.Phi - np.eye(2 * n)) @ np.vstack([np.zeros((n, n)), Minv]))
        self._Minv = Minv
        self.state = np.zeros(2 * n)
        self._pos = {int(j): k for k, j in enumerate(keep)}
        self._fixed = rb.fixed_index()
        self._Ks = stiffness_scale * rb.K[np.ix_(self._fixed, keep)]
        self._Ms = self.M_full[np.ix_(self._fixed, keep)]
        self._Cs = C_full[np.ix_(self._fixed, keep)]
        self._f_full = np.zeros(rb.n)
        self.R = rigid_modes(rb, rb.points.mean(axis=0))

    @property
    def n(self) -> int:
        return len(self.keep)

    @property
    def x(self) -> np.ndarray:
        return self.state[: self.n]

    @property
    def v(self) -> np.ndarray:
        return self.state[self.n:]

    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)

    def generalized_force(self, wrenches: dict[str, np.ndarray] | None = None,
                          loads: dict[str, float] | None = None) -> np.ndarray:
        """f (n,) of the elastic coordinates: ``wrenches`` pilot -> (6,) force and moment on the
        beam at the pilot point (beam frame), ``loads``: load parameter -> value (the FE's
        convention, e.g. ``a_z`` = g - a_CoM body force per unit mass; ``rb.load_names``)."""
        f = np.zeros(self.rb.n)
        for p, w in (wrenches or {}).items():
            f[self.rb.pilot_index(p)] += np.asarray(w, float)
        for name, value in (loads or {}).items():
            if name not in self.rb.load_names:
                raise CoasterError(f"elastic beam: unknown load parameter '{name}'")
            f += self.rb.loads[:, self.rb.load_names.index(name)] * float(value)
        self._f_full = f
        return f[self.keep]

    def step(self, f: np.ndarray) -> None:
        """Advance one step with the generalized force ``f`` (n,) held over it."""
        self.state = self.Phi @ self.state + self.G @ f

    def pilot_deflection(self, pilot: str) -> np.ndarray:
        """(6,) displacement and rotation of ``pilot`` relative to the floating frame."""
        out = np.zeros(6)
        for k, j in enumerate(self.rb.pilot_index(pilot)):
            pos = self._pos.get(int(j))
            if pos is not None:
                out[k] = self.x[pos]
        return out

    def acceleration(self, f: np.ndarray) -> np.ndarray:
        """x'' (n,) of the elastic coordinates at the current state under the generalized force f."""
        return self._Minv @ (f - self.C @ self.v - self.K @ self.x)

    def inertia_wrench(self, f: np.ndarray) -> np.ndarray:
        """(6,) force and moment (about ``rb.points.mean(axis=0)``, the interface pilots' mean
        point, beam frame) of the elastic motion's inertia on the frame: -R^T M_r[:, elastic] x''."""
        return -self.R.T @ (self.M_full[:, self.keep] @ self.acceleration(f))

    def support_reactions(self, f_full: np.ndarray | None = None) -> np.ndarray:
        """Reactions (len(fixed),) of the frame's supports on the beam, in ``rb.fixed_index()``
        order: r_s = M_sk x'' + C_sk x' + K_sk x - f_s with x'' from the elastic equation.
        ``f_full``: the free-free load
        vector of the step (default the last :meth:`generalized_force`'s)."""
        f_full = self._f_full if f_full is None else f_full
        a = self.acceleration(f_full[self.keep])
        return self._Ms @ a + self._Cs @ self.v + self._Ks @ self.x - f_full[self._fixed]


def rigid_modes(rb: ReducedBeam, centre) -> np.ndarray:
    """(n, 6) the beam's rigid-body motions in reduced coordinates: unit translations x, y, z and
    unit rotations about x, y, z through ``centre`` (the constraint modes reproduce them exactly,
    the fixed-interface modes are zero)."""
    R = np.zeros((rb.n, 6))
    c = np.asarray(centre, float)
    for p, point in zip(rb.interface, rb.points, strict=True):
        idx = rb.pilot_index(p)
        for a in range(3):
            e = np.zeros(3)
            e[a] = 1.0
            R[idx[:3], a] = e
            R[idx[:3], 3 + a] = np.cross(e, np.asarray(point) - c)
            R[idx[3 + a], 3 + a] = 1.0
    return R
