"""Structured 20-node hexahedral mesh of the hollow box beam (thesis §3.2: SOLID186-like elements).

The beam is cut by axis-aligned grid planes that contain every geometric break (wall, pad,
plate and diaphragm faces, interface-patch edges); each segment is split into equal elements
no longer than the single size parameter ``h`` (``h / refine_factor`` within ``refine_radius``
of a joint). A grid cell is kept when it is steel. The quadratic mesh is the scikit-fem
``MeshHex1`` of the kept cells with the 20-node serendipity element ``ElementHexS2`` on it:
nodes are the cell vertices followed by the edge midpoints (scikit-fem's DOF order).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from skfem import MeshHex1

from coaster_mj.errors import CoasterError
from coaster_mj.fem.beam import BeamParams
from coaster_mj.vehicle.beam_section import beam_solid, break_planes

# skfem MeshHex1 local vertex order as (i, j, k) offsets in x, y, z (see MeshHex1 docstring).
SKFEM_HEX_OFFSETS = np.array([(0, 0, 0), (0, 0, 1), (0, 1, 0), (1, 0, 0),
                              (0, 1, 1), (1, 0, 1), (1, 1, 0), (1, 1, 1)])
# Abaqus/CalculiX C3D20 (= VTK quadratic hexahedron) corner order, and its 12 edges.
C3D20_CORNERS = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                          (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)])
C3D20_EDGES = np.array([(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
                        (0, 4), (1, 5), (2, 6), (3, 7)])


@dataclass
class BeamMesh:
    """A 20-node hexahedral mesh: ``mesh`` (skfem, vertices), ``nodes`` (n, 3), ``elements`` (C3D20)."""

    mesh: MeshHex1
    nodes: np.ndarray            # (n_nodes, 3): vertices, then edge midpoints (skfem DOF order)
    elements: np.ndarray         # (n_el, 20) node ids in C3D20 / VTK hexahedron20 order
    size: float                  # the size parameter h it was built with
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    def element_centres(self) -> np.ndarray:
        """(n_el, 3) centres of the (box) elements: the mean of their 8 corners."""
        return self.nodes[self.elements[:, :8]].mean(axis=1)


def graded_lines(breaks, h: float, fine=(), factor: int = 1) -> np.ndarray:
    """Grid coordinates through every break, segments split into equal parts of length <= h.

    Within the intervals ``fine`` [(a, b), ...] the length limit is ``h / factor``.
    """
    b = np.unique(np.round(np.asarray(breaks, float), 12))
    out = [b[:1]]
    for lo, hi in zip(b[:-1], b[1:], strict=True):
        mid = 0.5 * (lo + hi)
        hl = h / factor if any(a <= mid <= c for a, c in fine) else h
        n = max(1, int(np.ceil((hi - lo) / hl - 1e-9)))
        out.append(np.linspace(lo, hi, n + 1)[1:])
    return np.concatenate(out)


def beam_grid(p: BeamParams, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid planes of the chassis beam for element size h (through every break of
    :func:`coaster_mj.vehicle.beam_section.break_planes`, so each element has one density)."""
    xb, yb, zb, fine = break_planes(p)
    xs = graded_lines(xb, h, fine, p.refine_factor)
    ys = graded_lines(yb, h)
    zs = graded_lines(zb, h)
    return xs, ys, zs


def structured_hex20(xs, ys, zs, solid) -> BeamMesh:
    """20-node mesh of the grid cells where ``solid(xc, yc, zc)`` holds (vectorised predicate)."""
    xs, ys, zs = (np.asarray(v, float) for v in (xs, ys, zs))
    ny, nz = len(ys) - 1, len(zs) - 1
    xc, yc, zc = np.meshgrid(0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1]),
                             0.5 * (zs[1:] + zs[:-1]), indexing="ij")
    keep = np.asarray(solid(xc, yc, zc), bool)
    ci, cj, ck = np.nonzero(keep)
    if len(ci) == 0:
        raise CoasterError("beam mesh: no solid cells (check the beam dimensions)")

    def vid(di, dj, dk):  # global grid-vertex id of a cell corner
        return ((ci + di) * (ny + 1) + (cj + dj)) * (nz + 1) + (ck + dk)

    sk = np.stack([vid(*o) for o in SKFEM_HEX_OFFSETS])            # (8, n_el) grid ids
    used, inv = np.unique(sk, return_inverse=True)
    t = inv.reshape(sk.shape).astype(np.int32)
    iz = used % (nz + 1)
    iy = (used // (nz + 1)) % (ny + 1)
    ix = used // ((nz + 1) * (ny + 1))
    p = np.vstack([xs[ix], ys[iy], zs[iz]])
    mesh = MeshHex1(p, t)

    nv = p.shape[1]
    edges = mesh.edges                                              # (2, n_edges)
    ekey = np.minimum(edges[0], edges[1]).astype(np.int64) * nv + np.maximum(edges[0], edges[1])
    order = np.argsort(ekey)
    corner_local = [int(np.nonzero((SKFEM_HEX_OFFSETS == c).all(1))[0][0]) for c in C3D20_CORNERS]
    corners = t[corner_local]                                       # (8, n_el) vertex ids, C3D20 order
    mids = []
    for a, b in C3D20_EDGES:
        key = np.minimum(corners[a], corners[b]).astype(np.int64) * nv + np.maximum(corners[a], corners[b])
        pos = np.searchsorted(ekey[order], key)
        mids.append(nv + order[pos])
    elements = np.vstack([corners, np.array(mids)]).T.astype(np.int64)
    nodes = np.vstack([p.T, 0.5 * (p[:, edges[0]] + p[:, edges[1]]).T])
    h = float(max(np.diff(xs).max(), np.diff(ys).max(), np.diff(zs).max()))
    # re-entrant (concave) edges and corners: grid vertices with 5 to 7 of their 8 cells solid
    # (a flat face has 4, a convex edge 2); their stresses are singular in a sharp-cornered solid
    count = _vertex_cell_count(np.pad(keep, 1))                     # (nx + 1, ny + 1, nz + 1)
    concave = ((count >= 5) & (count <= 7)).ravel()[used]
    return BeamMesh(mesh=mesh, nodes=nodes, elements=elements, size=h,
                    node_sets={"concave": np.nonzero(concave)[0]})


def _vertex_cell_count(pad: np.ndarray) -> np.ndarray:
    """Number of solid cells around every grid vertex (pad: cell occupancy padded by one)."""
    return sum(pad[i:pad.shape[0] - 1 + i, j:pad.shape[1] - 1 + j, k:pad.shape[2] - 1 + k].astype(int)
               for i in (0, 1) for j in (0, 1) for k in (0, 1))


def build_beam_mesh(p: BeamParams, h: float | None = None) -> BeamMesh:
    """The chassis-beam mesh with the joints' interface node sets ('<joint>' for each joint)."""
    h = float(h or p.mesh_size)
    if not np.isfinite(h) or h <= 0:
        raise CoasterError(f"mesh size h = {h} m must be > 0")
    if h > min(p.width, p.height) / 2:
        raise CoasterError(f"mesh size h = {h} m is larger than half the beam section "
                           f"({min(p.width, p.height) / 2} m)")
    xs, ys, zs = beam_grid(p, h)
    bm = structured_hex20(xs, ys, zs, lambda x, y, z: beam_solid(p, x, y, z))
    bm.size = h
    concave = bm.node_sets["concave"]
    for j in p.joints:
        ids = interface_nodes(bm.nodes, p, j)
        if len(ids) < 3:
            raise CoasterError(f"{p.source}: joint '{j.name}': its interface patch holds no mesh nodes "
                               f"(patch outside the beam faces?)")
        bm.node_sets[j.name] = ids
    bm.node_sets["concave"] = concave
    return bm


def interface_nodes(nodes: np.ndarray, p: BeamParams, joint) -> np.ndarray:
    """Node ids on the joint's square patches (side ``interface_size``) on its flange faces."""
    x, y, z = joint.point
    a = p.interface_size / 2 + 1e-9
    tol = 1e-9
    X, Y, Z = nodes.T
    sel = np.zeros(len(nodes), bool)
    in_x = np.abs(X - x) <= a
    for f in joint.faces:
        if f in ("top", "bottom"):
            plane = np.abs(Z - (p.height if f == "top" else 0.0)) <= tol
            patch = in_x & (np.abs(Y - y) <= a)
            if y - a < -p.width or y + a > 0:
                raise CoasterError(f"{p.source}: joint '{joint.name}': the {f} interface patch at y = {y} m "
                                   f"falls off the {p.width} m wide flange")
        else:
            plane = np.abs(Y - (0.0 if f == "left" else -p.width)) <= tol
            patch = in_x & (np.abs(Z - z) <= a)
            if z - a < 0 or z + a > p.height:
                raise CoasterError(f"{p.source}: joint '{joint.name}': the {f} interface patch at z = {z} m "
                                   f"falls off the {p.height} m high web")
        sel |= plane & patch
    return np.nonzero(sel)[0]


def write_vtu(path, bm: BeamMesh, point_data: dict[str, np.ndarray] | None = None) -> None:
    """Write the mesh (VTK quadratic hexahedra) and nodal fields for ParaView."""
    import meshio

    meshio.write(str(path), meshio.Mesh(bm.nodes, [("hexahedron20", bm.elements)],
                                        point_data=point_data or {}))
