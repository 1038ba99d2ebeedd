"""Know before you mesh (``ratess info``): what a model holds and, for a tolerance, how
many triangles the mesher will make — from the a-priori bounds alone, without meshing.

:func:`describe` takes a plain-data :class:`ratess.brep.Model`; nothing here imports
OCP (the CLI reads the file through :mod:`ratess.occ`).

The prediction
--------------
Per face, the mesher's own plan (:func:`ratess.meshing.plan`: the same sub-patches and
a-priori grid steps ``(du, dv)`` that :func:`ratess.meshing.tessellate` starts from)
gives the grid; the mesher then puts grid points inside the trimmed domain, samples the
boundary, and triangulates (CDT).

What is predicted is the **a-priori count**: the plan at ``lattice = 1``, i.e. the
Theorem-4 steps alone, every triangle certified by the whole-patch bound.  The mesher
itself seeds a coarser lattice (``DEFAULT_SHARES["lattice"]``) and lets the a-posteriori
certificates (bounds restricted to each triangle's box) decide where to split, so the
mesh it produces is smaller than the a-priori count by an amount no a-priori bound can
know (measured: 0.55-0.80 of it on the samples; ``docs/cli.md``).  The prediction is
therefore an upper estimate of the mesh, exact in its own terms.  For a triangulation of a domain with ``h`` holes, ``I`` interior
and ``B`` boundary vertices, Euler's formula gives exactly ``T = 2 I + B - 2 + 2 h``.
The prediction estimates the two counts:

* ``I``: the grid points inside the domain, one per grid cell of trimmed area, minus
  those the mesher leaves out within ``_GRID_GAP`` cells of the boundary:
  ``I = cells - gap * L``, where ``cells = sum over knot cells of area / (du dv)`` and
  ``L`` is the boundary length in grid units.  The area of the domain in every knot cell
  comes exactly from the boundary polygon (the pcurves sampled at fixed density, split at
  the knot lines) by the trapezoid rule: the area of the domain below ``v = V`` in a
  strip is ``-∮ min(v, V) du`` over the boundary pieces in that strip;
* ``B``: per edge, the larger of its curve's a-priori segment count and, for each face
  using it, the boundary length in that face's grid steps (the mesher spaces boundary
  samples no wider than the grid), plus the knot-line crossings; segments on degenerate
  edges (poles) are counted but their triangles, which collapse, are not.

Not modelled: the points the certificate refinement adds or saves, and the mesher's
extra boundary splits for the pcurve sliver.  ``docs/cli.md`` gives the measured ratio
predicted/actual on the samples and corpus files; ``tests/test_cli_info.py`` asserts it.

Output sizes: binary STL is exactly ``84 + 50 T`` bytes for ``T`` triangles (so the
predicted STL size is exact for the predicted ``T``); the other formats depend on the
vertex count (estimated as ``T / 2 + 2`` per closed body, Euler for genus 0) and on
number formatting, so they are estimates, marked as such.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .bezier import curve_eval
from .brep import Model
from .errors import InvalidInputError

__all__ = ["FaceInfo", "ModelInfo", "describe", "estimate_sizes"]

_SAMPLES_PER_PIECE = 48  # pcurve polyline density for the area and length estimates


@dataclass
class FaceInfo:
    """One face: its surface and patches; with a tolerance, the plan and the prediction."""

    index: int
    surface_type: str
    name: str | None
    patches: int
    degrees: list[tuple[int, int]]  # (u degree, v degree) per patch
    rational: int  # patches with non-constant weights
    loops: int
    sub_patches: int | None = None  # after the mesher's subdivision
    steps: list[tuple[float, float]] = field(default_factory=list)  # (du, dv) per sub-patch, Bézier params
    grid_cells: float | None = None  # grid cells of trimmed area
    boundary_samples: int | None = None
    triangles: int | None = None  # predicted
    problems: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "index": self.index, "surface_type": self.surface_type, "name": self.name,
            "patches": self.patches, "degrees": [list(d) for d in self.degrees], "rational": self.rational,
            "loops": self.loops, "sub_patches": self.sub_patches,
            "steps": [[float(a), float(b)] for a, b in self.steps],
            "grid_cells": self.grid_cells, "boundary_samples": self.boundary_samples,
            "predicted_triangles": self.triangles,
            "predicted_stl_bytes": None if self.triangles is None else 50 * self.triangles,
            "problems": list(self.problems),
        }


@dataclass
class ModelInfo:
    """What :func:`describe` found; :meth:`to_dict` for JSON, :meth:`to_text` for people."""

    source: str | None
    unit: str
    bodies: list[dict]
    faces: list[FaceInfo]
    bbox_min: list[float] | None  # None: no vertices and no patches
    bbox_max: list[float] | None
    diagonal: float
    tolerance: dict | None  # {"tol", "tol_rel", "diagonal"} when a tolerance was given
    method: str | None
    seconds: float = 0.0

    @property
    def surface_types(self) -> dict:
        return dict(sorted(Counter(f.surface_type for f in self.faces).items()))

    @property
    def degrees(self) -> dict:
        c = Counter(f"{a}x{b}" for f in self.faces for a, b in f.degrees)
        return dict(sorted(c.items(), key=lambda kv: tuple(int(x) for x in kv[0].split("x"))))

    @property
    def predicted_triangles(self) -> int | None:
        if self.tolerance is None:
            return None
        return int(sum(f.triangles for f in self.faces if f.triangles is not None))

    def to_dict(self) -> dict:
        out = {
            "source": self.source, "unit": self.unit,
            "bodies": self.bodies,
            "body_kinds": dict(sorted(Counter(b["kind"] for b in self.bodies).items())),
            "faces": len(self.faces),
            "surface_types": self.surface_types,
            "patches": int(sum(f.patches for f in self.faces)),
            "rational_patches": int(sum(f.rational for f in self.faces)),
            "degrees": self.degrees,
            "bbox": {"min": self.bbox_min, "max": self.bbox_max, "diagonal": self.diagonal,
                     "of": "patch control points and vertices (contains the model; tol_rel uses its diagonal)"},
            "tolerance": self.tolerance, "method": self.method, "seconds": self.seconds,
        }
        if self.tolerance is not None:
            T = self.predicted_triangles
            out["prediction"] = {
                "triangles": T,
                "sub_patches": int(sum(f.sub_patches or 0 for f in self.faces)),
                "faces_without_prediction": [f.index for f in self.faces if f.triangles is None],
                "sizes": estimate_sizes(T, sum(1 for b in self.bodies if b["faces"])),
            }
        out["face_list"] = [f.to_dict() for f in self.faces]
        return out

    def to_text(self) -> str:
        d = self.to_dict()
        lines = [f"{self.source or 'model'}  (unit {self.unit})"]
        kinds = ", ".join(f"{n} {k}{'s' if n != 1 else ''}" for k, n in d["body_kinds"].items()) or "none"
        n_copies = sum(1 for b in self.bodies if b.get("copy_of") is not None)
        placed = f"; {n_copies} placed copies of parts, meshed once" if n_copies else ""
        lines.append(f"bodies      {len(self.bodies)} ({kinds}{placed})")
        lines.append(f"faces       {len(self.faces)}: " + ", ".join(f"{n} {k}" for k, n in self.surface_types.items()))
        lines.append(f"patches     {d['patches']} Bézier, {d['rational_patches']} rational; degrees "
                     + ", ".join(f"{k}: {n}" for k, n in self.degrees.items()))
        lo, hi = self.bbox_min, self.bbox_max
        if lo is None:
            lines.append("bbox        none (no vertices, no surface patches)")
        else:
            lines.append("bbox        [" + ", ".join(f"{x:.6g}" for x in lo) + "] .. ["
                         + ", ".join(f"{x:.6g}" for x in hi) + f"]  diagonal {self.diagonal:.6g} {self.unit}")
        bad = [f for f in self.faces if f.problems]
        if bad:
            lines.append(f"notes       {len(bad)} faces, e.g. face {bad[0].index}: {bad[0].problems[0]}")
        if self.tolerance is None:
            lines.append("(give --tol or --tol-rel for the predicted triangle count and output sizes)")
            return "\n".join(lines) + "\n"
        t = self.tolerance
        if t["tol_rel"] is None:
            lines.append(f"tolerance   {t['tol']:.6g} {self.unit} (absolute); method {self.method}")
        else:
            lines.append(f"tolerance   {t['tol']:.6g} {self.unit} = {t['tol_rel']:.6g} x diagonal "
                         f"{t['diagonal']:.6g}; method {self.method}")
        p = d["prediction"]
        lines.append(f"predicted   {p['triangles']} triangles over {p['sub_patches']} sub-patches "
                     f"(a-priori count, an upper estimate: the mesher's a-posteriori certificates "
                     f"need fewer, 0.55-0.8 of it on the samples)")
        if p["faces_without_prediction"]:
            lines.append(f"            ({len(p['faces_without_prediction'])} faces cannot be planned: "
                         f"{p['faces_without_prediction'][:10]}{' ...' if len(p['faces_without_prediction']) > 10 else ''})")
        for fmt, s in p["sizes"].items():
            lines.append(f"  {fmt:<10} {s['bytes']:>12} bytes  ({'exact' if s['exact'] else 'estimate'})")
        lines.append("")
        lines.append(f"{'face':>5} {'type':<12} {'patches':>7} {'deg':>5} {'rat':>3} {'sub':>5} "
                     f"{'min du':>8} {'min dv':>8} {'cells':>9} {'bnd':>6} {'triangles':>9} {'STL bytes':>10}")
        for f in self.faces:
            deg = f"{max(a for a, _ in f.degrees)}x{max(b for _, b in f.degrees)}" if f.degrees else "-"
            du = f"{min(a for a, _ in f.steps):.3g}" if f.steps else "-"
            dv = f"{min(b for _, b in f.steps):.3g}" if f.steps else "-"
            cells = "-" if f.grid_cells is None else f"{f.grid_cells:.1f}"
            bnd = "-" if f.boundary_samples is None else str(f.boundary_samples)
            tri = "-" if f.triangles is None else str(f.triangles)
            stl = "-" if f.triangles is None else str(50 * f.triangles)
            sub = "-" if f.sub_patches is None else str(f.sub_patches)
            lines.append(f"{f.index:>5} {f.surface_type:<12} {f.patches:>7} {deg:>5} {f.rational:>3} {sub:>5} "
                         f"{du:>8} {dv:>8} {cells:>9} {bnd:>6} {tri:>9} {stl:>10}"
                         + (f"  ! {f.problems[0]}" if f.problems else ""))
        lines.append("(deg: highest u x v degree; min du, dv: smallest grid step over the sub-patches, in "
                     "Bézier parameters; cells: grid cells of trimmed area; bnd: boundary samples)")
        return "\n".join(lines) + "\n"


def estimate_sizes(triangles: int, closed_bodies: int) -> dict:
    """Bytes per output format for ``triangles`` (as written by ``ratess mesh``, with
    vertex normals where the format carries them, no colours).  Binary STL is exact;
    the rest assume ``V = T / 2 + 2 * bodies`` vertices and typical number lengths."""
    T = int(triangles)
    V = T // 2 + 2 * max(int(closed_bodies), 1)
    digits = len(str(max(V, 1)))
    return {
        "stl": {"bytes": 84 + 50 * T, "exact": True},
        "stl-ascii": {"bytes": 30 + T * (3 * 24 + 13 + 12 + 3 * (9 + 3 * 24)), "exact": False},
        # v/vn lines: ~19 characters per shortest-repr double
        "obj": {"bytes": 14 + V * 2 * (3 + 3 * 19) + T * (3 + 3 * (2 * digits + 3)), "exact": False},
        "ply": {"bytes": 260 + V * 48 + T * 13, "exact": False},
        "glb": {"bytes": 900 + V * 24 + T * 12, "exact": False},
        "3mf": {"bytes": int(0.2 * (V * 66 + T * 44)) + 700, "exact": False},  # deflate varies most
    }


# ------------------------------------------------------------------------- geometry


def _use_polyline(use) -> np.ndarray:
    """The pcurve of an edge use as ``(N, 2)`` points in loop direction, both ends
    included."""
    s = np.linspace(0.0, 1.0, _SAMPLES_PER_PIECE + 1)[:-1]
    pts = [curve_eval(piece.net, s) for piece in use.pcurve.pieces]
    pts.append(curve_eval(use.pcurve.pieces[-1].net, np.array([1.0])))
    uv = np.concatenate(pts)
    return uv[::-1] if use.reversed else uv


def _split_at_knots(a: np.ndarray, b: np.ndarray, uk: np.ndarray, vk: np.ndarray):
    """Split segments ``a -> b`` (``(S, 2)`` each) where they cross the interior knot
    lines ``u = uk`` and ``v = vk``.  Returns the pieces ``(a', b')`` (each inside one
    knot cell), the index of the segment each piece came from, and the number of
    crossings."""
    seg_ids, params = [np.arange(len(a)), np.arange(len(a))], [np.zeros(len(a)), np.ones(len(a))]
    crossings = 0
    for axis, knots in ((0, uk), (1, vk)):
        if knots.size == 0:
            continue
        lo = np.minimum(a[:, axis], b[:, axis])
        hi = np.maximum(a[:, axis], b[:, axis])
        i0 = np.searchsorted(knots, lo, side="right")
        i1 = np.searchsorted(knots, hi, side="left")
        n = np.maximum(i1 - i0, 0)
        if n.sum() == 0:
            continue
        crossings += int(n.sum())
        sid = np.repeat(np.arange(len(a)), n)
        k = knots[np.repeat(i0, n) + (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n))]
        d = b[sid, axis] - a[sid, axis]
        seg_ids.append(sid)
        params.append((k - a[sid, axis]) / d)
    sid = np.concatenate(seg_ids)
    t = np.concatenate(params)
    order = np.lexsort((t, sid))
    sid, t = sid[order], t[order]
    same = sid[1:] == sid[:-1]
    s0, t0, t1 = sid[:-1][same], t[:-1][same], t[1:][same]
    d = b[s0] - a[s0]
    return a[s0] + t0[:, None] * d, a[s0] + t1[:, None] * d, s0, crossings


def _sliver_segments(pl, use, uv: np.ndarray) -> float:
    """Segments the pcurve sliver allowance asks for on one use: per pcurve piece, the
    a-priori curve step (:func:`ratess.steps.curves.curve_step`, the same bound the edges
    use) of the piece in (u, v) for the deviation ``eps_sliver / (2 G)``, ``G`` the
    largest gradient bound of the patches the piece crosses: the mesher's condition
    ``2 h G <= eps_sliver`` with the curve's a-priori deviation bound standing in for the
    hull bulge ``h`` (which is larger, up to twice for a conic arc, while the a-priori
    bound is conservative: measured, the two roughly cancel)."""
    from .steps.curves import curve_step

    if pl.eps_sliver <= 0:
        return 0.0
    m = _SAMPLES_PER_PIECE
    pieces = use.pcurve.pieces
    total = 0.0
    for k, piece in enumerate(pieces):
        if piece.net.shape[0] <= 2:
            continue  # a line in (u, v) is its own chord
        j = (len(pieces) - 1 - k) if use.reversed else k
        seg = uv[j * m:(j + 1) * m + 1]
        patch, has = pl.cells(0.5 * (seg[:-1] + seg[1:]))
        g = np.hypot(pl.grad[patch[has], 0], pl.grad[patch[has], 1])
        if g.size == 0 or g.max() <= 0:
            continue
        st = curve_step(piece.net, pl.eps_sliver / (2.0 * float(g.max())), "new-tw")
        total += math.ceil(1.0 / st.step - 1e-12)
    return total


def _on_grid_lines(pl, pa: np.ndarray, pb: np.ndarray, patch: np.ndarray) -> np.ndarray:
    """Which boundary pieces ``pa -> pb (S, 2)`` run along a grid line of their patch
    (``u = u0 + k du`` or ``v = v0 + k dv``): the grid points on them are boundary
    points, not interior ones."""
    u0 = np.array([p.u_range[0] for p in pl.patches])[patch]
    v0 = np.array([p.v_range[0] for p in pl.patches])[patch]
    du, dv = pl.du_face[patch], pl.dv_face[patch]
    out = np.zeros(len(pa), dtype=bool)
    for axis, o, step in ((0, u0, du), (1, v0, dv)):
        k = (pa[:, axis] - o) / step
        flat = np.abs(pb[:, axis] - pa[:, axis]) <= 1e-6 * step
        out |= flat & (np.abs(k - np.rint(k)) <= 1e-6)
    return out


def _cell_areas(pa: np.ndarray, pb: np.ndarray, uk: np.ndarray, vk: np.ndarray) -> np.ndarray:
    """Signed area ``(KU-1, KV-1)`` of the region the closed polylines enclose, per knot
    cell, from pieces ``pa -> pb`` each inside one cell: in strip ``i`` the area below
    ``v = V`` is ``-∮ min(v, V) du`` (counter-clockwise loops positive)."""
    nU, nV = len(uk) - 1, len(vk) - 1
    mid = 0.5 * (pa + pb)
    du = pb[:, 0] - pa[:, 0]
    iu = np.clip(np.searchsorted(uk, mid[:, 0], side="right") - 1, 0, nU - 1)
    iv = np.clip(np.searchsorted(vk, mid[:, 1], side="right") - 1, 0, nV - 1)
    own = np.zeros((nU, nV))
    np.add.at(own, (iu, iv), du * (mid[:, 1] - vk[iv]))
    col = np.zeros((nU, nV))
    np.add.at(col, (iu, iv), du)
    above = np.cumsum(col[:, ::-1], axis=1)[:, ::-1]  # rows >= j
    above = np.concatenate([above[:, 1:], np.zeros((nU, 1))], axis=1)  # rows > j
    return -(own + above * np.diff(vk)[None, :])


# ------------------------------------------------------------------------- describe


def _bbox(model: Model) -> tuple[np.ndarray | None, np.ndarray | None]:
    pts = [v.point[None, :] for v in model.vertices]
    for f in model.faces:
        for p in f.patches:
            pts.append((p.net[..., :3] / p.net[..., 3:]).reshape(-1, 3))
    if not pts:
        return None, None
    allp = np.concatenate(pts)
    return allp.min(axis=0), allp.max(axis=0)


def _face_basics(face) -> FaceInfo:
    degrees = [(p.net.shape[0] - 1, p.net.shape[1] - 1) for p in face.patches]
    rational = 0
    for p in face.patches:
        w = p.net[..., -1]
        if np.ptp(w) > 1e-12 * np.max(np.abs(w)):
            rational += 1
    return FaceInfo(index=face.index, surface_type=face.surface_type, name=face.name,
                    patches=len(face.patches), degrees=degrees, rational=rational, loops=len(face.loops),
                    problems=list(face.problems))


def describe(model: Model, tol: float | None = None, *, tol_rel: float | None = None,
             method: str = "best") -> ModelInfo:
    """What ``model`` holds and, when ``tol`` (absolute) or ``tol_rel`` (times the
    bounding-box diagonal) is given, the mesher's plan per face and the predicted
    triangle counts (see the module docstring).  Raises :class:`InvalidInputError` for
    bad tolerances or methods."""
    from .api import resolve_tolerance
    from .instances import find_copies, reduce_model
    from .meshing import _GRID_GAP, SURFACE_METHODS, _edge_initial_params, plan

    t_start = time.perf_counter()
    if method not in SURFACE_METHODS:
        raise InvalidInputError(f"unknown method {method!r}; choose one of {', '.join(SURFACE_METHODS)}")
    lo, hi = _bbox(model)
    diag = 0.0 if lo is None else float(np.linalg.norm(hi - lo))
    faces = [_face_basics(f) for f in model.faces]
    # placed copies of one part are meshed once (ratess.instances): planned once here too
    copies = find_copies(model)
    copy_of = {c.body: c.rep for c in copies}
    bodies = [{"index": b.index, "kind": b.kind, "name": b.name, "faces": len(b.faces),
               "copy_of": copy_of.get(b.index)} for b in model.bodies]
    tolerance = None
    if tol is not None or tol_rel is not None:
        abs_tol = resolve_tolerance(model, tol, tol_rel)
        tolerance = {"tol": abs_tol, "tol_rel": None if tol_rel is None else float(tol_rel),
                     "diagonal": None if tol_rel is None else diag}
        # the a-priori count: the Theorem-4 steps alone (see the module docstring)
        if copies:
            sub, face_ids = reduce_model(model, set(copy_of))
            _predict(sub, [faces[int(f)] for f in face_ids],
                     plan(sub, abs_tol, method=method, shares={"lattice": 1.0}), _GRID_GAP, _edge_initial_params)
            for c in copies:
                for fa, fb in c.faces:
                    src, dst = faces[fa], faces[fb]
                    dst.sub_patches, dst.steps, dst.grid_cells = src.sub_patches, list(src.steps), src.grid_cells
                    dst.boundary_samples, dst.triangles, dst.problems = (src.boundary_samples, src.triangles,
                                                                         list(src.problems))
        else:
            _predict(model, faces, plan(model, abs_tol, method=method, shares={"lattice": 1.0}), _GRID_GAP,
                     _edge_initial_params)
    return ModelInfo(source=model.source, unit=model.unit, bodies=bodies, faces=faces,
                     bbox_min=None if lo is None else lo.tolist(),
                     bbox_max=None if hi is None else hi.tolist(), diagonal=diag, tolerance=tolerance,
                     method=method if tolerance is not None else None,
                     seconds=time.perf_counter() - t_start)


def _predict(model: Model, faces: list[FaceInfo], plans, gap: float, edge_initial_params) -> None:
    """Fill the plan and prediction fields of ``faces`` from the mesher's ``plans``."""
    # per use: the polyline, and its length in the face's grid steps
    uses = {}  # (face, loop, use) -> polyline
    need = {}  # edge -> samples the densest face asks for
    for pl in plans:
        fi = faces[pl.face.index]
        fi.problems = list(pl.report.problems) if not pl.ok else fi.problems
        if not pl.ok:
            continue
        # the grid comes from the seed patches, the forced samples from the knot lines
        # (they differ where the subdivision cut patches: docs/guarantee.md, section 7)
        sp = pl.seeds
        fi.sub_patches = len(sp.patches)
        fi.steps = [tuple(s) for s in sp.report.steps]
        for li, loop in enumerate(pl.face.loops):
            for ui, use in enumerate(loop.uses):
                uv = _use_polyline(use)
                a, b = uv[:-1], uv[1:]
                pa, pb, _, cross = _split_at_knots(a, b, sp.u_knots[1:-1], sp.v_knots[1:-1])
                if sp is not pl:
                    _, _, _, cross = _split_at_knots(a, b, pl.u_knots[1:-1], pl.v_knots[1:-1])
                patch, has = sp.cells(0.5 * (pa + pb))
                patch = np.where(has, patch, 0)
                d = np.abs(pb - pa)
                n = float(np.maximum(d[:, 0] / sp.du_face[patch], d[:, 1] / sp.dv_face[patch]).sum())
                n = max(n, _sliver_segments(pl, use, uv))
                uses[(pl.face.index, li, ui)] = (uv, pa, pb, patch, cross)
                need[use.edge] = max(need.get(use.edge, 0.0), n + cross)
    eps_edge = {}
    for pl in plans:
        if pl.ok:
            for loop in pl.face.loops:
                for use in loop.uses:
                    eps_edge[use.edge] = min(eps_edge.get(use.edge, math.inf), pl.report.eps_boundary)
    samples = {}
    for e, n in need.items():
        curve = len(edge_initial_params(model, e, max(eps_edge[e], 1e-300), "new-tw")) - 1
        samples[e] = max(curve, int(math.ceil(n - 1e-9)), 1)
    for pl in plans:
        if not pl.ok:
            continue
        fi = faces[pl.face.index]
        sp = pl.seeds
        pa_all, pb_all, B, B_degenerate, L, L_on = [], [], 0, 0, 0.0, 0.0
        for li, loop in enumerate(pl.face.loops):
            for ui, use in enumerate(loop.uses):
                uv, pa, pb, patch, _ = uses[(pl.face.index, li, ui)]
                pa_all.append(pa)
                pb_all.append(pb)
                d = pb - pa
                lg = np.hypot(d[:, 0] / sp.du_face[patch], d[:, 1] / sp.dv_face[patch])
                on = _on_grid_lines(sp, pa, pb, patch)
                L_on += float(lg[on].sum())
                L += float(lg[~on].sum())
                B += samples[use.edge]
                if model.edges[use.edge].degenerate:
                    B_degenerate += samples[use.edge]
        pa, pb = np.concatenate(pa_all), np.concatenate(pb_all)
        area = _cell_areas(pa, pb, sp.u_knots, sp.v_knots)
        total = area.sum()
        if total < 0:
            area = -area
        cells = float(np.where(sp.cell_has, area / (sp.du_face[sp.cell_patch] * sp.dv_face[sp.cell_patch]), 0.0).sum())
        interior = max(cells - gap * L - 0.5 * L_on, 0.0)
        holes = len(pl.face.loops) - 1
        fi.grid_cells = cells
        fi.boundary_samples = B
        fi.triangles = max(int(round(2 * interior + B - 2 + 2 * holes - B_degenerate)), 1)
