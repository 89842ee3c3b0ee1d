"""Loads out of the solver: joint reactions, CoM and PMP accelerations (thesis §2.7, §2.8, App. J).

Per RK4 stage ``mj_rnePostConstraint`` gives ``cacc`` (a - g) and ``cfrc_int`` about the tree's
CoM; they are moved to the joint centres and CoM points, rotated into the downstream frames
(docs/interfaces.md) and averaged with the RK4 weights, so Newton-Euler holds for the averages.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from coaster_mj.constants import GRAVITY_WORLD
from coaster_mj.jit import copy_into, njit

GRAVITY = np.array(GRAVITY_WORLD)


class LoadArrays(NamedTuple):
    """What :func:`accumulate_stage` reads: views into one mjData and the model's indices, built
    once by :meth:`LoadExtractor.bind` (a NamedTuple: numba passes it as one struct)."""

    cacc: np.ndarray
    cfrc: np.ndarray            # cfrc_int
    cvel: np.ndarray
    xipos: np.ndarray
    xpos: np.ndarray
    xmat: np.ndarray
    ximat: np.ndarray
    subtree_com: np.ndarray
    site_xpos: np.ndarray
    site_xmat: np.ndarray
    qpos: np.ndarray
    mocap: np.ndarray           # mocap_pos: the rail anchors
    xfrc: np.ndarray            # xfrc_applied
    beam: int
    tree: np.ndarray            # bodies of the car's tree
    jc: np.ndarray              # joint child bodies
    jp: np.ndarray              # joint parent bodies
    rot: np.ndarray             # rotating part: gondola, passengers
    rot_mass: np.ndarray
    sel: np.ndarray             # tree index of the rotating bodies
    ib: int                     # tree index of the beam
    sites: np.ndarray           # joint_pivot site, then the PMP sites
    followers: np.ndarray       # follower sites
    q_rear: int
    inertia: np.ndarray         # body_inertia of the tree
    gravity: np.ndarray
    row0: int                   # the car's first rail row and anchor (16 per car in a train)
    cpl: np.ndarray             # (2, 3) front, rear drawbar: own site, other car's site, efc row (-1: none)


class LoadOut(NamedTuple):
    """One step's load blocks (views into its flat array, LoadExtractor.layout order)."""

    joint: np.ndarray
    spec_acc: np.ndarray
    alpha: np.ndarray
    pmp: np.ndarray
    beam: np.ndarray
    follower_world: np.ndarray
    theta: np.ndarray
    coupling: np.ndarray        # (2, 3) drawbar force on the beam at its front / rear coupling point, beam frame


class StepLoads:
    """RK4-averaged loads of one step (start time ``t``) over its flat array (LoadExtractor's
    ``layout``), fields made on first access (docs/interfaces.md, "StepLoads")."""

    _BEAM = ("com_acc_beam", "beam_spec_acc", "beam_alpha", "beam_omega", "rot_com_acc", "rot_lever",
             "rot_euler", "beam_euler")

    def __init__(self, t: float, follower_forces: np.ndarray, flat: np.ndarray, ext: LoadExtractor):
        self.t = t
        self.follower_forces = follower_forces
        self.flat = flat
        self._ext = ext
        self._cache = {}

    def block(self, name: str) -> np.ndarray:
        """One block of ``flat`` (names of LoadExtractor.layout) in its shape (a view)."""
        sl, shape = self._ext.layout[name]
        return self.flat[sl].reshape(shape)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        cache = self.__dict__["_cache"]
        if name not in cache:
            cache[name] = self._field(name)
        return cache[name]

    def _field(self, name):
        ext = self._ext
        if name == "follower_world":
            return self.block("follower_world")
        if name in ("joint_force", "joint_torque"):
            j = self.block("joint")
            return dict(zip(ext.names, j[:, 0 if name == "joint_force" else 1], strict=True))
        if name == "com_acc":
            return dict(zip(ext.tree_names, self.block("spec_acc") + GRAVITY, strict=True))
        if name == "com_alpha":
            return dict(zip(ext.tree_names, self.block("alpha"), strict=True))
        if name in self._BEAM:
            return self.block("beam")[self._BEAM.index(name)]
        if name == "applied_beam":
            return self.block("beam")[8:10].reshape(6).copy()
        if name == "pmp":
            return dict(zip(ext.seats, self.block("pmp"), strict=True))
        if name == "theta_rear":
            return float(self.block("theta")[0])
        if name == "coupling_force":     # {end: (3,)} of the ends the car has (a train)
            c = self.block("coupling")
            return {e: c[a].copy() for a, e in enumerate(("front", "rear")) if ext.cpl[a, 0] >= 0}
        raise AttributeError(name)


class LoadExtractor:
    """Accumulates the loads of one step over its four RK4 stages (:func:`accumulate_stage`,
    after each stage's ``mj_rnePostConstraint``, with its RK4 weight) into ``out``; ``finish``
    hands them out as a :class:`StepLoads`."""

    def __init__(self, model: mujoco.MjModel, index, vehicle, row0: int = 0, couplings=None):
        self.m = model
        self.index = index
        self.row0 = int(row0)
        self.cpl = np.full((2, 3), -1, dtype=np.int64) if couplings is None else np.asarray(couplings, np.int64)
        ob = mujoco.mjtObj.mjOBJ_BODY
        self.beam = index.body["beam"]
        self.tree = np.array([i for i in range(1, model.nbody) if model.body_rootid[i] == self.beam])
        cut = len(index.prefix)          # a train car's bodies by their own names
        self.tree_names = [mujoco.mj_id2name(model, ob, int(i))[cut:] for i in self.tree]
        self.joints = [j for j in vehicle.joints.values() if j.type != "free"]
        self.names = [j.name for j in self.joints]
        self.j_child = np.array([index.body[j.child] for j in self.joints])
        self.j_parent = np.array([index.body[j.parent] for j in self.joints])
        self.rot = np.array([index.body["gondola"]] +
                            [mujoco.mj_name2id(model, ob, f"{index.prefix}passenger{k}") for k in index.passengers])
        self.rot_mass = model.body_mass[self.rot].copy()
        self.seats = list(index.passengers)
        self.sites = np.array([index.site(model, "joint_pivot")] +
                              [index.pmp_site[k] for k in self.seats])
        self.q_rear = int(index.joint_qpos["rear"])
        self._sel = np.searchsorted(self.tree, self.rot)          # tree index of the rotating bodies
        self._ib = int(np.searchsorted(self.tree, self.beam))
        self.inertia = model.body_inertia[self.tree].copy()
        self.followers = np.asarray(index.follower_site)
        nj, nt, npm = len(self.j_child), len(self.tree), len(self.sites) - 1
        self._shapes = ((nj, 2, 3), (nt, 3), (nt, 3), (npm, 3), (10, 3), (8, 3), (1,), (2, 3))
        self._sizes = [int(np.prod(s)) for s in self._shapes]
        self._size = sum(self._sizes)
        # block name -> (slice of the flat array, shape), in the kernel's output order
        names = ("joint", "spec_acc", "alpha", "pmp", "beam", "follower_world", "theta", "coupling")
        ends = np.cumsum([0, *self._sizes])
        self.layout = {n: (slice(int(ends[i]), int(ends[i + 1])), shp)
                       for i, (n, shp) in enumerate(zip(names, self._shapes, strict=True))}

    def bind(self, d: mujoco.MjData) -> None:
        """The kernel's fixed arguments: views into d (fixed for its lifetime) and the indices."""
        self.args = LoadArrays(d.cacc, d.cfrc_int, d.cvel, d.xipos, d.xpos, d.xmat, d.ximat, d.subtree_com,
                               d.site_xpos, d.site_xmat, d.qpos, d.mocap_pos, d.xfrc_applied, self.beam, self.tree,
                               self.j_child, self.j_parent, self.rot, self.rot_mass, self._sel, self._ib, self.sites,
                               self.followers, self.q_rear, self.inertia, GRAVITY, self.row0, self.cpl)
        self.begin()

    def begin(self) -> None:
        """Fresh arrays for a step (a StepLoads handed out keeps its own)."""
        self.flat = np.empty(self._size)
        self.out = LoadOut(*(self.flat[sl].reshape(shp) for sl, shp in self.layout.values()))

    def finish(self, t: float, follower_forces: np.ndarray) -> StepLoads:
        """The loads of the step just done (start time t), copies of this step's arrays."""
        return StepLoads(t, follower_forces.copy(), self.flat.copy(), self)


@njit
def _cross_add(a0, a1, a2, b0, b1, b2, out, scale):
    """out += scale * (a x b)."""
    out[0] += scale * (a1 * b2 - a2 * b1)
    out[1] += scale * (a2 * b0 - a0 * b2)
    out[2] += scale * (a0 * b1 - a1 * b0)


@njit
def _rot_t_add(R, v, out, scale):
    """out += scale * R^T v, R a row-major 3x3 of 9 values (MuJoCo's xmat)."""
    for a in range(3):
        out[a] += scale * (R[a] * v[0] + R[3 + a] * v[1] + R[6 + a] * v[2])


@njit
def accumulate_stage(w, first, efc, la, lo):
    """Loads of one RK4 stage added with weight w into ``lo`` (:class:`LoadOut`; ``first``: the
    outputs start from zero), from the rail rows' forces ``efc`` and ``la`` (:class:`LoadArrays`).

    MuJoCo's ``cacc`` and ``cfrc_int`` are spatial (rotation first) about the subtree CoM c of
    the root; ``cacc`` carries the gravity offset, so its linear part is a specific force.
    - joint j (child ON parent at the child origin, parent frame): f = -cfrc[3:],
      torque -(cfrc[:3] + (c - x_j) x cfrc[3:]) moved from c to the joint centre;
    - CoM specific force a - g: cacc[3:] + alpha x r + w x (v_c + w x r), r = x_com - c
      (the spatial acceleration plus w x v for the classical one);
    - Euler term I alpha + w x I w per body (world), from the inertia frame;
    - the rotating part (gondola + passengers): CoM, mean specific force and d/dt of its
      angular momentum about its CoM (Fig. 2.18, eq. 2.11 checks);
    - PMP specific force in the seat frame (site on the gondola);
    - follower reactions as world vectors: row force along (p - anchor) / |p - anchor|.
    """
    cacc, cfrc, cvel, xipos, xpos, xmat, ximat = la.cacc, la.cfrc, la.cvel, la.xipos, la.xpos, la.xmat, la.ximat
    subtree_com, site_xpos, site_xmat, qpos, mocap, xfrc = (la.subtree_com, la.site_xpos, la.site_xmat, la.qpos,
                                                            la.mocap, la.xfrc)
    beam, tree, jc, jp, rot, rot_mass, sel, ib = la.beam, la.tree, la.jc, la.jp, la.rot, la.rot_mass, la.sel, la.ib
    sites, followers, q_rear, inertia, gravity, row0 = (la.sites, la.followers, la.q_rear, la.inertia, la.gravity,
                                                        la.row0)
    out_j, out_spec, out_al, out_pmp, out_beam, out_fw, out_theta, out_cpl = lo
    if first:
        out_j.fill(0.0)
        out_spec.fill(0.0)
        out_al.fill(0.0)
        out_pmp.fill(0.0)
        out_beam.fill(0.0)
        out_fw.fill(0.0)
        out_theta.fill(0.0)
        out_cpl.fill(0.0)
    c = subtree_com[beam]
    v = np.empty(3)
    for j in range(len(jc)):
        b = jc[j]
        f = cfrc[b, 3:6]
        copy_into(v, cfrc[b, 0:3])
        _cross_add(c[0] - xpos[b, 0], c[1] - xpos[b, 1], c[2] - xpos[b, 2], f[0], f[1], f[2], v, 1.0)
        _rot_t_add(xmat[jp[j]], f, out_j[j, 0], -w)
        _rot_t_add(xmat[jp[j]], v, out_j[j, 1], -w)
    nt = len(tree)
    spec = np.zeros((nt, 3))
    eul = np.zeros((nt, 3))
    om_l = np.zeros(3)
    al_l = np.zeros(3)
    vel = np.empty(3)
    iw = np.empty(3)
    t3 = np.empty(3)
    for i in range(nt):
        b = tree[i]
        om, al, RI = cvel[b, 0:3], cacc[b, 0:3], ximat[b]
        r0, r1, r2 = xipos[b, 0] - c[0], xipos[b, 1] - c[1], xipos[b, 2] - c[2]
        copy_into(vel, cvel[b, 3:6])
        _cross_add(om[0], om[1], om[2], r0, r1, r2, vel, 1.0)
        copy_into(spec[i], cacc[b, 3:6])
        _cross_add(al[0], al[1], al[2], r0, r1, r2, spec[i], 1.0)
        _cross_add(om[0], om[1], om[2], vel[0], vel[1], vel[2], spec[i], 1.0)
        om_l.fill(0.0)
        al_l.fill(0.0)
        _rot_t_add(RI, om, om_l, 1.0)
        _rot_t_add(RI, al, al_l, 1.0)
        for a in range(3):
            iw[a] = inertia[i, a] * om_l[a]
            t3[a] = inertia[i, a] * al_l[a]
        _cross_add(om_l[0], om_l[1], om_l[2], iw[0], iw[1], iw[2], t3, 1.0)
        for a in range(3):          # eul = RI t3
            eul[i, a] = RI[3 * a] * t3[0] + RI[3 * a + 1] * t3[1] + RI[3 * a + 2] * t3[2]
            out_spec[i, a] += w * spec[i, a]
            out_al[i, a] += w * al[a]
    # PMP specific forces: points on the gondola g
    g = rot[0]
    og, ag = cvel[g, 0:3], cacc[g, 0:3]
    for k in range(1, len(sites)):
        sx = site_xpos[sites[k]]
        p0, p1, p2 = sx[0] - c[0], sx[1] - c[1], sx[2] - c[2]
        copy_into(vel, cvel[g, 3:6])
        _cross_add(og[0], og[1], og[2], p0, p1, p2, vel, 1.0)
        copy_into(t3, cacc[g, 3:6])
        _cross_add(ag[0], ag[1], ag[2], p0, p1, p2, t3, 1.0)
        _cross_add(og[0], og[1], og[2], vel[0], vel[1], vel[2], t3, 1.0)
        _rot_t_add(site_xmat[sites[k]], t3, out_pmp[k - 1], w)
    # rotating part: CoM, mean specific force, angular momentum rate about its CoM
    mrot = 0.0
    crot = np.zeros(3)
    arot = np.zeros(3)
    for q in range(len(rot)):
        mrot += rot_mass[q]
        for a in range(3):
            crot[a] += rot_mass[q] * xipos[rot[q], a]
            arot[a] += rot_mass[q] * spec[sel[q], a]
    for a in range(3):
        crot[a] /= mrot
        arot[a] /= mrot
    hrot = np.zeros(3)
    for q in range(len(rot)):
        i = sel[q]
        for a in range(3):
            hrot[a] += eul[i, a]
        _cross_add(xipos[rot[q], 0] - crot[0], xipos[rot[q], 1] - crot[1], xipos[rot[q], 2] - crot[2],
                   spec[i, 0] - arot[0], spec[i, 1] - arot[1], spec[i, 2] - arot[2], hrot, rot_mass[q])
    # everything reported in the beam frame
    rb = xmat[beam]
    for a in range(3):
        t3[a] = spec[ib, a] + gravity[a]
        vel[a] = crot[a] - site_xpos[sites[0], a]
    _rot_t_add(rb, t3, out_beam[0], w)
    _rot_t_add(rb, spec[ib], out_beam[1], w)
    _rot_t_add(rb, cacc[beam, 0:3], out_beam[2], w)
    _rot_t_add(rb, cvel[beam, 0:3], out_beam[3], w)
    _rot_t_add(rb, arot, out_beam[4], w)
    _rot_t_add(rb, vel, out_beam[5], w)
    _rot_t_add(rb, hrot, out_beam[6], w)
    _rot_t_add(rb, eul[ib], out_beam[7], w)
    _rot_t_add(rb, xfrc[beam, 0:3], out_beam[8], w)
    _rot_t_add(rb, xfrc[beam, 3:6], out_beam[9], w)
    # follower reactions (world): row force f on the follower along (p - anchor) / length
    for k in range(len(followers)):
        fp = site_xpos[followers[k]]
        for r in range(2):
            row = row0 + 2 * k + r
            d0, d1, d2 = fp[0] - mocap[row, 0], fp[1] - mocap[row, 1], fp[2] - mocap[row, 2]
            s = w * efc[row] / np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            out_fw[k, 0] += s * d0
            out_fw[k, 1] += s * d1
            out_fw[k, 2] += s * d2
    out_theta[0] += w * qpos[q_rear]
    # drawbars (a train): the row holds |p_own - p_other|; its force f acts on this end along
    # the gradient u = (p_own - p_other) / length: F = f u (f < 0: the drawbar pulls, in tension)
    cpl = la.cpl
    for a in range(2):
        if cpl[a, 0] < 0:
            continue
        p, q = site_xpos[cpl[a, 0]], site_xpos[cpl[a, 1]]
        d0, d1, d2 = p[0] - q[0], p[1] - q[1], p[2] - q[2]
        s = w * efc[cpl[a, 2]] / np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        for b in range(3):     # R^T F: beam frame
            out_cpl[a, b] += s * (rb[b] * d0 + rb[3 + b] * d1 + rb[6 + b] * d2)
