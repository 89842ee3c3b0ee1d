"""Beam stresses and deflections of a coupled flexible ride, from its elastic coordinates.

The ride with a flexible beam (coaster_mj.sim.flex_ride) writes the reduced coordinates x of
every output step (``elastic.parquet``); the Craig–Bampton reduced beam's recovery matrices
(Craig & Bampton 1968; coaster_mj.vehicle.reduced_beam) give the nodal stresses
sigma = S x and displacements u = U x at every mesh node and step (the element-averaged nodal
stresses of the static analysis, thesis §3.3), the von Mises stress (fem.stress.von_mises) and
its maximum over the stress-assessed nodes (``stress_mask``, [beam_section] stress_exclusion).
The displacements are relative to the floating frame (the FE's isostatic supports, thesis §3.2),
as the FE's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coaster_mj.fem.stress import von_mises
from coaster_mj.vehicle.reduced_beam import ReducedBeam

CHUNK = 256          # steps per block of the recovery (a block of 6N x CHUNK floats)


@dataclass
class RideStress:
    """Per output step: the largest von Mises stress over the assessed nodes, the node it sits
    at; the hot spot's (the node of the overall maximum) von Mises and direct stress history;
    the largest displacement magnitude over the nodes."""

    t: np.ndarray
    vm_max: np.ndarray            # (T,) [Pa]
    vm_node: np.ndarray           # (T,) node index of vm_max
    hot_node: int
    hot_vm: np.ndarray            # (T,) von Mises at the hot spot [Pa]
    hot_sigma: np.ndarray         # (T, 6) stress tensor at the hot spot [Pa]
    disp_max: np.ndarray          # (T,) largest nodal displacement [m]

    @property
    def sigma_max(self) -> float:
        return float(self.vm_max.max()) if self.vm_max.size else 0.0


def ride_stress(rb: ReducedBeam, t: np.ndarray, x: np.ndarray, chunk: int = CHUNK) -> RideStress:
    """The stresses of the ride's reduced coordinates x (T, rb.n) at times t (module docstring)."""
    S = np.asarray(rb.stress, float)
    U = np.asarray(rb.disp, float)
    mask = np.asarray(rb.stress_mask, bool) if rb.stress_mask is not None else np.ones(rb.nodes.shape[0], bool)
    nodes = np.nonzero(mask)[0]
    rows = (6 * nodes[:, None] + np.arange(6)).ravel()
    Sm = S[rows]
    T = len(t)
    vm_max, vm_node, dmax = np.zeros(T), np.zeros(T, np.int64), np.zeros(T)
    for k in range(0, T, chunk):
        xs = x[k:k + chunk].T                                   # (n, c)
        s = (Sm @ xs).reshape(len(nodes), 6, -1)                # (N_m, 6, c)
        vm = von_mises(np.moveaxis(s, 1, 2).reshape(-1, 6)).reshape(len(nodes), -1)
        j = np.argmax(vm, axis=0)
        vm_max[k:k + chunk] = vm[j, np.arange(vm.shape[1])]
        vm_node[k:k + chunk] = nodes[j]
        u = (U @ xs).reshape(-1, 3, xs.shape[1])
        dmax[k:k + chunk] = np.sqrt((u ** 2).sum(axis=1)).max(axis=0)
    hot = int(vm_node[int(np.argmax(vm_max))]) if T else int(nodes[0])
    hs = S[6 * hot + np.arange(6)] @ x.T if T else np.zeros((6, 0))
    return RideStress(np.asarray(t, float), vm_max, vm_node, hot, von_mises(hs.T), hs.T, dmax)
