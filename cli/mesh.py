"""``ratess mesh IN.step -o OUT.stl --tol T``: the conversion, as a thin command.

All the work is :func:`ratess.api.convert` and :func:`ratess.export.write_mesh`; this
module only parses arguments, writes the outputs atomically and chooses the exit code.
"""
from __future__ import annotations

import argparse
import json
import sys

from ratess.errors import ConversionError, InvalidInputError

FORMATS = ("stl", "obj", "ply", "glb", "3mf")


def register(sub) -> None:
    p = sub.add_parser(
        "mesh",
        help="mesh a STEP file within an absolute tolerance",
        description="Mesh a STEP file into a watertight triangle mesh whose deviation from the "
        "B-rep is certified to stay within the tolerance (both directions).",
    )
    p.add_argument("input", help="STEP file (AP203/AP214/AP242)")
    p.add_argument("-o", "--output", required=True, help="output mesh: .stl .obj .ply .glb .3mf")
    tol = p.add_mutually_exclusive_group(required=True)
    tol.add_argument("--tol", type=float, help="absolute tolerance in output units")
    tol.add_argument("--tol-rel", type=float, help="tolerance relative to the bounding-box diagonal")
    p.add_argument("--method", default="best",
                   help="surface step method: best (default), new-tw, new-t, new-w, new, cheng")
    p.add_argument("--units", default="mm", help="output length unit: mm (default), cm, m, in")
    p.add_argument("--codepage", help="decoding of raw non-ASCII bytes in the STEP's names "
                   "(UTF8, CP1251, CP1252, ...; default: UTF8 if the file is valid UTF-8, else CP1252)")
    p.add_argument("--format", choices=FORMATS, help="output format (default: from the suffix)")
    p.add_argument("--ascii", action="store_true", help="ASCII STL/PLY instead of binary")
    p.add_argument("--group", choices=("face", "solid"), default="face",
                   help="OBJ groups: one per face (default) or per solid")
    p.add_argument("--report", help="write a JSON report (per-face steps, triangles, problems)")
    p.add_argument("--check", action="store_true",
                   help="measure the written mesh against the B-rep (OCC distances, both directions); "
                   "exit 1 if the deviation exceeds the tolerance")
    p.add_argument("--allow-partial", action="store_true",
                   help="write the mesh even when some faces failed (they are listed in the report)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ratess.api import convert
    from ratess.export import (
        atomic_write_text,
        collapse_float32_collisions,
        detect_format,
        resolve_output,
        write_mesh,
    )

    # refuse bad outputs before any work is done
    out = resolve_output(args.output, inputs=(args.input,))
    report_path = resolve_output(args.report, inputs=(args.input, args.output)) if args.report else None
    try:
        conv = convert(args.input, args.tol, tol_rel=args.tol_rel, method=args.method,
                       unit=args.units, allow_partial=True, codepage=args.codepage)
    except InvalidInputError:
        raise
    res = conv.result
    report = res.to_dict()
    if report_path is not None:
        atomic_write_text(report_path, json.dumps(report, indent=1, ensure_ascii=False) + "\n",
                          inputs=(args.input,))
    if res.problems and not args.allow_partial:
        first = res.problems[0]
        more = f" (and {len(res.problems) - 1} more; see --report)" if len(res.problems) > 1 else ""
        raise ConversionError(f"{args.input}: {first}{more}")
    vertices, triangles, normals, tface = res.combined()
    if len(triangles) == 0:
        raise ConversionError(f"{args.input}: no triangles were produced")
    fmt = detect_format(out, args.format)
    colors, colored = _colors(conv, tface)
    if fmt == "glb" or (fmt == "stl" and not args.ascii):
        # float32 formats: identify vertices a reader would merge, before it does
        kept_before = len(triangles)
        vertices, triangles, merged, kept = collapse_float32_collisions(vertices, triangles, with_kept=True)
        if merged:
            tface = tface[kept]
            if colors is not None:
                colors, colored = colors[kept], colored[kept]
            print(f"note: {merged} vertices closer than float32 resolution identified before writing "
                  f"{fmt.upper()} ({kept_before - len(triangles)} collapsed triangles dropped)", file=sys.stderr)
    groups = _groups(conv, tface, args.group) if fmt == "obj" else None
    write_mesh(out, vertices, triangles, normals=normals, groups=groups, colors=colors, colored=colored,
               fmt=fmt, ascii=args.ascii, inputs=(args.input,))
    tri = len(triangles)
    side = f" (+ {out.with_suffix('.mtl').name}: colours)" if fmt == "obj" and colors is not None else ""
    print(f"{out}{side}: {tri} triangles, {len(res.bodies)} bodies, certified deviation <= "
          f"{res.bound:.4g} {res.unit} (tol {res.tol:.4g})", file=sys.stderr)
    if not args.check:
        return 0
    from ratess.verify import measure

    dev = measure(conv.extraction.original_faces, vertices, triangles, tol=res.tol)
    report["check"] = dev.to_dict()
    if report_path is not None:
        atomic_write_text(report_path, json.dumps(report, indent=1, ensure_ascii=False) + "\n",
                          inputs=(args.input,))
    ok = dev.mesh_to_brep_max <= res.tol and dev.brep_to_mesh_max <= res.tol
    print(f"check: mesh->B-rep max {dev.mesh_to_brep_max:.4g}, B-rep->mesh max {dev.brep_to_mesh_max:.4g} "
          f"({'within' if ok else 'EXCEEDS'} tol {res.tol:.4g})", file=sys.stderr)
    return 0 if ok else 1


def _colors(conv, tface):
    """Per-triangle colours ``(F, 3)`` linear RGB and ``colored (F,)`` bool: the face's
    colour, else its body's, else none; ``(None, None)`` when no triangle has a colour."""
    import numpy as np

    model = conv.model
    body_color = {}
    for b in model.bodies:
        for f in b.faces:
            body_color.setdefault(f, b.color)
    table = np.zeros((len(model.faces), 3))
    has = np.zeros(len(model.faces), dtype=bool)
    for face in model.faces:
        c = face.color if face.color is not None else body_color.get(face.index)
        if c is not None:
            table[face.index] = c
            has[face.index] = True
    if not has[tface].any():
        return None, None
    return table[tface], has[tface]


def _groups(conv, tface, mode: str):
    """OBJ groups: per face (named by the face name, else body name + face number) or per
    solid (body names)."""
    import numpy as np

    model = conv.model
    if mode == "solid":
        groups = []
        off = 0
        for b in conv.result.bodies:
            n = len(b.triangles)
            groups.append((b.name or f"body{b.index}", np.arange(off, off + n)))
            off += n
        return groups
    body_of_face = {}
    for b in model.bodies:
        for f in b.faces:
            body_of_face[f] = b
    groups = []
    order = np.argsort(tface, kind="stable")
    uniq, starts = np.unique(tface[order], return_index=True)
    ends = list(starts[1:]) + [len(order)]
    for f, s, e in zip(uniq, starts, ends):
        face = model.faces[int(f)]
        b = body_of_face.get(int(f))
        base = face.name or (f"{b.name}_face{int(f)}" if b is not None and b.name else f"face{int(f)}")
        groups.append((base, np.sort(order[s:e])))
    return groups
