"""Load-cloud boundaries: convex hull (incl. degenerate clouds) and alpha shape (thesis §3.1)."""


import numpy as np
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.loads.conventional import (
    THESIS,
    boundary_indices,
    conventional_loadcases,
    load_magnitude_max,
)
from coaster_mj.loads.envelopes import affine_reduce, alpha_shape_vertices, hull_vertices


def cube_cloud(n_inside=500, seed=1):
    rng = np.random.default_rng(seed)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-2, 3) for z in (-5, 4)], float) * 1000
    inside = rng.uniform(0.02, 0.98, (n_inside, 3)) * (corners.max(0) - corners.min(0)) + corners.min(0)
    k = min(200, n_inside)
    pts = np.vstack([inside[:k], corners, inside[k:]])
    return pts, np.arange(k, k + 8)


def test_cube_corners_plus_interior_gives_exactly_the_8_corners():
    pts, corner_idx = cube_cloud()
    assert list(hull_vertices(pts)) == list(corner_idx)


def test_points_on_faces_and_duplicates_are_not_extra_vertices():
    pts, corner_idx = cube_cloud(100)
    face_centres = np.array([[0, 500, -500], [1000, 500, -500], [0, -2000, -500]], float)
    pts2 = np.vstack([pts, face_centres, pts[corner_idx[:2]]])   # duplicates of two corners
    assert list(hull_vertices(pts2)) == list(corner_idx)


def test_degenerate_clouds():
    rng = np.random.default_rng(2)
    # coplanar square with interior points, embedded in 3-D on a tilted plane
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    inner = rng.uniform(0.1, 0.9, (50, 2))
    uv = np.vstack([inner, sq])
    basis = np.array([[1, 0, 1], [0, 1, 1]], float)
    assert affine_reduce(uv @ basis).shape[1] == 2
    assert list(hull_vertices(uv @ basis + 7)) == [50, 51, 52, 53]
    # collinear: the two ends
    x = rng.uniform(0, 1, 30)
    x[[4, 9]] = -1, 2
    line = np.outer(x, [1.0, 2.0, -1.0])
    assert list(hull_vertices(line)) == [4, 9]
    # all identical: one point
    assert list(hull_vertices(np.ones((5, 3)))) == [0]
    # 2-D torque-like cloud
    assert list(hull_vertices(uv)) == [50, 51, 52, 53]


def test_bad_cloud_is_one_clear_error():
    with pytest.raises(CoasterError, match="non-finite"):
        hull_vertices(np.array([[0, 0, 0], [1, np.nan, 0]]))
    with pytest.raises(CoasterError, match="non-empty"):
        hull_vertices(np.zeros((0, 3)))


def fig13_cloud(n=1600, seed=3):
    """A cloud like Fig. 1.3: a correlated, rounded blob off the origin (gravity offset)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.maximum(1.0, np.linalg.norm(u, axis=1) / 2.5)[:, None]     # rounded tails
    a = np.array([[2500, 0, 0], [0, 3500, 800], [600, 0, 2000]], float)
    f = u @ a + [0.0, 0.0, -9000.0]
    t = f[:, [1, 0]] * [0.3, -0.4] + rng.normal(scale=80, size=(n, 2))
    return {"F_x": f[:, 0], "F_y": f[:, 1], "F_z": f[:, 2], "T_x": t[:, 0], "T_y": t[:, 1],
            "T_z": np.zeros(n), "a_x": f[:, 0] / 850, "a_y": f[:, 1] / 850, "a_z": f[:, 2] / 850,
            "alpha_x": np.zeros(n), "alpha_y": np.zeros(n), "alpha_z": np.zeros(n),
            "theta": rng.uniform(-0.19, 0.18, n), "id": np.arange(1.0, n + 1),
            "config": np.ones(n), "t": np.arange(n) * 0.25, "s": np.arange(n) * 1.0}


def test_fig13_cloud_optimized_max_force_below_conventional():
    cloud = fig13_cloud()
    conv = conventional_loadcases(cloud)
    b = boundary_indices(cloud)
    opt = {k: v[b["union"]] for k, v in cloud.items()}
    f_conv, f_opt = load_magnitude_max(conv), load_magnitude_max(opt)
    # the box corners lie outside the rounded cloud: clearly (> 5 %) higher
    assert f_opt < 0.95 * f_conv
    # and the optimized set holds the cloud's own largest |F| (it is a hull vertex)
    assert f_opt == pytest.approx(load_magnitude_max(cloud), rel=1e-12)
    assert 10 < b["union"].size < 200


def test_table_k1_plus_interior_points_gives_back_the_hull_vertices(read_fixture):
    """Table K.1 forces and torques + random points inside their hulls -> exactly K.1's vertices."""
    k = read_fixture("loads_thesis_k.csv")
    f = np.column_stack([k["F_x"], k["F_y"], k["F_z"]])
    t = np.column_stack([k["T_x"], k["T_z"]])
    ref_f, ref_t = set(hull_vertices(f)), set(hull_vertices(t))
    expected = ref_f | ref_t
    assert len(expected) == 39          # every thesis loadcase is on one of its hulls
    rng = np.random.default_rng(4)
    n_add = 400
    # random convex combinations of K.1 rows: strictly inside both hulls
    w = rng.dirichlet(np.full(39, 0.6), size=n_add)
    w = 0.98 * w + 0.02 / 39
    f_add, t_add = w @ f, w @ t
    tab = {"F_x": np.r_[k["F_x"], f_add[:, 0]], "F_y": np.r_[k["F_y"], f_add[:, 1]],
           "F_z": np.r_[k["F_z"], f_add[:, 2]], "T_x": np.r_[k["T_x"], t_add[:, 0]],
           "T_z": np.r_[k["T_z"], t_add[:, 1]], "T_y": np.zeros(39 + n_add)}
    b = boundary_indices(tab, THESIS)
    assert set(b["union"]) == expected
    assert max(b["union"]) < 39         # none of the added points


def test_alpha_shape_is_tighter_and_keeps_the_hull_vertices():
    rng = np.random.default_rng(5)
    # an L-shaped (non-convex) 2-D cloud: the alpha shape finds the inner corner
    pts = rng.uniform(0, 1, (3000, 2)) * [2, 2]
    pts = pts[~((pts[:, 0] > 1) & (pts[:, 1] > 1))]
    hv = set(hull_vertices(pts))
    av, alpha = alpha_shape_vertices(pts)
    assert hv <= set(av)
    assert len(av) > len(hv)
    # some boundary point near the re-entrant corner (1, 1) is found
    assert np.min(np.linalg.norm(pts[av] - [1, 1], axis=1)) < 0.05
    # a huge alpha is the convex hull again
    av_big, _ = alpha_shape_vertices(pts, alpha=1e6)
    assert set(av_big) == hv
    # 3-D: the cube again, alpha shape with critical alpha keeps all 8 corners
    cube, corners = cube_cloud(300)
    av3, _ = alpha_shape_vertices(cube)
    assert set(corners) <= set(av3)


def test_conventional_reproduces_table_3_1_from_table_k1(read_fixture):
    """Table K.1 holds the extremes of the ride's loads; the conventional rule on it must give
    Table 3.1's 12 force/torque combinations, in the table's order, and K.3's rear torques."""
    k = read_fixture("loads_thesis_k.csv")
    t31 = read_fixture("loads_thesis_table31.csv")
    tab = dict(k)
    tab["T_y"] = np.zeros(39)
    theta = float(np.arcsin(-974.89 / 5136.38))           # implied by Table K.3 (≈ −0.191 rad)
    conv = conventional_loadcases(tab, THESIS, roll_symmetric=False, theta_max=theta)
    assert conv["F_x"].size == 12
    for c in ("F_x", "F_y", "F_z", "T_x", "T_z"):
        np.testing.assert_array_equal(conv[c], t31[c])
    np.testing.assert_allclose(conv["T_rear"], t31["T_rear"], atol=0.01)
    # acceleration corners follow the force corners: same side per axis as Table 3.1
    for a in ("a_x", "a_y", "a_z"):
        np.testing.assert_array_equal(np.sign(conv[a] - conv[a].mean()), np.sign(t31[a] - t31[a].mean()))
    assert np.all(conv["alpha_x"] == 0) and np.all(conv["alpha_z"] == 0)
    # the default (text of §3.1): roll symmetric at the largest magnitude
    sym = conventional_loadcases(tab, THESIS, theta_max=theta)
    assert set(np.abs(sym["T_x"])) == {5486.47}
    assert sym["F_x"].size == 12
