"""Tests of ratess.occ.read: STEP through XCAF (names, colours, instances, units), the
clean failures, a silent stdout, and in-memory objects recognized by duck typing."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.occ

OCP = pytest.importorskip("OCP")

from OCP.Bnd import Bnd_Box  # noqa: E402
from OCP.BRepBndLib import BRepBndLib  # noqa: E402
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder  # noqa: E402
from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec  # noqa: E402
from OCP.Interface import Interface_Static  # noqa: E402
from OCP.Message import Message  # noqa: E402
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Controller, STEPControl_Reader, STEPControl_Writer  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_SOLID  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402

from ratess.errors import InvalidInputError, ReadError  # noqa: E402
from ratess.occ.read import Document, Part, face_key, from_object, load, read_step  # noqa: E402

CORPUS = Path(__file__).resolve().parent.parent.parent / "shared" / "corpus"


def bbox(shape) -> np.ndarray:
    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(shape, box, False, False)
    a, b = box.CornerMin(), box.CornerMax()
    return np.array([a.X(), a.Y(), a.Z(), b.X(), b.Y(), b.Z()])


def count(shape, kind) -> int:
    n = 0
    exp = TopExp_Explorer(shape, kind)
    while exp.More():
        n += 1
        exp.Next()
    return n


def faces_of(doc: Document) -> int:
    return sum(count(p.shape, TopAbs_FACE) for p in doc.parts)


def translation(x, y, z) -> TopLoc_Location:
    t = gp_Trsf()
    t.SetTranslation(gp_Vec(x, y, z))
    return TopLoc_Location(t)


# ----------------------------------------------------------------------------------------
# failures
# ----------------------------------------------------------------------------------------


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


GOOD = CORPUS / "occt" / "bug25169_box-openshell.stp"


@pytest.mark.parametrize(
    "make, what",
    [
        (lambda d: d / "missing.stp", "no such file"),
        (lambda d: d, "directory"),
        (lambda d: _write(d / "empty.stp", b""), "empty"),
        (lambda d: _write(d / "blank.stp", b"  \n\n "), "empty"),
        (lambda d: _write(d / "text.stp", b"solid cube\nfacet normal 0 0 1\n"), "not a STEP"),
        (lambda d: _write(d / "png.step", b"\x89PNG\r\n\x1a\n" + bytes(200)), "not a STEP"),
        (lambda d: _write(d / "trunc.stp", GOOD.read_bytes()[: len(GOOD.read_bytes()) // 2]), "truncated"),
        (
            lambda d: _write(
                d / "noshapes.stp",
                b"ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION((''),'2;1');\nENDSEC;\nDATA;\nENDSEC;\nEND-ISO-10303-21;\n",
            ),
            "no shapes",
        ),
    ],
)
def test_bad_files_raise_read_error_naming_the_file(tmp_path, make, what):
    path = make(tmp_path)
    with pytest.raises(ReadError) as err:
        read_step(path)
    assert str(path) in str(err.value)
    assert what in str(err.value)


@pytest.mark.parametrize("name", ["occt/bug27333_simple.stp", "occt/trj10_ch1-tu-203.stp"])
def test_wireframe_only_files_fail_cleanly(name):
    with pytest.raises(ReadError, match="no faces") as err:
        load(CORPUS / name)
    assert name.split("/")[1] in str(err.value)


def test_header_after_a_comment_and_bom_is_accepted(tmp_path):
    # the corpus file starts with a /* comment */ before ISO-10303-21
    assert GOOD.read_bytes().lstrip().startswith(b"/*")
    doc = load(GOOD)
    assert faces_of(doc) == 6
    bom = _write(tmp_path / "bom.stp", b"\xef\xbb\xbf" + GOOD.read_bytes())
    assert faces_of(load(bom)) == 6


def test_unknown_unit_and_bad_objects_raise_invalid_input():
    with pytest.raises(InvalidInputError, match="unit"):
        read_step(GOOD, unit="furlong")
    with pytest.raises(InvalidInputError, match="int"):
        load(42)
    with pytest.raises(InvalidInputError, match="Foo"):

        class Foo:
            pass

        from_object(Foo())
    edge_only = TopExp_Explorer(BRepPrimAPI_MakeBox(1, 1, 1).Shape(), TopAbs_EDGE).Current()
    with pytest.raises(InvalidInputError, match="no faces"):
        from_object(edge_only)


# ----------------------------------------------------------------------------------------
# stdout stays clean
# ----------------------------------------------------------------------------------------


def test_reading_prints_nothing_to_stdout_and_restores_the_messenger(capfd):
    printers_before = Message.DefaultMessenger_s().Printers().Length()
    # this file makes OCC's STEP parser print syntax-error reports
    doc = load(CORPUS / "occt" / "bug32314_corrupted.stp")
    assert faces_of(doc) == 79
    out, _ = capfd.readouterr()
    assert out == ""
    assert Message.DefaultMessenger_s().Printers().Length() == printers_before
    print("still printing")  # our own stdout works again afterwards
    out, _ = capfd.readouterr()
    assert out == "still printing\n"


def test_read_does_not_import_cadquery_or_build123d():
    code = (
        "import sys, ratess.occ.read as r; "
        "print('build123d' in sys.modules, 'cadquery' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False False"


# ----------------------------------------------------------------------------------------
# units
# ----------------------------------------------------------------------------------------


@pytest.fixture
def step_writer_unit():
    """Set write.step.unit for one test and restore it (and xstep.cascade.unit) after."""
    STEPControl_Controller.Init_s()
    saved = {k: Interface_Static.CVal_s(k) for k in ("write.step.unit", "xstep.cascade.unit")}

    def write(shape, path: Path, unit: str) -> Path:
        assert Interface_Static.SetCVal_s("write.step.unit", unit)
        w = STEPControl_Writer()
        w.Transfer(shape, STEPControl_AsIs)
        w.Write(str(path))
        return path

    yield write
    for k, v in saved.items():
        Interface_Static.SetCVal_s(k, v)


@pytest.mark.parametrize(
    "file_unit, marker",
    [("M", "SI_UNIT($,.METRE.)"), ("INCH", "CONVERSION_BASED_UNIT('INCH'"), ("CM", "SI_UNIT(.CENTI.,.METRE.)")],
)
def test_the_files_own_unit_is_honoured(tmp_path, step_writer_unit, capfd, file_unit, marker):
    box = BRepPrimAPI_MakeBox(gp_Pnt(1, 2, 3), 10.0, 20.0, 30.0).Shape()  # millimetres
    path = step_writer_unit(box, tmp_path / f"box_{file_unit}.stp", file_unit)
    capfd.readouterr()  # the writer prints statistics; not our concern
    text = path.read_text()
    assert marker in text  # the file really is written in that unit
    expected_mm = np.array([1, 2, 3, 11, 22, 33], dtype=float)
    for unit, scale in (("mm", 1.0), ("cm", 0.1), ("m", 1e-3), ("in", 1 / 25.4)):
        doc = read_step(path, unit=unit)
        assert doc.unit == unit
        np.testing.assert_allclose(bbox(doc.parts[0].shape), expected_mm * scale, rtol=1e-9, atol=1e-9)
    # the global cascade unit does not leak into the result
    Interface_Static.SetCVal_s("xstep.cascade.unit", "M")
    np.testing.assert_allclose(bbox(read_step(path).parts[0].shape), expected_mm, rtol=1e-9, atol=1e-9)


# ----------------------------------------------------------------------------------------
# the corpus: counts, names, colours, instances
# ----------------------------------------------------------------------------------------


def test_corpus_counts_small_files():
    for name, solids, faces in [
        ("occt/bug24283_spheres.stp", 2, 2),
        ("occt/bug28366_fuselage.stp", 0, 8),
        ("occt/bm2_ec_t4-A.stp", 0, 13),
        ("asitus/ANC101.stp", 1, 87),
    ]:
        doc = load(CORPUS / name)
        assert sum(p.kind == "solid" for p in doc.parts) == solids, name
        assert faces_of(doc) == faces, name
        assert doc.source == str(CORPUS / name)


def test_instances_are_located_like_occs_plain_reader():
    """as1-oc-214: 18 located solids; their boxes equal those of OCC's plain STEP reader
    (which applies the same placements by its own route), and instances differ."""
    path = CORPUS / "asitus" / "as1-oc-214.stp"
    doc = load(path)
    solids = [p for p in doc.parts if p.kind == "solid"]
    assert len(solids) == 18
    ours = sorted(tuple(np.round(bbox(p.shape), 6)) for p in solids)
    r = STEPControl_Reader()
    from ratess.occ.read import quiet_occt

    with quiet_occt():
        r.ReadFile(str(path))
        r.TransferRoots()
    plain = r.OneShape()
    theirs = []
    exp = TopExp_Explorer(plain, TopAbs_SOLID)
    while exp.More():
        theirs.append(tuple(np.round(bbox(exp.Current()), 6)))
        exp.Next()
    assert ours == sorted(theirs)
    assert len(set(ours)) == 18  # every instance is placed somewhere else
    names = {p.name for p in solids}
    assert {"nut", "bolt", "l-bracket"} <= names
    # instances of one product share the unlocated shape, not the placement
    by_name: dict = {}
    for p in solids:
        by_name.setdefault(p.name, []).append(p)
    nuts = by_name["nut"]
    assert len(nuts) > 1
    assert len({face_key(p.shape) for p in nuts}) == 1
    assert len({tuple(np.round(bbox(p.shape), 6)) for p in nuts}) == len(nuts)


@pytest.mark.slow
def test_motor_assembly_has_35_located_solids():
    doc = load(CORPUS / "occt" / "as1_motor.step")
    solids = [p for p in doc.parts if p.kind == "solid"]
    assert len(solids) == 35
    assert faces_of(doc) == 383
    assert all(p.name for p in solids)


@pytest.mark.parametrize(
    "name, n_faces",
    [
        ("asitus/bolt-colored-faces.stp", 17),
        ("asitus/0084_P10_grabcad-high-koncept_colored.step", 78),
        ("occt/bug24283_spheres.stp", 1),  # two instances of one sphere: one face key
    ],
)
def test_face_colours_come_through(name, n_faces):
    doc = load(CORPUS / name)
    keys = set()
    for p in doc.parts:
        exp = TopExp_Explorer(p.shape, TopAbs_FACE)
        while exp.More():
            keys.add(face_key(exp.Current()))
            exp.Next()
    assert len(keys) == n_faces
    coloured = keys & set(doc.face_colors)
    assert coloured, "no face colour found"
    for k in coloured:
        c = doc.face_colors[k]
        assert len(c) == 3 and all(0.0 <= x <= 1.0 for x in c)
    if name.startswith("asitus/bolt"):
        # every face carries the file's one COLOUR_RGB (0.0627451 in sRGB), as linear RGB
        assert len(coloured) == 17
        from OCP.Quantity import Quantity_Color

        lin = Quantity_Color.Convert_sRGB_To_LinearRGB_s(6.27451017499e-02)
        for k in coloured:
            np.testing.assert_allclose(doc.face_colors[k], (lin, lin, lin), rtol=1e-6)


def test_part_colours_and_names_in_an_assembly():
    doc = load(CORPUS / "asitus" / "as1-oc-214.stp")
    colours = {p.color for p in doc.parts}
    assert None not in colours or len(colours) > 1
    assert len({c for c in colours if c is not None}) >= 2
    for p in doc.parts:
        assert isinstance(p.name, str) and p.name


# ----------------------------------------------------------------------------------------
# in-memory objects
# ----------------------------------------------------------------------------------------


def test_topods_shape_and_path_like():
    box = BRepPrimAPI_MakeBox(1, 2, 3).Shape()
    doc = load(box)
    assert [p.kind for p in doc.parts] == ["solid"] and doc.unit == "mm"
    assert doc.parts[0].name is None and doc.parts[0].color is None
    doc = load(Path(GOOD))
    assert doc.source == str(GOOD)
    doc = load(os.fspath(GOOD).encode())
    assert faces_of(doc) == 6


def test_compound_of_solids_shells_and_loose_faces():
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound, TopoDS

    box = BRepPrimAPI_MakeBox(1, 1, 1).Shape()
    shell = TopExp_Explorer(BRepPrimAPI_MakeBox(2, 2, 2).Shape(), OCP.TopAbs.TopAbs_SHELL).Current()
    faces = [f for f in _faces(BRepPrimAPI_MakeBox(3, 3, 3).Shape())][:2]
    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    for s in [box, shell, *faces]:
        b.Add(comp, s)
    doc = from_object(comp)
    assert sorted(p.kind for p in doc.parts) == ["faces", "shell", "solid"]
    loose = [p for p in doc.parts if p.kind == "faces"][0]
    assert count(loose.shape, TopAbs_FACE) == 2
    del TopoDS


def _faces(shape):
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        yield exp.Current()
        exp.Next()


bd = pytest.importorskip("build123d")


def test_build123d_shapes_labels_colours_and_locations():
    box = bd.Box(10, 20, 30)
    box.label = "mybox"
    box.color = bd.Color(1, 0, 0)
    doc = load(box)
    (p,) = doc.parts
    assert (p.kind, p.name) == ("solid", "mybox")
    np.testing.assert_allclose(p.color, (1.0, 0.0, 0.0), atol=1e-6)
    moved = bd.Pos(100, 0, 0) * bd.Sphere(5)
    np.testing.assert_allclose(bbox(load(moved).parts[0].shape)[[0, 3]], [95, 105], atol=1e-6)


def test_build123d_assembly_keeps_names_colours_and_placements():
    a = bd.Box(1, 1, 1)
    a.label, a.color = "a", bd.Color(0, 1, 0)
    b = bd.Pos(5, 0, 0) * bd.Cylinder(1, 2)
    b.label = "b"
    inner = bd.Compound(children=[a, b], label="inner")
    outer = bd.Compound(children=[bd.Pos(0, 0, 50) * inner], label="outer")
    for obj, dz in ((inner, 0.0), (outer, 50.0)):
        doc = load(obj)
        got = {p.name: p for p in doc.parts}
        assert set(got) == {"a", "b"}
        np.testing.assert_allclose(got["a"].color, (0, 1, 0), atol=1e-6)
        assert got["b"].color is None
        np.testing.assert_allclose(bbox(got["a"].shape), [-0.5, -0.5, -0.5 + dz, 0.5, 0.5, 0.5 + dz], atol=1e-6)
        np.testing.assert_allclose(bbox(got["b"].shape), [4, -1, -1 + dz, 6, 1, 1 + dz], atol=1e-6)
        # the placements agree with build123d's own compound
        whole = np.array([bbox(p.shape) for p in doc.parts])
        ref = bbox(obj.wrapped)
        np.testing.assert_allclose(np.r_[whole[:, :3].min(0), whole[:, 3:].max(0)], ref, atol=1e-6)


def test_build123d_shape_list_of_faces():
    faces = bd.Box(1, 1, 1).faces()
    doc = load(faces)
    assert faces_of(doc) == 6 and all(p.kind == "faces" for p in doc.parts)


# cadquery cannot be installed next to build123d: stand-ins with its attributes


class CqColor:
    def __init__(self, r, g, b, a=1.0):
        self._t = (r, g, b, a)

    def toTuple(self):
        return self._t


class CqLocation:
    def __init__(self, x=0.0, y=0.0, z=0.0, angle_deg=0.0):
        t = gp_Trsf()
        t.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), np.radians(angle_deg))
        s = gp_Trsf()
        s.SetTranslation(gp_Vec(x, y, z))
        self.wrapped = TopLoc_Location(s.Multiplied(t))


class CqShape:
    def __init__(self, shape):
        self.wrapped = shape


class CqWorkplane:
    def __init__(self, objects):
        self.objects = objects

    def vals(self):
        return list(self.objects)

    def val(self):
        return self.objects[0]

    def toOCC(self):
        return self.objects[0].wrapped


class CqAssembly:
    def __init__(self, obj=None, loc=None, name=None, color=None):
        self.obj, self.loc, self.name, self.color = obj, loc or CqLocation(), name, color
        self.children = []

    @property
    def shapes(self):
        if self.obj is None:
            return []
        if isinstance(self.obj, CqWorkplane):
            return self.obj.vals()
        return [self.obj]

    def add(self, child):
        self.children.append(child)
        return self


def test_cadquery_like_shape_workplane_and_assembly():
    box = CqShape(BRepPrimAPI_MakeBox(1, 1, 1).Shape())
    assert [p.kind for p in load(box).parts] == ["solid"]
    wp = CqWorkplane([box, CqShape(BRepPrimAPI_MakeBox(gp_Pnt(5, 0, 0), 1, 1, 1).Shape()), "not geometry"])
    assert len(load(wp).parts) == 2
    cyl = CqShape(BRepPrimAPI_MakeCylinder(1, 2).Shape())
    root = CqAssembly(name="root", loc=CqLocation(0, 0, 10))
    arm = CqAssembly(obj=CqWorkplane([box]), name="arm", loc=CqLocation(100, 0, 0, angle_deg=90), color=CqColor(0.2, 0.4, 0.6))
    pin = CqAssembly(obj=cyl, name="pin", loc=CqLocation(0, 5, 0))
    arm.add(pin)
    root.add(arm)
    doc = load(root)
    got = {p.name: p for p in doc.parts}
    assert set(got) == {"arm", "pin"}
    np.testing.assert_allclose(got["arm"].color, (0.2, 0.4, 0.6))
    assert got["pin"].color == got["arm"].color  # inherited from its parent
    # arm: the unit box rotated 90 degrees about z, then moved to (100, 0, 10)
    np.testing.assert_allclose(bbox(got["arm"].shape), [99, 0, 10, 100, 1, 11], atol=1e-6)
    # pin: inside arm (rotated frame): (0, 5, 0) -> (-5, 0, 0), then + (100, 0, 10)
    np.testing.assert_allclose(bbox(got["pin"].shape), [94, -1, 10, 96, 1, 12], atol=1e-6)


def test_part_and_document_are_plain_dataclasses():
    d = Document(parts=[Part(BRepPrimAPI_MakeBox(1, 1, 1).Shape(), "solid", None, None)], unit="mm", source=None)
    assert d.face_names == {} and d.face_colors == {}


def test_codepage_of_legacy_names(tmp_path):
    """bug31670 stores its Cyrillic product names as raw Windows-1251 bytes: by default
    (not UTF-8, so CP1252) the 17 names stay distinct; with codepage="CP1251" they read
    right.  The global OCCT parameter is restored either way."""
    path = CORPUS / "occt" / "bug31670_russian.stp"
    raw = path.read_bytes()
    with pytest.raises(UnicodeDecodeError):
        raw.decode("utf-8")
    STEPControl_Controller.Init_s()  # registers the parameter, so it has a value to keep
    before = Interface_Static.CVal_s("read.step.codepage")
    default = load(path)
    names = [p.name for p in default.parts]
    assert len(names) == 17 and len(set(names)) > 1
    cyr = load(path, codepage="CP1251")
    assert "Дет1" in {p.name for p in cyr.parts}
    # the CP1251 names are the file's bytes decoded as CP1251
    for name in {p.name for p in cyr.parts}:
        assert name.encode("cp1251") in raw
    assert Interface_Static.CVal_s("read.step.codepage") == before
    with pytest.raises(InvalidInputError, match="codepage"):
        load(GOOD, codepage="no-such-codepage")


def test_non_ascii_path(tmp_path):
    path = tmp_path / "деталь ü.stp"
    path.write_bytes(GOOD.read_bytes())
    doc = load(path)
    assert faces_of(doc) == 6 and doc.source == str(path)


@pytest.mark.parametrize("old, new, what", [
    (b"#12 = CARTESIAN_POINT('',(0.,0.,0.));", b"#12 = CARTESIAN_POINT('',(0.,NaN,0.));", "CartesianPoint"),
    (b"#22 = SPHERICAL_SURFACE('',#23,25.);", b"#22 = SPHERICAL_SURFACE('',#23,25.,3.);", "SphericalSurface"),
])
def test_a_geometry_entity_the_parser_could_not_read_is_named(tmp_path, samples_dir, old, new, what):
    """A number the STEP parser could not read (NaN) or a wrong count of parameters in a
    geometry entity: the reader stops with the entity's number and type, from the
    parser's own (syntactic) check list, before any OCCT algorithm sees the value."""
    data = (samples_dir / "sphere.step").read_bytes()
    assert old in data
    bad = tmp_path / "bad.step"
    bad.write_bytes(data.replace(old, new))
    with pytest.raises(ReadError, match=rf"entity \d+ \(in file order\), a {what}, cannot be read"):
        load(bad)


# ------------------------------------------- the geometry screen of parts placed several times

def _trsf(angle: float, scale: float, shift) -> gp_Trsf:
    r = gp_Trsf()
    r.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0.2, 0.9, -0.4)), angle)
    s = gp_Trsf()
    s.SetScale(gp_Pnt(0, 0, 0), scale)
    t = gp_Trsf()
    t.SetTranslation(gp_Vec(*shift))
    return t * r * s


def _placed_parts(shape, trsfs) -> list:
    return [Part(shape=shape.Moved(TopLoc_Location(t)), kind="solid") for t in trsfs]


_far = st.floats(-1.2e12, 1.2e12, allow_nan=False)


@settings(max_examples=40)
@given(angle=st.floats(-3.2, 3.2, allow_nan=False), scale=st.sampled_from([1.0, -1.0, 0.5, 3.0, 1e6]),
       shift=st.tuples(_far, _far, _far), size=st.sampled_from([1.0, 1e4, 1e9]),
       edge=st.one_of(st.none(), st.tuples(st.integers(0, 2), st.sampled_from([-1.0, 1.0]),
                                           st.floats(0.99, 1.0, allow_nan=False))))
def test_screen_of_placements_passes_only_what_each_placement_passes(angle, scale, shift, size, edge):
    """``_screen_placements`` (one screen per part placed several times, unlocated, with
    a limit its placements cannot exceed) passes a part only where that part's own
    screen passes: placements near and beyond MAX_COORDINATE (``edge``: one translation
    component within 1% below it), scaled and mirrored."""
    from ratess.occ.read import MAX_COORDINATE, _screen_placements, geometry_problem

    if edge is not None:
        axis, sign, frac = edge
        shift = tuple(sign * frac * MAX_COORDINATE if i == axis else c for i, c in enumerate(shift))

    box = BRepPrimAPI_MakeBox(gp_Pnt(-size, -0.5 * size, 0.0), size, 2.0 * size, 0.3 * size).Shape()
    parts = _placed_parts(box, [gp_Trsf(), _trsf(angle, scale, shift), _trsf(-angle, 1.0, (0.0, 5.0, 0.0))])
    own = [geometry_problem(p.shape) for p in parts]
    passed = _screen_placements(parts)
    assert all(own[k] is None for k in passed)
    if all(w is None for w in own) and (abs(scale) * size * 4 + max(map(abs, shift))) < 0.5e12:
        assert passed == {0, 1, 2}  # (far from the limit: the one screen suffices)


def test_screen_of_placements_leaves_a_far_placement_to_its_own_screen():
    """A placement that moves the part beyond MAX_COORDINATE is not passed by the shared
    screen; its own screen names the absurd point (read_step's error for that body)."""
    from ratess.occ.read import MAX_COORDINATE, _screen_placements, geometry_problem

    box = BRepPrimAPI_MakeBox(10.0, 20.0, 30.0).Shape()
    parts = _placed_parts(box, [gp_Trsf(), _trsf(0.3, 1.0, (2.0 * MAX_COORDINATE, 0.0, 0.0)), gp_Trsf()])
    assert _screen_placements(parts) == set()
    assert geometry_problem(parts[0].shape) is None
    assert "absurd" in geometry_problem(parts[1].shape)
    # a translation inside the limit that carries the part across it
    big = BRepPrimAPI_MakeBox(gp_Pnt(-1e9, -1e9, -1e9), 2e9, 2e9, 2e9).Shape()
    for axis in range(3):
        for sign in (-1.0, 1.0):
            shift = [0.0, 0.0, 0.0]
            shift[axis] = sign * (MAX_COORDINATE - 5e8)
            across = _placed_parts(big, [gp_Trsf(), _trsf(0.0, 1.0, shift)])
            assert geometry_problem(across[0].shape) is None and "absurd" in geometry_problem(across[1].shape)
            assert _screen_placements(across) == set()
    # a rotation that turns the corner (1e9, 1e9, 1e9) onto the x axis: sqrt(3) 1e9 there
    turn = gp_Trsf()
    turn.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0.0, 1.0, -1.0)), math.acos(1.0 / math.sqrt(3.0)))
    move = gp_Trsf()
    move.SetTranslation(gp_Vec(MAX_COORDINATE - 1.5e9, 0.0, 0.0))
    across = _placed_parts(big, [gp_Trsf(), move * turn])
    assert "absurd" in geometry_problem(across[1].shape) and _screen_placements(across) == set()
    near = _placed_parts(box, [gp_Trsf(), _trsf(0.3, 1.0, (1e3, 0.0, 0.0))])
    assert _screen_placements(near) == {0, 1}
    single = _placed_parts(box, [gp_Trsf()]) + _placed_parts(BRepPrimAPI_MakeBox(1.0, 1.0, 1.0).Shape(), [gp_Trsf()])
    assert _screen_placements(single) == set()  # (each placed once: their own screens)


@pytest.mark.parametrize("exc_name", ["Standard_Failure", "Standard_ConstructionError", "Standard_OutOfRange",
                                      "Geom_UndefinedValue"])
def test_geometry_screen_reports_every_occ_exception(monkeypatch, exc_name):
    """OCP raises each OCCT exception as a class of its own with no common base but
    ``Exception`` (session 29: ``Standard_OutOfRange`` is not a ``Standard_Failure``), so
    the geometry screen names any of them as the reason the shape cannot be meshed (a
    one-line ReadError from read_step), while an error of ratess's own code still
    propagates."""
    import OCP.Geom
    import OCP.Standard

    from ratess.occ import read as rd

    cls = getattr(OCP.Standard, exc_name, None) or getattr(OCP.Geom, exc_name)
    assert not issubclass(cls, OCP.Standard.Standard_Failure) or exc_name == "Standard_Failure"
    box = BRepPrimAPI_MakeCylinder(2.0, 5.0).Shape()
    assert rd.geometry_problem(box) is None

    def boom(adaptor):
        raise cls("evaluation failed")

    monkeypatch.setattr(rd, "_analytic_radius", boom)
    why = rd.geometry_problem(box)
    assert why == f"OpenCASCADE failed evaluating it ({exc_name}: evaluation failed)"

    def bug(adaptor):
        raise TypeError("a bug of ours")

    monkeypatch.setattr(rd, "_analytic_radius", bug)
    with pytest.raises(TypeError):
        rd.geometry_problem(box)
