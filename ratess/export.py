"""Export a triangle mesh to STL, OBJ, PLY, GLB or 3MF, atomically and byte-deterministically.

One mesh per call: :func:`write_mesh`.  :func:`atomic_write_bytes` and
:func:`atomic_write_text` are the same atomic machinery for any other output (reports).

Formats
-------
===== ======================================= ============ ===========================
fmt   written by                              coordinates  extras
===== ======================================= ============ ===========================
stl   numpy here; binary, or ASCII with       float32 /    facet normals from the
      ``ascii=True``                          %.16e ASCII  triangles (STL has no
                                                           vertex normals); no colour
obj   numpy here (UTF-8 text)                 shortest     ``vn`` when ``normals``;
                                              repr         one ``g`` group per entry
                                                           of ``groups``; colours as
                                                           ``usemtl`` + an MTL file
ply   numpy here; binary little endian, or    float64      ``nx ny nz`` when
      ASCII with ``ascii=True``                            ``normals``; per-face
                                                           ``red green blue`` uchar
glb   numpy + json here (glTF 2.0 binary)     float32      ``NORMAL`` when
                                                           ``normals``; one material
                                                           per colour
3mf   zipfile + text here (core spec,         shortest     colours as core-spec
      unit millimetre)                        repr         ``basematerials``
===== ======================================= ============ ===========================

``groups`` are written to OBJ only; the other formats ignore them.  Coordinates are
written in the model's unit as given: GLB (whose convention is metres) and 3MF (which
declares millimetres) are not rescaled.

Colours
-------
``colors (F, 3)`` are linear RGB per triangle (what OCCT's XCAF gives), ``colored (F,)``
says which triangles have one.  A mesh with no colour at all is written exactly as
without the arguments; in a mesh where only some triangles are coloured, the others get
:data:`DEFAULT_COLOR` (sRGB ``#CCCCCC``).  Each format gets the convention it defines:

* PLY: ``property uchar red/green/blue`` on the face element, 8-bit **sRGB**;
* OBJ: ``mtllib NAME.mtl`` and ``usemtl c_RRGGBB`` runs (restated after every ``g``);
  the MTL file beside the OBJ has ``Kd`` in **sRGB** floats (the numbers a STEP file's
  ``COLOUR_RGB`` holds); the two files are replaced together or not at all;
* GLB: one mesh, one primitive per colour, all sharing the POSITION/NORMAL accessors (no
  vertex is duplicated), each with a material whose ``baseColorFactor`` is the **linear**
  RGB (glTF's convention), metallic 0, roughness 0.5;
* 3MF: a core-spec ``basematerials`` group with ``displaycolor="#RRGGBB"`` (**sRGB**),
  ``p1`` per triangle;
* STL: none.  Binary STL has no standard colour (the two nonstandard uses of the
  attribute word, VisCAM's and Materialise's, disagree on the bit layout), so nothing is
  invented.

Why STL, OBJ, PLY and 3MF are written here rather than by trimesh: the output bytes then
depend on nothing but this module; ASCII STL keeps float64 coordinates exactly (%.16e)
and PLY stores doubles where trimesh writes float32; trimesh's 3MF writer needs networkx
and lxml, which ratess does not depend on.  Measured (best of 3, a 327,680-triangle
sphere, this machine): binary STL 0.11 s here vs 0.014 s trimesh, ASCII STL 2.3 s vs
3.0 s, OBJ 0.31 s vs 0.58 s, binary PLY 0.007 s vs 0.003 s, 3MF 1.1 s (0.8 s of it
deflate).  GLB is written here too since colours came in: trimesh's GLB writer turns
face colours into averaged vertex colours (colour bleeding across face boundaries) and
cannot share one vertex set between materials.

Determinism: no timestamps anywhere, fixed float formatting, fixed zip metadata (3MF), so
the same input gives the same bytes (for 3MF, with the same zlib).

Atomicity: the bytes go to a temporary file in the target's folder, are flushed and
fsynced, then ``os.replace`` puts them in place; on any error the temporary file is
removed and an existing target is left untouched.  A missing output folder is an
:class:`~ratess.errors.InvalidInputError` (folders are never created: a typo in a path
should not silently grow a directory tree).  The path is resolved first, so writing
through a symlink replaces the file it points to and keeps the link.
"""
from __future__ import annotations

import io
import json
import os
import re
import struct
import tempfile
import unicodedata
import zipfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .errors import InvalidInputError

FORMATS = ("stl", "obj", "ply", "glb", "3mf")
"""Supported output formats, as ``fmt`` values and (with a dot) file suffixes."""

_ASCII_CAPABLE = ("stl", "ply", "obj")  # obj is always text
_CHUNK = 1 << 16  # rows formatted per chunk of a text format (bounds memory)
_STL_HEADER = b"ratess binary STL".ljust(80, b" ")  # must not start with b"solid"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip can hold


# --------------------------------------------------------------------------- validation


def validate_mesh(vertices, triangles, normals=None):
    """Check and convert a mesh.

    ``vertices (V, 3)`` real, finite; ``triangles (F, 3)`` integer in ``[0, V)``,
    ``F >= 1``; ``normals (V, 3)`` real, finite, non-zero, or None.  Returns
    ``(vertices float64 (V, 3), triangles int64 (F, 3), normals float64 (V, 3) unit
    length, or None)``.  Raises :class:`InvalidInputError`.
    """
    v = _real_array(vertices, "vertices")
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidInputError(f"vertices must have shape (V, 3), got {v.shape}")
    t = _as_array(triangles, "triangles")
    if t.dtype.kind not in "iu":
        raise InvalidInputError(f"triangles must be integers, got dtype {t.dtype}")
    if t.ndim != 2 or t.shape[1] != 3:
        raise InvalidInputError(f"triangles must have shape (F, 3), got {t.shape}")
    if t.shape[0] == 0:
        raise InvalidInputError("the mesh has no triangles")
    if t.min() < 0 or t.max() >= v.shape[0]:
        raise InvalidInputError(
            f"triangle indices must lie in [0, {v.shape[0]}), got [{t.min()}, {t.max()}]"
        )
    t = t.astype(np.int64)
    n = None
    if normals is not None:
        n = _real_array(normals, "normals")
        if n.shape != v.shape:
            raise InvalidInputError(f"normals must have shape {v.shape}, got {n.shape}")
        scale = np.max(np.abs(n), axis=1)  # scale first: no overflow in the norm
        if not np.all(scale > 0.0):
            raise InvalidInputError(f"{int(np.sum(~(scale > 0.0)))} normals have zero length")
        n = n / scale[:, None]
        n = n / np.linalg.norm(n, axis=1)[:, None]
    return v, t, n


def _as_array(x, what: str) -> np.ndarray:
    try:
        return np.asarray(x)
    except (ValueError, TypeError) as exc:  # ragged nested lists and the like
        raise InvalidInputError(f"{what} is not a rectangular array: {exc}") from None


def _real_array(x, what: str) -> np.ndarray:
    a = _as_array(x, what)
    if a.dtype.kind not in "iuf":
        raise InvalidInputError(f"{what} must be real numbers, got dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{what} contain NaN or infinite values")
    return a


def validate_groups(groups, n_triangles: int) -> tuple[list[str], np.ndarray]:
    """Check ``groups``: a sequence of ``(name, triangle_indices)`` whose index arrays
    partition ``range(n_triangles)`` (every triangle in exactly one group; a group may be
    empty).  Returns ``(names, group_of (F,) int64)``: the sanitized unique names
    (:func:`unique_names`) and the group index of each triangle."""
    if isinstance(groups, (str, bytes)) or not isinstance(groups, Iterable):
        raise InvalidInputError("groups must be a sequence of (name, triangle_indices) pairs")
    names, arrays = [], []
    for k, entry in enumerate(groups):
        if not (isinstance(entry, tuple | list) and len(entry) == 2):
            raise InvalidInputError(f"group {k} is not a (name, triangle_indices) pair")
        name, idx = entry
        if not isinstance(name, str):
            raise InvalidInputError(f"group {k}: the name must be a str, got {type(name).__name__}")
        idx = _as_array(idx, f"group {name!r}")
        if idx.size == 0:
            idx = idx.astype(np.int64).reshape(0)
        if idx.dtype.kind not in "iu" or idx.ndim != 1:
            raise InvalidInputError(f"group {name!r}: triangle indices must be a 1-D integer array")
        if idx.size and (idx.min() < 0 or idx.max() >= n_triangles):
            raise InvalidInputError(f"group {name!r}: triangle indices outside [0, {n_triangles})")
        names.append(name)
        arrays.append(idx.astype(np.int64))
    every = np.concatenate(arrays) if arrays else np.zeros(0, dtype=np.int64)
    count = np.bincount(every, minlength=n_triangles)
    if np.any(count != 1):
        missing, repeated = int(np.sum(count == 0)), int(np.sum(count > 1))
        raise InvalidInputError(
            f"groups must cover every triangle exactly once ({missing} in none, {repeated} in several)"
        )
    owner = np.empty(n_triangles, dtype=np.int64)
    owner[every] = np.repeat(np.arange(len(arrays)), [a.size for a in arrays])
    return unique_names(names), owner


DEFAULT_COLOR = (0.6038273388553378, 0.6038273388553378, 0.6038273388553378)
"""Linear RGB written for the uncoloured triangles of a mesh whose other triangles carry a
colour (sRGB 0.8 grey, ``#CCCCCC``).  A mesh without any colour is written without any."""


def linear_to_srgb(c) -> np.ndarray:
    """The sRGB transfer function: linear RGB ``c`` (any shape) in [0, 1] to sRGB in [0, 1]."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(np.maximum(c, 0.0031308), 1.0 / 2.4) - 0.055)


def srgb_to_linear(c) -> np.ndarray:
    """The inverse of :func:`linear_to_srgb`."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, np.power((np.maximum(c, 0.04045) + 0.055) / 1.055, 2.4))


def srgb8(c) -> np.ndarray:
    """Linear RGB ``c (..., 3)`` as 8-bit sRGB ``(..., 3)`` uint8 (rounded)."""
    return np.clip(np.rint(linear_to_srgb(c) * 255.0), 0, 255).astype(np.uint8)


def validate_colors(colors, colored, n_triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """Check per-triangle colours.

    ``colors (F, 3)``: linear RGB in [0, 1] per triangle; ``colored (F,)`` bool or None
    (every triangle coloured): the triangles whose row is a real colour.  The others get
    :data:`DEFAULT_COLOR`.  Returns ``(palette (K, 3) float64, color_of (F,) int64)``: the
    distinct colours in order of first use and the palette entry of each triangle.
    Raises :class:`InvalidInputError`.
    """
    c = _real_array(colors, "colors")
    if c.shape != (n_triangles, 3):
        raise InvalidInputError(f"colors must have shape ({n_triangles}, 3), got {c.shape}")
    if colored is not None:
        m = _as_array(colored, "colored")
        if m.dtype != np.bool_ or m.shape != (n_triangles,):
            raise InvalidInputError(f"colored must be a bool array of shape ({n_triangles},)")
        c = np.where(m[:, None], c, np.asarray(DEFAULT_COLOR)[None, :])
    if c.size and (c.min() < 0.0 or c.max() > 1.0):
        raise InvalidInputError("colors must lie in [0, 1] (linear RGB)")
    rows = np.ascontiguousarray(c + 0.0).view(np.dtype((np.void, 24))).ravel()  # -0.0 -> 0.0; one key per row
    _, first, inv = np.unique(rows, return_index=True, return_inverse=True)
    inv = inv.ravel()
    order = np.argsort(first, kind="stable")  # palette in order of first use
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return c[first[order]], rank[inv].astype(np.int64)


def _color_names(palette: np.ndarray) -> list[str]:
    """Material names ``c_RRGGBB`` (8-bit sRGB), made unique."""
    return unique_names(["c_" + "".join(f"{x:02X}" for x in row) for row in srgb8(palette).tolist()])


def sanitize_name(name: str) -> str:
    """A group name safe on one OBJ line: whitespace runs (newlines, tabs, Unicode
    spaces) become ``_``, ``#`` and ``\\`` become ``_``, other control, format and
    surrogate characters are dropped, and an empty result becomes ``group``.  Letters of
    any script (Cyrillic, CJK...) are kept; the result is NFC-normalized."""
    out = []
    for ch in unicodedata.normalize("NFC", name):
        if ch.isspace() or ch in "#\\":
            out.append("_")
        elif unicodedata.category(ch).startswith("C"):
            continue
        else:
            out.append(ch)
    cleaned = re.sub(r"_{2,}", "_", "".join(out))
    return cleaned if cleaned else "group"


def unique_names(names: Sequence[str]) -> list[str]:
    """Sanitize each name (:func:`sanitize_name`) and make them unique, in order: the
    first occurrence keeps its name, later ones get ``_2``, ``_3``... skipping any
    suffixed name that is already taken or appears (sanitized) elsewhere in the list."""
    clean = [sanitize_name(n) for n in names]
    everywhere, used, out = set(clean), set(), []
    for name in clean:
        if name in used:
            k = 2
            while f"{name}_{k}" in used or f"{name}_{k}" in everywhere:
                k += 1
            name = f"{name}_{k}"
        used.add(name)
        out.append(name)
    return out


def detect_format(path, fmt: str | None = None) -> str:
    """The output format: ``fmt`` (case-insensitive) if given, else the path's suffix.
    Raises :class:`InvalidInputError` naming the supported formats."""
    supported = ", ".join(FORMATS)
    if fmt is not None:
        if not isinstance(fmt, str) or fmt.lower().lstrip(".") not in FORMATS:
            raise InvalidInputError(f"unknown mesh format {fmt!r}; supported: {supported}")
        return fmt.lower().lstrip(".")
    suffix = Path(os.fspath(path)).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise InvalidInputError(
            f"cannot tell the mesh format from {os.fspath(path)!r}; use a suffix or fmt= among: {supported}"
        )
    return suffix


# --------------------------------------------------------------------------- geometry


def facet_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit normals ``(F, 3)`` of triangles ``(F, 3)`` over ``vertices (V, 3)``, by the
    right-hand rule (counter-clockwise seen from outside); zero rows for triangles of
    zero area."""
    p = vertices[triangles]  # (F, 3, 3)
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(cross, axis=1)
    out = np.zeros_like(cross)
    ok = length > 0.0
    out[ok] = cross[ok] / length[ok, None]
    return out


# --------------------------------------------------------------------------- writers
# Each writer takes a binary file object and the validated arrays.


def _format_rows(template: str, rows: np.ndarray) -> Iterable[str]:
    """``template % row`` for each row of ``rows (R, k)``, in chunks of text."""
    for start in range(0, rows.shape[0], _CHUNK):
        block = rows[start:start + _CHUNK]
        yield (template * block.shape[0]) % tuple(block.ravel().tolist())


def _write_stl_binary(f: BinaryIO, v, t) -> None:
    if t.shape[0] >= 2**32:
        raise InvalidInputError("binary STL holds fewer than 2**32 triangles")
    rec = np.zeros(t.shape[0], dtype=[("n", "<f4", (3,)), ("p", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = facet_normals(v, t)
    rec["p"] = v[t]
    f.write(_STL_HEADER)
    f.write(np.uint32(t.shape[0]).astype("<u4").tobytes())
    f.write(rec.tobytes())


def _write_stl_ascii(f: BinaryIO, v, t) -> None:
    rows = np.concatenate([facet_normals(v, t), v[t].reshape(-1, 9)], axis=1)  # (F, 12)
    e = "%.16e"
    facet = (
        f"facet normal {e} {e} {e}\n outer loop\n"
        f"  vertex {e} {e} {e}\n  vertex {e} {e} {e}\n  vertex {e} {e} {e}\n"
        " endloop\nendfacet\n"
    )
    f.write(b"solid ratess\n")
    for text in _format_rows(facet, rows):
        f.write(text.encode("ascii"))
    f.write(b"endsolid ratess\n")


def _write_obj(f: BinaryIO, v, t, n, names, owner, mats=None, color_of=None, mtllib=None) -> None:
    f.write(b"# ratess OBJ\n")
    if mtllib is not None:
        f.write(f"mtllib {mtllib}\n".encode("utf-8"))
    for text in _format_rows("v %r %r %r\n", v):
        f.write(text.encode("ascii"))
    if n is not None:
        for text in _format_rows("vn %r %r %r\n", n):
            f.write(text.encode("ascii"))
    face = "f %d//%d %d//%d %d//%d\n" if n is not None else "f %d %d %d\n"
    one = t + 1
    if n is not None:
        one = np.repeat(one, 2, axis=1)
    F = t.shape[0]
    g = owner if names is not None else np.zeros(F, dtype=np.int64)
    c = color_of if mats is not None else np.zeros(F, dtype=np.int64)
    cut = np.flatnonzero((np.diff(g) != 0) | (np.diff(c) != 0)) + 1
    starts = np.concatenate([[0], cut]).astype(np.int64)
    ends = np.concatenate([cut, [F]]).astype(np.int64)
    prev_g = None
    for s_, e in zip(starts.tolist(), ends.tolist()):
        if names is not None and g[s_] != prev_g:
            f.write(f"g {names[g[s_]]}\n".encode("utf-8"))
            prev_g = g[s_]
            if mats is not None:
                f.write(f"usemtl {mats[c[s_]]}\n".encode("utf-8"))  # restated after each g
        elif mats is not None and (s_ == 0 or c[s_] != c[s_ - 1]):
            f.write(f"usemtl {mats[c[s_]]}\n".encode("utf-8"))
        for text in _format_rows(face, one[s_:e]):
            f.write(text.encode("ascii"))


def _write_mtl(f: BinaryIO, palette, mats) -> None:
    """One ``newmtl`` per colour: ``Kd`` in sRGB (the numbers a STEP file stores)."""
    f.write(b"# ratess MTL\n")
    for name, row in zip(mats, linear_to_srgb(palette).tolist()):
        f.write(f"newmtl {name}\nKa 0 0 0\nKd {row[0]:.6f} {row[1]:.6f} {row[2]:.6f}\nKs 0 0 0\nd 1\nillum 1\n".encode("utf-8"))


def _ply_header(fmt_line: str, n_vertices: int, n_faces: int, normals: bool, colors: bool = False) -> bytes:
    lines = ["ply", fmt_line, "comment written by ratess", f"element vertex {n_vertices}"]
    lines += [f"property double {c}" for c in ("x", "y", "z")]
    if normals:
        lines += [f"property double {c}" for c in ("nx", "ny", "nz")]
    lines += [f"element face {n_faces}", "property list uchar int vertex_indices"]
    if colors:
        lines += [f"property uchar {c}" for c in ("red", "green", "blue")]
    lines += ["end_header"]
    return ("\n".join(lines) + "\n").encode("ascii")


def _write_ply_binary(f: BinaryIO, v, t, n, rgb=None) -> None:
    if v.shape[0] >= 2**31:
        raise InvalidInputError("PLY int indices hold fewer than 2**31 vertices")
    f.write(_ply_header("format binary_little_endian 1.0", v.shape[0], t.shape[0], n is not None, rgb is not None))
    f.write(np.ascontiguousarray(v if n is None else np.hstack([v, n]), dtype="<f8").tobytes())
    fields = [("k", "u1"), ("i", "<i4", (3,))] + ([("c", "u1", (3,))] if rgb is not None else [])
    faces = np.zeros(t.shape[0], dtype=fields)
    faces["k"] = 3
    faces["i"] = t
    if rgb is not None:
        faces["c"] = rgb
    f.write(faces.tobytes())


def _write_ply_ascii(f: BinaryIO, v, t, n, rgb=None) -> None:
    f.write(_ply_header("format ascii 1.0", v.shape[0], t.shape[0], n is not None, rgb is not None))
    if n is None:
        rows, template = v, "%r %r %r\n"
    else:
        rows, template = np.hstack([v, n]), "%r %r %r %r %r %r\n"
    for text in _format_rows(template, rows):
        f.write(text.encode("ascii"))
    if rgb is None:
        rows, template = t, "3 %d %d %d\n"
    else:
        rows, template = np.hstack([t, rgb.astype(np.int64)]), "3 %d %d %d %d %d %d\n"
    for text in _format_rows(template, rows):
        f.write(text.encode("ascii"))


def _write_glb(f: BinaryIO, v, t, n, palette=None, color_of=None) -> None:
    """glTF 2.0 binary: one mesh whose primitives share the POSITION (and NORMAL)
    accessor, one primitive per colour with a material whose ``baseColorFactor`` is the
    linear RGB colour (glTF's convention), or a single primitive without material."""
    views, accessors, blobs = [], [], []
    offset = 0

    def add(data: bytes, target: int) -> int:
        nonlocal offset
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data), "target": target})
        blobs.append(data)
        offset += len(data)  # every blob is a multiple of 4 bytes
        return len(views) - 1

    pos = np.ascontiguousarray(v, dtype="<f4")
    accessors.append({"bufferView": add(pos.tobytes(), 34962), "componentType": 5126, "count": int(len(pos)),
                      "type": "VEC3", "min": pos.min(axis=0).astype(np.float64).tolist(),
                      "max": pos.max(axis=0).astype(np.float64).tolist()})
    attributes = {"POSITION": 0}
    if n is not None:
        nrm = np.ascontiguousarray(n, dtype="<f4")
        accessors.append({"bufferView": add(nrm.tobytes(), 34962), "componentType": 5126,
                          "count": int(len(nrm)), "type": "VEC3"})
        attributes["NORMAL"] = 1
    if palette is None:
        parts = [(None, t)]
    else:
        parts = [(k, t[color_of == k]) for k in range(len(palette))]
    primitives, materials = [], []
    for k, tri in parts:
        idx = np.ascontiguousarray(tri, dtype="<u4").ravel()
        accessors.append({"bufferView": add(idx.tobytes(), 34963), "componentType": 5125,
                          "count": int(idx.size), "type": "SCALAR"})
        prim = {"attributes": attributes, "indices": len(accessors) - 1, "mode": 4}
        if k is not None:
            prim["material"] = len(materials)
            materials.append({"name": _color_names(palette)[k], "pbrMetallicRoughness": {
                "baseColorFactor": [float(x) for x in palette[k]] + [1.0],
                "metallicFactor": 0.0, "roughnessFactor": 0.5}})
        primitives.append(prim)
    doc = {"asset": {"version": "2.0", "generator": "ratess"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}], "meshes": [{"primitives": primitives}], "accessors": accessors,
           "bufferViews": views, "buffers": [{"byteLength": offset}]}
    if materials:
        doc["materials"] = materials
    js = json.dumps(doc, separators=(",", ":"), sort_keys=True).encode("utf-8")
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + offset
    f.write(struct.pack("<4sII", b"glTF", 2, total))
    f.write(struct.pack("<II", len(js), 0x4E4F534A) + js)
    f.write(struct.pack("<II", offset, 0x004E4942))
    for b in blobs:
        f.write(b)


_3MF_CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>'
    "</Types>\n"
)
_3MF_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>'
    "</Relationships>\n"
)


def _3mf_model(v, t, palette=None, color_of=None) -> Iterable[str]:
    yield (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<model unit="millimeter" xml:lang="en-US" '
        'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">\n'
        '<metadata name="Application">ratess</metadata>\n'
        '<resources>\n'
    )
    if palette is None:
        yield '<object id="1" type="model">\n'
    else:
        # core-spec base materials: displaycolor is sRGB
        yield '<basematerials id="2">\n'
        for name, rgb in zip(_color_names(palette), srgb8(palette).tolist()):
            yield f'<base name="{name}" displaycolor="#{rgb[0]:02X}{rgb[1]:02X}{rgb[2]:02X}"/>\n'
        yield f'</basematerials>\n<object id="1" type="model" pid="2" pindex="{int(color_of[0])}">\n'
    yield '<mesh>\n<vertices>\n'
    yield from _format_rows('<vertex x="%r" y="%r" z="%r"/>\n', v)
    yield "</vertices>\n<triangles>\n"
    if palette is None:
        yield from _format_rows('<triangle v1="%d" v2="%d" v3="%d"/>\n', t)
    else:
        yield from _format_rows('<triangle v1="%d" v2="%d" v3="%d" p1="%d"/>\n', np.hstack([t, color_of[:, None]]))
    yield '</triangles>\n</mesh>\n</object>\n</resources>\n<build>\n<item objectid="1"/>\n</build>\n</model>\n'


def _write_3mf(f: BinaryIO, v, t, palette=None, color_of=None) -> None:
    if np.any((t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])):
        raise InvalidInputError("3MF forbids triangles that repeat a vertex index")
    with zipfile.ZipFile(f, "w") as zf:
        for name, parts in (
            ("[Content_Types].xml", [_3MF_CONTENT_TYPES]),
            ("_rels/.rels", [_3MF_RELS]),
            ("3D/3dmodel.model", _3mf_model(v, t, palette, color_of)),
        ):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # fixed, whatever the platform
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=False) as member:
                for text in parts:
                    member.write(text.encode("utf-8"))


def encode_mesh(vertices, triangles, *, normals=None, groups=None, colors=None, colored=None,
                fmt: str, ascii: bool = False) -> bytes:
    """The bytes :func:`write_mesh` would write for format ``fmt`` (same arguments).  An
    OBJ with colours is two files: use :func:`write_mesh` for it."""
    buf = io.BytesIO()
    main, side = _mesh_writer(vertices, triangles, normals=normals, groups=groups, colors=colors,
                              colored=colored, fmt=fmt, ascii=ascii, mtl_name="mesh.mtl")
    if side is not None:
        raise InvalidInputError("an OBJ with colours is two files (OBJ + MTL); use write_mesh")
    main(buf)
    return buf.getvalue()


def _mesh_writer(vertices, triangles, *, normals, groups, colors, colored, fmt, ascii, mtl_name):
    """Validate everything up front; return ``(write the main file, None or write the
    MTL file)``."""
    fmt = detect_format("", fmt) if fmt is not None else None
    if fmt is None:
        raise InvalidInputError(f"fmt is required; supported: {', '.join(FORMATS)}")
    if not isinstance(ascii, bool):
        raise InvalidInputError(f"ascii must be a bool, got {type(ascii).__name__}")
    if ascii and fmt not in _ASCII_CAPABLE:
        raise InvalidInputError(f"{fmt} has no ASCII variant (ascii=True works for {', '.join(_ASCII_CAPABLE)})")
    v, t, n = validate_mesh(vertices, triangles, normals)
    names, owner = (None, None) if groups is None else validate_groups(groups, t.shape[0])
    if colors is None:
        if colored is not None:
            raise InvalidInputError("colored needs colors")
        palette = color_of = None
    else:
        palette, color_of = validate_colors(colors, colored, t.shape[0])
    if fmt == "stl":  # binary STL has no standard colour attribute: none is written
        return ((lambda f: _write_stl_ascii(f, v, t)) if ascii else (lambda f: _write_stl_binary(f, v, t))), None
    if fmt == "obj":
        if palette is None:
            return (lambda f: _write_obj(f, v, t, n, names, owner)), None
        mats = _color_names(palette)
        return ((lambda f: _write_obj(f, v, t, n, names, owner, mats, color_of, mtl_name)),
                (lambda f: _write_mtl(f, palette, mats)))
    if fmt == "ply":
        rgb = None if palette is None else srgb8(palette)[color_of]
        return ((lambda f: _write_ply_ascii(f, v, t, n, rgb)) if ascii
                else (lambda f: _write_ply_binary(f, v, t, n, rgb))), None
    if fmt == "glb":
        return (lambda f: _write_glb(f, v, t, n, palette, color_of)), None
    return (lambda f: _write_3mf(f, v, t, palette, color_of)), None


def write_mesh(
    path,
    vertices,
    triangles,
    *,
    normals=None,
    groups=None,
    colors=None,
    colored=None,
    fmt: str | None = None,
    ascii: bool = False,
    inputs=(),
) -> Path:
    """Write one triangle mesh atomically; return the (resolved) path written.

    ``vertices (V, 3)`` float, ``triangles (F, 3)`` int (counter-clockwise seen from
    outside), ``normals (V, 3)`` or None (vertex normals, normalized on write; OBJ, PLY
    and GLB carry them), ``groups``: None or a sequence of ``(name, triangle_indices)``
    partitioning the triangles (OBJ writes a ``g`` line per group, names sanitized and
    made unique by :func:`unique_names`, UTF-8).  ``colors (F, 3)``: None or linear RGB
    in [0, 1] per triangle, ``colored (F,)`` bool: which rows are real colours (None: all;
    the others get :data:`DEFAULT_COLOR`); see the module docstring for how each format
    carries them.  An OBJ with colours also writes ``PATH.mtl`` beside it (the OBJ's
    ``mtllib``), both atomically: both files are replaced, or neither.  ``fmt`` in
    :data:`FORMATS`, from the suffix when None; ``ascii=True`` for ASCII STL or PLY.
    ``inputs``: paths the output must not overwrite (the STEP file read).  Raises
    :class:`InvalidInputError` for bad arrays, an unknown format, a missing output
    folder, or an output that is one of ``inputs``; nothing is written then.
    """
    fmt = detect_format(path, fmt)
    target = resolve_output(path, inputs)
    mtl = target.with_suffix(".mtl")
    main, side = _mesh_writer(vertices, triangles, normals=normals, groups=groups, colors=colors,
                              colored=colored, fmt=fmt, ascii=ascii, mtl_name=mtl.name)
    if side is None:
        return _atomic_write(target, main, inputs)
    if mtl == target:
        raise InvalidInputError(f"the OBJ output {target} would be its own MTL file; use a .obj suffix")
    if any(ch.isspace() for ch in mtl.name):
        raise InvalidInputError(f"the MTL file name {mtl.name!r} has whitespace, which OBJ's mtllib cannot hold")
    _atomic_write_many([(mtl, side), (target, main)], inputs)
    return target


# --------------------------------------------------------------------------- atomic writing


def atomic_write_bytes(path, data: bytes, *, inputs=()) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); return the
    resolved path.  ``inputs`` as in :func:`write_mesh`."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise InvalidInputError(f"data must be bytes, got {type(data).__name__}")
    return _atomic_write(path, lambda f: f.write(data), inputs)


def atomic_write_text(path, text: str, *, encoding: str = "utf-8", inputs=()) -> Path:
    """Write ``text`` to ``path`` atomically, encoded with ``encoding``, newlines as
    given (no platform translation); return the resolved path."""
    if not isinstance(text, str):
        raise InvalidInputError(f"text must be a str, got {type(text).__name__}")
    return atomic_write_bytes(path, text.encode(encoding), inputs=inputs)


def resolve_output(path, inputs=()) -> Path:
    """Check an output path and return it resolved (symlinks followed).  Raises
    :class:`InvalidInputError` when the folder does not exist, the path is a folder, or
    it is the same file as one of ``inputs`` (a path or a sequence of paths)."""
    try:
        raw = os.fspath(path)
    except TypeError:
        raise InvalidInputError(f"the output path must be a str or a path, got {type(path).__name__}") from None
    if isinstance(raw, bytes):
        raw = os.fsdecode(raw)
    if raw == "" or raw.endswith(("/", os.sep)):
        raise InvalidInputError(f"the output path {raw!r} names no file")
    target = Path(raw).resolve()
    if not target.parent.is_dir():
        raise InvalidInputError(f"the output folder {target.parent} does not exist")
    if target.is_dir():
        raise InvalidInputError(f"the output path {target} is a folder")
    if isinstance(inputs, str | bytes | os.PathLike):
        inputs = (inputs,)
    for inp in inputs:
        try:
            inp_path = Path(os.fsdecode(os.fspath(inp)))
        except TypeError:
            raise InvalidInputError(f"inputs must be paths, got {type(inp).__name__}") from None
        same = inp_path.resolve() == target
        if not same and target.exists() and inp_path.exists():
            same = os.path.samefile(inp_path, target)
        if same:
            raise InvalidInputError(f"refusing to overwrite the input file {inp_path}")
    return target


def _new_file_mode(target: Path) -> int:
    """Permissions for the written file: the existing file's, else 0o666 minus umask."""
    try:
        return target.stat().st_mode & 0o7777
    except FileNotFoundError:
        mask = os.umask(0o022)  # read the umask (the only portable way) and restore it
        os.umask(mask)
        return 0o666 & ~mask


def _atomic_write(path, write: Callable[[BinaryIO], object], inputs) -> Path:
    return _atomic_write_many([(path, write)], inputs)[0]


def _atomic_write_many(items, inputs) -> list[Path]:
    """Write several files so that either all of them are replaced or none: each goes to
    a temporary file first; only when every one is complete are they renamed into place,
    and if a rename fails the files already replaced get their old contents back (kept
    as hard links, or copies where links are not possible) and new ones are removed."""
    import shutil

    targets = [resolve_output(p, inputs) for p, _ in items]
    tmps: list[str] = []
    backups: list[tuple[Path, str | None]] = []  # (target, backup of its old file or None)
    try:
        for target, (_, write) in zip(targets, items):
            mode = _new_file_mode(target)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            tmps.append(tmp)
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
        for i, (target, tmp) in enumerate(zip(targets, tmps)):
            bak = None
            if len(targets) > 1 and target.exists():
                fd, bak = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".bak", dir=target.parent)
                os.close(fd)
                os.unlink(bak)
                try:
                    os.link(target, bak)
                except OSError:
                    shutil.copy2(target, bak)
            backups.append((target, bak))
            os.replace(tmp, target)
            tmps[i] = None
    except BaseException:
        for target, bak in reversed(backups[:len([t for t in tmps if t is None])]):
            try:
                if bak is not None:
                    os.replace(bak, target)
                else:
                    os.unlink(target)
            except OSError:
                pass
        for tmp in tmps:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except FileNotFoundError:
                    pass
        for _, bak in backups:
            if bak is not None:
                try:
                    os.unlink(bak)
                except FileNotFoundError:
                    pass
        raise
    for _, bak in backups:
        if bak is not None:
            os.unlink(bak)
    for folder in {t.parent for t in targets}:
        _fsync_folder(folder)
    return targets


def _fsync_folder(folder: Path) -> None:
    """Make the rename durable where the platform allows it (best effort)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def collapse_float32_collisions(vertices, triangles, *, groups=None, with_kept: bool = False) -> tuple:
    """Make the vertex set injective in float32 before writing a float32 format.

    Binary STL and GLB store float32 coordinates, and readers rebuild connectivity by
    merging equal coordinates.  Two distinct vertices closer than float32 resolution
    (about 6e-8 of the coordinates' magnitude; seen where a B-rep has two vertices or
    samples a hair apart) would be merged by the reader *after* the fact, folding the
    triangles between them.  Here they are identified first — by id, so the triangles are
    consistent with what a reader rebuilds: the triangles that collapse are dropped, and
    coincident opposite pairs are removed as in the mesher.  The geometric change is
    below float32 resolution.  ``vertices (V, 3)``, ``triangles (F, 3)``; ``groups (V,)``
    optional integer labels (the body of each vertex, :meth:`MeshResult.vertex_body`):
    vertices are identified only within one group, so where two bodies touch their
    coincident faces both stay (identifying across bodies would turn the two faces into
    opposite pairs and delete both).  Returns the (unchanged) vertices, the new triangles
    and the number of vertices identified, and with ``with_kept`` also ``kept (F2,)``:
    the index of each new triangle among the old ones (to carry per-triangle data such as
    colours along).
    """
    from .meshing import _remove_fins

    V = np.asarray(vertices, dtype=np.float64)
    T = np.asarray(triangles, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {V.shape}")
    if len(V) == 0:
        return (V, T, 0, np.arange(len(T))) if with_kept else (V, T, 0)
    key = V.astype(np.float32).astype(np.float64)  # exact: float32 -> float64
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != (len(V),) or not np.issubdtype(g.dtype, np.integer):
            raise ValueError(f"groups must be ({len(V)},) integers, got {g.shape} {g.dtype}")
        key = np.column_stack([g.astype(np.float64), key])  # labels < 2**53: exact
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    rep = first[inv.ravel()]
    n = int(np.count_nonzero(rep != np.arange(len(V))))
    if n == 0:
        return (V, T, 0, np.arange(len(T))) if with_kept else (V, T, 0)
    T2 = rep[T]
    keep = (T2[:, 0] != T2[:, 1]) & (T2[:, 1] != T2[:, 2]) & (T2[:, 0] != T2[:, 2])
    T2 = T2[keep]
    T2, kept, _ = _remove_fins(T2, np.flatnonzero(keep).astype(np.int64))
    return (V, T2, n, kept) if with_kept else (V, T2, n)
