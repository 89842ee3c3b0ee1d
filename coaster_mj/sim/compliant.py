"""The bare car on compliant wheels: gravity and the wheel-rail contact (coaster_mj/sim/contact_loop.py)
without the ride's friction, drag or control, stepped by the ride's compiled loop
(engine.Simulation.step): the wheel-rail study's and the tests' car (scripts/studies/wheel_rail.py)."""

from __future__ import annotations

import mujoco
import numpy as np

from coaster_mj.sim.contact import ContactParams
from coaster_mj.sim.contact_loop import attach
from coaster_mj.sim.engine import Simulation


class CompliantCar:
    """A bare car on compliant wheels (no friction, drag or control: gravity and the contact),
    stepped by the ride's compiled loop (engine.Simulation.step): the studies' and tests' car.

    ``irregularity``: as :func:`attach`; ``loads_every``: the loads of every n-th step in
    ``sim.last`` (0: none)."""

    def __init__(self, vehicle, track, contact: ContactParams, config: int = 1, s0: float = 0.0,
                 v0: float = 0.0, irregularity=None, settle: bool = True, timestep: float | None = None,
                 loads_every: int = 0):
        self.sim = Simulation(vehicle, track, config, s0=s0, v0=v0, timestep=timestep, loads_every=loads_every)
        self.vehicle, self.track, self.contact = vehicle, track, contact
        self.model, self.data = self.sim.model, self.sim.data
        self.dt = float(self.model.opt.timestep)
        self.index = self.sim.index
        self.wheels = attach(self.sim, contact, irregularity, settle)
        ca = self.wheels.arrays
        self.sites, self.rail, self.side = ca.sites, ca.rail, ca.side
        self.delta0 = self.wheels.delta0
        self._b_beam = self.index.body["beam"]

    def step(self) -> None:
        self.sim.step()

    def run(self, n: int) -> None:
        """n steps in one call of the loop."""
        self.sim.run(self.sim.t + n * self.dt)

    @property
    def step_N(self) -> np.ndarray:
        return self.wheels.step_N

    @property
    def step_force(self) -> np.ndarray:
        return self.wheels.step_force

    @property
    def damping_work(self) -> float:
        return self.wheels.damping_work

    def forward(self) -> None:
        """MuJoCo's derived quantities on the current state with the contact applied (no step)."""
        self.wheels.evaluate()

    def energy(self) -> float:
        """Kinetic + gravitational + slide-spring energy + the tyres' elastic energy [J]."""
        _, elastic = self.wheels.evaluate()
        mujoco.mj_energyPos(self.model, self.data)
        mujoco.mj_energyVel(self.model, self.data)
        return float(self.data.energy[0] + self.data.energy[1]) + elastic

    def car_mass(self) -> float:
        return float(self.model.body_subtreemass[self._b_beam])

    def momentum(self) -> np.ndarray:
        """Linear momentum of the car [kg m/s] (mj_subtreeVel)."""
        mujoco.mj_subtreeVel(self.model, self.data)
        return self.car_mass() * self.data.subtree_linvel[self._b_beam].copy()

    def joint_force(self, child: str) -> np.ndarray:
        """Force of body ``child`` ON the beam at its joint, beam frame [N] (after :meth:`forward`)."""
        mujoco.mj_rnePostConstraint(self.model, self.data)
        f = -self.data.cfrc_int[self.index.body[child], 3:6]
        return self.data.xmat[self._b_beam].reshape(3, 3).T @ f

    def pivot_force(self) -> np.ndarray:
        return self.joint_force("gondola")

    def beam_specific_force(self) -> np.ndarray:
        """Beam CoM acceleration minus gravity, world [m/s^2] (after :meth:`forward`)."""
        mujoco.mj_rnePostConstraint(self.model, self.data)
        b, d = self._b_beam, self.data
        w, v, alpha = d.cvel[b, 0:3], d.cvel[b, 3:6], d.cacc[b, 0:3]
        dpos = d.xipos[b] - d.subtree_com[self.model.body_rootid[b]]
        return d.cacc[b, 3:6] + np.cross(alpha, dpos) + np.cross(w, v + np.cross(w, dpos))

    @property
    def speed(self) -> float:
        return self.sim.v
