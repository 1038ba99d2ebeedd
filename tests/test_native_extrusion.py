"""Surfaces of linear extrusion of a line, B-spline or Bézier curve, kept in their own
parameters (session 14): their part is not NurbsConverted, the face's patches are OCC's
exact B-spline form of the surface at the same ``(u, v)`` (checked densely here against
the original surface), and the mesh is certified, watertight and within tol by OCC's
distances.  An extrusion of a circle still sends its part through NurbsConvert."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("OCP")

import ratess  # noqa: E402
from ratess import bezier  # noqa: E402
from test_native_extract import _check  # noqa: E402  (the same mesh checks)
from ratess.occ import topology as T  # noqa: E402
from ratess.occ.read import load  # noqa: E402

pytestmark = pytest.mark.occ


def _prism(spline: bool = True, offset=(0.0, 0.0, 0.0)):
    """A prism over a closed profile: a B-spline arc closed by a straight segment
    (``spline``), or a circle; extruded along a slanted direction, moved by ``offset``.
    (Only its extraction is used: the caps OCC builds on the B-spline profile report an
    edge/pcurve mismatch of the spline's height, with the part NurbsConverted too.)"""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
    from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism
    from OCP.GeomAPI import GeomAPI_PointsToBSpline
    from OCP.gp import gp_Ax2, gp_Circ, gp_Dir, gp_Pnt, gp_Vec

    from ratess.occ.oracle import _Array1Pnt  # (TColgp's array under OCP 7.8 and 8.0)

    ox, oy, oz = offset
    if spline:
        xs = [(0, 0), (3, 4), (7, 5), (11, 2), (14, -1), (18, 0)]
        arr = _Array1Pnt(1, len(xs))
        for i, (x, y) in enumerate(xs):
            arr.SetValue(i + 1, gp_Pnt(ox + x, oy + y, oz))
        curve = GeomAPI_PointsToBSpline(arr).Curve()
        e1 = BRepBuilderAPI_MakeEdge(curve).Edge()
        e2 = BRepBuilderAPI_MakeEdge(gp_Pnt(ox + 18, oy, oz), gp_Pnt(ox, oy, oz)).Edge()
        wire = BRepBuilderAPI_MakeWire(e1, e2).Wire()
    else:
        circ = gp_Circ(gp_Ax2(gp_Pnt(ox, oy, oz), gp_Dir(0, 0, 1)), 5.0)
        wire = BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(circ).Edge()).Wire()
    face = BRepBuilderAPI_MakeFace(wire, True).Face()
    return BRepPrimAPI_MakePrism(face, gp_Vec(1.5, -2.0, 9.0)).Shape()


def _original_surfaces(conv):
    from OCP.BRep import BRep_Tool
    from OCP.TopoDS import TopoDS

    return [BRep_Tool.Surface_s(TopoDS.Face(f)) for f in conv.extraction.original_faces]


def test_bspline_extrusion_kept_exactly(corpus_dir):
    """Corpus ANC101 (one B-spline extrusion among planes, cylinders and cones): the
    part is kept in its own parameters; the extrusion's patches are its surface at equal
    parameters; the mesh certified, watertight and within tol by OCC's distances."""
    conv = ratess.convert(corpus_dir / "asitus" / "ANC101.stp", tol_rel=1e-3)
    model = conv.model
    assert not model.problems
    assert not any(f.problems for f in model.faces)
    kinds = [f.surface_type for f in model.faces]
    assert kinds.count("extrusion") == 1
    assert any(f.native for f in model.faces)  # the part's analytic faces: kept too
    # the patches are the surface itself at equal parameters (a 13 x 13 grid per patch)
    surfaces = _original_surfaces(conv)
    size = ratess.api.model_diagonal(model)
    worst, n = 0.0, 0
    for f, surf in zip(model.faces, surfaces):
        if f.surface_type != "extrusion":
            continue
        g = np.linspace(0.0, 1.0, 13)
        for p in f.patches:
            for a in g:
                for b in g:
                    u = p.u_range[0] + a * (p.u_range[1] - p.u_range[0])
                    v = p.v_range[0] + b * (p.v_range[1] - p.v_range[0])
                    ours = bezier.surface_eval(p.net, a, b).reshape(3)
                    ref = surf.Value(u, v)
                    worst = max(worst, float(np.linalg.norm(ours - np.array([ref.X(), ref.Y(), ref.Z()]))))
                    n += 1
    assert n > 0 and worst <= 1e-12 * size, worst
    _check(conv, conv.result.tol)  # certified, watertight, within tol by OCC


def test_the_part_is_not_nurbsconverted(monkeypatch):
    """With the extrusion accepted, the prototype goes around NurbsConvert entirely."""
    calls = []
    real = T.BRepBuilderAPI_NurbsConvert

    def counting(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(T, "BRepBuilderAPI_NurbsConvert", counting)
    T.extract(load(_prism(True)), workers=1)
    assert calls == []
    # a circle's extrusion is not covered: that part is converted, as before
    T.extract(load(_prism(False)), workers=1)
    assert len(calls) == 1


def test_exact_extrusion_predicate():
    from OCP.Geom import Geom_Circle, Geom_Line, Geom_SurfaceOfLinearExtrusion, Geom_TrimmedCurve
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt

    d = gp_Dir(0, 0, 1)
    line = Geom_Line(gp_Pnt(0, 0, 0), gp_Dir(1, 0, 0))
    circle = Geom_Circle(gp_Ax2(gp_Pnt(0, 0, 0), d), 2.0)
    assert T._exact_extrusion(Geom_SurfaceOfLinearExtrusion(Geom_TrimmedCurve(line, 0.0, 3.0), d))
    assert not T._exact_extrusion(Geom_SurfaceOfLinearExtrusion(circle, d))
    assert not T._exact_extrusion(circle)
