"""The bundled samples: regenerating them reproduces the checked-in geometry, every solid
is valid and closed, each file exercises what samples/README.md says, and the assembly
reads back with its instances, names and colours."""
from __future__ import annotations

import importlib.util
import re
import sys
from collections import Counter
from pathlib import Path

import pytest
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepGProp import BRepGProp
from OCP.collections import Sequence_TDF_Label
from OCP.gp import gp_Pnt
from OCP.GProp import GProp_GProps
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Quantity import Quantity_Color, Quantity_TypeOfColor
from OCP.ShapeAnalysis import ShapeAnalysis_Shell
from OCP.STEPCAFControl import STEPCAFControl_Reader
from OCP.STEPControl import STEPControl_Reader
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_Label
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_SOLID, TopAbs_WIRE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS
from OCP.XCAFApp import XCAFApp_Application
from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool, XCAFDoc_ShapeTool

pytestmark = pytest.mark.occ

SAMPLES_DIR = Path(__file__).resolve().parent.parent / "samples"
FILES = ("bracket.step", "torus.step", "sphere.step", "freeform.step", "vase.step", "assembly.step")


def _load_generator():
    name = "ratess_samples_make_samples"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, SAMPLES_DIR / "make_samples.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while being defined
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


@pytest.fixture(scope="module")
def generator():
    return _load_generator()


@pytest.fixture(scope="module")
def regenerated(generator, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("samples")
    written = generator.write_all(out)
    assert sorted(p.name for p in written) == sorted(FILES)
    return out


# --------------------------------------------------------------------------- helpers


def read_step(path: Path):
    reader = STEPControl_Reader()
    assert reader.ReadFile(str(path)) == IFSelect_ReturnStatus.IFSelect_RetDone
    assert reader.TransferRoots() > 0
    return reader.OneShape()


def sub_shapes(shape, kind):
    out = []
    exp = TopExp_Explorer(shape, kind)
    while exp.More():
        out.append(exp.Current())
        exp.Next()
    return out


def surface_type(face) -> str:
    return BRepAdaptor_Surface(TopoDS.Face(face)).GetType().name


def summary(shape) -> dict:
    """Counts and integrals that must survive regeneration."""
    vol, area = GProp_GProps(), GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, vol)
    BRepGProp.SurfaceProperties_s(shape, area)
    faces = sub_shapes(shape, TopAbs_FACE)
    return {
        "solids": len(sub_shapes(shape, TopAbs_SOLID)),
        "faces": len(faces),
        "edges": len(sub_shapes(shape, TopAbs_EDGE)),
        "types": Counter(surface_type(f) for f in faces),
        "volume": vol.Mass(),
        "area": area.Mass(),
    }


@pytest.fixture(scope="module")
def checked_in():
    return {name: read_step(SAMPLES_DIR / name) for name in FILES}


# --------------------------------------------------------------------------- files


@pytest.mark.parametrize("name", FILES)
def test_file_is_checked_in_small_ascii_and_documented(name):
    path = SAMPLES_DIR / name
    data = path.read_bytes()
    assert 0 < len(data) < 1_000_000
    assert data.isascii(), "Part 21 text must be 7-bit; non-ASCII names go through \\X2\\"
    assert data.startswith(b"ISO-10303-21;")
    assert f"`{name}`" in (SAMPLES_DIR / "README.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("name", FILES)
def test_regenerated_geometry_matches_checked_in(name, regenerated, checked_in):
    new = summary(read_step(regenerated / name))
    old = summary(checked_in[name])
    for key in ("solids", "faces", "edges", "types"):
        assert new[key] == old[key], key
    for key in ("volume", "area"):
        assert new[key] == pytest.approx(old[key], rel=1e-9, abs=0.0), key


@pytest.mark.parametrize("name", FILES)
def test_header_timestamp_is_fixed(name, generator, regenerated):
    text = (regenerated / name).read_text(encoding="ascii")
    match = re.search(r"FILE_NAME\('([^']*)','([^']*)'", text)
    assert match is not None
    assert match.group(1) == name
    assert match.group(2) == generator.TIMESTAMP


@pytest.mark.parametrize("name", FILES)
def test_every_solid_is_valid_and_closed(name, checked_in):
    shape = checked_in[name]
    solids = sub_shapes(shape, TopAbs_SOLID)
    assert solids
    for solid in solids:
        assert BRepCheck_Analyzer(solid).IsValid()
        shell_check = ShapeAnalysis_Shell()
        shell_check.LoadShells(solid)
        # True means badly oriented (or, with alsofree, free) edges were found
        assert not shell_check.CheckOrientedShells(solid, True)
        assert not shell_check.HasFreeEdges()
        props = GProp_GProps()
        BRepGProp.VolumeProperties_s(solid, props)
        assert props.Mass() > 0.0


# --------------------------------------------------------------------------- content


def _degenerate_edges(shape) -> int:
    return sum(BRep_Tool.Degenerated_s(TopoDS.Edge(e)) for e in sub_shapes(shape, TopAbs_EDGE))


def test_bracket_has_planes_cylinders_tori_and_holes(checked_in):
    shape = checked_in["bracket.step"]
    types = summary(shape)["types"]
    assert set(types) == {"GeomAbs_Plane", "GeomAbs_Cylinder", "GeomAbs_Torus"}
    holed = [f for f in sub_shapes(shape, TopAbs_FACE) if len(sub_shapes(f, TopAbs_WIRE)) > 1]
    inner_loops = sum(len(sub_shapes(f, TopAbs_WIRE)) - 1 for f in holed)
    assert inner_loops >= 6  # four holes in the base (both sides) and two in the wall


def test_torus_and_sphere_topology(checked_in):
    torus, sphere = checked_in["torus.step"], checked_in["sphere.step"]
    assert summary(torus)["types"] == Counter({"GeomAbs_Torus": 1})
    assert summary(sphere)["types"] == Counter({"GeomAbs_Sphere": 1})
    face = sub_shapes(torus, TopAbs_FACE)[0]
    seams = {
        e.__hash__()
        for e in sub_shapes(face, TopAbs_EDGE)
        if BRep_Tool.IsClosed_s(TopoDS.Edge(e), TopoDS.Face(face))
    }
    assert len(seams) == 2  # one seam in u, one in v
    assert _degenerate_edges(sphere) == 2  # the poles
    assert _degenerate_edges(torus) == 0


def test_freeform_is_rational_with_strongly_varying_weights(checked_in):
    shape = checked_in["freeform.step"]
    bspline = [f for f in sub_shapes(shape, TopAbs_FACE) if surface_type(f) == "GeomAbs_BSplineSurface"]
    assert len(bspline) == 2
    for face in bspline:
        surf = BRepAdaptor_Surface(TopoDS.Face(face)).BSpline()
        assert surf.IsURational() and surf.IsVRational()
        assert surf.UDegree() == 3 and surf.VDegree() == 3
        assert surf.NbUKnots() - 1 >= 3 and surf.NbVKnots() - 1 >= 3
        weights = [surf.Weight(i, j) for i in range(1, surf.NbUPoles() + 1) for j in range(1, surf.NbVPoles() + 1)]
        assert min(weights) == pytest.approx(0.1) and max(weights) == pytest.approx(3.0)


def test_vase_is_revolved_rational_profile(checked_in):
    shape = checked_in["vase.step"]
    revolved = [f for f in sub_shapes(shape, TopAbs_FACE) if surface_type(f) == "GeomAbs_SurfaceOfRevolution"]
    assert len(revolved) == 2
    for face in revolved:
        adaptor = BRepAdaptor_Surface(TopoDS.Face(face))
        assert adaptor.IsUPeriodic() or adaptor.IsUClosed()
        meridian = adaptor.BasisCurve().BSpline()
        assert meridian.IsRational()
        weights = [meridian.Weight(i) for i in range(1, meridian.NbPoles() + 1)]
        assert max(weights) / min(weights) > 5.0
    # closed with a bottom: a planar face at z = 0
    planes = [f for f in sub_shapes(shape, TopAbs_FACE) if surface_type(f) == "GeomAbs_Plane"]
    assert any(abs(BRepAdaptor_Surface(TopoDS.Face(f)).Plane().Location().Z()) < 1e-12 for f in planes)


# --------------------------------------------------------------------------- assembly


def _label_name(label) -> str | None:
    attr = TDataStd_Name()
    if label.FindAttribute(TDataStd_Name.GetID_s(), attr):
        return attr.Get().ToExtString()
    return None


def _label_color(label):
    color = Quantity_Color()
    for kind in (XCAFDoc_ColorType.XCAFDoc_ColorSurf, XCAFDoc_ColorType.XCAFDoc_ColorGen):
        if XCAFDoc_DocumentTool.ColorTool_s(label).GetColor_s(label, kind, color):
            return color.Values(Quantity_TypeOfColor.Quantity_TOC_sRGB)
    return None


def test_assembly_reads_back_with_instances_names_and_colours(generator):
    doc = TDocStd_Document(TCollection_ExtendedString("MDTV-XCAF"))
    XCAFApp_Application.GetApplication_s().InitDocument(doc)
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    reader.SetColorMode(True)
    assert reader.ReadFile(str(SAMPLES_DIR / "assembly.step")) == IFSelect_ReturnStatus.IFSelect_RetDone
    assert reader.Transfer(doc)
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    free = Sequence_TDF_Label()
    tool.GetFreeShapes(free)
    assert free.Length() == 1
    top = free.Value(1)
    sample = generator.make_assembly()
    assert XCAFDoc_ShapeTool.IsAssembly_s(top)
    assert _label_name(top) == sample.assembly_name

    comps = Sequence_TDF_Label()
    XCAFDoc_ShapeTool.GetComponents_s(top, comps, False)
    assert comps.Length() == len(sample.instances)
    parts = {p.name: p for p in sample.parts}
    prototypes = {}
    for k, inst in enumerate(sample.instances, start=1):
        comp = comps.Value(k)
        assert XCAFDoc_ShapeTool.IsReference_s(comp)
        assert _label_name(comp) == inst.name
        ref = TDF_Label()
        assert XCAFDoc_ShapeTool.GetReferredShape_s(comp, ref)
        assert _label_name(ref) == inst.part  # includes the Cyrillic plate name
        prototypes.setdefault(inst.part, set()).add(ref.Tag())
        # the placement survives: compare the full transformation on a few points
        got = XCAFDoc_ShapeTool.GetLocation_s(comp).Transformation()
        want = inst.location().Transformation()
        for x, y, z in ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)):
            a, b = gp_Pnt(x, y, z).Transformed(got), gp_Pnt(x, y, z).Transformed(want)
            assert a.Distance(b) < 1e-9
        rgb = _label_color(ref)
        assert rgb is not None
        assert rgb == pytest.approx(parts[inst.part].color, abs=1e-6)  # float32 storage
    # the three bolts are instances of ONE product, the plate another
    assert {name: len(tags) for name, tags in prototypes.items()} == {"bolt": 1, "плита": 1}
    bolt_instances = [i for i in sample.instances if i.part == "bolt"]
    assert len(bolt_instances) == 3
    assert len({i.offset for i in bolt_instances}) == 3
    assert len({i.angle_deg for i in bolt_instances}) == 3


def test_escape_non_ascii_round_trips(generator):
    def decode(text: str) -> str:  # an independent reader of \X2\ / \X4\ runs
        def run(m):
            hexes, width = m.group(2), 4 if m.group(1) == "2" else 8
            return "".join(chr(int(hexes[i:i + width], 16)) for i in range(0, len(hexes), width))
        return re.sub(r"\\X([24])\\([0-9A-F]*)\\X0\\", run, text)

    for text in ("plain", "плита", "a-плита-b", "名前 ü", "emoji \U0001F600 ok", ""):
        encoded = generator.escape_non_ascii(text)
        assert encoded.isascii()
        assert decode(encoded) == text
    assert generator.escape_non_ascii("abc") == "abc"


def test_generator_rejects_a_missing_folder(generator, tmp_path):
    with pytest.raises(FileNotFoundError):
        generator.write_all(tmp_path / "missing")
    assert list(tmp_path.iterdir()) == []


def test_generator_check_rejects_open_and_multiple_solids(generator):
    from OCP.BRep import BRep_Builder
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.TopoDS import TopoDS_Compound, TopoDS_Shell

    box = BRepPrimAPI_MakeBox(1.0, 2.0, 3.0).Solid()
    assert generator.check_solid(box, "box") == pytest.approx(6.0, rel=1e-12)
    builder = BRep_Builder()
    two = TopoDS_Compound()
    builder.MakeCompound(two)
    builder.Add(two, box)
    builder.Add(two, BRepPrimAPI_MakeBox(1.0, 1.0, 1.0).Solid())
    with pytest.raises(RuntimeError, match="one solid"):
        generator.check_solid(two, "two")
    # a "solid" whose shell lacks one face of the box: valid faces, but not closed
    shell = TopoDS_Shell()
    builder.MakeShell(shell)
    for face in sub_shapes(box, TopAbs_FACE)[1:]:
        builder.Add(shell, face)
    from OCP.TopoDS import TopoDS_Solid

    open_solid = TopoDS_Solid()
    builder.MakeSolid(open_solid)
    builder.Add(open_solid, shell)
    with pytest.raises(RuntimeError, match="not closed|invalid"):
        generator.check_solid(open_solid, "open")
