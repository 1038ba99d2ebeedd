"""``ratess check IN.step MESH.{stl,obj,ply} --tol T``: measure a mesh against a B-rep.

Any mesh, from ratess or elsewhere: the STEP is read (:func:`ratess.occ.read.load`), its
original faces extracted (:func:`ratess.occ.topology.extract`), the mesh read with
trimesh (``process=False``: no repair, no merging; STL triangle corners, which STL
stores unshared, are merged only where their coordinates are bit-for-bit equal, which
changes no point of the surface), and :func:`ratess.verify.measure` does the two-sided
measurement.  Exit 0 when both one-sided maxima are within the tolerance, 1 when not,
2 for bad input (through ``ratess_cli.main``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from ratess.errors import InvalidInputError, ReadError

MESH_FORMATS = ("stl", "obj", "ply")
EXIT_OK = 0
EXIT_FAILED = 1


def register(sub) -> None:
    p = sub.add_parser(
        "check",
        help="measure a mesh's two-sided deviation from a STEP file",
        description="Measure the deviation of a triangle mesh from the B-rep of a STEP file in "
        "both directions (mesh to B-rep, B-rep to mesh) with exact distances to the original "
        "faces; exit 1 when it exceeds the tolerance.",
    )
    p.add_argument("input", help="STEP file (the reference B-rep)")
    p.add_argument("mesh", help="mesh to check: .stl .obj .ply, in the same units")
    tol = p.add_mutually_exclusive_group(required=True)
    tol.add_argument("--tol", type=float, help="absolute tolerance in model units")
    tol.add_argument("--tol-rel", type=float, help="tolerance relative to the bounding-box diagonal")
    p.add_argument("--units", default="mm", help="length unit the STEP is read in: mm (default), cm, m, in")
    p.add_argument("--report", help="write the measurement as JSON")
    p.set_defaults(func=run)


def load_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3) float64, triangles (F, 3) int64)`` of a mesh file.

    Raises :class:`ReadError` naming the file when it is missing, not a mesh, or has no
    triangles, and :class:`InvalidInputError` for an unsupported suffix."""
    import trimesh

    path = Path(os.fspath(path))
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in MESH_FORMATS:
        raise InvalidInputError(f"{path}: unsupported mesh format {path.suffix!r}; expected one of "
                                f"{', '.join('.' + f for f in MESH_FORMATS)}")
    if not path.is_file():
        raise ReadError(f"{path}: no such mesh file")
    try:
        tm = trimesh.load(str(path), file_type=fmt, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        raise ReadError(f"{path}: cannot read the mesh ({type(exc).__name__}: {str(exc)[:120]})") from None
    V = np.asarray(getattr(tm, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    T = np.asarray(getattr(tm, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if len(T) == 0:
        raise ReadError(f"{path}: the mesh has no triangles")
    if not np.isfinite(V).all():
        raise ReadError(f"{path}: the mesh has non-finite coordinates")
    if T.min() < 0 or T.max() >= len(V):
        raise ReadError(f"{path}: the mesh has out-of-range vertex indices")
    if fmt == "stl":
        V, T = merge_equal_vertices(V, T)
    return V, T


def merge_equal_vertices(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices with bit-for-bit equal coordinates: ``V`` (V, 3), ``T`` (F, 3) ->
    ``(V' (V', 3), T' (F, 3))`` with the same triangles, in first-occurrence order."""
    key = np.ascontiguousarray(V).view(np.dtype((np.void, V.dtype.itemsize * 3))).ravel()
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # keep first-occurrence order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return V[np.sort(first)], rank[inv.ravel()][T]


def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{float(x):.6g}" for x in p) + ")"


def _face_label(face, ext, doc) -> str:
    if face is None:
        return "?"
    name = None
    try:
        name = ext.model.faces[int(face)].name
    except (AttributeError, IndexError):
        name = None
    return f"{int(face)}" + (f" ({name})" if name else "")


def run(args: argparse.Namespace) -> int:
    from ratess.api import resolve_tolerance, tolerance_hint
    from ratess.export import atomic_write_text, resolve_output
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure

    report_path = resolve_output(args.report, inputs=(args.input, args.mesh)) if args.report else None
    V, T = load_mesh(args.mesh)  # cheap: fail on a bad mesh before reading the STEP
    doc = load(args.input, unit=args.units)
    # the model `ratess mesh` extracts (its diagonal is what tol_rel is measured on)
    ext = extract(doc, mesh_tol=tolerance_hint(doc, args.tol, args.tol_rel))
    tol = resolve_tolerance(ext.model, args.tol, args.tol_rel)
    dev = measure(ext.original_faces, V, T, tol=tol)
    passed = bool(dev.within(tol))
    status = "PASS" if passed else "FAIL"
    exact = "" if dev.mesh_to_brep_max_exact else " (screened estimate, not all points measured exactly)"
    lines = [
        f"{args.mesh}: {status}: deviation {dev.max():.4g} vs tol {tol:.4g} {doc.unit} "
        f"({len(T)} triangles, {len(ext.original_faces)} faces)",
        f"  mesh -> B-rep: max {dev.mesh_to_brep_max:.4g}{exact}, p99 {dev.mesh_to_brep_p99:.4g}, "
        f"at {_fmt_point(dev.mesh_to_brep_worst_point)} near face {_face_label(dev.mesh_to_brep_worst_face, ext, doc)}",
        f"  B-rep -> mesh: max {dev.brep_to_mesh_max:.4g}, p99 {dev.brep_to_mesh_p99:.4g}, "
        f"at {_fmt_point(dev.brep_to_mesh_worst_point)} on face {_face_label(dev.brep_to_mesh_worst_face, ext, doc)}",
    ]
    lines.append(
        f"  points: {dev.n_mesh_points} on the mesh ({dev.measured_exactly} exact OCC queries, "
        f"{dev.fast_measured} fast upper bounds, {dev.screened} screened estimates), "
        f"{dev.n_brep_points} on the B-rep"
    )
    if not passed:
        over = dev.faces_over(tol)
        lines.append(f"  {len(over)} faces over tol, worst first: {', '.join(str(f) for f in over[:10])}"
                     + (" ..." if len(over) > 10 else ""))
    print("\n".join(lines), file=sys.stderr)
    if report_path is not None:
        report = {
            "input": str(args.input),
            "mesh": str(args.mesh),
            "unit": doc.unit,
            "tol": tol,
            "passed": passed,
            "vertices": int(len(V)),
            "triangles": int(len(T)),
            "faces": len(ext.original_faces),
            "deviation": dev.to_dict(),
        }
        atomic_write_text(report_path, json.dumps(report, indent=1, ensure_ascii=False) + "\n",
                          inputs=(args.input, args.mesh))
    return EXIT_OK if passed else EXIT_FAILED
