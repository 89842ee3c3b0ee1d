"""MJCF generator (MjSpec): the vehicle of Tables 2.1-2.2 plus the rail follower constraints.

Tree (thesis Table 2.2; 19 DOF): beam (free joint, floating base) -> gondola (revolute z,
pivot), front axle (spherical), rear axle (revolute z); each axle -> two bogies (revolute y
hinges); front-right and rear-left bogie -> two running wheels each (prismatic y). Passengers
of the occupancy configuration are bodies welded to the gondola (no joint).

Point-on-curve constraints (§2.3, SPEC §11): per follower point two mocap anchor bodies, re-
placed by the simulation before every step at ``r(s*) + L n`` for the two rail normals n
(left, up) of the follower's projection s*; a spatial tendon follower -> anchor and a tendon
equality constraint holding its length at L. The rows are the exact rail normals, so the
constraint forces are the normal reactions in the rail frame. 8 followers x 2 rows = 16 rows;
19 - 16 = 3 DOF (eq. 2.1-2.2).

Bodies are placed in the nominal pose (straight level track at the world origin, x forward);
:func:`place_on_track` of :mod:`coaster_mj.sim.constraints` assembles the car on a real track.
Geoms are visual only (no contacts: the rails act through the constraints).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from coaster_mj.constants import GRAVITY_WORLD
from coaster_mj.vehicle.definition import Vehicle

_VIS = {"contype": 0, "conaffinity": 0, "group": 1}
ROW_NORMALS = ("lat", "up")   # row 0: rail left normal, row 1: rail up normal


def _quat_z(angle: float) -> list[float]:
    return [float(np.cos(angle / 2)), 0.0, 0.0, float(np.sin(angle / 2))]


def _set_inertial(body, mass: float, com_local: np.ndarray, inertia: np.ndarray, rot: np.ndarray | None = None):
    """Explicit inertial (Table 2.1 mass, CoM, full inertia about the CoM) in body axes."""
    i = inertia if rot is None else rot.T @ inertia @ rot
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = [float(x) for x in com_local]
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def _joint_kind(jt: str):
    return {"revolute": mujoco.mjtJoint.mjJNT_HINGE, "spherical": mujoco.mjtJoint.mjJNT_BALL,
            "prismatic": mujoco.mjtJoint.mjJNT_SLIDE}[jt]


def _visuals(v: Vehicle, name: str, body, origin: np.ndarray) -> None:
    """Rough visual shapes; purely cosmetic (mass comes from the explicit inertial)."""
    g = mujoco.mjtGeom
    rgba = {"beam": [0.3, 0.3, 0.35, 1], "gondola": [0.85, 0.3, 0.2, 0.6]}.get(name, [0.5, 0.5, 0.55, 1])
    if name == "beam":
        c = v.bodies["beam"].com - origin
        body.add_geom(type=g.mjGEOM_BOX, size=[1.25, 0.13, 0.12], pos=c.tolist(), rgba=rgba, **_VIS)
    elif name == "gondola":
        body.add_geom(type=g.mjGEOM_ELLIPSOID, size=[1.2, 0.8, 0.35], pos=[0, 0, 0.55], rgba=rgba, **_VIS)
    elif name.endswith("axle"):
        c = v.bodies[name].com - origin
        body.add_geom(type=g.mjGEOM_CAPSULE, fromto=[c[0], -0.45, c[2], c[0], 0.45, c[2]], size=[0.06, 0, 0],
                      rgba=rgba, **_VIS)


def _wheel_geoms(v: Vehicle, key: str, bogie_body, wheel_bodies: dict, origins: dict) -> None:
    g = mujoco.mjtGeom
    w = v.wheels
    b = v.bogies[key]
    for wname, c in v.wheel_centres(key).items():
        kind, _, idx = wname.split("_")
        radius = {"running": w.running_radius, "guide": w.guide_radius, "upstop": w.upstop_radius}[kind]
        holder = bogie_body
        origin = origins[b.body]
        if kind == "running" and b.running_wheel_bodies:
            wb = b.running_wheel_bodies[int(idx) - 1]
            holder, origin = wheel_bodies[wb], origins[wb]
        p = c - origin
        if kind == "guide":   # axis vertical, rolls on the rail's side
            ft = [p[0], p[1], p[2] - w.width / 2, p[0], p[1], p[2] + w.width / 2]
        else:                 # axis lateral
            ft = [p[0], p[1] - w.width / 2, p[2], p[0], p[1] + w.width / 2, p[2]]
        holder.add_geom(name=f"wheel_{wname}", type=g.mjGEOM_CYLINDER, fromto=ft, size=[radius, 0, 0],
                        rgba=[0.9, 0.8, 0.1, 1], **_VIS)
        # Contact point on the rail tube surface (running: top, guide: outer side, upstop: bottom).
        rail_c = np.array([c[0], b.side * 0.5 * v.gauge, 0.0])
        n = (c - rail_c) / np.linalg.norm(c - rail_c)
        holder.add_site(name=f"contact_{wname}", pos=(rail_c + w.rail_tube_radius * n - origin).tolist(),
                        size=[0.01, 0, 0])


def build_spec(v: Vehicle, config: int, track=None, rails: bool = False, rail_step: float = 1.0,
               anchor_distance: float | None = None, visual: bool = True) -> mujoco.MjSpec:
    """MjSpec of the vehicle in occupancy configuration ``config`` (nominal pose at the origin).

    ``rails=True`` adds the track's rail tubes as visual capsules (for the stand-alone file;
    the simulation model leaves them out, they only cost time). ``visual=False`` drops every
    geom and disables the unused pipeline features (springs, dampers, actuators, limits,
    sensors, ...): the simulation's model, 16 % faster per ``mj_forward`` (measured).
    """
    seats = v.occupied(config)
    cp = v.constraints
    spec = mujoco.MjSpec()
    spec.modelname = f"{v.name}_config{config}"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.degree = False
    o = spec.option
    o.timestep = cp.timestep
    o.gravity = list(GRAVITY_WORLD)          # SPEC §2
    o.integrator = mujoco.mjtIntegrator.mjINT_RK4   # SPEC §11: Euler/implicitfast dissipate
    o.solver = mujoco.mjtSolver.mjSOL_NEWTON
    o.iterations = 50
    o.tolerance = 1e-12
    o.disableflags = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    o.jacobian = mujoco.mjtJacobian.mjJAC_DENSE   # nv = 19: dense rows, efc_J (16, nv) readable
    # offscreen buffer for mujoco.Renderer at 1280x720 (both must be set: the default 480 high
    # buffer refuses a 720 px frame)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720

    origins = {"beam": np.zeros(3)}
    bodies = {}
    world = spec.worldbody
    # Topological order: parents before children.
    order, pending = [], dict(v.joints)
    placed = {"world"}
    while pending:
        for name, j in list(pending.items()):
            if j.parent in placed:
                order.append(j)
                placed.add(j.child)
                del pending[name]
    for j in order:
        parent = world if j.parent == "world" else bodies[j.parent]
        origin = np.zeros(3) if j.type == "free" else j.anchor
        origins[j.child] = origin
        ppos = np.zeros(3) if j.parent == "world" else origins[j.parent]
        body = parent.add_body(name=j.child, pos=(origin - ppos).tolist())
        bodies[j.child] = body
        b = v.bodies[j.child]
        _set_inertial(body, b.mass, b.com - origin, b.inertia)
        if j.type == "free":
            body.add_freejoint(name=j.name)
        else:
            kw = {"axis": j.axis.tolist()} if j.axis is not None else {}
            body.add_joint(name=j.name, type=_joint_kind(j.type), pos=[0, 0, 0], **kw)
        body.add_site(name=f"joint_{j.name}", pos=[0, 0, 0], size=[0.02, 0, 0])
        _visuals(v, j.child, body, origin)
    bodies["beam"].add_site(name="beam_com", pos=(v.bodies["beam"].com - origins["beam"]).tolist(), size=[0.03, 0, 0])
    bodies["gondola"].add_site(name="gondola_com", pos=(v.bodies["gondola"].com - origins["gondola"]).tolist(),
                               size=[0.03, 0, 0])

    # Passengers (80 kg, §2.7) welded to the gondola; a PMP site per seat (occupied or not).
    g_org = origins["gondola"]
    for k, seat in sorted(v.seats.items()):
        rot = seat.rotation()
        q = _quat_z(seat.facing)
        bodies["gondola"].add_site(name=f"pmp{k}", pos=(v.pmp_point(k) - g_org).tolist(), quat=q, size=[0.03, 0, 0])
        bodies["gondola"].add_site(name=f"seat{k}", pos=(seat.position - g_org).tolist(), quat=q, size=[0.02, 0, 0])
        if k in seats:
            pb = bodies["gondola"].add_body(name=f"passenger{k}", pos=(seat.position - g_org).tolist(), quat=q)
            _set_inertial(pb, v.passenger_mass(k), v.passenger.com, rot.T @ v.passenger_inertia(k) @ rot, rot=rot)
            pb.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0.1, 0, 0.15, 0.1, 0, 0.7], size=[0.15, 0, 0],
                        rgba=[0.2, 0.4, 0.9, 0.8], **_VIS)

    for key in v.bogies:
        _wheel_geoms(v, key, bodies[v.bogies[key].body], bodies, origins)

    # Followers and their anchors (nominal pose: rail normals = world y and z).
    L = cp.anchor_distance if anchor_distance is None else anchor_distance
    normals = {"lat": np.array([0.0, 1.0, 0.0]), "up": np.array([0.0, 0.0, 1.0])}
    for f in v.followers():
        bodies[f.body].add_site(name=f.name, pos=(f.point - origins[f.body]).tolist(), size=[0.015, 0, 0],
                                rgba=[0, 1, 0, 1])
        for row in ROW_NORMALS:
            a = world.add_body(name=f"anchor_{f.name}_{row}", mocap=True, pos=(f.point + L * normals[row]).tolist())
            a.add_site(name=f"anchor_{f.name}_{row}", size=[0.01, 0, 0])
            t = spec.add_tendon(name=f"rail_{f.name}_{row}")
            t.wrap_site(f.name)
            t.wrap_site(f"anchor_{f.name}_{row}")
            e = spec.add_equality(type=mujoco.mjtEq.mjEQ_TENDON, name=f"rail_{f.name}_{row}",
                                  name1=f"rail_{f.name}_{row}")
            e.solref = [cp.timeconst, cp.dampratio]
            e.solimp = [cp.impedance, cp.impedance, 0.001, 0.5, 2.0]

    if rails and track is not None:
        _add_rails(spec, track, rail_step, v.wheels.rail_tube_radius)
    if visual:
        _add_scene(spec, track)
    else:
        for g in list(spec.geoms):
            spec.delete(g)
        D = mujoco.mjtDisableBit
        for name in ("mjDSBL_SPRING", "mjDSBL_DAMPER", "mjDSBL_ACTUATION", "mjDSBL_LIMIT",
                     "mjDSBL_FRICTIONLOSS", "mjDSBL_CLAMPCTRL", "mjDSBL_FILTERPARENT", "mjDSBL_SENSOR",
                     "mjDSBL_MIDPHASE", "mjDSBL_ISLAND"):
            o.disableflags |= int(getattr(D, name))
    return spec


def _add_scene(spec: mujoco.MjSpec, track=None) -> None:
    """A lit scene for the viewer: a directional light from above and a ground plane under the
    track. Visual only (contype = conaffinity = 0, and contacts are disabled anyway): the
    simulation's model (``visual=False``) has neither, so the dynamics are unchanged."""
    ground = 0.0
    if track is not None:   # 0.5 m under the lowest rail point: the plane never cuts the track
        s = np.linspace(0.0, track.length, max(int(np.ceil(track.length)), 2))
        ground = float(min(track.rail(side).position(s)[:, 2].min() for side in ("left", "right"))) - 0.5
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, ground],
                            rgba=[0.45, 0.5, 0.45, 1], **_VIS)
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[0, 0, 50], dir=[0.3, 0.2, -1],
                             diffuse=[0.8, 0.8, 0.8], specular=[0.2, 0.2, 0.2], castshadow=0)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]


def _add_rails(spec: mujoco.MjSpec, track, step: float, radius: float) -> None:
    n = max(int(np.ceil(track.length / step)), 2)
    s = np.linspace(0.0, track.length if not track.closed else track.length * (1 - 1e-9), n + 1)
    for side in ("left", "right"):
        p = track.rail(side).position(s)
        for i in range(n):
            spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*p[i], *p[i + 1]],
                                    size=[radius, 0, 0], rgba=[0.6, 0.6, 0.65, 1], **_VIS)


def compile_spec(spec: mujoco.MjSpec, anchor_distance: float) -> mujoco.MjModel:
    """Compile and set every rail row's reference length to exactly the anchor distance L."""
    m = spec.compile()
    for i in range(m.neq):
        if m.eq_type[i] == mujoco.mjtEq.mjEQ_TENDON:
            t = m.eq_obj1id[i]
            m.eq_data[i, 0] = anchor_distance - m.tendon_length0[t]
    return m


@dataclass
class ModelIndex:
    """Ids and addresses the simulation needs, looked up once (no per-step name lookups)."""
    body: dict
    joint_qpos: dict
    joint_dof: dict
    follower_site: np.ndarray      # (8,)
    follower_side: np.ndarray      # (8,) +1 left, -1 right
    anchor_mocap: np.ndarray       # (8, 2) mocap ids: [:, 0] lateral, [:, 1] up
    row_eq: np.ndarray             # (8, 2) equality ids
    follower_names: list
    pmp_site: dict
    seat_site: dict
    passengers: tuple


def model_index(m: mujoco.MjModel, v: Vehicle, config: int) -> ModelIndex:
    def oid(kind, name):
        i = mujoco.mj_name2id(m, kind, name)
        if i < 0:
            raise KeyError(name)
        return i
    ob = mujoco.mjtObj
    fl = v.followers()
    jq, jd = {}, {}
    for name in v.joints:
        j = oid(ob.mjOBJ_JOINT, name)
        jq[name], jd[name] = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
    anchors = np.array([[m.body_mocapid[oid(ob.mjOBJ_BODY, f"anchor_{f.name}_{r}")] for r in ROW_NORMALS] for f in fl])
    rows = np.array([[oid(ob.mjOBJ_EQUALITY, f"rail_{f.name}_{r}") for r in ROW_NORMALS] for f in fl])
    return ModelIndex(
        body={n: oid(ob.mjOBJ_BODY, n) for n in v.bodies},
        joint_qpos=jq, joint_dof=jd,
        follower_site=np.array([oid(ob.mjOBJ_SITE, f.name) for f in fl]),
        follower_side=np.array([f.side for f in fl]),
        anchor_mocap=anchors, row_eq=rows, follower_names=[f.name for f in fl],
        pmp_site={k: oid(ob.mjOBJ_SITE, f"pmp{k}") for k in v.seats},
        seat_site={k: oid(ob.mjOBJ_SITE, f"seat{k}") for k in v.seats},
        passengers=v.occupied(config),
    )


@dataclass
class BuiltModel:
    """A compiled vehicle model: the spec (for writing MJCF), the MjModel and its index."""
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    index: ModelIndex
    config: int


def build_model(v: Vehicle, track=None, config: int = 1, rails: bool = False, visual: bool = True) -> BuiltModel:
    """Build and compile the model of configuration ``config`` (rails and geoms only for viewing)."""
    spec = build_spec(v, config, track=track, rails=rails, visual=visual)
    model = compile_spec(spec, v.constraints.anchor_distance)
    return BuiltModel(spec, model, model_index(model, v, config), config)
