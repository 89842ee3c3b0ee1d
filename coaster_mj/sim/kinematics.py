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
    follower_world: np.ndarray           # (8, 3) the same reactions as world vectors (stage rows)
    joint_force: dict                    # joint -> (3,) child ON parent at the centre, parent frame
    joint_torque: dict
    com_acc: dict                        # body -> (3,) kinematic CoM acceleration, world
    com_alpha: dict                      # body -> (3,) angular acceleration, world
    com_acc_beam: np.ndarray             # beam CoM kinematic acceleration, beam frame
    beam_spec_acc: np.ndarray            # beam CoM specific force a - g, beam frame
    beam_alpha: np.ndarray               # beam angular acceleration, beam frame
    beam_omega: np.ndarray               # beam angular velocity, beam frame
    rot_com_acc: np.ndarray              # rotating-part CoM specific force a - g, beam frame
    rot_lever: np.ndarray                # rotating-part CoM minus pivot centre, beam frame
    rot_euler: np.ndarray                # d/dt of the rotating part's spin-free angular momentum
    #                                      about its CoM (sum I alpha + w x I w), beam frame
    beam_euler: np.ndarray               # I alpha + w x I w of the beam about its CoM, beam frame
    applied_beam: np.ndarray             # (6,) applied force, torque on the beam (beam frame, about its CoM)
    pmp: dict                            # seat -> (3,) specific force a - g, passenger frame
    theta_rear: float


from coaster_mj.vehicle.rails import cross as _cross  # noqa: E402


class LoadExtractor:
    """Collects the raw stage arrays of one step; ``finish`` does the maths once for all four.

    Per stage only plain copies of mjData arrays (cheap); the geometry (moving wrenches to
    joint centres, CoM and PMP accelerations, frame rotations) is vectorised over the stage
    axis and then averaged with the RK4 weights.
    """

    def __init__(self, model: mujoco.MjModel, index, vehicle):
        self.m = model
        self.index = index
        ob = mujoco.mjtObj.mjOBJ_BODY
        self.beam = index.body["beam"]
        self.tree = np.array([i for i in range(1, model.nbody) if model.body_rootid[i] == self.beam])
        self.tree_names = [mujoco.mj_id2name(model, ob, int(i)) for i in self.tree]
        self.joints = [j for j in vehicle.joints.values() if j.type != "free"]
        self.names = [j.name for j in self.joints]
        self.j_child = np.array([index.body[j.child] for j in self.joints])
        self.j_parent = np.array([index.body[j.parent] for j in self.joints])
        self.rot = np.array([index.body["gondola"]] +
                            [mujoco.mj_name2id(model, ob, f"passenger{k}") for k in index.passengers])
        self.rot_mass = model.body_mass[self.rot]
        self.seats = list(index.passengers)
        self.sites = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "joint_pivot")] +
                              [index.pmp_site[k] for k in self.seats])
        self.q_rear = index.joint_qpos["rear"]
        self._ib = int(np.searchsorted(self.tree, self.beam))
        self._sel = np.searchsorted(self.tree, self.rot)
        self._mrot = float(self.rot_mass.sum())
        nb, ns = model.nbody, len(self.sites)
        self.buf = {k: np.zeros((4,) + shp) for k, shp in {
            "cacc": (nb, 6), "cfrc": (nb, 6), "cvel": (nb, 6), "xipos": (nb, 3), "xpos": (nb, 3),
            "xmat": (nb, 9), "ximat": (nb, 9), "com": (3,), "sx": (ns, 3), "smat": (ns, 9),
            "theta": (), "xfrc": (6,), "fp": (8, 3), "anc": (16, 3), "efc": (16,)}.items()}
        self.followers = index.follower_site
        self.i = 0

    def begin(self) -> None:
        self.i = 0

    def stage(self, d: mujoco.MjData, w: float) -> None:
        mujoco.mj_rnePostConstraint(self.m, d)
        b, i = self.buf, self.i
        b["cacc"][i] = d.cacc
        b["cfrc"][i] = d.cfrc_int
        b["cvel"][i] = d.cvel
        b["xipos"][i] = d.xipos
        b["xpos"][i] = d.xpos
        b["xmat"][i] = d.xmat
        b["ximat"][i] = d.ximat
        b["com"][i] = d.subtree_com[self.beam]
        b["sx"][i] = d.site_xpos[self.sites]
        b["smat"][i] = d.site_xmat[self.sites]
        b["theta"][i] = d.qpos[self.q_rear]
        b["fp"][i] = d.site_xpos[self.followers]
        b["efc"][i] = d.efc_force[:16]
        if i == 0:     # constant over the step: applied forces (zero-order hold), anchors
            b["xfrc"][:] = d.xfrc_applied[self.beam]
            b["anc"][:] = d.mocap_pos[:16]
        self.i += 1

    def finish(self, t: float, follower_forces: np.ndarray) -> StepLoads:
        b = self.buf
        c = b["com"][:, None, :]                                     # (4, 1, 3)
        rb = b["xmat"][:, self.beam].reshape(4, 3, 3)                # beam rotation per stage
        # Joint reactions: child ON parent at the joint centre (= child origin), parent frame.
        jc, tr, nj, nt = self.j_child, self.tree, len(self.j_child), len(self.tree)
        g, ib, sel = self.rot[0], self._ib, self._sel
        f = b["cfrc"][:, jc, 3:]
        rc = b["xipos"][:, tr] - c
        om, al = b["cvel"][:, tr, :3], b["cacc"][:, tr, :3]
        ri = b["ximat"][:, tr].reshape(4, -1, 3, 3)
        inertia = self.m.body_inertia[tr]
        wa = np.matmul(np.stack([om, al], axis=2), ri)                          # local w, alpha
        iw = inertia * wa[:, :, 0]
        p = b["sx"][:, 1:] - c
        npm = p.shape[1]
        og = np.broadcast_to(om[:, sel[0]][:, None], p.shape)
        # Round 1 of cross products, one call (moment transfer to the joint centres, w x r,
        # alpha x r, the Euler term w x I w, and the PMP lever arms).
        x1 = _cross(np.concatenate([c - b["xpos"][:, jc], om, al, wa[:, :, 0], og,
                                    np.broadcast_to(al[:, sel[0]][:, None], p.shape)], axis=1),
                    np.concatenate([f, rc, rc, iw, p, p], axis=1))
        k = np.cumsum([0, nj, nt, nt, nt, npm, npm])
        tq = b["cfrc"][:, jc, :3] + x1[:, k[0]:k[1]]
        rp = b["xmat"][:, self.j_parent].reshape(4, -1, 3, 3)
        jft = -np.matmul(np.stack([f, tq], axis=2), rp)         # R^T v per joint: (4, nj, 2, 3)
        # Specific force a - g at every tree CoM (world): cacc is the spatial acceleration
        # (gravity offset included) about the tree CoM; add w x v for the classical one.
        vel = b["cvel"][:, tr, 3:] + x1[:, k[1]:k[2]]
        vp = b["cvel"][:, g, None, 3:] + x1[:, k[4]:k[5]]
        x2 = _cross(np.concatenate([om, og], axis=1), np.concatenate([vel, vp], axis=1))
        spec = b["cacc"][:, tr, 3:] + x1[:, k[2]:k[3]] + x2[:, :nt]               # (4, nt, 3)
        ap = b["cacc"][:, g, None, 3:] + x1[:, k[5]:k[6]] + x2[:, nt:]
        # Euler terms I alpha + w x I w per body (world), from the body inertia frames.
        eul = np.matmul(ri, (inertia * wa[:, :, 1] + x1[:, k[3]:k[4]])[..., None])[..., 0]
        ms = self.rot_mass[:, None]
        crot = (ms * b["xipos"][:, self.rot]).sum(1) / self._mrot               # (4, 3)
        arot = (ms * spec[:, sel]).sum(1) / self._mrot
        rr = b["xipos"][:, self.rot] - crot[:, None]
        hrot = eul[:, sel].sum(1) + (ms * _cross(rr, spec[:, sel] - arot[:, None])).sum(1)
        # PMP specific forces, passenger frame (sites on the gondola: gondola angular motion).
        pmp = np.matmul(ap[:, :, None, :], b["smat"][:, 1:].reshape(4, -1, 3, 3))[:, :, 0]
        # Everything reported in the beam frame: one rotation for all of it.
        xf = b["xfrc"]
        world = np.stack([spec[:, ib] + GRAVITY, spec[:, ib], al[:, ib], om[:, ib], arot,
                          crot - b["sx"][:, 0], hrot, eul[:, ib], xf[:, :3], xf[:, 3:]], axis=1)
        beam = np.matmul(world, rb)                                             # (4, 10, 3)
        # Row force f acts on the follower along d(length)/dp = (p - anchor) / length.
        dvec = b["fp"][:, :, None, :] - b["anc"].reshape(4, 8, 2, 3)
        dvec /= np.sqrt((dvec * dvec).sum(-1))[..., None]
        fworld = np.matmul(b["efc"].reshape(4, 8, 1, 2), dvec)[:, :, 0]
        # One RK4-weighted average over the stages for every reported quantity.
        parts = (jft, spec, al, pmp, beam, fworld, b["theta"][:, None])
        flat = _RK4_W @ np.concatenate([x.reshape(4, -1) for x in parts], axis=1)
        out, k = [], 0
        for x in parts:
            n = x[0].size
            out.append(flat[k:k + n].reshape(x.shape[1:]))
            k += n
        jft, spec_a, al_a, pmp_a, beam_a, fworld_a, theta = out
        return StepLoads(
            t=t, follower_forces=follower_forces.copy(), follower_world=fworld_a,
            joint_force=dict(zip(self.names, jft[:, 0], strict=True)),
            joint_torque=dict(zip(self.names, jft[:, 1], strict=True)),
            com_acc=dict(zip(self.tree_names, spec_a + GRAVITY, strict=True)),
            com_alpha=dict(zip(self.tree_names, al_a, strict=True)),
            com_acc_beam=beam_a[0], beam_spec_acc=beam_a[1], beam_alpha=beam_a[2], beam_omega=beam_a[3],
            rot_com_acc=beam_a[4], rot_lever=beam_a[5], rot_euler=beam_a[6], beam_euler=beam_a[7],
            applied_beam=np.concatenate([beam_a[8], beam_a[9]]),
            pmp=dict(zip(self.seats, pmp_a, strict=True)), theta_rear=float(theta[0]))


_RK4_W = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0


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
