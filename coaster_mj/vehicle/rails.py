"""Point-on-curve constraints realised in MuJoCo (thesis §2.3, SPEC §11): rail geometry,
anchor re-placement and assembly of the car on the rails.

Each follower point k (two per bogie) is held on its rail heartline by two rows: tendon
follower -> anchor site placed at ``r(s_k) + L n`` for the rail's left and up normals n at the
follower's projection s_k, with a tendon equality holding the length at L. Re-placing the
anchors before every step keeps the rows exactly on the rail normals (first order in the
follower's offset); the reaction of a row is the normal force in the rail frame.

Re-anchoring is the per-step Python cost, so the rails are evaluated here from per-segment
cubic coefficients (one gather + one matmul for all 8 followers) rebuilt once from the track's
public API: the track's splines are cubic in the heartline s on uniform knots (track layer,
§2.3.2), so four samples per segment reproduce them exactly.
"""

from __future__ import annotations

import mujoco
import numpy as np

from coaster_mj.errors import CoasterError

# Cubic on t in [0, h]: values at t = 0, h/3, 2h/3, h -> coefficients of [1, t, t^2, t^3].
_FRACS = np.array([0.0, 1 / 3, 2 / 3, 1.0])


def _segment_coeffs(f, s0: np.ndarray, h: float) -> np.ndarray:
    """(m, 4, 3) coefficients of a curve f(s) sampled at four points per segment."""
    t = _FRACS * h
    vand_inv = np.linalg.inv(t[:, None] ** np.arange(4)[None, :])
    s = (s0[:, None] + t[None, :]).reshape(-1)
    vals = f(s).reshape(len(s0), 4, 3)
    return np.einsum("ij,mjk->mik", vand_inv, vals)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis as two matmuls (np.cross: ~17 us on (8, 3), fancy
    indexing ~8 us, this ~4; measured on this machine)."""
    m = (a @ _EPS).reshape(a.shape[:-1] + (3, 3))
    return (m @ b[..., None])[..., 0]


# _EPS[j, 3 i + k] = Levi-Civita e_ijk, so (a @ _EPS) is the matrix of a x (.)
_EPS = np.zeros((3, 9))
for _i, _j, _k, _s in ((0, 1, 2, 1), (1, 2, 0, 1), (2, 0, 1, 1), (0, 2, 1, -1), (2, 1, 0, -1), (1, 0, 2, -1)):
    _EPS[_j, 3 * _i + _k] = _s


class RailSet:
    """Fast evaluation of the left/right rails for many points (the per-step hot path).

    ``rail`` index 0 = left rail, 1 = right rail; parameter: heartline arc length s. One table
    holds per segment the cubics (in the local t = s - s_j) of: r, r', r'' (exact: the rails are
    cubic in s), and of the rail frame's left and up normals and the curvature components
    along them (fitted at four points per segment from the exact values; smooth, so the fit
    error is far below the micrometre). One gather and one matmul then give everything.
    """

    def __init__(self, track):
        self.length = float(track.length)
        self.closed = bool(track.closed)
        self.h = float(track.ds)
        m = int(round(self.length / self.h))
        self.m = m
        s0 = np.arange(m) * self.h
        tabs = []
        for rail in (track.left_rail, track.right_rail):
            pos = _segment_coeffs(rail.position, s0, self.h)                       # (m, 4, 3)
            d1 = np.zeros_like(pos)
            d1[:, :3] = pos[:, 1:] * np.array([1.0, 2.0, 3.0])[:, None]
            d2 = np.zeros_like(pos)
            d2[:, :2] = d1[:, 1:3] * np.array([1.0, 2.0])[:, None]
            frame = _segment_coeffs_n(lambda s, rail=rail, pos=pos: _frame_and_kappa(rail, pos, s, self.h),
                                      s0, self.h, 8)
            tabs.append(np.concatenate([pos, d1, d2, frame], axis=-1))                  # (m, 4, 17)
        self._c = np.stack(tabs)
        self._inv_h = 1.0 / self.h
        self._pow = np.arange(4.0)

    def wrap(self, s: np.ndarray) -> np.ndarray:
        if self.closed:
            return np.mod(s, self.length)
        return np.clip(s, 0.0, self.length * (1 - 1e-12))

    def eval(self, rail: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(n, 17) columns r 0:3, r' 3:6, r'' 6:9, left 9:12, up 12:15, kappa [left, up] 15:17."""
        k = np.minimum((s * self._inv_h).astype(np.intp), self.m - 1)
        tp = (s - k * self.h)[:, None] ** self._pow
        return np.matmul(tp[:, None, :], self._c[rail, k])[:, 0]

    def project(self, rail: np.ndarray, p: np.ndarray, s: np.ndarray):
        """One Newton step of the closest-point condition from the warm start s.

        Returns (s, r, left, up, kappa) at the corrected s: point, the rail frame's two unit
        normals and the curvature components (n, 2) along them [1/m]. The normals are taken
        at the warm start (a warm start within 1e-4 m turns them by < 1e-5 rad), made exactly
        orthonormal to the tangent.
        """
        e = self.eval(rail, s)
        r, r1 = e[:, 0:3], e[:, 3:6]
        g = np.einsum("ij,ij->i", r1, r1)[:, None]
        ds = np.einsum("ij,ij->i", p - r, r1)[:, None] / g
        s = self.wrap(s + ds[:, 0])
        r = r + ds * r1
        # Exact orthonormal normals (Gram-Schmidt on the fitted left, up = t x left): with the
        # anchors up to 1e5 m away a normal 1e-6 off unit length moves an anchor by 0.1 m,
        # which shows up as a spurious row violation (measured on the spinner crest).
        t = r1 / np.sqrt(g)
        lf = e[:, 9:12]
        left = lf - np.einsum("ij,ij->i", lf, t)[:, None] * t
        left /= np.sqrt(np.einsum("ij,ij->i", left, left))[:, None]
        return s, r, left, cross(t, left), e[:, 15:17]


def _segment_coeffs_n(f, s0: np.ndarray, h: float, ncol: int) -> np.ndarray:
    t = _FRACS * h
    vand_inv = np.linalg.inv(t[:, None] ** np.arange(4)[None, :])
    s = (s0[:, None] + t[None, :]).reshape(-1)
    vals = f(s).reshape(len(s0), 4, ncol)
    return np.einsum("ij,mjk->mik", vand_inv, vals)


def _frame_and_kappa(rail, pos_coeffs, s, h):
    """Exact left, up normals (track layer's frame) and curvature components, (n, 8)."""
    fr = rail.frame(s)
    left, up = fr[..., 1], fr[..., 2]
    kvec = rail.curvature(s)
    out = np.zeros((len(s), 8))
    out[:, 0:3] = left
    out[:, 3:6] = up
    out[:, 6] = (kvec * left).sum(1)
    out[:, 7] = (kvec * up).sum(1)
    return out


class RailAnchors:
    """Re-places the 16 mocap anchors of the 8 followers (rows: [lateral, up] per follower).

    Each row's anchor sits at the rail's osculating centre for that normal, ``r + n / kappa_n``
    (signed distance clipped to +/- L_max), and the row holds the tendon length at |1/kappa_n|:
    the row surface then matches the rail to second order while the follower moves within the
    step. With straight rows (L_max everywhere) the follower leaves a curved rail by
    kappa (v dt)^2 / 2 per step and re-anchoring pumps energy in (+0.08 % in 2 s on the
    R = 20 m circle at 15 m/s, measured).
    """

    def __init__(self, model: mujoco.MjModel, index, track, anchor_distance: float):
        self.rails = RailSet(track)
        self.L = float(anchor_distance)
        self._kmin = 1.0 / self.L
        self.rail = np.where(index.follower_side > 0, 0, 1)
        self.site = index.follower_site
        ids = index.anchor_mocap
        # Anchors are created follower by follower, lateral then up: mocap ids 0..15 in order,
        # which lets one reshape write all of them.
        if not np.array_equal(ids.reshape(-1), np.arange(16)):
            raise CoasterError("model: rail anchors must be the first 16 mocap bodies in follower order")
        if not np.array_equal(index.row_eq.reshape(-1), np.arange(16)):
            raise CoasterError("model: rail rows must be the first 16 equality constraints in follower order")
        self.model = model
        self.len0 = model.tendon_length0[model.eq_obj1id[:16]].copy()
        self.s = np.zeros(len(self.site))
        self.normals = np.zeros((len(self.site), 2, 3))
        self.point = np.zeros((len(self.site), 3))
        self.sign = np.ones((len(self.site), 2))     # +1: anchor on the +n side of the rail
        self._ds = None                              # last advance of s: warm-start predictor

    def update(self, data: mujoco.MjData, iters: int = 1) -> None:
        """Project the followers (from ``data.site_xpos``) and move the anchors there."""
        p = data.site_xpos[self.site]
        s = self.s + self._ds if self._ds is not None else self.s
        for _ in range(iters):
            s, r, left, up, kappa = self.rails.project(self.rail, p, s)
        if iters == 1:
            ds = s - self.s
            if self.rails.closed:     # an increment across the lap's end is small, not ~ -length
                half = 0.5 * self.rails.length
                ds = np.mod(ds + half, 2 * half) - half
            self._ds = ds
        self.s = s
        self.point = r
        n = self.normals
        n[:, 0] = left
        n[:, 1] = up
        # Signed distance to the osculating centre, 1/kappa, or +L on a (nearly) straight rail.
        kc = np.where(np.abs(kappa) < self._kmin, self._kmin, kappa)
        dist = 1.0 / kc
        self.sign = np.sign(kc)
        data.mocap_pos[:16] = (r[:, None, :] + dist[:, :, None] * n).reshape(16, 3)
        self.model.eq_data[:16, 0] = (dist * self.sign).reshape(16) - self.len0

    def seed(self, data: mujoco.MjData, track) -> None:
        """Cold start: global projection with the track API, then local Newton refinement."""
        p = data.site_xpos[self.site]
        s = np.empty(len(p))
        for rail_i, spl in ((0, track.left_rail), (1, track.right_rail)):
            sel = self.rail == rail_i
            s[sel] = spl.project(p[sel])[0]
        self.s = s
        self._ds = None
        self.update(data, iters=4)

    def offsets(self, data: mujoco.MjData) -> np.ndarray:
        """(8, 2) follower offsets from the rail point along [left, up] normals [m]."""
        d = data.site_xpos[self.site] - self.point
        return np.einsum("kj,knj->kn", d, self.normals)


def assemble(model: mujoco.MjModel, data: mujoco.MjData, anchors: RailAnchors, track, keep_dofs,
             tol: float = 1e-10, max_iter: int = 50) -> float:
    """Move the tree coordinates (minimum-norm Gauss-Newton) until all 16 rows hold.

    ``keep_dofs``: dof addresses held fixed (e.g. the gondola spin). Starting from a pose near
    the track avoids the snap-in energy gain of a car placed off the constraints (SPEC §11).
    Returns the largest remaining row violation [m].
    """
    free = np.setdiff1d(np.arange(model.nv), np.asarray(keep_dofs, dtype=int))
    mujoco.mj_kinematics(model, data)
    anchors.seed(data, track)
    err = np.inf
    for _ in range(max_iter):
        mujoco.mj_forward(model, data)
        c = data.efc_pos[:data.nefc].copy()
        err = float(np.abs(c).max())
        if err < tol:
            break
        jac = data.efc_J[:data.nefc * model.nv].reshape(data.nefc, model.nv)[:, free]
        dq = np.zeros(model.nv)
        dq[free] = -np.linalg.lstsq(jac, c, rcond=None)[0]
        mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
        mujoco.mj_kinematics(model, data)
        anchors.update(data, iters=3)
    if err > 1e-6:
        raise CoasterError(f"track: cannot place the car on the rails (row violation {err:.3g} m): "
                           "is the gauge right and the track smooth at s0?")
    return err


def consistent_velocity(model: mujoco.MjModel, data: mujoco.MjData, extra_rows: np.ndarray,
                        extra_rhs: np.ndarray) -> np.ndarray:
    """Minimum-norm qvel with all rail rows at zero rate and ``extra_rows @ qvel = extra_rhs``."""
    mujoco.mj_forward(model, data)
    jac = data.efc_J[:data.nefc * model.nv].reshape(data.nefc, model.nv)
    a = np.vstack([jac, extra_rows])
    b = np.concatenate([np.zeros(data.nefc), extra_rhs])
    return np.linalg.lstsq(a, b, rcond=None)[0]


def place_car(model: mujoco.MjModel, data: mujoco.MjData, index, anchors: RailAnchors, track,
              s0: float, v0: float = 0.0, spin: float = 0.0, spin_rate: float = 0.0) -> None:
    """Assemble the car on the rails at s0 (all 16 rows hold) moving at v0 along the track.

    The beam's reference point (vehicle origin, below the pivot) starts at the heartline point
    s0 with the track frame's orientation; the tree is then corrected to the rails; the
    velocity is the minimum-norm one with zero row rates, v0 along the tangent at the
    reference point and the gondola at ``spin_rate`` relative to the beam.
    """
    mujoco.mj_resetData(model, data)
    hl = track.heartline
    frame = hl.frame(s0)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(frame).reshape(-1))
    qa = index.joint_qpos["base"]
    data.qpos[qa:qa + 3] = hl.position(s0)
    data.qpos[qa + 3:qa + 7] = quat
    data.qpos[index.joint_qpos["pivot"]] = spin
    dp = index.joint_dof["pivot"]
    assemble(model, data, anchors, track, keep_dofs=[dp])
    rows = np.zeros((2, model.nv))
    da = index.joint_dof["base"]
    rows[0, da:da + 3] = frame[:, 0]
    rows[1, dp] = 1.0
    data.qvel[:] = consistent_velocity(model, data, rows, np.array([v0, spin_rate]))
    data.time = 0.0
    mujoco.mj_forward(model, data)
    anchors.update(data, iters=2)
    mujoco.mj_forward(model, data)
