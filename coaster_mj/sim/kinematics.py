"""Loads out of the solver: joint reactions, CoM and PMP accelerations (thesis §2.7, §2.8, App. J).

Per RK4 stage MuJoCo's ``mj_rnePostConstraint`` gives every body's spatial acceleration
(``cacc``, gravity offset included: it reads a - g) and the interaction wrench with its parent
(``cfrc_int``), both about the tree's centre of mass. They are moved here to the joint centres
and CoM points, rotated into the frames the downstream stages use (docs/interfaces.md), and
averaged with the RK4 weights, so Newton-Euler holds for the averages exactly as it does per
stage (§2.8 validations).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.80665])


@dataclass
class StepLoads:
    """RK4-averaged loads of one step (start time ``t``); frames as in docs/interfaces.md."""
    t: float
    follower_forces: np.ndarray          # (8, 2) [lat, up] rail frame, on the follower
    joint_force: dict                    # joint -> (3,) child ON parent at the centre, parent frame
    joint_torque: dict
    com_acc: dict                        # body -> (3,) kinematic CoM acceleration, world
    com_acc_beam: np.ndarray             # beam CoM kinematic acceleration, beam frame
    beam_alpha: np.ndarray               # beam angular acceleration, beam frame
    beam_omega: np.ndarray               # beam angular velocity, beam frame
    rot_com_acc: np.ndarray              # rotating-part CoM specific force a - g, beam frame
    rot_lever: np.ndarray                # rotating-part CoM minus pivot centre, beam frame
    rot_euler: np.ndarray                # d/dt of the rotating part's spin-free angular momentum
    #                                      about its CoM (sum I alpha + w x I w), beam frame
    beam_euler: np.ndarray               # I alpha + w x I w of the beam about its CoM, beam frame
    applied_beam: np.ndarray             # (6,) applied force, torque on the beam (world, about CoM)
    pmp: dict                            # seat -> (3,) specific force a - g, passenger frame
    theta_rear: float


from coaster_mj.sim.constraints import cross as _cross  # noqa: E402


class LoadExtractor:
    """Accumulates the stage quantities of one step with the RK4 weights."""

    def __init__(self, model: mujoco.MjModel, index, vehicle):
        self.m = model
        self.index = index
        ob = mujoco.mjtObj.mjOBJ_BODY
        self.tree = np.array([i for i in range(1, model.nbody) if model.body_rootid[i] == index.body["beam"]])
        self.joints = [j for j in vehicle.joints.values() if j.type != "free"]
        self.j_child = np.array([index.body[j.child] for j in self.joints])
        self.j_parent = np.array([index.body[j.parent] for j in self.joints])
        rot = [index.body["gondola"]] + [mujoco.mj_name2id(model, ob, f"passenger{k}") for k in index.passengers]
        self.rot = np.array(rot)
        self.rot_mass = model.body_mass[self.rot]
        self.beam = index.body["beam"]
        self.pmp_sites = {k: index.pmp_site[k] for k in index.passengers}
        self.q_rear = index.joint_qpos["rear"]
        self.pivot_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "joint_pivot")
        self.names = [j.name for j in self.joints]
        self.tree_names = [mujoco.mj_id2name(model, ob, int(i)) for i in self.tree]
        self._acc = {}

    def begin(self) -> None:
        self._acc = {}

    def _add(self, key, w, val):
        a = self._acc.get(key)
        if a is None:
            self._acc[key] = w * val
        else:
            a += w * val

    def stage(self, d: mujoco.MjData, w: float) -> None:
        m = self.m
        mujoco.mj_rnePostConstraint(m, d)
        c = d.subtree_com[self.beam]
        # Joint reactions: child on parent at the joint centre (= child body origin), parent frame.
        f = d.cfrc_int[self.j_child, 3:]
        tq = d.cfrc_int[self.j_child, :3] + _cross(c - d.xpos[self.j_child], f)
        rp = d.xmat[self.j_parent].reshape(-1, 3, 3)
        self._add("jf", w, -np.einsum("kji,kj->ki", rp, f))
        self._add("jt", w, -np.einsum("kji,kj->ki", rp, tq))
        # CoM specific forces (a - g) of every tree body, world frame.
        b = self.tree
        rc = d.xipos[b] - c
        om = d.cvel[b, :3]
        al = d.cacc[b, :3]
        vel = d.cvel[b, 3:] + _cross(om, rc)
        spec = d.cacc[b, 3:] + _cross(al, rc) + _cross(om, vel)
        self._add("spec", w, spec)
        rb = d.xmat[self.beam].reshape(3, 3)
        ib = np.searchsorted(b, self.beam)
        self._add("beam_alpha", w, rb.T @ al[ib])
        self._add("beam_acc", w, rb.T @ (spec[ib] + GRAVITY))
        self._add("beam_omega", w, rb.T @ om[ib])
        # Euler terms I alpha + w x I w (world inertia R I R^T) for the beam and rotating part.
        sel = np.searchsorted(b, self.rot)
        eul = self._euler(d, b, om, al)
        self._add("beam_euler", w, rb.T @ eul[ib])
        ms = self.rot_mass
        mtot = ms.sum()
        crot = (ms[:, None] * d.xipos[self.rot]).sum(0) / mtot
        arot = (ms[:, None] * spec[sel]).sum(0) / mtot
        # d/dt H about the moving CoM: own Euler terms plus the parts' relative motion.
        rr = d.xipos[self.rot] - crot
        hrot = eul[sel].sum(0) + (ms[:, None] * _cross(rr, spec[sel] - arot)).sum(0)
        self._add("rot_acc", w, rb.T @ arot)
        self._add("rot_euler", w, rb.T @ hrot)
        self._add("rot_lever", w, rb.T @ (crot - d.site_xpos[self.pivot_site]))
        self._add("applied_beam", w, d.xfrc_applied[self.beam].copy())
        for k, sid in self.pmp_sites.items():
            p = d.site_xpos[sid] - c
            g = self.rot[0]
            gi = sel[0]
            vp = d.cvel[g, 3:] + _cross(om[gi], p)
            ap = d.cacc[g, 3:] + _cross(al[gi], p) + _cross(om[gi], vp)
            self._add(f"pmp{k}", w, d.site_xmat[sid].reshape(3, 3).T @ ap)
        self._add("theta", w, float(d.qpos[self.q_rear]))

    def _euler(self, d, b, om, al):
        r = d.ximat[b].reshape(-1, 3, 3)
        inertia = self.m.body_inertia[b]
        wl = np.einsum("kji,kj->ki", r, om)
        alp = np.einsum("kji,kj->ki", r, al)
        local = inertia * alp + _cross(wl, inertia * wl)
        return np.einsum("kij,kj->ki", r, local)

    def finish(self, t: float, follower_forces: np.ndarray) -> StepLoads:
        a = self._acc
        spec = a["spec"]
        com_acc = {n: spec[i] + GRAVITY for i, n in enumerate(self.tree_names)}
        return StepLoads(
            t=t, follower_forces=follower_forces.copy(),
            joint_force={n: a["jf"][i].copy() for i, n in enumerate(self.names)},
            joint_torque={n: a["jt"][i].copy() for i, n in enumerate(self.names)},
            com_acc=com_acc, com_acc_beam=a["beam_acc"],
            beam_alpha=a["beam_alpha"], beam_omega=a["beam_omega"], rot_com_acc=a["rot_acc"],
            rot_lever=a["rot_lever"], rot_euler=a["rot_euler"], beam_euler=a["beam_euler"],
            applied_beam=a["applied_beam"],
            pmp={k: a[f"pmp{k}"] for k in self.pmp_sites}, theta_rear=float(a["theta"]))


def wheel_normals(follower_forces: np.ndarray, names: list, sides: np.ndarray) -> dict:
    """Wheel normal forces >= 0 from the follower reactions (thesis eq. J.3-J.5).

    Up component > 0: the running wheel of that station carries it; < 0: its upstop wheel.
    Lateral component (along the rail's left normal) pushing the bogie away from its own rail
    side loads that bogie's guide wheel (outside the rail); otherwise the guide wheel of the
    same station on the opposite bogie of the axle (eq. J.4-J.5).
    """
    out = {}
    opposite = {"fl": "fr", "fr": "fl", "rl": "rr", "rr": "rl"}
    for k, name in enumerate(names):
        _, bogie, i = name.split("_")
        lat, up = follower_forces[k]
        out[f"running_{bogie}_{i}"] = max(up, 0.0)
        out[f"upstop_{bogie}_{i}"] = max(-up, 0.0)
        push = sides[k] * lat
        out.setdefault(f"guide_{bogie}_{i}", 0.0)
        out.setdefault(f"guide_{opposite[bogie]}_{i}", 0.0)
        if push > 0:
            out[f"guide_{bogie}_{i}"] += push
        else:
            out[f"guide_{opposite[bogie]}_{i}"] += -push
    return out
