"""Read a STEP file (through XCAF) or accept an in-memory shape: a :class:`Document` of
located :class:`Part` s, with names and colours.

This is one of the two modules that talk to OpenCASCADE for meshing (the other is
:mod:`ratess.occ.topology`).

Face names and colours
----------------------
``Document.face_names`` and ``Document.face_colors`` are keyed by :func:`face_key`: the
identity of the face's ``TShape`` alone, independent of its location and orientation.
So every located instance of one part shares its faces' names and colours (XCAF stores
them on the part's definition, not per instance); a face found anywhere in a Part's
shape is looked up with ``face_key(face)``.

Colours are linear RGB in [0, 1] (``Quantity_Color.Values(Quantity_TOC_RGB)``, which
OCCT defines as linear RGB).

Units
-----
The STEP file's own length unit is honoured: the XCAF document's length unit is set to
the requested output unit *before* the transfer, and OCCT's STEP reader scales every
coordinate from the file's unit into it (``STEPCAFControl_Reader`` only falls back to
the global ``xstep.cascade.unit`` when the document has no unit of its own).

Damaged files
-------------
OCCT's reader and algorithms do not fail cleanly on every damaged file: some crash the
process or never return (found by tests/test_fuzz.py).  So before OCCT sees the file,
its text is screened (:func:`ratess.stepfile.check_entity_ids`: entity numbers beyond 2^31-1, numbers
beyond 1e100, an id defined twice differently, reference cycles); after parsing, a
geometry entity with a number the parser could not read (NaN, INF) is refused
(:func:`_check_geometry_entities`); after the transfer, :func:`geometry_problem` refuses
non-finite or absurd points, parameter ranges and degenerate radii (a part placed
several times is screened once, unlocated, against a limit none of its placements can
exceed: :func:`_screen_placements`; else each placement on its own); an OCCT exception
of any class while screening is such a reason too (:func:`is_occ_error`: OCP gives
OCCT's exception classes no common base).  Each raises :class:`ReadError` naming the
file.  Not covered: a reference to a missing entity or
of the wrong type that the transfer dereferences (a segfault inside OCCT; corpus
bug32314 shows such references are often harmless, so they are not refused) — only a
separate process can contain that.
"""
from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from OCP.IFSelect import IFSelect_RetDone
from OCP.Interface import Interface_Static
from OCP.Message import Message
from OCP.Quantity import Quantity_Color, Quantity_ColorRGBA, Quantity_TOC_RGB
from OCP.STEPCAFControl import STEPCAFControl_Reader
from OCP.STEPControl import STEPControl_Controller
from OCP.TCollection import TCollection_AsciiString, TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_Label, TDF_Tool
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import (
    TopAbs_COMPOUND,
    TopAbs_COMPSOLID,
    TopAbs_EDGE,
    TopAbs_FACE,
    TopAbs_SHELL,
    TopAbs_SOLID,
    TopAbs_VERTEX,
)
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Shape
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d, BRepAdaptor_Surface
from OCP.GeomAbs import GeomAbs_CurveType, GeomAbs_SurfaceType
from OCP.XCAFDoc import (
    XCAFDoc_ColorCurv,
    XCAFDoc_ColorGen,
    XCAFDoc_ColorSurf,
    XCAFDoc_ColorTool,
    XCAFDoc_DocumentTool,
    XCAFDoc_ShapeTool,
)
from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as TopTools_IndexedMapOfShape
from OCP.collections import Sequence_TDF_Label

from ..errors import InvalidInputError, ReadError
from ..stepfile import check_entity_ids

#: Supported output length units and their size in metres.
UNITS_IN_METRES: dict[str, float] = {
    "mm": 1e-3,
    "cm": 1e-2,
    "m": 1.0,
    "in": 0.0254,
}

Color = tuple[float, float, float]


@dataclass
class Part:
    """One body to mesh: a solid, a shell, or loose faces.

    ``shape`` is located: its assembly placement is applied as a ``TopLoc_Location``.
    """

    shape: TopoDS_Shape
    kind: str  # "solid" | "shell" | "faces"
    name: str | None = None
    color: Color | None = None


@dataclass
class Document:
    """What :func:`load` returns: the parts to mesh and their metadata.

    ``face_names`` / ``face_colors`` are keyed by :func:`face_key` (see the module
    docstring).
    """

    parts: list[Part]
    unit: str = "mm"
    source: str | None = None
    face_names: dict = field(default_factory=dict)
    face_colors: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- helpers


def face_key(face: TopoDS_Shape) -> int:
    """The key of ``face`` in :attr:`Document.face_names` / :attr:`Document.face_colors`:
    the hash of the face with its location removed (OCCT hashes a shape by its TShape
    and its location, not its orientation), i.e. the identity of its TShape."""
    return hash(face.Located(TopLoc_Location()))


def check_unit(unit: str) -> float:
    """Validate a length unit name; return its size in metres."""
    if not isinstance(unit, str) or unit not in UNITS_IN_METRES:
        raise InvalidInputError(
            f"unknown length unit {unit!r}; expected one of {sorted(UNITS_IN_METRES)}"
        )
    return UNITS_IN_METRES[unit]


@contextlib.contextmanager
def quiet_occt():
    """Silence OCCT while reading: detach the default messenger's printers (restored on
    exit) and point file descriptor 1 at /dev/null so that any direct ``std::cout``
    output cannot reach the caller's stdout either."""
    messenger = Message.DefaultMessenger_s()
    printers = messenger.Printers()
    saved = [printers.Value(i) for i in range(1, printers.Length() + 1)]
    for p in saved:
        messenger.RemovePrinter(p)
    saved_fd = None
    try:
        try:
            sys.stdout.flush()
        except (AttributeError, ValueError, OSError):
            pass
        try:
            saved_fd = os.dup(1)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.close(devnull)
        except OSError:
            saved_fd = None
        yield
    finally:
        if saved_fd is not None:
            os.dup2(saved_fd, 1)
            os.close(saved_fd)
        for p in saved:
            messenger.AddPrinter(p)


def _color_tuple(col: Quantity_Color) -> Color:
    r, g, b = col.Values(Quantity_TOC_RGB)
    return (float(r), float(g), float(b))


def _label_color(label: TDF_Label) -> Color | None:
    """The colour XCAF attaches to ``label`` (surface colour first, then generic)."""
    col = Quantity_ColorRGBA()
    for kind in (XCAFDoc_ColorSurf, XCAFDoc_ColorGen, XCAFDoc_ColorCurv):
        if XCAFDoc_ColorTool.GetColor_s(label, kind, col):
            return _color_tuple(col.GetRGB())
    return None


def _label_name(label: TDF_Label) -> str | None:
    # FindAttribute crashes in these bindings when the attribute is absent: ask first
    if label.IsNull() or not label.IsAttribute(TDataStd_Name.GetID_s()):
        return None
    attr = TDataStd_Name()
    if label.FindAttribute(TDataStd_Name.GetID_s(), attr):
        text = _ext_to_str(attr.Get())
        text = text.strip()
        return text or None
    return None


def _ext_to_str(ext: TCollection_ExtendedString) -> str:
    """A Python str from an OCCT extended (UTF-16) string, keeping non-ASCII text."""
    try:
        out = ext.ToExtString()
        if isinstance(out, str):
            return out
    except Exception:  # pragma: no cover - binding differences
        pass
    return str(ext)


# --------------------------------------------------------------------------- STEP

_HEADER_RE = re.compile(rb"^(?:\s+|/\*.*?\*/)*ISO-10303-21\s*;", re.DOTALL)


def _check_step_file(path: Path) -> bool:
    """Check the file exists, is a regular file, starts like a STEP Part 21 file and
    ends with its trailer; raise :class:`ReadError` naming the file otherwise.  Returns
    True when the file starts with a UTF-8 byte-order mark (which OCCT cannot parse)."""
    if not path.exists():
        raise ReadError(f"{path}: no such file")
    if path.is_dir():
        raise ReadError(f"{path}: is a directory, not a STEP file")
    if not path.is_file():
        raise ReadError(f"{path}: not a regular file")
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(65536)
            fh.seek(max(0, size - 4096))
            tail = fh.read()
    except OSError as exc:
        raise ReadError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    if size == 0 or not head.strip():
        raise ReadError(f"{path}: empty file")
    bom = head.startswith(b"\xef\xbb\xbf")
    if bom:
        head = head[3:]
    if not _HEADER_RE.match(head):
        raise ReadError(f"{path}: not a STEP file (no ISO-10303-21 header)")
    if b"END-ISO-10303-21" not in tail.rstrip(b" \t\r\n\x00\x1a"):
        raise ReadError(f"{path}: truncated STEP file (no END-ISO-10303-21 trailer)")
    return bom


def read_step(path, unit: str = "mm", *, codepage: str | None = None) -> Document:
    """Read a STEP file with the XCAF reader: located parts with product names and
    colours, face-level names/colours keyed by :func:`face_key`, lengths in ``unit``.

    ``codepage``: how OCCT decodes raw non-ASCII bytes in names (its
    ``read.step.codepage``: "UTF8", "CP1251", "CP1252", ...).  By default "UTF8" when the
    file is valid UTF-8, else "CP1252" (a guess that keeps distinct names distinct; a
    Cyrillic file written in Windows-1251 needs ``codepage="CP1251"``).

    Raises :class:`ReadError` (naming the file) for a missing file, a directory, a file
    that is not STEP, an empty or truncated file, a file with no shapes, or shapes
    without any face (wireframe only)."""
    unit_m = check_unit(unit)
    try:
        path = Path(os.fspath(path))
    except TypeError as exc:
        raise InvalidInputError(f"not a path: {type(path).__name__}") from exc
    has_bom = _check_step_file(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ReadError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    check_entity_ids(path, data)
    if codepage is None:
        try:
            data.decode("utf-8")
            codepage = "UTF8"
        except UnicodeDecodeError:
            codepage = "CP1252"
    elif not isinstance(codepage, str):
        raise InvalidInputError(f"codepage must be a string, not {type(codepage).__name__}")
    with contextlib.ExitStack() as stack:
        read_path = path
        if has_bom:  # OCCT's parser chokes on a byte-order mark: read a copy without it
            tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="ratess-"))
            read_path = Path(tmp) / path.name
            read_path.write_bytes(data[3:])
        stack.enter_context(_static_cval("read.step.codepage", codepage))
        doc = _transfer(path, read_path, unit_m)
    parts, face_names, face_colors = _walk_xcaf(doc)
    empty = [p for p in parts if not _has_face(p.shape)]
    parts = [p for p in parts if _has_face(p.shape)]  # a shell or solid without faces: no surface to mesh
    if not parts:
        if empty or _has_any_shape(doc):
            raise ReadError(
                f"{path}: the file has shapes but no faces (wireframe only?); "
                "nothing to mesh"
            )
        raise ReadError(f"{path}: no shapes in the STEP file")
    screened = _screen_placements(parts)
    for k, part in enumerate(parts):
        if k in screened:
            continue
        why = geometry_problem(part.shape)
        if why is not None:
            raise ReadError(f"{path}: unusable geometry in body {k}: {why}")
    return Document(
        parts=parts,
        unit=unit,
        source=str(path),
        face_names=face_names,
        face_colors=face_colors,
    )


@contextlib.contextmanager
def _static_cval(name: str, value: str):
    """Set an OCCT ``Interface_Static`` parameter for the duration of a read (global state:
    restored on exit)."""
    STEPControl_Controller.Init_s()  # registers the STEP parameters
    old = Interface_Static.CVal_s(name)
    if not Interface_Static.SetCVal_s(name, value):
        raise InvalidInputError(f"OCCT does not accept {name} = {value!r}")
    try:
        yield
    finally:
        Interface_Static.SetCVal_s(name, old)


def _transfer(path: Path, read_path: Path, unit_m: float) -> TDocStd_Document:
    """Read ``read_path`` into a new XCAF document whose length unit is ``unit_m`` metres
    (errors name ``path``, the user's file)."""
    doc = TDocStd_Document(TCollection_ExtendedString("XCAF"))
    # Output unit, in metres; the reader converts the file's own unit into it.
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, unit_m)
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    reader.SetColorMode(True)
    reader.SetLayerMode(False)
    # nothing of a file's PMI, validation properties, materials, saved views or user
    # metadata is read (the mesh carries none of it): their transfer cost up to a fifth
    # of the read on files with PMI (nist_ftc_08 0.298 -> 0.240 s), and the parts, names
    # and colours come out the same on every corpus file and sample (session 13)
    for off in (reader.SetGDTMode, reader.SetPropsMode, reader.SetMatMode, reader.SetViewMode, reader.SetMetaMode):
        off(False)
    try:
        with quiet_occt():
            status = reader.ReadFile(str(read_path))
            if status != IFSelect_RetDone:
                raise ReadError(f"{path}: the STEP reader failed ({status.name})")
            _check_geometry_entities(reader, path)
            if reader.NbRootsForTransfer() == 0:
                raise ReadError(f"{path}: no shapes in the STEP file")
            if not reader.Transfer(doc):
                raise ReadError(f"{path}: the STEP transfer failed")
    except ReadError:
        raise
    except Exception as exc:  # Standard_Failure and friends
        raise ReadError(f"{path}: OpenCASCADE failed reading it: {exc}") from exc
    return doc


#: Coordinates beyond this magnitude (in the output unit) are taken as damage, not geometry:
#: 1e12 mm is a million kilometres, and OCCT's algorithms (NurbsConvert among them) were
#: seen to spin for minutes on points near 1e308 or NaN.
MAX_COORDINATE = 1e12


#: The smallest radius of a circle, ellipse, cylinder, sphere or torus tube accepted: OCCT's
#: confusion distance (``Precision::Confusion()``, 1e-7 in the output unit).  Below it the
#: surface is degenerate; NurbsConvert was seen to spin forever on a torus of minor
#: radius 0 or 1e-308.
MIN_RADIUS = 1e-7


def _analytic_radius(adaptor) -> float | None:
    """The smallest radius that must be positive of an analytic curve or surface adaptor
    (the tube of a torus, both radii of an ellipse); None for other types.  A cone's
    reference radius may be 0 (the apex), so cones are not checked."""
    kind = adaptor.GetType()
    get = _RADIUS.get((type(kind), kind))  # (pybind11 enums of both types compare by value)
    return None if get is None else get(adaptor)


def _ellipse_radius(adaptor) -> float:
    e = adaptor.Ellipse()
    return min(e.MajorRadius(), e.MinorRadius())


#: the radius that must be positive, per curve/surface type (see _analytic_radius)
_RADIUS = {
    (k := GeomAbs_SurfaceType, k.GeomAbs_Cylinder): lambda a: a.Cylinder().Radius(),
    (k, k.GeomAbs_Sphere): lambda a: a.Sphere().Radius(),
    (k, k.GeomAbs_Torus): lambda a: a.Torus().MinorRadius(),
    (c := GeomAbs_CurveType, c.GeomAbs_Circle): lambda a: a.Circle().Radius(),
    (c, c.GeomAbs_Ellipse): _ellipse_radius,
}
del k, c


def _has_face(shape: TopoDS_Shape) -> bool:
    return TopExp_Explorer(shape, TopAbs_FACE).More()


def _bad_point(p, limit: float = MAX_COORDINATE) -> bool:
    x, y, z = p.Coord()
    return not (abs(x) <= limit and abs(y) <= limit and abs(z) <= limit)  # NaN too


def _unique(shape: TopoDS_Shape, kind, cast) -> list:
    """The sub-shapes of ``kind`` of ``shape``, each once (``TopExp::MapShapes``: same
    TShape and location), cast with ``cast``."""
    m = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, kind, m)
    return [cast(m.FindKey(i)) for i in range(1, m.Extent() + 1)]


def _placement_bounds(shape: TopoDS_Shape) -> tuple[float, float]:
    """``(scale, shift)`` of the location of ``shape``: ``|x -> s R x + t|`` with ``R``
    orthogonal moves no coordinate of a point ``p`` beyond ``scale * sqrt(3) * max|p_i| +
    shift`` (``scale = |s|``, ``shift = max|t_i|``)."""
    tr = shape.Location().Transformation()
    return abs(tr.ScaleFactor()), max(abs(c) for c in tr.TranslationPart().Coord())


def _screen_placements(parts) -> set[int]:
    """The positions of the parts of ``parts`` that :func:`geometry_problem` passes,
    found by screening each part placed several times once, unlocated: a placement
    ``s R x + t`` (``R`` orthogonal) keeps a finite point finite and moves no coordinate
    beyond ``|s| sqrt(3) max|p_i| + max|t_i|``, and leaves parameter ranges, radii,
    tolerances and pcurves as they are, so the prototype's screen with the limit
    ``(MAX_COORDINATE - max|t_i|) / (|s| sqrt 3)`` (less a 1e-6 margin for the rounding
    of ``R``), over every placement, passes each placement's screen.  A prototype that
    fails it is left to the screen of each part (which then names the first one that
    fails, as before); so are parts placed once."""
    groups: dict[int, list[int]] = {}
    for k, part in enumerate(parts):
        groups.setdefault(face_key(part.shape), []).append(k)
    out: set[int] = set()
    for ks in groups.values():
        if len(ks) < 2:
            continue
        limit = math.inf
        for k in ks:
            scale, shift = _placement_bounds(parts[k].shape)
            if not (scale > 0.0 and math.isfinite(scale) and shift < MAX_COORDINATE):  # (NaN too)
                limit = 0.0
                break
            limit = min(limit, (MAX_COORDINATE - shift) / (scale * math.sqrt(3.0)) * (1.0 - 1e-6))
        if not limit > 0.0:
            continue
        if geometry_problem(parts[ks[0]].shape.Located(TopLoc_Location()), limit) is None:
            out.update(ks)
    return out


def geometry_problem(shape: TopoDS_Shape, limit: float = MAX_COORDINATE) -> str | None:
    """Why ``shape`` cannot be meshed as geometry, or None: a vertex, an edge curve
    (ends and middle) or a face surface (corners and centre of its parameter range) at
    a non-finite point or beyond ``limit`` (:data:`MAX_COORDINATE`), a non-finite or
    unbounded parameter range, a non-finite tolerance.  A cheap screen run before any
    OCCT algorithm sees the shape: those hang or crash on such input."""
    _bad = _bad_point if limit == MAX_COORDINATE else (lambda p: _bad_point(p, limit))
    try:
        # each vertex and edge once (an explorer visits a vertex once per edge end)
        for v in _unique(shape, TopAbs_VERTEX, TopoDS.Vertex):
            if _bad(BRep_Tool.Pnt_s(v)) or not math.isfinite(BRep_Tool.Tolerance_s(v)):
                return "a vertex has a non-finite or absurd position or tolerance"
        for e in _unique(shape, TopAbs_EDGE, TopoDS.Edge):
            if not math.isfinite(BRep_Tool.Tolerance_s(e)):
                return "an edge has a non-finite tolerance"
            if BRep_Tool.Degenerated_s(e) or not BRep_Tool.IsGeometric_s(e):
                continue
            if BRep_Tool.Curve_s(e, 0.0, 0.0) is None:
                continue  # an edge with pcurves only: checked with its faces below
            c = BRepAdaptor_Curve(e)
            t0, t1 = c.FirstParameter(), c.LastParameter()
            if not (abs(t0) < 1e100 and abs(t1) < 1e100):
                return f"an edge has an unbounded or non-finite parameter range [{t0!r}, {t1!r}]"
            radius = _analytic_radius(c)
            if radius is not None and not radius >= MIN_RADIUS:
                return f"a {c.GetType().name[8:].lower()} edge has a degenerate radius {radius!r}"
            value = c.Value
            if _bad(value(t0)) or _bad(value(0.5 * (t0 + t1))) or _bad(value(t1)):
                return "an edge curve reaches a non-finite or absurd point"
        exp = TopExp_Explorer(shape, TopAbs_FACE)
        while exp.More():
            f = TopoDS.Face(exp.Current())
            exp.Next()
            if not math.isfinite(BRep_Tool.Tolerance_s(f)):
                return "a face has a non-finite tolerance"
            if BRep_Tool.Surface_s(f) is None:
                continue  # no surface (corpus nist_ftc_08): the extraction reports it; evaluating would crash
            s = BRepAdaptor_Surface(f, True)
            u0, u1 = s.FirstUParameter(), s.LastUParameter()
            v0, v1 = s.FirstVParameter(), s.LastVParameter()
            if not all(abs(x) < 1e100 for x in (u0, u1, v0, v1)):
                return "a face has an unbounded or non-finite parameter range (no boundary?)"
            radius = _analytic_radius(s)
            if radius is not None and not radius >= MIN_RADIUS:
                return f"a {s.GetType().name[8:].lower()} face has a degenerate radius {radius!r}"
            um, vm = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
            value = s.Value
            if (_bad(value(u0, v0)) or _bad(value(u1, v0)) or _bad(value(u0, v1))
                    or _bad(value(u1, v1)) or _bad(value(um, vm))):
                return "a face surface reaches a non-finite or absurd point"
            ee = TopExp_Explorer(f, TopAbs_EDGE)
            while ee.More():
                e = TopoDS.Edge(ee.Current())
                ee.Next()
                if not BRep_Tool.IsGeometric_s(e) and not BRep_Tool.Degenerated_s(e):
                    continue
                if BRep_Tool.CurveOnSurface_s(e, f, 0.0, 0.0) is None:
                    continue  # no pcurve: the extraction reports that itself
                pc = BRepAdaptor_Curve2d(e, f)
                t0, t1 = pc.FirstParameter(), pc.LastParameter()
                if not (abs(t0) < 1e100 and abs(t1) < 1e100):
                    return "an edge's curve on a face has an unbounded or non-finite parameter range"
                value = pc.Value
                for t in (t0, 0.5 * (t0 + t1), t1):
                    x, y = value(t).Coord()
                    if not (abs(x) < 1e100 and abs(y) < 1e100):
                        return "an edge's curve on a face reaches a non-finite or absurd (u, v)"
    except Exception as exc:  # while evaluating damaged geometry
        if not is_occ_error(exc):
            raise
        return f"OpenCASCADE failed evaluating it ({type(exc).__name__}: {exc})"
    return None


def is_occ_error(exc: BaseException) -> bool:
    """Whether ``exc`` is one of OpenCASCADE's exceptions as OCP raises them.  Each
    OCCT exception class is a Python exception class of its own, with no common base
    but ``Exception`` (``Standard_ConstructionError`` and ``Geom_UndefinedValue`` do not
    derive from ``Standard_Failure``), all defined in OCP's modules; so an
    ``except Standard_Failure`` catches that one class only (session 29)."""
    return type(exc).__module__.split(".", 1)[0] == "OCP"


#: Failures OCCT's STEP parser records on an entity while leaving the field it could not
#: read uninitialised (a NaN or INF where a real belongs leaves arbitrary memory, seen as a
#: torus radius of 4.7e-310 on which NurbsConvert then spun forever).
_UNREAD_FIELD_RE = re.compile(r"not an? (Real|Integer)|Count of Parameters is not")


def _check_geometry_entities(reader: STEPCAFControl_Reader, path: Path) -> None:
    """Raise :class:`ReadError` if a geometry entity (``StepGeom_*``) of the file has a
    number the parser could not read, or the wrong count of parameters: its value would
    be arbitrary.  Other failures (names that are not strings, unresolved references in
    product structure...) are left to OCCT, which tolerates them."""
    # the parser's own reports (the syntactic list) hold these failures; the complete
    # list also computes every entity's semantic check: twice the time (nist_ctc_04
    # 30 ms against 14 ms) for the same geometry-entity failures (session 19)
    checks = reader.Reader().WS().ModelCheckList(False)
    checks.Start()
    while checks.More():
        chk = checks.Value()
        ent = chk.Entity()
        if ent is not None and chk.HasFailed():
            kind = ent.DynamicType().Name()
            if kind.startswith("StepGeom_"):
                for i in range(1, chk.NbFails() + 1):
                    raw = chk.CFail(i, False)
                    if _UNREAD_FIELD_RE.search(str(raw)):
                        text = str(chk.CFail(i, True)).strip()
                        hint = " (NaN, INF or a damaged number?)" if "not a" in str(raw) else ""
                        raise ReadError(f"{path}: entity {checks.Number()} (in file order), a {kind[9:]}, "
                                        f"cannot be read: {text}{hint}")
        checks.Next()


def _has_any_shape(doc: TDocStd_Document) -> bool:
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    labels = Sequence_TDF_Label()
    tool.GetFreeShapes(labels)
    for i in range(1, len(labels) + 1):
        if not XCAFDoc_ShapeTool.GetShape_s(labels.Value(i)).IsNull():
            return True
    return False


def _walk_xcaf(doc: TDocStd_Document):
    """Walk the XCAF assembly tree: free shapes, components (with their locations) and
    references, down to simple shapes, which are split into parts."""
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    parts: list[Part] = []
    face_names: dict = {}
    face_colors: dict = {}
    # sub-shape metadata of each simple shape, by the definition label's entry
    seen_defs: dict[str, dict] = {}

    def sub_info(ref: TDF_Label) -> dict:
        """Names/colours XCAF stores on the sub-shape labels of a definition, keyed by
        face_key of the sub-shape (its TShape identity)."""
        entry = _entry(ref)
        if entry in seen_defs:
            return seen_defs[entry]
        info: dict = {}
        stack = [ref]
        keep = []  # labels from Sequence.Value() refer into their sequence: keep it alive
        # (len(), not Length(): OCP dispatches a sequence's Length() through the overloads
        # of every sequence type it binds, 0.14 ms a call for labels; len() is direct)
        while stack:
            lab = stack.pop()
            subs = Sequence_TDF_Label()
            keep.append(subs)
            XCAFDoc_ShapeTool.GetSubShapes_s(lab, subs)
            for i in range(1, len(subs) + 1):
                sl = subs.Value(i)
                shp = XCAFDoc_ShapeTool.GetShape_s(sl)
                if shp.IsNull():
                    continue
                name, color = _label_name(sl), _label_color(sl)
                if shp.ShapeType() == TopAbs_FACE:
                    key = face_key(shp)
                    if name is not None:
                        face_names[key] = name
                    if color is not None:
                        face_colors[key] = color
                else:
                    info[face_key(shp)] = (name, color)
                    # colours on a sub-shape (say one solid of a compound) apply to
                    # its faces unless a face has its own
                    if color is not None:
                        exp = TopExp_Explorer(shp, TopAbs_FACE)
                        while exp.More():
                            face_colors.setdefault(face_key(exp.Current()), color)
                            exp.Next()
                stack.append(sl)
        seen_defs[entry] = info
        return info

    def visit(label: TDF_Label, loc: TopLoc_Location, name, color, depth: int):
        if depth > 64:
            return  # a cyclic or absurdly deep assembly: stop (nothing sensible below)
        ref = label
        if XCAFDoc_ShapeTool.IsReference_s(label):
            ref = TDF_Label()
            XCAFDoc_ShapeTool.GetReferredShape_s(label, ref)
            loc = loc.Multiplied(XCAFDoc_ShapeTool.GetLocation_s(label))
        ref_name = _label_name(ref)
        ref_color = _label_color(ref)
        inst_color = _label_color(label) if ref is not label else None
        # the nearest colour wins: the instance, then the definition, then the parent
        color = inst_color or ref_color or color
        name = ref_name or (_label_name(label) if ref is not label else None) or name
        if XCAFDoc_ShapeTool.IsAssembly_s(ref):
            comps = Sequence_TDF_Label()
            XCAFDoc_ShapeTool.GetComponents_s(ref, comps, False)
            for i in range(1, len(comps) + 1):
                visit(comps.Value(i), loc, name, color, depth + 1)
            return
        shape = XCAFDoc_ShapeTool.GetShape_s(ref)
        if shape.IsNull():
            return
        info = sub_info(ref)
        if not loc.IsIdentity():
            shape = shape.Moved(loc)
        parts.extend(split_parts(shape, name, color, info))

    labels = Sequence_TDF_Label()
    tool.GetFreeShapes(labels)
    for i in range(1, len(labels) + 1):
        visit(labels.Value(i), TopLoc_Location(), None, None, 0)
    return parts, face_names, face_colors


def _entry(label: TDF_Label) -> str:
    s = TCollection_AsciiString()
    TDF_Tool.Entry_s(label, s)
    return s.ToCString()


def split_parts(shape: TopoDS_Shape, name, color, info: dict | None = None) -> list[Part]:
    """Split a (located) shape into parts: each solid, each shell outside a solid, and
    the loose faces (outside any shell) together as one ``"faces"`` part.  ``info``
    maps :func:`face_key` of sub-shapes to (name, colour) overriding the defaults."""
    info = info or {}

    def meta(s):
        sub_name, sub_color = info.get(face_key(s), (None, None))
        return sub_name or name, sub_color or color

    parts: list[Part] = []
    st = shape.ShapeType()
    if st == TopAbs_SOLID:
        return [Part(shape, "solid", *meta(shape))]
    if st == TopAbs_SHELL:
        return [Part(shape, "shell", *meta(shape))]
    if st == TopAbs_FACE:
        return [Part(shape, "faces", *meta(shape))]
    if st not in (TopAbs_COMPOUND, TopAbs_COMPSOLID):
        return []  # wires, edges, vertices: nothing to mesh
    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    while exp.More():
        s = exp.Current()
        parts.append(Part(s, "solid", *meta(s)))
        exp.Next()
    exp = TopExp_Explorer(shape, TopAbs_SHELL, TopAbs_SOLID)
    while exp.More():
        s = exp.Current()
        parts.append(Part(s, "shell", *meta(s)))
        exp.Next()
    loose = []
    exp = TopExp_Explorer(shape, TopAbs_FACE, TopAbs_SHELL)
    while exp.More():
        loose.append(exp.Current())
        exp.Next()
    if loose:
        comp = TopoDS_Compound()
        builder = BRep_Builder()
        builder.MakeCompound(comp)
        for f in loose:
            builder.Add(comp, f)
        parts.append(Part(comp, "faces", name, color))
    return parts


# --------------------------------------------------------------------------- objects


def _is_occ_shape(obj) -> bool:
    return isinstance(obj, TopoDS_Shape)


def _unwrap(obj):
    """The TopoDS_Shape of a cadquery/build123d Shape (``.wrapped``), else None."""
    w = getattr(obj, "wrapped", None)
    if isinstance(w, TopoDS_Shape):
        return w
    return None


def _color_of(obj) -> Color | None:
    """A linear-RGB triple from a build123d/cadquery colour attribute, if it has one."""
    c = getattr(obj, "color", None)
    if c is None:
        return None
    # build123d Color / cadquery Color wrap a Quantity_ColorRGBA in .wrapped
    w = getattr(c, "wrapped", c)
    try:
        if isinstance(w, Quantity_ColorRGBA):
            return _color_tuple(w.GetRGB())
        if isinstance(w, Quantity_Color):
            return _color_tuple(w)
    except Exception:
        return None
    # cadquery's Color has toTuple() -> (r, g, b, a)
    to_tuple = getattr(c, "toTuple", None)
    if callable(to_tuple):
        try:
            vals = tuple(float(x) for x in to_tuple())
            if len(vals) >= 3:
                return vals[:3]
        except Exception:
            return None
    if isinstance(c, (tuple, list)) and len(c) in (3, 4):
        try:
            return tuple(float(x) for x in c[:3])
        except (TypeError, ValueError):
            return None
    return None


def _name_of(obj) -> str | None:
    for attr in ("label", "name"):
        v = getattr(obj, attr, None)
        if isinstance(v, str) and v.strip():
            return v.strip()
    return None


def _location_of(loc) -> TopLoc_Location | None:
    """A TopLoc_Location from a cadquery/build123d Location (``.wrapped``) or itself."""
    if loc is None:
        return None
    if isinstance(loc, TopLoc_Location):
        return loc
    w = getattr(loc, "wrapped", None)
    if isinstance(w, TopLoc_Location):
        return w
    return None


def _collect(obj, name, color, loc: TopLoc_Location, out: list[Part], depth: int) -> bool:
    """Append the parts of ``obj``; False if ``obj`` is of an unknown kind."""
    if depth > 64:
        return True
    if _is_occ_shape(obj):
        if obj.IsNull():
            return True
        shape = obj.Moved(loc) if not loc.IsIdentity() else obj
        out.extend(split_parts(shape, name, color))
        return True

    # a cadquery Assembly: .traverse() yields (name, assy) with .loc and .color; its
    # own shapes are in .obj/.shapes. We walk .children to compose locations ourselves.
    if hasattr(obj, "children") and hasattr(obj, "loc") and (
        hasattr(obj, "obj") or hasattr(obj, "shapes")
    ) and not hasattr(obj, "wrapped"):
        a_loc = _location_of(getattr(obj, "loc", None))
        loc2 = loc.Multiplied(a_loc) if a_loc is not None else loc
        a_name = _name_of(obj) or name
        a_color = _color_of(obj) or color
        shapes = []
        if getattr(obj, "shapes", None):
            shapes = list(obj.shapes)
        elif getattr(obj, "obj", None) is not None:
            shapes = [obj.obj]
        for s in shapes:
            if not _collect(s, a_name, a_color, loc2, out, depth + 1):
                return False
        for ch in obj.children:
            if not _collect(ch, a_name, a_color, loc2, out, depth + 1):
                return False
        return True

    shape = _unwrap(obj)
    if shape is not None:
        o_name = _name_of(obj) or name
        o_color = _color_of(obj) or color
        if shape.IsNull():
            return True
        children = getattr(obj, "children", None) or ()
        if children and all(_unwrap(c) is not None for c in children):
            # a build123d assembly: each child's ``wrapped`` is placed relative to its
            # parent, whose own placement is the location of the parent's ``wrapped``
            # (build123d's ``global_location`` composes the same way).
            loc2 = loc.Multiplied(shape.Location())
            for ch in children:
                if not _collect(ch, o_name, o_color, loc2, out, depth + 1):
                    return False
            return True
        s = shape.Moved(loc) if not loc.IsIdentity() else shape
        out.extend(split_parts(s, o_name, o_color))
        return True

    # a cadquery Workplane: .vals() gives the objects on the stack
    vals = getattr(obj, "vals", None)
    if callable(vals) and hasattr(obj, "toOCC"):
        items = list(vals())
        if not items:
            return True
        for it in items:
            if _unwrap(it) is None and not _is_occ_shape(it):
                continue  # vectors, locations... on the stack: not geometry
            if not _collect(it, name, color, loc, out, depth + 1):
                return False
        return True

    # a plain list/tuple of shapes
    if isinstance(obj, (list, tuple)):
        for it in obj:
            if not _collect(it, name, color, loc, out, depth + 1):
                return False
        return True
    return False


def from_object(obj, unit: str = "mm") -> Document:
    """Accept an in-memory shape: an OCP ``TopoDS_Shape``; a cadquery ``Shape``,
    ``Workplane`` or ``Assembly``; a build123d ``Shape``/``Compound``/``Part``/``Solid``;
    or a list of those. Recognized by duck typing (``.wrapped``, ``.vals()``/``.toOCC()``,
    ``.children``/``.loc``), never by importing cadquery or build123d.

    The object's coordinates are taken to be in ``unit`` already (in-memory shapes carry
    no unit). Raises :class:`InvalidInputError` for anything else, or an object with no
    faces."""
    check_unit(unit)
    parts: list[Part] = []
    if not _collect(obj, None, None, TopLoc_Location(), parts, 0):
        raise InvalidInputError(
            f"cannot mesh an object of type {type(obj).__module__}.{type(obj).__qualname__}: "
            "expected a TopoDS_Shape, a cadquery Shape/Workplane/Assembly or a build123d "
            "Shape"
        )
    if not parts:
        raise InvalidInputError(
            f"the {type(obj).__qualname__} object has no faces: nothing to mesh"
        )
    return Document(
        parts=parts,
        unit=unit,
        source=f"<{type(obj).__qualname__} object>",
        face_names={},
        face_colors={},
    )


def load(source, unit: str = "mm", *, codepage: str | None = None) -> Document:
    """Read ``source``: a path (``str``, ``bytes`` or ``os.PathLike``) to a STEP file
    (``codepage`` as in :func:`read_step`), or an in-memory object (see
    :func:`from_object`)."""
    if isinstance(source, (str, os.PathLike)):
        return read_step(source, unit=unit, codepage=codepage)
    if isinstance(source, bytes):
        return read_step(os.fsdecode(source), unit=unit, codepage=codepage)
    return from_object(source, unit=unit)
