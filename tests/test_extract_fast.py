"""The faster read/extract paths give bit-identical results to the code they replaced.

Each optimized function of ``ratess.occ.topology`` / ``ratess.occ.read`` is compared with a
naive reference (the previous code, kept here as a private function, or in the module as
``_eval_pieces_reference``) on the inputs it receives while extracting real sample files
(recorded once per session), and on hand-made edge cases.  Equality is exact
(``np.array_equal`` / ``==`` on floats), not approximate.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

OCP = pytest.importorskip("OCP")

from OCP.BRep import BRep_Tool  # noqa: E402
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface  # noqa: E402
from OCP.gp import gp_Pnt  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE  # noqa: E402
from OCP.TopExp import TopExp  # noqa: E402
from OCP.TopoDS import TopoDS, TopoDS_Vertex  # noqa: E402

from ratess import bezier, native  # noqa: E402
import dataclasses  # noqa: E402

from ratess.brep import BezierCurvePiece, PiecewiseCurve, from_local  # noqa: E402
from ratess.errors import InvalidInputError  # noqa: E402
from ratess.occ import read as rd  # noqa: E402
from ratess.occ import topology as topo  # noqa: E402

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
#: small samples covering planes, cylinders, cones, tori, spheres, B-splines, instances
FILES = ["bracket.step", "assembly.step", "freeform.step", "vase.step", "torus.step", "sphere.step"]


# ----------------------------------------------------------------------------- references
# (the code before the speed-up, unchanged but for names)


def _ref_check_curve(curve, pc, first, last, dim, tol):
    t0 = np.array([p.t0 for p in pc.pieces])
    t1 = np.array([p.t1 for p in pc.pieces])
    t = np.concatenate([(t0[:, None] + topo._CHECK_S[None, :] * (t1 - t0)[:, None]).ravel(),
                        np.linspace(first, last, 7)])
    t = bezier._uclip(t, first, last)
    ours = topo._eval_pieces_reference(pc, t)
    if dim == 3:
        occ = np.array([topo._xyz(curve.Value(float(x))) for x in t])
    else:
        occ = np.array([curve.Value(float(x)).Coord() for x in t])
    return float(np.max(np.linalg.norm(ours - occ, axis=1)))


def _ref_use_deviation(edge, face, surface, c2d, n=17, ends_only=False):
    tol = BRep_Tool.Tolerance_s(edge)
    first, last = BRep_Tool.Range_s(edge, face)
    if ends_only:
        c3d = BRep_Tool.Curve_s(edge, 0.0, 0.0)
        ends = [surface.Value(*c2d.Value(t).Coord()).Distance(c3d.Value(t)) for t in (first, last)]
        mag = max(abs(x) for t in (first, last) for x in c3d.Value(t).Coord())
        return max(0.0, *ends), tol, mag
    if BRep_Tool.Degenerated_s(edge):
        v1, v2 = TopoDS_Vertex(), TopoDS_Vertex()
        TopExp.Vertices_s(edge, v1, v2)
        if v1.IsNull():
            return math.nan, tol
        pole = BRep_Tool.Pnt_s(v1)

        def ref(t):
            return pole
    else:
        c3d = BRep_Tool.Curve_s(edge, 0.0, 0.0)
        if c3d is None:
            return math.nan, tol

        def ref(t):
            return c3d.Value(t)
    worst = 0.0
    for t in np.linspace(first, last, n):
        uv = c2d.Value(float(t))
        worst = max(worst, surface.Value(uv.X(), uv.Y()).Distance(ref(float(t))))
    return worst, tol


def _ref_check_patches(surface, patches, affine=False):
    s = np.array([0.0, 1.0]) if affine else np.array([0.0, 0.5, 1.0, 0.25, 0.75])
    uu, vv = np.meshgrid(s, s, indexing="ij")
    uu, vv = uu.ravel(), vv.ravel()
    worst = 0.0
    for p in patches:
        ours = bezier.surface_eval(p.net, uu, vv)
        u = from_local(uu, *p.u_range)
        v = from_local(vv, *p.v_range)
        occ = np.array([topo._xyz(surface.Value(float(a), float(b))) for a, b in zip(u, v)])
        worst = max(worst, float(np.max(np.linalg.norm(ours - occ, axis=1))))
    return worst


def _ref_multiplicities(breaks, knots, mults, ptol):
    knots = np.asarray(knots)
    out = []
    for b in breaks:
        k = int(np.argmin(np.abs(knots - b)))
        out.append(int(mults[k]) if abs(knots[k] - b) <= ptol else 0)
    return out


def _ref_knot_continuity(bs, breaks, ptol):
    deg = bs.Degree()
    knots = np.array([bs.Knot(i) for i in range(1, bs.NbKnots() + 1)])
    mults = [bs.Multiplicity(i) for i in range(1, bs.NbKnots() + 1)]
    inner = np.asarray(breaks[1:-1], dtype=np.float64)
    if not len(inner):
        return []
    nearest = np.argmin(np.abs(knots[None, :] - inner[:, None]), axis=1)
    return [deg - mults[k] if abs(knots[k] - b) <= ptol else deg for b, k in zip(inner, nearest.tolist())]


def _ref_bezier_arcs(bs, dim):
    """OCC's own converter, arc by arc (the code before session 26): the nets and knots."""
    from OCP.collections import Array1_double
    from OCP.Geom2dConvert import Geom2dConvert_BSplineCurveToBezierCurve
    from OCP.GeomConvert import GeomConvert_BSplineCurveToBezierCurve

    conv = (GeomConvert_BSplineCurveToBezierCurve if dim == 3 else Geom2dConvert_BSplineCurveToBezierCurve)(bs)
    arr = Array1_double(1, conv.NbArcs() + 1)
    conv.Knots(arr)
    return _ref_curve_nets(conv, dim), [arr.Value(i) for i in range(1, conv.NbArcs() + 2)], conv


def _ref_curve_nets(conv, dim):
    nets = []
    for k in range(1, conv.NbArcs() + 1):
        arc = conv.Arc(k)
        rows = []
        for i in range(1, arc.NbPoles() + 1):
            w = arc.Weight(i)
            c = arc.Pole(i).Coord()
            rows.append(tuple(x * w for x in c) + (w,))
        nets.append(np.array(rows, dtype=np.float64).reshape(-1, dim + 1))
    return nets


def _ref_surface_net(patch):
    nu, nv = patch.NbUPoles(), patch.NbVPoles()
    net = np.empty((nu, nv, 4))
    for i in range(1, nu + 1):
        for j in range(1, nv + 1):
            w = patch.Weight(i, j)
            p = patch.Pole(i, j)
            net[i - 1, j - 1] = (p.X() * w, p.Y() * w, p.Z() * w, w)
    return net


def _ref_bezier_patches(bs):
    """OCC's own converter, patch by patch (the code before session 27): ``{(i, j): net}``
    (0-based) and the knots."""
    from OCP.collections import Array1_double
    from OCP.GeomConvert import GeomConvert_BSplineSurfaceToBezierSurface

    conv = GeomConvert_BSplineSurfaceToBezierSurface(bs)
    knots = []
    for n, get in ((conv.NbUPatches(), conv.UKnots), (conv.NbVPatches(), conv.VKnots)):
        arr = Array1_double(1, n + 1)
        get(arr)
        knots.append([arr.Value(i) for i in range(1, n + 2)])
    nets, rational = {}, {}
    for i in range(conv.NbUPatches()):
        for j in range(conv.NbVPatches()):
            patch = conv.Patch(i + 1, j + 1)
            nets[(i, j)] = _ref_surface_net(patch)
            rational[(i, j)] = patch.IsURational() or patch.IsVRational()
    return nets, knots, rational


def _same_patches(bs) -> tuple[int, int]:
    """Assert that ``topology._BezierPatches(bs)`` gives the converter's patches and knots
    bit for bit, every patch asked at once and one at a time; (rational, plain) counts."""
    ref, (uk, vk), rational = _ref_bezier_patches(bs)
    got = topo._BezierPatches(bs)
    assert got.u_knots == uk and got.v_knots == vk
    nets = got.nets(set(ref))
    assert set(nets) == set(ref)
    for key, net in ref.items():
        assert nets[key].dtype == np.float64 and nets[key].tobytes() == net.tobytes(), key
        assert got.nets([key])[key].tobytes() == net.tobytes()
    return sum(rational.values()), len(ref) - sum(rational.values())


def _ref_bad_point(p):
    xyz = (p.X(), p.Y(), p.Z())
    return not all(abs(c) <= rd.MAX_COORDINATE for c in xyz)


def _ref_analytic_radius(adaptor):
    kind = adaptor.GetType().name
    if kind == "GeomAbs_Cylinder":
        return adaptor.Cylinder().Radius()
    if kind == "GeomAbs_Sphere":
        return adaptor.Sphere().Radius()
    if kind == "GeomAbs_Torus":
        return adaptor.Torus().MinorRadius()
    if kind == "GeomAbs_Circle":
        return adaptor.Circle().Radius()
    if kind == "GeomAbs_Ellipse":
        e = adaptor.Ellipse()
        return min(e.MajorRadius(), e.MinorRadius())
    return None


# ----------------------------------------------------------------------------- recording


NAMES = ["_curves_to_pieces", "use_deviation", "_check_patches", "_multiplicities", "_knot_continuity",
         "_bezier_arcs", "_BezierPatches"]


@pytest.fixture(scope="module")
def recorded():
    """Inputs (and outputs) of the optimized functions while extracting the samples."""
    rec: dict[str, list] = {n: [] for n in NAMES}
    docs = []
    mp = pytest.MonkeyPatch()
    try:
        for name in NAMES:
            f = getattr(topo, name)

            def wrapper(*a, _f=f, _n=name, **k):
                out = _f(*a, **k)
                rec[_n].append((a, k, out))
                return out

            mp.setattr(topo, name, wrapper)
        # the checks a proof makes unnecessary (conics, analytic patches: session 27)
        # are made here, so that the checks' tests see those curves and patches too
        mp.setattr(topo, "_exact_conic", lambda *a: False)
        mp.setattr(topo, "_native_proven", lambda *a: False)
        for name in FILES:
            doc = rd.load(SAMPLES / name)
            docs.append((doc, topo.extract(doc)))
        # freeform's and the vase's parts NurbsConverted as before session 14 (kept in
        # their own parameters now): freeform's lines become degree-1 B-splines and the
        # vase's circles rational ones, the polynomial and rational nets compared below
        mp.setattr(topo, "NATIVE", False)
        for name in ("freeform.step", "vase.step"):
            topo.extract(rd.load(SAMPLES / name))
    finally:
        mp.undo()
    for n in NAMES:
        assert rec[n], f"{n} was never called on the samples"
    return rec, docs


# ----------------------------------------------------------------------------- tests


def test_linspace_matches_numpy():
    rng = np.random.default_rng(5)
    cases = [(0.0, 1.0), (-3.5, 2.25), (1e-300, 2e-300), (5e-324, 1e-323), (0.0, 5e-324),
             (-1e12, 1e12), (math.pi, 2 * math.pi), (1.0, 1.0 + 2.0**-52)]
    cases += [tuple(sorted(rng.normal(scale=10.0 ** rng.integers(-8, 8), size=2))) for _ in range(200)]
    for num, ramp in ((7, topo._RAMP7), (17, topo._RAMP17)):
        for a, b in cases:
            assert np.array_equal(topo._linspace(a, b, ramp), np.linspace(a, b, num)), (a, b, num)


def test_eval_pieces_matches_reference_on_sample_curves(recorded):
    rec, docs = recorded
    rng = np.random.default_rng(1)
    n = 0
    for _, ex in docs:
        curves = [e.curve for e in ex.model.edges if e.curve is not None]
        curves += [u.pcurve for f in ex.model.faces for lp in f.loops for u in lp.uses]
        for pc in curves:
            a, b = pc.t_range
            t = np.concatenate([pc.breaks, rng.uniform(a, b, 9), [a - 0.1 * (b - a), b + 0.1 * (b - a)]])
            assert np.array_equal(topo._eval_pieces(pc, t), topo._eval_pieces_reference(pc, t))
            n += 1
    assert n > 100


def test_eval_pieces_matches_reference_on_odd_nets():
    rng = np.random.default_rng(2)
    raised = 0
    for _ in range(200):
        k = int(rng.integers(1, 4))
        degs = [int(rng.integers(1, 5))] * k if rng.random() < 0.7 else [int(rng.integers(1, 5)) for _ in range(k)]
        br = np.cumsum(rng.uniform(0.1, 2.0, k + 1))
        pieces = []
        for j, d in enumerate(degs):
            net = rng.normal(size=(d + 1, 3))
            net[:, -1] = rng.uniform(0.2, 3.0, d + 1)
            pieces.append(BezierCurvePiece(float(br[j]), float(br[j + 1]), net))
        pc = PiecewiseCurve(pieces, [])
        t = rng.uniform(br[0] - 0.2, br[-1] + 0.2, int(rng.integers(1, 30)))
        assert np.array_equal(topo._eval_pieces(pc, t), topo._eval_pieces_reference(pc, t))
        # a non-positive weight: both raise alike when a point falls on that piece
        pieces[int(rng.integers(k))].net[0, -1] = -1.0
        outs = []
        for f in (topo._eval_pieces, topo._eval_pieces_reference):
            try:
                outs.append(f(pc, t))
            except InvalidInputError as exc:
                outs.append(str(exc))
        assert type(outs[0]) is type(outs[1])
        assert outs[0] == outs[1] if isinstance(outs[0], str) else np.array_equal(outs[0], outs[1])
        raised += isinstance(outs[0], str)
    assert raised > 20


def test_check_curve_matches_reference(recorded):
    """_check_curve (the general path of the checks) against the code before its
    speed-up, bit for bit, on every curve the extraction of the samples converted (since
    session 13 the batched paths take all of them, so it is called here directly)."""
    rec, _ = recorded
    n = 0
    for (jobs, dim, ptol), k, out in rec["_curves_to_pieces"]:
        for (curve, first, last, tol) in jobs:
            pc, _, _ = topo._pieces_unchecked(curve, first, last, dim, ptol)
            if pc is not None:
                assert topo._check_curve(curve, pc, first, last, dim, tol) == _ref_check_curve(curve, pc, first, last,
                                                                                                dim, tol)
                n += 1
    assert n > 100


def _occ_params(first, last, n=17):
    """``BRepLib_ValidateEdge``'s parameters (its equal-parameter mode, n - 1 intervals)."""
    return [((n - 1 - i) * first + i * last) / (n - 1) for i in range(n)]


def test_use_deviation_matches_reference(recorded):
    """``use_deviation`` against OCC's points asked for one at a time: bit for bit at the
    ends of an affine use and on a degenerate edge (the same calls); elsewhere
    ``BRepLib_ValidateEdge`` measures, reporting 1.00001 times its largest distance, at
    the same parameters up to rounding and through OCC's adaptors (an isoline of an
    elementary surface is evaluated as the 3D line or circle it is): equal to 1.00001
    times the one-at-a-time value at its parameters, to rounding of the coordinates and
    of the parameter (``|t|`` times the speed)."""
    rec, _ = recorded
    n_affine = n_checked = 0
    eps = np.finfo(float).eps
    for a, k, out in rec["use_deviation"]:
        edge, face, surface, c2d = a[:4]
        ref = _ref_use_deviation(*a[:4])
        assert out[1] == ref[1]
        again = topo.use_deviation(*a[:4])  # without the face's shared adaptor
        assert again == out or (math.isnan(again[0]) and math.isnan(out[0]))
        c3d = None if BRep_Tool.Degenerated_s(edge) else BRep_Tool.Curve_s(edge, 0.0, 0.0)
        if c3d is None:
            assert out == ref or (math.isnan(out[0]) and math.isnan(ref[0]))
        elif topo._affine_use(c3d, surface, c2d):
            # measured at the two ends (exact for an affine difference): the 17-point
            # value is no larger, up to rounding of the coordinates
            d2, tol2, mag = _ref_use_deviation(*a[:4], ends_only=True)
            assert out == (d2, tol2)
            assert ref[0] <= d2 + 1e-12 * (1.0 + mag), (ref, d2, mag)
            n_affine += 1
        else:
            first, last = BRep_Tool.Range_s(edge, face)
            ts = _occ_params(first, last)
            p = [c3d.Value(t) for t in ts]
            worst = max(0.0, *(surface.Value(*c2d.Value(t).Coord()).Distance(q) for t, q in zip(ts, p)))
            mag = max(abs(x) for q in p for x in q.Coord())
            speed = max(p[i + 1].Distance(p[i]) for i in range(16)) / max(last - first, 1e-300)
            room = 1e-12 * (1.0 + mag) + 64 * eps * max(abs(first), abs(last)) * speed
            assert abs(out[0] - 1.00001 * worst) <= room, (out, worst, mag, speed)
            assert out[0] >= 1.00001 * ref[0] - room - 64 * eps * max(abs(first), abs(last)) * speed
            n_checked += 1
    assert 0 < n_affine and n_checked > 100  # both paths were taken


def test_check_patches_matches_reference(recorded):
    rec, _ = recorded
    for a, k, out in rec["_check_patches"]:
        assert out == _ref_check_patches(*a, **k)


def test_plane_patches_deviate_most_at_their_corners(recorded):
    """A plane's patch is checked at its 4 corners only (session 25): their value is the
    largest of the 25 points checked before, to rounding, on every plane face of the
    samples (the difference of two affine maps is affine, so its norm is largest at a
    corner); every such patch is of degree (1, 1) with unit weights, so it cannot bend
    between its corners where they would not see it; and a patch with a corner moved
    off the plane is caught."""
    from OCP.Geom import Geom_Plane

    rec, _ = recorded
    n = 0
    for a, k, out in rec["_check_patches"]:
        if not k.get("affine"):
            continue
        surface, patches = a
        assert isinstance(topo._unwrap_surface(surface), Geom_Plane)
        size = max(1.0, max(float(np.abs(p.net[..., :-1]).max()) for p in patches))
        assert _ref_check_patches(surface, patches) <= out + 1e-13 * size
        for p in patches:
            assert p.net.shape == (2, 2, 4) and (p.net[..., -1] == 1.0).all()
        moved = [dataclasses.replace(patches[0], net=patches[0].net.copy())]
        moved[0].net[1, 1, :3] += 1e-3 * size
        assert topo._check_patches(surface, moved, affine=True) >= 0.9e-3 * size
        n += 1
    assert n >= 10  # bracket's and assembly's planes


def test_check_patches_invalid_net_raises_as_before():
    from OCP.Geom import Geom_Plane
    from OCP.gp import gp_Ax3

    net = np.zeros((2, 2, 4))
    net[..., -1] = 1.0
    net[0, 0, -1] = 0.0
    patch = topo.Patch(net, (0.0, 1.0), (0.0, 1.0), (0, 0))
    surf = Geom_Plane(gp_Ax3())
    with pytest.raises(InvalidInputError) as e1:
        topo._check_patches(surf, [patch])
    with pytest.raises(InvalidInputError) as e2:
        _ref_check_patches(surf, [patch])
    assert str(e1.value) == str(e2.value)


def test_multiplicities_and_continuity_match_reference(recorded):
    rec, _ = recorded
    for a, k, out in rec["_multiplicities"]:
        assert out == _ref_multiplicities(*a, **k)
    for a, k, out in rec["_knot_continuity"]:
        assert out == _ref_knot_continuity(*a, **k)


def test_nets_match_reference(recorded):
    rec, _ = recorded
    for dim in (2, 3):
        rational = plain = 0
        for a, k, out in rec["_bezier_arcs"]:
            if a[1] != dim:
                continue
            ref_nets, ref_knots, conv = _ref_bezier_arcs(*a)
            nets, knots = out
            assert knots == ref_knots
            assert len(nets) == len(ref_nets) and all(np.array_equal(x, y) for x, y in zip(nets, ref_nets))
            for i in range(1, conv.NbArcs() + 1):
                if conv.Arc(i).IsRational():
                    rational += 1
                else:
                    plain += 1
        assert rational and plain  # both branches were compared
    rational = plain = 0
    for a, k, out in rec["_BezierPatches"]:
        r, p = _same_patches(a[0])
        rational += r
        plain += p
    assert rational and plain  # both kinds of patch were compared


def test_pcurve_cache_shares_read_only_curves(recorded):
    """assembly.step has located instances of one part: their pcurves come from the cache,
    equal to a fresh conversion; the uses of one pcurve share its curve, whose nets are
    read-only (no use can change what another sees)."""
    _, docs = recorded
    doc, ex = docs[FILES.index("assembly.step")]
    assert len({rd.face_key(p.shape) for p in doc.parts}) < len(doc.parts)
    uses = [u for f in ex.model.faces for lp in f.loops for u in lp.uses]
    curves = {id(u.pcurve): u.pcurve for u in uses}
    assert len(curves) < len(uses)  # shared
    for pc in curves.values():
        for p in pc.pieces:
            assert not p.net.flags.writeable
            with pytest.raises(ValueError):
                p.net[0, 0] = 0.0
    # the same model without the cache (every pcurve converted anew)
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(topo, "_pcurve_pieces", lambda c2d, f, l, tol, ptol, cache: topo.curve_to_pieces(c2d, f, l, 2, tol, ptol))
        fresh = topo.extract(doc).model
    finally:
        mp.undo()
    assert len(fresh.faces) == len(ex.model.faces)
    for fa, fb in zip(ex.model.faces, fresh.faces):
        assert fa.problems == fb.problems
        ua = [u for lp in fa.loops for u in lp.uses]
        ub = [u for lp in fb.loops for u in lp.uses]
        assert [(u.edge, u.reversed, u.pcurve.continuity) for u in ua] == [(u.edge, u.reversed, u.pcurve.continuity) for u in ub]
        for x, y in zip(ua, ub):
            assert [(p.t0, p.t1) for p in x.pcurve.pieces] == [(p.t0, p.t1) for p in y.pcurve.pieces]
            assert all(np.array_equal(p.net, q.net) for p, q in zip(x.pcurve.pieces, y.pcurve.pieces))


def test_bad_point_matches_reference():
    m = rd.MAX_COORDINATE
    vals = [0.0, -0.0, 1.0, m, -m, np.nextafter(m, math.inf), -np.nextafter(m, math.inf), math.inf, -math.inf, math.nan]
    for x in vals:
        for y in vals[:5] + [math.nan]:
            for z in (0.0, math.nan, m, math.inf):
                p = gp_Pnt(x, y, z)
                assert rd._bad_point(p) == _ref_bad_point(p)


def test_analytic_radius_matches_reference(recorded):
    _, docs = recorded
    n = 0
    kinds = set()
    for doc, _ in docs:
        for part in doc.parts:
            for f in rd._unique(part.shape, TopAbs_FACE, TopoDS.Face):
                a = BRepAdaptor_Surface(f, True)
                assert rd._analytic_radius(a) == _ref_analytic_radius(a)
                kinds.add(a.GetType().name)
                n += 1
            for e in rd._unique(part.shape, TopAbs_EDGE, TopoDS.Edge):
                if BRep_Tool.Degenerated_s(e) or BRep_Tool.Curve_s(e, 0.0, 0.0) is None:
                    continue
                a = BRepAdaptor_Curve(e)
                assert rd._analytic_radius(a) == _ref_analytic_radius(a)
                kinds.add(a.GetType().name)
                n += 1
    # both enum types, with members of equal value (circle/cylinder, ellipse/cone...)
    assert {"GeomAbs_Cylinder", "GeomAbs_Circle", "GeomAbs_Torus", "GeomAbs_Sphere"} <= kinds


def _bernstein_stacked(n: int, t: np.ndarray) -> np.ndarray:
    """The previous ``bezier._bernstein``: the same recursion, assembled by np.stack."""
    s = 1.0 - t
    cols = [np.ones(t.shape[0])]
    for k in range(1, n + 1):
        new = [s * cols[0]]
        for i in range(1, k):
            new.append(s * cols[i] + t * cols[i - 1])
        new.append(0.0 + t * cols[k - 1])
        cols = new
    return np.stack(cols, axis=1)


def test_bernstein_and_row_norm_match_numpy():
    rng = np.random.default_rng(3)
    for n in range(0, 9):
        for T in (1, 2, 5, 13, 40):
            t = rng.uniform(-0.2, 1.2, T)
            t[0] = -0.0 if T > 1 else t[0]
            got = bezier._bernstein(n, t)
            ref = _bernstein_stacked(n, t)
            assert np.array_equal(got, ref) and np.array_equal(np.signbit(got), np.signbit(ref))
            assert got.flags.c_contiguous
    for shape in ((1, 2), (7, 2), (13, 3), (25, 3)):
        d = rng.normal(scale=10.0 ** rng.integers(-12, 6), size=shape)
        assert topo._max_row_norm(d) == float(np.max(np.linalg.norm(d, axis=1)))
    d = np.array([[0.0, np.nan], [1.0, 2.0]])
    assert math.isnan(topo._max_row_norm(d)) and math.isnan(float(np.max(np.linalg.norm(d, axis=1))))


def _same(a, b) -> bool:
    """Exact equality of plain-data models (dataclasses, lists, arrays, floats)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return type(a) is type(b) and a == b


def test_check_curves_matches_check_curve(recorded):
    """The batched check against the previous per-curve code on every curve of the
    samples: one-piece curves take the batched path and give its values bit for bit;
    curves of several pieces of one shape take _check_pieces_many (session 13), whose
    points are the same up to rounding, so their values agree to 1e-13 of the curve's
    size."""
    rec, _ = recorded
    n_batched = n_multi = 0
    for (jobs, dim, ptol), k, out in rec["_curves_to_pieces"]:
        items, refs = [], []
        for (curve, first, last, tol) in jobs:
            pc, _, _ = topo._pieces_unchecked(curve, first, last, dim, ptol)
            if pc is not None:
                items.append((curve, pc, first, last))
                refs.append(_ref_check_curve(curve, pc, first, last, dim, tol))
        got = topo._check_curves(items, dim)
        assert len(got) == len(refs)
        for (curve, pc, _, _), a, b in zip(items, got, refs):
            if len(pc.pieces) == 1:
                assert a == b
                n_batched += 1
            else:
                size = max(1.0, max(float(np.abs(p.net[:, :-1] / p.net[:, -1:]).max()) for p in pc.pieces))
                assert abs(a - b) <= 1e-13 * size
                n_multi += 1
    assert n_batched > 100 and n_multi > 10



def test_check_pieces_evaluates_repeated_parameters_once(recorded):
    """_check_pieces_valid asks OCC once per run of equal sample parameters (a piece's
    last sample is usually the next piece's first, session 18) and gives the value of
    asking at every parameter (to rounding: the reference here evaluates the pieces as
    _eval_pieces does, which agrees with the batched contraction to 1e-13)."""
    rec, _ = recorded
    calls = {"all": 0, "asked": 0}
    n_repeats = 0

    class Counting:  # curve.D0 (what _occ_points asks), counted
        def __init__(self, c):
            self.c = c

        def D0(self, x, p):  # noqa: N802 (OCC's name)
            calls["asked"] += 1
            return self.c.D0(x, p)

    for (jobs, dim, ptol), k, out in rec["_curves_to_pieces"]:
        for (curve, first, last, tol) in jobs:
            pc, _, _ = topo._pieces_unchecked(curve, first, last, dim, ptol)
            if pc is None or len(pc.pieces) < 2 or len({p.net.shape for p in pc.pieces}) != 1:
                continue
            breaks, t1s, _ = pc.piece_table()
            t0s = breaks[:-1]
            tp = t0s[:, None] + topo._CHECK_S[None, :] * (t1s - t0s)[:, None]
            t = topo.bezier._uclip(np.concatenate([tp.ravel(), topo._linspace(first, last, topo._RAMP7)]), first, last)
            n_repeats += int((t[1:] == t[:-1]).sum())
            # every parameter asked, as before session 18
            ours = topo._eval_pieces(pc, t)
            want = topo._max_row_norm(ours - np.array([curve.Value(x).Coord() for x in t.tolist()]))

            got = topo._check_pieces_valid([(Counting(curve), pc, first, last)], pc.pieces[0].net.shape)[0]
            calls["all"] += len(t)
            size = max(1.0, max(float(np.abs(p.net[:, :-1] / p.net[:, -1:]).max()) for p in pc.pieces))
            assert abs(got - want) <= 1e-13 * size
    assert n_repeats > 10 and calls["asked"] == calls["all"] - n_repeats


def test_lines_need_no_sampled_check(recorded):
    """The pieces of a line are not checked at sample parameters (session 25,
    ``topology._exact_line``): on every line of the samples the check that was skipped
    stays within its tolerance, by rounding only (8e-15 of the line's size)."""
    rec, _ = recorded
    n = 0
    for (jobs, dim, ptol), k, out in rec["_curves_to_pieces"]:
        for (curve, first, last, tol), got in zip(jobs, out):
            pc, _, base = topo._pieces_unchecked(curve, first, last, dim, ptol)
            if not topo._exact_line(base, dim):
                continue
            assert got[1] == [] and len(pc.pieces) == 1 and pc.pieces[0].net.shape == (2, dim + 1)
            size = max(1.0, float(np.abs(pc.pieces[0].net[:, :-1]).max()))
            err = _ref_check_curve(curve, pc, first, last, dim, tol)
            assert err <= tol and err <= 1e-15 * size * 8
            n += 1
    assert n > 50


def _random_bspline(data, dim):
    """A B-spline curve drawn by hypothesis: degree 1-5, up to 6 inner knots of any
    multiplicity up to the degree, plain or rational (random weights, or weights equal
    but on a few poles, so that some arcs are rational and others not), clamped or
    periodic; None where OCC refuses the data."""
    from OCP.collections import Array1_double, Array1_gp_Pnt, Array1_gp_Pnt2d, Array1_int
    from OCP.Geom import Geom_BSplineCurve
    from OCP.Geom2d import Geom2d_BSplineCurve
    from OCP.gp import gp_Pnt2d

    d = data.draw(st.integers(1, 5), label="degree")
    inner = data.draw(st.lists(st.integers(1, d), max_size=6), label="inner multiplicities")
    periodic = data.draw(st.booleans(), label="periodic")
    steps = data.draw(st.lists(st.floats(0.01, 10.0), min_size=len(inner) + 1, max_size=len(inner) + 1))
    knots = list(np.cumsum([data.draw(st.floats(-100.0, 100.0))] + steps))
    if periodic:
        end = data.draw(st.integers(1, d), label="end multiplicity")
        mults = [end, *inner, end]
        n = sum(mults) - end
    else:
        mults = [d + 1, *inner, d + 1]
        n = sum(mults) - d - 1
    if n < 2 or (periodic and n <= d):
        return None
    coord = st.floats(-1e3, 1e3, allow_nan=False)
    poles = [[data.draw(coord) for _ in range(dim)] for _ in range(n)]
    kind = data.draw(st.sampled_from(["plain", "random", "mostly equal"]), label="weights")
    if kind == "random":
        weights = [data.draw(st.floats(0.1, 10.0)) for _ in range(n)]
    else:
        weights = [2.5] * n
        for i in data.draw(st.lists(st.integers(0, n - 1), max_size=2)):
            weights[i] = data.draw(st.floats(0.1, 10.0))
    P = (Array1_gp_Pnt if dim == 3 else Array1_gp_Pnt2d)(1, n)
    for i, c in enumerate(poles, 1):
        P.SetValue(i, gp_Pnt(*c) if dim == 3 else gp_Pnt2d(*c))
    K, M, W = Array1_double(1, len(knots)), Array1_int(1, len(knots)), Array1_double(1, n)
    for i, (k, m) in enumerate(zip(knots, mults), 1):
        K.SetValue(i, float(k))
        M.SetValue(i, m)
    for i, w in enumerate(weights, 1):
        W.SetValue(i, w)
    cls = Geom_BSplineCurve if dim == 3 else Geom2d_BSplineCurve
    try:
        return cls(P, K, M, d, periodic) if kind == "plain" else cls(P, W, K, M, d, periodic)
    except Exception as exc:  # OCC's refusal, of whichever class (read.is_occ_error)
        if not rd.is_occ_error(exc):
            raise
        return None


@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_bezier_arcs_are_occs_converter(dim, data):
    """:func:`topology._bezier_arcs` (session 26: OCC's converter's steps on one copy, its
    poles read once) gives the nets and knots of OCC's converter arc by arc, bit for bit,
    on random B-spline curves: any degree up to 5, inner knots of any multiplicity,
    periodic or not, plain, rational, or rational with arcs of equal weights (which the
    converter's Bézier arcs make non-rational)."""
    bs = _random_bspline(data, dim)
    assume(bs is not None)
    nets, knots = topo._bezier_arcs(bs, dim)
    ref_nets, ref_knots, _ = _ref_bezier_arcs(bs, dim)
    assert knots == ref_knots
    assert len(nets) == len(ref_nets)
    for a, b in zip(nets, ref_nets):
        assert a.shape == b.shape and np.array_equal(a, b)


@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_occ_points_are_occs_values(dim, data):
    """:func:`topology._occ_points` (session 29: ``D0`` into one point object) gives
    ``curve.Value(t).Coord()`` bit for bit, on random B-spline curves (plain, rational,
    periodic) and their trimmed and offset forms, at parameters inside and beyond the
    knot range; so do :func:`topology._occ_surface_points` and ``Value`` on an extrusion
    of the curve."""
    from OCP.Geom import (
        Geom_OffsetCurve,
        Geom_SurfaceOfLinearExtrusion,
        Geom_TrimmedCurve,
    )
    from OCP.Geom2d import Geom2d_OffsetCurve, Geom2d_TrimmedCurve
    from OCP.gp import gp_Dir

    def bits(pts):  # bit for bit, NaN too
        return np.array(pts, dtype=np.float64).tobytes()

    bs = _random_bspline(data, dim)
    assume(bs is not None)
    a, b = bs.FirstParameter(), bs.LastParameter()
    t = data.draw(st.lists(st.floats(a - 0.5 * (b - a), b + 0.5 * (b - a)), min_size=1, max_size=20))
    t += [a, b, 0.5 * (a + b)]
    kind = data.draw(st.sampled_from(["plain", "trimmed", "offset"]), label="curve")
    curve = bs
    try:
        if kind == "trimmed":
            curve = (Geom_TrimmedCurve if dim == 3 else Geom2d_TrimmedCurve)(bs, a + 0.25 * (b - a), b)
        elif kind == "offset":
            curve = (Geom_OffsetCurve(bs, 0.5, gp_Dir(0.0, 0.0, 1.0)) if dim == 3
                     else Geom2d_OffsetCurve(bs, 0.5))
        expected = [curve.Value(x).Coord() for x in t]
    except Exception as exc:  # OCC refuses the offset of a C0 curve (read.is_occ_error)
        if not rd.is_occ_error(exc):
            raise
        assume(False)
    assert bits(topo._occ_points(curve, t, dim)) == bits(expected)
    if dim == 3:
        surface = Geom_SurfaceOfLinearExtrusion(bs, gp_Dir(0.3, -0.4, 0.866))
        v = [x * 0.37 - 1.0 for x in t]
        want = [surface.Value(x, y).Coord() for x, y in zip(t, v)]
        assert bits(topo._occ_surface_points(surface, t, v)) == bits(want)


@given(data=st.data())
def test_bezier_patches_are_occs_converter(data):
    """``topology._BezierPatches`` gives the nets and knots of OCC's converter, read
    patch by patch (the code before session 27), bit for bit, on random B-spline
    surfaces: degrees 1-4 in each direction, up to 3 inner knots of any multiplicity up
    to the degree, plain, rational (weights changing in both directions or in one only),
    or rational with all weights equal but one or two (so that some patches are rational
    and others not), made non-periodic as ``surface_to_patches`` does for periodic
    ones."""
    from OCP.collections import Array1_double, Array1_int, Array2_double, Array2_gp_Pnt
    from OCP.Geom import Geom_BSplineSurface

    def direction(label):
        d = data.draw(st.integers(1, 4), label=f"{label} degree")
        inner = data.draw(st.lists(st.integers(1, d), max_size=3), label=f"{label} inner multiplicities")
        periodic = data.draw(st.booleans(), label=f"{label} periodic")
        steps = data.draw(st.lists(st.floats(0.01, 10.0), min_size=len(inner) + 1, max_size=len(inner) + 1))
        knots = list(np.cumsum([data.draw(st.floats(-100.0, 100.0))] + steps))
        if periodic:
            end = data.draw(st.integers(1, d), label=f"{label} end multiplicity")
            mults = [end, *inner, end]
            n = sum(mults) - end
        else:
            mults = [d + 1, *inner, d + 1]
            n = sum(mults) - d - 1
        return d, knots, mults, periodic, n

    du, uknots, umults, uper, nu = direction("u")
    dv, vknots, vmults, vper, nv = direction("v")
    assume(nu >= 2 and nv >= 2 and (not uper or nu > du) and (not vper or nv > dv))
    coord = st.floats(-1e3, 1e3, allow_nan=False)
    kind = data.draw(st.sampled_from(["plain", "random", "mostly equal", "along u", "along v"]), label="weights")
    if kind == "random":
        weights = [[data.draw(st.floats(0.1, 10.0)) for _ in range(nv)] for _ in range(nu)]
    elif kind in ("along u", "along v"):  # the weights change in one direction only
        ws = [data.draw(st.floats(0.1, 10.0)) for _ in range(nu if kind == "along u" else nv)]
        weights = [[ws[i] if kind == "along u" else ws[j] for j in range(nv)] for i in range(nu)]
    else:
        weights = [[2.5] * nv for _ in range(nu)]
        for i, j in data.draw(st.lists(st.tuples(st.integers(0, nu - 1), st.integers(0, nv - 1)), max_size=2)):
            weights[i][j] = data.draw(st.floats(0.1, 10.0))
    P, W = Array2_gp_Pnt(1, nu, 1, nv), Array2_double(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            P.SetValue(i + 1, j + 1, gp_Pnt(data.draw(coord), data.draw(coord), data.draw(coord)))
            W.SetValue(i + 1, j + 1, weights[i][j])

    def arrays(knots, mults):
        K, M = Array1_double(1, len(knots)), Array1_int(1, len(knots))
        for i, (k, m) in enumerate(zip(knots, mults), 1):
            K.SetValue(i, float(k))
            M.SetValue(i, m)
        return K, M

    UK, UM = arrays(uknots, umults)
    VK, VM = arrays(vknots, vmults)
    try:
        if kind == "plain":
            bs = Geom_BSplineSurface(P, UK, VK, UM, VM, du, dv, uper, vper)
        else:
            bs = Geom_BSplineSurface(P, W, UK, VK, UM, VM, du, dv, uper, vper)
    except Exception as exc:  # OCC's refusal, of whichever class (read.is_occ_error)
        if not rd.is_occ_error(exc):
            raise
        assume(False)
    if bs.IsUPeriodic():
        bs.SetUNotPeriodic()
    if bs.IsVPeriodic():
        bs.SetVNotPeriodic()
    _same_patches(bs)


@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_line_pieces_are_occs_lines(dim, data):
    """Since a line's pieces are not checked against OCC at extraction (session 25), the
    pieces themselves are tested here: at 41 parameters over the range they are OCC's
    points to rounding, for lines anywhere up to 1e6 from the origin, with any direction
    and any range; a piece built with its ends swapped or its parameter shifted (the
    mistakes the skipped check was there for) fails the same comparison."""
    from OCP.Geom import Geom_Line, Geom_TrimmedCurve
    from OCP.Geom2d import Geom2d_Line, Geom2d_TrimmedCurve
    from OCP.gp import gp_Dir, gp_Dir2d, gp_Pnt2d

    coord = st.floats(-1e6, 1e6, allow_nan=False)
    loc = [data.draw(coord) for _ in range(dim)]
    direction = data.draw(st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=dim, max_size=dim)
                          .filter(lambda d: float(np.hypot.reduce(d)) > 1e-3))
    first = data.draw(st.floats(-1e4, 1e4, allow_nan=False))
    length = data.draw(st.floats(1e-3, 1e4, allow_nan=False))
    last = first + length
    if dim == 3:
        line = Geom_Line(gp_Pnt(*loc), gp_Dir(*direction))
        curve = Geom_TrimmedCurve(line, first, last) if data.draw(st.booleans()) else line
    else:
        line = Geom2d_Line(gp_Pnt2d(*loc), gp_Dir2d(*direction))
        curve = Geom2d_TrimmedCurve(line, first, last) if data.draw(st.booleans()) else line
    pc, problems = topo.curve_to_pieces(curve, first, last, dim, 1e-9, 1e-9)
    assert problems == [] and len(pc.pieces) == 1 and pc.t_range == (first, last)
    t = np.linspace(first, last, 41)
    occ = np.array([curve.Value(float(x)).Coord() for x in t])
    scale = max(1.0, float(np.abs(occ).max()))
    assert np.abs(topo._eval_pieces(pc, t) - occ).max() <= 1e-14 * scale
    p = pc.pieces[0]
    swapped = PiecewiseCurve([BezierCurvePiece(p.t0, p.t1, p.net[::-1].copy())], [])
    shifted = PiecewiseCurve([BezierCurvePiece(p.t0 + 0.01 * length, p.t1 + 0.01 * length, p.net)], [])
    for bad in (swapped, shifted):
        assert np.abs(topo._eval_pieces(bad, t) - occ).max() > 1e-3 * length


def test_conics_need_no_sampled_check(recorded):
    """The pieces of a circle or an ellipse are not checked at sample parameters where
    twice their proven bound is within the check's tolerance (``topology._exact_conic``):
    on every such curve of the samples the check that was skipped stays within its
    tolerance, and within twice the bound."""
    rec, _ = recorded
    n = 0
    for (jobs, dim, ptol), k, out in rec["_curves_to_pieces"]:
        for (curve, first, last, tol), got in zip(jobs, out):
            pc, _, base = topo._pieces_unchecked(curve, first, last, dim, ptol)
            if not topo._exact_conic(base, pc, dim, tol):
                continue
            err = _ref_check_curve(curve, pc, first, last, dim, tol)
            assert got[1] == [] and err <= tol and err <= 2.0 * pc.error
            n += 1
    assert n > 20


@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_conic_pieces_are_occs_conics(dim, data):
    """Since the pieces of circles and ellipses are not checked against OCC at extraction
    when twice their bound is within tolerance (``topology._exact_conic``), they are
    tested here: at 41 parameters over the range they are within twice their bound of
    OCC's points (the argument of ``_exact_conic``: the bound covers the pieces, and
    OCC's own rounding is below it), for circles and ellipses anywhere up to 1e6 from the
    origin, radii from 1e-3 to 1e4, any axes (2-D ones direct or indirect), any range of
    up to four turns, plain or trimmed; the same pieces with their parameter shifted or
    their radius off by 1e-6 (the mistakes a check would catch) fail the comparison."""
    from OCP.Geom import Geom_Circle, Geom_Ellipse, Geom_TrimmedCurve
    from OCP.Geom2d import Geom2d_Circle, Geom2d_Ellipse, Geom2d_TrimmedCurve
    from OCP.gp import gp_Ax2, gp_Ax2d, gp_Ax22d, gp_Dir, gp_Dir2d, gp_Pnt2d

    coord = st.floats(-1e6, 1e6, allow_nan=False)
    loc = [data.draw(coord) for _ in range(dim)]
    unit = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=dim, max_size=dim).filter(
        lambda d: float(np.hypot.reduce(d)) > 1e-3)
    ellipse = data.draw(st.booleans(), label="ellipse")
    r1 = data.draw(st.floats(1e-3, 1e4), label="radius")
    r2 = data.draw(st.floats(1e-3, 1.0), label="minor / major") * r1 if ellipse else r1
    major, minor = max(r1, r2), min(r1, r2)
    first = data.draw(st.floats(-100.0, 100.0, allow_nan=False))
    last = first + data.draw(st.floats(1e-3, 8.0 * math.pi), label="length")
    if dim == 3:
        n = data.draw(unit, label="normal")
        x = data.draw(unit.filter(lambda v: float(np.linalg.norm(np.cross(v, n))) > 1e-2 * float(
            np.linalg.norm(v) * np.linalg.norm(n))), label="x direction")
        ax = gp_Ax2(gp_Pnt(*loc), gp_Dir(*n), gp_Dir(*x))
        conic = Geom_Ellipse(ax, major, minor) if ellipse else Geom_Circle(ax, major)
        trimmed = Geom_TrimmedCurve
    else:
        ax = gp_Ax22d(gp_Ax2d(gp_Pnt2d(*loc), gp_Dir2d(*data.draw(unit, label="x direction"))),
                      data.draw(st.booleans(), label="direct"))
        conic = Geom2d_Ellipse(ax, major, minor) if ellipse else Geom2d_Circle(ax, major)
        trimmed = Geom2d_TrimmedCurve
    curve = trimmed(conic, first, last) if data.draw(st.booleans(), label="trimmed") else conic
    pc, problems = topo.curve_to_pieces(curve, first, last, dim, 1.0, 1e-9)
    assert problems == [] and pc.t_range == (first, last) and pc.arc == major
    assert topo._exact_conic(conic, pc, dim, 2.0 * pc.error)
    assert not topo._exact_conic(conic, pc, dim, 1.99 * pc.error)
    t = np.linspace(first, last, 41)
    occ = np.array([curve.Value(float(x)).Coord() for x in t])
    assert np.hypot.reduce(topo._eval_pieces(pc, t) - occ, axis=1).max() <= 2.0 * pc.error
    # mistakes of 1e-6 (relative), or of a thousand bounds where that is more
    delta = 1e-6 + 1e3 * pc.error / minor
    shifted = PiecewiseCurve([BezierCurvePiece(p.t0 + delta, p.t1 + delta, p.net) for p in pc.pieces],
                             pc.continuity)
    o = np.array(loc)
    wide = PiecewiseCurve([BezierCurvePiece(p.t0, p.t1, np.concatenate(
        [o + (1.0 + delta) * (p.net[:, :-1] - o), p.net[:, -1:]], axis=1)) for p in pc.pieces], pc.continuity)
    for bad in (shifted, wide):
        assert np.hypot.reduce(topo._eval_pieces(bad, t) - occ, axis=1).max() > 2.0 * pc.error


def _patch_distance(surface, patches, n=9):
    """The largest distance between OCC's ``surface`` and ``patches`` on an ``n x n``
    grid of each patch (its corners included)."""
    s = np.linspace(0.0, 1.0, n)
    uu, vv = (g.ravel() for g in np.meshgrid(s, s, indexing="ij"))
    worst = 0.0
    for p in patches:
        ours = bezier.surface_eval(p.net, uu, vv)
        u, v = from_local(uu, *p.u_range), from_local(vv, *p.v_range)
        occ = np.array([surface.Value(float(a), float(b)).Coord() for a, b in zip(u, v)])
        worst = max(worst, float(np.hypot.reduce(ours - occ, axis=1).max()))
    return worst


def test_native_patches_need_no_sampled_check():
    """The native patches of planes, cylinders, cones, spheres and tori are not checked
    against OCC where ``topology._native_proven`` holds (session 27): on every such face
    of the samples they are within their bound plus four times ``native.rounding`` of
    OCC's surface on a 9 x 9 grid of each patch, so within what the check accepted."""
    from OCP.BRepTools import BRepTools

    n = 0
    kinds = set()
    for name in FILES:
        doc = rd.load(SAMPLES / name)
        for part in doc.parts:
            for face in topo._explore(part.shape, TopAbs_FACE):
                face = TopoDS.Face(face)
                surface = BRep_Tool.Surface_s(face)
                base = topo._unwrap_surface(surface)
                analytic = topo._surface_axes(face)
                uv = tuple(float(x) for x in BRepTools.UVBounds_s(face))
                kept = topo._native_surface(base, analytic, uv)
                if kept is None or not topo._native_proven(base, analytic, uv, 1e-6):
                    continue
                patches, bound = kept[0], kept[5]
                margin = 4.0 * _surface_rounding(base, analytic, uv)
                assert margin <= 1e-6
                assert _patch_distance(surface, patches) <= bound + margin
                kinds.add(type(base).__name__)
                n += 1
    assert n > 50 and len(kinds) >= 4, kinds


def _surface_rounding(base, analytic, uv):
    """``native.rounding`` of the extents ``topology._native_proven`` takes."""
    from OCP.Geom import Geom_Plane

    umin, umax, vmin, vmax = uv
    if isinstance(base, Geom_Plane):
        return native.rounding(base.Position().Location().Coord(), max(abs(umin), abs(umax)),
                               max(abs(vmin), abs(vmax)))
    kind, frame, R, r = analytic
    return native.rounding(frame[0], *((R, vmin, vmax) if kind in ("cylinder", "cone") else (R, r)))


@given(data=st.data())
def test_analytic_patches_are_occs_surfaces(data):
    """Since the native patches are not checked against OCC where
    ``topology._native_proven`` holds, they are tested here on random surfaces: planes,
    cylinders, cones, spheres and tori placed up to 1e6 from the origin with any axes
    (right- or left-handed), radii from 1e-3 to 1e4, any parameter ranges (up to two
    turns), made into faces as OCC does; on a 9 x 9 grid of every patch they are within
    their bound plus four times ``native.rounding`` of OCC's surface, and
    ``_native_proven`` holds at that tolerance and fails below it; a frame or radius off
    by one unit in the last place is not exempt."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.BRepTools import BRepTools
    from OCP.Geom import (Geom_ConicalSurface, Geom_CylindricalSurface, Geom_Plane, Geom_SphericalSurface,
                          Geom_ToroidalSurface)
    from OCP.gp import gp_Ax3, gp_Dir

    coord = st.floats(-1e6, 1e6, allow_nan=False)
    unit = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=3, max_size=3).filter(
        lambda d: float(np.linalg.norm(d)) > 1e-3)
    z = data.draw(unit, label="z")
    x = data.draw(unit.filter(lambda v: float(np.linalg.norm(np.cross(v, z))) > 1e-2 * float(
        np.linalg.norm(v) * np.linalg.norm(z))), label="x")
    ax = gp_Ax3(gp_Pnt(*[data.draw(coord) for _ in range(3)]), gp_Dir(*z), gp_Dir(*x))
    if data.draw(st.booleans(), label="left-handed"):
        ax.YReverse()
    kind = data.draw(st.sampled_from(["plane", "cylinder", "cone", "sphere", "torus"]), label="kind")
    R = data.draw(st.floats(1e-3, 1e4), label="radius")
    u0 = data.draw(st.floats(-10.0, 10.0), label="u0")
    u1 = u0 + data.draw(st.floats(1e-2, 4.0 * math.pi), label="u length")
    v0 = data.draw(st.floats(-1e3, 1e3), label="v0")
    v1 = v0 + data.draw(st.floats(1e-2, 1e3), label="v length")
    if kind == "plane":
        surface = Geom_Plane(ax)
        u0, u1 = u0 * R, u1 * R
    elif kind == "cylinder":
        surface = Geom_CylindricalSurface(ax, R)
    elif kind == "cone":
        angle = data.draw(st.floats(0.05, 1.4) | st.floats(-1.4, -0.05), label="semi-angle")
        surface = Geom_ConicalSurface(ax, angle, R)
        apex = -R / math.sin(angle)  # keep the range on one side of the apex
        v0, v1 = (apex + 1e-2 * R, apex + 1e-2 * R + (v1 - v0)) if angle > 0 else (apex - 1e-2 * R - (v1 - v0),
                                                                                    apex - 1e-2 * R)
    elif kind == "sphere":
        surface = Geom_SphericalSurface(ax, R)
        v0 = data.draw(st.floats(-1.5, 1.4), label="v0")
        v1 = min(v0 + data.draw(st.floats(1e-2, 3.0), label="v length"), 1.5)
    else:
        r = data.draw(st.floats(1e-3, 0.99), label="minor / major") * R
        surface = Geom_ToroidalSurface(ax, R, r)
        v0 = data.draw(st.floats(-10.0, 10.0), label="v0")
        v1 = v0 + data.draw(st.floats(1e-2, 4.0 * math.pi), label="v length")
    face = BRepBuilderAPI_MakeFace(surface, u0, u1, v0, v1, 1e-7).Face()
    surf = BRep_Tool.Surface_s(face)
    base = topo._unwrap_surface(surf)
    analytic = topo._surface_axes(face)
    uv = tuple(float(x) for x in BRepTools.UVBounds_s(face))
    kept = topo._native_surface(base, analytic, uv)
    assert kept is not None
    patches, bound = kept[0], kept[5]
    margin = 4.0 * _surface_rounding(base, analytic, uv)
    assert topo._native_proven(base, analytic, uv, margin)
    assert not topo._native_proven(base, analytic, uv, 0.99 * margin)
    assert _patch_distance(surf, patches) <= bound + margin
    if analytic is not None:
        k, frame, Ra, ra = analytic
        off = frame.copy()
        off[1, 0] = np.nextafter(off[1, 0], np.inf)
        assert not topo._native_proven(base, (k, off, Ra, ra), uv, 1.0)
        assert not topo._native_proven(base, (k, frame, np.nextafter(Ra, np.inf), ra), uv, 1.0) or k == "sphere"
        assert not topo._native_proven(base, (k, frame, Ra, np.nextafter(ra, np.inf)), uv, 1.0) or k == "cylinder"


def test_curves_to_pieces_matches_curve_to_pieces(recorded):
    rec, _ = recorded
    for (jobs, dim, ptol), k, out in rec["_curves_to_pieces"]:
        assert len(out) == len(jobs)
        for (curve, first, last, tol), got in zip(jobs, out):
            assert got is not None  # nothing raised on the samples
            assert _same(got, topo.curve_to_pieces(curve, first, last, dim, tol, ptol))


def test_curves_to_pieces_leaves_failures_to_the_caller():
    from OCP.Geom import Geom_Circle
    from OCP.gp import gp_Ax2

    circle = Geom_Circle(gp_Ax2(), 2.0)
    jobs = [(circle, 0.0, 3.0, 1e-9), (circle, 1.0, 1.0, 1e-9), (circle, 0.5, 2.0, 1e-30)]
    out = topo._curves_to_pieces(jobs, 3, 1e-9)
    for (c, f, l, tol), got in zip(jobs, out):
        assert _same(got, topo.curve_to_pieces(c, f, l, 3, tol, 1e-9))
    assert out[1] == (None, ["bad parameter range [1.0, 1.0]"])
    # a conversion that raises (not a curve): None, for the caller to convert and raise
    out = topo._curves_to_pieces([(object(), 0.0, 1.0, 1e-9), jobs[0]], 3, 1e-9)
    assert out[0] is None and _same(out[1], topo.curve_to_pieces(*jobs[0][:3], 3, 1e-9, 1e-9))


@pytest.mark.parametrize("name", ["assembly.step", "freeform.step", "vase.step"])
def test_extract_same_without_the_batches(recorded, name):
    """Every batched conversion refused (all None): extract converts each curve itself,
    as before; the model is the same, bit for bit."""
    _, docs = recorded
    doc, ex = docs[FILES.index(name)]
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(topo, "_curves_to_pieces", lambda jobs, dim, ptol: [None] * len(jobs))
        plain = topo.extract(doc).model
    finally:
        mp.undo()
    assert _same(plain, ex.model)
    assert _same(topo.extract(doc).model, ex.model)


@pytest.mark.occ
def test_pcurves_of_planes_convert_once():
    """OCCT computes an edge's pcurve on a plane afresh at every CurveOnSurface call (a new
    object each time): the cache keys lines, circles and ellipses by their geometry
    (_pcurve_key, session 13), so the extraction converts each once; two calls give two
    objects and one key, and the key tells different ranges and different curves apart."""
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    doc = rd.load(str(SAMPLES / "bracket.step"))
    keys, n_fresh = set(), 0
    exp = TopExp_Explorer(doc.parts[0].shape, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face(exp.Current())
        ee = TopExp_Explorer(face, TopAbs_EDGE)
        while ee.More():
            e = TopoDS.Edge(ee.Current())
            a = BRep_Tool.CurveOnSurface_s(e, face, 0.0, 0.0)
            b = BRep_Tool.CurveOnSurface_s(e, face, 0.0, 0.0)
            first, last = BRep_Tool.Range_s(e, face)
            ka = topo._pcurve_key(a, first, last, 1e-6, 1e-9)
            if a is not b and ka[0] != "pcurve":
                n_fresh += 1
                assert topo._pcurve_key(b, first, last, 1e-6, 1e-9) == ka
                assert topo._pcurve_key(b, first, 0.5 * (first + last), 1e-6, 1e-9) != ka
            keys.add(ka)
            ee.Next()
        exp.Next()
    assert n_fresh > 10
    assert len(keys) > 20  # different pcurves, different keys


def test_face_uv_bounds_asked_once(monkeypatch):
    """Each face's pcurve tolerance and UV bounds are computed once, in the pcurve
    prefill, and reused by its extraction (session 26): the faces come out as when the
    extraction asks OCC again, and the prefill's values are what OCC gives."""
    hits = []
    real = topo._face_uv

    def recording(cf, check_rtol, cache):
        got = real(cf, check_rtol, cache)
        hits.append(got[1] is not None)
        if got[1] is not None:  # the prefill's values are OCC's
            fwd = TopoDS.Face(cf.Oriented(topo.TopAbs_FORWARD))
            assert got == (topo._uv_tol(cf, check_rtol), tuple(float(x) for x in topo.BRepTools.UVBounds_s(fwd)))
        return got

    def asking(cf, check_rtol, cache):
        return topo._uv_tol(cf, check_rtol), None

    for name in FILES:
        monkeypatch.setattr(topo, "_face_uv", recording)
        a = topo.extract(rd.load(SAMPLES / name)).model
        monkeypatch.setattr(topo, "_face_uv", asking)
        b = topo.extract(rd.load(SAMPLES / name)).model
        assert len(a.faces) == len(b.faces)
        for fa, fb in zip(a.faces, b.faces):
            assert fa.uv_bounds == fb.uv_bounds and fa.problems == fb.problems
            assert len(fa.patches) == len(fb.patches)
            assert all(np.array_equal(p.net, q.net) and p.u_range == q.u_range and p.v_range == q.v_range
                       for p, q in zip(fa.patches, fb.patches))
    assert hits and all(hits)  # every face found its prefilled bounds


@given(data=st.data())
def test_use_deviation_measures_pcurves_that_miss_their_edges(data):
    """``use_deviation`` (OCC's ``BRepLib_ValidateEdge``) on edges whose pcurve really
    misses them: a straight or circular edge of a planar face, or a circular edge of a
    cylinder's face, whose pcurve is replaced by a B-spline through its own points moved
    by up to ``bump`` in (u, v) at random parameters.  It is 1.00001 times the largest
    miss at its 17 parameters (OCC's points asked for one at a time), to rounding; so
    the miss between them, or at fewer parameters, is not what it reports."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
    from OCP.collections import HArray1_double, HArray1_gp_Pnt2d
    from OCP.Geom import Geom_CylindricalSurface
    from OCP.Geom2dAPI import Geom2dAPI_Interpolate
    from OCP.gp import gp_Ax2, gp_Ax3, gp_Circ, gp_Dir, gp_Pnt2d

    kind = data.draw(st.sampled_from(["plane line", "plane circle", "cylinder circle"]), label="kind")
    size = data.draw(st.floats(1e-2, 1e3), label="size")
    origin = gp_Pnt(*[data.draw(st.floats(-1e4, 1e4)) for _ in range(3)])
    if kind == "plane line":
        b = gp_Pnt(origin.X() + size, origin.Y(), origin.Z())
        c = gp_Pnt(origin.X(), origin.Y() + size, origin.Z())
        wire = BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(origin, b).Edge(),
                                       BRepBuilderAPI_MakeEdge(b, c).Edge(),
                                       BRepBuilderAPI_MakeEdge(c, origin).Edge()).Wire()
        face = BRepBuilderAPI_MakeFace(wire, True).Face()
    elif kind == "plane circle":
        circ = gp_Circ(gp_Ax2(origin, gp_Dir(0, 0, 1)), size)
        face = BRepBuilderAPI_MakeFace(BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(circ).Edge()).Wire(),
                                       True).Face()
    else:
        cyl = Geom_CylindricalSurface(gp_Ax3(origin, gp_Dir(0, 0, 1)), size)
        face = BRepBuilderAPI_MakeFace(cyl, 0.0, 2 * math.pi, 0.0, size, 1e-7).Face()
    fwd = TopoDS.Face(face.Oriented(topo.TopAbs_FORWARD))
    surface = BRep_Tool.Surface_s(fwd)
    edges = [TopoDS.Edge(e) for e in topo._explore(fwd, TopAbs_EDGE)]
    edges = [e for e in edges if not BRep_Tool.Degenerated_s(e) and not BRep_Tool.IsClosed_s(e, fwd)]
    edge = edges[data.draw(st.integers(0, len(edges) - 1), label="edge")]
    first, last = BRep_Tool.Range_s(edge, fwd)
    old = BRep_Tool.CurveOnSurface_s(edge, fwd, 0.0, 0.0)
    k = data.draw(st.integers(3, 12), label="points")
    bump = data.draw(st.floats(1e-6, 1e-1), label="bump") * (size if kind != "cylinder circle" else 1.0)
    gaps = data.draw(st.lists(st.floats(0.05, 1.0), min_size=k - 1, max_size=k - 1), label="gaps")
    at = np.cumsum(gaps[:-1]) / sum(gaps)  # k - 2 inner parameters, apart by 1 % of the range or more
    ts = [first] + [first + float(s) * (last - first) for s in at] + [last]
    pts, prm = HArray1_gp_Pnt2d(1, len(ts)), HArray1_double(1, len(ts))
    for i, t in enumerate(ts):
        uv = old.Value(t)
        dx, dy = (0.0, 0.0) if i in (0, len(ts) - 1) else (data.draw(st.floats(-1.0, 1.0)) * bump,
                                                            data.draw(st.floats(-1.0, 1.0)) * bump)
        pts.SetValue(i + 1, gp_Pnt2d(uv.X() + dx, uv.Y() + dy))
        prm.SetValue(i + 1, t)
    interp = Geom2dAPI_Interpolate(pts, prm, False, 1e-12)
    interp.Perform()
    assume(interp.IsDone())
    BRep_Builder().UpdateEdge(edge, interp.Curve(), fwd, BRep_Tool.Tolerance_s(edge))
    c2d = BRep_Tool.CurveOnSurface_s(edge, fwd, 0.0, 0.0)
    c3d = BRep_Tool.Curve_s(edge, 0.0, 0.0)
    assert not topo._affine_use(c3d, surface, c2d)

    def miss(params):
        return max(0.0, *(surface.Value(*c2d.Value(t).Coord()).Distance(c3d.Value(t)) for t in params))

    dev, tol = topo.use_deviation(edge, fwd, surface, c2d)
    assert tol == BRep_Tool.Tolerance_s(edge)
    worst = miss(_occ_params(first, last))
    mag = max(abs(x) for t in (first, last) for x in c3d.Value(t).Coord()) + size
    room = 1e-12 * (1.0 + mag)
    assert abs(dev - 1.00001 * worst) <= room, (dev, worst)
    # the measure is at those 17 parameters: fewer (5), or others between them, miss differently
    coarse, between = miss(_occ_params(first, last, 5)), miss([(a + b) / 2 for a, b in itertools.pairwise(
        _occ_params(first, last))])
    # a reversed range (which OCC's adaptors refuse) is measured one point at a time
    assert topo._deviation_at(surface, c2d, c3d.Value, last, first, 17) == miss(np.linspace(last, first, 17).tolist())
    assert worst >= coarse - room
    if worst > 1e3 * room and abs(between - worst) > 1e-3 * worst:
        assert abs(dev - 1.00001 * between) > room
