"""ratess.export: every format round-trips through trimesh (and, where useful, through a
small independent reader here), the fast writers match naive per-triangle references
byte for byte, output is deterministic, writes are atomic, and bad requests are refused."""
from __future__ import annotations

import io
import math
import os
import re
import struct
import unicodedata
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from ratess import export
from ratess.errors import InvalidInputError
from ratess.export import (
    FORMATS,
    atomic_write_bytes,
    atomic_write_text,
    encode_mesh,
    facet_normals,
    sanitize_name,
    unique_names,
    write_mesh,
)

# --------------------------------------------------------------------------- data


def octahedron():
    """A closed octahedron with awkward coordinates (not exact in float32), outward
    counter-clockwise triangles and unit vertex normals."""
    s = 1.0 / 3.0
    v = np.array(
        [[1 + s, 0.1, 0], [-1, 0.1, 0], [0, 1.1 + s, 0], [0, -0.9, 0], [0, 0.1, 1e-3 + 1], [0, 0.1, -1 - s]],
        dtype=np.float64,
    )
    t = np.array(
        [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]],
        dtype=np.int64,
    )
    c = v.mean(axis=0)
    n = (v - c) / np.linalg.norm(v - c, axis=1)[:, None]
    return v, t, n


def naive_facet_normals(v, t):
    """Per triangle, in plain Python floats (the same operations in the same order as
    the vectorized version, so the results agree to the last bit)."""
    out = []
    for a, b, c in t:
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = v[a].tolist(), v[b].tolist(), v[c].tolist()
        ux, uy, uz, wx, wy, wz = bx - ax, by - ay, bz - az, cx - ax, cy - ay, cz - az
        cr = (uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx)
        length = math.sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2])
        out.append([x / length for x in cr] if length > 0 else [0.0, 0.0, 0.0])
    return np.array(out, dtype=np.float64).reshape(-1, 3)


meshes = st.integers(3, 12).flatmap(
    lambda nv: st.tuples(
        st.lists(
            st.tuples(*[st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, width=64)] * 3),
            min_size=nv,
            max_size=nv,
        ),
        st.lists(st.tuples(*[st.integers(0, nv - 1)] * 3), min_size=1, max_size=20),
    )
).map(lambda vt: (np.array(vt[0], dtype=np.float64), np.array(vt[1], dtype=np.int64)))


# --------------------------------------------------------------------------- naive writers


def naive_stl_binary(v, t):
    out = [b"ratess binary STL".ljust(80, b" "), struct.pack("<I", len(t))]
    for tri, nrm in zip(t, naive_facet_normals(v, t)):
        out.append(struct.pack("<3f", *nrm))
        for k in tri:
            out.append(struct.pack("<3f", *v[k]))
        out.append(struct.pack("<H", 0))
    return b"".join(out)


def naive_stl_ascii(v, t):
    lines = ["solid ratess"]
    for tri, nrm in zip(t, naive_facet_normals(v, t)):
        lines.append("facet normal " + " ".join(f"{x:.16e}" for x in nrm))
        lines.append(" outer loop")
        for k in tri:
            lines.append("  vertex " + " ".join(f"{x:.16e}" for x in v[k]))
        lines += [" endloop", "endfacet"]
    lines.append("endsolid ratess")
    return ("\n".join(lines) + "\n").encode()


def naive_obj(v, t, n=None, names=None, owner=None):
    lines = ["# ratess OBJ"]
    lines += [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in v]
    if n is not None:
        lines += [f"vn {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in n]
    current = None
    for i, (a, b, c) in enumerate(t + 1):
        if names is not None and names[owner[i]] != current:
            current = names[owner[i]]
            lines.append(f"g {current}")
        if n is None:
            lines.append(f"f {a} {b} {c}")
        else:
            lines.append(f"f {a}//{a} {b}//{b} {c}//{c}")
    return ("\n".join(lines) + "\n").encode("utf-8")


def naive_ply_binary(v, t, n=None):
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if n is not None else [])
    header = ["ply", "format binary_little_endian 1.0", "comment written by ratess", f"element vertex {len(v)}"]
    header += [f"property double {p}" for p in props]
    header += [f"element face {len(t)}", "property list uchar int vertex_indices", "end_header"]
    out = [("\n".join(header) + "\n").encode()]
    for i in range(len(v)):
        row = list(v[i]) + (list(n[i]) if n is not None else [])
        out.append(struct.pack(f"<{len(row)}d", *row))
    for tri in t:
        out.append(struct.pack("<B3i", 3, *tri))
    return b"".join(out)


def unit(n):
    """Naive per-row normalization as the contract states it: divide by the largest
    component (so no overflow), then by the length; plain Python floats."""
    out = []
    for row in np.asarray(n, dtype=np.float64).tolist():
        m = max(abs(x) for x in row)
        row = [x / m for x in row]
        length = math.sqrt(row[0] * row[0] + row[1] * row[1] + row[2] * row[2])
        out.append([x / length for x in row])
    return np.array(out, dtype=np.float64).reshape(-1, 3)


# --------------------------------------------------------------------------- naive vs fast


@given(meshes)
def test_facet_normals_match_naive(mesh):
    v, t = mesh
    got, want = facet_normals(v, t), naive_facet_normals(v, t)
    assert got.shape == (len(t), 3)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_facet_normals_degenerate_are_zero():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])
    got = facet_normals(v, np.array([[0, 1, 2], [0, 1, 3], [1, 1, 3]]))
    np.testing.assert_array_equal(got, [[0, 0, 0], [0, 0, 1], [0, 0, 0]])


@given(meshes)
def test_binary_stl_matches_naive(mesh):
    v, t = mesh
    assert encode_mesh(v, t, fmt="stl") == naive_stl_binary(v, t)


@given(meshes)
def test_ascii_stl_matches_naive(mesh):
    v, t = mesh
    assert encode_mesh(v, t, fmt="stl", ascii=True) == naive_stl_ascii(v, t)


@given(meshes, st.booleans())
def test_obj_matches_naive(mesh, with_normals):
    v, t = mesh
    n = v + 0.5 + 1e-3 if with_normals and np.all(np.abs(v + 0.5 + 1e-3).max(axis=1) > 0) else None
    owner = np.arange(len(t)) % 3 // 2  # interleaved groups: 0 0 1 0 0 1 ...
    groups = [("a b", np.flatnonzero(owner == 0)), ("ж", np.flatnonzero(owner == 1))]
    got = encode_mesh(v, t, normals=n, groups=groups, fmt="obj")
    assert got == naive_obj(v, t, None if n is None else unit(n), ["a_b", "ж"], owner)


@given(meshes)
def test_binary_ply_matches_naive(mesh):
    v, t = mesh
    n = np.tile([0.0, 0.6, 0.8], (len(v), 1))
    assert encode_mesh(v, t, fmt="ply") == naive_ply_binary(v, t)
    assert encode_mesh(v, t, normals=n, fmt="ply") == naive_ply_binary(v, t, unit(n))


# --------------------------------------------------------------------------- round trips


def load(data: bytes, file_type: str, **kw):
    return trimesh.load(io.BytesIO(data), file_type=file_type, process=False, maintain_order=True, **kw)


def only_geometry(loaded):
    if isinstance(loaded, trimesh.Scene):
        (geom,) = loaded.geometry.values()
        return geom
    return loaded


@pytest.mark.parametrize("ascii", [False, True])
def test_stl_round_trip(tmp_path, ascii):
    v, t, _ = octahedron()
    path = write_mesh(tmp_path / "m.stl", v, t, ascii=ascii)
    data = path.read_bytes()
    assert data.startswith(b"solid ratess\n") == ascii
    got = only_geometry(load(data, "stl"))
    assert got.faces.shape == t.shape
    corners = got.vertices[got.faces]  # STL has no shared vertices
    if ascii:
        np.testing.assert_array_equal(corners, v[t])  # %.16e is exact for float64
    else:
        np.testing.assert_array_equal(corners, v[t].astype(np.float32).astype(np.float64))
        assert not np.array_equal(corners, v[t])  # the data really is not float32-exact
    np.testing.assert_allclose(got.face_normals, facet_normals(v, t), atol=1e-6)


@pytest.mark.parametrize("ascii", [False, True])
@pytest.mark.parametrize("with_normals", [False, True])
def test_ply_round_trip(tmp_path, ascii, with_normals):
    v, t, n = octahedron()
    path = write_mesh(tmp_path / "m.ply", v, t, normals=n if with_normals else None, ascii=ascii)
    got = only_geometry(load(path.read_bytes(), "ply"))
    np.testing.assert_array_equal(got.vertices, v)  # doubles, exactly
    np.testing.assert_array_equal(got.faces, t)
    if with_normals:
        np.testing.assert_allclose(got.vertex_normals, n, rtol=0, atol=1e-15)


@pytest.mark.parametrize("with_normals", [False, True])
def test_obj_round_trip(tmp_path, with_normals):
    v, t, n = octahedron()
    path = write_mesh(tmp_path / "m.obj", v, t, normals=n if with_normals else None)
    got = only_geometry(load(path.read_bytes(), "obj"))
    np.testing.assert_array_equal(got.vertices, v)  # shortest repr is exact
    np.testing.assert_array_equal(got.faces, t)
    if with_normals:
        np.testing.assert_allclose(got.vertex_normals, n, rtol=0, atol=1e-15)


@pytest.mark.parametrize("with_normals", [False, True])
def test_glb_round_trip(tmp_path, with_normals):
    v, t, n = octahedron()
    path = write_mesh(tmp_path / "m.glb", v, t, normals=n if with_normals else None)
    data = path.read_bytes()
    assert data[:4] == b"glTF"
    got = only_geometry(load(data, "glb"))
    np.testing.assert_array_equal(got.faces, t)
    np.testing.assert_array_equal(got.vertices, v.astype(np.float32).astype(np.float64))
    (json_len,) = struct.unpack("<I", data[12:16])
    has_normal = b'"NORMAL"' in data[20:20 + json_len]
    assert has_normal == with_normals
    if with_normals:
        np.testing.assert_allclose(got.vertex_normals, n, atol=1e-6)


def read_3mf(data: bytes):
    """An independent minimal 3MF reader (zipfile + ElementTree)."""
    ns = {"m": "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"}
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        names = set(zf.namelist())
        rels = ET.fromstring(zf.read("_rels/.rels"))
        types = ET.fromstring(zf.read("[Content_Types].xml"))
        model = ET.fromstring(zf.read("3D/3dmodel.model"))
    assert {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model"} <= names
    (rel,) = list(rels)
    assert rel.get("Target") == "/3D/3dmodel.model"
    assert rel.get("Type") == "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"
    assert {d.get("Extension") for d in types} == {"rels", "model"}
    assert model.get("unit") == "millimeter"
    verts = np.array([[float(e.get(k)) for k in "xyz"] for e in model.iterfind(".//m:vertex", ns)])
    tris = np.array([[int(e.get(k)) for k in ("v1", "v2", "v3")] for e in model.iterfind(".//m:triangle", ns)])
    items = [e.get("objectid") for e in model.iterfind(".//m:build/m:item", ns)]
    objects = [e.get("id") for e in model.iterfind(".//m:resources/m:object", ns)]
    assert items == objects == ["1"]
    return verts, tris


def test_3mf_round_trip_independent_reader(tmp_path):
    v, t, _ = octahedron()
    path = write_mesh(tmp_path / "m.3mf", v, t)
    verts, tris = read_3mf(path.read_bytes())
    np.testing.assert_array_equal(verts, v)
    np.testing.assert_array_equal(tris, t)


def test_3mf_round_trip_trimesh(tmp_path):
    pytest.importorskip("networkx", reason="trimesh reads 3MF only with networkx and lxml")
    pytest.importorskip("lxml", reason="trimesh reads 3MF only with networkx and lxml")
    v, t, _ = octahedron()
    got = only_geometry(trimesh.load(write_mesh(tmp_path / "m.3mf", v, t), process=False))
    np.testing.assert_allclose(got.vertices[got.faces], v[t], rtol=0, atol=1e-12)


def test_3mf_refuses_repeated_vertex_index(tmp_path):
    v, t, _ = octahedron()
    bad = t.copy()
    bad[0, 1] = bad[0, 0]
    with pytest.raises(InvalidInputError, match="3MF"):
        write_mesh(tmp_path / "m.3mf", v, bad)
    assert list(tmp_path.iterdir()) == []
    write_mesh(tmp_path / "m.stl", v, bad)  # other formats accept it


# --------------------------------------------------------------------------- OBJ groups


def parse_obj_groups(text: str):
    """Naive OBJ reader: group name -> list of 0-based triangles."""
    groups, current = {}, None
    for line in text.splitlines():
        if line.startswith("g "):
            current = line[2:]
            assert " " not in current
        elif line.startswith("f "):
            tri = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
            groups.setdefault(current, []).append(tri)
    return groups


@pytest.mark.filterwarnings("ignore:All-NaN slice:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_obj_groups_names_and_cyrillic(tmp_path):
    v, t, n = octahedron()
    groups = [("Грань 1", [0, 1]), ("Грань 1", [2, 3]), ("bad\nname\twith  spaces", [4]),
              ("верх#2", [5]), ("", [6]), ("Грань_1_2", [7])]
    path = write_mesh(tmp_path / "m.obj", v, t, normals=n, groups=groups)
    text = path.read_bytes().decode("utf-8")
    expected = ["Грань_1", "Грань_1_3", "bad_name_with_spaces", "верх_2", "group", "Грань_1_2"]
    assert [line[2:] for line in text.splitlines() if line.startswith("g ")] == expected
    parsed = parse_obj_groups(text)
    for name, (_, idx) in zip(expected, groups):
        assert parsed[name] == t[idx].tolist()
    scene = load(path.read_bytes(), "obj", split_groups=True)
    assert set(scene.geometry) == set(expected)
    for name, (_, idx) in zip(expected, groups):
        geom = scene.geometry[name]
        np.testing.assert_array_equal(geom.vertices[geom.faces], v[t[idx]])


def test_groups_must_partition_the_triangles(tmp_path):
    v, t, _ = octahedron()
    for groups, what in [
        ([("a", [0, 1, 2])], "in none"),
        ([("a", range(8)), ("b", [3])], "in several"),
        ([("a", [0, 0, 1, 2, 3, 4, 5, 6, 7])], "in several"),
        ([("a", [0, 1, 2, 3, 4, 5, 6, 7, 8])], "outside"),
        ([("a", np.arange(8.0))], "integer"),
        ([(7, np.arange(8))], "str"),
        ([("a",)], "pair"),
        ("abc", "sequence"),
        (5, "sequence"),
    ]:
        with pytest.raises(InvalidInputError, match=what):
            write_mesh(tmp_path / "m.obj", v, t, groups=groups)
    assert list(tmp_path.iterdir()) == []
    # an empty group is allowed and simply absent from the file
    path = write_mesh(tmp_path / "m.obj", v, t, groups=[("a", np.arange(8)), ("empty", [])])
    assert "g empty" not in path.read_text(encoding="utf-8")


@given(st.lists(st.text(max_size=8), max_size=12))
def test_unique_names_properties(names):
    out = unique_names(names)
    assert len(out) == len(names)
    assert len(set(out)) == len(out)
    for raw, name in zip(names, out):
        assert name and not any(ch.isspace() or ch in "#\\" for ch in name)
        assert not any(unicodedata.category(ch).startswith("C") for ch in name)
        name.encode("utf-8")  # no lone surrogates
        assert name == sanitize_name(raw) or re.fullmatch(re.escape(sanitize_name(raw)) + r"_\d+", name)
    # first occurrences keep their sanitized name
    seen = set()
    for raw, name in zip(names, out):
        if sanitize_name(raw) not in seen:
            assert name == sanitize_name(raw)
        seen.add(sanitize_name(raw))


def test_sanitize_name_keeps_scripts_and_clean_names():
    for clean in ("face_12", "Грань", "面", "solid-1.2", "naïve"):
        assert sanitize_name(clean) == clean
    assert sanitize_name("a\r\nb") == "a_b"
    assert sanitize_name("a\u00a0b\u2028c") == "a_b_c"
    assert sanitize_name("\x00\x07") == "group"
    assert sanitize_name("e\u0301") == "\u00e9"  # NFC


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("fmt", FORMATS)
def test_same_input_same_bytes(tmp_path, fmt):
    v, t, n = octahedron()
    a = write_mesh(tmp_path / f"a.{fmt}", v, t, normals=n, groups=[("x", range(8))]).read_bytes()
    b = write_mesh(tmp_path / f"b.{fmt}", v.astype(np.float64).copy(), t.astype(np.int32),
                   normals=n.tolist(), groups=[("x", np.arange(8))]).read_bytes()
    assert a == b
    assert encode_mesh(v, t, normals=n, groups=[("x", range(8))], fmt=fmt) == a
    if fmt != "3mf":
        assert not re.search(rb"20\d\d-\d\d-\d\d", a)  # no dates
    else:
        with zipfile.ZipFile(io.BytesIO(a)) as zf:
            assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}


# --------------------------------------------------------------------------- atomicity


def _leftovers(folder: Path, keep=()):
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


@pytest.mark.parametrize("failure", ["writer", "fsync", "replace", "interrupt"])
def test_failed_write_leaves_nothing_and_keeps_old_file(tmp_path, monkeypatch, failure):
    v, t, _ = octahedron()
    target = tmp_path / "m.obj"
    target.write_bytes(b"old contents")

    if failure in ("writer", "interrupt"):
        real = export._write_obj
        exc = RuntimeError("disk on fire") if failure == "writer" else KeyboardInterrupt()

        def broken(f, *args):
            real(f, *args)  # a full file's worth of bytes reaches the temporary file...
            raise exc       # ...then the write fails

        monkeypatch.setattr(export, "_write_obj", broken)
    elif failure == "fsync":
        def broken_fsync(fd):
            raise OSError("fsync failed")

        monkeypatch.setattr(export.os, "fsync", broken_fsync)
    else:
        def broken_replace(a, b):
            raise OSError("replace failed")

        monkeypatch.setattr(export.os, "replace", broken_replace)

    expected = KeyboardInterrupt if failure == "interrupt" else (RuntimeError if failure == "writer" else OSError)
    with pytest.raises(expected):
        write_mesh(target, v, t)
    assert target.read_bytes() == b"old contents"
    assert _leftovers(tmp_path) == ["m.obj"]


def test_successful_write_replaces_and_keeps_mode(tmp_path):
    v, t, _ = octahedron()
    target = tmp_path / "m.stl"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    out = write_mesh(target, v, t)
    assert out == target.resolve()
    assert target.read_bytes() == encode_mesh(v, t, fmt="stl")
    assert target.stat().st_mode & 0o777 == 0o640
    assert _leftovers(tmp_path) == ["m.stl"]


def test_new_file_mode_follows_umask(tmp_path):
    v, t, _ = octahedron()
    old = os.umask(0o027)
    try:
        path = write_mesh(tmp_path / "m.ply", v, t)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640  # not mkstemp's 0o600


def test_write_through_symlink_keeps_the_link(tmp_path):
    v, t, _ = octahedron()
    real = tmp_path / "real.stl"
    real.write_bytes(b"old")
    link = tmp_path / "link.stl"
    link.symlink_to(real)
    assert write_mesh(link, v, t) == real.resolve()
    assert link.is_symlink() and real.read_bytes() == encode_mesh(v, t, fmt="stl")


def test_atomic_write_text_and_bytes(tmp_path):
    p = atomic_write_text(tmp_path / "report.txt", "Грань\r\nok\n")
    assert p.read_bytes() == "Грань\r\nok\n".encode("utf-8")
    assert atomic_write_bytes(tmp_path / "x.bin", b"\x00\x01") .read_bytes() == b"\x00\x01"
    with pytest.raises(InvalidInputError):
        atomic_write_bytes(tmp_path / "y.bin", "not bytes")
    with pytest.raises(InvalidInputError):
        atomic_write_text(tmp_path / "y.txt", b"not text")
    with pytest.raises(InvalidInputError, match="input"):
        atomic_write_text(tmp_path / "report.txt", "x", inputs=[tmp_path / "report.txt"])
    assert _leftovers(tmp_path) == ["report.txt", "x.bin"]


# --------------------------------------------------------------------------- refusals


def test_huge_normals_are_normalized_without_overflow(tmp_path):
    v, t, n = octahedron()
    path = write_mesh(tmp_path / "m.ply", v, t, normals=n * 1e300)
    got = only_geometry(load(path.read_bytes(), "ply"))
    np.testing.assert_allclose(got.vertex_normals, n, rtol=0, atol=1e-15)


def test_refuses_to_overwrite_an_input(tmp_path):
    v, t, _ = octahedron()
    step = tmp_path / "part.step"
    step.write_bytes(b"ISO-10303-21;")
    (tmp_path / "sub").mkdir()
    link = tmp_path / "alias.stl"
    link.symlink_to(step)
    hard = tmp_path / "hard.stl"
    os.link(step, hard)
    for out, inputs in [
        (step, [step]),
        (str(step), str(step)),  # a single path, not a sequence
        (tmp_path / "sub" / ".." / "part.step", (step,)),
        (link, [step]),
        (hard, [step]),
        (step, [tmp_path / "other.step", os.path.relpath(step)]),
        (tmp_path / "ghost.stl", [tmp_path / "sub" / ".." / "ghost.stl"]),  # neither exists yet
    ]:
        with pytest.raises(InvalidInputError, match="input"):
            write_mesh(out, v, t, fmt="stl", inputs=inputs)
    with pytest.raises(InvalidInputError, match="paths"):
        write_mesh(tmp_path / "m.stl", v, t, inputs=[None])
    assert step.read_bytes() == b"ISO-10303-21;"
    assert _leftovers(tmp_path) == ["alias.stl", "hard.stl", "part.step", "sub"]


def test_unknown_format_names_the_supported_ones(tmp_path):
    v, t, _ = octahedron()
    for kwargs, path in [({}, "m.xyz"), ({}, "m"), ({"fmt": "step"}, "m.stl"), ({"fmt": 3}, "m.stl")]:
        with pytest.raises(InvalidInputError) as err:
            write_mesh(tmp_path / path, v, t, **kwargs)
        assert all(f in str(err.value) for f in FORMATS)
    with pytest.raises(InvalidInputError, match="ASCII"):
        write_mesh(tmp_path / "m.glb", v, t, ascii=True)
    with pytest.raises(InvalidInputError, match="ASCII"):
        write_mesh(tmp_path / "m.3mf", v, t, ascii=True)
    assert list(tmp_path.iterdir()) == []
    # the suffix is case-insensitive and fmt overrides it
    assert write_mesh(tmp_path / "UP.STL", v, t).read_bytes()[:6] == b"ratess"
    assert write_mesh(tmp_path / "m.dat", v, t, fmt="PLY").read_bytes()[:4] == b"ply\n"


def test_missing_folder_and_folder_target(tmp_path):
    v, t, _ = octahedron()
    with pytest.raises(InvalidInputError, match="does not exist"):
        write_mesh(tmp_path / "no" / "such" / "m.stl", v, t)
    assert not (tmp_path / "no").exists()
    (tmp_path / "d.stl").mkdir()
    with pytest.raises(InvalidInputError, match="folder"):
        write_mesh(tmp_path / "d.stl", v, t)
    with pytest.raises(InvalidInputError):
        write_mesh(str(tmp_path) + os.sep, v, t, fmt="stl")


def test_bad_arrays_are_refused(tmp_path):
    v, t, n = octahedron()
    nan = v.copy()
    nan[2, 1] = np.nan
    zero_n = n.copy()
    zero_n[3] = 0.0
    for args, kwargs, what in [
        ((nan, t), {}, "NaN"),
        ((v[:, :2], t), {}, r"\(V, 3\)"),
        ((v.astype(complex), t), {}, "real"),
        ((v, t.astype(float)), {}, "integers"),
        ((v, t[:, :2]), {}, r"\(F, 3\)"),
        ((v, t[:0]), {}, "no triangles"),
        ((v, t + 1), {}, "indices"),
        ((v, t - 1), {}, "indices"),
        ((v, t), {"normals": zero_n}, "zero length"),
        ((v, t), {"normals": n[:3]}, "shape"),
        ((v, t), {"ascii": 1}, "bool"),
        (([[0, 0, 0], [1, 0]], t), {}, "rectangular"),
        ((v, [[0, 1, 2], [0, 1]]), {}, "rectangular"),
        ((v, t), {"normals": np.full_like(n, np.inf)}, "NaN or infinite"),
    ]:
        with pytest.raises(InvalidInputError, match=what):
            write_mesh(tmp_path / "m.obj", *args, **kwargs)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- colours

from ratess.export import DEFAULT_COLOR, linear_to_srgb, srgb8, srgb_to_linear  # noqa: E402


def coloured_octahedron():
    """The octahedron with three linear-RGB colours on its triangles (interleaved) and
    the last triangle uncoloured."""
    v, t, n = octahedron()
    palette = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.2, 0.3, 0.9]])
    colors = palette[np.arange(8) % 3]
    colored = np.arange(8) != 7
    want = np.where(colored[:, None], colors, np.array(DEFAULT_COLOR)[None, :])  # (8, 3) linear
    return v, t, n, colors, colored, want


def test_srgb_transfer_is_inverted_and_default_is_cc_grey():
    c = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(c)), c, atol=1e-12)
    assert srgb8(np.array(DEFAULT_COLOR)).tolist() == [204, 204, 204]
    assert srgb8(np.array([0.0, 1.0, 0.5])).tolist() == [0, 255, 188]  # 0.5 linear = 0.7354 sRGB


@pytest.mark.parametrize("ascii", [False, True])
def test_ply_colours_round_trip(tmp_path, ascii):
    v, t, n, colors, colored, want = coloured_octahedron()
    path = write_mesh(tmp_path / "m.ply", v, t, normals=n, colors=colors, colored=colored, ascii=ascii)
    got = only_geometry(load(path.read_bytes(), "ply"))
    np.testing.assert_array_equal(got.vertices, v)
    np.testing.assert_array_equal(got.faces, t)
    assert got.visual.kind == "face"
    np.testing.assert_array_equal(got.visual.face_colors[:, :3], srgb8(want))  # 8-bit sRGB per face


def scene_faces_and_colours(scene, v, attr):
    """(triangles as vertex-index triples into ``v``, their RGBA) from every geometry of
    a loaded scene; vertices matched back to ``v`` by float32 coordinates."""
    key = {tuple(p): i for i, p in enumerate(v.astype(np.float32).tolist())}
    tris, cols = [], []
    for g in scene.geometry.values():
        ids = np.array([key[tuple(p)] for p in g.vertices.astype(np.float32).tolist()])
        tris.append(ids[g.faces])
        cols.append(np.tile(getattr(g.visual.material, attr), (len(g.faces), 1)))
    return np.concatenate(tris), np.concatenate(cols)


def sorted_by_triangle(tris, cols):
    order = np.lexsort(tris.T[::-1])
    return tris[order], cols[order]


def test_glb_colours_are_materials_on_shared_vertices(tmp_path):
    v, t, n, colors, colored, want = coloured_octahedron()
    path = write_mesh(tmp_path / "m.glb", v, t, normals=n, colors=colors, colored=colored)
    data = path.read_bytes()
    (json_len,) = struct.unpack("<I", data[12:16])
    import json as _json
    doc = _json.loads(data[20:20 + json_len])
    prims = doc["meshes"][0]["primitives"]
    assert len(prims) == 4 and {p["attributes"]["POSITION"] for p in prims} == {0}  # one vertex set
    factors = [doc["materials"][p["material"]]["pbrMetallicRoughness"]["baseColorFactor"] for p in prims]
    np.testing.assert_array_equal(np.array(factors)[:, :3], [[1, 0, 0], [0, 0.5, 0], [0.2, 0.3, 0.9], DEFAULT_COLOR])
    scene = load(data, "glb")
    tris, cols = sorted_by_triangle(*scene_faces_and_colours(scene, v, "baseColorFactor"))
    ref_t, ref_c = sorted_by_triangle(t, np.rint(want * 255).astype(np.uint8))  # trimesh: linear, 8 bit
    np.testing.assert_array_equal(tris, ref_t)
    np.testing.assert_array_equal(cols[:, :3], ref_c)


@pytest.mark.filterwarnings("ignore:All-NaN slice:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_obj_colours_write_an_mtl_beside_it(tmp_path):
    v, t, n, colors, colored, want = coloured_octahedron()
    path = write_mesh(tmp_path / "m.obj", v, t, normals=n, colors=colors, colored=colored,
                      groups=[("a", [0, 1, 2, 3]), ("b", [4, 5, 6, 7])])
    assert _leftovers(tmp_path) == ["m.mtl", "m.obj"]
    text = path.read_text(encoding="utf-8")
    assert "mtllib m.mtl\n" in text
    # usemtl restated after each g; the groups survive
    assert [ln for ln in text.splitlines() if ln[:2] in ("g ", "us")][:3] == ["g a", "usemtl c_FF0000", "usemtl c_00BC00"]
    assert parse_obj_groups(text)["b"] == t[4:].tolist()
    mtl = (tmp_path / "m.mtl").read_text()
    kd = {blk.split()[0]: [float(x) for x in blk.split("\nKd ")[1].split("\n")[0].split()]
          for blk in mtl.split("newmtl ")[1:]}
    np.testing.assert_allclose(kd["c_7C95F3"], linear_to_srgb([0.2, 0.3, 0.9]), atol=5e-7)  # sRGB in Kd
    scene = trimesh.load(path, process=False, maintain_order=True)
    tris, cols = sorted_by_triangle(*scene_faces_and_colours(scene, v, "diffuse"))
    ref_t, ref_c = sorted_by_triangle(t, srgb8(want))
    np.testing.assert_array_equal(tris, ref_t)
    np.testing.assert_array_equal(cols[:, :3], ref_c)


def test_obj_and_mtl_both_or_neither(tmp_path, monkeypatch):
    v, t, n, colors, colored, _ = coloured_octahedron()
    (tmp_path / "m.obj").write_bytes(b"old obj")
    (tmp_path / "m.mtl").write_bytes(b"old mtl")
    real = export.os.replace
    calls = []

    def second_fails(a, b):
        calls.append(b)
        if len(calls) == 2:  # the MTL is in place, the OBJ rename fails
            raise OSError("replace failed")
        return real(a, b)

    monkeypatch.setattr(export.os, "replace", second_fails)
    with pytest.raises(OSError):
        write_mesh(tmp_path / "m.obj", v, t, colors=colors, colored=colored)
    monkeypatch.setattr(export.os, "replace", real)
    assert (tmp_path / "m.obj").read_bytes() == b"old obj"
    assert (tmp_path / "m.mtl").read_bytes() == b"old mtl"
    assert _leftovers(tmp_path) == ["m.mtl", "m.obj"]
    # neither existed: neither exists after a failure
    for p in ("m.obj", "m.mtl"):
        (tmp_path / p).unlink()
    calls.clear()
    monkeypatch.setattr(export.os, "replace", second_fails)
    with pytest.raises(OSError):
        write_mesh(tmp_path / "m.obj", v, t, colors=colors, colored=colored)
    assert _leftovers(tmp_path) == []


def test_3mf_colours_are_base_materials(tmp_path):
    v, t, n, colors, colored, want = coloured_octahedron()
    path = write_mesh(tmp_path / "m.3mf", v, t, colors=colors, colored=colored)
    verts, tris = read_3mf(path.read_bytes())  # the core part still reads as before
    np.testing.assert_array_equal(tris, t)
    ns = {"m": "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"}
    with zipfile.ZipFile(path) as zf:
        model = ET.fromstring(zf.read("3D/3dmodel.model"))
    (bm,) = model.iterfind(".//m:basematerials", ns)
    hexes = [b.get("displaycolor") for b in bm.iterfind("m:base", ns)]
    (obj,) = model.iterfind(".//m:object", ns)
    assert obj.get("pid") == bm.get("id")
    p1 = [int(e.get("p1")) for e in model.iterfind(".//m:triangle", ns)]
    got = [hexes[k] for k in p1]
    assert got == ["#" + "".join(f"{x:02X}" for x in row) for row in srgb8(want).tolist()]


def test_stl_carries_no_colour_and_uncoloured_bytes_are_unchanged(tmp_path):
    v, t, n, colors, colored, _ = coloured_octahedron()
    for fmt in ("stl", "ply", "glb", "3mf", "obj"):
        plain = encode_mesh(v, t, normals=n, fmt=fmt)
        if fmt == "stl":
            assert encode_mesh(v, t, normals=n, colors=colors, colored=colored, fmt=fmt) == plain
        elif fmt == "obj":
            with pytest.raises(InvalidInputError, match="two files"):
                encode_mesh(v, t, normals=n, colors=colors, fmt=fmt)
        else:
            assert encode_mesh(v, t, normals=n, colors=colors, colored=colored, fmt=fmt) != plain


def test_bad_colours_are_refused(tmp_path):
    v, t, _ = octahedron()
    for kw, what in [
        ({"colors": np.zeros((7, 3))}, "shape"),
        ({"colors": np.full((8, 3), 1.5)}, r"\[0, 1\]"),
        ({"colors": np.full((8, 3), np.nan)}, "NaN"),
        ({"colors": np.zeros((8, 3)), "colored": np.ones(8)}, "bool"),
        ({"colored": np.ones(8, dtype=bool)}, "needs colors"),
    ]:
        for fmt in ("ply", "obj"):
            with pytest.raises(InvalidInputError, match=what):
                write_mesh(tmp_path / f"m.{fmt}", v, t, **kw)
    assert list(tmp_path.iterdir()) == []


def test_float32_collapse_stays_within_groups():
    # two tetrahedra glued face to face, one per body: every vertex of the shared face
    # exists twice, exactly equal
    from ratess.export import collapse_float32_collisions

    a = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    b = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1.0]])
    ta = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    tb = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]]) + 4
    V, T = np.vstack([a, b]), np.vstack([ta, tb])
    groups = np.repeat([0, 1], 4)
    _, T2, n, kept = collapse_float32_collisions(V, T, groups=groups, with_kept=True)
    assert n == 0 and np.array_equal(T2, T) and np.array_equal(kept, np.arange(8))
    # without groups the shared face is an opposite pair and is removed: what happened to
    # touching bodies before the groups were passed
    _, T3, n3 = collapse_float32_collisions(V, T)
    assert n3 == 3 and len(T3) == 6
    # within one group a near-duplicate (below float32 resolution) is still identified
    V4 = V.copy()
    V4[3, 2] = 1.0 + 1e-12
    V4 = np.vstack([V4, [[0, 0, 1.0]]])
    T4 = np.vstack([T, [[8, 1, 2]]])
    _, T5, n5 = collapse_float32_collisions(V4, T4, groups=np.append(groups, 0))
    assert n5 == 1
    with pytest.raises(ValueError):
        collapse_float32_collisions(V, T, groups=np.zeros(3, dtype=int))
