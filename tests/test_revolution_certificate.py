"""The torus/sphere certificate (``ratess.steps.revolution``; docs/guarantee.md, section
7, "Tori and spheres").  These tests try to break it: the closed-form angle maps against
the Bézier evaluator, the certificate pushed down to the smallest tolerance it accepts
and then measured densely on the NURBS net itself, the net check against perturbed nets,
and whole meshes against OCC's distances."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.bezier import surface_eval, surface_restrict
from ratess.steps.revolution import _angle, expected_net, matches, matches_many, revolution_ratio


def _frame(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 2] = -Q[:, 2]
    return np.stack([rng.normal(size=3) * 100.0, Q[:, 0], Q[:, 1], Q[:, 2]])


def _torus_point(frame, R, r, th, ph):
    O, X, Y, Z = frame
    rho = R + r * np.cos(ph)
    return O + rho[:, None] * (np.cos(th)[:, None] * X + np.sin(th)[:, None] * Y) + (r * np.sin(ph))[:, None] * Z


def _point(kind, frame, R, r, us, vs, u, v):
    """OCC's parameterization of the four surfaces, at the angles of the arcs."""
    th = _angle(us, u)
    if kind in ("torus", "sphere"):
        return _torus_point(frame, R, r, th, _angle(vs, v))
    O, X, Y, Z = frame
    sa, ca = (math.sin(r), math.cos(r)) if kind == "cone" else (0.0, 1.0)
    rho = R + v * sa
    return O + rho[:, None] * (np.cos(th)[:, None] * X + np.sin(th)[:, None] * Y) + (v * ca)[:, None] * Z


@st.composite
def cells(draw):
    kind = draw(st.sampled_from(["torus", "sphere", "cylinder", "cone"]))
    du = draw(st.floats(0.05, 2.0 * math.pi / 3.0))
    u0 = draw(st.floats(-4.0, 4.0))
    if kind in ("cylinder", "cone"):
        R = draw(st.floats(0.5, 50.0))
        r = draw(st.floats(-1.4, 1.4)) if kind == "cone" else 0.0  # the semi-angle
        v0 = draw(st.floats(-20.0, 20.0))
        return kind, R, r, (u0, u0 + du), (v0, v0 + draw(st.floats(0.01, 40.0))), draw(st.integers(0, 10**6))
    r = draw(st.floats(0.5, 30.0))
    R = 0.0 if kind == "sphere" else draw(st.floats(r, 80.0))
    dv = draw(st.floats(0.05, 2.0 * math.pi / 3.0))
    v0 = draw(st.floats(-math.pi / 2, math.pi / 2 - dv)) if kind == "sphere" else draw(st.floats(-4.0, 4.0))
    return kind, R, r, (u0, u0 + du), (v0, v0 + dv), draw(st.integers(0, 10**6))


@given(cells())
def test_net_is_the_surface_with_the_angle_maps(cell):
    """The standard-form net, evaluated by the Bézier evaluator, is the torus at
    ``θ(u), φ(v)`` (the closed-form maps the bounds differentiate)."""
    kind, R, r, us, vs, seed = cell
    frame = _frame(seed)
    H = expected_net(frame, R, r, us, vs, kind)
    rng = np.random.default_rng(seed)
    s, t = rng.uniform(0, 1, 50), rng.uniform(0, 1, 50)
    P = surface_eval(H, s, t)
    u = us[0] + s * (us[1] - us[0])
    v = vs[0] + t * (vs[1] - vs[0])
    Q = _point(kind, frame, R, r, us, vs, u, v)
    np.testing.assert_allclose(P, Q, atol=1e-9 * (R + abs(r) + 100.0 + np.abs(vs).max()))


def _tri_in(rng, box, T: int, size: float) -> np.ndarray:
    u0, u1, v0, v1 = box
    base = rng.uniform(0.0, 1.0 - size, size=(T, 1, 2))
    loc = base + size * rng.uniform(0.0, 1.0, size=(T, 3, 2))
    return np.stack([u0 + (u1 - u0) * loc[..., 0], v0 + (v1 - v0) * loc[..., 1]], axis=-1)


def _max_linear_deviation(H, box_net, tri, k: int = 20) -> np.ndarray:
    """Dense max of |S(x) - M_T(x)| (``M_T`` the linear interpolant) over each triangle,
    ``S`` evaluated from the Bézier net ``H`` over the cell ``box_net``."""
    u0, u1, v0, v1 = box_net
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    lam = np.stack([1.0 - (i[keep] + j[keep]) / k, i[keep] / k, j[keep] / k], axis=1)
    lam = np.concatenate([lam, np.random.default_rng(2).dirichlet(np.ones(3), size=48)])
    out = np.empty(len(tri))
    for n in range(len(tri)):
        x = lam @ tri[n]
        S = surface_eval(H, (x[:, 0] - u0) / (u1 - u0), (x[:, 1] - v0) / (v1 - v0))
        Vt = surface_eval(H, (tri[n, :, 0] - u0) / (u1 - u0), (tri[n, :, 1] - v0) / (v1 - v0))
        out[n] = np.linalg.norm(S - lam @ Vt, axis=1).max()
    return out


@given(cells(), st.sampled_from([0.05, 0.3, 1.0]), st.sampled_from([0.0, 0.25]))
def test_revolution_certificate_holds_densely(cell, size, ext):
    """Triangles in the cell, or in the cell extended by ``ext`` of its size on every side
    (the mesher's extended outer patches: the same polynomial continued)."""
    kind, R, r, us, vs, seed = cell
    if ext and kind == "sphere":
        vs_ext = (max(vs[0] - ext * (vs[1] - vs[0]), -math.pi / 2), min(vs[1] + ext * (vs[1] - vs[0]), math.pi / 2))
    else:
        vs_ext = (vs[0] - ext * (vs[1] - vs[0]), vs[1] + ext * (vs[1] - vs[0]))
    us_ext = (us[0] - ext * (us[1] - us[0]), us[1] + ext * (us[1] - us[0]))
    frame = _frame(seed)
    H = expected_net(frame, R, r, us, vs, kind)
    lu, lv = us[1] - us[0], vs[1] - vs[0]
    He = surface_restrict(H, (us_ext[0] - us[0]) / lu, (us_ext[1] - us[0]) / lu,
                          (vs_ext[0] - vs[0]) / lv, (vs_ext[1] - vs[0]) / lv, extrapolate=True)
    if not np.all(He[..., 3] > 0):
        return  # the mesher does not use such an extension either
    box = (us_ext[0], us_ext[1], vs_ext[0], vs_ext[1])
    tri = _tri_in(np.random.default_rng(seed + 1), box, 6, size)
    lo, hi = np.full(6, 1e-12), np.full(6, 1e6)
    hi = np.full(6, 1e4 * (R + abs(r) + np.abs(vs).max() + 1.0))
    assert np.all(revolution_ratio(R, r, us, vs, tri, hi, kind) <= 1.0)
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        ok = revolution_ratio(R, r, us, vs, tri, mid, kind) <= 1.0
        hi, lo = np.where(ok, mid, hi), np.where(ok, lo, mid)
    dev = _max_linear_deviation(He, box, tri)
    assert np.all(dev <= hi * (1 + 1e-9) + 1e-9 * (R + abs(r) + 100.0 + np.abs(vs).max())), (dev / hi).max()


@given(cells(), st.floats(1e-9, 1e-3), st.floats(0.0, 1e-4))
def test_net_check_bounds_the_difference(cell, dp, dw):
    """A perturbed net (points moved by up to ``dp`` of the size, weights by ``dw``): the
    bound ``matches`` returns holds for the sampled distance between the two surfaces."""
    kind, R, r, us, vs, seed = cell
    frame = _frame(seed)
    E = expected_net(frame, R, r, us, vs, kind)
    rng = np.random.default_rng(seed)
    P = E[..., :3] / E[..., 3:] + rng.uniform(-1, 1, size=E.shape[:2] + (3,)) * dp * (R + abs(r))
    w = E[..., 3] * (1.0 + rng.uniform(-dw, dw, size=E.shape[:2]))
    N = np.concatenate([P * w[..., None], w[..., None]], axis=-1) * 2.5  # and a common factor
    zeta = matches(N, E)
    s, t = rng.uniform(0, 1, 400), rng.uniform(0, 1, 400)
    gap = np.linalg.norm(surface_eval(N, s, t) - surface_eval(E, s, t), axis=1).max()
    assert gap <= zeta * (1 + 1e-9) + 1e-12 * (R + abs(r) + 100.0 + np.abs(vs).max())
    assert matches(E[:, :1], E) == math.inf and matches(-E, E) == math.inf


@given(st.lists(st.tuples(cells(), st.floats(1e-12, 1e-1), st.floats(0.0, 0.7), st.integers(0, 5)),
                min_size=1, max_size=12))
def test_matches_many_equals_matches_pair_by_pair(items):
    """The batched net check (all faces' cells at once, by shape) gives each pair what
    :func:`matches` gives it alone, bit for bit: close nets, weights past the 1/2 limit,
    a non-positive weight, a non-finite point, a net of another shape."""
    nets, exact = [], []
    for (kind, R, r, us, vs, seed), dp, dw, flaw in items:
        E = expected_net(_frame(seed), R, r, us, vs, kind)
        rng = np.random.default_rng(seed)
        P = E[..., :3] / E[..., 3:] + rng.uniform(-1, 1, size=E.shape[:2] + (3,)) * dp * (R + abs(r))
        w = E[..., 3] * (1.0 + rng.uniform(-dw, dw, size=E.shape[:2]))
        N = np.concatenate([P * w[..., None], w[..., None]], axis=-1) * rng.uniform(0.5, 3.0)
        if flaw == 1:
            N[0, -1, 3] = -N[0, -1, 3]
        elif flaw == 2:
            N[-1, 0, 1] = np.nan
        elif flaw == 3:
            N = N[:, :1]
        nets.append(N)
        exact.append(E)
    want = np.array([matches(N, E) for N, E in zip(nets, exact)])
    got = matches_many(nets, exact)
    assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_bracket_tori_and_cylinders_get_the_certificate_and_planes_do_not(samples_dir):
    from ratess.api import resolve_tolerance
    from ratess.meshing import DEFAULT_SHARES, _Tessellator
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    ext = extract(load(str(samples_dir / "bracket.step")))
    tol = resolve_tolerance(ext.model, None, 1e-2)
    tess = _Tessellator(ext.model, tol, "best", dict(DEFAULT_SHARES))
    for plan in tess.plans:
        if plan.face.surface_type in ("torus", "cylinder"):
            assert len(plan.revolution) == len(plan.patches)  # extended and cut patches included
            assert all(v[4] < 1e-9 for v in plan.revolution.values())
        else:
            assert not plan.revolution
    off = _Tessellator(ext.model, tol, "best", dict(DEFAULT_SHARES, revolution=False))
    assert not any(p.revolution for p in off.plans)


@pytest.mark.parametrize("path,tol_rel", [("samples/bracket.step", 1e-2), ("samples/bracket.step", 1e-3),
                                          ("occt/bug28414_bug_toroidal_surface.stp", 1e-2),
                                          ("occt/bug32745_pmi1.stp", 1e-2)])
@pytest.mark.parametrize("native", [False, True])
def test_meshes_with_the_certificate_within_tol(samples_dir, corpus_dir, path, tol_rel, native, monkeypatch):
    """Certified, within tol by OCC's distances both ways, and fewer triangles than
    without the certificate on the NurbsConverted (rational) patches; kept in their own
    parameters (session 12) the polynomial patches' own bounds have no weight terms, and
    the certificate never costs triangles."""
    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ import topology
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure

    monkeypatch.setattr(topology, "NATIVE", native)
    root = samples_dir.parent if path.startswith("samples/") else corpus_dir
    ext = extract(load(str(root / path)))
    assert any(f.native for f in ext.model.faces) == native
    tol = resolve_tolerance(ext.model, None, tol_rel)
    res = tessellate(ext.model, tol)
    assert not res.problems and res.certified and res.bound <= tol * (1 + 1e-12)
    V, T, N, TF = res.combined()
    dev = measure(ext.original_faces, V, T, tol=tol).to_dict()
    assert dev["mesh_to_brep_max"] <= tol and dev["brep_to_mesh_max"] <= tol
    off = tessellate(ext.model, tol, shares={"revolution": False})
    assert off.certified
    if native:
        assert len(T) <= len(off.combined()[1])
    else:
        assert len(T) < len(off.combined()[1])


@pytest.mark.slow
def test_failed_triangulation_with_exact_seeds_falls_back(corpus_dir):
    """bug25013 at 1e-3: with the exact-derivative seeds the cylinder face 0's
    triangulation failed (a seed point on a degenerate part of its domain) and the face
    was left unmeshed (reported; benchmark run 12 measured the hole: B-rep -> mesh 450
    tol).  The face goes back to its own seeds once and is meshed; only the file's own
    two faces whose edge/surface mismatch exceeds the tolerance stay reported."""
    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    ext = extract(load(str(corpus_dir / "occt" / "bug25013_25013faces.stp")))
    tol = resolve_tolerance(ext.model, None, 1e-3)
    res = tessellate(ext.model, tol)
    assert res.faces[0].triangles > 0 and not res.faces[0].problems
    bad = [f for f in res.faces if f.problems]
    assert [f.index for f in bad] == [1, 6]
    assert all("exceeds the tolerance" in f.problems[0] for f in bad)


@given(st.integers(0, 10_000), st.integers(1, 8))
def test_all_native_rows_skip_the_arcs_with_the_same_values(seed, K):
    """Session 13: angle_bounds and _angle on rows that are all native return what the
    mixed path returns for native rows (theta' = 1, theta'' = 0, the angle itself), with
    the same shapes, without computing the arcs' values."""
    from ratess.steps.revolution import _angle, angle_bounds

    rng = np.random.default_rng(seed)
    a = rng.uniform(-3, 3, K)
    b = a + rng.uniform(0.1, 2.0, K)
    lo = a + rng.uniform(0, 0.5, K) * (b - a)
    hi = lo + rng.uniform(0, 0.5, K) * (b - a)
    nat = np.ones(K, dtype=bool)
    mixed = np.concatenate([nat, [False]])  # one arc row forces the general path
    d1, d2 = angle_bounds((a, b), lo, hi, nat)
    m1, m2 = angle_bounds((np.append(a, 0.0), np.append(b, 1.0)), np.append(lo, 0.2), np.append(hi, 0.4), mixed)
    assert d1.shape == d2.shape == (K,)
    assert np.array_equal(d1, m1[:K]) and np.array_equal(d2, m2[:K])
    got = _angle((a, b), lo, nat)
    want = _angle((np.append(a, 0.0), np.append(b, 1.0)), np.append(lo, 0.2), mixed)[:K]
    assert got.shape == (K,) and np.array_equal(got, want)
