"""The a-posteriori triangle certificate (``ratess.meshing._restricted_ratio``): the bounds
of a patch restricted to a triangle's parameter box.  These tests try to break it: the
tolerance is pushed down to the smallest value the certificate still accepts, and the
deviation between the surface and the triangle's fractional-linear interpolant is then
measured densely (with our evaluator, and with OCC's in one test)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.bezier import surface_eval_h
from ratess.brep import Patch, to_local
from ratess.meshing import _restricted_ratio


def _patch(seed: int, n: int, m: int, u_range=(2.0, 5.0), v_range=(-1.0, 0.5)) -> Patch:
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n + 1, m + 1, 3)) * 10.0
    w = rng.uniform(0.3, 3.0, size=(n + 1, m + 1))
    net = np.concatenate([P * w[..., None], w[..., None]], axis=-1)
    return Patch(net=net, u_range=u_range, v_range=v_range, span=(0, 0))


def _plan(p: Patch):
    return SimpleNamespace(patches=[p])


def _random_triangles(rng, p: Patch, T: int, size: float) -> np.ndarray:
    """Triangles inside the patch's cell, of about ``size`` (a fraction of the cell)."""
    (a, b), (c, d) = p.u_range, p.v_range
    lu, lv = b - a, d - c
    s = size * rng.uniform(0.2, 1.0, size=(T, 1, 1))
    base = rng.uniform(0.0, 1.0 - size, size=(T, 1, 2))
    tri = base + s * rng.uniform(0.0, 1.0, size=(T, 3, 2))
    return np.stack([a + lu * tri[..., 0], c + lv * tri[..., 1]], axis=-1)


def _max_deviation(p: Patch, tri: np.ndarray, k: int = 24) -> np.ndarray:
    """Dense max of |S(x) - L_T(x)| over each triangle (barycentric lattice of order k,
    plus random interior points).  ``tri (T, 3, 2)`` -> ``(T,)``."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    l1, l2 = i[keep] / k, j[keep] / k
    lam = np.stack([1.0 - l1 - l2, l1, l2], axis=1)  # (L, 3)
    rng = np.random.default_rng(0)
    r = rng.dirichlet(np.ones(3), size=64)
    lam = np.concatenate([lam, r])
    out = np.empty(len(tri))
    for t in range(len(tri)):
        x = lam @ tri[t]  # (L, 2)
        su = to_local(x[:, 0], *p.u_range)
        sv = to_local(x[:, 1], *p.v_range)
        S = surface_eval_h(p.net, su, sv)
        vs = surface_eval_h(p.net, to_local(tri[t, :, 0], *p.u_range), to_local(tri[t, :, 1], *p.v_range))
        wl = lam * vs[:, -1][None, :]  # l_i w_i
        L = (wl @ (vs[:, :-1] / vs[:, -1:])) / wl.sum(axis=1, keepdims=True)
        out[t] = np.linalg.norm(S[:, :-1] / S[:, -1:] - L, axis=1).max()
    return out


def _tightest_eps(plan, tri: np.ndarray, eps_hi: float) -> np.ndarray:
    """Per triangle, (about) the smallest eps the restricted certificate still accepts:
    bisection in log eps on ratio <= 1.  ``(T,)``; eps_hi must be accepted."""
    T = len(tri)
    patch = np.zeros(T, dtype=np.int64)
    lo = np.full(T, eps_hi * 1e-8)
    hi = np.full(T, eps_hi)
    assert np.all(_restricted_ratio(plan, patch, tri, hi) <= 1.0)
    for _ in range(30):
        mid = np.sqrt(lo * hi)
        ok = _restricted_ratio(plan, patch, tri, mid) <= 1.0
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    return hi


@given(st.integers(0, 10**6), st.integers(1, 4), st.integers(1, 4), st.sampled_from([0.02, 0.1, 0.4]))
def test_restricted_certificate_holds_densely(seed, n, m, size):
    p = _patch(seed, n, m)
    rng = np.random.default_rng(seed + 7)
    tri = _random_triangles(rng, p, 6, size)
    eps = _tightest_eps(_plan(p), tri, 1e6)
    dev = _max_deviation(p, tri)
    # the certificate at eps proves dev <= eps (a hair of rounding in the evaluations)
    assert np.all(dev <= eps * (1 + 1e-9) + 1e-12), (dev / eps).max()


def test_restricted_certificate_against_occ():
    """The same break attempt, with the surface evaluated by OCC (Geom_BezierSurface)."""
    oracle = pytest.importorskip("ratess.occ.oracle")
    p = _patch(12345, 3, 3)
    rng = np.random.default_rng(5)
    tri = _random_triangles(rng, p, 10, 0.15)
    eps = _tightest_eps(_plan(p), tri, 1e6)
    k = 16
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    lam = np.stack([1.0 - (i[keep] + j[keep]) / k, i[keep] / k, j[keep] / k], axis=1)
    worst = 0.0
    for t in range(len(tri)):
        x = lam @ tri[t]
        su = to_local(x[:, 0], *p.u_range)
        sv = to_local(x[:, 1], *p.v_range)
        S = oracle.occ_surface_derivs(p.net, su, sv)[0]  # OCC's point
        vu = to_local(tri[t, :, 0], *p.u_range)
        vv = to_local(tri[t, :, 1], *p.v_range)
        V = oracle.occ_surface_derivs(p.net, vu, vv)[0]
        w = surface_eval_h(p.net, vu, vv)[:, -1]  # the vertex weights of the interpolant
        wl = lam * w[None, :]
        L = (wl @ V) / wl.sum(axis=1, keepdims=True)
        worst = max(worst, float((np.linalg.norm(S - L, axis=1) / eps[t]).max()))
    assert worst <= 1.0 + 1e-7, worst


def test_flat_faces_are_planes_and_keep_the_bound(samples_dir):
    """The flat-face budget (a larger sliver share) goes to the planes of the bracket and
    to no curved face, and the certified bound of every face stays within tol."""
    import ratess
    from ratess.meshing import DEFAULT_SHARES, _Tessellator

    conv = ratess.convert(samples_dir / "bracket.step", tol_rel=1e-3)
    model, tol = conv.model, conv.result.tol
    tess = _Tessellator(model, tol, "best", dict(DEFAULT_SHARES))
    flat = {p.face.surface_type for p in tess.plans if p.flat}
    curved = {p.face.surface_type for p in tess.plans if not p.flat}
    assert flat == {"plane"}
    assert "plane" not in curved and curved
    assert conv.result.certified and conv.result.bound <= tol * (1 + 1e-12)
    assert all(f.bound <= tol * (1 + 1e-12) for f in conv.result.faces if f.triangles)
