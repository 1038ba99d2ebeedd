"""Extract the plain-data B-rep (:mod:`ratess.brep`) from a :class:`~ratess.occ.read.Document`.

The whole document (all parts together) is converted once with
``BRepBuilderAPI_NurbsConvert`` (a larger one in pieces, each in its own call, on the
processes there are: ``_convert_pieces``), except the faces NurbsConvert would only re-project
(``_faces_to_convert``: B-spline faces with B-spline or line curves, kept as read); every
face, edge and vertex gets one global index, its index among the *original* parts'
sub-shapes (``IndexedMap`` of shapes: orientation-insensitive, location-sensitive, so
located instances of one part give distinct edges and faces), which its converted image
shares (``_Numbering``).

Sharing.  OCCT's modifier maps located sub-shapes, so converting a compound holding several
located instances of one part would convert each instance anew.  We therefore convert the
*unlocated prototypes* (each distinct part TShape once, in one compound, so edges shared
between prototypes stay shared) and place the converted prototype with the part's location:
all instances of one part share their converted TShapes.

Geometry.  Surfaces, 3D curves and pcurves are split into rational Bézier pieces without
changing their parameterization; every conversion is checked by evaluating OCC's own
geometry at sample parameters and comparing with the Bézier pieces (a mismatch becomes a
recorded problem, never a silent error).  Periodic surfaces are made non-periodic on a copy;
when a face sits in another period (or straddles the period boundary) the knot spans are
repeated, shifted by whole periods, so that the kept patches cover the face's UV box in the
face's own parameters.

Problems never raise: a face without surface geometry, a failed conversion, a missing
pcurve, a reparameterized conversion... are recorded in ``Face.problems`` (the face stays in
the model, its patches possibly empty), and model-level ones (edges, the conversion of the
whole document) in ``Model.problems``.
"""
from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, field
from dataclasses import replace as dc_replace

import numpy as np

from OCP.Adaptor3d import Adaptor3d_CurveOnSurface
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
from OCP.BRepLib import BRepLib, BRepLib_ValidateEdge
from OCP.BRepTools import BRepTools, BRepTools_WireExplorer
from OCP.BinTools import BinTools, BinTools_FormatVersion
from OCP.Bnd import Bnd_Box
from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap
from OCP.Geom import (
    Geom_BezierCurve,
    Geom_BezierSurface,
    Geom_BSplineCurve,
    Geom_BSplineSurface,
    Geom_Circle,
    Geom_ConicalSurface,
    Geom_CylindricalSurface,
    Geom_Ellipse,
    Geom_Hyperbola,
    Geom_Line,
    Geom_Plane,
    Geom_RectangularTrimmedSurface,
    Geom_SphericalSurface,
    Geom_SurfaceOfLinearExtrusion,
    Geom_SurfaceOfRevolution,
    Geom_ToroidalSurface,
    Geom_TrimmedCurve,
)
from OCP.Geom2d import (
    Geom2d_BezierCurve,
    Geom2d_BSplineCurve,
    Geom2d_Circle,
    Geom2d_Ellipse,
    Geom2d_Hyperbola,
    Geom2d_Line,
    Geom2d_TrimmedCurve,
)
from OCP.Geom2dAdaptor import Geom2dAdaptor_Curve
from OCP.Geom2dConvert import Geom2dConvert
from OCP.GeomAbs import GeomAbs_SurfaceType
from OCP.GeomAdaptor import GeomAdaptor_Curve, GeomAdaptor_Surface
from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
from OCP.GeomConvert import GeomConvert
from OCP.gp import gp, gp_Pnt, gp_Pnt2d
from OCP.TopAbs import (
    TopAbs_EDGE,
    TopAbs_FACE,
    TopAbs_FORWARD,
    TopAbs_REVERSED,
    TopAbs_VERTEX,
    TopAbs_WIRE,
)
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Edge, TopoDS_Shape, TopoDS_Vertex

from .. import bezier, native
from ..brep import (
    BezierCurvePiece,
    Body,
    Edge,
    EdgeUse,
    Face,
    Loop,
    Model,
    Patch,
    PiecewiseCurve,
    Vertex,
    from_local,
    to_local,
)
from ..errors import InvalidInputError
from ..instances import place_net, relative_placement, remap_loops
from ..parallel import Team, fork_map, pausing_collector, resolve_workers
from .read import Document, face_key

SURFACE_TYPES = {
    GeomAbs_SurfaceType.GeomAbs_Plane: "plane",
    GeomAbs_SurfaceType.GeomAbs_Cylinder: "cylinder",
    GeomAbs_SurfaceType.GeomAbs_Cone: "cone",
    GeomAbs_SurfaceType.GeomAbs_Sphere: "sphere",
    GeomAbs_SurfaceType.GeomAbs_Torus: "torus",
    GeomAbs_SurfaceType.GeomAbs_BezierSurface: "bezier",
    GeomAbs_SurfaceType.GeomAbs_BSplineSurface: "bspline",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfRevolution: "revolution",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfExtrusion: "extrusion",
    GeomAbs_SurfaceType.GeomAbs_OffsetSurface: "offset",
    GeomAbs_SurfaceType.GeomAbs_OtherSurface: "other",
}
#: keep the parts :func:`_native_ok` accepts in their own parameters (session 12)
#: instead of NurbsConverting them (tests switch it off to compare)
NATIVE = True
#: surface types NurbsConvert converts exactly (their conversion_error is 0.0)
EXACT_TYPES = frozenset(
    ["plane", "cylinder", "cone", "sphere", "torus", "bezier", "bspline", "revolution", "extrusion"]
)


@dataclass
class Extraction:
    """What :func:`extract` returns."""

    model: Model
    original_faces: list  # the original (unconverted, located) TopoDS_Face of model.faces[i]
    original_shape: TopoDS_Shape  # compound of all parts, original geometry


# --------------------------------------------------------------------------- small helpers


def _explore(shape: TopoDS_Shape, kind) -> list:
    out = []
    exp = TopExp_Explorer(shape, kind)
    while exp.More():
        out.append(exp.Current())
        exp.Next()
    return out


def _compound(shapes) -> TopoDS_Compound:
    comp = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(comp)
    for s in shapes:
        builder.Add(comp, s)
    return comp


def _xyz(p) -> tuple[float, float, float]:
    return p.Coord()  # (X(), Y(), Z()) in one call


def document_diagonal(doc: Document) -> float:
    """The diagonal of OCC's bounding box of the document's parts (1.0 if it has none):
    the size :func:`extract` measures ``check_rtol`` by, known before the extraction."""
    return _shape_size(_compound([p.shape for p in doc.parts]))


def _shape_size(shape: TopoDS_Shape) -> float:
    """The diagonal of the shape's bounding box (1.0 if it has none)."""
    box = Bnd_Box()
    try:
        BRepBndLib.Add_s(shape, box, False)
    except Exception:
        return 1.0
    if box.IsVoid():
        return 1.0
    a, b = box.CornerMin(), box.CornerMax()
    d = math.dist(_xyz(a), _xyz(b))
    return d if math.isfinite(d) and d > 0 else 1.0


def _unwrap_curve(c, trimmed_types):
    while isinstance(c, trimmed_types):
        c = c.BasisCurve()
    return c


def _unwrap_surface(s):
    """``s`` without its rectangular trims."""
    while isinstance(s, Geom_RectangularTrimmedSurface):
        s = s.BasisSurface()
    return s


def _spline_basis(swept) -> bool:
    """True when the basis curve of the swept surface ``swept`` (an extrusion or a
    revolution) is, through trimmed curves, a line, B-spline or Bézier curve."""
    return isinstance(_unwrap_curve(swept.BasisCurve(), Geom_TrimmedCurve),
                      (Geom_Line, Geom_BSplineCurve, Geom_BezierCurve))


# --------------------------------------------------------------------------- curves


#: ``gp::Resolution()``: two weights of a Bézier arc closer than this are equal (the arc
#: is then not rational; ``Geom_BezierCurve``'s own test)
_WEIGHT_RESOLUTION = gp.Resolution_s()


def _bezier_arcs(bs, dim: int) -> tuple[list[np.ndarray], list[float]]:
    """The Bézier arcs of the B-spline curve ``bs`` (``dim`` 3 or 2) as OCC's converter
    (``GeomConvert_BSplineCurveToBezierCurve``, ``Geom2dConvert_...``) makes them, bit for
    bit: ``(nets, knots)``, each net ``(degree+1, dim+1)`` homogeneous, each pole
    ``(w x, w y[, w z], w)``, and the arcs' ends ``(arcs + 1,)``.

    The converter's own steps on a copy of ``bs`` (a 2-D one made non-periodic first,
    segmented to its own range, every knot raised to the degree); arc ``k`` is then poles
    ``k d .. k d + d`` of the copy (``d`` the degree), rational only where two of its
    consecutive weights differ by more than ``gp::Resolution()`` (the Bézier curve's test:
    an arc of equal weights has weight 1 everywhere and its poles unscaled).  The copy's
    poles are read once, where the converter's ``Arc`` builds a Bézier curve for each arc
    and its poles are read arc by arc (twice at each inner knot); ``tests/test_extract_fast.py``
    compares both on every curve of the samples and on random curves.  Raises
    ``ValueError`` where the copy has fewer poles than its arcs need (``Arc`` raises
    there too)."""
    c = bs.Copy()
    if dim == 2 and c.IsPeriodic():
        c.SetNotPeriodic()
    c.Segment(c.FirstParameter(), c.LastParameter())
    d = c.Degree()
    c.IncreaseMultiplicity(c.FirstUKnotIndex(), c.LastUKnotIndex(), d)
    knot = c.Knot
    knots = [knot(i) for i in range(1, c.NbKnots() + 1)]
    na = len(knots) - 1
    n = c.NbPoles()
    if n < d * na + 1:
        raise ValueError(f"{n} poles for {na} Bézier arcs of degree {d}")
    pole = c.Pole
    coords = [pole(i).Coord() for i in range(1, n + 1)]
    if not c.IsRational():
        table = np.empty((n, dim + 1))
        table[:, :dim] = coords
        table[:, dim] = 1.0
        arcs = table[d * np.arange(na)[:, None] + np.arange(d + 1)[None, :]]  # (arcs, d+1, dim+1), a copy
        return list(arcs), knots
    weight = c.Weight
    ws = [weight(i) for i in range(1, n + 1)]
    rows = []
    for k in range(na):
        cs, wk = coords[d * k:d * k + d + 1], ws[d * k:d * k + d + 1]
        if any(abs(a - b) > _WEIGHT_RESOLUTION for a, b in zip(wk, wk[1:])):
            rows += [(*[x * w for x in p], w) for p, w in zip(cs, wk)]  # (double products, as np.multiply's)
        else:  # not rational: every weight is 1.0, x * 1.0 is x
            rows += [(*p, 1.0) for p in cs]
    return _row_blocks(rows, [d + 1] * na, dim + 1), knots


def _row_blocks(rows: list, counts: list[int], width: int) -> list[np.ndarray]:
    """The arcs' nets from their ``rows`` (``width`` floats each, every arc's in turn,
    ``counts`` per arc): one array made, each net a block of its rows (session 21: an
    array per arc was 48,000 ``np.array`` calls on 11 medium corpus rows)."""
    table = np.array(rows, dtype=np.float64).reshape(-1, width)
    offs = [0]
    for n in counts:
        offs.append(offs[-1] + n)
    return [table[offs[k]:offs[k + 1]] for k in range(len(counts))]


def _knot_continuity(bs, breaks: np.ndarray, ptol: float) -> list[int]:
    """Continuity order (degree - multiplicity in ``bs``) at each interior break; a break
    that is not a knot of ``bs`` (cannot happen for pieces made from its own knots) would
    be a smooth joint and is given the degree."""
    inner = np.asarray(breaks[1:-1], dtype=np.float64)
    if not len(inner):
        return []
    deg = bs.Degree()
    nk = bs.NbKnots()
    knots = np.array([bs.Knot(i) for i in range(1, nk + 1)])
    mults = [bs.Multiplicity(i) for i in range(1, nk + 1)]
    nearest = np.argmin(np.abs(knots[None, :] - inner[:, None]), axis=1)  # (first minimum, as per break)
    out = []
    for b, k in zip(inner, nearest.tolist()):
        out.append(deg - mults[k] if abs(knots[k] - b) <= ptol else deg)
    return out


def _reparam_net(net: np.ndarray, a: float, b: float) -> np.ndarray:
    """The homogeneous Bézier net ``(n+1, d+1)`` of the same polynomial on ``[a, b]``
    (any reals: ``a < 0`` or ``b > 1`` extrapolates), by blossoming."""
    n = net.shape[0] - 1
    out = np.empty_like(net)
    for i in range(n + 1):
        args = [a] * (n - i) + [b] * i
        Q = net.copy()
        for x in args:
            Q = (1.0 - x) * Q[:-1] + x * Q[1:]
        out[i] = Q[0]
    return out


def _pieces_from_bspline(bs, first: float, last: float, dim: int, ptol: float):
    """Bézier pieces of a B-spline curve over ``[first, last]`` in its own parameter.

    A range reaching beyond a non-periodic curve's knot range is covered by extending the
    end pieces (the same polynomial extrapolation OCC's evaluator uses), and reported.
    Returns ``(PiecewiseCurve, problems)``."""
    problems: list[str] = []
    cp = bs  # copied below before Segment changes it (the converter copies it anyway)
    seg_lo, seg_hi = first, last
    periodic = cp.IsPeriodic()
    if periodic:
        period = cp.Period()
        if last - first > period + ptol:
            problems.append(
                f"edge range {last - first:.6g} exceeds the curve's period {period:.6g}"
            )
            seg_hi = first + period
    else:
        k0, k1 = cp.FirstParameter(), cp.LastParameter()
        if first < k0 - ptol or last > k1 + ptol:
            problems.append(
                f"range [{first:.9g}, {last:.9g}] exceeds the curve's knot range "
                f"[{k0:.9g}, {k1:.9g}]: the end pieces extrapolate"
            )
        seg_lo, seg_hi = max(first, k0), min(last, k1)
        if not seg_hi > seg_lo:
            raise ValueError(
                f"range [{first:.9g}, {last:.9g}] misses the curve's knot range [{k0:.9g}, {k1:.9g}]"
            )
    # Segment keeps the parameterization and every knot inside the range; for a periodic
    # curve it also makes the copy non-periodic over it.
    if (
        periodic
        or abs(cp.FirstParameter() - seg_lo) > ptol
        or abs(cp.LastParameter() - seg_hi) > ptol
    ):
        cp = bs.Copy()
        cp.Segment(seg_lo, seg_hi, ptol)
    nets, breaks = _bezier_arcs(cp, dim)
    pieces = [
        BezierCurvePiece(breaks[k], breaks[k + 1], nets[k])
        for k in range(len(nets))
        if breaks[k + 1] > breaks[k]
    ]
    if not pieces:
        raise ValueError("the curve has no piece of positive length")
    continuity = _knot_continuity(cp, np.array([p.t0 for p in pieces] + [pieces[-1].t1]), ptol)
    # the ends: snap within ptol, extend beyond
    p0, p1 = pieces[0], pieces[-1]
    if first < p0.t0 - ptol:
        p0.net = _reparam_net(p0.net, float(to_local(first, p0.t0, p0.t1)), 1.0)
    p0.t0 = float(first)
    if last > p1.t1 + ptol:
        p1.net = _reparam_net(p1.net, 0.0, float(to_local(last, p1.t0, p1.t1)))
    p1.t1 = float(last)
    if (p0.net[:, -1] <= 0).any() or (p1.net[:, -1] <= 0).any():
        problems.append("the extrapolated end pieces have non-positive weights")
    return PiecewiseCurve(pieces, continuity), problems


def _conic_pieces(curve, first: float, last: float, dim: int) -> PiecewiseCurve:
    """A circle, an ellipse or a hyperbola on ``[first, last]`` as polynomial pieces in
    its own parameter (:func:`ratess.native.circle_pieces`,
    :func:`ratess.native.hyperbola_pieces`), ``error`` its proven bound.
    OCC's own conversion (``CurveToBSplineCurve``) changes the parameter, which the
    curves on surfaces sharing it do not follow (session 12)."""
    pos = curve.Position()
    o = pos.Location()
    if dim == 3:
        vec = [_xyz(o), _xyz(pos.XDirection()), _xyz(pos.YDirection())]
    else:
        vec = [(o.X(), o.Y()), (pos.XDirection().X(), pos.XDirection().Y()),
               (pos.YDirection().X(), pos.YDirection().Y())]
    if isinstance(curve, (Geom_Hyperbola, Geom2d_Hyperbola)):
        # (session 14) no arc: the chord bounds of ratess.native.arc_bulge are an ellipse's
        pieces, bound = native.hyperbola_pieces(*vec, float(curve.MajorRadius()), float(curve.MinorRadius()),
                                                float(first), float(last))
        return PiecewiseCurve([BezierCurvePiece(a, b, net) for a, b, net in pieces], [0] * (len(pieces) - 1),
                              error=float(bound))
    if isinstance(curve, (Geom_Circle, Geom2d_Circle)):
        rx = ry = curve.Radius()
    else:
        rx, ry = curve.MajorRadius(), curve.MinorRadius()
    pieces, bound = native.circle_pieces(*vec, float(rx), float(ry), float(first), float(last))
    # the pieces join with matching values only (interpolants of each span): C0
    return PiecewiseCurve([BezierCurvePiece(a, b, net) for a, b, net in pieces], [0] * (len(pieces) - 1),
                          error=float(bound), arc=float(max(abs(rx), abs(ry))))


def _native_surface(base, analytic, uv_bounds):
    """``(patches, u_knots, v_knots, u_cont, v_cont, bound)`` of a plane, cylinder, cone,
    sphere, torus or surface of revolution (of a line, B-spline or Bézier curve) over
    ``uv_bounds`` in its own parameters (:mod:`ratess.native`; the four curved ones from
    their ``analytic`` description, ``Face.analytic``), or None for any other surface or
    an empty range.  ``bound``: the proven distance from the true
    surface at equal parameters (the face's conversion error; 0 for a plane)."""
    umin, umax, vmin, vmax = uv_bounds
    if not (umax > umin and vmax > vmin):
        return None  # an empty parameter range: OCC's own conversion reports it
    if isinstance(base, Geom_Plane):
        ax = base.Position()
        o, x, y = (np.array(_xyz(v)) for v in (ax.Location(), ax.XDirection(), ax.YDirection()))
        corner = [[o + u * x + v * y for v in (vmin, vmax)] for u in (umin, umax)]
        net = np.concatenate([np.array(corner), np.ones((2, 2, 1))], axis=2)
        return ([Patch(net, (float(umin), float(umax)), (float(vmin), float(vmax)), (0, 0))],
                np.array([umin, umax], dtype=np.float64), np.array([vmin, vmax], dtype=np.float64), [], [], 0.0)
    if isinstance(base, Geom_SurfaceOfRevolution):
        # the basis curve's own pieces in v (exact), the rotation's trig pieces in u
        if not _spline_basis(base):
            return None
        pc, probs, _ = _pieces_unchecked(base.BasisCurve(), vmin, vmax, 3, 1e-9)
        if pc is None or probs:
            return None  # (a v range beyond the curve's: OCC's conversion reports it)
        ax = base.Axis()
        pats, us, vs, bound = native.revolution_nets(_xyz(ax.Location()), _xyz(ax.Direction()),
                                                     [(p.t0, p.t1, p.net) for p in pc.pieces], umin, umax)
        nv = len(vs) - 1
        patches = [Patch(net, ur, vr, (k // nv, k % nv)) for k, (ur, vr, net) in enumerate(pats)]
        return patches, us, vs, [0] * (len(us) - 2), list(pc.continuity), float(bound)
    curved = (Geom_CylindricalSurface, Geom_ConicalSurface, Geom_SphericalSurface, Geom_ToroidalSurface)
    if not isinstance(base, curved) or analytic is None:
        return None
    kind, frame, R, r = analytic
    pats, us, vs, bound = native.surface_nets(kind, frame, R, r, umin, umax, vmin, vmax)
    nu, nv = len(us) - 1, len(vs) - 1
    patches = [Patch(net, ur, vr, (k // nv, k % nv)) for k, (ur, vr, net) in enumerate(pats)]
    # spans join with matching values only: C0 at every interior knot
    return patches, us, vs, [0] * (nu - 1), [0] * (nv - 1), float(bound)


#: the analytic surfaces whose native nets :func:`_native_proven` can exempt, with the
#: ``Face.analytic`` kind of each
_ANALYTIC_KINDS = ((Geom_CylindricalSurface, "cylinder"), (Geom_ConicalSurface, "cone"),
                   (Geom_SphericalSurface, "sphere"), (Geom_ToroidalSurface, "torus"))


def _native_proven(base, analytic, uv_bounds, tol: float) -> bool:
    """Whether the patches :func:`_native_surface` made of ``base`` (the face's located
    surface, unwrapped) over ``uv_bounds`` are within ``tol`` plus their bound of OCC's
    surface by proof, so that :func:`_check_patches` need not sample them.

    A plane's net is the bilinear net of its four corners ``o + u X + v Y``, made from
    ``base``'s own placement, and OCC's plane is ``U X + V Y + o`` (``ElSLib::PlaneValue``),
    affine in ``(u, v)``: the net's bilinear interpolant differs from that map by the
    interpolant of the corners' errors, so by at most the largest of them (session 25's
    argument for the 4-corner check).  At a corner each coordinate of either is rounded
    by at most ``3 u_r (|o_i| + |u| + |v|)`` (``u_r`` the unit roundoff: two products, two
    sums), so the distance is at most ``2 sqrt(3) 3 u_r (max|o_i| + max|u| + max|v|)``,
    far less than ``native.rounding(o, u, v)`` (64 units in the last place, ``128 u_r``
    times that sum); exempt when four times that is within ``tol`` (the plane's bound is
    0).

    A cylinder, cone, sphere or torus is built from ``analytic`` (``Face.analytic``, read
    through the original face's adaptor): exempt only where that frame and those radii
    are, bit for bit, ``base``'s own (``Position()``'s location, X, Y and Z directions;
    ``Radius``, ``RefRadius`` and ``SemiAngle``, ``MajorRadius`` and ``MinorRadius``), so
    the nets are made from the numbers OCC evaluates.  :mod:`ratess.native` proves them,
    evaluated in floating point, within their bound of the exact surface (its own
    rounding included: ``native.rounding(O, R, v0, v1)`` for cylinders and cones,
    ``(O, R, r)`` for spheres and tori).  OCC's value (``ElSLib::CylinderD0``,
    ``ConeD0``, ``SphereD0``, ``TorusD0``: each coordinate ``A1 X_i + A2 Y_i + A3 Z_i +
    O_i`` from two to four products of radii, ``v`` and cosines or sines) rounds each
    coordinate by at most ``35 u_r (max|O_i| + e)`` (``e``: ``R + |v|``, ``|R| + |v|``,
    ``r``, ``R + r``), and the torus' canonicalisations near zero (OCCT 7: ``A1, A2, A3``
    below ``10 (R + r) eps`` set to 0; newer: sines and cosines within ``eps (1 +
    min(|θ|, 2π))`` of 0, and ``R + r cos v`` near 0) add at most ``61 u_r (R + r)``
    more: in all at most ``sqrt(3) 96 u_r`` times that sum, less than four times
    ``native.rounding`` of it (docs/guarantee.md, section 7).  So the
    distance the check would measure is at most the bound plus ``4 native.rounding``,
    within ``tol`` plus the bound (the check's acceptance) when ``4 native.rounding <=
    tol``.  Surfaces of revolution are checked as before.  ``tests/test_extract_fast.py``
    compares random analytic surfaces' patches with OCC's points."""
    umin, umax, vmin, vmax = uv_bounds
    if isinstance(base, Geom_Plane):
        o = base.Position().Location()
        return bool(4.0 * native.rounding(o.Coord(), max(abs(umin), abs(umax)), max(abs(vmin), abs(vmax))) <= tol)
    kind = next((k for cls, k in _ANALYTIC_KINDS if isinstance(base, cls)), None)
    if kind is None or analytic is None or analytic[0] != kind:
        return False
    _, frame, R, r = analytic
    ax = base.Position()
    own = np.array([ax.Location().Coord(), ax.XDirection().Coord(), ax.YDirection().Coord(),
                    ax.Direction().Coord()])
    if not np.array_equal(own, frame):
        return False
    if kind == "cylinder":
        same, extents = base.Radius() == R, (R, vmin, vmax)
    elif kind == "cone":
        same, extents = base.RefRadius() == R and base.SemiAngle() == r, (R, vmin, vmax)
    elif kind == "sphere":
        same, extents = base.Radius() == r, (R, r)
    else:
        same, extents = base.MajorRadius() == R and base.MinorRadius() == r, (R, r)
    return bool(same and 4.0 * native.rounding(frame[0], *extents) <= tol)


def _line_piece(curve, first: float, last: float, dim: int) -> PiecewiseCurve:
    """A line is exactly one degree-1 piece with the same (affine) parameterization."""
    a, b = curve.Value(first), curve.Value(last)
    if dim == 3:
        net = np.array([[*_xyz(a), 1.0], [*_xyz(b), 1.0]])
    else:
        net = np.array([[a.X(), a.Y(), 1.0], [b.X(), b.Y(), 1.0]])
    return PiecewiseCurve([BezierCurvePiece(float(first), float(last), net)], [])


def _max_row_norm(d: np.ndarray) -> float:
    """``float(np.max(np.linalg.norm(d, axis=1)))`` bit for bit for a real ``(N, k)``
    array (numpy's norm is ``sqrt(add.reduce(x * x, axis))`` there), without its
    overhead."""
    return float(np.sqrt(np.add.reduce(d * d, axis=1)).max())


def _linspace(first: float, last: float, ramp: np.ndarray) -> np.ndarray:
    """``np.linspace(first, last, len(ramp))`` bit for bit, without its overhead: the same
    operations (``ramp * step + first``, the last value set to ``last``) for the common
    case; ``np.linspace`` itself when the step is zero (its denormal branch).
    ``ramp``: ``np.arange(num, dtype=float)`` (num >= 2)."""
    step = (last - first) / (ramp.shape[0] - 1)
    if step == 0:
        return np.linspace(first, last, ramp.shape[0])
    y = ramp * step
    y += first
    y[-1] = last
    return y


def _eval_pieces(pc: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    """Evaluate a piecewise curve at owner parameters ``t`` (T,) -> (T, d).

    Nets that are all finite with positive weights are evaluated unchecked (the products
    of ``bezier.curve_eval``, which would accept them unchanged); otherwise through
    ``curve_eval``, which raises on them as before.  (The same floating-point operations
    as :func:`_eval_pieces_reference`, with less bookkeeping.)"""
    pieces = pc.pieces
    if len(pieces) == 1:
        p = pieces[0]
        net = p.net
        if np.isfinite(net).all() and (net[:, -1] > 0.0).all():
            B = bezier._bernstein(net.shape[0] - 1, (t - p.t0) / (p.t1 - p.t0))
            H = B @ net
            return H[:, :-1] / H[:, -1:]
        return bezier.curve_eval(net, to_local(t, p.t0, p.t1))
    n1 = pieces[0].net.shape[0]
    valid = True
    for p in pieces:
        net = p.net
        if net.shape[0] != n1 or not (np.isfinite(net).all() and (net[:, -1] > 0.0).all()):
            valid = False
            break
    if not valid:
        return _eval_pieces_reference(pc, t)
    tt = np.array([(p.t0, p.t1) for p in pieces])
    k = np.searchsorted(pc.breaks, t, side="right") - 1
    k = np.minimum(np.maximum(k, 0), len(pieces) - 1)  # integers: np.clip's values
    t0 = tt[k, 0]
    t1 = tt[k, 1]
    B = bezier._bernstein(n1 - 1, (t - t0) / (t1 - t0))
    # rows grouped by piece (stable: each piece's rows in their order), each group's
    # product from a fresh contiguous copy, one projection
    order = np.argsort(k, kind="stable")
    ks = k[order]
    cut = np.flatnonzero(ks[1:] != ks[:-1]) + 1
    bounds = [0, *cut.tolist(), len(ks)]
    Bs = B[order]
    out = np.empty((len(t), pieces[0].net.shape[1] - 1))
    if len(bounds) == 2:
        H = Bs @ pieces[int(ks[0])].net
    else:
        ksl = ks[bounds[:-1]].tolist()
        H = np.concatenate([Bs[a:b].copy() @ pieces[j].net for a, b, j in zip(bounds[:-1], bounds[1:], ksl)])
    out[order] = H[:, :-1] / H[:, -1:]
    return out


def _eval_pieces_reference(pc: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    """The previous :func:`_eval_pieces` (kept as the reference it is tested against, and
    for nets with non-finite or non-positive weights or mixed degrees)."""
    pieces = pc.pieces
    valid = all(np.isfinite(p.net).all() and (p.net[:, -1] > 0.0).all() for p in pieces)
    if len(pieces) == 1:
        k = np.zeros(len(t), dtype=np.intp)
    else:
        k = np.searchsorted(pc.breaks, t, side="right") - 1
        k = np.minimum(np.maximum(k, 0), len(pieces) - 1)  # integers: np.clip's values
    out = np.empty((len(t), pieces[0].net.shape[1] - 1))
    n1 = {p.net.shape[0] for p in pieces}
    B = None
    if valid and len(n1) == 1:
        # every point's Bernstein row in one call (element-wise recursion: the rows of
        # per-piece calls, bit for bit)
        t0 = np.array([p.t0 for p in pieces])[k]
        t1 = np.array([p.t1 for p in pieces])[k]
        B = bezier._bernstein(n1.pop() - 1, (t - t0) / (t1 - t0))
    if B is not None and len(pieces) > 1:
        # rows grouped by piece (stable: each piece's rows in their order, as B[k == j]
        # gives them), each group's product from a fresh copy as before, one projection
        order = np.argsort(k, kind="stable")
        ks = k[order]
        cut = np.flatnonzero(ks[1:] != ks[:-1]) + 1
        starts = [0] + cut.tolist()
        ends = cut.tolist() + [len(ks)]
        Bs = B[order]
        H = np.concatenate([Bs[a:b].copy() @ pieces[int(ks[a])].net for a, b in zip(starts, ends)])
        out[order] = H[:, :-1] / H[:, -1:]
        return out
    for j in (np.unique(k) if len(pieces) > 1 else (0,)):
        p = pieces[j]
        sel = k == j
        if B is not None:
            H = B[sel] @ p.net
            out[sel] = H[:, :-1] / H[:, -1:]
        elif valid:
            H = bezier._bernstein(p.net.shape[0] - 1, to_local(t[sel], p.t0, p.t1)) @ p.net
            out[sel] = H[:, :-1] / H[:, -1:]
        else:
            out[sel] = bezier.curve_eval(p.net, to_local(t[sel], p.t0, p.t1))
    return out


def _occ_points(curve, ts: list, dim: int) -> list:
    """OCC's points of ``curve`` (a ``Geom_Curve`` if ``dim == 3``, a ``Geom2d_Curve`` if
    2) at the parameters ``ts``: ``[curve.Value(t).Coord() for t in ts]``, bit for bit.
    OCC's ``Value`` is ``D0`` into a fresh point (``Geom_Curve::Value``,
    ``Geom2d_Curve::Value``); here ``D0`` writes one point object in turn, which saves
    the wrapping of a new point per parameter: 1.23 against 1.70 us a point on a
    rational B-spline (session 29).  ``tests/test_extract_fast.py`` compares both."""
    p = gp_Pnt() if dim == 3 else gp_Pnt2d()
    d0, coord = curve.D0, p.Coord
    out = []
    append = out.append
    for t in ts:
        d0(t, p)
        append(coord())
    return out


_CHECK_S = np.linspace(0.0, 1.0, 5)  # the local sample parameters of _check_curve per piece
_RAMP7 = np.arange(7, dtype=np.float64)  # np.linspace(first, last, 7) through _linspace
_RAMP17 = np.arange(17, dtype=np.float64)  # use_deviation's 17 parameters


def _check_curve(curve, pc: PiecewiseCurve, first: float, last: float, dim: int, tol: float):
    """Max distance between OCC's evaluation of ``curve`` and the pieces at sample t."""
    tt = np.array([(p.t0, p.t1) for p in pc.pieces])
    t0, t1 = tt[:, 0], tt[:, 1]
    # from_local(linspace(0, 1, 5), t0, t1) of every piece, in one product
    t = np.concatenate([(t0[:, None] + _CHECK_S[None, :] * (t1 - t0)[:, None]).ravel(),
                        _linspace(first, last, _RAMP7)])
    t = bezier._uclip(t, first, last)  # np.clip
    ours = _eval_pieces(pc, t)
    occ = np.array(_occ_points(curve, t.tolist(), dim))  # ((X, Y[, Z]) per parameter)
    return _max_row_norm(ours - occ)


def _check_curves(items, dim: int) -> list[float]:
    """``[_check_curve(curve, pc, first, last, dim, 0.0) for curve, pc, first, last in
    items]``, bit for bit, with one set of array operations per net shape for the
    one-piece curves with valid nets (their sample parameters are the same 12 local
    ones): the same element-wise operations, the products as one stacked ``matmul`` of
    the per-curve ``(12, n+1) @ (n+1, d+1)`` products (numpy calls BLAS once per item,
    with the per-curve row count), the OCC points as before.  Curves of several pieces
    of one shape with valid nets are checked together too (:func:`_check_pieces_many`:
    the same parameters and OCC points; the pieces' points from one contraction, equal
    to :func:`_eval_pieces`' to rounding).  Others (mixed degrees, invalid nets, a zero
    linspace step) go through :func:`_check_curve`."""
    out: list = [None] * len(items)
    groups: dict[tuple, list[int]] = {}
    multi: dict[tuple, list[int]] = {}
    for i, (curve, pc, first, last) in enumerate(items):
        ps = pc.pieces
        if len(ps) == 1:
            net = ps[0].net
            if (last - first) / 6 != 0 and np.isfinite(net).all() and (net[:, -1] > 0.0).all():
                groups.setdefault(net.shape, []).append(i)
                continue
        elif (last - first) / 6 != 0:
            shape = ps[0].net.shape
            if all(p.net.shape == shape for p in ps):
                multi.setdefault(shape, []).append(i)
                continue
        out[i] = _check_curve(curve, pc, first, last, dim, 0.0)
    for shape, idx in multi.items():
        for i, e in zip(idx, _check_pieces_many([items[i] for i in idx], shape)):
            # (None: a net not finite or a weight not positive: the general path)
            out[i] = e if e is not None else _check_curve(*items[i], dim, 0.0)
    for shape, idx in groups.items():
        pieces = [items[i][1].pieces[0] for i in idx]
        ends = np.array([(p.t0, p.t1, items[i][2], items[i][3]) for p, i in zip(pieces, idx)])
        t0, t1, first, last = (ends[:, j : j + 1] for j in range(4))  # (K, 1) each
        tp = t0 + _CHECK_S[None, :] * (t1 - t0)  # _check_curve's per-piece parameters
        tl = _RAMP7[None, :] * ((last - first) / 6)  # _linspace(first, last, _RAMP7)
        tl += first
        tl[:, -1:] = last
        t = bezier._uclip(np.concatenate([tp, tl], axis=1), first, last)  # (K, 12)
        K, T = t.shape
        B = bezier._bernstein(shape[0] - 1, ((t - t0) / (t1 - t0)).ravel()).reshape(K, T, shape[0])
        H = np.matmul(B, np.stack([p.net for p in pieces]))
        ours = H[..., :-1] / H[..., -1:]
        occ = []
        for i, row in zip(idx, t.tolist()):
            occ += _occ_points(items[i][0], row, dim)
        d = ours - np.array(occ).reshape(ours.shape)
        err = np.sqrt(np.add.reduce(d * d, axis=2)).max(axis=1).tolist()
        for i, e in zip(idx, err):
            out[i] = e
    return out


def _check_pieces_many(items, shape: tuple) -> list[float]:
    """:func:`_check_curve`'s value of each ``(curve, pc, first, last)`` of ``items``,
    curves of several pieces whose nets all have ``shape`` and are valid: the same sample
    parameters (5 per piece, 7 over the range, clipped) and OCC points; each parameter's
    piece and local parameter as :func:`_eval_pieces` finds them, all Bernstein rows in
    one call and all products in one contraction over the stacked nets (so the points
    equal ``_eval_pieces``' to rounding; ``tests/test_extract_fast.py`` compares).  None
    for a curve with a net that is not finite or a weight that is not positive."""
    ok = []
    for _, pc, _, _ in items:
        Nc = np.concatenate([p.net for p in pc.pieces])
        ok.append(bool(np.isfinite(Nc).all() and (Nc[:, -1] > 0.0).all()))
    good = [it for it, g in zip(items, ok) if g]
    vals = iter(_check_pieces_valid(good, shape) if good else [])
    return [next(vals) if g else None for g in ok]


def _check_pieces_valid(items, shape: tuple) -> list[float]:
    """:func:`_check_pieces_many` of curves whose nets are all valid."""
    n1 = shape[0]
    ts, ks, s_all, nets = [], [], [], []
    base = 0
    for curve, pc, first, last in items:
        pcs = pc.pieces
        breaks, t1s, _ = pc.piece_table()
        t0s = breaks[:-1]
        tp = t0s[:, None] + _CHECK_S[None, :] * (t1s - t0s)[:, None]
        t = bezier._uclip(np.concatenate([tp.ravel(), _linspace(first, last, _RAMP7)]), first, last)
        k = np.minimum(np.maximum(np.searchsorted(breaks, t, side="right") - 1, 0), len(pcs) - 1)
        s_all.append((t - t0s[k]) / (t1s[k] - t0s[k]))
        ks.append(k + base)
        ts.append(t)
        nets.extend(p.net for p in pcs)
        base += len(pcs)
    N = np.concatenate(nets).reshape(base, n1, shape[1])
    k = np.concatenate(ks)
    B = bezier._bernstein(n1 - 1, np.concatenate(s_all))
    H = np.einsum("ij,ijk->ik", B, N[k])
    ours = H[:, :-1] / H[:, -1:]
    out = []
    start = 0
    for (curve, _, _, _), t in zip(items, ts):
        # a piece's last sample is usually the next piece's first (next to it in t): OCC
        # evaluates each run of equal parameters once (the same point, so the same check)
        new = np.empty(len(t), dtype=bool)
        new[0] = True
        np.not_equal(t[1:], t[:-1], out=new[1:])
        occ = np.array(_occ_points(curve, t[new].tolist(), shape[1] - 1))[np.cumsum(new) - 1]
        out.append(_max_row_norm(ours[start:start + len(t)] - occ))
        start += len(t)
    return out


def curve_to_pieces(curve, first: float, last: float, dim: int, tol: float, ptol: float):
    """Convert an OCC curve (``Geom_Curve`` if ``dim == 3``, ``Geom2d_Curve`` if 2) on
    ``[first, last]`` to a :class:`PiecewiseCurve` in the same parameter.

    ``tol`` is the largest accepted deviation between OCC's evaluation and the pieces
    (checked at sample parameters, except where a proof gives it: a line, whose piece is
    exact by construction, and a circle or ellipse whose proven bound leaves room for
    OCC's rounding: :func:`_proven`); ``ptol`` a parametric tolerance. Returns
    ``(PiecewiseCurve | None, problems)``; never raises for geometric trouble."""
    pc, problems, base = _pieces_unchecked(curve, first, last, dim, ptol)
    if pc is None:
        return None, problems
    if _proven(base, pc, dim, tol):
        return pc, problems
    err = _check_curve(curve, pc, first, last, dim, tol)
    if not err <= tol:
        problems.append(_check_message(base, err, tol))
    return pc, problems


def _exact_line(base, dim: int) -> bool:
    """Whether the unwrapped curve ``base`` is a line, whose piece needs no sampled check.

    Its piece (:func:`_line_piece`) holds OCC's own points at ``first`` and ``last``
    with unit weights, so it is ``a + s (b - a)``, ``s = (t - first) / (last - first)``,
    and evaluates to ``a`` and ``b`` exactly at the two ends (Bernstein rows ``(1, 0)`` and
    ``(0, 1)``).  OCC's line is ``loc + t dir``.  Both are affine in ``t``, so their
    difference is affine and zero at both ends, hence zero over the whole range: what
    :func:`_check_curve` measured at its 12 parameters was the rounding of the two
    evaluations (at most 2.9e-11 on the 10,897 lines of the 11 medium benchmark rows,
    1.2e-13 for the lines in (u, v); session 25).  ``tests/test_extract_fast.py`` checks
    the pieces against OCC's points on random lines."""
    return isinstance(base, Geom_Line if dim == 3 else Geom2d_Line)


#: the curves :func:`_exact_conic` exempts from the sampled check, per dimension
_CONICS = {3: (Geom_Circle, Geom_Ellipse), 2: (Geom2d_Circle, Geom2d_Ellipse)}


def _exact_conic(base, pc: PiecewiseCurve, dim: int, tol: float) -> bool:
    """True when the unwrapped curve ``base`` is a circle or an ellipse whose pieces
    ``pc`` (:func:`_conic_pieces`) are within ``tol`` of OCC's evaluation by proof, so
    that they need no sampled check: ``2 pc.error <= tol``.

    The pieces are made from OCC's own placement and radii of ``base``: its location
    ``o``, directions ``X``, ``Y`` and radii ``rx``, ``ry`` (``rx = ry`` for a circle).
    :func:`ratess.native.circle_pieces` proves that, evaluated in floating point, they
    are within ``pc.error`` of ``o + rx cos t X + ry sin t Y`` at every ``t`` of the
    range, the interpolation remainder, the solve's residuals and the rounding of the
    nets and their evaluation (``native.rounding(o, rx, ry)``, 64 units in the last
    place of ``max|o_i| + rx + ry``) all counted.  That formula is what OCC evaluates
    (``ElCLib::CircleValue`` and ``EllipseValue``, 2-D and 3-D: ``A1 = rx cos t``,
    ``A2 = ry sin t``, each coordinate ``A1 X_i + A2 Y_i + o_i``), rounding each
    coordinate by at most ``10 u (rx + ry + |o_i|)`` (``u`` the unit roundoff; cos and
    sin to within one ulp, two products, two sums), so the point by at most
    ``sqrt(3) 10 u (max|o_i| + rx + ry)``, less than the part of ``pc.error`` that is
    ``native.rounding``.  Hence the value :func:`_check_curve` would measure is at most
    ``2 pc.error``, within ``tol`` here.  ``pc.arc`` is set for circles and ellipses
    only (not hyperbolas, which are checked); ``tests/test_extract_fast.py`` compares
    the pieces of random conics with OCC's points."""
    return (pc.arc is not None and isinstance(base, _CONICS[dim]) and math.isfinite(pc.error)
            and 2.0 * pc.error <= tol)


def _proven(base, pc: PiecewiseCurve, dim: int, tol: float) -> bool:
    """Whether the pieces ``pc`` of the unwrapped curve ``base`` are within ``tol`` of
    OCC's evaluation by proof: a line (:func:`_exact_line`) or a circle or ellipse
    (:func:`_exact_conic`); the others are checked at sample parameters."""
    return _exact_line(base, dim) or _exact_conic(base, pc, dim, tol)


def _check_message(base, err: float, tol: float) -> str:
    return (
        f"{type(base).__name__} conversion changed the parameterization "
        f"(max deviation {err:.3g} at equal parameters, accepted {tol:.3g})"
    )


def _curves_to_pieces(jobs, dim: int, ptol: float) -> list:
    """``curve_to_pieces(curve, first, last, dim, tol, ptol)`` of every job ``(curve,
    first, last, tol)``, the checks batched (:func:`_check_curves`, bit for bit).  An
    entry is None where a conversion raised (all of them if a check raised): the caller
    converts those itself, so that they raise where they did."""
    conv = []
    for curve, first, last, _ in jobs:
        try:
            conv.append(_pieces_unchecked(curve, first, last, dim, ptol))
        except Exception:
            conv.append(None)
    proven = [c is not None and c[0] is not None and _proven(c[2], c[0], dim, job[3]) for c, job in zip(conv, jobs)]
    todo = [k for k, c in enumerate(conv) if c is not None and c[0] is not None and not proven[k]]
    try:
        errs = _check_curves([(jobs[k][0], conv[k][0], jobs[k][1], jobs[k][2]) for k in todo], dim)
    except Exception:
        return [None] * len(jobs)
    out: list = [None] * len(jobs)
    for k, c in enumerate(conv):
        if c is not None and (c[0] is None or proven[k]):
            out[k] = (c[0], c[1])
    for k, err in zip(todo, errs):
        pc, problems, base = conv[k]
        tol = jobs[k][3]
        if not err <= tol:
            problems.append(_check_message(base, err, tol))
        out[k] = (pc, problems)
    return out


def _pieces_unchecked(curve, first: float, last: float, dim: int, ptol: float):
    """:func:`curve_to_pieces` without its check: ``(PiecewiseCurve | None, problems,
    base curve)``."""
    problems: list[str] = []
    if not (math.isfinite(first) and math.isfinite(last)) or last <= first:
        return None, [f"bad parameter range [{first!r}, {last!r}]"], None
    trimmed = Geom_TrimmedCurve if dim == 3 else Geom2d_TrimmedCurve
    line_t = Geom_Line if dim == 3 else Geom2d_Line
    bs_t = Geom_BSplineCurve if dim == 3 else Geom2d_BSplineCurve
    bz_t = Geom_BezierCurve if dim == 3 else Geom2d_BezierCurve
    base = _unwrap_curve(curve, trimmed)
    if isinstance(base, line_t):
        pc = _line_piece(base, first, last, dim)
    elif isinstance(base, (Geom_Circle, Geom_Ellipse, Geom_Hyperbola) if dim == 3
                    else (Geom2d_Circle, Geom2d_Ellipse, Geom2d_Hyperbola)):
        pc = _conic_pieces(base, first, last, dim)
    else:
        if isinstance(base, bs_t):
            bs = base
        elif isinstance(base, bz_t):  # a Bézier curve is a B-spline on [0, 1], same t
            bs = (GeomConvert if dim == 3 else Geom2dConvert).CurveToBSplineCurve_s(base)
        else:
            tc = trimmed(base, first, last)
            bs = (GeomConvert if dim == 3 else Geom2dConvert).CurveToBSplineCurve_s(tc)
        pc, probs = _pieces_from_bspline(bs, first, last, dim, ptol)
        problems += probs
    return pc, problems, base


# --------------------------------------------------------------------------- surfaces


class _BezierPatches:
    """The Bézier patches of the B-spline surface ``bs`` as OCC's converter
    (``GeomConvert_BSplineSurfaceToBezierSurface``) makes them, bit for bit, their poles
    read once.

    The converter's own steps on a copy of ``bs`` (segmented to its own bounds, every
    knot raised to the degree in both directions); patch ``(i, j)`` (0-based) is then
    poles ``i du .. i du + du`` by ``j dv .. j dv + dv`` of the copy (``du, dv`` the
    degrees), rational only where two of its weights next to each other (along either
    direction) differ by more than ``Epsilon`` of the first (``Geom_BezierSurface``'s
    test, ``np.spacing`` here): a patch of equal weights has weight 1 everywhere and its
    poles unscaled, and a rational one the copy's weights and its poles times them
    (``(w x, w y, w z, w)``, the double products).  The converter's ``Patch`` builds a Bézier
    surface for each patch, whose poles were then read patch by patch (each pole shared
    by up to four patches read up to four times); ``tests/test_extract_fast.py``
    compares both on random surfaces and on the samples'.

    ``u_knots``, ``v_knots``: the patches' ends (the copy's knots, as the converter's
    ``UKnots``/``VKnots`` give them)."""

    def __init__(self, bs):
        c = bs.Copy()
        c.Segment(*c.Bounds())
        c.IncreaseUMultiplicity(c.FirstUKnotIndex(), c.LastUKnotIndex(), c.UDegree())
        c.IncreaseVMultiplicity(c.FirstVKnotIndex(), c.LastVKnotIndex(), c.VDegree())
        self._c = c
        self.du, self.dv = c.UDegree(), c.VDegree()
        self.u_knots = [c.UKnot(i) for i in range(1, c.NbUKnots() + 1)]
        self.v_knots = [c.VKnot(i) for i in range(1, c.NbVKnots() + 1)]

    def nets(self, wanted) -> dict[tuple[int, int], np.ndarray]:
        """``{(i, j): net (du+1, dv+1, 4)}`` of the patches ``wanted`` (0-based pairs),
        homogeneous, from one read of the block of poles they span."""
        c, du, dv = self._c, self.du, self.dv
        wanted = sorted(wanted)
        if not wanted:
            return {}
        nu, nv = len(self.u_knots) - 1, len(self.v_knots) - 1
        if any(not (0 <= i < nu and 0 <= j < nv) for i, j in wanted):
            raise IndexError(f"no patch {wanted} among {nu} x {nv}")
        i0, i1 = min(i for i, _ in wanted), max(i for i, _ in wanted)
        j0, j1 = min(j for _, j in wanted), max(j for _, j in wanted)
        rows = range(i0 * du + 1, i1 * du + du + 2)  # the poles' 1-based indices
        cols = range(j0 * dv + 1, j1 * dv + dv + 2)
        pole = c.Pole
        xyz = np.array([pole(a, b).Coord() for a in rows for b in cols], dtype=np.float64).reshape(
            len(rows), len(cols), 3)
        rational = c.IsURational() or c.IsVRational()
        if rational:
            weight = c.Weight
            w = np.array([weight(a, b) for a in rows for b in cols], dtype=np.float64).reshape(len(rows), len(cols))
        out = {}
        for i, j in wanted:
            ra, ca = (i - i0) * du, (j - j0) * dv
            p = xyz[ra:ra + du + 1, ca:ca + dv + 1]
            net = np.empty((du + 1, dv + 1, 4))
            if rational:
                wk = w[ra:ra + du + 1, ca:ca + dv + 1]
                spacing = np.spacing(np.abs(wk))
                if (np.abs(wk[1:] - wk[:-1]) > spacing[:-1]).any() or (
                        np.abs(wk[:, 1:] - wk[:, :-1]) > spacing[:, :-1]).any():
                    net[..., :3] = p * wk[..., None]  # (the double products of p.X() * w)
                    net[..., 3] = wk
                    out[(i, j)] = net
                    continue
            net[..., :3] = p  # not rational: every weight is 1.0, x * 1.0 is x
            net[..., 3] = 1.0
            out[(i, j)] = net
        return out


def _multiplicities(breaks: np.ndarray, knots, mults, ptol: float) -> list[int]:
    """Multiplicity of each break value among ``knots`` (0 if it is not a knot)."""
    knots = np.asarray(knots, dtype=np.float64)
    breaks = np.asarray(breaks, dtype=np.float64)
    if not len(breaks):
        return []
    # per break the first nearest knot (np.argmin per row: the per-break argmin)
    near = np.argmin(np.abs(knots[None, :] - breaks[:, None]), axis=1).tolist()
    return [int(mults[k]) if abs(knots[k] - b) <= ptol else 0 for b, k in zip(breaks.tolist(), near)]


def _spans_1d(knots: np.ndarray, period: float | None, lo: float, hi: float, ptol: float):
    """Knot spans (span index, shift index n, span lo, span hi) meeting ``[lo, hi]``.

    ``knots`` are the distinct knots of the non-periodic surface; for a periodic direction
    (``period`` not None) spans are repeated shifted by ``n * period``."""
    N = len(knots) - 1
    shifts = [0]
    if period is not None:
        n_lo = math.floor((lo - knots[0] + ptol) / period)
        n_hi = math.ceil((hi - knots[-1] - ptol) / period)
        shifts = list(range(n_lo, max(n_lo, n_hi) + 1))
    out = []
    for n in shifts:
        off = n * period if period is not None else 0.0
        for i in range(N):
            a, b = knots[i] + off, knots[i + 1] + off
            if a < hi - ptol and b > lo + ptol:
                out.append((i, n, a, b))
    if not out:  # a face of (almost) zero width: keep the spans touching it
        for n in shifts:
            off = n * period if period is not None else 0.0
            for i in range(N):
                a, b = knots[i] + off, knots[i + 1] + off
                if a <= hi + ptol and b >= lo - ptol:
                    out.append((i, n, a, b))
                    break
            if out:
                break
    return out


def _extend_spans(spans, lo: float, hi: float):
    """Stretch the first/last kept span of a non-periodic direction to reach ``lo``/``hi``."""
    spans = list(spans)
    i, n, a, b = spans[0]
    if lo < a:
        spans[0] = (i, n, lo, b)
    i, n, a, b = spans[-1]
    if hi > b:
        spans[-1] = (i, n, a, hi)
    return spans


def _continuity_1d(spans, deg: int, mults: list[int], seam_mult: int | None) -> list[int]:
    """Continuity at the interior breaks between consecutive kept spans."""
    out = []
    for (i0, n0, _, _), (i1, n1, _, _) in zip(spans[:-1], spans[1:]):
        if n1 == n0:
            out.append(deg - mults[i1])  # the knot between span i1-1 and i1
        else:  # across the period boundary: the periodic seam knot
            out.append(deg - (seam_mult if seam_mult is not None else deg))
    return out


def _extrapolation_gap(surface, axis: int, beyond: float, edge: float, uv_bounds) -> float:
    """Largest 3D distance between the surface extrapolated to parameter ``beyond`` and
    its boundary at ``edge`` along ``axis`` (0: u, 1: v), sampled across the face."""
    lo, hi = (uv_bounds[2], uv_bounds[3]) if axis == 0 else (uv_bounds[0], uv_bounds[1])
    worst = 0.0
    for w in np.linspace(lo, hi, 9):
        a = surface.Value(beyond, w) if axis == 0 else surface.Value(w, beyond)
        b = surface.Value(edge, w) if axis == 0 else surface.Value(w, edge)
        worst = max(worst, a.Distance(b))
    return worst


def _exact_extrusion(base) -> bool:
    """True for a surface of linear extrusion ``S(u, v) = C(u) + v D`` whose basis curve
    ``C`` is a line, B-spline or Bézier curve (through trimmed curves): OCC's B-spline
    conversion of such a surface (``GeomConvert::SurfaceToBSplineSurface``) is exact and
    keeps both parameters (``C``'s B-spline form, segmented to the face's ``u`` range,
    times a degree-1 ``v``), so the face's own pcurves stay valid (session 14; the
    conversion is checked against OCC's surface like any other, and
    tests/test_native_extrusion.py compares it densely)."""
    return isinstance(base, Geom_SurfaceOfLinearExtrusion) and _spline_basis(base)


def surface_to_patches(surface, uv_bounds, tol: float, ptol: float, excess_tol: float = 0.0):
    """Split a located OCC surface into rational Bézier patches covering ``uv_bounds``.

    ``tol``: accepted deviation between OCC's surface and the patches at equal parameters;
    ``ptol``: parametric tolerance; ``excess_tol``: accepted 3D gap where the UV box reaches
    beyond a non-periodic surface's knot range (the face's tolerance).
    Returns ``(patches, u_knots, v_knots, u_continuity, v_continuity, problems)``."""
    problems: list[str] = []
    base = _unwrap_surface(surface)
    umin, umax, vmin, vmax = uv_bounds
    if isinstance(base, Geom_BSplineSurface):
        bs = base
    elif isinstance(base, Geom_BezierSurface):
        bs = GeomConvert.SurfaceToBSplineSurface_s(base)
    elif _exact_extrusion(base):
        # the basis curve's own range where the face's u range passes it (a
        # non-periodic curve): the patches' extension below covers the excess, checked
        u0, u1 = umin, umax
        if not base.IsUPeriodic():
            c0, c1, _, _ = base.Bounds()
            u0, u1 = max(umin, c0), min(umax, c1)
        bs = GeomConvert.SurfaceToBSplineSurface_s(Geom_RectangularTrimmedSurface(base, u0, u1, vmin, vmax))
    else:
        trimmed = Geom_RectangularTrimmedSurface(base, umin, umax, vmin, vmax)
        bs = GeomConvert.SurfaceToBSplineSurface_s(trimmed)
        problems.append(f"surface was a {type(base).__name__} after NurbsConvert; converted it")
    cp = bs.Copy()
    u_period = cp.UPeriod() if cp.IsUPeriodic() else None
    v_period = cp.VPeriod() if cp.IsVPeriodic() else None
    u_seam = cp.UMultiplicity(1) if u_period is not None else None
    v_seam = cp.VMultiplicity(1) if v_period is not None else None
    if u_period is not None:
        cp.SetUNotPeriodic()
    if v_period is not None:
        cp.SetVNotPeriodic()
    conv = _BezierPatches(cp)
    # the patch boundaries (a non-periodic copy of a periodic surface has unclamped end
    # knots outside its range, so the surface's own knot list is not the patch list)
    uk = np.array(conv.u_knots)
    vk = np.array(conv.v_knots)
    um = _multiplicities(uk, [cp.UKnot(i) for i in range(1, cp.NbUKnots() + 1)],
                         [cp.UMultiplicity(i) for i in range(1, cp.NbUKnots() + 1)], ptol)
    vm = _multiplicities(vk, [cp.VKnot(i) for i in range(1, cp.NbVKnots() + 1)],
                         [cp.VMultiplicity(i) for i in range(1, cp.NbVKnots() + 1)], ptol)
    # a face whose UV box reaches beyond a non-periodic surface's knot range uses the
    # patches' polynomial extrapolation there; harmless when the 3D gap between the
    # extrapolated boundary and the surface's own is within the face's tolerance
    for axis, lo, hi, kn, per in ((0, umin, umax, uk, u_period), (1, vmin, vmax, vk, v_period)):
        if per is not None:
            continue
        for beyond, edge in ((lo, kn[0]), (hi, kn[-1])):
            if abs(beyond - edge) <= ptol or kn[0] - ptol <= beyond <= kn[-1] + ptol:
                continue
            gap = _extrapolation_gap(surface, axis, beyond, edge, uv_bounds)
            if not gap <= excess_tol:
                name = "uv"[axis]
                problems.append(
                    f"face {name} range [{lo:.9g}, {hi:.9g}] exceeds the surface's knot "
                    f"range [{kn[0]:.9g}, {kn[-1]:.9g}]: the patches extrapolate, "
                    f"{gap:.3g} away from the surface's boundary (face tolerance "
                    f"{excess_tol:.3g})"
                )
    uspans = _spans_1d(uk, u_period, umin, umax, ptol)
    vspans = _spans_1d(vk, v_period, vmin, vmax, ptol)
    # a non-periodic direction whose knot range misses part of the UV box (pcurves just
    # beyond the surface's boundary): extend the end patches polynomially to cover it
    if u_period is None:
        uspans = _extend_spans(uspans, umin, umax)
    if v_period is None:
        vspans = _extend_spans(vspans, vmin, vmax)
    nets = conv.nets({(i, j) for i, _, _, _ in uspans for j, _, _, _ in vspans})
    patches = []
    Nu, Nv = len(uk) - 1, len(vk) - 1
    for i, n, ua, ub in uspans:
        for j, m, va, vb in vspans:
            net = nets[(i, j)]
            if ua != uk[i] + (n * u_period if u_period else 0.0) or ub != uk[i + 1] + (
                n * u_period if u_period else 0.0
            ):
                k0, k1 = uk[i], uk[i + 1]
                net = _reparam_net(net, float(to_local(ua, k0, k1)), float(to_local(ub, k0, k1)))
            if va != vk[j] + (m * v_period if v_period else 0.0) or vb != vk[j + 1] + (
                m * v_period if v_period else 0.0
            ):
                k0, k1 = vk[j], vk[j + 1]
                net = np.swapaxes(
                    _reparam_net(
                        np.swapaxes(net, 0, 1), float(to_local(va, k0, k1)), float(to_local(vb, k0, k1))
                    ),
                    0,
                    1,
                ).copy()
            if (net[..., 3] <= 0).any():
                problems.append(f"patch {(i, j)} extended beyond the knot range has non-positive weights")
            patches.append(
                Patch(net, (float(ua), float(ub)), (float(va), float(vb)), (i + n * Nu, j + m * Nv))
            )
    u_knots = np.array([s[2] for s in uspans] + [uspans[-1][3]])
    v_knots = np.array([s[2] for s in vspans] + [vspans[-1][3]])
    u_cont = _continuity_1d(uspans, cp.UDegree(), um, u_seam)
    v_cont = _continuity_1d(vspans, cp.VDegree(), vm, v_seam)
    # check: OCC's surface against the patches at the centre and corners of each patch
    err = _check_patches(surface, patches)
    if not err <= tol:
        problems.append(
            f"surface patches deviate from OCC's surface by {err:.3g} at equal parameters "
            f"(accepted {tol:.3g})"
        )
    return patches, u_knots, v_knots, u_cont, v_cont, problems


_PATCH_UU, _PATCH_VV = (
    g.ravel() for g in np.meshgrid(*([np.array([0.0, 0.5, 1.0, 0.25, 0.75])] * 2), indexing="ij")
)  # (25,) each: the local sample parameters of _check_patches
_CORNER_UU, _CORNER_VV = np.array([0.0, 1.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0, 1.0])  # its corners


def _occ_surface_points(surface, us: list, vs: list) -> list:
    """OCC's points of the ``Geom_Surface`` ``surface`` at the parameter pairs of ``us``
    and ``vs``: ``[surface.Value(u, v).Coord() for u, v in zip(us, vs)]``, bit for bit
    (``Geom_Surface::Value`` is ``D0`` into a fresh point), written by ``D0`` into one
    point object in turn (:func:`_occ_points`)."""
    p = gp_Pnt()
    d0, coord = surface.D0, p.Coord
    out = []
    append = out.append
    for u, v in zip(us, vs):
        d0(u, v, p)
        append(coord())
    return out


def _check_patches(surface, patches: list[Patch], affine: bool = False) -> float:
    """Max distance between OCC's surface and the patches at 25 local parameters each,
    or at the 4 corners of each patch when ``affine``: a plane and its patch of degree
    (1, 1) with unit weights (:func:`_native_surface`: the bilinear net of four points of
    the affine map, which is that map) are both affine in ``(u, v)``, so their distance
    is a convex function whose maximum over the patch is at a corner (session 25; the
    same argument as for the edge-use deviations of straight edges, session 14).

    A valid net (3-D float64, finite, positive weights: what ``bezier.surface_eval``
    accepts) is evaluated with the products of ``bezier._eval_pairs`` on the Bernstein
    rows of the fixed parameters, computed once per degree; any other goes through
    ``surface_eval`` (which raises on it, as before)."""
    uu, vv = (_CORNER_UU, _CORNER_VV) if affine else (_PATCH_UU, _PATCH_VV)
    rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    worst = 0.0
    for p in patches:
        net = p.net
        if (
            isinstance(net, np.ndarray) and net.dtype == np.float64 and net.ndim == 3
            and net.shape[0] >= 1 and net.shape[1] >= 1 and net.shape[2] >= 2
            and np.isfinite(net).all() and (net[..., -1] > 0.0).all()
        ):
            n, m = net.shape[0] - 1, net.shape[1] - 1
            if n not in rows:
                rows[n] = (bezier._bernstein(n, uu), bezier._bernstein(n, vv))
            if m not in rows:
                rows[m] = (bezier._bernstein(m, uu), bezier._bernstein(m, vv))
            tmp = np.einsum("ni,ijk->njk", rows[n][0], net)
            H = np.einsum("njk,nj->nk", tmp, rows[m][1])
            ours = H[:, :-1] / H[:, -1:]
        else:
            ours = bezier.surface_eval(net, uu, vv)
        u = from_local(uu, *p.u_range).tolist()
        v = from_local(vv, *p.v_range).tolist()
        occ = np.array(_occ_surface_points(surface, u, v))
        worst = max(worst, _max_row_norm(ours - occ))
    return worst


def measure_conversion_error(converted, original, uv_bounds, n: int = 9) -> float:
    """Measured estimate of the distance between the converted surface and the original
    one: sample the converted surface on an ``n x n`` grid over the face's UV box, project
    each point onto the original surface (``GeomAPI_ProjectPointOnSurf``) and take the
    largest distance.  An estimate only: the UV box may reach outside the trimmed face, and
    the maximum between samples is not bounded."""
    umin, umax, vmin, vmax = uv_bounds
    worst = 0.0
    for u in np.linspace(umin, umax, n):
        for v in np.linspace(vmin, vmax, n):
            p = converted.Value(float(u), float(v))
            proj = GeomAPI_ProjectPointOnSurf(p, original)
            if proj.NbPoints() == 0:
                return math.inf
            worst = max(worst, proj.LowerDistance())
    return worst


# --------------------------------------------------------------------------- faces


def _surface_type(face) -> str:
    try:
        return SURFACE_TYPES.get(BRepAdaptor_Surface(TopoDS.Face(face), False).GetType(), "other")
    except Exception:
        return "other"


def _surface_axes(face):
    """``(kind, frame (4, 3), R, r)`` of a torus, sphere, cylinder or cone face (origin,
    X, Y, Z of its position, located; a sphere as ``R = 0``, ``r`` its radius; a cylinder
    ``r = 0``; a cone ``R`` its reference radius, ``r`` its semi-angle), else None.  The mesher
    uses it only where a patch's net equals the one these give (docs/guarantee.md,
    section 7, "Tori and spheres")."""
    try:
        surf = BRepAdaptor_Surface(TopoDS.Face(face), True)
        t = surf.GetType()
        if t == GeomAbs_SurfaceType.GeomAbs_Torus:
            g = surf.Torus()
            kind, R, r = "torus", g.MajorRadius(), g.MinorRadius()
        elif t == GeomAbs_SurfaceType.GeomAbs_Sphere:
            g = surf.Sphere()
            kind, R, r = "sphere", 0.0, g.Radius()
        elif t == GeomAbs_SurfaceType.GeomAbs_Cylinder:
            g = surf.Cylinder()
            kind, R, r = "cylinder", g.Radius(), 0.0
        elif t == GeomAbs_SurfaceType.GeomAbs_Cone:
            g = surf.Cone()
            kind, R, r = "cone", g.RefRadius(), g.SemiAngle()
        else:
            return None
        ax = g.Position()
        frame = np.array([[p.X(), p.Y(), p.Z()] for p in (ax.Location(), ax.XDirection(), ax.YDirection(), ax.Direction())])
        return kind, frame, float(R), float(r)
    except Exception:
        return None


def _use_ends(use: EdgeUse) -> tuple[np.ndarray, np.ndarray]:
    """UV start and end of an edge use, in the wire's direction."""
    t0, t1 = use.pcurve.t_range
    ends = _eval_pieces(use.pcurve, np.array([t0, t1]))
    return (ends[1], ends[0]) if use.reversed else (ends[0], ends[1])


def _chain_uses(uses: list[EdgeUse]) -> list[EdgeUse]:
    """Order edge uses into a connected loop, greedily by UV end points (each next use is
    the unused one whose start is nearest the current end)."""
    if not uses:
        return uses
    ends = [_use_ends(u) for u in uses]
    order = [0]
    left = set(range(1, len(uses)))
    while left:
        end = ends[order[-1]][1]
        k = min(left, key=lambda j: float(np.linalg.norm(ends[j][0] - end)))
        order.append(k)
        left.remove(k)
    return [uses[k] for k in order]


def _loop_gap(uses: list[EdgeUse]) -> float:
    """Largest UV gap between consecutive uses of a loop (closing gap included)."""
    if not uses:
        return 0.0
    ends = [_use_ends(u) for u in uses]
    return max(
        float(np.linalg.norm(ends[k][1] - ends[(k + 1) % len(uses)][0])) for k in range(len(uses))
    )


def use_deviation(edge, face, surface, c2d, n: int = 17, adaptor=None) -> tuple[float, float]:
    """OCC's own ``max |edge(t) - surface(pcurve(t))|`` over ``n`` parameters of an edge
    use (the vertex stands in for a degenerate edge's 3D curve), and the edge tolerance.

    OCC measures it: ``BRepLib_ValidateEdge`` in its equal-parameter mode, at the ``n``
    parameters ``((n-1-i) first + i last) / (n-1)`` of the pcurve's range, both curves
    evaluated through OCC's adaptors (session 28; before, each point was asked for in
    its own call, 55 us a use).  Its figure is 1.00001 times the largest distance it
    found: a report of pcurves that miss their edges, conservative by that factor.
    ``adaptor``: a ``GeomAdaptor_Surface`` of ``surface``, shared by a face's uses
    (made here when None).

    A straight edge whose pcurve is a line on a plane, or a line of constant ``u`` on a
    cylinder or cone (:func:`_affine_use`), is measured at its two ends only: there
    ``edge(t) - surface(pcurve(t))`` is affine in ``t``, so its norm is convex and its
    maximum over the whole range is at an end (exactly; the ``n`` parameters include both
    ends, so the ``n``-point value cannot be larger, up to rounding)."""
    tol = BRep_Tool.Tolerance_s(edge)
    first, last = BRep_Tool.Range_s(edge, face)
    if BRep_Tool.Degenerated_s(edge):
        v1, v2 = TopoDS_Vertex(), TopoDS_Vertex()
        TopExp.Vertices_s(edge, v1, v2)
        if v1.IsNull():
            return math.nan, tol
        pole = BRep_Tool.Pnt_s(v1)
        return _deviation_at(surface, c2d, lambda t: pole, first, last, n), tol
    c3d = BRep_Tool.Curve_s(edge, 0.0, 0.0)
    if c3d is None:
        return math.nan, tol
    if _affine_use(c3d, surface, c2d):
        cval, sval, value = c2d.Value, surface.Value, c3d.Value
        return max([0.0, *(sval(*cval(t).Coord()).Distance(value(t)) for t in (first, last))]), tol
    if not first <= last:  # (OCC's adaptors refuse a reversed range; NaN too)
        return _deviation_at(surface, c2d, c3d.Value, first, last, n), tol
    if adaptor is None:
        adaptor = GeomAdaptor_Surface(surface)
    check = BRepLib_ValidateEdge(GeomAdaptor_Curve(c3d, first, last),
                                 Adaptor3d_CurveOnSurface(Geom2dAdaptor_Curve(c2d, first, last), adaptor), True)
    check.SetControlPointsNumber(n - 1)
    check.Process()
    if not check.IsDone():  # (only in its projection mode, which equal ranges never take)
        return math.nan, tol
    return check.GetMaxDistance(), tol


def _deviation_at(surface, c2d, ref, first: float, last: float, n: int) -> float:
    """``max |ref(t) - surface(c2d(t))|`` over ``np.linspace(first, last, n)``, OCC's
    points asked for one at a time (``ref``: the edge's point at ``t``)."""
    cval, sval = c2d.Value, surface.Value
    ts = (_linspace(first, last, _RAMP17) if n == 17 else np.linspace(first, last, n)).tolist()
    # max() over the list is the running max(worst, d) from 0.0 (the same comparisons)
    return max([0.0, *(sval(*cval(t).Coord()).Distance(ref(t)) for t in ts)])


def _affine_use(c3d, surface, c2d) -> bool:
    """True when ``c3d`` is a line and ``surface(c2d(t))`` affine in ``t``: ``c2d`` a line
    on a plane, or a line of constant ``u`` (direction ``(0, ±1)``) on a cylinder or cone,
    whose ``v`` runs along a straight generator at unit speed."""
    if not isinstance(c3d, Geom_Line) or not isinstance(c2d, Geom2d_Line):
        return False
    base = _unwrap_surface(surface)
    if isinstance(base, Geom_Plane):
        return True
    return isinstance(base, (Geom_CylindricalSurface, Geom_ConicalSurface)) and c2d.Direction().X() == 0.0


def _uv_tol(cf, check_rtol: float) -> float:
    """The pcurve check tolerance of converted face ``cf``: relative to its UV extent."""
    try:
        uv = BRepTools.UVBounds_s(TopoDS.Face(cf))
        uv_size = max(1.0, *(abs(x) for x in uv if math.isfinite(x)))
    except Exception:
        uv_size = 1.0
    return check_rtol * uv_size * 10


def _prefill_jobs(conv_faces, check_rtol: float, ptol: float, cache: dict | None = None) -> tuple[list, list]:
    """The pcurve conversions :func:`_wire_uses` will make, as ``(keys, jobs)``: each
    job ``(pcurve, first, last, tol)`` for :func:`_curves_to_pieces`, once per cache key
    (:func:`_pcurve_key`: the pcurve's identity, range and tolerance, so a converted job
    is what ``_pcurve_pieces`` would compute).  Faces without a surface or with bad UV
    bounds (whose loops are never read) are left out; anything that raises is left to
    the extraction, to raise there.  ``cache``: where each face's pcurve tolerance and
    UV bounds go for its extraction (:func:`_face_uv`), which asks for the same two."""
    jobs, keys, seen = [], [], set()
    for cf in conv_faces:
        try:
            tol = _uv_tol(cf, check_rtol)
            fwd = TopoDS.Face(cf.Oriented(TopAbs_FORWARD))
            if BRep_Tool.Surface_s(fwd) is None:
                continue
            uv = tuple(float(x) for x in BRepTools.UVBounds_s(fwd))
            if cache is not None:
                cache[(_FACE_UV, id(cf))] = (cf, tol, uv)
            if not all(math.isfinite(x) for x in uv) or uv[1] < uv[0] or uv[3] < uv[2]:
                continue
            for wire in _explore(fwd, TopAbs_WIRE):
                for e in _explore(wire, TopAbs_EDGE):
                    e = TopoDS.Edge(e)
                    c2d = BRep_Tool.CurveOnSurface_s(e, fwd, 0.0, 0.0)
                    if c2d is None:
                        continue
                    first, last = BRep_Tool.Range_s(e, fwd)
                    key = _pcurve_key(c2d, first, last, tol, ptol)
                    if key in seen:
                        continue
                    seen.add(key)
                    # (the job holds c2d, and so its identity, until the cache does)
                    jobs.append((c2d, first, last, tol))
                    keys.append(key)
        except Exception:
            continue
    return keys, jobs


#: the first item of a :func:`_prefill_jobs` cache key (no pcurve key starts with it)
_FACE_UV = "face uv"


def _face_uv(cf, check_rtol: float, cache: dict | None) -> tuple:
    """``(uv_tol, uv)`` of converted face ``cf`` as :func:`_prefill_jobs` kept them in
    ``cache`` (the same two OCC calls, made once per face: each asks OCC for the bounds
    of the face's pcurves, 11 us a face on the medium benchmark rows), else
    ``(_uv_tol(cf, check_rtol), None)``: the extraction then asks OCC for the bounds
    itself.  The entry holds ``cf`` and is used for that very object only."""
    hit = cache.get((_FACE_UV, id(cf))) if cache is not None else None
    if hit is not None and hit[0] is cf:
        return hit[1], hit[2]
    return _uv_tol(cf, check_rtol), None


def _prefill_pcurves(keys: list, jobs: list, results: list, cache: dict) -> None:
    """Fill ``cache`` with the converted pcurves of :func:`_prefill_jobs` (``results``:
    :func:`_curves_to_pieces` of ``jobs``) as :func:`_pcurve_pieces` keeps them (the
    converted curves themselves: nothing else holds them)."""
    for key, job, res in zip(keys, jobs, results):
        if res is not None and key not in cache:
            cache[key] = (job[0], _read_only(res[0]), list(res[1]))


#: the estimated work (pieces) below which the curve conversions run in this process:
#: forking a process that holds the document, and sending the pieces back, cost more
#: than the second core gives on smaller files (session 16)
_PARALLEL_CURVE_WORK = 2000
#: parts per process of the work, handed out heaviest first
_CURVE_CHUNKS_PER_WORKER = 4


def _job_work(job) -> int:
    """A job's expected cost for :func:`_convert_curve_jobs`: the knots of a B-spline
    curve (about its pieces), else 1."""
    nk = getattr(job[0], "NbKnots", None)
    return int(nk()) if nk is not None else 1


def _convert_curve_jobs(jobs2d: list, jobs3d: list, ptol: float, workers: int) -> tuple[list, list]:
    """``(_curves_to_pieces(jobs2d, 2, ptol), _curves_to_pieces(jobs3d, 3, ptol))``, the
    same values, on ``workers`` processes when the work is large enough
    (:data:`_PARALLEL_CURVE_WORK`): each job list is cut into contiguous chunks
    (``_curves_to_pieces`` converts and checks every job by itself: a chunk's values are
    those of the whole batch), computed by :func:`ratess.parallel.fork_map` (the
    children read the parent's OCC curves, inherited by ``fork``), a child's pieces sent
    back as one array per chunk (:func:`_encode_curves`: pickling each piece cost as much
    as converting it).  A chunk whose check raised comes back as ``None`` entries, as the
    whole batch would: the extraction converts those itself, where they raise."""
    w2 = [_job_work(j) for j in jobs2d] if workers > 1 else []
    w3 = [_job_work(j) for j in jobs3d] if workers > 1 else []
    total = sum(w2) + sum(w3)
    if workers <= 1 or total < _PARALLEL_CURVE_WORK:
        return _curves_to_pieces(jobs2d, 2, ptol), _curves_to_pieces(jobs3d, 3, ptol)
    target = total / (workers * _CURVE_CHUNKS_PER_WORKER)
    items, weights = [], []
    for dim, jobs, w in ((2, jobs2d, w2), (3, jobs3d, w3)):
        start, acc = 0, 0
        for i, x in enumerate(w):
            acc += x
            if acc >= target or i == len(w) - 1:
                items.append((dim, start, i + 1))
                weights.append(acc)
                start, acc = i + 1, 0
    parent = os.getpid()
    lists = {2: jobs2d, 3: jobs3d}

    def run(item):
        dim, a, b = item
        res = _curves_to_pieces(lists[dim][a:b], dim, ptol)
        return res if os.getpid() == parent else _encode_curves(res)

    out = {2: [], 3: []}
    for (dim, _, _), (raised, val) in zip(items, fork_map(run, items, workers, weights=weights, min_items=2)):
        if raised:  # (_curves_to_pieces does not raise: its own failures are None entries)
            raise val
        out[dim].extend(_decode_curves(val) if isinstance(val, _EncodedCurves) else val)
    return out[2], out[3]


@dataclass
class _EncodedCurves:
    """:func:`_curves_to_pieces`' results in a few arrays (:func:`_encode_curves`)."""

    meta: list  # per entry: None, (None, problems) or (pieces, continuity, error, arc, problems)
    t: np.ndarray  # (P, 2) every piece's (t0, t1)
    rows: np.ndarray  # (P,) every piece's net row count
    nets: np.ndarray | None  # (sum rows, d+1) the nets stacked; None without pieces


def _encode_curves(results: list) -> _EncodedCurves:
    """``results`` of :func:`_curves_to_pieces` as :class:`_EncodedCurves` (exact
    doubles; :func:`_decode_curves` rebuilds them)."""
    meta, t, rows, nets = [], [], [], []
    for r in results:
        if r is None or r[0] is None:
            meta.append(r)
            continue
        pc, probs = r
        meta.append((len(pc.pieces), list(pc.continuity), pc.error, pc.arc, list(probs)))
        for p in pc.pieces:
            t.append((p.t0, p.t1))
            rows.append(p.net.shape[0])
            nets.append(p.net)
    return _EncodedCurves(meta, np.array(t, dtype=np.float64).reshape(-1, 2), np.array(rows, dtype=np.int64),
                          np.concatenate(nets) if nets else None)


def _decode_curves(enc: _EncodedCurves) -> list:
    """The :func:`_curves_to_pieces` results :func:`_encode_curves` encoded: the same
    values; each piece's net a row block of one array (the blocks do not overlap)."""
    offs = np.concatenate([np.zeros(1, dtype=np.int64), np.cumsum(enc.rows, dtype=np.int64)])
    t0, t1 = np.ascontiguousarray(enc.t[:, 0]), np.ascontiguousarray(enc.t[:, 1])
    out: list = []
    k = 0
    for m in enc.meta:
        if m is None or m[0] is None:
            out.append(m)
            continue
        n, continuity, error, arc, probs = m
        a, b = int(offs[k]), int(offs[k + n])
        # (its lookup tables come with it, as views of the arrays received: every
        # process of a tessellation team would otherwise build them for itself)
        pc = PiecewiseCurve.from_blocks(t0[k:k + n], t1[k:k + n], offs[k:k + n + 1] - a, enc.nets[a:b], continuity,
                                        error=error, arc=arc)
        k += n
        out.append((pc, probs))
    return out


def _pcurve_key(c2d, first: float, last: float, tol: float, ptol: float) -> tuple:
    """The key of a pcurve's conversion in the extraction's cache: a line, circle or
    ellipse by its geometry (OCCT computes the pcurves of edges on planes afresh at every
    ``CurveOnSurface`` call, a new object each time, whose conversion is the same: a
    function of the geometry and the range), any other curve by its identity."""
    if isinstance(c2d, Geom2d_Line):
        pos = c2d.Position()
        return ("line", *pos.Location().Coord(), *pos.Direction().Coord(), first, last, tol, ptol)
    if isinstance(c2d, (Geom2d_Circle, Geom2d_Ellipse)):
        pos = c2d.Position()
        radii = (c2d.Radius(),) if isinstance(c2d, Geom2d_Circle) else (c2d.MajorRadius(), c2d.MinorRadius())
        return ("conic", *pos.Location().Coord(), *pos.XDirection().Coord(), *pos.YDirection().Coord(), *radii,
                first, last, tol, ptol)
    return ("pcurve", id(c2d), first, last, tol, ptol)


def _pcurve_pieces(c2d, first: float, last: float, tol: float, ptol: float, cache: dict | None):
    """``curve_to_pieces(c2d, first, last, 2, tol, ptol)``, converted once per pcurve.

    The located instances of one part share their TShapes, so the pcurve of an edge on a
    face (its location relative to the face's, hence the same ``Geom2d_Curve``) comes back
    for every instance.  ``cache`` keeps each conversion under the identity of the
    ``Geom2d_Curve`` it came from, which the cache holds, so the identity stays that
    curve's; every use of it gets the same :class:`~ratess.brep.PiecewiseCurve` (no
    one modifies a curve once it is built, and its nets are made read-only, so that no
    one can change what the other uses see: session 21; it copied the pieces for every
    use before, 17,000 copies on 11 medium corpus rows, and each copy built its lookup
    tables again) and a problems list of its own."""
    if cache is None:
        return curve_to_pieces(c2d, first, last, 2, tol, ptol)
    key = _pcurve_key(c2d, first, last, tol, ptol)
    hit = cache.get(key)
    if hit is None:
        pc, probs = curve_to_pieces(c2d, first, last, 2, tol, ptol)
        cache[key] = (c2d, _read_only(pc), list(probs))
        return pc, probs
    return hit[1], list(hit[2])


def _read_only(pc: PiecewiseCurve | None) -> PiecewiseCurve | None:
    """``pc`` with every piece's net made read-only (the cache's curves are shared)."""
    if pc is not None:
        for p in pc.pieces:
            p.net.flags.writeable = False
    return pc


def _wire_uses(
    wire, face, edge_map, tol, ptol, problems: list[str], surface=None, use_tol_factor=None,
    cache: dict | None = None,
) -> list[EdgeUse]:
    """The edge uses of ``wire`` (of the FORWARD face) in connected order.

    With ``surface`` and ``use_tol_factor``, each use whose OCC deviation
    (:func:`use_deviation`) exceeds ``use_tol_factor`` times the edge tolerance is reported."""
    stored = []
    exp = TopExp_Explorer(wire, TopAbs_EDGE)  # composes the wire's orientation
    while exp.More():
        stored.append(TopoDS.Edge(exp.Current()))
        exp.Next()
    ordered = []
    wexp = BRepTools_WireExplorer(TopoDS.Wire(wire), face)
    while wexp.More():
        # Current() is the edge as oriented in the wire (Orientation() is the orientation
        # of the current *vertex* in the edge, not the edge's)
        ordered.append(TopoDS.Edge(wexp.Current()))
        wexp.Next()
    rechain = False
    if len(ordered) != len(stored):  # it stops at some poles and non-manifold vertices
        ordered = stored
        rechain = True
    uses = []
    adaptor = None  # the surface's, for use_deviation, made once
    for e in ordered:
        idx = edge_map.FindIndex(e)
        if idx == 0:
            problems.append("an edge of a wire is missing from the edge map")
            continue
        rev = e.Orientation() == TopAbs_REVERSED
        try:
            c2d = BRep_Tool.CurveOnSurface_s(e, face, 0.0, 0.0)
            if c2d is None:
                problems.append(f"edge {idx - 1} has no pcurve on the face")
                continue
            first, last = BRep_Tool.Range_s(e, face)
            pc, probs = _pcurve_pieces(c2d, first, last, tol, ptol, cache)
            if surface is not None and use_tol_factor is not None:
                if adaptor is None:
                    adaptor = GeomAdaptor_Surface(surface)
                dev, etol = use_deviation(e, face, surface, c2d, adaptor=adaptor)
                if not dev <= use_tol_factor * etol:
                    probs.append(
                        f"|edge(t) - surface(pcurve(t))| reaches {dev:.3g}, "
                        f"{dev / etol if etol > 0 else math.inf:.3g} times the edge tolerance "
                        f"{etol:.3g}"
                    )
        except Exception as exc:
            problems.append(f"pcurve of edge {idx - 1}: conversion failed: {type(exc).__name__}: {exc}")
            continue
        problems += [f"pcurve of edge {idx - 1}: {p}" for p in probs]
        if pc is None:
            continue
        uses.append(EdgeUse(edge=idx - 1, reversed=rev, pcurve=pc))
    if rechain:
        uses = _chain_uses(uses)
        # accept the chained order when every junction closes in UV, or sits at a
        # degenerate edge (a pole, where u is free); otherwise say so
        degenerate = {u.edge for u in uses if BRep_Tool.Degenerated_s(TopoDS.Edge(edge_map.FindKey(u.edge + 1)))}
        ends = [_use_ends(u) for u in uses]
        box = np.concatenate([np.array(e) for e in ends])
        size = float(np.max(np.ptp(box, axis=0))) if len(box) else 1.0
        for k in range(len(uses)):
            nxt = (k + 1) % len(uses)
            gap = float(np.linalg.norm(ends[k][1] - ends[nxt][0]))
            if gap > 1e-7 * max(size, 1e-300) and not (
                uses[k].edge in degenerate or uses[nxt].edge in degenerate
            ):
                problems.append(
                    "the wire explorer stopped early; ordering the uses by their UV end "
                    f"points leaves a gap of {gap:.3g} between edges "
                    f"{uses[k].edge} and {uses[nxt].edge}"
                )
    return uses


def _extract_face(
    index: int,
    conv_face,
    orig_face,
    edge_map,
    doc: Document,
    tol: float,
    uv_tol: float,
    ptol: float,
    use_tol_factor: float | None = None,
    cache: dict | None = None,
    uv_bounds: tuple | None = None,
) -> Face:
    face = _bare_face(index, _surface_type(orig_face), conv_face.Orientation() == TopAbs_REVERSED,
                      analytic=_surface_axes(orig_face))
    key = face_key(orig_face)
    face.name = doc.face_names.get(key)
    face.color = doc.face_colors.get(key)
    fwd = TopoDS.Face(conv_face.Oriented(TopAbs_FORWARD))
    try:
        surface = BRep_Tool.Surface_s(fwd)
    except Exception as exc:
        surface = None
        face.problems.append(f"no surface: {exc}")
    if surface is None:
        face.problems.append("the face has no surface geometry (tessellation only?)")
        return face
    try:
        uv = tuple(float(x) for x in BRepTools.UVBounds_s(fwd)) if uv_bounds is None else uv_bounds
        face.uv_bounds = uv
        if not all(math.isfinite(x) for x in uv) or uv[1] < uv[0] or uv[3] < uv[2]:
            face.problems.append(f"bad UV bounds {uv}")
            return face
        face_tol = max(
            BRep_Tool.Tolerance_s(fwd),
            BRep_Tool.MaxTolerance_s(fwd, TopAbs_EDGE),
        )
        base = _unwrap_surface(surface)
        kept = _native_surface(base, face.analytic, uv)  # not NurbsConverted: kept in its own parameters
        if kept is not None:
            patches, uk, vk, uc, vc, face.conversion_error = kept
            face.native = face.surface_type != "plane"
            # (0.0 where proven: within tol plus the bound, the check's acceptance)
            err = 0.0 if _native_proven(base, face.analytic, uv, tol) else _check_patches(
                surface, patches, affine=isinstance(base, Geom_Plane))
            probs = [] if err <= tol + face.conversion_error else [
                f"surface patches deviate from OCC's surface by {err:.3g} at equal parameters "
                f"(accepted {tol:.3g} plus the bound {face.conversion_error:.3g})"]
        else:
            patches, uk, vk, uc, vc, probs = surface_to_patches(surface, uv, tol, ptol, face_tol)
        face.patches, face.u_knots, face.v_knots = patches, uk, vk
        face.u_continuity, face.v_continuity = uc, vc
        face.problems += probs
    except Exception as exc:
        face.problems.append(f"surface conversion failed: {type(exc).__name__}: {exc}")
    if face.surface_type not in EXACT_TYPES:
        try:
            orig_surface = BRep_Tool.Surface_s(TopoDS.Face(orig_face))
            face.conversion_error = measure_conversion_error(surface, orig_surface, face.uv_bounds)
        except Exception as exc:
            face.conversion_error = math.inf
            face.problems.append(f"could not measure the conversion error: {exc}")
    try:
        outer = BRepTools.OuterWire_s(fwd)
        for wire in _explore(fwd, TopAbs_WIRE):
            uses = _wire_uses(
                wire, fwd, edge_map, uv_tol, ptol, face.problems, surface, use_tol_factor, cache
            )
            face.loops.append(Loop(uses=uses, outer=(not outer.IsNull()) and wire.IsSame(outer)))
        if face.loops and not any(lp.outer for lp in face.loops):
            face.problems.append("no outer wire found")
    except Exception as exc:
        face.problems.append(f"loop extraction failed: {type(exc).__name__}: {exc}")
    # a circle or ellipse pcurve kept in its own parameter moves the domain's boundary by
    # its bound in (u, v): on a plane (unit-speed parameters) the face's points by as much
    bent = max((u.pcurve.error for lp in face.loops for u in lp.uses), default=0.0)
    if bent > 0.0:
        if face.surface_type == "plane":
            face.conversion_error += bent
        else:
            face.problems.append(f"a circle or ellipse pcurve is approximated (within {bent:.3g} in (u, v)) on a "
                                 f"{face.surface_type} face: the bound does not count its effect")
    return face


def _even_cuts(n: int, c: int) -> list[tuple[int, int]]:
    """``min(c, n)`` consecutive ranges ``[a, b)`` of nearly equal length covering
    ``range(n)`` (the bounds rounded from ``i n / c``), none empty."""
    c = min(c, n)
    cuts = [round(i * n / c) for i in range(c + 1)] if c > 0 else [0]
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _bare_face(index: int, surface_type: str, reversed_: bool, **fields) -> Face:
    """A face without geometry yet (no patches, loops, knots; zero UV bounds), with
    ``fields`` set (``problems``, ``analytic``...)."""
    return Face(index=index, surface_type=surface_type, reversed=reversed_, patches=[], loops=[],
                uv_bounds=(0.0, 0.0, 0.0, 0.0), u_knots=np.zeros(0), v_knots=np.zeros(0), u_continuity=[],
                v_continuity=[], **fields)


def _failed_face(index: int, conv_face, orig_face, exc: Exception) -> Face:
    """The face :func:`extract` records for a face whose extraction raised ``exc``."""
    return _bare_face(index, _surface_type(orig_face), conv_face.Orientation() == TopAbs_REVERSED,
                      problems=[f"face extraction failed: {type(exc).__name__}: {exc}"])


#: faces to extract from which they are extracted on the workers: below, the fork and
#: sending the faces back cost more than the second core gives (session 16)
_PARALLEL_EXTRACT_FACES = 100
#: chunks of faces per process, handed out largest first
_FACE_CHUNKS_PER_WORKER = 4
#: a face's extraction costs about as much as converting this many curve pieces (the
#: weights of :func:`_extract_all`'s chunks; measured on nist_ctc_04, session 16)
_PIECES_PER_FACE = 25.0


@dataclass
class _FaceContext:
    """What :func:`_extract_face` takes besides the face (:func:`_extract_all`)."""

    edge_map: object  # the model's edge numbering (_Numbering)
    doc: Document
    tol: float
    check_rtol: float
    ptol: float
    use_tol_factor: float | None

    def extract(self, task, cache: dict) -> Face:
        """:func:`_extract_face` of ``task`` ``(index, converted face, original face)``;
        a face that raises is recorded as failed (never a crash on one face)."""
        i, cf, of = task
        try:
            uv_tol, uv = _face_uv(cf, self.check_rtol, cache)
            return _extract_face(i, cf, of, self.edge_map, self.doc, self.tol, uv_tol, self.ptol,
                                 self.use_tol_factor, cache, uv)
        except Exception as exc:
            return _failed_face(i, cf, of, exc)

    def faces(self, tasks: list, cache: dict) -> list[Face]:
        """The faces of ``tasks``, their pcurves converted first in one batch into
        ``cache`` (:func:`_prefill_jobs`, :func:`_curves_to_pieces`): the 3D points of
        :func:`use_deviation` per edge, shared by its faces, and the converted pcurves,
        shared by the instances of a part, and each face's UV bounds (:func:`_face_uv`)
        go there too."""
        keys, jobs = _prefill_jobs([cf for _, cf, _ in tasks], self.check_rtol, self.ptol, cache)
        _prefill_pcurves(keys, jobs, _curves_to_pieces(jobs, 2, self.ptol), cache)
        return [self.extract(t, cache) for t in tasks]


def _extract_all(tasks: list, ejobs: list, ctx: _FaceContext, workers: int,
                 team: Team | None = None) -> tuple[list[Face], list]:
    """``(faces, curves)``: the face of each task (``ctx.faces``) and
    ``_curves_to_pieces(ejobs, 3, ptol)``, the same values on any number of processes.

    With ``workers`` > 1 and :data:`_PARALLEL_EXTRACT_FACES` faces or more, the tasks
    and the edge jobs are cut into contiguous chunks mapped by
    :func:`ratess.parallel.fork_map` (each process has the document's OCC shapes, by
    ``fork``); a chunk of faces converts its own pcurves and extracts its faces, and a
    child sends them back as a few arrays (:func:`_encode_faces`, :func:`_encode_curves`:
    pickling each net and piece cost what extracting the face did).  A face depends on
    its own shapes only: its cache entries (a pcurve two chunks share, say) are the
    values it would compute anyway.  With fewer faces, the conversions alone go to the
    workers when their work is large (:func:`_convert_curve_jobs`), then the faces are
    extracted here.

    With a ``team`` (:class:`ratess.parallel.Team`, formed by :func:`extract` for the
    conversion that tessellates on it next), the same chunks are shared out by the team
    whatever their number (a map costs an exchange of the results, not a fork): every
    process gets every chunk's faces and curves (its own as computed, the others'
    decoded from their encoding, :class:`_Shipped`), so that the tessellation's model is
    in pages of each process's own, not in pages the fork shares (session 20)."""
    if team is not None and team.size > 1:
        return _extract_on_team(tasks, ejobs, ctx, team)
    cache: dict = {}
    if workers <= 1 or len(tasks) < _PARALLEL_EXTRACT_FACES:
        keys, jobs = _prefill_jobs([cf for _, cf, _ in tasks], ctx.check_rtol, ctx.ptol, cache)
        res2d, res3d = _convert_curve_jobs(jobs, ejobs, ctx.ptol, workers)
        _prefill_pcurves(keys, jobs, res2d, cache)
        faces = [ctx.extract(t, cache) for t in tasks]
        _build_tables(faces, [])  # (the edges' curves get theirs at the end of extract)
        return faces, res3d
    items, weights = _extraction_chunks(tasks, ejobs, workers)
    parent = os.getpid()

    def run(item):
        kind, a, b = item
        if kind == "faces":
            got = ctx.faces(tasks[a:b], cache)
            if os.getpid() != parent:
                return _encode_faces(got)  # (decoded with their tables)
            _build_tables(got, [])
            return got
        got = _curves_to_pieces(ejobs[a:b], 3, ctx.ptol)
        if os.getpid() != parent:
            return _encode_curves(got)
        _build_tables([], got)
        return got

    faces: list[Face] = []
    curves: list = []
    for (kind, _, _), (raised, val) in zip(items, fork_map(run, items, workers, weights=weights, min_items=2)):
        if raised:  # (neither raises: failures are failed faces and None entries)
            raise val
        if kind == "faces":
            faces.extend(_decode_faces(val) if isinstance(val, _EncodedFaces) else val)
        else:
            curves.extend(_decode_curves(val) if isinstance(val, _EncodedCurves) else val)
    return faces, curves


def _extraction_chunks(tasks: list, ejobs: list, workers: int) -> tuple[list, list]:
    """``(items, weights)``: the chunks of faces ``("faces", a, b)`` and of edge curve
    jobs ``("edges", a, b)`` that :func:`_extract_all` shares out, and their expected
    costs (a face's; a curve job's by its pieces)."""
    items = [("faces", a, b) for a, b in _even_cuts(len(tasks), workers * _FACE_CHUNKS_PER_WORKER)]
    weights = [float(b - a) for _, a, b in items]
    w3 = [_job_work(j) for j in ejobs]
    for a, b in _even_cuts(len(ejobs), workers * _CURVE_CHUNKS_PER_WORKER):
        items.append(("edges", a, b))
        weights.append(sum(w3[a:b]) / _PIECES_PER_FACE)
    return items, weights


class _Shipped:
    """Faces or curves (``kind`` "faces" or "edges") extracted in this process, with
    their tables built; pickled as their encoding (:func:`_encode_faces`,
    :func:`_encode_curves`) and decoded where they arrive (:func:`_arrived`), so that a
    team's exchange sends a few arrays per chunk and every process ends with the same
    values."""

    def __init__(self, kind: str, value: list):
        self.kind = kind
        self.value = value

    def __reduce__(self):
        enc = _encode_faces(self.value) if self.kind == "faces" else _encode_curves(self.value)
        return _arrived, (self.kind, enc)


def _arrived(kind: str, enc) -> _Shipped:
    return _Shipped(kind, _decode_faces(enc) if kind == "faces" else _decode_curves(enc))


def _extract_on_team(tasks: list, ejobs: list, ctx: _FaceContext, team: Team) -> tuple[list[Face], list]:
    """:func:`_extract_all`'s chunks shared out by ``team`` (every process of it gets
    every result)."""
    items, weights = _extraction_chunks(tasks, ejobs, team.size)
    cache: dict = {}

    def run(item):
        kind, a, b = item
        if kind == "faces":
            got = ctx.faces(tasks[a:b], cache)
            _build_tables(got, [])
        else:
            got = _curves_to_pieces(ejobs[a:b], 3, ctx.ptol)
            _build_tables([], got)
        return _Shipped(kind, got)

    faces: list[Face] = []
    curves: list = []
    for (kind, _, _), (raised, val) in zip(items, team.map(run, items, weights=weights, min_items=2)):
        if raised:  # (neither raises: failures are failed faces and None entries)
            raise val
        (faces if kind == "faces" else curves).extend(val.value)
    return faces, curves


def _build_tables(faces: list[Face], curves: list) -> None:
    """Build the lookup tables (:meth:`~ratess.brep.PiecewiseCurve.net_table`,
    :meth:`~ratess.brep.PiecewiseCurve.piece_table`) of the pcurves of ``faces`` and of
    the curves of ``curves`` (:func:`_curves_to_pieces` results) now, in the process
    that extracts them: the tessellation reads every one, and the processes of its team
    would each build them for themselves, in pages the fork shares (session 19)."""
    for f in faces:
        for lp in f.loops:
            for u in lp.uses:
                if u.pcurve is not None:
                    u.pcurve.net_table()
                    u.pcurve.piece_table()
    for r in curves:
        if r is not None and r[0] is not None:
            r[0].net_table()
            r[0].piece_table()


@dataclass
class _EncodedFaces:
    """Faces in a few arrays (:func:`_encode_faces`)."""

    meta: list  # per face: its scalars, lists and small tuples (knots as lists of floats)
    patches: list  # per patch: (u_range, v_range, span, net shape)
    nets: np.ndarray  # every patch's net, raveled and concatenated
    loops: list  # per face: per loop (outer, [(edge, reversed) per use])
    pcurves: _EncodedCurves  # every use's pcurve, in order


def _knots_out(k: np.ndarray):
    """A knot array for :class:`_EncodedFaces`: a list of floats for a float64 vector
    (rebuilt exactly), else the array itself."""
    return k.tolist() if k.dtype == np.float64 and k.ndim == 1 else k


def _knots_in(k) -> np.ndarray:
    return np.array(k, dtype=np.float64) if isinstance(k, list) else k


def _encode_faces(faces: list[Face]) -> _EncodedFaces:
    """``faces`` as :class:`_EncodedFaces` (exact doubles; :func:`_decode_faces` rebuilds
    them): pickling each net, knot vector and piece cost what extracting the face did."""
    meta, patches, nets, loops, curves = [], [], [], [], []
    for f in faces:
        meta.append((f.index, f.surface_type, f.reversed, f.uv_bounds, _knots_out(f.u_knots), _knots_out(f.v_knots),
                     f.u_continuity, f.v_continuity, f.conversion_error, f.name, f.color, f.problems, f.analytic,
                     f.native, len(f.patches)))
        for p in f.patches:
            patches.append((p.u_range, p.v_range, p.span, p.net.shape))
            nets.append(p.net.ravel())
        lps = []
        for lp in f.loops:
            lps.append((lp.outer, [(u.edge, u.reversed) for u in lp.uses]))
            curves.extend((u.pcurve, []) for u in lp.uses)
        loops.append(lps)
    flat = np.concatenate(nets) if nets else np.zeros(0)
    return _EncodedFaces(meta, patches, flat, loops, _encode_curves(curves))


def _decode_faces(enc: _EncodedFaces) -> list[Face]:
    """The faces :func:`_encode_faces` encoded: the same values (each patch's net a block
    of one array, the blocks apart)."""
    curves = iter(_decode_curves(enc.pcurves))
    out = []
    k = 0
    off = 0
    for m, lps in zip(enc.meta, enc.loops):
        (index, kind, rev, uvb, uk, vk, uc, vc, err, name, color, problems, analytic, nat, n_p) = m
        pats = []
        for u_range, v_range, span, shape in enc.patches[k:k + n_p]:
            size = math.prod(shape)
            pats.append(Patch(net=enc.nets[off:off + size].reshape(shape), u_range=u_range, v_range=v_range,
                              span=span))
            off += size
        k += n_p
        loops = [Loop(uses=[EdgeUse(edge=e, reversed=r, pcurve=next(curves)[0]) for e, r in uses], outer=outer)
                 for outer, uses in lps]
        out.append(Face(index=index, surface_type=kind, reversed=rev, patches=pats, loops=loops, uv_bounds=uvb,
                        u_knots=_knots_in(uk), v_knots=_knots_in(vk), u_continuity=uc, v_continuity=vc,
                        conversion_error=err, name=name, color=color, problems=problems, analytic=analytic,
                        native=nat))
    return out


# --------------------------------------------------------------------------- edges


def _edge_jobs(edge_map, tol: float, skip=frozenset()):
    """The 3D curve conversions :func:`_extract_edge` will make (edges with a 3D curve,
    but for the 0-based indices in ``skip``), as ``(indices, jobs)`` for
    :func:`_curves_to_pieces`."""
    idx, jobs = [], []
    for i in range(1, edge_map.Extent() + 1):
        if i - 1 in skip:
            continue
        try:
            fwd = TopoDS.Edge(edge_map.FindKey(i).Oriented(TopAbs_FORWARD))
            if BRep_Tool.Degenerated_s(fwd):
                continue
            c3d = BRep_Tool.Curve_s(fwd, 0.0, 0.0)
            if c3d is None:
                continue
            first, last = BRep_Tool.Range_s(fwd)
        except Exception:
            continue
        idx.append(i - 1)
        jobs.append((c3d, first, last, tol))
    return idx, jobs


def _extract_edge(index: int, edge, vertex_map, tol: float, ptol: float, problems, extra_vertices,
                  pre: dict | None = None):
    fwd = TopoDS.Edge(edge.Oriented(TopAbs_FORWARD))
    v1, v2 = TopoDS_Vertex(), TopoDS_Vertex()
    TopExp.Vertices_s(fwd, v1, v2)
    degenerate = BRep_Tool.Degenerated_s(fwd)
    tolerance = BRep_Tool.Tolerance_s(fwd)
    first, last = BRep_Tool.Range_s(fwd)
    curve = None
    if not degenerate:
        c3d = BRep_Tool.Curve_s(fwd, 0.0, 0.0)
        if c3d is None:
            try:
                if BRepLib.BuildCurve3d_s(fwd):
                    c3d = BRep_Tool.Curve_s(fwd, 0.0, 0.0)
                    first, last = BRep_Tool.Range_s(fwd)
            except Exception:
                c3d = None
            if c3d is None:
                problems.append(f"edge {index}: no 3D curve")
            else:
                problems.append(f"edge {index}: had no 3D curve; rebuilt it from a pcurve")
        if c3d is not None:
            try:
                # the batched conversion of this edge's curve (the same OCC curve, range
                # and tolerance), else converted here
                hit = pre.get(index) if pre is not None else None
                if hit is not None and hit[0] == (first, last):
                    curve, probs = hit[1]
                else:
                    curve, probs = curve_to_pieces(c3d, first, last, 3, tol, ptol)
                problems += [f"edge {index}: {p}" for p in probs]
            except Exception as exc:
                problems.append(f"edge {index}: curve conversion failed: {exc}")

    def vindex(v, at):
        if not v.IsNull():
            k = vertex_map.FindIndex(v)
            if k > 0:
                return k - 1
        # no vertex: make one at the curve end so the edge stays usable
        problems.append(f"edge {index}: missing vertex, made one at the curve end")
        if curve is not None:
            p = _eval_pieces(curve, np.array([at]))[0]
        else:
            p = np.full(3, np.nan)
        extra_vertices.append((p, tolerance))
        return None

    i1 = vindex(v1, first)
    i2 = vindex(v2, last)
    return dict(
        t_range=(float(first), float(last)),
        vertices=(i1, i2),
        tolerance=float(tolerance),
        degenerate=bool(degenerate),
        curve=curve,
    )


# --------------------------------------------------------------------------- extract


def _kinds_within(shape, surfaces: tuple, curves: tuple, pcurves: tuple, plane_pcurves: tuple = (),
                  swept_bases: tuple = (), swept_ok=None) -> bool:
    """True when ``shape`` has faces and every face's surface type is in ``surfaces`` (or
    is a surface of linear extrusion or of revolution whose basis curve's type is in
    ``swept_bases`` and, with ``swept_ok``, for which ``swept_ok(face)`` holds),
    every non-degenerate edge's curve type in ``curves`` and every pcurve's type in
    ``pcurves`` (or, on a plane, in ``plane_pcurves``); False on anything OCC raises."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d

    plane = GeomAbs_SurfaceType.GeomAbs_Plane
    swept = (GeomAbs_SurfaceType.GeomAbs_SurfaceOfExtrusion, GeomAbs_SurfaceType.GeomAbs_SurfaceOfRevolution)
    try:
        faces = _explore(shape, TopAbs_FACE)
        if not faces:
            return False
        for f in faces:
            face = TopoDS.Face(f)
            adaptor = BRepAdaptor_Surface(face, False)  # (its types only: no UV bounds)
            st = adaptor.GetType()
            if st not in surfaces and not (st in swept and adaptor.BasisCurve().GetType() in swept_bases
                                           and (swept_ok is None or swept_ok(face))):
                return False
            for e in _explore(face, TopAbs_EDGE):
                edge = TopoDS.Edge(e)
                if not BRep_Tool.Degenerated_s(edge) and BRepAdaptor_Curve(edge).GetType() not in curves:
                    return False
                pt = BRepAdaptor_Curve2d(edge, face).GetType()
                if pt not in pcurves and not (st == plane and pt in plane_pcurves):
                    return False
    except Exception:
        return False
    return True


def _uses_meet(face, factor: float, room: float = 0.0) -> bool:
    """True when every edge use of ``face`` has its pcurve on the surface within
    ``factor`` times the edge tolerance of its 3D curve, or within ``room`` (absolute)
    (:func:`use_deviation`)."""
    fwd = TopoDS.Face(face.Oriented(TopAbs_FORWARD))
    surface = BRep_Tool.Surface_s(fwd)
    adaptor = GeomAdaptor_Surface(surface)
    for e in _explore(fwd, TopAbs_EDGE):
        edge = TopoDS.Edge(e)
        c2d = BRep_Tool.CurveOnSurface_s(edge, fwd, 0.0, 0.0)
        if c2d is None:
            return False
        dev, etol = use_deviation(edge, fwd, surface, c2d, adaptor=adaptor)
        if not (dev <= factor * etol or dev <= room):
            return False
    return True


#: the share of the meshing tolerance by which the pcurves of a part's swept faces may
#: miss their edges (beyond ``use_tol_factor`` times the edge tolerances) and the part
#: still be kept in its own parameters (:func:`extract`'s ``mesh_tol``; session 23): the
#: boundary triangles' budget gives up 1.25 times the measured mismatch
#: (``meshing._Tessellator._boundary_eps``), 5 % of the tolerance at this share
KEPT_MISS_SHARE = 0.04


def _native_ok(proto, use_tol_factor: float = 10.0, room: float = 0.0) -> bool:
    """True when ``proto`` can be kept in its own parameters (:mod:`ratess.native`,
    session 12) instead of being NurbsConverted: every face a plane, cylinder, cone,
    sphere, torus, B-spline or Bézier surface, or a linear extrusion or a revolution of a
    line, B-spline or Bézier curve (session 14: :func:`_exact_extrusion`,
    :func:`ratess.native.revolution_nets`); every edge curve a line,
    circle, ellipse, hyperbola (session 14), B-spline or Bézier curve; every pcurve a
    line, B-spline or Bézier curve, or, on a plane, a circle, an ellipse or a hyperbola.  Then no curve changes its parameter,
    so every pcurve (the file's own) still meets the edge curves it did, and nothing is
    re-projected.  The swept faces' pcurves must also meet their edges within
    ``use_tol_factor`` times the edge tolerances (:func:`_uses_meet`): a file whose own
    pcurves there are off (corpus bug32596, up to 0.008 on a 71 mm part) is converted
    as before, NurbsConvert re-projecting them (which a tight tolerance needs: the
    mismatch counts in every face's bound), unless they miss by ``room`` at most (the
    meshing tolerance's :data:`KEPT_MISS_SHARE`, when the caller knows it)."""
    from OCP.GeomAbs import GeomAbs_CurveType as C

    S = GeomAbs_SurfaceType
    splines = (C.GeomAbs_Line, C.GeomAbs_BSplineCurve, C.GeomAbs_BezierCurve)
    conics = (C.GeomAbs_Circle, C.GeomAbs_Ellipse, C.GeomAbs_Hyperbola)
    return _kinds_within(proto, (S.GeomAbs_Plane, S.GeomAbs_Cylinder, S.GeomAbs_Cone, S.GeomAbs_Sphere,
                                 S.GeomAbs_Torus, S.GeomAbs_BSplineSurface, S.GeomAbs_BezierSurface),
                         splines + conics, splines, conics, splines,
                         lambda face: _uses_meet(face, use_tol_factor, room))


def _already_spline(proto) -> bool:
    """True when every face of ``proto`` is a B-spline or Bézier surface and every edge
    curve and pcurve a B-spline, Bézier curve or line: nothing for NurbsConvert to do
    (and, on such files, NurbsConvert was seen to damage pcurves: corpus trj7)."""
    from OCP.GeomAbs import GeomAbs_CurveType as C

    S = GeomAbs_SurfaceType
    splines = (C.GeomAbs_BSplineCurve, C.GeomAbs_BezierCurve, C.GeomAbs_Line)
    return _kinds_within(proto, (S.GeomAbs_BSplineSurface, S.GeomAbs_BezierSurface), splines, splines)


def _placement(shape) -> np.ndarray:
    """The placement ``(3, 4)`` of a located shape: ``x -> R x + t`` (scale included)."""
    tr = shape.Location().Transformation()
    return np.array([[tr.Value(r, c) for c in range(1, 5)] for r in range(1, 4)], dtype=np.float64)


def _nurbs_convert_bytes(item) -> bytes:
    """``item`` NurbsConverted alone, in OCC's binary shape format (exact doubles; no
    triangulations): what :func:`_convert_pieces` sends back from a worker process."""
    shape = BRepBuilderAPI_NurbsConvert(item, True).Shape()
    buf = io.BytesIO()
    BinTools.Write_s(shape, buf, False, False, BinTools_FormatVersion.BinTools_FormatVersion_CURRENT)
    return buf.getvalue()


@dataclass
class _Region:
    """What NurbsConvert made of (part of) one prototype: ``orig`` (the prototype itself,
    or a compound of some of its faces) and its image ``conv`` (the same structure:
    faces, edges and vertices in the same exploration order).  ``faces``: the positions,
    in ``_explore(prototype, TopAbs_FACE)``, of the faces of ``orig`` (None: all of
    them, ``orig`` is the prototype)."""

    orig: TopoDS_Shape
    conv: TopoDS_Shape
    faces: list[int] | None


def _faces_to_convert(proto) -> list[int] | None:
    """The positions (in ``_explore(proto, TopAbs_FACE)``) of the faces NurbsConvert has
    work to do on: None for all of them (and for a prototype without faces), ``[]`` for
    none (every face B-spline already, :func:`_already_spline` of the whole).  A face that is a B-spline or Bézier surface
    whose edge curves and pcurves are B-splines, Bézier curves or lines (the test of
    :func:`_already_spline`) is kept as it is: converting its neighbours changes none of
    its geometry (their B-spline edges are copied, their line edges become degree-1
    B-splines with the same parameterization), while NurbsConvert would re-project each
    of its pcurves (``ProjLib_ComputeApproxOnPolarSurface``: 2/3 of the conversion time
    on corpus repatch-hpdc, for approximations of curves it already has exactly)."""
    faces = _explore(proto, TopAbs_FACE)
    keep = [_already_spline(f) for f in faces]
    if not any(keep):
        return None
    return [j for j, k in enumerate(keep) if not k]


# a document with at least _PARALLEL_MIN_FACES faces to convert is converted in about
# this many pieces, of at least _PIECE_MIN_FACES faces each, whatever the processes (the
# model must not depend on them): each piece in its own call, on the processes there are
_PIECES = 8
_PIECE_MIN_FACES = 32


def _pieces(jobs: list) -> list[tuple[int, TopoDS_Shape, list[int] | None]]:
    """``jobs`` ``[(k, item, positions)]`` (prototype, shape to convert, face positions or
    None) cut into pieces of consecutive faces, None below :data:`_PARALLEL_MIN_FACES`
    faces in all (the jobs are then converted together).  A job larger than the total
    over :data:`_PIECES` (and than :data:`_PIECE_MIN_FACES`) is cut into roughly equal
    compounds of its faces; the others stay whole.  The rule depends on the face counts
    only, so the conversion is the same on one process or several.  An edge between two
    pieces is converted in both (the same curve) and numbered once (:class:`_Numbering`)."""
    sizes = [len(_explore(it, TopAbs_FACE)) for _, it, _ in jobs]
    if sum(sizes) < _PARALLEL_MIN_FACES:
        return None
    target = max(sum(sizes) / _PIECES, float(_PIECE_MIN_FACES))
    out = []
    for (k, it, pos), n in zip(jobs, sizes):
        c = int(min(max(round(n / target), 1), n))
        if c <= 1:
            out.append((k, it, pos))
            continue
        faces = _explore(it, TopAbs_FACE)
        where = pos if pos is not None else list(range(n))
        for a, b in _even_cuts(n, c):
            out.append((k, _compound(faces[a:b]), where[a:b]))
    return out


def _convert_pieces(pieces: list, workers: int) -> list:
    """Each piece ``(k, item, positions)`` NurbsConverted in its own call, on ``workers``
    processes (:func:`ratess.parallel.fork_map`, the largest first; a piece comes back
    in OCC's binary format, exact doubles) or in this one: ``[(k, item, converted or
    None, error or None, positions)]``.  The surfaces, curves and pcurves are the same either
    way; the tolerances of an edge or vertex converted in two pieces are made equal after
    (``_Numbering.equalize_tolerances``).  tests/test_parallel.py compares whole meshes
    and reports."""
    res = None
    if workers > 1 and len(pieces) > 1:
        res = fork_map(_nurbs_convert_bytes, [it for _, it, _ in pieces], workers,
                       weights=[len(_explore(it, TopAbs_FACE)) for _, it, _ in pieces], min_items=2)
    out = []
    for i, (k, it, pos) in enumerate(pieces):
        if res is None:
            out.append((k, it, *_one_conversion(it), pos))
            continue
        raised, val = res[i]
        if raised:
            out.append((k, it, None, val, pos))
            continue
        try:
            shape = TopoDS_Shape()
            BinTools.Read_s(shape, io.BytesIO(val))
            out.append((k, it, shape.Oriented(it.Orientation()), None, pos))
        except Exception as exc:
            out.append((k, it, None, exc, pos))
    return out


def _convert(protos: list, model_problems: list[str], workers: int = 1,
             use_tol_factor: float = 10.0, room: float = 0.0) -> list[list[_Region]]:
    """NurbsConvert the prototypes (those that are not B-spline already; of a prototype,
    the faces :func:`_faces_to_convert` names): together in one call, or in pieces
    (:func:`_pieces`, :func:`_convert_pieces`) for a larger document; on failure one by
    one.  Per prototype, the converted :class:`_Region` s, none for a prototype left as it
    is (B-spline already, or whose conversion failed: its faces are then converted face
    by face later).  ``room``: :func:`_native_ok`'s."""
    out: list[list[_Region]] = [[] for _ in protos]
    jobs = []
    for k, p in enumerate(protos):
        if NATIVE and _native_ok(p, use_tol_factor, room):
            continue  # kept in its own parameters: nothing to convert
        pick = _faces_to_convert(p)  # (one pass over the faces: _already_spline of each)
        if pick == []:
            continue  # B-spline already: nothing to convert
        if pick is None:
            jobs.append((k, p, None))
        else:
            faces = _explore(p, TopAbs_FACE)
            jobs.append((k, _compound([faces[j] for j in pick]), pick))
    if not jobs:
        return out
    pieces = _pieces(jobs)
    if pieces is not None:
        failed = set()
        for k, it, shape, exc, pos in _convert_pieces(pieces, workers):
            if exc is None:
                out[k].append(_Region(it, shape, pos))
            elif k not in failed:
                failed.add(k)
                model_problems.append(
                    f"NurbsConvert of part prototype {k} failed ({type(exc).__name__}: {exc}); "
                    "its faces keep their original geometry")
        for k in failed:
            out[k] = []
        return out
    try:
        nc = BRepBuilderAPI_NurbsConvert(_compound([it for _, it, _ in jobs]), True)
        # ModifiedShape gives the image of the TShape, not of the oriented shape (a
        # REVERSED face comes back FORWARD): put the item's orientation back
        for k, it, pos in jobs:
            out[k].append(_Region(it, nc.ModifiedShape(it).Oriented(it.Orientation()), pos))
        return out
    except Exception as exc:
        model_problems.append(
            f"NurbsConvert of the whole document failed ({type(exc).__name__}: {exc}); "
            "converting part by part"
        )
    for k, it, pos, shape, exc in ((k, it, pos, *_one_conversion(it)) for k, it, pos in jobs):
        if exc is None:
            out[k].append(_Region(it, shape, pos))
        else:
            model_problems.append(
                f"NurbsConvert of part prototype {k} failed ({type(exc).__name__}: {exc}); "
                "its faces keep their original geometry"
            )
    return out


def _one_conversion(item):
    """``(converted item, None)`` or ``(None, the exception)``."""
    try:
        return BRepBuilderAPI_NurbsConvert(item, True).Shape().Oriented(item.Orientation()), None
    except Exception as exc:
        return None, exc


def _typed(shape):
    """``shape`` as the ``TopoDS_Edge`` or ``TopoDS_Vertex`` it is."""
    return TopoDS.Edge(shape) if shape.ShapeType() == TopAbs_EDGE else TopoDS.Vertex(shape)


class _Numbering:
    """The model's numbering of one kind of sub-shape (edges or vertices): their
    index in the map of the *original* located parts (``orig``, an OCC ``IndexedMap``),
    reached from an original sub-shape or from its converted image alike.

    A prototype may be converted in part (:func:`_faces_to_convert`), so an edge between
    a converted face and a kept one has two shapes, the converted one (in the converted
    face) and the original (in the kept face); both get the original's index, and the
    converted one stands for it (:meth:`FindKey`: its curve, range, tolerance and
    vertices are NurbsConvert's, as when the whole prototype is converted).  The same
    interface as the ``IndexedMap`` the extraction used before (1-based, 0 = absent)."""

    def __init__(self, orig):
        self.orig = orig
        self.conv = ShapeMap()
        self.conv_to: list[int] = [0]  # conv map index -> orig index
        self.images: dict[int, list] = {}  # orig index -> its converted images, first = FindKey's

    def add_image(self, conv_shape, orig_shape) -> bool:
        """Record ``conv_shape`` as the image of ``orig_shape``; False when ``orig_shape``
        is not in the original map."""
        i = self.orig.FindIndex(orig_shape)
        if i == 0:
            return False
        j = self.conv.Add(conv_shape)
        if j == len(self.conv_to):
            self.conv_to.append(i)
            self.images.setdefault(i, []).append(conv_shape)
        return True

    def equalize_tolerances(self) -> None:
        """Give every converted image of one original sub-shape the largest tolerance of
        them: a shape converted in pieces (:func:`_pieces`) has one image per piece, each
        with the tolerance NurbsConvert set from that piece's faces, where the conversion
        in one call sets the largest (tolerances only grow)."""
        builder = BRep_Builder()
        for shapes in self.images.values():
            if len(shapes) < 2:
                continue
            typed = [_typed(s) for s in shapes]
            tols = [BRep_Tool.Tolerance_s(x) for x in typed]
            top = max(tols)
            for x, t in zip(typed, tols):
                if t < top:
                    if isinstance(x, TopoDS_Edge):
                        builder.UpdateEdge(x, top)
                    else:
                        builder.UpdateVertex(x, top)

    def FindIndex(self, shape) -> int:  # noqa: N802 (OCC's name)
        i = self.orig.FindIndex(shape)
        if i:
            return i
        j = self.conv.FindIndex(shape)
        return self.conv_to[j] if j else 0

    def FindKey(self, i: int):  # noqa: N802
        images = self.images.get(i)
        return images[0] if images else self.orig.FindKey(i)

    def Extent(self) -> int:  # noqa: N802
        return self.orig.Extent()


# --------------------------------------------------------------------------- placed copies

#: build the faces and edges of a part's later placements from its first placement's,
#: moved (:func:`_placed_copies`, session 22), instead of extracting each anew; tests
#: switch it off to compare with the extraction anew
MOVE_COPIES = True


@dataclass
class _PlacedCopy:
    """Part ``body`` (a position in ``doc.parts``) is a placement of the prototype of the
    earlier part ``rep``, moved by the rigid ``matrix (3, 4)`` (``x -> R x + t``) from it.
    ``faces``: ``(rep face, copy face)`` model indices, in the parts' exploration order;
    ``edges``, ``vertices``: dicts rep index -> copy index; ``tasks``: the copy's face
    tasks ``(index, converted face, original face)``, for extracting it anew."""

    body: int
    rep: int
    matrix: np.ndarray
    faces: list
    edges: dict
    vertices: dict
    tasks: list = field(default_factory=list)


def _part_indices(shape, kind, shape_map) -> list[int]:
    """The model indices (0-based, in ``shape_map``) of the sub-shapes of ``kind`` of
    ``shape``, in the order OCC maps them."""
    m = ShapeMap()
    TopExp.MapShapes_s(shape, kind, m)
    return [shape_map.FindIndex(m.FindKey(i)) - 1 for i in range(1, m.Extent() + 1)]


def _pairing(a: list[int], b: list[int]) -> dict | None:
    """The one-to-one map ``a[k] -> b[k]``, or None when ``a`` and ``b`` differ in length
    or the pairs are not one to one (or an index is missing: -1 from a map)."""
    if len(a) != len(b):
        return None
    d = dict(zip(a, b))
    if len(set(d.values())) != len(d) or any(d[x] != y for x, y in zip(a, b)) or min(a + b, default=0) < 0:
        return None
    return d


def _placed_copies(parts, part_protos: list[int], part_faces: list, face_map, edge_map, vertex_map,
                   troubled: set) -> dict[int, _PlacedCopy]:
    """The later placements of each prototype whose model faces, edges and vertices can be
    made from its first placement's (the representative's) moved by their relative
    placement, by part position.  A placement qualifies when both placements are rigid
    and of equal orientation, the two parts' faces, edges and vertices pair one to one in
    the order OCC explores them (the same TShape explored from two locations), no other
    part has any of the copy's, and the prototype's conversion recorded no problem
    (``troubled``: the prototypes that did).  Whether the representative's extraction
    came out clean is checked after it (:func:`_movable`).

    Why the moved data is the copy's (docs/guarantee.md, "Placed copies"): a located
    instance's geometry is its prototype's under the location, so the copy's surfaces,
    curves and points are the representative's moved by ``P_copy P_rep^-1``; the
    parameters, weights, pcurves and tolerances are the same (a location moves points
    only)."""
    groups: dict[int, list[int]] = {}
    for b, k in enumerate(part_protos):
        groups.setdefault(k, []).append(b)
    if not MOVE_COPIES or not any(len(g) > 1 for k, g in groups.items() if k not in troubled):
        return {}
    subs = []
    counts: list[dict[int, int]] = [{}, {}, {}]
    for b, part in enumerate(parts):
        sub = ([face_map.FindIndex(f) - 1 for f in part_faces[b][0]],
               _part_indices(part.shape, TopAbs_EDGE, edge_map), _part_indices(part.shape, TopAbs_VERTEX, vertex_map))
        subs.append(sub)
        for c, idx in zip(counts, sub):
            for i in set(idx):
                c[i] = c.get(i, 0) + 1
    out: dict[int, _PlacedCopy] = {}
    for k, bodies in groups.items():
        if k in troubled:
            continue
        r = bodies[0]
        for b in bodies[1:]:
            if parts[b].shape.Orientation() != parts[r].shape.Orientation():
                continue
            M = relative_placement(_placement(parts[r].shape), _placement(parts[b].shape))
            maps = [_pairing(x, y) for x, y in zip(subs[r], subs[b])]
            if M is None or any(m is None for m in maps) or any(
                    c[i] != 1 for c, idx in zip(counts, subs[b]) for i in idx):
                continue
            out[b] = _PlacedCopy(body=b, rep=r, matrix=M, faces=list(maps[0].items()), edges=maps[1],
                                 vertices=maps[2])
    return out


def _movable(pc: _PlacedCopy, faces: list, edges: list, edge_problems: dict) -> bool:
    """Whether the representative's extracted faces and edges of ``pc`` can be moved to
    the copy: every one extracted without a problem (a problem's message speaks of the
    representative's own edges and geometry; such a copy is extracted anew), and every
    edge and vertex they use paired with the copy's."""
    for r, _ in pc.faces:
        f = faces[r]
        if f is None or f.problems or any(u.edge not in pc.edges for lp in f.loops for u in lp.uses):
            return False
    for r in pc.edges:
        e = edges[r]
        if e is None or r in edge_problems or any(v not in pc.vertices for v in e.vertices):
            return False
    return True


def _moved_face(rep: Face, index: int, pc: _PlacedCopy) -> Face:
    """The copy's face ``index``: the representative's face ``rep`` moved by
    ``pc.matrix`` (patch nets and the analytic frame moved; parameters, weights, pcurves,
    knots and bounds the same; its uses on the copy's edges)."""
    M = pc.matrix
    analytic = rep.analytic
    if analytic is not None:
        kind, frame, R, r = analytic
        moved = np.empty_like(frame)
        moved[0] = M[:, :3] @ frame[0] + M[:, 3]
        moved[1:] = frame[1:] @ M[:, :3].T
        analytic = (kind, moved, R, r)
    return dc_replace(
        rep, index=index, analytic=analytic, problems=[],
        patches=[Patch(net=place_net(M, p.net), u_range=p.u_range, v_range=p.v_range, span=p.span)
                 for p in rep.patches],
        loops=remap_loops(rep.loops, pc.edges),
        u_knots=rep.u_knots.copy(), v_knots=rep.v_knots.copy(),
        u_continuity=list(rep.u_continuity), v_continuity=list(rep.v_continuity))


def _moved_edge(rep: Edge, index: int, pc: _PlacedCopy) -> Edge:
    """The copy's edge ``index``: the representative's edge ``rep`` moved by
    ``pc.matrix`` (its curve's nets moved, one array; range, tolerance the same)."""
    curve = rep.curve
    if curve is not None:
        offs, nets, _ = curve.net_table()
        breaks, t1, _ = curve.piece_table()
        curve = PiecewiseCurve.from_blocks(breaks[:-1], t1, offs, place_net(pc.matrix, nets), list(curve.continuity),
                                           error=curve.error, arc=curve.arc)
    return Edge(index=index, t_range=rep.t_range, vertices=(pc.vertices[rep.vertices[0]], pc.vertices[rep.vertices[1]]),
                tolerance=rep.tolerance, degenerate=rep.degenerate, curve=curve)


# fewer faces than this to convert: one NurbsConvert call for the whole document, no
# pieces (as the tessellator's ratess.meshing._PARALLEL_MIN_FACES: below it the forks
# cost what they save)
_PARALLEL_MIN_FACES = 64


@pausing_collector
def extract(doc: Document, check_rtol: float = 1e-9, use_tol_factor: float = 10.0, *,
            mesh_tol: float | None = None, workers: int | None = None,
            _team_slot: dict | None = None) -> Extraction:
    """Extract the plain-data :class:`~ratess.brep.Model` of ``doc``.

    ``check_rtol``: the deviation accepted between OCC's evaluation of a curve or surface
    and its Bézier pieces at equal parameters, relative to the model's size (bounding-box
    diagonal); larger deviations are recorded as problems (a changed parameterization).
    ``use_tol_factor``: an edge use whose 3D curve and surface(pcurve) differ (OCC's own
    evaluation, 17 parameters) by more than this many times the edge tolerance is recorded
    as a face problem (a file whose tolerances understate its gaps, or a pcurve NurbsConvert
    broke).
    ``mesh_tol``: the absolute tolerance the model is to be meshed within, when the caller
    knows it (:func:`ratess.api.convert` passes it).  A part whose swept faces' pcurves
    miss their edges by more than ``use_tol_factor`` times the edge tolerances is then
    still kept in its own parameters when they miss by :data:`KEPT_MISS_SHARE` of it at
    most (session 23); without it, or beyond, the part is NurbsConverted (which
    re-projects the pcurves).  Either way the mismatch is measured at every boundary
    sample and counted in the faces' bounds (docs/guarantee.md, (I3)).
    ``workers``: processes for the conversion of a document of several parts, and for
    the faces, curves and pcurves of a large one (:func:`_extract_all`; None:
    every core, on Linux; 1: this process only); the model does not depend on it.

    ``_team_slot`` (for :func:`ratess.api.convert` only): with several workers and
    ``_team_slot["min_faces"]`` faces or more, but fewer than
    :data:`_PARALLEL_EXTRACT_FACES`, the processes that extract the faces become a team (:class:`ratess.parallel.Team`), stored in the dict as ``"team"``,
    which the caller must hand to :func:`ratess.meshing.tessellate` (where its children
    exit) or abort: from its forming on, this function returns in each of the team's
    processes."""
    if not isinstance(doc, Document):
        raise InvalidInputError(f"extract() needs a ratess.occ.read.Document, not {type(doc).__name__}")
    given = [("check_rtol", check_rtol), ("use_tol_factor", use_tol_factor)]
    given += [("mesh_tol", mesh_tol)] if mesh_tol is not None else []  # (None: not known)
    for name, val in given:
        if isinstance(val, bool) or not isinstance(val, float | int) or not (val > 0 and math.isfinite(val)):
            raise InvalidInputError(f"{name} must be a positive finite number, got {val!r}")
    model_problems: list[str] = []
    original_shape = _compound([p.shape for p in doc.parts])
    size = _shape_size(original_shape)
    tol = check_rtol * size
    ptol = 1e-9

    # unlocated prototypes, one per distinct part TShape
    proto_index: dict[int, int] = {}
    protos: list = []
    for part in doc.parts:
        key = face_key(part.shape)
        if key not in proto_index:
            proto_index[key] = len(protos)
            protos.append(part.shape.Located(TopLoc_Location()))
    n_workers = resolve_workers(workers)
    room = 0.0 if mesh_tol is None else KEPT_MISS_SHARE * float(mesh_tol)
    regions = _convert(protos, model_problems, n_workers, use_tol_factor, room)

    # the model's numbering: the maps of the original located parts (the converted images
    # have the same structure, so the same order), converted images recorded against them
    face_map, edge_map, vertex_map = ShapeMap(), ShapeMap(), ShapeMap()
    for part in doc.parts:
        TopExp.MapShapes_s(part.shape, TopAbs_FACE, face_map)
        TopExp.MapShapes_s(part.shape, TopAbs_EDGE, edge_map)
        TopExp.MapShapes_s(part.shape, TopAbs_VERTEX, vertex_map)
    edge_num, vertex_num = _Numbering(edge_map), _Numbering(vertex_map)
    # per prototype: its region's converted faces by position, and the (original,
    # converted) edge and vertex pairs of the region, in exploration order
    region_faces: list[dict[int, TopoDS_Shape]] = [{} for _ in protos]
    region_subs: list[list] = [[] for _ in protos]
    troubled: set[int] = set()  # prototypes whose conversion recorded a problem
    n_problems = len(model_problems)
    for k, reg in ((k, reg) for k, regs in enumerate(regions) for reg in regs):
        fo, fc = _explore(reg.orig, TopAbs_FACE), _explore(reg.conv, TopAbs_FACE)
        pos = reg.faces if reg.faces is not None else list(range(len(fo)))
        pairs = []
        for kind in (TopAbs_EDGE, TopAbs_VERTEX):
            mo, mc = ShapeMap(), ShapeMap()
            TopExp.MapShapes_s(reg.orig, kind, mo)
            TopExp.MapShapes_s(reg.conv, kind, mc)
            pairs.append([(mo.FindKey(i), mc.FindKey(i)) for i in range(1, min(mo.Extent(), mc.Extent()) + 1)])
            if mo.Extent() != mc.Extent():
                model_problems.append(f"part prototype {k}: {mo.Extent()} original "
                                      f"{'edges' if kind == TopAbs_EDGE else 'vertices'} but {mc.Extent()} converted ones")
        if len(fo) != len(fc) or len(pos) != len(fo):
            model_problems.append(f"part prototype {k}: {len(fo)} original faces to convert but {len(fc)} converted ones")
        region_faces[k].update(zip(pos, fc))
        region_subs[k].append(pairs)
        if len(model_problems) > n_problems:
            troubled.add(k)
            n_problems = len(model_problems)

    # per part, its faces (original, as in the model) and what the extraction reads
    # (the converted image, or the original face where it was kept)
    part_faces = []
    part_protos = [proto_index[face_key(part.shape)] for part in doc.parts]
    for part, k in zip(doc.parts, part_protos):
        loc = part.shape.Location()
        flip = part.shape.Orientation() != protos[k].Orientation()
        orig = _explore(part.shape, TopAbs_FACE)
        conv = list(orig)
        for j, cf in region_faces[k].items():
            if j < len(conv):
                cf = cf.Moved(loc)
                conv[j] = cf.Reversed() if flip else cf
        for reg_pairs in region_subs[k]:
            for pairs, num in zip(reg_pairs, (edge_num, vertex_num)):
                for so, sc in pairs:
                    if not num.add_image(sc.Moved(loc), so.Moved(loc)):
                        model_problems.append(f"part prototype {k}: a converted sub-shape has no original in the model")
                        troubled.add(k)
        part_faces.append((orig, conv))
    edge_num.equalize_tolerances()
    vertex_num.equalize_tolerances()
    # the later placements of a part whose faces and edges are made from the first's, moved
    placed = _placed_copies(doc.parts, part_protos, part_faces, face_map, edge_map, vertex_map, troubled)
    copy_face = {c: pc for pc in placed.values() for _, c in pc.faces}
    copy_edges = {c for pc in placed.values() for c in pc.edges.values()}

    # faces, bodies
    faces: list[Face | None] = [None] * face_map.Extent()
    original_faces: list = [None] * face_map.Extent()
    bodies = []
    # each face once, from its first part (the model's face map is of the located
    # parts: instances have faces of their own)
    tasks: list = []
    for b, (part, (orig, conv)) in enumerate(zip(doc.parts, part_faces)):
        idxs: list[int] = []
        for of, cf in zip(orig, conv):
            i = face_map.FindIndex(of) - 1
            if i in idxs:
                continue
            idxs.append(i)
            if original_faces[i] is not None:
                continue
            original_faces[i] = of
            if i in copy_face:
                copy_face[i].tasks.append((i, cf, of))
            else:
                tasks.append((i, cf, of))
        bodies.append(Body(index=b, kind=part.kind, faces=idxs, name=part.name, color=part.color,
                           prototype=part_protos[b], placement=_placement(part.shape)))
    # the faces, and the edges' 3D curve conversions (no face extraction changes them)
    eidx, ejobs = _edge_jobs(edge_num, tol, copy_edges)
    ctx = _FaceContext(edge_num, doc, tol, check_rtol, ptol, use_tol_factor)
    team = None
    # (not from _PARALLEL_EXTRACT_FACES on, where the extraction forks its own workers:
    # measured there, the team's extraction and the tessellation after it were slower,
    # bug31670 1.07-1.09x, nist_ctc_04 1.04-1.07x; session 20)
    if (_team_slot is not None and n_workers > 1
            and _team_slot["min_faces"] <= face_map.Extent() < _PARALLEL_EXTRACT_FACES):
        team = _team_slot["team"] = Team(n_workers)
    extracted, res3d = _extract_all(tasks, ejobs, ctx, n_workers, team)
    for (i, _, _), face in zip(tasks, extracted):
        faces[i] = face

    vertices = []
    for i in range(1, vertex_map.Extent() + 1):
        v = TopoDS.Vertex(vertex_num.FindKey(i))
        vertices.append(
            Vertex(index=i - 1, point=np.array(_xyz(BRep_Tool.Pnt_s(v))), tolerance=float(BRep_Tool.Tolerance_s(v)))
        )
    edges: list[Edge | None] = [None] * edge_map.Extent()
    edge_problems: dict[int, list[str]] = {}
    pre = {i: ((job[1], job[2]), res) for i, job, res in zip(eidx, ejobs, res3d) if res is not None}

    def extract_edge(i: int, pre: dict | None) -> None:
        extra: list = []
        probs: list[str] = []
        try:
            data = _extract_edge(i, edge_num.FindKey(i + 1), vertex_num, tol, ptol, probs, extra, pre)
        except Exception as exc:
            probs.append(f"edge {i}: extraction failed: {type(exc).__name__}: {exc}")
            data = dict(t_range=(0.0, 0.0), vertices=(None, None), tolerance=0.0, degenerate=False, curve=None)
        if probs:
            edge_problems[i] = probs
        # make vertices for missing ones
        vs = list(data["vertices"])
        for k in range(2):
            if vs[k] is None:
                p, t = extra.pop(0) if extra else (np.full(3, np.nan), data["tolerance"])
                vertices.append(Vertex(index=len(vertices), point=np.asarray(p, float), tolerance=float(t)))
                vs[k] = len(vertices) - 1
        data["vertices"] = (vs[0], vs[1])
        edges[i] = Edge(index=i, **data)

    for i in range(len(edges)):
        if i not in copy_edges:
            extract_edge(i, pre)
    # the placed copies: moved from their representative, or (where its extraction
    # recorded a problem) extracted anew
    for pc in placed.values():
        if _movable(pc, faces, edges, edge_problems):
            for r, c in pc.faces:
                faces[c] = _moved_face(faces[r], c, pc)
            for r, c in pc.edges.items():
                edges[c] = _moved_edge(edges[r], c, pc)
        else:
            anew = ctx.faces(pc.tasks, {})
            _build_tables(anew, [])
            for (i, _, _), face in zip(pc.tasks, anew):
                faces[i] = face
            for i in sorted(pc.edges.values()):
                extract_edge(i, None)
    for i in sorted(edge_problems):
        model_problems.extend(edge_problems[i])
    for i, f in enumerate(faces):
        if f is None:  # in the map but never reached by exploration (should not happen)
            faces[i] = _bare_face(i, "other", False, problems=["face not reached"])

    # every edge curve's tables (those of a worker's chunk came with it, those of the
    # parent's chunks were built there: the rest are built here)
    _build_tables([], [(e.curve, None) for e in edges])

    # a face using a troubled edge says so (the details are in Model.problems)
    for f in faces:
        bad = sorted({u.edge for lp in f.loops for u in lp.uses if u.edge in edge_problems})
        for e in bad:
            f.problems.extend(f"uses {msg}" for msg in edge_problems[e])

    model = Model(
        vertices=vertices,
        edges=edges,
        faces=faces,
        bodies=bodies,
        unit=doc.unit,
        source=doc.source,
        problems=model_problems,
    )
    return Extraction(model=model, original_faces=original_faces, original_shape=original_shape)
