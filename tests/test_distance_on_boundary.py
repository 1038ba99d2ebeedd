"""Regression: a foot OCC classifies ON the trim boundary is not a point of the face.

Session 2 found the fast path keeping feet that ``IntTools_FClass2d`` called ON (within
the face's tolerance of the boundary) on a 0043 cylinder, under-measuring by 2 % of tol;
the exact path (``FaceSet.distance``) kept them as well.  Here a planar triangle whose
wire leaves a gap at one corner (so the numpy polygon's band is wide) and whose
tolerance is large: points hovering just outside the hypotenuse have their orthogonal
foot on the untrimmed plane outside the triangle, in the band, and ON for OCC.  Their
distance to the face is to the hypotenuse edge (``BRepExtrema_DistShapeShape``, the
reference), six times the height above the plane.  Accepting ON feet again would
return the height."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("OCP")
from OCP.BRep import BRep_Builder  # noqa: E402
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge  # noqa: E402
from OCP.Geom import Geom_Plane  # noqa: E402
from OCP.gp import gp_Pln, gp_Pnt, gp_Pnt2d  # noqa: E402
from OCP.ShapeFix import ShapeFix_ShapeTolerance  # noqa: E402
from OCP.TopAbs import TopAbs_ON  # noqa: E402
from OCP.TopoDS import TopoDS_Face, TopoDS_Wire  # noqa: E402

from ratess.occ.distance import FaceSet  # noqa: E402
from ratess.verify import measure  # noqa: E402

pytestmark = pytest.mark.occ

GAP, TOL = 0.05, 0.5
OUT = 0.03  # how far outside the hypotenuse the feet are
HEIGHTS = np.array([0.005, 0.001, 0.002])


def sloppy_triangle():
    """Triangle (-5, -5), (5, -5), (-5, 5) in z = 0; the hypotenuse stops GAP short of
    (-5, 5) in both coordinates; tolerance TOL on the face, edges and vertices."""
    b = BRep_Builder()
    w = TopoDS_Wire()
    b.MakeWire(w)
    for a, c in (((-5, -5), (5, -5)), ((5, -5), (-5 + GAP, 5 - GAP)), ((-5, 5), (-5, -5))):
        b.Add(w, BRepBuilderAPI_MakeEdge(gp_Pnt(a[0], a[1], 0), gp_Pnt(c[0], c[1], 0)).Edge())
    f = TopoDS_Face()
    b.MakeFace(f, Geom_Plane(gp_Pln()), TOL)
    b.Add(f, w)
    ShapeFix_ShapeTolerance().SetTolerance(f, TOL)
    return f


@pytest.fixture(scope="module")
def case():
    fs = FaceSet([sloppy_triangle()])
    n = np.array([1.0, 1.0]) / math.sqrt(2.0)  # outward normal of the hypotenuse
    base = np.array([[0.0, 0.0], [2.0, -2.0], [-1.0, 1.0]])  # points of the hypotenuse
    uv = base + OUT * n
    P = np.column_stack([uv, HEIGHTS])
    return fs, uv, P


def test_the_case_is_an_on_foot_in_the_band(case):
    """The construction really exercises the ON branch: the numpy polygon test leaves
    the feet undecided and OCC's classifier calls them ON."""
    fs, uv, _ = case
    fd = fs._faces[0]
    inside, undecided = fd.classify_fast(uv)
    assert undecided.all() and not inside.any()
    assert all(fd.class2d().Perform(gp_Pnt2d(float(a), float(b)), True) == TopAbs_ON for a, b in uv)


def test_on_feet_are_not_face_points(case):
    fs, _, P = case
    ref, _ = fs.distance_reference(P)
    expect = np.hypot(OUT, HEIGHTS)  # to the hypotenuse
    assert ref == pytest.approx(expect, rel=1e-9)
    exact, _ = fs.distance(P)
    fast, _ = fs.fast_distance(P, eps=1e-6)
    assert exact == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert fast == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert fs.stats["fast_classified"] >= len(P)  # the feet went to OCC's classifier


def test_measure_sees_the_boundary_distance(case):
    """A small mesh triangle hovering over the ON zone: its deviation is to the
    hypotenuse (a convex distance: the largest at a vertex), not the height, through the
    fast path and through the exact one."""
    fs, _, P = case
    V = np.array([P[0], P[0] + [1e-3, -1e-3, 0.0], P[0] + [0.0, 0.0, 1e-3]])
    T = np.array([[0, 1, 2]])
    ref, _ = fs.distance_reference(V)
    for fast in (True, False):
        dev = measure(fs, V, T, tol=0.01, fast=fast)
        assert dev.mesh_to_brep_max >= float(ref.max()) - 1e-9
        assert dev.mesh_to_brep_max == pytest.approx(float(ref.max()), rel=1e-6)
