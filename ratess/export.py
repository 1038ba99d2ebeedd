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
                                                           vertex normals)
obj   numpy here (UTF-8 text)                 shortest     ``vn`` when ``normals``;
                                              repr         one ``g`` group per entry
                                                           of ``groups``
ply   numpy here; binary little endian, or    float64      ``nx ny nz`` when
      ASCII with ``ascii=True``                            ``normals``
glb   trimesh (``export_glb``)                float32      ``NORMAL`` when ``normals``
3mf   zipfile + text here (core spec,         shortest     none
      unit millimetre)                        repr
===== ======================================= ============ ===========================

``groups`` are written to OBJ only; the other formats ignore them.  Coordinates are
written in the model's unit as given: GLB (whose convention is metres) and 3MF (which
declares millimetres) are not rescaled.

Why STL, OBJ, PLY and 3MF are written here rather than by trimesh: the output bytes then
depend on nothing but this module; ASCII STL keeps float64 coordinates exactly (%.16e)
and PLY stores doubles where trimesh writes float32; trimesh's 3MF writer needs networkx
and lxml, which ratess does not depend on.  Measured (best of 3, a 327,680-triangle
sphere, this machine): binary STL 0.11 s here vs 0.014 s trimesh, ASCII STL 2.3 s vs
3.0 s, OBJ 0.31 s vs 0.58 s, binary PLY 0.007 s vs 0.003 s, 3MF 1.1 s (0.8 s of it
deflate).  trimesh's GLB writer is fast (0.02 s) and deterministic, so GLB goes through it.

Determinism: no timestamps anywhere, fixed float formatting, fixed zip metadata (3MF), so
the same input gives the same bytes (for GLB, with the same trimesh version; for 3MF,
with the same zlib).

Atomicity: the bytes go to a temporary file in the target's folder, are flushed and
fsynced, then ``os.replace`` puts them in place; on any error the temporary file is
removed and an existing target is left untouched.  A missing output folder is an
:class:`~ratess.errors.InvalidInputError` (folders are never created: a typo in a path
should not silently grow a directory tree).  The path is resolved first, so writing
through a symlink replaces the file it points to and keeps the link.
"""
from __future__ import annotations

import io
import os
import re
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


def _write_obj(f: BinaryIO, v, t, n, names, owner) -> None:
    f.write(b"# ratess OBJ\n")
    for text in _format_rows("v %r %r %r\n", v):
        f.write(text.encode("ascii"))
    if n is not None:
        for text in _format_rows("vn %r %r %r\n", n):
            f.write(text.encode("ascii"))
    face = "f %d//%d %d//%d %d//%d\n" if n is not None else "f %d %d %d\n"
    one = t + 1
    if n is not None:
        one = np.repeat(one, 2, axis=1)
    if names is None:
        runs = [(None, 0, t.shape[0])]
    else:
        cut = np.flatnonzero(np.diff(owner)) + 1
        starts = np.concatenate([[0], cut])
        ends = np.concatenate([cut, [t.shape[0]]])
        runs = [(names[owner[s]], s, e) for s, e in zip(starts.tolist(), ends.tolist())]
    for name, s, e in runs:
        if name is not None:
            f.write(f"g {name}\n".encode("utf-8"))
        for text in _format_rows(face, one[s:e]):
            f.write(text.encode("ascii"))


def _ply_header(fmt_line: str, n_vertices: int, n_faces: int, normals: bool) -> bytes:
    lines = ["ply", fmt_line, "comment written by ratess", f"element vertex {n_vertices}"]
    lines += [f"property double {c}" for c in ("x", "y", "z")]
    if normals:
        lines += [f"property double {c}" for c in ("nx", "ny", "nz")]
    lines += [f"element face {n_faces}", "property list uchar int vertex_indices", "end_header"]
    return ("\n".join(lines) + "\n").encode("ascii")


def _write_ply_binary(f: BinaryIO, v, t, n) -> None:
    if v.shape[0] >= 2**31:
        raise InvalidInputError("PLY int indices hold fewer than 2**31 vertices")
    f.write(_ply_header("format binary_little_endian 1.0", v.shape[0], t.shape[0], n is not None))
    f.write(np.ascontiguousarray(v if n is None else np.hstack([v, n]), dtype="<f8").tobytes())
    faces = np.zeros(t.shape[0], dtype=[("k", "u1"), ("i", "<i4", (3,))])
    faces["k"] = 3
    faces["i"] = t
    f.write(faces.tobytes())


def _write_ply_ascii(f: BinaryIO, v, t, n) -> None:
    f.write(_ply_header("format ascii 1.0", v.shape[0], t.shape[0], n is not None))
    if n is None:
        rows, template = v, "%r %r %r\n"
    else:
        rows, template = np.hstack([v, n]), "%r %r %r %r %r %r\n"
    for text in _format_rows(template, rows):
        f.write(text.encode("ascii"))
    for text in _format_rows("3 %d %d %d\n", t):
        f.write(text.encode("ascii"))


def _write_glb(f: BinaryIO, v, t, n) -> None:
    import trimesh
    from trimesh.exchange.gltf import export_glb

    mesh = trimesh.Trimesh(vertices=v, faces=t, vertex_normals=n, process=False, validate=False)
    f.write(export_glb(mesh, include_normals=n is not None))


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


def _3mf_model(v, t) -> Iterable[str]:
    yield (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<model unit="millimeter" xml:lang="en-US" '
        'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">\n'
        '<metadata name="Application">ratess</metadata>\n'
        '<resources>\n<object id="1" type="model">\n<mesh>\n<vertices>\n'
    )
    yield from _format_rows('<vertex x="%r" y="%r" z="%r"/>\n', v)
    yield "</vertices>\n<triangles>\n"
    yield from _format_rows('<triangle v1="%d" v2="%d" v3="%d"/>\n', t)
    yield '</triangles>\n</mesh>\n</object>\n</resources>\n<build>\n<item objectid="1"/>\n</build>\n</model>\n'


def _write_3mf(f: BinaryIO, v, t) -> None:
    if np.any((t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])):
        raise InvalidInputError("3MF forbids triangles that repeat a vertex index")
    with zipfile.ZipFile(f, "w") as zf:
        for name, parts in (
            ("[Content_Types].xml", [_3MF_CONTENT_TYPES]),
            ("_rels/.rels", [_3MF_RELS]),
            ("3D/3dmodel.model", _3mf_model(v, t)),
        ):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # fixed, whatever the platform
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=False) as member:
                for text in parts:
                    member.write(text.encode("utf-8"))


def encode_mesh(vertices, triangles, *, normals=None, groups=None, fmt: str, ascii: bool = False) -> bytes:
    """The bytes :func:`write_mesh` would write for format ``fmt`` (same arguments)."""
    buf = io.BytesIO()
    _mesh_writer(vertices, triangles, normals=normals, groups=groups, fmt=fmt, ascii=ascii)(buf)
    return buf.getvalue()


def _mesh_writer(vertices, triangles, *, normals, groups, fmt, ascii) -> Callable[[BinaryIO], None]:
    """Validate everything up front and return the function that writes the bytes."""
    fmt = detect_format("", fmt) if fmt is not None else None
    if fmt is None:
        raise InvalidInputError(f"fmt is required; supported: {', '.join(FORMATS)}")
    if not isinstance(ascii, bool):
        raise InvalidInputError(f"ascii must be a bool, got {type(ascii).__name__}")
    if ascii and fmt not in _ASCII_CAPABLE:
        raise InvalidInputError(f"{fmt} has no ASCII variant (ascii=True works for {', '.join(_ASCII_CAPABLE)})")
    v, t, n = validate_mesh(vertices, triangles, normals)
    names, owner = (None, None) if groups is None else validate_groups(groups, t.shape[0])
    if fmt == "stl":
        return (lambda f: _write_stl_ascii(f, v, t)) if ascii else (lambda f: _write_stl_binary(f, v, t))
    if fmt == "obj":
        return lambda f: _write_obj(f, v, t, n, names, owner)
    if fmt == "ply":
        return (lambda f: _write_ply_ascii(f, v, t, n)) if ascii else (lambda f: _write_ply_binary(f, v, t, n))
    if fmt == "glb":
        return lambda f: _write_glb(f, v, t, n)
    return lambda f: _write_3mf(f, v, t)


def write_mesh(
    path,
    vertices,
    triangles,
    *,
    normals=None,
    groups=None,
    fmt: str | None = None,
    ascii: bool = False,
    inputs=(),
) -> Path:
    """Write one triangle mesh atomically; return the (resolved) path written.

    ``vertices (V, 3)`` float, ``triangles (F, 3)`` int (counter-clockwise seen from
    outside), ``normals (V, 3)`` or None (vertex normals, normalized on write; OBJ, PLY
    and GLB carry them), ``groups``: None or a sequence of ``(name, triangle_indices)``
    partitioning the triangles (OBJ writes a ``g`` line per group, names sanitized and
    made unique by :func:`unique_names`, UTF-8).  ``fmt`` in :data:`FORMATS`, from the
    suffix when None; ``ascii=True`` for ASCII STL or PLY.  ``inputs``: paths the output
    must not overwrite (the STEP file read).  Raises :class:`InvalidInputError` for bad
    arrays, an unknown format, a missing output folder, or an output that is one of
    ``inputs``; nothing is written then.
    """
    writer = _mesh_writer(vertices, triangles, normals=normals, groups=groups,
                          fmt=detect_format(path, fmt), ascii=ascii)
    return _atomic_write(path, writer, inputs)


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
    target = resolve_output(path, inputs)
    mode = _new_file_mode(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_folder(target.parent)
    return target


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


def collapse_float32_collisions(vertices, triangles) -> tuple[np.ndarray, np.ndarray, int]:
    """Make the vertex set injective in float32 before writing a float32 format.

    Binary STL and GLB store float32 coordinates, and readers rebuild connectivity by
    merging equal coordinates.  Two distinct vertices closer than float32 resolution
    (about 6e-8 of the coordinates' magnitude; seen where a B-rep has two vertices or
    samples a hair apart) would be merged by the reader *after* the fact, folding the
    triangles between them.  Here they are identified first — by id, so the triangles are
    consistent with what a reader rebuilds: the triangles that collapse are dropped, and
    coincident opposite pairs are removed as in the mesher.  The geometric change is
    below float32 resolution.  ``vertices (V, 3)``, ``triangles (F, 3)``; returns the
    (unchanged) vertices, the new triangles and the number of vertices identified.
    """
    from .meshing import _remove_fins

    V = np.asarray(vertices, dtype=np.float64)
    T = np.asarray(triangles, dtype=np.int64)
    if len(V) == 0:
        return V, T, 0
    _, first, inv = np.unique(V.astype(np.float32), axis=0, return_index=True, return_inverse=True)
    rep = first[inv.ravel()]
    n = int(np.count_nonzero(rep != np.arange(len(V))))
    if n == 0:
        return V, T, 0
    T2 = rep[T]
    keep = (T2[:, 0] != T2[:, 1]) & (T2[:, 1] != T2[:, 2]) & (T2[:, 0] != T2[:, 2])
    T2 = T2[keep]
    T2, _, _ = _remove_fins(T2, np.zeros(len(T2), dtype=np.int64))
    return V, T2, n
