"""Tests of ratess.repair: untangling self-crossing (u, v) boundaries, projecting edge
points onto the surface, removing zero-volume folds along an edge; and the mesher on a
face whose pcurve hooks around a corner (reported as crossing itself without the repair)."""
from __future__ import annotations

import numpy as np

from ratess import repair
from ratess.brep import BezierCurvePiece, EdgeUse, PiecewiseCurve
from ratess.domain import crossing_segments
from ratess.meshing import _topology_checks, tessellate
from ratess.testing import patch_model
from ratess.verify import TriangleIndex


def loop_segs(n: int) -> np.ndarray:
    i = np.arange(n)
    return np.stack([i, (i + 1) % n], axis=1)


# ------------------------------------------------------------------ untangling in (u, v)


def hooked_square(m: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """The unit square, counter-clockwise from (0, 0), whose bottom side starts with a
    hook: it leaves the corner to u < 0 and comes back across the left side at v ~ 0.02.
    Returns the points and a mask of the hook's points."""
    s = np.linspace(0.0, 1.0, m + 1)[1:-1]
    hook = np.stack([-0.03 * np.sin(np.pi * s) + 0.05 * s ** 2, 0.03 * s], axis=1)
    bottom = np.concatenate([[[0.0, 0.0]], hook, np.stack([np.linspace(0.1, 1, 10, endpoint=False), np.zeros(10)], 1)])
    right = np.stack([np.ones(10), np.linspace(0, 1, 10, endpoint=False)], 1)
    top = np.stack([np.linspace(1, 0, 10, endpoint=False), np.ones(10)], 1)
    left = np.stack([np.zeros(10), np.linspace(1, 0, 10, endpoint=False)], 1)
    pts = np.concatenate([bottom, right, top, left])
    mask = np.zeros(len(pts), dtype=bool)
    mask[1:1 + len(hook)] = True
    return pts, mask


def test_untangle_cuts_a_hook_at_a_corner():
    pts, hook = hooked_square()
    segs = loop_segs(len(pts))
    assert len(crossing_segments(pts, segs))  # the hook crosses the left side
    fixed, moved, clean = repair.untangle_loops(pts, np.array([0, len(pts)]))
    assert clean
    assert len(crossing_segments(fixed, segs)) == 0
    # only points near the corner moved, and by at most the hook's size
    assert moved.any()
    assert np.all(np.abs(pts[moved]).max(axis=1) <= 0.1)
    # by at most the length of the segments the hook crosses (0.1) and the hook (0.03)
    assert np.abs(fixed - pts).max() <= 0.13
    assert np.array_equal(fixed[~moved], pts[~moved])


def thin_spike(width: float = 1e-4, wobble: float = 3e-4) -> tuple[np.ndarray, int]:
    """A unit square (counter-clockwise) with a needle on top: up along x = 0.5 + w and
    down along x = 0.5 - w, the two chains nearly coincident, with a wobble that makes
    them cross twice around y = 1.5 (a lens).  Returns the points and the tip's index."""
    y = np.linspace(1.0, 2.0, 21)[1:-1]
    wob = wobble * np.exp(-((y - 1.5) / 0.06) ** 2)
    up = np.stack([0.5 + width - wob, y], 1)
    down = np.stack([0.5 - width + 0.5 * wob, y], 1)[::-1]
    pts = np.concatenate([[[0, 0], [1, 0], [1, 1], [0.5 + width, 1.0]], up, [[0.5, 2.0]], down,
                          [[0.5 - width, 1.0], [0.0, 1.0]]])
    return pts, 4 + len(up)


def test_untangle_unfolds_a_lens_of_two_nearly_coincident_chains():
    pts, tip = thin_spike()
    segs = loop_segs(len(pts))
    cr = crossing_segments(pts, segs)
    assert len(cr) == 2  # the chains cross twice
    fixed, moved, clean = repair.untangle_loops(pts, np.array([0, len(pts)]))
    assert clean
    assert len(crossing_segments(fixed, segs)) == 0
    # the needle is kept (its tip does not move) and points move by about the wobble,
    # not by the needle's length as cutting it off would
    assert not moved[tip]
    assert np.abs(fixed - pts).max() <= 1e-3
    assert np.abs(fixed[:, 1] - pts[:, 1]).max() <= 0.05


def test_untangle_leaves_a_simple_loop_alone():
    pts, _ = hooked_square()
    pts = pts[np.r_[0, 13:len(pts)]]  # the square without the hook
    fixed, moved, clean = repair.untangle_loops(pts, np.array([0, len(pts)]))
    assert clean and not moved.any() and np.array_equal(fixed, pts)


# ------------------------------------------------------------------------- projection


def cylinder_derivs(uv):
    u, v = uv[:, 0], uv[:, 1]
    S = np.stack([np.cos(u), np.sin(u), v], 1)
    Su = np.stack([-np.sin(u), np.cos(u), np.zeros_like(u)], 1)
    Sv = np.stack([np.zeros_like(u), np.zeros_like(u), np.ones_like(u)], 1)
    return S, Su, Sv


def test_projection_recovers_parameters_and_respects_fixed_coordinates():
    rng = np.random.default_rng(1)
    uv_true = np.stack([rng.uniform(0, 1.5, 50), rng.uniform(0, 2, 50)], 1)
    target = cylinder_derivs(uv_true)[0] * np.array([1.001, 1.001, 1.0])  # slightly off the surface
    start = uv_true + rng.normal(0, 0.02, uv_true.shape)
    uv = repair.project_to_surface(start, target, cylinder_derivs)
    assert np.abs(uv - uv_true).max() <= 1e-9
    fixed = np.zeros_like(uv, dtype=bool)
    fixed[:, 1] = True
    uv2 = repair.project_to_surface(start, target, cylinder_derivs, fixed=fixed)
    assert np.array_equal(uv2[:, 1], start[:, 1])
    assert np.abs(uv2[:, 0] - uv_true[:, 0]).max() <= 1e-9
    # never farther than the start
    d0 = np.linalg.norm(cylinder_derivs(start)[0] - target, axis=1)
    d1 = np.linalg.norm(cylinder_derivs(uv2)[0] - target, axis=1)
    assert np.all(d1 <= d0)


# ----------------------------------------------------------------------------- folds


def fold_mesh(lift: float = 0.0):
    """A tetrahedron A P X Z whose edge A-P has two interior samples s1, s2; both faces
    along A-P fill the strip A s1 s2 P with zero-area "ears" and use the chord A-P too
    (what an oscillating pcurve at a cone apex gives): A-P is used four times."""
    V = np.array([[0, 0, 0], [3, 0, 0], [1.5, 2, 0], [1.5, 0.7, 2], [1, 0, lift], [2, 0, 0]], float)
    A, P, X, Z, s1, s2 = range(6)
    bottom = [(A, X, P), (A, P, s2), (A, s2, s1)]
    front = [(A, P, Z), (P, A, s1), (P, s1, s2)]
    others = [(A, Z, X), (P, X, Z)]
    T = np.array(bottom + front + others, dtype=np.int64)
    TF = np.array([0, 0, 0, 1, 1, 1, 2, 3])
    inc = {A: [(0, 0), (1, 0), (3, 0)], P: [(0, 3), (2, 1), (4, 0)], X: [(1, 1), (2, 0), (5, 0)],
           Z: [(3, 1), (4, 1), (5, 1)], s1: [(0, 1)], s2: [(0, 2)]}

    def sample_of(ids):
        E = np.full((len(ids), 3), -1)
        K = np.full((len(ids), 3), -1)
        for r, i in enumerate(ids):
            for j, (e, k) in enumerate(inc[int(i)]):
                E[r, j], K[r, j] = e, k
        return E, K

    return V, T, TF, sample_of


def test_fold_along_an_edge_is_removed_and_the_mesh_closes():
    V, T, TF, sample_of = fold_mesh()
    assert not _topology_checks(T, len(V))["watertight"]
    T2, TF2, extra, removed = repair.remove_edge_folds(T, TF, V, sample_of)
    assert removed == 4
    chk = _topology_checks(T2, len(V))
    assert chk["watertight"] and chk["winding_consistent"]
    assert set(extra) == {0, 1} and max(extra.values()) <= 1e-12


def test_fold_off_the_chord_is_counted():
    V, T, TF, sample_of = fold_mesh(lift=0.01)
    T2, _, extra, removed = repair.remove_edge_folds(T, TF, V, sample_of)
    assert removed == 4 and _topology_checks(T2, len(V))["watertight"]
    assert abs(max(extra.values()) - 0.01) <= 1e-12


def test_manifold_mesh_is_left_alone():
    V, T, TF, sample_of = fold_mesh()
    keep = np.array([0, 3, 6, 7])  # the plain tetrahedron
    T2, TF2, extra, removed = repair.remove_edge_folds(T[keep], TF[keep], V, sample_of)
    assert removed == 0 and not extra and np.array_equal(T2, T[keep])


# --------------------------------------------------------------- the mesher, end to end


_NO_RULED = {"ruled": False, "sliver": 0.05}


def hooked_plane_model(hook: float):
    """The unit square of the plane z = 0 whose bottom edge's pcurve starts with a hook
    of size ``hook`` around the corner (0, 0), crossing the left edge's pcurve, while
    its 3D curve is the straight side (a pcurve within the edge's tolerance of it)."""
    P = np.array([[[0, 0, 0, 1], [0, 1, 0, 1]], [[1, 0, 0, 1], [1, 1, 0, 1]]], float)
    model = patch_model(P)
    a = 0.02
    cubic = np.array([[0, 0, 1], [-2 * hook, hook, 1], [2 * hook, 1.3 * hook, 1], [a, 0, 1]], float)
    line = np.array([[a, 0, 1], [1, 0, 1]], float)
    pc = PiecewiseCurve([BezierCurvePiece(0.0, a, cubic), BezierCurvePiece(a, 1.0, line)], continuity=[0])
    face = model.faces[0]
    face.loops[0].uses[0] = EdgeUse(0, False, pc)
    model.edges[0].tolerance = 3 * hook
    return model


def test_hooked_pcurve_is_untangled_and_certified():
    model = hooked_plane_model(3e-3)
    tol = 0.05
    # (the square is a ruled patch, and the sliver term is h G since session 3: with the
    # default shares the hook fits one split chord and no crossing arises; half the
    # default sliver share and no ruled share give the sampling that crosses)
    res = tessellate(model, tol, shares=_NO_RULED)
    assert not res.problems, res.problems
    assert res.faces[0].certified and res.bound <= tol
    # the samples were moved off the hook (projected onto the straight 3D edge): the
    # region between the hook and the new chord is counted in the sliver term
    assert res.faces[0].sliver > 0.1 * tol
    assert any("repaired" in n for n in res.faces[0].notes)
    body = res.bodies[0]
    V, F = body.vertices, body.triangles
    # (a) every mesh point is within tol of the square, (b) every point of the square
    # within tol of the mesh
    w = np.random.default_rng(0).dirichlet(np.ones(3), size=(len(F), 4))
    pts = np.einsum("tkj,tjc->tkc", w, V[F]).reshape(-1, 3)
    out = np.maximum(np.maximum(-pts[:, :2], pts[:, :2] - 1), 0)
    assert np.hypot(out[:, 0], out[:, 1]).max() + np.abs(pts[:, 2]).max() <= tol
    g = np.linspace(0, 1, 60)
    uu, vv = np.meshgrid(g, g, indexing="ij")
    Q = np.stack([uu.ravel(), vv.ravel(), np.zeros(uu.size)], 1)
    d, _, _ = TriangleIndex(V, F).query(Q)
    assert d.max() <= tol


def test_hooked_pcurve_without_the_repair_crosses(monkeypatch):
    import ratess.meshing as M

    monkeypatch.setattr(M, "_PROJECT_AFTER", 10**6)
    monkeypatch.setattr(M, "_UNTANGLE_AFTER", 10**6)
    res = tessellate(hooked_plane_model(3e-3), 0.05, shares=_NO_RULED)
    assert any("crosses itself" in p for p in res.problems)
