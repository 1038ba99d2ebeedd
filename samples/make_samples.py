"""Write the bundled sample STEP files of ratess.

Run from anywhere::

    python samples/make_samples.py            # writes into samples/ beside this script
    python samples/make_samples.py OUT_DIR    # writes into OUT_DIR (must exist)

Every sample is built from literal numbers (no random numbers, no clock), so re-running
gives the same geometry; the STEP header carries the fixed timestamp :data:`TIMESTAMP`
instead of the current time, so on one OCCT version the files are byte-identical too.
This script is not part of the library: it may (and does) call build123d and OCP
directly.  ``samples/README.md`` describes what each file exercises.

The generator checks what it builds before writing it: every solid must pass
``BRepCheck_Analyzer``, be closed (each edge shared by exactly two faces, seams counted
twice, degenerate pole edges excepted) and have positive volume; the free-form part's
surface must be a height field (positive Jacobian of its xy projection on a dense grid)
so that its prism cannot fold; the vase's inner and outer profile curves must stay apart.
"""
from __future__ import annotations

import io
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from build123d import Align, Axis, Box, Cylinder, GeomType, Pos, Rot, fillet
from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
from OCP.BRep import BRep_Tool
from OCP.BRepBuilderAPI import (
    BRepBuilderAPI_MakeEdge,
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakeWire,
)
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.BRepGProp import BRepGProp
from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism, BRepPrimAPI_MakeRevol
from OCP.collections import (  # OCP 8 names of the NCollection templates
    Array1_double,
    Array1_gp_Pnt,
    Array1_int,
    Array2_double,
    Array2_gp_Pnt,
    IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeAncestors,
)
from OCP.Geom import Geom_BSplineCurve, Geom_BSplineSurface
from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.Message import Message, Message_Gravity
from OCP.Quantity import Quantity_Color, Quantity_TypeOfColor
from OCP.STEPCAFControl import STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_StepModelType
from OCP.TCollection import TCollection_ExtendedString, TCollection_HAsciiString
from OCP.TDataStd import TDataStd_Name
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_SOLID
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Shape
from OCP.XCAFApp import XCAFApp_Application
from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool

HERE = Path(__file__).resolve().parent

#: Written into every STEP header in place of the current time.
TIMESTAMP = "2024-01-01T00:00:00"


# --------------------------------------------------------------------------- model


@dataclass
class Part:
    """One part (a STEP product): a solid with a name and an optional sRGB colour."""

    name: str
    shape: TopoDS_Shape
    color: tuple[float, float, float] | None = None


@dataclass
class Instance:
    """A placed occurrence of a part in an assembly: rotation about ``axis`` through the
    origin by ``angle_deg``, then translation by ``offset``."""

    name: str
    part: str
    offset: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    angle_deg: float = 0.0

    def location(self) -> TopLoc_Location:
        rot = gp_Trsf()
        rot.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(*self.axis)), math.radians(self.angle_deg))
        tra = gp_Trsf()
        tra.SetTranslation(gp_Vec(*self.offset))
        return TopLoc_Location(tra.Multiplied(rot))


@dataclass
class Sample:
    """What one STEP file holds: parts, and (for an assembly) placed instances of them."""

    filename: str
    parts: list[Part]
    assembly_name: str | None = None
    instances: list[Instance] = field(default_factory=list)


# --------------------------------------------------------------------------- checks


def check_solid(shape: TopoDS_Shape, what: str) -> float:
    """Raise ``RuntimeError`` unless ``shape`` holds exactly one valid closed solid of
    positive volume; return that volume."""
    solids = []
    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    while exp.More():
        solids.append(exp.Current())
        exp.Next()
    if len(solids) != 1:
        raise RuntimeError(f"{what}: expected one solid, found {len(solids)}")
    if not BRepCheck_Analyzer(shape).IsValid():
        raise RuntimeError(f"{what}: BRepCheck_Analyzer reports an invalid shape")
    # closed: every non-degenerate edge is used by exactly two faces (a seam edge is
    # used twice by the same face, which the ancestor map counts once per use).
    emap = ShapeAncestors()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, emap)
    for i in range(1, emap.Extent() + 1):
        edge = TopoDS.Edge(emap.FindKey(i))
        if BRep_Tool.Degenerated_s(edge):
            continue
        n = emap.FindFromIndex(i).Size()
        if n != 2:
            raise RuntimeError(f"{what}: an edge is used by {n} faces, the solid is not closed")
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    if not props.Mass() > 0.0:
        raise RuntimeError(f"{what}: non-positive volume {props.Mass()}")
    return props.Mass()


# --------------------------------------------------------------------------- OCC helpers


def _array1_pnt(points) -> Array1_gp_Pnt:
    arr = Array1_gp_Pnt(1, len(points))
    for i, p in enumerate(points, start=1):
        arr.SetValue(i, gp_Pnt(*map(float, p)))
    return arr


def _array1_real(values) -> Array1_double:
    arr = Array1_double(1, len(values))
    for i, x in enumerate(values, start=1):
        arr.SetValue(i, float(x))
    return arr


def _array1_int(values) -> Array1_int:
    arr = Array1_int(1, len(values))
    for i, x in enumerate(values, start=1):
        arr.SetValue(i, int(x))
    return arr


def bspline_curve(poles, weights, knots, mults, degree) -> Geom_BSplineCurve:
    """A (rational) non-periodic B-spline curve from plain lists."""
    return Geom_BSplineCurve(
        _array1_pnt(poles), _array1_real(weights), _array1_real(knots), _array1_int(mults),
        degree, False,
    )


def _line(p, q):
    return BRepBuilderAPI_MakeEdge(gp_Pnt(*p), gp_Pnt(*q)).Edge()


# --------------------------------------------------------------------------- samples


def make_bracket() -> Sample:
    """A filleted L-bracket: planes, cylinders (fillets and holes), tori (rounded hole
    rims), inner loops (through holes)."""
    base = Box(80, 40, 6, align=(Align.MIN, Align.MIN, Align.MIN))
    wall = Box(6, 40, 50, align=(Align.MIN, Align.MIN, Align.MIN))
    part = base + wall

    def near(x=None, z=None):
        def test(e):
            c = e.center()
            return (x is None or abs(c.X - x) < 1e-6) and (z is None or abs(c.Z - z) < 1e-6)
        return test

    part = fillet(part.edges().filter_by(Axis.Y).filter_by(near(x=6, z=6)), radius=5)
    part = fillet(part.edges().filter_by(Axis.Z).filter_by(near(x=80)), radius=8)
    part = fillet(part.edges().filter_by(Axis.X).filter_by(near(z=50)), radius=4)
    for x, y in [(30, 12), (30, 28), (62, 12), (62, 28)]:
        part = part - Pos(x, y, 0) * Cylinder(3.5, 6, align=(Align.CENTER, Align.CENTER, Align.MIN))
    for y, z in [(12, 32), (28, 32)]:
        part = part - Pos(0, y, z) * Rot(0, 90, 0) * Cylinder(
            4, 6, align=(Align.CENTER, Align.CENTER, Align.MIN)
        )
    rims = part.edges().filter_by(GeomType.CIRCLE).filter_by(
        lambda e: abs(e.center().Z - 6) < 1e-6 and e.radius < 4
    )
    part = fillet(rims, radius=1)
    solids = part.solids()
    if len(solids) != 1:
        raise RuntimeError(f"bracket: expected one solid, got {len(solids)}")
    return Sample("bracket.step", [Part("L-bracket", solids[0].wrapped, (0.75, 0.75, 0.78))])


def make_torus() -> Sample:
    """A full torus: one face, seams in both parameter directions."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeTorus

    return Sample("torus.step", [Part("torus", BRepPrimAPI_MakeTorus(30.0, 10.0).Solid())])


def make_sphere() -> Sample:
    """A full sphere: one face, a seam, two degenerate pole edges."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere

    return Sample("sphere.step", [Part("sphere", BRepPrimAPI_MakeSphere(25.0).Solid())])


#: Weights of the free-form surface's 7 x 6 control net, from 0.1 to 3.0.
FREEFORM_WEIGHTS = (
    (1.0, 0.5, 2.0, 0.3, 1.5, 1.0),
    (0.4, 3.0, 0.1, 2.5, 0.6, 2.0),
    (2.2, 0.2, 1.0, 0.15, 3.0, 0.5),
    (0.7, 2.8, 0.25, 2.0, 0.1, 1.2),
    (3.0, 0.3, 1.8, 0.5, 2.4, 0.2),
    (0.5, 1.6, 0.12, 3.0, 0.35, 2.6),
    (1.4, 0.6, 2.7, 0.8, 1.1, 0.9),
)
#: Heights of the control points (the x, y of pole (i, j) are 20 i, 15 j).
FREEFORM_HEIGHTS = (
    (10.0, 14.0, 18.0, 15.0, 12.0, 10.0),
    (12.0, 24.0, 8.0, 20.0, 28.0, 14.0),
    (16.0, 6.0, 30.0, 26.0, 9.0, 18.0),
    (14.0, 22.0, 12.0, 4.0, 24.0, 16.0),
    (18.0, 30.0, 20.0, 28.0, 10.0, 12.0),
    (11.0, 8.0, 26.0, 14.0, 22.0, 20.0),
    (10.0, 16.0, 12.0, 18.0, 14.0, 10.0),
)
FREEFORM_THICKNESS = 8.0


def freeform_surface() -> Geom_BSplineSurface:
    """The bicubic rational B-spline height field of ``freeform.step``: 7 x 6 poles,
    4 x 3 knot spans (non-uniform interior knots), weights :data:`FREEFORM_WEIGHTS`."""
    w = np.array(FREEFORM_WEIGHTS)
    h = np.array(FREEFORM_HEIGHTS)
    nu, nv = w.shape
    poles = Array2_gp_Pnt(1, nu, 1, nv)
    weights = Array2_double(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            poles.SetValue(i + 1, j + 1, gp_Pnt(20.0 * i, 15.0 * j, float(h[i, j])))
            weights.SetValue(i + 1, j + 1, float(w[i, j]))
    uknots, umults = [0.0, 0.2, 0.5, 0.7, 1.0], [4, 1, 1, 1, 4]
    vknots, vmults = [0.0, 0.4, 0.6, 1.0], [4, 1, 1, 4]
    return Geom_BSplineSurface(
        poles, weights, _array1_real(uknots), _array1_real(vknots),
        _array1_int(umults), _array1_int(vmults), 3, 3, False, False,
    )


def _check_height_field(surface: Geom_BSplineSurface, n: int = 161) -> None:
    """Raise unless the xy projection of ``surface`` has a positive Jacobian on an
    ``n x n`` grid of the parameter square (so its vertical prism cannot fold)."""
    u0, u1, v0, v1 = surface.Bounds()
    pnt, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    worst = math.inf
    for u in np.linspace(u0, u1, n):
        for v in np.linspace(v0, v1, n):
            surface.D1(float(u), float(v), pnt, du, dv)
            worst = min(worst, du.X() * dv.Y() - du.Y() * dv.X())
    if not worst > 0.0:
        raise RuntimeError(f"freeform: the surface is not a height field (jacobian {worst})")


def make_freeform() -> Sample:
    """A slab between a rational bicubic B-spline height field and its copy
    ``FREEFORM_THICKNESS`` below: two free-form faces with strongly varying weights and
    four side faces that are linear extrusions of rational B-spline curves."""
    surface = freeform_surface()
    _check_height_field(surface)
    face = BRepBuilderAPI_MakeFace(surface, 1e-7).Face()
    prism = BRepPrimAPI_MakePrism(face, gp_Vec(0.0, 0.0, -FREEFORM_THICKNESS)).Shape()
    solid = TopExp_Explorer(prism, TopAbs_SOLID).Current()
    return Sample("freeform.step", [Part("freeform-slab", solid, (0.85, 0.45, 0.2))])


#: Profiles of the vase in the (r, z) half plane: rational cubic B-splines, two spans.
VASE_OUTER = ((40.0, 0.0), (62.0, 20.0), (58.0, 55.0), (22.0, 80.0), (26.0, 105.0), (34.0, 120.0))
VASE_INNER = ((31.0, 120.0), (23.0, 105.0), (19.0, 80.0), (54.0, 55.0), (57.0, 22.0), (36.0, 5.0))
VASE_WEIGHTS_OUTER = (1.0, 2.5, 0.4, 3.0, 0.6, 1.0)
VASE_WEIGHTS_INNER = (1.0, 0.6, 3.0, 0.4, 2.5, 1.0)
VASE_KNOTS, VASE_MULTS = (0.0, 0.35, 0.7, 1.0), (4, 1, 1, 4)


def make_vase() -> Sample:
    """A solid of revolution: the closed profile (bottom, rational outer wall, rim,
    rational inner wall, inner bottom, axis) revolved 360 degrees about z.  Surfaces of
    revolution with a seam, planar disks and a planar annulus bounded by circles (OCCT
    drops the degenerate edges where the profile meets the axis)."""
    def xz(points):
        return [(r, 0.0, z) for r, z in points]

    outer = bspline_curve(xz(VASE_OUTER), VASE_WEIGHTS_OUTER, VASE_KNOTS, VASE_MULTS, 3)
    inner = bspline_curve(xz(VASE_INNER), VASE_WEIGHTS_INNER, VASE_KNOTS, VASE_MULTS, 3)
    e_outer = BRepBuilderAPI_MakeEdge(outer).Edge()
    e_inner = BRepBuilderAPI_MakeEdge(inner).Edge()
    gap = BRepExtrema_DistShapeShape(e_outer, e_inner)
    if not (gap.IsDone() and gap.Value() > 1.5):
        raise RuntimeError(f"vase: inner and outer profile are {gap.Value()} apart")
    (r_bot, z_bot), (r_top, z_top) = VASE_OUTER[0], VASE_OUTER[-1]
    (r_rim, _), (r_in, z_in) = VASE_INNER[0], VASE_INNER[-1]
    wire = BRepBuilderAPI_MakeWire()
    for edge in (
        _line((0.0, 0.0, 0.0), (r_bot, 0.0, z_bot)),
        e_outer,
        _line((r_top, 0.0, z_top), (r_rim, 0.0, z_top)),
        e_inner,
        _line((r_in, 0.0, z_in), (0.0, 0.0, z_in)),
        _line((0.0, 0.0, z_in), (0.0, 0.0, 0.0)),
    ):
        wire.Add(edge)
    face = BRepBuilderAPI_MakeFace(wire.Wire(), True).Face()
    revol = BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 2.0 * math.pi)
    solid = TopExp_Explorer(revol.Shape(), TopAbs_SOLID).Current()
    return Sample("vase.step", [Part("vase", solid, (0.3, 0.6, 0.55))])


def make_bolt() -> TopoDS_Shape:
    """A bolt-like part: a hexagonal head (across flats 10, height 4) on a shank of
    radius 3 and length 20, its axis z, the underside of the head at z = 0."""
    from build123d import Plane, RegularPolygon, extrude

    head = extrude(Plane.XY * RegularPolygon(10.0 / math.sqrt(3.0), 6), amount=4.0)
    shank = Cylinder(3.0, 20.0, align=(Align.CENTER, Align.CENTER, Align.MAX))
    bolt = head + shank
    bolt = fillet(bolt.edges().filter_by(GeomType.CIRCLE).filter_by(
        lambda e: abs(e.center().Z + 20.0) < 1e-6), radius=0.8)
    return bolt.solids()[0].wrapped


def make_plate() -> TopoDS_Shape:
    """A plate 70 x 40 x 8 (top face at z = 0) with three holes of radius 3.3."""
    plate = Box(70, 40, 8, align=(Align.CENTER, Align.CENTER, Align.MAX))
    for x, y in BOLT_POSITIONS:
        plate = plate - Pos(x, y, 0) * Cylinder(3.3, 8, align=(Align.CENTER, Align.CENTER, Align.MAX))
    return plate.solids()[0].wrapped


BOLT_POSITIONS = ((-22.0, -8.0), (0.0, 10.0), (22.0, -8.0))


def make_assembly() -> Sample:
    """Three located instances of one bolt (different translations and rotations about
    their axes) through a plate: a real STEP assembly with named products, named
    instances and a colour per part.  The plate's product name is Cyrillic."""
    instances = [
        Instance(f"bolt-{k + 1}", "bolt", (x, y, 0.0), (0.0, 0.0, 1.0), angle)
        for k, ((x, y), angle) in enumerate(zip(BOLT_POSITIONS, (0.0, 17.0, 41.0)))
    ]
    instances.append(Instance("plate-1", "плита", (0.0, 0.0, 0.0)))
    return Sample(
        "assembly.step",
        [Part("bolt", make_bolt(), (0.6, 0.6, 0.65)), Part("плита", make_plate(), (0.1, 0.3, 0.8))],
        assembly_name="bolted-plate",
        instances=instances,
    )


SAMPLES = (make_bracket, make_torus, make_sphere, make_freeform, make_vase, make_assembly)


# --------------------------------------------------------------------------- writing


def _quiet_occt() -> None:
    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)


def _new_document() -> TDocStd_Document:
    doc = TDocStd_Document(TCollection_ExtendedString("MDTV-XCAF"))
    XCAFApp_Application.GetApplication_s().InitDocument(doc)
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, 0.001)  # millimetres
    return doc


def _set_name(label, name: str) -> None:
    TDataStd_Name.Set_s(label, TCollection_ExtendedString(name, True))


def build_document(sample: Sample) -> TDocStd_Document:
    """An XCAF document with the sample's parts (named, coloured) and, for an assembly,
    one assembly label with a named component per instance."""
    doc = _new_document()
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    shapes.SetAutoNaming_s(False)
    assembly = None
    if sample.assembly_name is not None:
        assembly = shapes.NewShape()
        _set_name(assembly, sample.assembly_name)
    labels = {}
    for part in sample.parts:
        label = shapes.AddShape(part.shape, False, False)
        _set_name(label, part.name)
        if part.color is not None:
            color = Quantity_Color(*part.color, Quantity_TypeOfColor.Quantity_TOC_sRGB)
            colors.SetColor(label, color, XCAFDoc_ColorType.XCAFDoc_ColorSurf)
        labels[part.name] = label
    if assembly is not None:
        for inst in sample.instances:
            comp = shapes.AddComponent(assembly, labels[inst.part], inst.location())
            _set_name(comp, inst.name)
        shapes.UpdateAssemblies()
    return doc


def write_step(sample: Sample, path: Path) -> None:
    """Write ``sample`` to ``path`` through ``STEPCAFControl_Writer`` (AP214, mm, names
    and colours on, fixed header timestamp)."""
    _quiet_occt()
    doc = build_document(sample)
    writer = STEPCAFControl_Writer()
    writer.SetNameMode(True)
    writer.SetColorMode(True)
    writer.SetLayerMode(False)
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    Interface_Static.SetIVal_s("write.surfacecurve.mode", 1)
    if not writer.Transfer(doc, STEPControl_StepModelType.STEPControl_AsIs):
        raise RuntimeError(f"{sample.filename}: STEP transfer failed")
    header = APIHeaderSection_MakeHeader(writer.Writer().Model())
    header.SetName(TCollection_HAsciiString(sample.filename))
    header.SetTimeStamp(TCollection_HAsciiString(TIMESTAMP))
    header.SetOriginatingSystem(TCollection_HAsciiString("ratess samples/make_samples.py"))
    header.SetAuthorValue(1, TCollection_HAsciiString("ratess"))
    header.SetOrganizationValue(1, TCollection_HAsciiString("ratess"))
    stream = io.BytesIO()
    status = writer.WriteStream(stream)
    if status != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise RuntimeError(f"{sample.filename}: writing the STEP text failed ({status})")
    text = escape_non_ascii(stream.getvalue().decode("utf-8"))
    path.write_bytes(text.encode("ascii"))


def escape_non_ascii(text: str) -> str:
    """Encode every run of non-ASCII characters the ISO 10303-21 way: ``\\X2\\`` and
    4 hex digits per UTF-16 code unit (``\\X4\\`` and 8 per code point beyond the BMP),
    closed by ``\\X0\\``.  OCCT writes such names as raw UTF-8, which Part 21 does not
    allow; only string literals (names) can hold them."""
    def encode(run: re.Match) -> str:
        chars = run.group(0)
        if all(ord(c) < 0x10000 for c in chars):
            return "\\X2\\" + "".join(f"{ord(c):04X}" for c in chars) + "\\X0\\"
        return "\\X4\\" + "".join(f"{ord(c):08X}" for c in chars) + "\\X0\\"

    return re.sub(r"[^\x00-\x7f]+", encode, text)


def build_all() -> list[Sample]:
    """Build (and check) every sample; nothing is written."""
    samples = [make() for make in SAMPLES]
    for sample in samples:
        for part in sample.parts:
            check_solid(part.shape, f"{sample.filename}/{part.name}")
    return samples


def write_all(out_dir: Path | str = HERE) -> list[Path]:
    """Build, check and write every sample into the existing folder ``out_dir``;
    return the paths written."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise FileNotFoundError(f"output folder {out_dir} does not exist")
    paths = []
    for sample in build_all():
        path = out_dir / sample.filename
        write_step(sample, path)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) > 1:
        print("usage: make_samples.py [OUT_DIR]", file=sys.stderr)
        return 2
    for path in write_all(Path(argv[0]) if argv else HERE):
        print(f"{path}  {path.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
