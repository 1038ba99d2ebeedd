"""The mesh stage (``ratess.meshing``): from the plain-data B-rep to certified, watertight triangle meshes.

``tessellate(model, tol)`` runs, for a :class:`ratess.brep.Model`:

1. **budget** — per face, the tolerance is split between the surface certificate, the
   pcurve/chord sliver and the measured mismatch between edge points and the surface
   (``docs/guarantee.md`` derives it);
2. **patch steps** — every Bézier patch gets ``(du, dv)`` from ``ratess.steps``;
3. **edges once** — every edge gets one parameter array (``ratess.edges``) satisfying
   its curve bound and every adjacent face (knot crossings, grid spacing, slivers);
4. **faces** — the (u, v) domain (loops from the pcurves at the shared edge
   parameters, grid points, knot-line constraints) is triangulated and refined
   (``ratess.domain``) until every triangle carries the certificate; a boundary segment
   that limits a certificate is split on the shared edge, and the faces using that edge
   are redone;
5. **bodies** — triangles are numbered with global vertex ids (model vertices, then edge
   samples, then face-interior points), so closed shells come out watertight without
   merging a single coordinate.

Nothing here imports OCP; :func:`ratess.mesh` (``ratess/api.py``) wires it to the
reader.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from dataclasses import replace as dc_replace

import numpy as np
from scipy.spatial import cKDTree

from . import domain
from .bezier import surface_derivs, surface_eval, surface_restrict, surface_split
from .brep import Face, Model, to_local
from .edges import (
    EdgeSamples,
    chord_bulge,
    evaluate,
    knot_crossings,
    merge_params,
    subdivide,
    uniform_params,
)
from .errors import ConversionError, InvalidInputError, RatessError
from .steps.curves import curve_step
from .steps.gradients import surface_gradient_bound
from .steps.surfaces import surface_bounds, surface_step
from .steps.triangles import triangle_ratio

log = logging.getLogger(__name__)

__all__ = ["BodyMesh", "FaceReport", "MeshResult", "tessellate", "SURFACE_METHODS"]

SURFACE_METHODS = ("best", "new-tw", "new-t", "new-w", "new", "cheng")

# Shares of the per-face allowance (tol minus the conversion error).  They are
# arguments of tessellate(), not global tolerances; see docs/guarantee.md.
# "grid": the grid steps are computed at this share (so that the triangles along the
# boundary, which also carry the sliver and the mismatch, are about the grid's size);
# "sliver": the allowance of the pcurve/chord sliver term.  The boundary triangles get
# what is left once the measured mismatch is taken off (see _Tessellator.set_boundary_eps).
DEFAULT_SHARES = {"grid": 0.85, "sliver": 0.1}

_MAX_SEGMENTS_PER_PIECE = 20000
# The gradient bounds of a patch are taken over its cell enlarged by this fraction on
# every side, so that a sliver hull H_k may stick out of the cell by as much (a pcurve
# tangent to a cell side always has control points slightly outside it).
_CELL_MARGIN = 0.02
_MAX_OUTER_ROUNDS = 12
_MAX_CROSSING_ROUNDS = 6
# Grid points closer than this (in grid cells) to the boundary are left out, so that no
# boundary sample gets a grid point right next to it.
_GRID_GAP = 0.3


# ------------------------------------------------------------------------------ results


@dataclass
class FaceReport:
    """What happened to one face; serializable with :meth:`to_dict`."""

    index: int
    surface_type: str
    name: str | None
    patches: int
    steps: list[tuple[float, float]]  # (du, dv) per patch, in patch parameters
    methods: list[str]
    triangles: int = 0
    certified: bool = False
    bound: float = math.inf  # the certified deviation bound reached on this face
    eps_interior: float = 0.0
    eps_boundary: float = 0.0
    sliver: float = 0.0
    mismatch: float = 0.0
    conversion_error: float = 0.0
    refinement_rounds: int = 0
    problems: list[str] = field(default_factory=list)  # the face failed or is not within tol
    notes: list[str] = field(default_factory=list)  # what extraction reported; the bound accounts for it

    def to_dict(self) -> dict:
        return {
            "index": self.index,
            "surface_type": self.surface_type,
            "name": self.name,
            "patches": self.patches,
            "steps": [[float(a), float(b)] for a, b in self.steps],
            "methods": sorted(set(self.methods)),
            "triangles": self.triangles,
            "certified": self.certified,
            "bound": _finite_or_none(self.bound),
            "eps_interior": self.eps_interior,
            "eps_boundary": self.eps_boundary,
            "sliver": self.sliver,
            "mismatch": self.mismatch,
            "conversion_error": self.conversion_error,
            "refinement_rounds": self.refinement_rounds,
            "problems": list(self.problems),
            "notes": list(self.notes),
        }


def _finite_or_none(x: float):
    return float(x) if math.isfinite(x) else None


@dataclass
class BodyMesh:
    """One output mesh: a solid, a shell or loose faces.

    ``vertices (V, 3)``, ``triangles (F, 3)`` (outward winding for solids), ``normals
    (V, 3)`` from the exact surfaces (unit, or zero where undefined), ``triangle_face
    (F,)`` the model face index of each triangle.
    """

    index: int
    kind: str
    name: str | None
    color: tuple[float, float, float] | None
    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    triangle_face: np.ndarray
    free_brep_edges: int = 0  # B-rep edges used by only one face of this body

    def to_trimesh(self):
        import trimesh

        normals = self.normals if len(self.vertices) else None
        return trimesh.Trimesh(self.vertices, self.triangles, vertex_normals=normals, process=False)


@dataclass
class MeshResult:
    """Everything :func:`tessellate` produced: per-body meshes and per-face reports."""

    tol: float
    method: str
    bodies: list[BodyMesh]
    faces: list[FaceReport]
    model_tolerance: float
    unit: str
    source: str | None
    problems: list[str]
    seconds: float = 0.0

    @property
    def bound(self) -> float:
        """The largest certified deviation bound over all meshed faces."""
        vals = [f.bound for f in self.faces if f.triangles]
        return max(vals, default=0.0)

    @property
    def certified(self) -> bool:
        return all(f.certified for f in self.faces) and not self.problems

    def combined(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """All bodies in one array set: ``vertices, triangles, normals, triangle_face``."""
        vs, ts, ns, fs = [], [], [], []
        off = 0
        for b in self.bodies:
            vs.append(b.vertices)
            ts.append(b.triangles + off)
            ns.append(b.normals)
            fs.append(b.triangle_face)
            off += len(b.vertices)
        if not vs:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        return np.concatenate(vs), np.concatenate(ts), np.concatenate(ns), np.concatenate(fs)

    def to_trimesh(self):
        import trimesh

        v, t, n, _ = self.combined()
        return trimesh.Trimesh(v, t, vertex_normals=n if len(v) else None, process=False)

    def to_dict(self) -> dict:
        tm_bodies = []
        for b in self.bodies:
            info = {"index": b.index, "kind": b.kind, "name": b.name, "color": b.color,
                    "vertices": int(len(b.vertices)), "triangles": int(len(b.triangles)),
                    "free_brep_edges": b.free_brep_edges}
            info.update(_topology_checks(b.triangles, len(b.vertices)))
            tm_bodies.append(info)
        below = self.model_tolerance > self.tol
        return {
            "tol": self.tol,
            "unit": self.unit,
            "method": self.method,
            "source": self.source,
            "certified": self.certified,
            "bound": self.bound,
            "seconds": self.seconds,
            "model_tolerance": self.model_tolerance,
            "tolerance_below_model": (
                {"requested": self.tol, "model": self.model_tolerance, "factor": self.model_tolerance / self.tol}
                if below else None
            ),
            "triangles": int(sum(len(b.triangles) for b in self.bodies)),
            "bodies": tm_bodies,
            "faces": [f.to_dict() for f in self.faces],
            "problems": list(self.problems),
        }


def _remove_fins(T: np.ndarray, TF: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Drop pairs of triangles with the same three vertex ids and opposite orientation.

    Two faces sharing an edge whose samples are nearly collinear in both parameter
    domains may each make the same sliver triangle from three consecutive samples; the
    two copies are coincident and opposite (a zero-volume fin that makes the edge
    non-manifold).  Removing both leaves the surface closed and manifold; it is done by
    vertex ids, never by coordinates.  Returns the kept triangles, their faces, and the
    number of pairs removed."""
    if len(T) == 0:
        return T, TF, 0
    srt = np.sort(T, axis=1)
    _, inv, counts = np.unique(srt, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    dup = counts[inv] == 2
    if not dup.any():
        return T, TF, 0
    # orientation parity of each triangle relative to its sorted triple
    rolled = T[:, 0] == srt[:, 0]
    even = np.where(rolled, T[:, 1] == srt[:, 1], np.where(T[:, 1] == srt[:, 0], T[:, 2] == srt[:, 1], T[:, 0] == srt[:, 1]))
    idx = np.nonzero(dup)[0]
    order = idx[np.argsort(inv[idx], kind="stable")]
    a, b = order[0::2], order[1::2]
    opposite = even[a] != even[b]
    drop = np.zeros(len(T), dtype=bool)
    drop[a[opposite]] = True
    drop[b[opposite]] = True
    return T[~drop], TF[~drop], int(opposite.sum())


def _topology_checks(tri: np.ndarray, n_vertices: int) -> dict:
    """Watertightness (every undirected edge used exactly twice) and winding consistency
    (every directed edge used once) from the connectivity alone."""
    if len(tri) == 0:
        return {"watertight": False, "winding_consistent": False, "boundary_edges": 0}
    a = tri.ravel()
    b = tri[:, [1, 2, 0]].ravel()
    und = np.unique(np.minimum(a, b) * n_vertices + np.maximum(a, b), return_counts=True)[1]
    dirk = np.unique(a * n_vertices + b, return_counts=True)[1]
    return {
        "watertight": bool(np.all(und == 2)),
        "winding_consistent": bool(np.all(dirk == 1)),
        "boundary_edges": int(np.sum(und == 1)),
    }


# ------------------------------------------------------------------------- face plans


@dataclass
class _FacePlan:
    """Per-face data the stages share: patch lookup, steps, certificate bounds."""

    face: Face
    report: FaceReport
    patches: list  # the face's patches, the outermost ones extended to cover the pcurves
    u_knots: np.ndarray  # (KU,) distinct patch boundaries
    v_knots: np.ndarray
    cell_patch: np.ndarray  # (KU-1, KV-1) int patch index; valid where cell_has
    cell_has: np.ndarray  # (KU-1, KV-1) bool
    du_face: np.ndarray  # (P,) grid step per patch in face parameters
    dv_face: np.ndarray
    D_int: np.ndarray  # (P, 3) in face parameters, at eps_interior
    s_int: np.ndarray  # (P,)
    D_bnd: np.ndarray  # (P, 3) at eps_boundary
    s_bnd: np.ndarray
    grad: np.ndarray  # (P, 2) gradient bounds in face parameters
    eps_sliver: float
    ok: bool = True

    def cells(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Patch index of each point ``uv (N, 2)`` and whether a patch covers it."""
        iu = np.clip(np.searchsorted(self.u_knots, uv[:, 0], side="right") - 1, 0, len(self.u_knots) - 2)
        iv = np.clip(np.searchsorted(self.v_knots, uv[:, 1], side="right") - 1, 0, len(self.v_knots) - 2)
        return self.cell_patch[iu, iv], self.cell_has[iu, iv]


def _predicted_cells(net: np.ndarray, eps: float, method: str) -> float:
    """Grid cells Theorem 4 predicts for a patch: a fast estimate for the subdivision
    decision only (the steps actually used come from :func:`surface_step`).  Uses the
    translated bounds and the paper's ratio rule, or the one-sided closed forms."""
    m = "new-t" if method in ("best", "new-tw", "new-t") else method
    b = surface_bounds(net, eps, m)
    Duu, Duv, Dvv, sc = b.D_uu, b.D_uv, b.D_vv, b.scale
    if Duu <= 0 and Dvv <= 0:
        du = dv = 1.0 if Duv <= 0 else math.sqrt(sc / (2.0 * Duv))
    elif Duu <= 0:
        du, dv = 1.0, (math.sqrt(Duv * Duv + Dvv * sc) - Duv) / Dvv
    elif Dvv <= 0:
        du, dv = (math.sqrt(Duv * Duv + Duu * sc) - Duv) / Duu, 1.0
    else:
        den = Duu * Dvv + Duv * math.sqrt(Duu * Dvv)
        du = math.sqrt(sc * Dvv / (2.0 * den))
        dv = math.sqrt(sc * Duu / (2.0 * den))
    return math.ceil(1.0 / min(max(du, 1e-12), 1.0)) * math.ceil(1.0 / min(max(dv, 1e-12), 1.0))


def _subdivide_patches(patches: list, eps: float, method: str, max_depth: int = 8) -> list:
    """Adaptive de Casteljau subdivision: a patch is split in half (in u or in v, whichever
    predicts fewer grid cells) while its two halves, each with its own, tighter bound,
    predict at least 10% fewer cells than the patch itself (the a-priori count makes the
    decision cheap).  The halves of a split form a full rectangle grid only if every
    patch of a column/row is split alike, which the face's cell lookup needs, so the
    splits are made on whole rows and columns of the face's patch grid: a column is split
    when the sum over its patches says so."""
    from dataclasses import replace as _rep

    def split(p, axis):
        if axis == 0:
            a, b = surface_split(p.net, 0.5, 0)
            m = 0.5 * (p.u_range[0] + p.u_range[1])
            return (_rep(p, net=a, u_range=(p.u_range[0], m)), _rep(p, net=b, u_range=(m, p.u_range[1])))
        a, b = surface_split(p.net, 0.5, 1)
        m = 0.5 * (p.v_range[0] + p.v_range[1])
        return (_rep(p, net=a, v_range=(p.v_range[0], m)), _rep(p, net=b, v_range=(m, p.v_range[1])))

    cur = list(patches)
    cost = {id(p): _predicted_cells(p.net, eps, method) for p in cur}
    for _ in range(max_depth):
        changed = False
        for axis in (0, 1):
            key = (lambda p: p.u_range) if axis == 0 else (lambda p: p.v_range)
            groups: dict = {}
            for p in cur:
                groups.setdefault(key(p), []).append(p)
            new = []
            for rng, group in groups.items():
                before = sum(cost[id(p)] for p in group)
                halves = [split(p, axis) for p in group]
                after_c = {}
                for h in halves:
                    for q in h:
                        after_c[id(q)] = _predicted_cells(q.net, eps, method)
                after = sum(after_c.values())
                if after <= 0.9 * before and before > 2:
                    for h in halves:
                        new.extend(h)
                    cost.update(after_c)
                    changed = True
                else:
                    new.extend(group)
            cur = new
        if not changed:
            break
    return cur


def _plan_face(face: Face, tol: float, method: str, shares: dict, subdivide: bool = True) -> _FacePlan:
    report = FaceReport(
        index=face.index, surface_type=face.surface_type, name=face.name,
        patches=len(face.patches), steps=[], methods=[], conversion_error=face.conversion_error,
    )
    avail = tol - face.conversion_error
    if not face.patches or not face.loops:
        report.problems.extend(face.problems)
        if not face.problems:
            report.problems.append("face has no surface patches or no boundary loops")
        return _empty_plan(face, report)
    # extraction notes (a reparameterized curve, a pcurve off its edge...) do not stop
    # the face: the mismatch they describe is measured at every sample and counted
    report.notes.extend(face.problems)
    if avail <= 0:
        report.problems.append(
            f"conversion error {face.conversion_error:.3g} exceeds the tolerance {tol:.3g}")
        return _empty_plan(face, report)
    eps_int = avail
    eps_grid = shares["grid"] * avail
    report.eps_interior = eps_int
    report.eps_boundary = eps_grid
    patches, msg = _extend_patches(face)
    if msg:
        report.problems.append(msg)
        return _empty_plan(face, report)
    if subdivide:
        patches = _subdivide_patches(patches, eps_grid, method)
    uk = np.unique(np.concatenate([[p.u_range[0], p.u_range[1]] for p in patches]))
    vk = np.unique(np.concatenate([[p.v_range[0], p.v_range[1]] for p in patches]))
    cell_patch = np.zeros((len(uk) - 1, len(vk) - 1), dtype=np.int64)
    cell_has = np.zeros_like(cell_patch, dtype=bool)
    P = len(patches)
    du = np.empty(P)
    dv = np.empty(P)
    D_int = np.empty((P, 3))
    s_int = np.empty(P)
    D_bnd = np.empty((P, 3))
    s_bnd = np.empty(P)
    grad = np.empty((P, 2))
    for i, p in enumerate(patches):
        iu = int(np.searchsorted(uk, p.u_range[0]))
        iv = int(np.searchsorted(vk, p.v_range[0]))
        cell_patch[iu, iv] = i
        cell_has[iu, iv] = True
        lu = p.u_range[1] - p.u_range[0]
        lv = p.v_range[1] - p.v_range[0]
        st = surface_step(p.net, eps_grid, method)
        report.steps.append((st.du, st.dv))
        report.methods.append(st.method)
        nu, nv = st.cells
        du[i] = lu / nu  # the grid step actually used: the cell count rounds up
        dv[i] = lv / nv
        b_int = surface_bounds(p.net, eps_int, st.method).in_face_params(p.u_range, p.v_range)
        D_int[i] = (b_int.D_uu, b_int.D_uv, b_int.D_vv)
        s_int[i] = b_int.scale
        b_bnd = st.bounds.in_face_params(p.u_range, p.v_range)
        D_bnd[i] = (b_bnd.D_uu, b_bnd.D_uv, b_bnd.D_vv)
        s_bnd[i] = b_bnd.scale
        gu, gv = surface_gradient_bound(_enlarged(p.net, _CELL_MARGIN))
        grad[i] = (gu / lu, gv / lv)
    return _FacePlan(
        face=face, report=report, patches=patches, u_knots=uk, v_knots=vk, cell_patch=cell_patch, cell_has=cell_has,
        du_face=du, dv_face=dv, D_int=D_int, s_int=s_int, D_bnd=D_bnd, s_bnd=s_bnd, grad=grad,
        eps_sliver=shares["sliver"] * avail,
    )


# How far (as a fraction of the patch size) an outermost patch may be extended, by
# polynomial extrapolation of its net, to cover pcurves that run slightly outside the
# surface's parameter range (they do, within the model's edge tolerances).
_MAX_EXTENSION = 0.25


def _extend_patches(face: Face):
    """The face's patches, with the outermost rows/columns extended (blossoming) so that
    their cells contain the convex hulls of all pcurve pieces.  Returns ``(patches,
    None)`` or ``(None, message)`` when a pcurve leaves the surface's range by more than
    :data:`_MAX_EXTENSION` or an extended weight would not be positive."""
    from dataclasses import replace as dc_replace

    from .bezier import curve_eval

    s = np.linspace(0.0, 1.0, 65)
    pts = [curve_eval(p.net, s) for loop in face.loops for use in loop.uses for p in use.pcurve.pieces]
    if not pts:
        return list(face.patches), None
    allp = np.concatenate(pts)
    lo = allp.min(axis=0)
    hi = allp.max(axis=0)
    # a row or column of patches that the boundary only grazes (it overlaps the curves'
    # range by under 1% of its size) is dropped and its neighbour extended instead: a
    # knot line a hair inside the boundary would otherwise cut every triangle there
    patches = []
    for p in face.patches:
        (a, b), (c, d) = p.u_range, p.v_range
        ou = min(b, hi[0]) - max(a, lo[0])
        ov = min(d, hi[1]) - max(c, lo[1])
        if ou >= 0.01 * (b - a) and ov >= 0.01 * (d - c):
            patches.append(p)
    if not patches:
        patches = list(face.patches)
    u0 = min(p.u_range[0] for p in patches)
    u1 = max(p.u_range[1] for p in patches)
    v0 = min(p.v_range[0] for p in patches)
    v1 = max(p.v_range[1] for p in patches)
    out = []
    for p in patches:
        (a, b), (c, d) = p.u_range, p.v_range
        lu, lv = b - a, d - c
        ea = max(a - lo[0], 0.0) if a == u0 else 0.0
        eb = max(hi[0] - b, 0.0) if b == u1 else 0.0
        ec = max(c - lo[1], 0.0) if c == v0 else 0.0
        ed = max(hi[1] - d, 0.0) if d == v1 else 0.0
        if max(ea, eb) == 0.0 and max(ec, ed) == 0.0:
            out.append(p)
            continue
        # more than the sampled overhang: the curve between samples, and the hulls of its
        # pieces once the edge sampler has split them, must fit too
        ea, eb, ec, ed = (x + 0.02 * l if x > 0 else 0.0 for x, l in ((ea, lu), (eb, lu), (ec, lv), (ed, lv)))
        if max(ea, eb) > _MAX_EXTENSION * lu or max(ec, ed) > _MAX_EXTENSION * lv:
            return None, (
                f"the boundary curves leave the surface's parameter range by more than "
                f"{_MAX_EXTENSION:.0%} of a patch (pcurves span u {lo[0]:.6g}..{hi[0]:.6g}, "
                f"v {lo[1]:.6g}..{hi[1]:.6g}; surface u {u0:.6g}..{u1:.6g}, v {v0:.6g}..{v1:.6g})")
        net = surface_restrict(p.net, -ea / lu, 1.0 + eb / lu, -ec / lv, 1.0 + ed / lv, extrapolate=True)
        if not (np.all(net[..., -1] > 0) and np.all(np.isfinite(net))):
            return None, "extending a boundary patch to cover its pcurves gives non-positive weights"
        out.append(dc_replace(p, net=net, u_range=(a - ea, b + eb), v_range=(c - ec, d + ed)))
    return out, None


def _enlarged(net: np.ndarray, margin: float) -> np.ndarray:
    """The patch's net over [-margin, 1+margin]^2 (polynomial extrapolation by
    blossoming), or the net itself when an extrapolated weight would not be positive."""
    Q = surface_restrict(net, -margin, 1.0 + margin, -margin, 1.0 + margin, extrapolate=True)
    if np.all(Q[..., -1] > 0) and np.all(np.isfinite(Q)):
        return Q
    return net


def _empty_plan(face: Face, report: FaceReport) -> _FacePlan:
    z = np.zeros(0)
    return _FacePlan(
        face=face, report=report, patches=[], u_knots=np.zeros(2), v_knots=np.zeros(2),
        cell_patch=np.zeros((1, 1), dtype=np.int64), cell_has=np.zeros((1, 1), dtype=bool),
        du_face=z, dv_face=z, D_int=np.zeros((0, 3)), s_int=z, D_bnd=np.zeros((0, 3)), s_bnd=z,
        grad=np.zeros((0, 2)), eps_sliver=0.0, ok=False,
    )


# ------------------------------------------------------------------------------ edges


def _edge_initial_params(model: Model, e: int, eps: float, method: str) -> np.ndarray:
    edge = model.edges[e]
    t0, t1 = edge.t_range
    parts = []
    if edge.curve is not None:
        for p in edge.curve.pieces:
            st = curve_step(p.net, eps, method)
            count = min(int(math.ceil(1.0 / st.step - 1e-12)), _MAX_SEGMENTS_PER_PIECE)
            parts.append(uniform_params(p.t0, p.t1, count))
    t = merge_params(parts, t0, t1)
    if model.vertices and edge.vertices[0] == edge.vertices[1] and len(t) < 4:
        t = uniform_params(t0, t1, 3)  # a closed edge needs at least three segments
    return t


def _use_params(plan: _FacePlan, pcurve, t: np.ndarray) -> np.ndarray:
    """Refine ``t`` so that the face's needs along the pcurve hold: pcurve breaks, knot
    crossings, spacing no coarser than the grid step, and the sliver allowance."""
    t0, t1 = t[0], t[-1]
    inner_u = plan.u_knots[1:-1]
    inner_v = plan.v_knots[1:-1]
    extra = [pcurve.breaks, knot_crossings(pcurve, inner_u, inner_v)]
    t = merge_params([t] + extra, t0, t1)
    for _ in range(6):
        uv = evaluate(pcurve, t)
        mid = evaluate(pcurve, 0.5 * (t[:-1] + t[1:]))
        patch, has = plan.cells(mid)
        patch = np.where(has, patch, 0)
        duv = np.abs(np.diff(uv, axis=0))
        need = np.maximum(duv[:, 0] / plan.du_face[patch], duv[:, 1] / plan.dv_face[patch])
        counts = np.ceil(need - 1e-9).astype(np.int64)
        sl, inside = _sliver(plan, pcurve, t, mid)
        counts = np.maximum(counts, np.where((sl > plan.eps_sliver) | ~inside, 2, 1))
        counts = np.clip(counts, 1, 64)
        if np.all(counts <= 1):
            break
        t = subdivide(t, counts)
    return t


def _sliver(plan: _FacePlan, pcurve, t: np.ndarray, mid: np.ndarray | None = None):
    """Sliver term of each boundary interval (docs/guarantee.md, section 4):
    ``2 h_k sqrt(G_u^2 + G_v^2)`` with ``h_k`` from :func:`ratess.edges.chord_bulge` and
    the gradient bounds of the patch holding the interval, and whether the hull ``H_k``
    lies inside that patch's cell (the bound needs it).  Returns ``(K-1,)`` float and
    ``(K-1,)`` bool."""
    if mid is None:
        mid = evaluate(pcurve, 0.5 * (t[:-1] + t[1:]))
    patch, has = plan.cells(mid)
    patch = np.where(has, patch, 0)
    h, box = chord_bulge(pcurve, t)
    iu = np.clip(np.searchsorted(plan.u_knots, mid[:, 0], side="right") - 1, 0, len(plan.u_knots) - 2)
    iv = np.clip(np.searchsorted(plan.v_knots, mid[:, 1], side="right") - 1, 0, len(plan.v_knots) - 2)
    du_cell = plan.u_knots[iu + 1] - plan.u_knots[iu]
    dv_cell = plan.v_knots[iv + 1] - plan.v_knots[iv]
    su = _CELL_MARGIN * du_cell
    sv = _CELL_MARGIN * dv_cell
    inside = (
        has
        & (box[:, 0] >= plan.u_knots[iu] - su) & (box[:, 1] <= plan.u_knots[iu + 1] + su)
        & (box[:, 2] >= plan.v_knots[iv] - sv) & (box[:, 3] <= plan.v_knots[iv + 1] + sv)
    )
    sl = 2.0 * h * np.hypot(plan.grad[patch, 0], plan.grad[patch, 1])
    # where the patch-wide gradient bound is too coarse, bound the gradient over the
    # hull's own box (the patch restricted to it): near a cone apex or a pole the
    # surface barely moves with u, and the patch-wide bound would force pointless splits
    redo = np.nonzero((sl > plan.eps_sliver) & inside & (h > 0))[0]
    for i in redo:
        p = plan.patches[patch[i]]
        g = _local_gradient(p, box[i])
        if g is not None:
            sl[i] = min(sl[i], 2.0 * h[i] * float(np.hypot(*g)))
    return sl, inside


def _local_gradient(p, box) -> tuple[float, float] | None:
    """Gradient bounds ``(G_u, G_v)`` in face parameters of patch ``p`` over the (u, v)
    box ``(umin, umax, vmin, vmax)`` (widened to a minimum size), or None if the
    restricted net is unusable."""
    lu = p.u_range[1] - p.u_range[0]
    lv = p.v_range[1] - p.v_range[0]
    a, b = to_local(np.array([box[0], box[1]]), *p.u_range)
    c, d = to_local(np.array([box[2], box[3]]), *p.v_range)
    w = 1e-6
    if b - a < w:
        a, b = a - w, b + w
    if d - c < w:
        c, d = c - w, d + w
    lo, hi = -_CELL_MARGIN, 1.0 + _CELL_MARGIN
    a, b, c, d = (float(np.clip(x, lo, hi)) for x in (a, b, c, d))
    net = surface_restrict(p.net, a, b, c, d, extrapolate=True)
    if not (np.all(net[..., -1] > 0) and np.all(np.isfinite(net))):
        return None
    gu, gv = surface_gradient_bound(net)
    return gu / ((b - a) * lu), gv / ((d - c) * lv)


# ----------------------------------------------------------------------------- faces


class _Tessellator:
    def __init__(self, model: Model, tol: float, method: str, shares: dict):
        self.model = model
        self.tol = tol
        self.method = method
        self.plans = [_plan_face(f, tol, method, shares) for f in model.faces]
        self.uses_of_edge: dict[int, list[tuple[int, int, int]]] = {}
        for f in model.faces:
            for li, loop in enumerate(f.loops):
                for ui, use in enumerate(loop.uses):
                    self.uses_of_edge.setdefault(use.edge, []).append((f.index, li, ui))
        self.edge_t: dict[int, np.ndarray] = {}

    # -- edges
    def sample_edges(self) -> None:
        for e in range(len(self.model.edges)):
            uses = self.uses_of_edge.get(e, [])
            eps = min(
                (self.plans[f].report.eps_boundary for f, _, _ in uses if self.plans[f].ok),
                default=self.tol,
            )
            t = _edge_initial_params(self.model, e, max(eps, 1e-300), "new-tw")
            for f, li, ui in uses:
                plan = self.plans[f]
                if not plan.ok:
                    continue
                use = plan.face.loops[li].uses[ui]
                t = _use_params(plan, use.pcurve, t)
            self.edge_t[e] = t

    def face_mismatch(self, plan: _FacePlan) -> float:
        """Largest |C_e(t_k) - S(pcurve(t_k))| over the face's boundary samples."""
        worst = 0.0
        for loop in plan.face.loops:
            for use in loop.uses:
                t = self.edge_t[use.edge]
                c = self.edge_points(use.edge).points
                uv = evaluate(use.pcurve, t)
                worst = max(worst, float(np.linalg.norm(c - self.surface_points(plan, uv), axis=1).max()))
        return worst

    @staticmethod
    def per_patch(plan: _FacePlan, uv: np.ndarray, fn, clip: bool = False) -> np.ndarray:
        """``fn(net, s (N,), t (N,)) -> (N, 3)`` applied to each point ``uv (N, 2)`` on the
        patch of its cell, in that patch's Bézier parameters (clipped to [0, 1] if
        ``clip``; otherwise a point just outside its cell is evaluated by extrapolation)."""
        patch, has = plan.cells(uv)
        patch = np.where(has, patch, 0)
        out = np.empty((len(uv), 3))
        for pi in np.unique(patch):
            sel = patch == pi
            p = plan.patches[pi]
            s_ = to_local(uv[sel, 0], *p.u_range)
            t_ = to_local(uv[sel, 1], *p.v_range)
            if clip:
                s_, t_ = np.clip(s_, 0.0, 1.0), np.clip(t_, 0.0, 1.0)
            out[sel] = fn(p.net, s_, t_)
        return out

    @classmethod
    def surface_points(cls, plan: _FacePlan, uv: np.ndarray) -> np.ndarray:
        """``S(uv)`` for face parameters ``uv (N, 2)``, each point on the patch of its cell."""
        return cls.per_patch(plan, uv, lambda net, s, t: surface_eval(net, s, t))

    def set_boundary_eps(self, plan: _FacePlan) -> None:
        """Give the boundary triangles what the face's allowance leaves once the sliver
        allowance and the measured vertex mismatch (with a 25% margin for samples added
        later) are taken off, but never less than a quarter of it."""
        avail = plan.report.eps_interior
        delta = self.face_mismatch(plan)
        eps_bnd = max(avail - plan.eps_sliver - 1.25 * delta, 0.25 * avail)
        plan.report.eps_boundary = eps_bnd
        for i, p in enumerate(plan.patches):
            b = surface_bounds(p.net, eps_bnd, plan.report.methods[i]).in_face_params(p.u_range, p.v_range)
            plan.D_bnd[i] = (b.D_uu, b.D_uv, b.D_vv)
            plan.s_bnd[i] = b.scale

    def split_edge(self, e: int, k: np.ndarray) -> None:
        """Insert the midpoints of intervals ``k`` of edge ``e``."""
        t = self.edge_t[e]
        mids = 0.5 * (t[k] + t[k + 1])
        self.edge_t[e] = merge_params([t, mids], t[0], t[-1])

    def edge_points(self, e: int) -> EdgeSamples:
        edge = self.model.edges[e]
        t = self.edge_t[e]
        if edge.curve is None:
            pts = np.repeat(self.model.vertices[edge.vertices[0]].point[None, :], len(t), axis=0)
        else:
            pts = evaluate(edge.curve, t)
            # the ends are the B-rep vertices themselves, shared with every other edge
            pts[0] = self.model.vertices[edge.vertices[0]].point
            pts[-1] = self.model.vertices[edge.vertices[1]].point
        return EdgeSamples(t=t, points=pts)

    # -- faces
    def boundary(self, plan: _FacePlan):
        """The boundary polylines of a face from the shared edge samples.

        Returns ``uv (B, 2)``; ``keys (B, 2)`` = (edge, sample index) naming the shared
        sample each point is; ``segments (B, 2)`` the closed loops; ``owner (B, 2)`` =
        (edge, interval index) of the segment that starts at each point."""
        uvs, keys, segs = [], [], []
        owner = []  # (edge, interval index) of the segment starting at each point
        start = 0
        for loop in plan.face.loops:
            lpts, lkeys, lown = [], [], []
            for use, rev in zip(loop.uses, self._orientations(loop)):
                t = self.edge_t[use.edge]
                K = len(t)
                idx = np.arange(K)
                uv = evaluate(use.pcurve, t)
                if rev:
                    uv = uv[::-1]
                    idx = idx[::-1]
                    own_int = idx[:-1] - 1  # the interval between samples idx[j]-1 and idx[j]
                else:
                    own_int = idx[:-1]
                lpts.append(uv[:-1])
                lkeys.append(np.stack([np.full(K - 1, use.edge), idx[:-1]], axis=1))
                lown.append(np.stack([np.full(K - 1, use.edge), own_int], axis=1))
            lp = np.concatenate(lpts)
            n = len(lp)
            uvs.append(lp)
            keys.append(np.concatenate(lkeys))
            owner.append(np.concatenate(lown))
            i = np.arange(n)
            segs.append(np.stack([start + i, start + (i + 1) % n], axis=1))
            start += n
        return np.concatenate(uvs), np.concatenate(keys), np.concatenate(segs), np.concatenate(owner)

    def _orientations(self, loop) -> list[bool]:
        """The direction to walk each use of a loop.  The B-rep's own orientation flags
        are taken unless they break the chain of (u, v) end points (seen on degenerate
        edges), in which case the direction that continues the chain wins."""
        ends = []
        for use in loop.uses:
            t0, t1 = self.model.edges[use.edge].t_range
            a, b = evaluate(use.pcurve, np.array([t0, t1]))
            ends.append((a, b))
        declared = [u.reversed for u in loop.uses]
        n = len(ends)
        if n < 2:
            return declared

        def first_last(i, rev):
            a, b = ends[i]
            return (b, a) if rev else (a, b)

        def gap(flags):
            total = 0.0
            for i in range(n):
                _, e = first_last(i, flags[i])
                s0, _ = first_last((i + 1) % n, flags[(i + 1) % n])
                total += float(np.hypot(*(e - s0)))
            return total

        best = list(declared)
        g = gap(best)
        if g == 0.0:
            return best
        for i in range(n):  # greedy single flips until no improvement
            trial = list(best)
            trial[i] = not trial[i]
            gt = gap(trial)
            if gt < g * 0.5:
                best, g = trial, gt
        return best

    def mesh_face(self, plan: _FacePlan):
        """Triangulate and certify one face.  Returns (triangulation data, boundary
        splits as (edge, interval) pairs)."""
        buv, bkeys, bsegs, bowner = self.boundary(plan)
        B = len(buv)
        if B < 3:
            raise ConversionError("boundary has fewer than three points")
        crossing = domain.crossing_segments(buv, bsegs)
        if len(crossing):
            # chords of two nearby pcurves cross: sample those edges more finely first
            own = bowner[np.unique(crossing.ravel())]
            return None, buv, bkeys, [(int(e), int(k)) for e, k in own]
        # grid points, per patch, away from the boundary
        interior = []
        for i, p in enumerate(plan.patches):
            nu = max(int(round((p.u_range[1] - p.u_range[0]) / plan.du_face[i])), 1)  # exact: du_face = lu/nu
            nv = max(int(round((p.v_range[1] - p.v_range[0]) / plan.dv_face[i])), 1)
            ul = uniform_params(p.u_range[0], p.u_range[1], nu)
            vl = uniform_params(p.v_range[0], p.v_range[1], nv)
            g = domain.grid_points(ul, vl, buv, bsegs, _GRID_GAP,
                                   scale=(1.0 / plan.du_face[i], 1.0 / plan.dv_face[i]))
            interior.append(g)
        # crossings of interior knot lines: both constraint lines pass through them, so
        # they must be vertices even when close to the boundary
        iu_k, iv_k = plan.u_knots[1:-1], plan.v_knots[1:-1]
        if iu_k.size and iv_k.size:
            kk = np.stack(np.meshgrid(iu_k, iv_k, indexing="ij"), axis=-1).reshape(-1, 2)
            kk = kk[domain.inside_domain(kk, buv, bsegs)]
            if len(kk):
                d_b = np.min(np.abs(buv[None, :, :] - kk[:, None, :]).sum(axis=2), axis=1)
                interior.append(kk[d_b > 0])
        guv = np.concatenate(interior) if interior else np.zeros((0, 2))
        if len(guv):
            guv = np.unique(guv, axis=0)
        pts = np.concatenate([buv, guv])
        segs = [bsegs]
        segs.extend(self._knot_constraints(plan, pts, buv, bsegs))
        segs = np.concatenate(segs)
        n_bseg = len(bsegs)
        # certificate: interior eps for triangles away from the boundary, boundary eps
        # for any triangle touching a boundary point

        inner_u = plan.u_knots[1:-1]
        inner_v = plan.v_knots[1:-1]
        tiny_u = 1e-9 * (plan.u_knots[-1] - plan.u_knots[0])
        tiny_v = 1e-9 * (plan.v_knots[-1] - plan.v_knots[0])

        def straddles(lo, hi, knots, tiny):
            if knots.size == 0:
                return np.zeros(lo.shape, dtype=bool)
            i = np.searchsorted(knots, lo + tiny, side="right")
            return (i < knots.size) & (knots[np.minimum(i, knots.size - 1)] < hi - tiny)

        # The triangulation runs in coordinates scaled by the face's typical grid steps,
        # so that a grid which is strongly anisotropic in (u, v) is (nearly) square there
        # and Delaunay does not fan long slivers across its rows.  Certificates are
        # computed back in face parameters.
        sc = np.array([1.0 / float(np.median(plan.du_face)), 1.0 / float(np.median(plan.dv_face))])
        btree_s = cKDTree(buv * sc)

        def ratio_fn(tri_s):
            tri_uv = tri_s / sc
            c = tri_uv.mean(axis=1)
            patch, has = plan.cells(c)
            patch = np.where(has, patch, 0)
            # a triangle across a knot line has no single patch to be certified by
            has &= ~straddles(tri_uv[:, :, 0].min(1), tri_uv[:, :, 0].max(1), inner_u, tiny_u)
            has &= ~straddles(tri_uv[:, :, 1].min(1), tri_uv[:, :, 1].max(1), inner_v, tiny_v)
            d, _ = btree_s.query(tri_s.reshape(-1, 2))
            touches = (d.reshape(-1, 3) == 0.0).any(axis=1)
            D = np.where(touches[:, None], plan.D_bnd[patch], plan.D_int[patch])
            s = np.where(touches, plan.s_bnd[patch], plan.s_int[patch])
            r = triangle_ratio(D, s, tri_uv)
            return np.where(has, r, np.inf)

        def metric_fn(c_s):
            patch, has = plan.cells(c_s / sc)
            patch = np.where(has, patch, 0)
            return np.stack([1.0 / (plan.du_face[patch] * sc[0]), 1.0 / (plan.dv_face[patch] * sc[1])], axis=1)

        ref = domain.refine(pts * sc, segs, B, ratio_fn, metric_fn, max_rounds=80, n_boundary_segments=n_bseg)
        ref = dc_replace(ref, points=ref.points / sc)
        splits = []
        if len(ref.boundary_splits):
            own = bowner[ref.boundary_splits]
            splits = [(int(e), int(k)) for e, k in own]
        return ref, buv, bkeys, splits

    def _knot_constraints(self, plan, pts, buv, bsegs):
        """Constraint polylines along interior knot lines, inside the domain: the points
        on a knot line (grid points and boundary samples at pcurve crossings), sorted
        along it, joined where the piece between two of them lies inside the domain and
        crosses no boundary segment."""
        out = []
        for axis, knots in ((0, plan.u_knots[1:-1]), (1, plan.v_knots[1:-1])):
            other = 1 - axis
            kn = plan.u_knots if axis == 0 else plan.v_knots
            scale = 1e-9 * (kn[-1] - kn[0])
            ba = buv[bsegs[:, 0]]
            bb = buv[bsegs[:, 1]]
            for k in knots:
                on = np.nonzero(np.abs(pts[:, axis] - k) <= scale)[0]
                if len(on) < 2:
                    continue
                on = on[np.argsort(pts[on, other], kind="stable")]
                a, b = on[:-1], on[1:]
                lo, hi = pts[a, other], pts[b, other]
                mid = 0.5 * (pts[a] + pts[b])
                sel = (hi > lo) & domain.inside_domain(mid, buv, bsegs)
                # boundary segments properly crossing the line u = k (ends on the line
                # within `scale` count as on it, not across)
                sa = np.where(np.abs(ba[:, axis] - k) <= scale, 0.0, np.sign(ba[:, axis] - k))
                sb = np.where(np.abs(bb[:, axis] - k) <= scale, 0.0, np.sign(bb[:, axis] - k))
                cross = sa * sb < 0
                if cross.any():
                    pa, pb = ba[cross], bb[cross]
                    x = pa[:, other] + (k - pa[:, axis]) / (pb[:, axis] - pa[:, axis]) * (pb[:, other] - pa[:, other])
                    x.sort()
                    # a crossing strictly inside (lo, hi) disqualifies the piece
                    first = np.searchsorted(x, lo, side="right")
                    sel &= ~((first < len(x)) & (x[np.minimum(first, len(x) - 1)] < hi))
                if sel.any():
                    out.append(np.stack([a[sel], b[sel]], axis=1))
        return out

    # -- the whole model
    def run(self):
        """Mesh every face; split shared edges where a face asks for it and redo the faces
        using them, until no face asks (or the rounds run out).  A face whose boundary
        keeps crossing itself stops asking after :data:`_MAX_CROSSING_ROUNDS` rounds."""
        self.sample_edges()
        for plan in self.plans:
            if plan.ok:
                self.set_boundary_eps(plan)
        pending = {p.face.index for p in self.plans if p.ok}
        results: dict[int, tuple] = {}
        crossing: dict[int, int] = {}  # face -> rounds its boundary was found crossing
        asking: set[int] = set()  # faces whose last meshing asked for edge splits
        for rnd in range(_MAX_OUTER_ROUNDS + 1):
            if not pending:
                break
            last = rnd == _MAX_OUTER_ROUNDS
            split_req: dict[int, set] = {}
            for f in sorted(pending):
                plan = self.plans[f]
                try:
                    ref, buv, bkeys, splits = self.mesh_face(plan)
                except RatessError as exc:
                    plan.report.problems.append(f"triangulation failed: {exc}")
                    plan.ok = False
                    results.pop(f, None)
                    asking.discard(f)
                    continue
                if ref is None:
                    crossing[f] = crossing.get(f, 0) + 1
                    results.pop(f, None)
                    if crossing[f] > _MAX_CROSSING_ROUNDS:
                        splits = []
                else:
                    crossing.pop(f, None)
                    results[f] = (ref, buv, bkeys)
                    plan.report.refinement_rounds += ref.rounds
                if splits and not last:
                    asking.add(f)
                    for e, k in splits:
                        split_req.setdefault(e, set()).add(k)
                elif splits:
                    asking.add(f)
                else:
                    asking.discard(f)
            pending = set()
            for e, ks in split_req.items():
                self.split_edge(e, np.array(sorted(ks)))
                pending.update(f for f, _, _ in self.uses_of_edge.get(e, []) if self.plans[f].ok)
        for f in sorted(set(crossing) | asking | pending):
            plan = self.plans[f]
            if f in crossing:
                plan.report.problems.append(
                    "the boundary crosses itself in (u, v) (pcurves that cross, or come closer than "
                    "their chords can resolve)")
            elif f in asking or f in pending:
                plan.report.problems.append(
                    "certificate not reached: boundary refinement did not converge")
        return results


# ---------------------------------------------------------------------------- assemble


def tessellate(model: Model, tol: float, *, method: str = "best", shares: dict | None = None) -> MeshResult:
    """Certified meshes of every body of ``model`` within the absolute tolerance ``tol``.

    ``method``: the surface step method (one of :data:`SURFACE_METHODS`; "best" takes,
    per patch, the proven bound that predicts the fewest triangles).  ``shares``: the
    split of the allowance, see :data:`DEFAULT_SHARES`.
    """
    t_start = time.perf_counter()
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise InvalidInputError(f"tolerance must be a positive number, got {tol!r}")
    if method not in SURFACE_METHODS:
        raise InvalidInputError(f"unknown method {method!r}; choose one of {', '.join(SURFACE_METHODS)}")
    shares = dict(DEFAULT_SHARES, **(shares or {}))
    tess = _Tessellator(model, float(tol), method, shares)
    results = tess.run()

    # global vertex ids: model vertices, then edge samples, then face interiors
    V0 = len(model.vertices)
    points = [np.array([v.point for v in model.vertices]).reshape(-1, 3)]
    edge_base: dict[int, int] = {}
    edge_samples: dict[int, EdgeSamples] = {}
    nxt = V0
    for e, edge in enumerate(model.edges):
        if e not in tess.edge_t:
            continue
        s = tess.edge_points(e)
        edge_samples[e] = s
        edge_base[e] = nxt
        K = len(s.t)
        if edge.curve is not None and K > 2:
            points.append(s.points[1:-1])
            nxt += K - 2

    n_e = len(model.edges)
    e_v0 = np.array([e.vertices[0] for e in model.edges], dtype=np.int64).reshape(n_e)
    e_v1 = np.array([e.vertices[1] for e in model.edges], dtype=np.int64).reshape(n_e)
    e_deg = np.array([e.curve is None for e in model.edges], dtype=bool).reshape(n_e)
    e_K = np.array([len(tess.edge_t.get(i, ())) for i in range(n_e)], dtype=np.int64).reshape(n_e)
    e_base = np.array([edge_base.get(i, 0) for i in range(n_e)], dtype=np.int64).reshape(n_e)

    def key_to_id(keys: np.ndarray) -> np.ndarray:
        """Global vertex id of each shared sample ``keys (B, 2)`` = (edge, sample)."""
        e, k = keys[:, 0], keys[:, 1]
        out = e_base[e] + k - 1
        out = np.where(k == e_K[e] - 1, e_v1[e], out)
        return np.where(e_deg[e] | (k == 0), e_v0[e], out)

    face_tris: dict[int, np.ndarray] = {}
    normals_acc: dict[int, np.ndarray] = {}
    for f, (ref, buv, bkeys) in sorted(results.items()):
        plan = tess.plans[f]
        face = plan.face
        B = len(buv)
        bid = key_to_id(bkeys)
        # representatives: duplicates in uv collapse to the smallest index
        npts = len(ref.points)
        ids = np.empty(npts, dtype=np.int64)
        ids[:B] = bid
        inner_uv = ref.points[B:]
        ids[B:] = nxt + np.arange(npts - B)
        if len(inner_uv):
            points.append(tess.surface_points(plan, inner_uv))
            nxt += len(inner_uv)
        # triangles reference representative points only (duplicates in uv resolved); two
        # distinct shared samples at one (u, v) would leave a crack: report it
        vm = ref.vertex_map[:B]
        merged = np.nonzero((vm != np.arange(B)) & (bid[vm] != bid))[0]
        if len(merged):
            plan.report.problems.append(
                f"{len(merged)} boundary samples coincide in (u, v) with other, distinct samples "
                f"(first at u, v = {buv[merged[0]][0]:.9g}, {buv[merged[0]][1]:.9g}); the mesh may have a crack there")
        tri = ids[ref.triangles]
        if face.reversed:
            tri = tri[:, ::-1]
        keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
        tri = tri[keep]
        face_tris[f] = tri
        plan.report.triangles = int(len(tri))
        plan.report.certified = bool(ref.certified)
        # vertex normals from the exact surface at every face point
        def cross_uv(net, s_, t_):
            d = surface_derivs(net, s_, t_)
            return np.cross(d[1], d[2])

        nrm = tess.per_patch(plan, ref.points, cross_uv, clip=True)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0)
        if face.reversed:
            nrm = -nrm
        normals_acc[f] = (ids, nrm)

    allp = np.concatenate(points) if points else np.zeros((0, 3))
    # mismatch between shared edge points and this face's surface, and the final bounds
    for f, (ref, buv, bkeys) in results.items():
        plan = tess.plans[f]
        face = plan.face
        mismatch = tess.face_mismatch(plan)
        sliver = 0.0
        for loop in face.loops:
            for use in loop.uses:
                sl, inside = _sliver(plan, use.pcurve, tess.edge_t[use.edge])
                if len(sl):
                    sliver = max(sliver, float(sl.max()))
                if not inside.all():
                    sliver = math.inf  # the sliver bound does not apply: not certified
        rep = plan.report
        rep.mismatch = mismatch
        rep.sliver = sliver
        bound = max(rep.eps_interior, rep.eps_boundary + sliver + mismatch) + face.conversion_error
        rep.bound = bound if rep.certified else math.inf
        if rep.certified and bound > tol * (1 + 1e-9):
            rep.problems.append(
                f"certified bound {bound:.4g} exceeds the tolerance {tol:.4g}: the model's own "
                f"edge/surface mismatch is {mismatch:.3g} and the pcurve sliver {sliver:.3g}")
        if not rep.certified and not rep.problems:
            rep.problems.append("refinement stopped before every triangle was certified")

    normals = np.zeros_like(allp)
    for ids, nrm in normals_acc.values():
        np.add.at(normals, ids, nrm)
    ln = np.linalg.norm(normals, axis=1, keepdims=True)
    zero = ~(ln[:, 0] > 0)
    if zero.any() and face_tris:
        # at a surface singularity (a pole, a collapsed edge) the surface normal vanishes:
        # there the vertex normal is the area-weighted normal of its triangles (outward
        # winding already applied); normals are shading data, outside the guarantee
        tri = np.concatenate(list(face_tris.values()))
        tri = tri[zero[tri].any(axis=1)]  # (S, 3) triangles with a corner to fix
        a = allp[tri]
        fn = np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0])  # (S, 3) area-weighted
        corner = zero[tri]  # (S, 3) which corners receive it
        np.add.at(normals, tri[corner], np.repeat(fn, 3, axis=0)[corner.ravel()])
        ln = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(ln > 0, normals / np.where(ln > 0, ln, 1.0), 0.0)

    bodies = []
    for body in model.bodies:
        tris = [face_tris[f] for f in body.faces if f in face_tris]
        tface = [np.full(len(face_tris[f]), f) for f in body.faces if f in face_tris]
        if tris:
            T = np.concatenate(tris)
            TF = np.concatenate(tface)
        else:
            T = np.zeros((0, 3), dtype=np.int64)
            TF = np.zeros(0, dtype=np.int64)
        T, TF, fins = _remove_fins(T, TF)
        if fins:
            log.debug("body %d: removed %d coincident opposite triangle pairs", body.index, fins)
        used, inv = np.unique(T.ravel(), return_inverse=True)
        uses: dict[int, int] = {}
        for f in body.faces:
            for loop in model.faces[f].loops:
                for use in loop.uses:
                    uses[use.edge] = uses.get(use.edge, 0) + 1
        free = sum(1 for e, n in uses.items() if n == 1 and not model.edges[e].degenerate)
        bodies.append(BodyMesh(
            free_brep_edges=free,
            index=body.index, kind=body.kind, name=body.name, color=body.color,
            vertices=allp[used], triangles=inv.reshape(-1, 3).astype(np.int64),
            normals=normals[used], triangle_face=TF.astype(np.int64),
        ))
    problems = list(model.problems)
    for p in tess.plans:
        for msg in p.report.problems:
            problems.append(f"face {p.face.index} ({p.face.surface_type}): {msg}")
    return MeshResult(
        tol=float(tol), method=method, bodies=bodies, faces=[p.report for p in tess.plans],
        model_tolerance=model.max_tolerance, unit=model.unit, source=model.source,
        problems=problems, seconds=time.perf_counter() - t_start,
    )
