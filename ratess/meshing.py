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
import operator
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from dataclasses import replace as dc_replace

import numpy as np

from . import domain, repair
from .parallel import Team, fork_map, pausing_collector, resolve_workers
from .bezier import _decasteljau_split, _surface_points_numpy, _surface_restrict_many, _uclip, surface_derivs, surface_first_derivs_many, surface_points_many, surface_restrict
from .brep import Face, Model, to_local
from .instances import find_copies, place_points, reduce_model, reserve, rounding_allowance
from .edges import (
    EdgeSamples,
    _max_distances_to_segments,
    chord_bulge,
    evaluate,
    join_moved_ends,
    knot_crossings,
    knot_crossings_many,
    merge_params,
    subdivide,
    uniform_params,
)
from .bezier import _blossom_restrict_many
from .conics import chord_and_conic_bulge, conic_chord_distance
from .errors import ConversionError, InvalidInputError, RatessError
from .steps.curves import _new_tw_step, curve_step
from .steps.gradients import _gradient_bounds_unchecked, surface_gradient_bounds_many
from .steps.surfaces import BEST_CANDIDATES, surface_bounds, surface_bounds_many, surface_step, surface_steps_many
from .steps.extrusion import ruled_axis, ruled_axis_many, ruled_ratio, ruled_ratio_sets
from .native import arc_bulge
from .native import cell_net as native_cell_net
from .steps.revolution import KINDS, expected_net, matches_many, revolution_bounds, revolution_ratio
from .steps.triangles import triangle_ratio

try:  # the edge seed's compiled loop (setup.py; optional: else the numpy code below)
    from ._cedges import edge_seed as _compiled_seed
    from ._cedges import max_rows as _cedges_max_rows
    from ._cedges import use_round as _compiled_round

    _CEDGES_ROWS = _cedges_max_rows()
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_seed = _compiled_round = None
    _CEDGES_ROWS = 0
try:  # the certificate's cell lookups in C (ratess/_cdomain.pyx; optional: else _cell_bounds_numpy)
    from ._cdomain import cell_bounds as _compiled_cell_bounds
    from ._cdomain import seed_bounds as _compiled_seed_bounds
    from ._cdomain import boundary_columns as _compiled_boundary_columns
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_cell_bounds = _compiled_seed_bounds = _compiled_boundary_columns = None

log = logging.getLogger(__name__)

__all__ = ["BodyMesh", "FaceReport", "MeshResult", "plan", "tessellate", "SURFACE_METHODS"]

SURFACE_METHODS = ("best", "new-tw", "new-t", "new-w", "new", "cheng")

# Shares of the per-face allowance (tol minus the conversion error).  They are
# arguments of tessellate(), not global tolerances; see docs/guarantee.md.
# "grid": the grid steps are computed at this share (so that the triangles along the
# boundary, which also carry the sliver and the mismatch, are about the grid's size);
# "sliver": the allowance of the pcurve/chord sliver term.  The boundary triangles get
# what is left once the measured mismatch is taken off (see _Tessellator.set_boundary_eps).
# Two mesher options ride along in the same dict (they are not tolerances):
# "lattice": the a-priori grid steps are multiplied by this factor (the grid only seeds
# the triangulation; refinement splits what the certificate rejects; 1.75 since session
# 13, 2.0 before: the same triangles over the benchmark's 64 rows, 8 % less time, because
# the degree-12 nets of parts kept in their own parameters have tight bounds, on which
# twice the rule's step failed every lattice triangle; docs/benchmarks.md); "restricted":
# triangles the patch-wide bounds reject are certified with the bounds of the patch
# restricted to the triangle's parameter box (docs/guarantee.md, section 7).
# "ruled": triangles of ruled patches (cylinders, cones, extrusions) may also be
# certified with the linear interpolant (ratess.steps.extrusion), and those patches are
# seeded from that certificate; "ruled_sliver": the sliver share of a face all of whose
# patches are ruled (its boundary triangles are certified close to the truth, so the
# curved pcurves of cones can take more of the budget).
# "edge_spacing": samples of edges whose faces are all flat or ruled are made no coarser
# than the grid step divided by this (0: no such requirement; the boundary triangles ask
# for the splits they need, session 4; other edges always keep the requirement);
# "ruled_whole": faces all of whose patches are ruled are not subdivided (off: measured
# mixed, docs/benchmarks.md "Lever 3, session 4").
# "conic_seed": conic pieces of 3D curves are seeded by their exact chord distance;
# "fill_gaps": the faces' mandatory edge samples replace seed samples (_fill_gaps).
DEFAULT_SHARES = {"grid": 0.85, "sliver": 0.1, "lattice": 1.75, "restricted": True,
                  "ruled": True, "ruled_sliver": 0.35, "edge_spacing": 0.0, "ruled_whole": False,
                  "conic_seed": True, "fill_gaps": True, "revolution": True}

_MAX_SEGMENTS_PER_PIECE = 20000
# The gradient bounds of a patch are taken over its cell enlarged by this fraction on
# every side, so that a sliver hull H_k may stick out of the cell by as much (a pcurve
# tangent to a cell side always has control points slightly outside it).
_CELL_MARGIN = 0.02
_MAX_OUTER_ROUNDS = 12
# in the outer rounds but the last, a face's refinement stops once a boundary split is
# pending and a round would add fewer points than this share (domain.refine's
# boundary_tail): the face is redone after the split anyway
_BOUNDARY_TAIL = 0.01
# below these counts the stages run in one process: the forks would not pay (measured
# on the 2-core machine: models of 17-46 faces 0.7-1.07x, of 82-160 faces 1.17-1.37x;
# docs/benchmarks.md, "Lever 5 (time), session 6: worker processes")
_PARALLEL_MIN_EDGES = 160
_PARALLEL_MIN_FACES = 64
# a model of at least this many faces is tessellated by a team of processes
# (ratess.parallel.Team, forked once: session 14), whose maps split from this many items
# on (a map costs an exchange there, not a fork; docs/benchmarks.md, "Session 14")
_TEAM_MIN_FACES = 32
# a conversion (ratess.api.convert) of a model of this many faces or more, and fewer than
# the extraction's own fork threshold (ratess.occ.topology._PARALLEL_EXTRACT_FACES),
# forms its team at the extraction, which then runs on it (session 20: at 32, the 42
# faces of assembly.step took 1.2x the time they take without a team; the files of
# 78-99 faces took 0.80-0.89x their time without one)
_CONVERSION_TEAM_MIN_FACES = 64
_TEAM_MIN_ITEMS = 8
# the edges are sampled in about this many chunks per process when they are sampled in
# parallel (each chunk finds its own uses' knot crossings: session 18)
_EDGE_CHUNKS_PER_WORKER = 8
_MAX_CROSSING_ROUNDS = 6
# After this many rounds of a face's boundary crossing itself (edge splits did not
# separate the chords), the (u, v) of the samples of the edges involved are re-derived
# by projecting their 3D points onto the surface; after _UNTANGLE_AFTER rounds, a loop
# that still crosses is untangled by moving its samples (ratess.repair,
# docs/guarantee.md section 7).
_PROJECT_AFTER = 2
_UNTANGLE_AFTER = 4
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
    # body index -> the body whose mesh it is, moved (placed copies of one part; see
    # ratess.instances): these bodies were not meshed on their own
    copies: dict[int, int] = field(default_factory=dict)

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

    def vertex_body(self) -> np.ndarray:
        """``(V,)`` int64: the body index (into :attr:`bodies`) of each vertex of :meth:`combined`.

        Vertices never cross bodies; steps that identify vertices afterwards (such as
        :func:`ratess.export.collapse_float32_collisions`) must stay within one body, or
        two touching bodies would be sewn together where they touch.
        """
        counts = [len(b.vertices) for b in self.bodies]
        return np.repeat(np.arange(len(counts), dtype=np.int64), counts)

    def to_trimesh(self):
        import trimesh

        v, t, n, _ = self.combined()
        return trimesh.Trimesh(v, t, vertex_normals=n if len(v) else None, process=False)

    def to_dict(self) -> dict:
        tm_bodies = []
        for b in self.bodies:
            info = {"index": b.index, "kind": b.kind, "name": b.name, "color": b.color,
                    "vertices": int(len(b.vertices)), "triangles": int(len(b.triangles)),
                    "free_brep_edges": b.free_brep_edges, "copy_of": self.copies.get(b.index)}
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
    flat: bool = False  # the whole face is certified at a small share of its allowance
    ruled: dict = field(default_factory=dict)  # patch -> (axis, zeta) of its ruled certificate (_plan_ruled)
    # the seed layer (docs/guarantee.md, section 7, "Seed sub-patches"): the plan of the
    # face's adaptively subdivided patches, for grid steps and tighter patch-wide bounds
    # only; its cut lines are not knot lines.  None: the patches are their own seeds.
    seed: "_FacePlan | None" = None
    # patch -> (R, r, u span, v span, zeta, kind) of its exact-derivative certificate
    # (tori, spheres, cylinders, cones: _plan_revolution)
    revolution: dict = field(default_factory=dict)
    # (seed, du_face, dv_face) before _plan_revolution replaced them: restored once when
    # the face's triangulation fails with the coarser seeds
    seed_backup: tuple | None = None
    # (face, {(loop, use): (h_max, h_max0, off)}): :func:`_use_bulge` of the face's uses
    # (their pcurves' geometry only), filled on demand
    use_bulge_memo: tuple | None = field(default=None, repr=False, compare=False)
    # (the nets, :func:`_patch_table` of them), filled on demand
    patch_table_memo: tuple | None = field(default=None, repr=False, compare=False)
    # (the lookup tables, :func:`_c_arrays` of them), filled on demand
    c_arrays_memo: tuple | None = field(default=None, repr=False, compare=False)
    # (revolution, :func:`_revolution_table` of it), filled on demand
    revolution_memo: tuple | None = field(default=None, repr=False, compare=False)

    @property
    def seeds(self) -> "_FacePlan":
        """The plan whose patches give the grid steps: :attr:`seed`, or the plan itself."""
        return self if self.seed is None else self.seed

    def cells(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Patch index of each point ``uv (N, 2)`` and whether a patch covers it."""
        iu = _uclip(self.u_knots.searchsorted(uv[:, 0], side="right") - 1, 0, len(self.u_knots) - 2)
        iv = _uclip(self.v_knots.searchsorted(uv[:, 1], side="right") - 1, 0, len(self.v_knots) - 2)
        return self.cell_patch[iu, iv], self.cell_has[iu, iv]


def _by_shape(nets: list):
    """Group nets of equal shape for batched bounds: yields ``(indices (G,), stack (G, ...))``."""
    groups: dict = {}
    for i, n in enumerate(nets):
        groups.setdefault(n.shape, []).append(i)
    for idx in groups.values():
        stack = np.concatenate([nets[i] for i in idx]).reshape(len(idx), *nets[idx[0]].shape)
        yield np.array(idx, dtype=np.int64), stack  # (np.stack's values, without its per-array checks)


def _bounds_many(nets: list, eps, method: str):
    """``(D (K, 3), scale (K,))`` of :func:`surface_bounds` for every net of the list (in
    patch parameters), batched over nets of one shape.  ``eps``: float or ``(K,)`` (one
    per net: nets of several faces in one batch)."""
    K = len(nets)
    D = np.zeros((K, 3))
    sc = np.zeros(K)
    eps_k = np.broadcast_to(np.asarray(eps, dtype=np.float64), (K,))
    if method in BEST_CANDIDATES:
        for idx, stack in _by_shape(nets):
            b = surface_bounds_many(stack, eps_k[idx], method)
            D[idx] = b["D"]
            sc[idx] = b["scale"]
        return D, sc
    for i, n in enumerate(nets):
        b = surface_bounds(n, float(eps_k[i]), method)
        D[i] = (b.D_uu, b.D_uv, b.D_vv)
        sc[i] = b.scale
    return D, sc


def _predicted_cells(nets: list, eps, method: str) -> np.ndarray:
    """Grid cells Theorem 4 predicts for each patch of ``nets``: a fast estimate for the
    subdivision decision only (the steps actually used come from :func:`surface_step`).
    Uses the translated bounds and the paper's ratio rule, or the one-sided closed forms.
    Returns ``(K,)`` float (integer values)."""
    m = "new-t" if method in ("best", "new-tw", "new-t") else method
    D, sc = _bounds_many(nets, eps, m)
    du, dv = _rule_steps(D, sc)
    du = np.minimum(np.maximum(du, 1e-12), 1.0)
    dv = np.minimum(np.maximum(dv, 1e-12), 1.0)
    return np.ceil(1.0 / du) * np.ceil(1.0 / dv)


def _rule_steps(D: np.ndarray, sc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's ratio rule (or the one-sided closed forms) for the quadratic form
    ``D (K, 3)`` at right-hand side ``sc (K,)``: unclipped steps ``(du, dv)`` over the
    unit square (NaN where the form gives none)."""
    Duu, Duv, Dvv = D[:, 0], D[:, 1], D[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        nu_, nv_ = Duu <= 0, Dvv <= 0
        both = np.where(Duv <= 0, 1.0, np.sqrt(sc / (2.0 * Duv)))
        den = Duu * Dvv + Duv * np.sqrt(Duu * Dvv)
        du = np.where(nu_ & nv_, both, np.where(nu_, 1.0, np.where(
            nv_, (np.sqrt(Duv * Duv + Duu * sc) - Duv) / Duu, np.sqrt(sc * Dvv / (2.0 * den)))))
        dv = np.where(nu_ & nv_, both, np.where(nv_, 1.0, np.where(
            nu_, (np.sqrt(Duv * Duv + Dvv * sc) - Duv) / Dvv, np.sqrt(sc * Duu / (2.0 * den)))))
    return du, dv


def _split_many(nets: list, axis: int) -> tuple[list, list]:
    """De Casteljau halves (at 1/2, along ``axis``) of every net, batched by shape."""
    lo: list = [None] * len(nets)
    hi: list = [None] * len(nets)
    for idx, stack in _by_shape(nets):
        moved = np.moveaxis(stack, axis + 1, 0)  # the split axis first, the rest ride along
        a, b = _decasteljau_split(moved, 0.5)
        a = np.ascontiguousarray(np.moveaxis(a, 0, axis + 1))
        b = np.ascontiguousarray(np.moveaxis(b, 0, axis + 1))
        for j, i in enumerate(idx):
            lo[i], hi[i] = a[j], b[j]
    return lo, hi


def _subdivide_patches(patches: list, eps: float, method: str, max_depth: int = 8) -> list:
    """Adaptive de Casteljau subdivision: a patch is split in half (in u or in v, whichever
    predicts fewer grid cells) while its two halves, each with its own, tighter bound,
    predict at least 10% fewer cells than the patch itself (the a-priori count makes the
    decision cheap).  The halves of a split form a full rectangle grid only if every
    patch of a column/row is split alike, which the face's cell lookup needs, so the
    splits are made on whole rows and columns of the face's patch grid: a column is split
    when the sum over its patches says so.  The bounds of all patches (and halves) are
    computed in batches (:func:`ratess.steps.surfaces.surface_bounds_many`)."""
    return _subdivide_patches_many([patches], [eps], method, max_depth)[0]


def _subdivide_patches_many(faces: list, eps: list, method: str, max_depth: int = 8) -> list:
    """:func:`_subdivide_patches` of several faces at once (``faces``: one list of patches
    per face, ``eps``: one tolerance per face): the faces run the same rounds in
    lockstep, and each round splits and bounds the patches of every face still
    subdividing in one batch.  The decisions are taken per face, from per-patch values
    that do not depend on the batch, so each face gets what a call of its own gives."""
    from dataclasses import replace as _rep

    cur = [list(p) for p in faces]
    allp = [p for ps in cur for p in ps]
    eps_all = np.concatenate([np.full(len(ps), e, dtype=np.float64) for ps, e in zip(cur, eps)] + [np.zeros(0)])
    c_all = _predicted_cells([p.net for p in allp], eps_all, method)
    cost = []
    pos = 0
    for ps in cur:
        cost.append(c_all[pos:pos + len(ps)])
        pos += len(ps)
    active = [i for i, ps in enumerate(cur) if ps]
    for _ in range(max_depth):
        changed = {i: False for i in active}
        for axis in (0, 1):
            if not active:
                break
            key = (lambda p: p.u_range) if axis == 0 else (lambda p: p.v_range)
            nets = [p.net for i in active for p in cur[i]]
            e_rows = np.concatenate([np.full(len(cur[i]), eps[i], dtype=np.float64) for i in active])
            lo_all, hi_all = _split_many(nets, axis)
            c_lo_all = _predicted_cells(lo_all, e_rows, method)
            c_hi_all = _predicted_cells(hi_all, e_rows, method)
            pos = 0
            for fi in active:
                ps = cur[fi]
                n_ = len(ps)
                lo_nets, hi_nets = lo_all[pos:pos + n_], hi_all[pos:pos + n_]
                c_lo, c_hi = c_lo_all[pos:pos + n_], c_hi_all[pos:pos + n_]
                pos += n_
                groups: dict = {}
                for i, p in enumerate(ps):
                    groups.setdefault(key(p), []).append(i)
                new, new_cost = [], []
                for rng, group in groups.items():
                    before = float(cost[fi][group].sum())
                    after = float(c_lo[group].sum() + c_hi[group].sum())
                    if after <= 0.9 * before and before > 2:
                        for i in group:
                            p = ps[i]
                            if axis == 0:
                                m = 0.5 * (p.u_range[0] + p.u_range[1])
                                new.append(_rep(p, net=lo_nets[i], u_range=(p.u_range[0], m)))
                                new.append(_rep(p, net=hi_nets[i], u_range=(m, p.u_range[1])))
                            else:
                                m = 0.5 * (p.v_range[0] + p.v_range[1])
                                new.append(_rep(p, net=lo_nets[i], v_range=(p.v_range[0], m)))
                                new.append(_rep(p, net=hi_nets[i], v_range=(m, p.v_range[1])))
                            new_cost.extend([c_lo[i], c_hi[i]])
                        changed[fi] = True
                    else:
                        new.extend(ps[i] for i in group)
                        new_cost.extend(cost[fi][group])
                cur[fi] = new
                cost[fi] = np.array(new_cost, dtype=np.float64)
        active = [i for i in active if changed[i]]
        if not active:
            break
    return cur


def _all_ruled(patches: list, eps_grid: float) -> bool:
    """Whether every patch of a face is ruled in the sense of :func:`_plan_ruled`
    (degree one along one parameter with equal row weights, within rounding small
    against ``eps_grid``)."""
    for p in patches:
        r = ruled_axis(p.net)
        if r is None or 2.0 * r[1] >= eps_grid:
            return False
    return bool(patches)


def _plan_face(face: Face, tol: float, method: str, shares: dict, subdivide: bool = True) -> _FacePlan:
    return _plan_faces([face], tol, method, shares, subdivide)[0]


def _plan_faces(faces: list, tol: float, method: str, shares: dict, subdivide: bool = True,
                extended: dict | None = None, only_cut: bool = False) -> list:
    """The plan of every face of ``faces``: sub-patches, grid steps and bounds.  The
    per-patch work (subdivision, steps, bounds, gradient bounds) runs in batches over
    the patches of all faces (each row of a batch depends on its own patch and
    tolerance only, so every plan is the one a face planned alone gets).
    ``extended``: a dict (face position -> :func:`_extend_patches` of that face) shared
    by calls on the same ``faces``, filled here for the faces that need it and lack it
    (:func:`_extend_patches_many`; the result is pure in the face, and no stage
    modifies a patch).  ``only_cut`` (with ``subdivide``): only the faces whose
    subdivision cut a patch are planned, the others' entries are None (the plans of
    faces that cannot be planned are there as always)."""
    plans: list = [None] * len(faces)
    todo = []  # (face position, report, patches, eps_int, eps_grid)
    extended = {} if extended is None else extended
    need = [fi for fi, face in enumerate(faces)
            if fi not in extended and face.patches and face.loops and tol - face.conversion_error > 0]
    extended.update(zip(need, _extend_patches_many([faces[fi] for fi in need])))
    for fi, face in enumerate(faces):
        report = FaceReport(
            index=face.index, surface_type=face.surface_type, name=face.name,
            patches=len(face.patches), steps=[], methods=[], conversion_error=face.conversion_error,
        )
        avail = tol - face.conversion_error
        if not face.patches or not face.loops:
            report.problems.extend(face.problems)
            if not face.problems:
                report.problems.append("face has no surface patches or no boundary loops")
            plans[fi] = _empty_plan(face, report)
            continue
        # extraction notes (a reparameterized curve, a pcurve off its edge...) do not stop
        # the face: the mismatch they describe is measured at every sample and counted
        report.notes.extend(face.problems)
        if avail <= 0:
            report.problems.append(
                f"conversion error {face.conversion_error:.3g} exceeds the tolerance {tol:.3g}")
            plans[fi] = _empty_plan(face, report)
            continue
        eps_int = avail
        eps_grid = shares["grid"] * avail
        report.eps_interior = eps_int
        report.eps_boundary = eps_grid
        patches, msg = extended[fi]
        patches = None if patches is None else list(patches)
        if msg:
            report.problems.append(msg)
            plans[fi] = _empty_plan(face, report)
            continue
        todo.append((fi, report, patches, eps_int, eps_grid))
    if not todo:
        return plans
    if subdivide:
        # a face all of whose patches are ruled (cylinders, cones, extrusions) keeps its
        # patches whole when the ruled certificate is on: its triangles are certified by
        # that certificate on their own boxes, and every cut would be a knot line forcing
        # samples on the face's curved edges (docs/guarantee.md, section 7)
        whole = [bool(shares.get("ruled", True)) and bool(shares.get("ruled_whole", False))
                 and _all_ruled(t[2], t[4]) for t in todo]
        cut = [k for k, w in enumerate(whole) if not w]
        subs = _subdivide_patches_many([todo[k][2] for k in cut], [todo[k][4] for k in cut], method)
        split = set()
        for k, ps in zip(cut, subs):
            fi, rep, own, ei, eg = todo[k]
            if len(ps) > len(own):
                split.add(k)
            todo[k] = (fi, rep, ps, ei, eg)
        if only_cut:
            todo = [t for k, t in enumerate(todo) if k in split]
            if not todo:
                return plans
    # every patch of every face, in face order
    allp = [p for t in todo for p in t[2]]
    start = np.cumsum([0] + [len(t[2]) for t in todo])
    e_grid = np.concatenate([np.full(len(t[2]), t[4], dtype=np.float64) for t in todo])
    e_int = np.concatenate([np.full(len(t[2]), t[3], dtype=np.float64) for t in todo])
    N = len(allp)
    nets = [p.net for p in allp]
    D_int = np.empty((N, 3))
    s_int = np.empty(N)
    D_bnd = np.empty((N, 3))
    s_bnd = np.empty(N)
    methods: list = [None] * N
    du_p = np.empty(N)
    dv_p = np.empty(N)
    if method in BEST_CANDIDATES or method == "best":
        for idx, stack in _by_shape(nets):
            sdu, sdv, sm, sD, ssc = surface_steps_many(stack, e_grid[idx], method)
            du_p[idx], dv_p[idx] = sdu, sdv
            D_bnd[idx] = sD
            s_bnd[idx] = ssc
            for j, i in enumerate(idx):
                methods[i] = sm[j]
    else:
        for i, p in enumerate(allp):
            st = surface_step(p.net, float(e_grid[i]), method)
            du_p[i], dv_p[i] = st.du, st.dv
            D_bnd[i] = st.bounds.D
            s_bnd[i] = st.bounds.scale
            methods[i] = st.method
    for m in set(methods):
        sel = [i for i in range(N) if methods[i] == m]
        Dm, sm_ = _bounds_many([nets[i] for i in sel], e_int[sel], m)
        D_int[sel] = Dm
        s_int[sel] = sm_
    lu_all = np.array([p.u_range[1] - p.u_range[0] for p in allp])
    lv_all = np.array([p.v_range[1] - p.v_range[0] for p in allp])
    # the bounds in face parameters (SurfaceBounds.in_face_params, vectorized)
    su = 1.0 / np.abs(lu_all)
    sv = 1.0 / np.abs(lv_all)
    for D_ in (D_int, D_bnd):  # the same products, in the same order, as in_face_params
        D_[:, 0] = D_[:, 0] * su * su
        D_[:, 1] = D_[:, 1] * su * sv
        D_[:, 2] = D_[:, 2] * sv * sv
    grad_all = _gradient_bounds_enlarged(nets, _CELL_MARGIN) / np.stack([lu_all, lv_all], axis=1)
    f_lat = float(shares.get("lattice", 1.0))
    for k, (fi, report, patches, eps_int, eps_grid) in enumerate(todo):
        face = faces[fi]
        a, b = int(start[k]), int(start[k + 1])
        P = b - a
        # the distinct patch boundaries (a sorted set: np.unique's values, without its
        # dozen numpy calls per face) and each patch's cell by its lower corner
        uk_l = sorted({float(x) for p in patches for x in p.u_range})
        vk_l = sorted({float(x) for p in patches for x in p.v_range})
        at_u = {x: i for i, x in enumerate(uk_l)}
        at_v = {x: i for i, x in enumerate(vk_l)}
        uk, vk = np.array(uk_l, dtype=np.float64), np.array(vk_l, dtype=np.float64)
        cell_patch = np.zeros((len(uk) - 1, len(vk) - 1), dtype=np.int64)
        cell_has = np.zeros_like(cell_patch, dtype=bool)
        du = np.empty(P)
        dv = np.empty(P)
        for i, p in enumerate(patches):
            g = a + i
            iu = at_u[float(p.u_range[0])]
            iv = at_v[float(p.v_range[0])]
            cell_patch[iu, iv] = i
            cell_has[iu, iv] = True
            report.steps.append((float(du_p[g]), float(dv_p[g])))
            report.methods.append(methods[g])
            nu, nv = math.ceil(1.0 / du_p[g]), math.ceil(1.0 / dv_p[g])
            nu, nv = max(1, math.ceil(nu / f_lat - 1e-9)), max(1, math.ceil(nv / f_lat - 1e-9))
            du[i] = lu_all[g] / nu  # the grid step actually used: the cell count rounds up
            dv[i] = lv_all[g] / nv
        plans[fi] = _FacePlan(
            face=face, report=report, patches=patches, u_knots=uk, v_knots=vk, cell_patch=cell_patch,
            cell_has=cell_has, du_face=du, dv_face=dv, D_int=D_int[a:b].copy(), s_int=s_int[a:b].copy(),
            D_bnd=D_bnd[a:b].copy(), s_bnd=s_bnd[a:b].copy(), grad=grad_all[a:b].copy(),
            eps_sliver=shares["sliver"] * (tol - face.conversion_error),
        )
    return plans


def _plan_faces_seeded(faces: list, tol: float, method: str, shares: dict) -> list[_FacePlan]:
    """The plans of :func:`_plan_faces` on the faces' own patches, each with the plan of
    its adaptively subdivided patches as :attr:`_FacePlan.seed` where the subdivision
    cut something (``shares["seed_cuts"]``, default on; off: the cut patches are the
    plan's patches and their cut lines are knot lines, as before session 5)."""
    if not bool(shares.get("seed_cuts", True)):
        return _plan_faces(faces, tol, method, shares)
    extended: dict = {}  # (the two calls extend the same patches)
    own = _plan_faces(faces, tol, method, shares, subdivide=False, extended=extended)
    # (only the faces the subdivision cuts: the others keep their own plan)
    cut = _plan_faces(faces, tol, method, shares, subdivide=True, extended=extended, only_cut=True)
    out = []
    for a, b in zip(own, cut):
        if b is None or not (a.ok and b.ok and len(b.patches) > len(a.patches)):
            out.append(a)
        elif bool(shares.get("ruled", True)) and _any_ruled(a.patches, float(shares["grid"]) * a.report.eps_interior):
            # faces with ruled patches (cylinders, cones, extrusions) keep the cut patches
            # as their plan, cut lines as knot lines: the ruled certificate's seeds are
            # per patch, and on whole 120-degree arcs they sample the edges more densely
            # (docs/benchmarks.md, session 5)
            out.append(b)
        else:
            a.seed = b
            out.append(a)
    return out


def _any_ruled(patches: list, eps_grid: float) -> bool:
    """Whether a patch is ruled in the sense of :func:`_plan_ruled`."""
    for p in patches:
        r = ruled_axis(p.net)
        if r is not None and 2.0 * r[1] < eps_grid:
            return True
    return False


def plan(model: Model, tol: float, *, method: str = "best", shares: dict | None = None) -> list[_FacePlan]:
    """The per-face plans :func:`tessellate` starts from — sub-patches, their grid steps
    and bounds — without meshing (for predictions: :mod:`ratess.info`).  One plan per
    face of ``model``, in order; a plan with ``ok == False`` lists its problems in
    ``report.problems``.  Arguments as for :func:`tessellate`."""
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise InvalidInputError(f"tolerance must be a positive number, got {tol!r}")
    if method not in SURFACE_METHODS:
        raise InvalidInputError(f"unknown method {method!r}; choose one of {', '.join(SURFACE_METHODS)}")
    shares = dict(DEFAULT_SHARES, **(shares or {}))
    plans = _plan_faces_seeded(list(model.faces), float(tol), method, shares)
    _apply_ruled(plans, model, shares)
    _apply_revolution(plans, shares)
    return plans


def _edge_tolerance(model: Model, face: Face) -> float:
    """The largest model tolerance of the face's edges (0.0 without edges): the budget
    shares that assume a small mismatch (flat, straight-pcurve and ruled faces) are
    judged by it."""
    return max((model.edges[u.edge].tolerance for lp in face.loops for u in lp.uses), default=0.0)


def _apply_revolution(plans: list[_FacePlan], shares: dict) -> None:
    """With ``shares["revolution"]`` (default on): :func:`_plan_revolution` of every
    plan.  Used by :func:`tessellate` and :func:`plan` alike."""
    if not shares.get("revolution", True):
        return
    ok = [pl for pl in plans if pl.ok]
    _plan_revolution_many(ok, [float(shares["grid"]) * pl.report.eps_interior for pl in ok],
                          float(shares.get("lattice", 1.0)))


def _apply_ruled(plans: list[_FacePlan], model: Model, shares: dict) -> None:
    """With ``shares["ruled"]`` (default on): the ruled patches' seed steps
    (:func:`_plan_ruled`) and, on faces all of whose patches are ruled, the larger sliver
    share ``shares["ruled_sliver"]`` where the model's edge tolerances leave room and a
    pcurve is curved (docs/guarantee.md, section 7).  Used by :func:`tessellate` and
    :func:`plan` alike."""
    if not shares.get("ruled", True):
        return
    rs = shares.get("ruled_sliver")
    ok = [pl for pl in plans if pl.ok]
    _plan_ruled_many(ok, [float(shares["grid"]) * pl.report.eps_interior for pl in ok])
    for pl in ok:
        if pl.ruled:
            pl.seed = None  # the ruled certificate's seed steps are on the face's own patches
    for pl in ok:
        edge_tol = _edge_tolerance(model, pl.face)
        # only where the mismatch leaves room (judged by the model's edge tolerances, as
        # for flat faces) and a pcurve is curved (beyond what the straight-pcurve share
        # holds, as for the faces of _Tessellator's straight-pcurve budget)
        if (rs is not None and len(pl.ruled) == len(pl.patches)
                and edge_tol <= 0.05 * pl.report.eps_interior and _curved_pcurves(pl)
                and not _negligible_slivers(pl, _STRAIGHT_SLIVER_SHARE * pl.report.eps_interior)):
            pl.eps_sliver = max(pl.eps_sliver, float(rs) * pl.report.eps_interior)


# How far (as a fraction of the patch size) an outermost patch may be extended, by
# polynomial extrapolation of its net, to cover pcurves that run slightly outside the
# surface's parameter range (they do, within the model's edge tolerances).
_MAX_EXTENSION = 1.0


_HULL_BASIS: dict = {}


#: pcurve pieces sampled together by :func:`_extend_patches_many` (65 samples each:
#: about 0.4 MB of points per block)
_HULL_BLOCK = 256


def _hull_samples_basis(n: int) -> np.ndarray:
    """``(65, n+1)`` Bernstein matrix of degree ``n`` at 65 equally spaced parameters (the
    samples :func:`_extend_patches` takes of each pcurve piece), computed once per degree."""
    B = _HULL_BASIS.get(n)
    if B is None:
        from .bezier import _bernstein

        B = _HULL_BASIS[n] = _bernstein(n, np.linspace(0.0, 1.0, 65))
        B.flags.writeable = False
    return B


def _extend_patches(face: Face):
    """The face's patches, with the outermost rows/columns extended (blossoming) so that
    their cells contain the convex hulls of all pcurve pieces.  Returns ``(patches,
    None)`` or ``(None, message)`` when a pcurve leaves the surface's range by more than
    :data:`_MAX_EXTENSION` or an extended weight would not be positive."""
    # the pieces' nets were validated at extraction: curve_eval's products, unchecked,
    # with one Bernstein matrix per degree, all nets of a shape in one stacked product
    # (numpy multiplies each stacked net exactly as alone: the same values)
    # (whole pcurves of one row count through their stacked nets, the others piece by
    # piece: the same products, and min/max do not depend on the order of the points)
    by_shape: dict = {}
    for loop in face.loops:
        for use in loop.uses:
            pc = use.pcurve
            offs, nets, rows = pc.net_table()
            if rows * (len(offs) - 1) == len(nets):  # every piece has `rows` rows
                by_shape.setdefault((rows, nets.shape[1]), []).append(nets)
            else:
                for p in pc.pieces:
                    by_shape.setdefault(p.net.shape, []).append(p.net)
    if not by_shape:
        return list(face.patches), None
    lo = hi = None
    for (n1, d1), nets in by_shape.items():
        N = np.concatenate(nets).reshape(-1, n1, d1)  # np.stack of the pieces' nets
        # straight pieces: their end points (the segment is their hull)
        H = N if n1 == 2 else np.matmul(_hull_samples_basis(n1 - 1), N)  # (P, 65, d+1)
        # each coordinate divided and reduced on its own: the quotients of
        # H[..., :-1] / H[..., -1:], whose min over axis 0 of the (P*65, d) rows was a
        # strided reduction 25x slower (session 16)
        w = H[..., -1]
        q = [H[..., j] / w for j in range(d1 - 1)]
        a = np.array([x.min() for x in q])
        b = np.array([x.max() for x in q])
        lo = a if lo is None else np.minimum(lo, a)
        hi = b if hi is None else np.maximum(hi, b)
    steps, msg = _extension_steps(face.patches, lo, hi)
    out = []
    for p, ext in steps:
        if ext is None:
            out.append(p)
            continue
        ea, eb, ec, ed = ext
        (a, b), (c, d) = p.u_range, p.v_range
        lu, lv = b - a, d - c
        net = surface_restrict(p.net, -ea / lu, 1.0 + eb / lu, -ec / lv, 1.0 + ed / lv, extrapolate=True)
        if not (np.all(net[..., -1] > 0) and np.all(np.isfinite(net))):
            return None, _EXTENSION_WEIGHTS
        out.append(dc_replace(p, net=net, u_range=(a - ea, b + eb), v_range=(c - ec, d + ed)))
    return (None, msg) if msg else (out, None)


_EXTENSION_WEIGHTS = "extending a boundary patch to cover its pcurves gives non-positive weights"


def _extension_steps(face_patches: list, lo, hi) -> tuple[list, str | None]:
    """What :func:`_extend_patches` does to each patch, given the pcurves' range ``lo,
    hi (2,)`` in (u, v): ``([(patch, None: kept as it is, or (ea, eb, ec, ed): extended
    by these amounts before u0, after u1, before v0, after v1)], message)``, in patch
    order; the list stops before the first patch that would be extended by more than
    :data:`_MAX_EXTENSION` of its size, and ``message`` then says so (else None)."""
    # a row or column of patches that the boundary only grazes (it overlaps the curves'
    # range by under 1% of its size) is dropped and its neighbour extended instead: a
    # knot line a hair inside the boundary would otherwise cut every triangle there
    patches = []
    for p in face_patches:
        (a, b), (c, d) = p.u_range, p.v_range
        ou = min(b, hi[0]) - max(a, lo[0])
        ov = min(d, hi[1]) - max(c, lo[1])
        if ou >= 0.01 * (b - a) and ov >= 0.01 * (d - c):
            patches.append(p)
    if not patches:
        patches = list(face_patches)
    u0 = min(p.u_range[0] for p in patches)
    u1 = max(p.u_range[1] for p in patches)
    v0 = min(p.v_range[0] for p in patches)
    v1 = max(p.v_range[1] for p in patches)
    steps: list = []
    for p in patches:
        (a, b), (c, d) = p.u_range, p.v_range
        lu, lv = b - a, d - c
        ea = max(a - lo[0], 0.0) if a == u0 else 0.0
        eb = max(hi[0] - b, 0.0) if b == u1 else 0.0
        ec = max(c - lo[1], 0.0) if c == v0 else 0.0
        ed = max(hi[1] - d, 0.0) if d == v1 else 0.0
        if max(ea, eb) == 0.0 and max(ec, ed) == 0.0:
            steps.append((p, None))
            continue
        # more than the sampled overhang: the curve between samples, and the hulls of its
        # pieces once the edge sampler has split them, must fit too
        ea, eb, ec, ed = (x + 0.02 * l if x > 0 else 0.0 for x, l in ((ea, lu), (eb, lu), (ec, lv), (ed, lv)))
        if max(ea, eb) > _MAX_EXTENSION * lu or max(ec, ed) > _MAX_EXTENSION * lv:
            return steps, (
                f"the boundary curves leave the surface's parameter range by more than "
                f"{_MAX_EXTENSION:.0%} of a patch (pcurves span u {lo[0]:.6g}..{hi[0]:.6g}, "
                f"v {lo[1]:.6g}..{hi[1]:.6g}; surface u {u0:.6g}..{u1:.6g}, v {v0:.6g}..{v1:.6g})")
        steps.append((p, (ea, eb, ec, ed)))
    return steps, None


def _extend_patches_many(faces: list) -> list:
    """:func:`_extend_patches` of every face, ``[(patches, None) or (None, message)]``:
    the pcurve hulls of all faces' pieces of one net shape in one product (each face's
    bounds the min and max of its own rows: exact, whatever the order), and the
    extended patches of all faces of one net shape in one restriction
    (``_surface_restrict_many``: the blossoming :func:`surface_restrict` does, the same
    operations in the same order).  The same results as face by face, bit for bit."""
    F = len(faces)
    lo = np.full((F, 2), np.inf)
    hi = np.full((F, 2), -np.inf)
    has = np.zeros(F, dtype=bool)
    by_shape: dict = {}  # (rows, dims) -> ([nets], [face per net stack], [pieces per stack])
    for k, face in enumerate(faces):
        for loop in face.loops:
            for use in loop.uses:
                pc = use.pcurve
                offs, nets, rows = pc.net_table()
                if rows * (len(offs) - 1) == len(nets):  # every piece has `rows` rows
                    g = by_shape.setdefault((rows, nets.shape[1]), ([], [], []))
                    g[0].append(nets)
                    g[1].append(k)
                    g[2].append(len(offs) - 1)
                else:
                    for pce in pc.pieces:
                        g = by_shape.setdefault(pce.net.shape, ([], [], []))
                        g[0].append(pce.net)
                        g[1].append(k)
                        g[2].append(1)
    for (n1, d1), (nets, owner, count) in by_shape.items():
        N = np.concatenate(nets).reshape(-1, n1, d1)
        per_face = np.repeat(np.array(owner, dtype=np.int64), count)  # (P,) the face of each piece
        # the samples in blocks of pieces (each piece's rows are its own product, and
        # min/max do not depend on the order): a block's temporaries stay small, where
        # all pieces at once took 18-26 MB on pcurve-heavy files, every page of it a
        # fault in a freshly forked team process (session 19)
        for a in range(0, len(N), _HULL_BLOCK):
            Nb = N[a:a + _HULL_BLOCK]
            H = Nb if n1 == 2 else np.matmul(_hull_samples_basis(n1 - 1), Nb)  # (P, 65 or 2, 3)
            w = H[..., -1]
            pf = per_face[a:a + _HULL_BLOCK]
            for j in range(2):  # (a pcurve's nets are (u w, v w, w))
                q = H[..., j] / w
                np.minimum.at(lo[:, j], pf, q.min(axis=1))
                np.maximum.at(hi[:, j], pf, q.max(axis=1))
        has[per_face] = True
    out: list = [None] * F
    jobs: dict = {}  # net shape -> [(face, slot, patch, (ea, eb, ec, ed))]
    slots: list = [None] * F
    for k, face in enumerate(faces):
        if not has[k]:
            out[k] = (list(face.patches), None)
            continue
        steps, msg = _extension_steps(face.patches, lo[k], hi[k])
        mine: list = []
        for p, ext in steps:
            mine.append(p if ext is None else None)
            if ext is not None:
                jobs.setdefault(p.net.shape, []).append((k, len(mine) - 1, p, ext))
        slots[k] = (mine, msg)
    for items in jobs.values():
        S = np.stack([p.net for _, _, p, _ in items])
        lu = np.array([p.u_range[1] - p.u_range[0] for _, _, p, _ in items])
        lv = np.array([p.v_range[1] - p.v_range[0] for _, _, p, _ in items])
        e = np.array([x for _, _, _, x in items])  # (J, 4)
        nets = _surface_restrict_many(S, -e[:, 0] / lu, 1.0 + e[:, 1] / lu, -e[:, 2] / lv, 1.0 + e[:, 3] / lv)
        for (k, slot, p, (ea, eb, ec, ed)), net in zip(items, nets):
            (a, b), (c, d) = p.u_range, p.v_range
            if not (np.all(net[..., -1] > 0) and np.all(np.isfinite(net))):
                net = None
            slots[k][0][slot] = (p, net, (a - ea, b + eb), (c - ec, d + ed))
    for k in range(F):
        if out[k] is not None:
            continue
        mine, msg = slots[k]
        res = []
        for x in mine:
            if not isinstance(x, tuple):
                res.append(x)
                continue
            p, net, ur, vr = x
            if net is None:  # (the first failure in patch order, as face by face)
                msg = _EXTENSION_WEIGHTS
                break
            res.append(dc_replace(p, net=net, u_range=ur, v_range=vr))
        out[k] = (None, msg) if msg else (res, None)
    return out


def _gradient_bounds_enlarged(nets: list, margin: float) -> np.ndarray:
    """``(G_u, G_v)`` of each net over ``[-margin, 1+margin]^2`` (polynomial extrapolation
    by blossoming), or over the net itself where an extrapolated weight would not be
    positive; batched by shape.  Returns ``(K, 2)`` in patch parameters."""
    out = np.empty((len(nets), 2))
    for idx, stack in _by_shape(nets):
        G = len(idx)
        lo = np.full(G, -margin)
        hi = np.full(G, 1.0 + margin)
        Q = _surface_restrict_many(stack, lo, hi, lo, hi)
        good = np.all(Q[..., -1] > 0, axis=(1, 2)) & np.all(np.isfinite(Q), axis=(1, 2, 3))
        Q[~good] = stack[~good]
        out[idx] = surface_gradient_bounds_many(Q)
    return out


def _empty_plan(face: Face, report: FaceReport) -> _FacePlan:
    z = np.zeros(0)
    return _FacePlan(
        face=face, report=report, patches=[], u_knots=np.zeros(2), v_knots=np.zeros(2),
        cell_patch=np.zeros((1, 1), dtype=np.int64), cell_has=np.zeros((1, 1), dtype=bool),
        du_face=z, dv_face=z, D_int=np.zeros((0, 3)), s_int=z, D_bnd=np.zeros((0, 3)), s_bnd=z,
        grad=np.zeros((0, 2)), eps_sliver=0.0, ok=False,
    )


# A face whose every cell (both halves) is certified at this share of its allowance is
# "flat" (planes, and patches within that share of a plane): its triangles need almost
# nothing of the budget, so the pcurve/chord sliver gets _FLAT_SLIVER_SHARE instead of
# the default share (fewer samples on curved edges of planes).  Not tolerances: shares.
_FLAT_EPS_SHARE = 0.05
_FLAT_SLIVER_SHARE = 0.8
# A face whose pcurves are all straight in (u, v) keeps only this share for slivers
# (rounding; a repair's measured sliver is taken off separately): a share, not a tolerance.
_STRAIGHT_SLIVER_SHARE = 0.02


def _is_flat(plan: _FacePlan, eps: float) -> bool:
    """Whether both triangles of every cell of the face's patches are certified at ``eps``
    by the patch-wide bounds (then so is every triangle the mesher makes inside a cell,
    which is checked anyway)."""
    return _are_flat([plan], [eps])[0]


def _are_flat(plans: list, eps: list) -> list[bool]:
    """:func:`_is_flat` of every plan (``eps``: one per plan), the bounds and triangle
    ratios of all their patches in one batch (per-patch values, as for one plan)."""
    out = [False] * len(plans)
    use = [k for k, p in enumerate(plans) if p.patches]
    if not use:
        return out
    nets = [p.net for k in use for p in plans[k].patches]
    counts = [len(plans[k].patches) for k in use]
    rng = np.concatenate([_patch_ranges(plans[k]) for k in use])
    e_rows = np.concatenate([np.full(c, eps[k], dtype=np.float64) for k, c in zip(use, counts)])
    methods = [m for k in use for m in plans[k].report.methods]
    K = len(nets)
    D = np.zeros((K, 3))
    sc = np.zeros(K)
    for m in set(methods):
        sel = [i for i in range(K) if methods[i] == m]
        D[sel], sc[sel] = _bounds_many([nets[i] for i in sel], e_rows[sel], m)
    su = 1.0 / np.abs(rng[:, 1] - rng[:, 0])
    sv = 1.0 / np.abs(rng[:, 3] - rng[:, 2])
    Df = np.stack([D[:, 0] * su * su, D[:, 1] * su * sv, D[:, 2] * sv * sv], axis=1)
    u0, u1, v0, v1 = rng.T
    t1 = np.stack([np.stack([u0, v0], 1), np.stack([u1, v0], 1), np.stack([u1, v1], 1)], axis=1)
    t2 = np.stack([np.stack([u0, v0], 1), np.stack([u1, v1], 1), np.stack([u0, v1], 1)], axis=1)
    t3 = np.stack([np.stack([u0, v0], 1), np.stack([u1, v0], 1), np.stack([u0, v1], 1)], axis=1)
    t4 = np.stack([np.stack([u1, v0], 1), np.stack([u1, v1], 1), np.stack([u0, v1], 1)], axis=1)
    r = triangle_ratio(np.concatenate([Df] * 4), np.concatenate([sc] * 4), np.concatenate([t1, t2, t3, t4]))
    ok = (r <= 1.0).reshape(4, K).all(axis=0)
    start = np.cumsum([0] + counts)
    for j, k in enumerate(use):
        out[k] = bool(ok[start[j]:start[j + 1]].all())
    return out


def _restricted_ratio(plan: _FacePlan, patch: np.ndarray, tri_uv: np.ndarray, eps: np.ndarray,
                      methods: tuple = ("new-t",), iterations: int = 4) -> np.ndarray:
    """Certificate ratio of each triangle from the bounds of its patch restricted to the
    triangle's parameter box (docs/guarantee.md, section 7).

    ``patch (T,)`` the patch holding each triangle, ``tri_uv (T, 3, 2)`` in face
    parameters, ``eps (T,)`` the triangle's tolerance.  The box ``[u0, u1] x [v0, v1]``
    (the triangle's extent) is a sub-rectangle of the patch's cell (or sticks out of it by
    the knot-line rounding allowance only), the restricted net is the same rational
    polynomial over the box (blossoming; batched per patch), and its Theorem-4 bounds,
    rescaled to face parameters, certify every point of the triangle exactly as the
    patch's do.  The smallest ratio over ``methods`` is returned (each is a proof; the
    translated bound alone gave the same meshes as adding the weight-point one on the
    samples), with ``iterations`` golden-section steps (any ``a`` is valid; 4 gave the
    same meshes as 16); +inf where the box is degenerate or an extrapolated weight is not
    positive.  ``(T,)``."""
    out = np.full(len(patch), np.inf)
    if not len(patch):
        return out
    rng = _patch_ranges(plan)  # (P, 4): u0, u1, v0, v1 of each patch
    shapes: dict = {}
    for pi in np.unique(patch):
        shapes.setdefault(plan.patches[pi].net.shape, []).append(pi)
    for group in shapes.values():
        # (one net shape, the common case: every triangle, without the membership test)
        sel = np.arange(len(patch)) if len(shapes) == 1 else np.nonzero(np.isin(patch, group))[0]
        pr = rng[patch[sel]]
        lu = pr[:, 1] - pr[:, 0]
        lv = pr[:, 3] - pr[:, 2]
        t = tri_uv[sel]
        u0 = (t[:, :, 0].min(axis=1) - pr[:, 0]) / lu
        u1 = (t[:, :, 0].max(axis=1) - pr[:, 0]) / lu
        v0 = (t[:, :, 1].min(axis=1) - pr[:, 2]) / lv
        v1 = (t[:, :, 1].max(axis=1) - pr[:, 2]) / lv
        wide = (u1 > u0) & (v1 > v0)
        if not wide.any():
            continue
        sel, t, u0, u1, v0, v1, lu, lv = (x[wide] for x in (sel, t, u0, u1, v0, v1, lu, lv))
        stack = _patch_stack(plan, group[0])  # (P', n+1, m+1, 4) of every patch of the shape
        nets = _surface_restrict_many(stack[_patch_slot(plan)[patch[sel]]], u0, u1, v0, v1)
        good = np.all(nets[..., -1] > 0, axis=(1, 2)) & np.all(np.isfinite(nets), axis=(1, 2, 3))
        if not good.all():
            sel, t, nets, u0, u1, v0, v1, lu, lv = (x[good] for x in (sel, t, nets, u0, u1, v0, v1, lu, lv))
            if not len(sel):
                continue
        su = 1.0 / ((u1 - u0) * np.abs(lu))
        sv = 1.0 / ((v1 - v0) * np.abs(lv))
        fac = np.stack([su * su, su * sv, sv * sv], axis=1)
        best = np.full(len(sel), np.inf)
        for m in methods:
            b = surface_bounds_many(nets, eps[sel], m)
            best = np.minimum(best, triangle_ratio(b["D"] * fac, b["scale"], t, iterations=iterations))
        out[sel] = best
    return out


def _straddles(lo: np.ndarray, hi: np.ndarray, knots: np.ndarray, tiny: float) -> np.ndarray:
    """``(T,)`` bool: a knot of ``knots`` (sorted) lies strictly inside ``(lo + tiny, hi
    - tiny)`` (``lo, hi (T,)``): a triangle over that range is cut by the knot line."""
    if knots.size == 0:
        return np.zeros(lo.shape, dtype=bool)
    i = np.searchsorted(knots, lo + tiny, side="right")
    return (i < knots.size) & (knots[np.minimum(i, knots.size - 1)] < hi - tiny)


def _cell_bounds_numpy(plan: _FacePlan, sp: _FacePlan, tri_s: np.ndarray, sc: np.ndarray, touches: np.ndarray,
                       tiny_u: float, tiny_v: float) -> tuple:
    """The inputs of the triangle certificate of each triangle ``tri_s (T, 3, 2)`` of a
    face meshed in the scaled parameters ``(u, v) * sc``: ``(tri_uv (T, 3, 2) in face
    parameters, patch (T,), has (T,) bool, D (T, 3), s (T,))``.  ``patch``: the patch of
    the plan's cell holding the centroid (0 where no patch covers it); ``has``: it has
    one and no knot line of the plan strictly crosses the triangle (by ``tiny_u``,
    ``tiny_v``: a triangle across a knot line has no single patch to be certified by);
    ``D, s``: that patch's bounds, its boundary ones where ``touches (T,)`` (a boundary
    sample among the vertices), replaced by the seed patch's where the seed plan ``sp``
    (when it is not ``plan``) has one holding the centroid that no seed cut line
    crosses (an exact restriction of the patch, de Casteljau: its own, tighter
    patch-wide bounds).  The reference of :func:`_cell_bounds`' compiled path."""
    tri_uv = tri_s / sc
    c = tri_uv.mean(axis=1)
    patch, has = plan.cells(c)
    patch = np.where(has, patch, 0)
    ulo, uhi = tri_uv[:, :, 0].min(1), tri_uv[:, :, 0].max(1)
    vlo, vhi = tri_uv[:, :, 1].min(1), tri_uv[:, :, 1].max(1)
    has &= ~_straddles(ulo, uhi, plan.u_knots[1:-1], tiny_u)
    has &= ~_straddles(vlo, vhi, plan.v_knots[1:-1], tiny_v)
    D = np.where(touches[:, None], plan.D_bnd[patch], plan.D_int[patch])
    s = np.where(touches, plan.s_bnd[patch], plan.s_int[patch])
    if sp is not plan:
        spatch, shas = sp.cells(c)
        shas &= has & ~_straddles(ulo, uhi, sp.u_knots[1:-1], tiny_u)
        shas &= ~_straddles(vlo, vhi, sp.v_knots[1:-1], tiny_v)
        spatch = np.where(shas, spatch, 0)
        D = np.where(shas[:, None], np.where(touches[:, None], sp.D_bnd[spatch], sp.D_int[spatch]), D)
        s = np.where(shas, np.where(touches, sp.s_bnd[spatch], sp.s_int[spatch]), s)
    return tri_uv, patch, has, D, s


_CELL_DTYPES = (np.float64, np.float64, np.int64, np.bool_, np.float64, np.float64, np.float64, np.float64)


def _cell_arrays(plan: _FacePlan) -> tuple | None:
    """The compiled :func:`_cell_bounds`' view of a plan's lookup (its own arrays, not
    copies: ``set_boundary_eps`` rewrites the boundary bounds in place), or None when
    one of them is not C-contiguous of the expected type (then the numpy path runs)."""
    arrays = (plan.u_knots, plan.v_knots, plan.cell_patch, plan.cell_has, plan.D_int, plan.D_bnd, plan.s_int,
              plan.s_bnd)
    for x, dt in zip(arrays, _CELL_DTYPES):
        if not (isinstance(x, np.ndarray) and x.dtype == dt and x.flags.c_contiguous):
            return None
    uk, vk, cp, ch, Di, Db, si, sb = arrays
    if len(uk) < 2 or len(vk) < 2 or Di.ndim != 2 or Di.shape[1:] != (3,) or Db.shape != Di.shape:
        return None
    return uk, vk, cp, ch.view(np.uint8), uk[1:-1], vk[1:-1], Di, Db, si, sb


def _cell_bounds(plan: _FacePlan, sp: _FacePlan, tri_s: np.ndarray, sc: np.ndarray, touches: np.ndarray,
                 tiny_u: float, tiny_v: float) -> tuple:
    """:func:`_cell_bounds_numpy`, the same arrays, in two C loops
    (``ratess._cdomain.cell_bounds`` / ``seed_bounds``) where they are built: one call
    per layer instead of some thirty numpy calls on every refinement round of every
    face (session 19)."""
    own = _cell_arrays(plan) if _compiled_cell_bounds is not None else None
    seed = own if sp is plan else (_cell_arrays(sp) if own is not None else None)
    if own is None or seed is None:
        return _cell_bounds_numpy(plan, sp, tri_s, sc, touches, tiny_u, tiny_v)
    T = len(tri_s)
    tri_s = np.ascontiguousarray(tri_s, dtype=np.float64)
    tch = np.ascontiguousarray(touches, dtype=bool).view(np.uint8)
    tri_uv = np.empty((T, 3, 2))
    patch = np.empty(T, dtype=np.int64)
    has = np.empty(T, dtype=bool)
    D = np.empty((T, 3))
    s = np.empty(T)
    uk, vk, cp, ch, iu, iv, Di, Db, si, sb = own
    _compiled_cell_bounds(tri_s, float(sc[0]), float(sc[1]), tch, uk, vk, cp, ch, iu, iv, float(tiny_u),
                          float(tiny_v), Di, Db, si, sb, tri_uv, patch, has.view(np.uint8), D, s)
    if sp is not plan:
        uk, vk, cp, ch, iu, iv, Di, Db, si, sb = seed
        _compiled_seed_bounds(tri_uv, tch, has.view(np.uint8), uk, vk, cp, ch, iu, iv, float(tiny_u), float(tiny_v),
                              Di, Db, si, sb, D, s)
    return tri_uv, patch, has, D, s


def _patch_ranges(plan: _FacePlan) -> np.ndarray:
    """``(P, 4)``: (u0, u1, v0, v1) of every patch of the plan (cached on the plan)."""
    c = plan.__dict__.get("_ranges")
    if c is None:
        c = np.array([[p.u_range[0], p.u_range[1], p.v_range[0], p.v_range[1]] for p in plan.patches])
        plan.__dict__["_ranges"] = c
    return c


def _patch_slot(plan: _FacePlan) -> np.ndarray:
    """``(P,)``: the row of each patch in the stack of the patches of its net shape."""
    _patch_stacks(plan)
    return plan.__dict__["_slots"]


def _patch_stack(plan: _FacePlan, pi: int) -> np.ndarray:
    return _patch_stacks(plan)[plan.patches[pi].net.shape]


def _patch_stacks(plan: _FacePlan) -> dict:
    """The plan's nets stacked per shape (cached): ``{shape: (G, n+1, m+1, 4)}``."""
    c = plan.__dict__.get("_stacks")
    if c is None:
        c = {}
        slots = np.zeros(len(plan.patches), dtype=np.int64)
        for idx, stack in _by_shape([p.net for p in plan.patches]):
            c[stack.shape[1:]] = stack
            slots[idx] = np.arange(len(idx))
        plan.__dict__["_stacks"] = c
        plan.__dict__["_slots"] = slots
    return c


def _plan_revolution(plan: _FacePlan, eps_grid: float, lattice: float) -> None:
    """The patches of a torus, sphere, cylinder or cone face whose nets are the exact
    tensor product of standard-form arcs (and lines) (``ratess.steps.revolution``;
    ``zeta``, the bound of the difference, at most 1e-3 of ``eps_grid``) get the
    certificate of their exact second derivatives, stored as ``plan.revolution``.  When every patch has it, the face's
    seed steps come from that certificate over each whole cell (the paper's step rule,
    as for the a-priori bounds, then ``lattice``) and replace the subdivided seeds when
    coarser.  (:func:`_plan_revolution_many` for one plan.)"""
    _plan_revolution_many([plan], [eps_grid], lattice)


def _plan_revolution_many(plans: list, eps_grids: list, lattice: float) -> None:
    """:func:`_plan_revolution` of every plan (``eps_grids``: one per plan): the cells
    of every face matched together (:func:`_revolution_cells`), the whole-cell bounds and cell counts of every face all of
    whose patches have the certificate in one batch (element-wise: each row's values as
    alone)."""
    full = [(pl, eg) for pl, eg, every in zip(plans, eps_grids, _revolution_cells(plans, eps_grids)) if every]
    if not full:
        return
    box = np.array([[p.u_range[0], p.u_range[1], p.v_range[0], p.v_range[1]] for pl, _ in full for p in pl.patches])
    rv = [pl.revolution[i] for pl, _ in full for i in range(len(pl.patches))]
    start = np.cumsum([0] + [len(pl.patches) for pl, _ in full])
    # every cell's bounds in one call
    D = revolution_bounds(np.array([v[0] for v in rv]), np.array([v[1] for v in rv]),
                          (np.array([v[2][0] for v in rv]), np.array([v[2][1] for v in rv])),
                          (np.array([v[3][0] for v in rv]), np.array([v[3][1] for v in rv])), box,
                          np.array([KINDS.index(v[5]) for v in rv], dtype=np.int64),
                          np.array([v[6] for v in rv], dtype=bool))
    lu, lv = box[:, 1] - box[:, 0], box[:, 3] - box[:, 2]
    Dl = D * np.stack([lu * lu, lu * lv, lv * lv], axis=1)  # in each cell's unit square
    sc = np.concatenate([np.full(len(pl.patches), 8.0 * (eg - 2.0 * max(v[4] for v in pl.revolution.values())))
                         for pl, eg in full])
    nu, nv = _rule_counts(Dl, sc)
    nu = np.maximum(1, np.ceil(nu / lattice - 1e-9))
    nv = np.maximum(1, np.ceil(nv / lattice - 1e-9))
    du, dv = lu / nu, lv / nv
    for k, (plan, _) in enumerate(full):
        a, b = int(start[k]), int(start[k + 1])
        sp = plan.seeds
        # coarser than the current seeds (by the cell count they give over the face)?
        mine = float(np.sum(nu[a:b] * nv[a:b]))
        theirs = float(sum(max(1, round((q.u_range[1] - q.u_range[0]) / sp.du_face[j]))
                           * max(1, round((q.v_range[1] - q.v_range[0]) / sp.dv_face[j]))
                           for j, q in enumerate(sp.patches)))
        if mine < theirs:
            plan.seed_backup = (plan.seed, plan.du_face, plan.dv_face)
            plan.seed = None
            plan.du_face = du[a:b].copy()
            plan.dv_face = dv[a:b].copy()


def _revolution_cells(plans: list, eps_grids: list) -> list[bool]:
    """:func:`_plan_revolution`'s matching, for every plan: ``plan.revolution`` of the
    patches whose nets are the exact ones (within ``zeta``), all faces' comparisons in
    one :func:`matches_many`; per plan, True when every patch (at least one) has it."""
    cand = []  # (plan, eps_grid, patch, the certificate's entry without zeta, added bound)
    nets, exact_nets = [], []
    for plan, eps_grid in zip(plans, eps_grids):
        plan.revolution = {}
        an = plan.face.analytic
        if an is None:
            continue
        kind, frame, R, r = an
        nat = bool(plan.face.native)
        cells = {q.span: q for q in plan.face.patches}  # the converted surface's own cells
        for i, p in enumerate(plan.patches):
            q = cells.get(p.span)
            if q is None:
                continue
            us, vs = tuple(map(float, q.u_range)), tuple(map(float, q.v_range))
            if nat:
                # in the surface's own parameters (ratess.native): the cell's net as that
                # module builds it, within its proven bound of the true surface
                if (p.u_range, p.v_range) != (q.u_range, q.v_range):
                    continue  # extended beyond the cell: the bound holds on the cell only
                try:
                    exact, bound = native_cell_net(kind, frame, R, r, us, vs)
                except ValueError:
                    continue
                cand.append((plan, eps_grid, i, (float(R), float(r), us, vs, kind, True), bound))
                nets.append(p.net)
                exact_nets.append(exact)
                continue
            exact = expected_net(frame, R, r, us, vs, kind)
            if (p.u_range, p.v_range) != (q.u_range, q.v_range):
                # an extended outer patch (_extend_patches): compare it with the exact surface
                # continued over the same larger cell (the same rational polynomial, blossomed)
                lu, lv = us[1] - us[0], vs[1] - vs[0]
                exact = surface_restrict(exact, (p.u_range[0] - us[0]) / lu, (p.u_range[1] - us[0]) / lu,
                                         (p.v_range[0] - vs[0]) / lv, (p.v_range[1] - vs[0]) / lv, extrapolate=True)
                if not (np.all(exact[..., 3] > 0) and np.all(np.isfinite(exact))):
                    continue
            cand.append((plan, eps_grid, i, (float(R), float(r), us, vs, kind, False), None))
            nets.append(p.net)
            exact_nets.append(exact)
    for (plan, eps_grid, i, (R, r, us, vs, kind, nat), bound), z in zip(cand, matches_many(nets, exact_nets)):
        zeta = float(z) if bound is None else float(z) + bound
        if 2.0 * zeta <= 1e-3 * eps_grid:
            plan.revolution[i] = (R, r, us, vs, zeta, kind, nat)
    return [bool(plan.patches) and len(plan.revolution) == len(plan.patches) for plan in plans]


def _rule_counts(D: np.ndarray, sc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Uniform cell counts ``(nu, nv)`` over the unit square from :func:`_rule_steps`."""
    du, dv = _rule_steps(D, sc)
    du = np.minimum(np.maximum(np.nan_to_num(du, nan=1e-12), 1e-12), 1.0)
    dv = np.minimum(np.maximum(np.nan_to_num(dv, nan=1e-12), 1e-12), 1.0)
    return np.ceil(1.0 / du - 1e-9), np.ceil(1.0 / dv - 1e-9)


def _revolution_ratio_tri(plan: _FacePlan, patch: np.ndarray, tri_uv: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Exact-derivative certificate ratio (``ratess.steps.revolution``) of each triangle
    ``tri_uv (T, 3, 2)`` of patch ``patch (T,)`` at ``eps (T,)`` (taken at ``eps - 2
    zeta``); +inf on other patches.  One batch for all patches.  ``(T,)``."""
    out = np.full(len(patch), np.inf)
    has, R, r, us, vs, zeta, code, nat = _revolution_table(plan)
    sel = np.flatnonzero(has[patch])
    if not len(sel):
        return out
    p = patch[sel]
    out[sel] = revolution_ratio(R[p], r[p], (us[p, 0], us[p, 1]), (vs[p, 0], vs[p, 1]), tri_uv[sel],
                                eps[sel] - 2.0 * zeta[p], code[p], nat[p])
    return out


def _revolution_table(plan: _FacePlan) -> tuple:
    """``plan.revolution`` as per-patch arrays, each ``(P,)`` (``us``, ``vs``: ``(P, 2)``):
    whether the patch has the certificate, then its ``R, r``, spans, ``zeta``, kind code
    (an index of ``KINDS``) and native flag (0 or False where it has none).  Kept on the
    plan while its ``revolution`` is the same dict (only :func:`_plan_revolution` builds
    one)."""
    rv = plan.revolution
    memo = plan.revolution_memo
    if memo is not None and memo[0] is rv and memo[1] == len(rv):
        return memo[2]
    P = len(plan.patches)
    has = np.zeros(P, dtype=bool)
    R, r, zeta = np.zeros(P), np.zeros(P), np.zeros(P)
    us, vs = np.zeros((P, 2)), np.zeros((P, 2))
    code = np.zeros(P, dtype=np.int64)
    nat = np.zeros(P, dtype=bool)
    for i, x in rv.items():
        has[i] = True
        R[i], r[i], us[i], vs[i], zeta[i], code[i], nat[i] = x[0], x[1], x[2], x[3], x[4], KINDS.index(x[5]), x[6]
    table = (has, R, r, us, vs, zeta, code, nat)
    plan.revolution_memo = (rv, len(rv), table)
    return table


def _plan_ruled(plan: _FacePlan, eps_grid: float, max_cells: int = 4096) -> None:
    """Find the face's ruled patches (``ratess.steps.extrusion``: cylinders, cones,
    extrusions) and give them seed steps from the ruled certificate: one cell along the
    ruling and, across it, the fewest uniform cells whose two diagonal triangles that
    certificate accepts at ``eps_grid`` (when that is coarser than the plan's step).
    Stores ``{patch: (axis, zeta)}`` as ``plan.ruled``.  (:func:`_plan_ruled_many` for
    one plan.)"""
    _plan_ruled_many([plan], [eps_grid], max_cells)


def _plan_ruled_many(plans: list, eps_grids: list, max_cells: int = 4096) -> None:
    """:func:`_plan_ruled` of every plan (``eps_grids``: one per plan), all ruled patches
    searched together: in each round every patch still searching tries its next cell
    count ``n`` (1, 2, 3, 4, 5, 7, 9, 12, ...: ``max(n + 1, ceil(1.25 n))``, up to
    ``max_cells``), the restrictions of the patches of one net shape and the ruled
    certificates of all of them in one batch each.  Every row is computed by the same
    element-wise operations as patch by patch (bit-identical steps)."""
    todo = []  # [plan, patch index, axis, zeta, eps_grid, n]
    axes = iter(ruled_axis_many([p.net for plan in plans for p in plan.patches]))
    for plan, eps_grid in zip(plans, eps_grids):
        plan.ruled = {}
        for i, p in enumerate(plan.patches):
            r = next(axes)
            if r is None:
                continue
            axis, zeta = r
            if 2.0 * zeta >= eps_grid:
                continue
            todo.append([plan, i, axis, zeta, float(eps_grid), 1])
    while todo:
        # the restricted nets of every searching patch: (n, n+1, m+1, 4) each, per shape
        groups: dict = {}
        for j, (plan, i, axis, zeta, eps_grid, n) in enumerate(todo):
            groups.setdefault((plan.patches[i].net.shape, axis), []).append(j)
        ratio_max = np.empty(len(todo))
        for (shape, axis), js in groups.items():
            ns = np.array([todo[j][5] for j in js])
            k = np.concatenate([np.arange(n, dtype=np.float64) for n in ns])
            nn = np.repeat(ns.astype(np.float64), ns)
            lo, hi = k / nn, (k + 1) / nn
            z0, z1 = np.zeros(len(k)), np.ones(len(k))
            stack = np.stack([todo[j][0].patches[todo[j][1]].net for j in js])[np.repeat(np.arange(len(js)), ns)]
            nets = _surface_restrict_many(stack, lo, hi, z0, z1) if axis == 1 else \
                _surface_restrict_many(stack, z0, z1, lo, hi)
            eps = np.repeat([todo[j][4] for j in js], ns)
            zeta = np.repeat([todo[j][3] for j in js], ns)
            ratio = _ruled_ratio_local(nets, axis, eps, zeta)
            start = np.concatenate([[0], np.cumsum(ns)])
            ratio_max[js] = np.maximum.reduceat(ratio, start[:-1])
        nxt = []
        for j, item in enumerate(todo):
            plan, i, axis, zeta, eps_grid, n = item
            if ratio_max[j] <= 1.0:
                p = plan.patches[i]
                plan.ruled[i] = (axis, zeta)
                lu = p.u_range[1] - p.u_range[0]
                lv = p.v_range[1] - p.v_range[0]
                if axis == 1:  # ruling along v
                    plan.du_face[i] = max(plan.du_face[i], lu / n)
                    plan.dv_face[i] = lv
                else:
                    plan.dv_face[i] = max(plan.dv_face[i], lv / n)
                    plan.du_face[i] = lu
                continue
            n = max(n + 1, int(math.ceil(n * 1.25)))
            if n <= max_cells:
                item[5] = n
                nxt.append(item)
        todo = nxt
    for plan in plans:
        plan.ruled = dict(sorted(plan.ruled.items()))  # patch order, as found patch by patch


_CELL_DIAGONALS = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
                            [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]])


def _ruled_ratio_local(nets: np.ndarray, axis: int, eps: np.ndarray, zeta: float) -> np.ndarray:
    """Largest ruled-certificate ratio over the four half-cell triangles of each
    restricted net ``(K, n+1, m+1, 4)`` (either diagonal may be chosen), ``(K,)``."""
    H = nets if axis == 1 else np.swapaxes(nets, 1, 2)
    r = ruled_ratio_sets(H, _CELL_DIAGONALS[:, None], eps, zeta)  # (4, K), the bounds once
    return np.minimum(np.maximum(r[0], r[1]), np.maximum(r[2], r[3]))


def _ruled_ratio_tri(plan: _FacePlan, patch: np.ndarray, tri_uv: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Ruled certificate ratio (``ratess.steps.extrusion``) of each triangle ``tri_uv
    (T, 3, 2)`` (face parameters) of patch ``patch (T,)`` at ``eps (T,)``, from the patch
    restricted to the triangle's parameter box; +inf on patches that are not ruled and
    for degenerate boxes.  ``(T,)``.  The patches of one net shape and ruling axis are
    restricted and certified in one batch (row by row the same operations as patch by
    patch)."""
    out = np.full(len(patch), np.inf)
    found = plan.ruled
    groups: dict = {}
    for pi in np.unique(patch):
        rr = found.get(int(pi))
        if rr is None:
            continue
        axis, zeta = rr
        sel = np.nonzero(patch == pi)[0]
        p = plan.patches[pi]
        lu = p.u_range[1] - p.u_range[0]
        lv = p.v_range[1] - p.v_range[0]
        t = tri_uv[sel]
        u = (t[:, :, 0] - p.u_range[0]) / lu
        v = (t[:, :, 1] - p.v_range[0]) / lv
        u0, u1, v0, v1 = u.min(1), u.max(1), v.min(1), v.max(1)
        wide = (u1 > u0) & (v1 > v0)
        if not wide.any():
            continue
        sel, u, v, u0, u1, v0, v1 = (x[wide] for x in (sel, u, v, u0, u1, v0, v1))
        loc = np.stack([(u - u0[:, None]) / (u1 - u0)[:, None], (v - v0[:, None]) / (v1 - v0)[:, None]], axis=2)
        groups.setdefault((p.net.shape, axis), []).append((p.net, zeta, sel, loc, u0, u1, v0, v1))
    for (_, axis), items in groups.items():
        counts = [len(it[2]) for it in items]
        stack = np.stack([it[0] for it in items])[np.repeat(np.arange(len(items)), counts)]
        sel, loc, u0, u1, v0, v1 = (np.concatenate([it[j] for it in items]) for j in range(2, 8))
        zeta = np.repeat([it[1] for it in items], counts)
        nets = _surface_restrict_many(stack, u0, u1, v0, v1)
        if axis == 1:
            out[sel] = ruled_ratio(nets, loc, eps[sel], zeta)
        else:
            out[sel] = ruled_ratio(np.swapaxes(nets, 1, 2), loc[:, :, ::-1].copy(), eps[sel], zeta)
    return out


# ------------------------------------------------------------------------------ edges


def _conic_count(net: np.ndarray, eps: float, cap: int) -> int:
    """The fewest uniform pieces (at most ``cap``) into which the rational quadratic
    ``net (3, d+1)`` splits with every piece's arc within ``eps`` of its chord
    (:func:`ratess.conics.conic_chord_distance`); ``cap`` when none fewer does."""
    h1 = float(conic_chord_distance(net[None])[0])
    if not math.isfinite(h1):
        return cap
    n = max(1, min(cap, int(math.floor(math.sqrt(h1 / eps)))))
    while n < cap:
        k = np.arange(n, dtype=np.float64)
        sub = _blossom_restrict_many(net[None], k / n, (k + 1) / n)
        if float(conic_chord_distance(sub).max()) <= eps:
            return n
        n = max(n + 1, int(math.ceil(n * 1.1)))
    return cap


def _edge_seed_compiled(curve, eps: float, conic: bool):
    """The kept seed parameters of :func:`_edge_initial_params` (``"new-tw"``) from the
    compiled loop (``ratess._cedges.edge_seed``: the same operations, bit for bit), or
    None where it does not apply (not built, a net too large, a net the numpy path's
    checks reject, or an ``eps`` that is not a positive finite float)."""
    if _compiled_seed is None or not (isinstance(eps, float) and math.isfinite(eps) and eps > 0.0):
        return None
    offs, nets, rows = curve.net_table()
    if rows > _CEDGES_ROWS or nets.shape[1] > _CEDGES_ROWS:
        return None
    breaks, t1s, _ = curve.piece_table()
    return _compiled_seed(breaks[:-1], t1s, offs, nets, eps, bool(conic), _MAX_SEGMENTS_PER_PIECE)


def _edge_initial_params(model: Model, e: int, eps: float, method: str, conic: bool = True) -> np.ndarray:
    """The seed samples of edge ``e`` (docs/guarantee.md, section 8: the guarantee does not
    need them): per piece of the 3D curve, the uniform count its a-priori curve bound
    (``method``) gives at ``eps``, or, for a quadratic (conic) piece with ``conic``, the
    fewest uniform pieces whose exact chord distance is at most ``eps``."""
    edge = model.edges[e]
    t0, t1 = edge.t_range
    parts = []
    seed = None
    if edge.curve is not None and method == "new-tw":
        seed = _edge_seed_compiled(edge.curve, eps, conic)
    if seed is not None:
        parts.append(seed)
    elif edge.curve is not None:
        # the curve bound only seeds the sampling (docs/guarantee.md, section 8): each
        # piece gets its uniform count, and a piece break is dropped where the interval
        # it closes and the next one together need at most one segment
        need, pts, is_break = [], [], []
        for j, p in enumerate(edge.curve.pieces):
            step = _new_tw_step(p.net, eps) if method == "new-tw" else curve_step(p.net, eps, method).step
            count = min(int(math.ceil(1.0 / step - 1e-12)), _MAX_SEGMENTS_PER_PIECE)
            if conic and p.net.shape[0] == 3 and count > 1:
                count = _conic_count(p.net, eps, count)
            tp = uniform_params(p.t0, p.t1, count)
            dens = (1.0 / step) / max(p.t1 - p.t0, 1e-300)
            if j == 0:
                pts.append(tp[:1])
                is_break.append(np.array([True]))
                need.append(np.zeros(1))
            pts.append(tp[1:])
            is_break.append(np.arange(1, len(tp)) == len(tp) - 1)
            need.append((tp[1:] - tp[:-1]) * dens)  # need of the interval ending at each point
        tt, br, nd = np.concatenate(pts), np.concatenate(is_break), np.concatenate(need)
        keep = np.ones(len(tt), dtype=bool)
        acc = 0.0
        for i in range(1, len(tt) - 1):
            acc += nd[i]
            if br[i] and acc + nd[i + 1] <= 1.0:
                keep[i] = False
            else:
                acc = 0.0
        parts.append(tt[keep])
    t = merge_params(parts, t0, t1)
    if model.vertices and edge.vertices[0] == edge.vertices[1] and len(t) < 4:
        t = uniform_params(t0, t1, 3)  # a closed edge needs at least three segments
    return t


def _use_must(plan: _FacePlan, pcurve, crossings: np.ndarray | None = None) -> np.ndarray:
    """The edge parameters a face's use of an edge must have as samples: pcurve jumps,
    creases and breaks on knot lines, and the knot crossings (``crossings`` when already
    computed, :func:`ratess.edges.knot_crossings_many`).  ``(J,)``, unsorted."""
    if crossings is None:
        crossings = knot_crossings(pcurve, plan.u_knots[1:-1], plan.v_knots[1:-1])
    if len(pcurve.pieces) == 1:  # no interior break: no jump, crease or break on a knot line
        return np.array(crossings, dtype=np.float64)
    # (knot_crossings may leave out a crossing at a break: breaks on a knot line stay)
    return np.concatenate([_jump_breaks(pcurve), _crease_breaks(pcurve), _breaks_on_knots(plan, pcurve),
                           np.asarray(crossings, dtype=np.float64)])


def _fill_gaps(seed: np.ndarray, must: np.ndarray) -> np.ndarray:
    """Samples holding every parameter of ``must`` and, between two consecutive ones,
    as many segments as the seed ``seed (K,)`` (increasing, with both ends of the
    edge) puts there — ``ceil`` of the seed's segment count over the gap, counted with
    the seed's local density, placed at equal steps of that count.  Without ``must``
    inside the range the seed comes back unchanged; the seed only says how dense the
    sampling should start (docs/guarantee.md, section 8), so mandatory samples replace
    seed samples instead of being added between them.  Returns ``(K',)``."""
    t0, t1 = float(seed[0]), float(seed[-1])
    if not len(must) and t1 - t0 > 1e-9 * max(abs(t1 - t0), 1e-300):
        return seed  # (merge_params([must], t0, t1) is [t0, t1] then)
    m = merge_params([must], t0, t1)
    if len(m) == 2:
        return seed
    idx = np.arange(len(seed), dtype=np.float64)
    F = np.interp(m, seed, idx)  # (M,) seed segments counted up to each mandatory sample
    dF = np.diff(F)
    counts = np.maximum(np.ceil(dF - 1e-6), 1).astype(np.int64)
    parts = [m[:1]]
    for a, b, fa, df, c in zip(m[:-1], m[1:], F[:-1], dF, counts):
        if c > 1:
            parts.append(np.interp(fa + df * np.arange(1, c) / c, idx, seed))
        parts.append(np.array([b]))
    return merge_params(parts, t0, t1)


def _use_params(plan: _FacePlan, pcurve, t: np.ndarray, memo: list | None = None,
                spacing: float = 1.0) -> np.ndarray:
    """Refine ``t`` (which already holds the use's mandatory samples, :func:`_use_must`)
    so that the face's needs along the pcurve hold: spacing no coarser than
    ``1/spacing`` times the grid step (``spacing = 0``: none), and the sliver allowance.
    Pcurve breaks are not forced (an interval may span them: :func:`_bulge`) unless a
    hull still leaves its cell after the splits, in which case the pass is redone with
    every break a sample (the sampling before session 3).  ``memo``: a list that
    receives ``(t, sliver, inside)`` of the returned ``t`` when the last round computed
    them."""
    out, ok = _use_params_pass(plan, pcurve, t, memo, spacing)
    if not ok:
        if memo is not None:
            memo[:] = []
        out, _ = _use_params_pass(plan, pcurve, merge_params([t, pcurve.breaks], t[0], t[-1]), memo, spacing)
    return out


def _use_params_pass(plan: _FacePlan, pcurve, t: np.ndarray, memo: list | None = None,
                     spacing: float = 1.0) -> tuple[np.ndarray, bool]:
    """Up to 6 rounds of splits for the grid spacing and the sliver allowance; returns
    the parameters and whether every interval's hull lies in its cell at the end.
    ``memo``: as in :func:`_use_params`."""
    inside = np.zeros(0, dtype=bool)
    for _ in range(6):
        got = _use_round_compiled(plan, pcurve, t, spacing)
        counts, sl, inside = got if got is not None else _use_round_numpy(plan, pcurve, t, spacing)
        if (counts <= 1).all():
            if memo is not None:
                memo[:] = [t, sl, inside]
            return t, True
        t = subdivide(t, counts)
    _, inside = _sliver(plan, pcurve, t)
    return t, bool(inside.all())


def _use_round_numpy(plan: _FacePlan, pcurve, t: np.ndarray, spacing: float):
    """One round of :func:`_use_params_pass`: ``(counts (K-1,), sliver (K-1,), inside
    (K-1,))``, the split count of each interval (grid spacing and sliver allowance) and
    :func:`_sliver`'s values (the reference of :func:`_use_round_compiled`)."""
    uv = evaluate(pcurve, t)
    mid = evaluate(pcurve, 0.5 * (t[:-1] + t[1:]))
    cell = _cell_index(plan, mid)
    patch = np.where(plan.cell_has[cell], plan.cell_patch[cell], 0)
    duv = np.abs(uv[1:] - uv[:-1])  # |np.diff(uv, axis=0)|
    if spacing > 0:
        sp = plan.seeds
        if sp is not plan:
            s_cell = _cell_index(sp, mid)
            patch = np.where(sp.cell_has[s_cell], sp.cell_patch[s_cell], 0)  # a seed patch
        need = np.maximum(duv[:, 0] / sp.du_face[patch], duv[:, 1] / sp.dv_face[patch]) / spacing
        counts = np.ceil(need - 1e-9).astype(np.int64)
    else:
        counts = np.ones(len(duv), dtype=np.int64)
    sl, inside = _sliver(plan, pcurve, t, mid, cell=cell, uv=uv)
    return _split_counts(counts, sl, inside, plan.eps_sliver), sl, inside


def _split_counts(counts_sp: np.ndarray, sl: np.ndarray, inside: np.ndarray, eps_sliver: float) -> np.ndarray:
    """The sampler's split count of each interval (``(K,)`` each): its spacing count, at
    least 2 where the sliver term exceeds the allowance or the hull leaves its cell,
    clipped to 1..64."""
    return _uclip(np.maximum(counts_sp, np.where((sl > eps_sliver) | ~inside, 2, 1)), 1, 64)


def _c_arrays(plan: _FacePlan) -> tuple:
    """The plan's lookup tables as the compiled round takes them (C-contiguous; the bool
    cell table as bytes), kept on the plan while its tables are the same objects."""
    memo = plan.c_arrays_memo
    key = (plan.u_knots, plan.v_knots, plan.cell_has, plan.cell_patch, plan.grad, plan.du_face, plan.dv_face)
    if memo is not None and all(map(operator.is_, memo[0], key)):
        return memo[1]
    arrs = (np.ascontiguousarray(plan.u_knots, dtype=np.float64), np.ascontiguousarray(plan.v_knots, dtype=np.float64),
            np.ascontiguousarray(plan.cell_has, dtype=bool).view(np.uint8),
            np.ascontiguousarray(plan.cell_patch, dtype=np.int64), np.ascontiguousarray(plan.grad, dtype=np.float64),
            np.ascontiguousarray(plan.du_face, dtype=np.float64), np.ascontiguousarray(plan.dv_face, dtype=np.float64))
    plan.c_arrays_memo = (key, arrs)
    return arrs


def _use_round_compiled(plan: _FacePlan, pcurve, t: np.ndarray, spacing: float):
    """:func:`_use_round_numpy` by the compiled loop (``ratess._cedges.use_round``: the
    same values, bit for bit), with :func:`_sliver`'s local-gradient tightening applied
    after it in numpy; None where it does not apply (not built, a pcurve of more rows
    than the loop takes, or a jump of the pcurve strictly inside an interval, where
    :func:`_bulge` raises; other breaks inside get :func:`_bulge`'s cuts in the loop)."""
    if _compiled_round is None:
        return None
    offs, nets, rows = pcurve.net_table()
    if nets.shape[1] != 3 or rows > _CEDGES_ROWS or len(t) < 2:
        return None
    breaks, t1s, _ = pcurve.piece_table()
    uk, vk, has, cp, grad, _, _ = _c_arrays(plan)
    sp = plan.seeds
    suk, svk, shas, scp, _, du, dv = _c_arrays(sp)
    n = len(t) - 1
    counts_sp = np.empty(n, dtype=np.int64)
    counts = np.empty(n, dtype=np.int64)
    sl = np.empty(n)
    inside = np.empty(n, dtype=bool)
    h = np.empty(n)
    box = np.empty((n, 4))
    patch = np.empty(n, dtype=np.int64)
    if not _compiled_round(t if t.flags.c_contiguous else np.ascontiguousarray(t), breaks, t1s, offs, nets,
                           uk, vk, has, cp, grad, suk, svk, shas, scp, du, dv, sp is not plan, float(spacing),
                           float(plan.eps_sliver), _CELL_MARGIN, counts_sp, counts, sl, inside.view(np.uint8), h, box,
                           patch, _jump_mask(pcurve).view(np.uint8)):
        return None
    if pcurve.arc is not None:
        # a native arc: its exact chord bound where smaller, as _bulge takes it (the
        # compiled loop knows the hull's and the conics' only)
        ha = arc_bulge(pcurve.arc, pcurve.error, t)
        lower = np.nonzero(ha < h)[0]
        if len(lower):
            h[lower] = ha[lower]
            g = np.hypot(plan.grad[patch[lower], 0], plan.grad[patch[lower], 1])
            sl[lower] = h[lower] * g
            counts[lower] = _split_counts(counts_sp[lower], sl[lower], inside[lower], plan.eps_sliver)
    # _sliver's tightening where the patch-wide gradient bound is too coarse
    redo = np.nonzero((sl > plan.eps_sliver) & inside & (h > 0))[0]
    if len(redo):
        g = _local_gradients(plan, patch[redo], box[redo])
        ok = np.isfinite(g[:, 0])
        r_ok = redo[ok]
        if len(r_ok):
            sl[r_ok] = np.minimum(sl[r_ok], h[r_ok] * np.hypot(g[ok, 0], g[ok, 1]))
            counts[r_ok] = _split_counts(counts_sp[r_ok], sl[r_ok], inside[r_ok], plan.eps_sliver)
    return counts, sl, inside


def _cell_index(plan: _FacePlan, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(iu, iv)``, each ``(N,)``: the knot cell of each point ``uv (N, 2)`` (as in
    :meth:`_FacePlan.cells`)."""
    iu = _uclip(plan.u_knots.searchsorted(uv[:, 0], side="right") - 1, 0, len(plan.u_knots) - 2)
    iv = _uclip(plan.v_knots.searchsorted(uv[:, 1], side="right") - 1, 0, len(plan.v_knots) - 2)
    return iu, iv


def _sliver(plan: _FacePlan, pcurve, t: np.ndarray, mid: np.ndarray | None = None,
            ends: np.ndarray | None = None, cell: tuple | None = None, uv: np.ndarray | None = None):
    """Sliver term of each boundary interval (docs/guarantee.md, section 4):
    ``2 h_k sqrt(G_u^2 + G_v^2)`` with ``h_k`` from :func:`ratess.edges.chord_bulge` and
    the gradient bounds of the patch holding the interval, and whether the hull ``H_k``
    lies inside that patch's cell (the bound needs it).  ``ends (K, 2)``: the samples'
    (u, v) where a repair moved them off the pcurve (section 7); an interval with a
    moved end may also use ``G_u w_u + G_v w_v`` over its hull's box ``w_u x w_v``.
    ``cell``: :func:`_cell_index` of ``mid`` when already computed; ``uv``:
    ``evaluate(pcurve, t)`` when already computed.
    Returns ``(K-1,)`` float and ``(K-1,)`` bool."""
    if mid is None:
        mid = evaluate(pcurve, 0.5 * (t[:-1] + t[1:]))
    iu, iv = _cell_index(plan, mid) if cell is None else cell
    has = plan.cell_has[iu, iv]
    patch = np.where(has, plan.cell_patch[iu, iv], 0)
    if ends is not None and uv is None:
        uv = evaluate(pcurve, t)  # (one evaluation for the three uses below)
    h, box = _bulge(pcurve, t, ends, uv=uv)
    u_lo, u_hi = plan.u_knots[iu], plan.u_knots[iu + 1]
    v_lo, v_hi = plan.v_knots[iv], plan.v_knots[iv + 1]
    su = _CELL_MARGIN * (u_hi - u_lo)
    sv = _CELL_MARGIN * (v_hi - v_lo)
    inside = (
        has
        & (box[:, 0] >= u_lo - su) & (box[:, 1] <= u_hi + su)
        & (box[:, 2] >= v_lo - sv) & (box[:, 3] <= v_hi + sv)
    )
    # the factor: 1 on a pcurve's own chord (section 7, "Sliver factor"), 2 where a
    # repair moved an end (the path then runs via the old chord); without moved ends
    # it is left out (1.0 * h is h exactly)
    fac = None
    if ends is not None:
        disp0 = np.abs(ends - uv).max(axis=1) > 0
        fac = np.where(disp0[:-1] | disp0[1:], 2.0, 1.0)
    fh = h if fac is None else fac * h
    sl = fh * np.hypot(plan.grad[patch, 0], plan.grad[patch, 1])
    # where the patch-wide gradient bound is too coarse, bound the gradient over the
    # hull's own box (the patch restricted to it): near a cone apex or a pole the
    # surface barely moves with u, and the patch-wide bound would force pointless splits
    if ends is not None:
        moved = disp0[:-1] | disp0[1:]
        wu, wv = box[:, 1] - box[:, 0], box[:, 3] - box[:, 2]
        sl = np.where(moved, np.minimum(sl, plan.grad[patch, 0] * wu + plan.grad[patch, 1] * wv), sl)
    redo = np.nonzero((sl > plan.eps_sliver) & inside & (h > 0))[0]
    if len(redo):
        g = _local_gradients(plan, patch[redo], box[redo])
        ok = np.isfinite(g[:, 0])
        r_ok = redo[ok]
        sl[r_ok] = np.minimum(sl[r_ok], fh[r_ok] * np.hypot(g[ok, 0], g[ok, 1]))
        if ends is not None:
            mv = moved[r_ok]
            wbox = g[ok, 0] * (box[r_ok, 1] - box[r_ok, 0]) + g[ok, 1] * (box[r_ok, 3] - box[r_ok, 2])
            sl[r_ok] = np.where(mv, np.minimum(sl[r_ok], wbox), sl[r_ok])
    return sl, inside


def _use_bulge(plan: _FacePlan, li: int, ui: int) -> tuple:
    """``(h_max, h_max0, off)`` of use ``ui`` of loop ``li``: the largest
    :func:`ratess.edges.chord_bulge` of its pieces (``None`` without an interval; and
    with ``initial=0``) and the largest distance of its break points from the chord of
    the whole use (:func:`_negligible_slivers`).  Pure in the pcurve: computed once per
    use and plan (``plan.use_bulge_memo``), for :func:`_curved_pcurves` and every
    :func:`_negligible_slivers` call."""
    memo = plan.use_bulge_memo
    if memo is None or memo[0] is not plan.face:
        memo = plan.use_bulge_memo = (plan.face, {})
    got = memo[1].get((li, ui))
    if got is not None:
        return got
    pcurve = plan.face.loops[li].uses[ui].pcurve
    if len(pcurve.pieces) == 1 and pcurve.pieces[0].net.shape[0] == 2:
        # one straight piece (most pcurves): its own chord, and its break points are the
        # chord's ends
        got = memo[1][(li, ui)] = (0.0, 0.0, 0.0)
        return got
    br = np.asarray(pcurve.breaks, dtype=np.float64)
    h, _ = chord_bulge(pcurve, br)
    pts = evaluate(pcurve, br)
    a, b = pts[0], pts[-1]
    d = b - a
    L2 = float(d @ d)
    if L2 > 0:
        lam = np.clip((pts - a) @ d / L2, 0.0, 1.0)
        off = np.linalg.norm(pts - (a + lam[:, None] * d), axis=1).max()
    else:
        off = np.linalg.norm(pts - a, axis=1).max()
    got = memo[1][(li, ui)] = (float(h.max()) if len(h) else None, float(h.max(initial=0.0)), float(off))
    return got


def _curved_pcurves(plan: _FacePlan) -> bool:
    """Whether a pcurve of the face is curved (a control point of a piece off the chord
    of that piece by more than 1e-9 of the face's knot range): only then does the sliver
    term need samples."""
    scale = 1e-9 * max(plan.u_knots[-1] - plan.u_knots[0], plan.v_knots[-1] - plan.v_knots[0])
    for li, loop in enumerate(plan.face.loops):
        for ui in range(len(loop.uses)):
            h_max = _use_bulge(plan, li, ui)[0]
            if h_max is not None and h_max > scale:
                return True
    return False


def _negligible_slivers(plan: _FacePlan, limit: float) -> bool:
    """Whether no boundary interval of the face can have a sliver term above ``limit``,
    whatever its samples: for every use, with ``H`` the larger of its pieces' largest
    bulge (:func:`ratess.edges.chord_bulge` over its breaks) and the largest distance of
    its break points from the chord of the whole use, ``4 H G <= limit`` (``G`` the
    face's largest gradient bound).  Any interval's hull lies in the strip of
    half-width ``2 H`` around that chord's line and so does its own chord, hence within
    ``4 H`` of it; the sliver term of section 4 is ``h G``.  Straight pcurves (``H`` at
    rounding level, also far from the origin, where a converted pcurve wiggles by a few
    ulps) qualify; the edge sampler enforces the face's share in any case."""
    G = float(np.hypot(plan.grad[:, 0], plan.grad[:, 1]).max(initial=0.0))
    if not math.isfinite(G):
        return False
    for li, loop in enumerate(plan.face.loops):
        for ui in range(len(loop.uses)):
            _, h_max0, off = _use_bulge(plan, li, ui)
            H = max(h_max0, off)
            if not 4.0 * H * G <= limit:
                return False
    return True


def _crease_breaks(pcurve) -> np.ndarray:
    """The interior breaks of a pcurve declared C0 (``continuity == 0``), ``(J,)``."""
    br = pcurve.piece_table()[0][1:-1]  # (a view of the read-only table: copies returned)
    c = np.asarray(pcurve.continuity, dtype=np.int64)
    if len(c) != len(br):
        return br.copy()  # continuity unknown: keep every break
    return br[c <= 0]


def _jump_breaks(pcurve) -> np.ndarray:
    """The interior breaks of a pcurve where its pieces do not meet (end point of one
    and start of the next more than a relative 1e-9 of the curve's extent apart; a
    rounding-level gap is closed by the chord as the samples close it), ``(J,)``."""
    if len(pcurve.pieces) < 2:
        return np.zeros(0)
    return pcurve.piece_table()[0][_jump_mask(pcurve)]


def _jump_mask(pcurve) -> np.ndarray:
    """``(P+1,)`` bool: which breaks of the pcurve are :func:`_jump_breaks` (never its
    ends); kept on the curve while its pieces list is the same (the pieces are not
    modified once built, as for ``PiecewiseCurve.piece_table``)."""
    pcs = pcurve.pieces
    memo = pcurve.__dict__.get("_jump_mask")
    if memo is not None and memo[0] is pcs and memo[1] == len(pcs):
        return memo[2]
    mask = np.zeros(len(pcs) + 1, dtype=bool)
    if len(pcs) >= 2:
        mask[1:-1] = _jumps_between(pcs, pcurve)
    mask.flags.writeable = False
    pcurve.__dict__["_jump_mask"] = (pcs, len(pcs), mask)
    return mask


def _jumps_between(pcs: list, curve=None) -> np.ndarray:
    """``(P-1,)`` bool: where consecutive pieces do not meet (:func:`_jump_breaks`)."""
    shape = pcs[0].net.shape
    if curve is not None:  # (pcs is its pieces: its tables say whether the nets stack)
        same = curve.piece_table()[2] is not None
    else:
        same = all(p.net.shape == shape for p in pcs)
    if same:
        # all nets at once: the same quotients as piece by piece (a curve's stacked net
        # table holds the pieces' nets in order: reshaped, it is np.stack's array)
        N = (curve.net_table()[1].reshape(len(pcs), shape[0], shape[1]) if curve is not None
             else np.stack([p.net for p in pcs]))
        ends = N[:-1, -1, :-1] / N[:-1, -1, -1:]
        starts = N[1:, 0, :-1] / N[1:, 0, -1:]
        allp = (N[:, :, :-1] / N[:, :, -1:]).reshape(-1, shape[1] - 1)
    else:
        ends = np.array([p.net[-1, :-1] / p.net[-1, -1] for p in pcs[:-1]])
        starts = np.array([p.net[0, :-1] / p.net[0, -1] for p in pcs[1:]])
        allp = np.concatenate([p.net[:, :-1] / p.net[:, -1:] for p in pcs])
    ext = float((allp.max(axis=0) - allp.min(axis=0)).max())  # np.ptp(allp, axis=0).max()
    gap = np.sqrt(((ends - starts) ** 2).sum(axis=1))
    return ~(gap <= 1e-9 * max(ext, 1e-300))


def _breaks_on_knots(plan: _FacePlan, pcurve) -> np.ndarray:
    """The interior breaks of a pcurve whose point lies on an interior knot line of the
    face (within the knot-line rounding allowance, 1e-9 of the knot range), ``(J,)``."""
    br = pcurve.piece_table()[0][1:-1]
    if not len(br) or (len(plan.u_knots) <= 2 and len(plan.v_knots) <= 2):
        return br[:0].copy()  # (no interior break, or no interior knot line)
    uv = evaluate(pcurve, br)
    on = np.zeros(len(br), dtype=bool)
    for axis, kn in ((0, plan.u_knots), (1, plan.v_knots)):
        inner = kn[1:-1]
        if inner.size:
            d = np.abs(uv[:, axis, None] - inner[None, :]).min(axis=1)
            on |= d <= 1e-9 * (kn[-1] - kn[0])
    return br[on]


def _bulge(pcurve, t: np.ndarray, ends: np.ndarray | None = None, conic: bool = True,
           uv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ratess.edges.chord_bulge` for intervals that may span pcurve breaks
    (docs/guarantee.md, section 7, "Intervals across pcurve breaks").  Each interval
    ``[t_k, t_k+1]`` is cut at the breaks inside it; with ``h_j`` and the box of piece
    ``j`` (``chord_bulge`` on the cut parameters) and ``d_j`` the larger distance of the
    cut's two end points ``gamma(s_j), gamma(s_j+1)`` to the chord ``[gamma(t_k),
    gamma(t_k+1)]``, every control point of every cut is within ``h_j + d_j`` of that
    chord, so ``h_k = max_j (h_j + d_j)`` bounds the distance of the hull of all of them
    (which holds the arc) to the chord, and the union of the boxes is a box of that hull.
    An interval without a break inside gets ``chord_bulge``'s values.  With ``conic``
    (default), the bulge of a (cut) interval on a rational quadratic piece is the smaller
    of the control hull's and the arc's exact distance to its chord
    (:func:`ratess.conics.conic_bulge`; the set ``H`` is then the convex hull of the arc,
    inside the control hull, so the box stays a box of it).
    ``t (K,)`` increasing, ``ends`` as for ``chord_bulge``; ``uv``: ``evaluate(pcurve,
    t)`` when already computed.  Returns ``h (K-1,)``, ``box (K-1, 4)``."""
    br = np.asarray(pcurve.breaks, dtype=np.float64)
    inner = br[(br > t[0]) & (br < t[-1])]
    jumps = _jump_breaks(pcurve) if len(inner) else np.zeros(0)
    if len(jumps):
        kj = _uclip(t.searchsorted(jumps, side="right") - 1, 0, len(t) - 2)
        if ((jumps > t[kj]) & (jumps < t[kj + 1])).any():
            raise ConversionError("a boundary interval spans a jump of its pcurve")
    k = _uclip(t.searchsorted(inner, side="right") - 1, 0, len(t) - 2)
    inner = inner[(inner > t[k]) & (inner < t[k + 1])]
    if not len(inner):
        if conic:  # a quadratic piece: its exact chord distance (section 7, "Conic slivers")
            h, box, hc = chord_and_conic_bulge(pcurve, t)
            h = np.minimum(h, hc)
        else:
            h, box = chord_bulge(pcurve, t)
        return _bulge_tail(pcurve, t, h, box, ends, conic, uv)
    tb = np.unique(np.concatenate([t, inner]))
    if conic:
        hs, bs, hc = chord_and_conic_bulge(pcurve, tb)
        hs = np.minimum(hs, hc)
    else:
        hs, bs = chord_bulge(pcurve, tb)
    owner = t.searchsorted(tb[:-1], side="right") - 1  # (Kb-1,) coarse interval of each cut
    owner = _uclip(owner, 0, len(t) - 2)
    n_cut = np.bincount(owner, minlength=len(t) - 1)
    pt = evaluate(pcurve, t) if uv is None else uv
    pb = evaluate(pcurve, tb)
    a, b = pt[owner], pt[owner + 1]
    dA = _max_distances_to_segments(pb[:-1, None, :], a, b)
    dB = _max_distances_to_segments(pb[1:, None, :], a, b)
    hsub = np.where(n_cut[owner] > 1, hs + np.maximum(dA, dB), hs)
    h = np.zeros(len(t) - 1)
    np.maximum.at(h, owner, hsub)
    box = np.empty((len(t) - 1, 4))
    box[:, [0, 2]] = np.inf
    box[:, [1, 3]] = -np.inf
    np.minimum.at(box[:, 0], owner, bs[:, 0])
    np.maximum.at(box[:, 1], owner, bs[:, 1])
    np.minimum.at(box[:, 2], owner, bs[:, 2])
    np.maximum.at(box[:, 3], owner, bs[:, 3])
    return _bulge_tail(pcurve, t, h, box, ends, conic, pt)


def _bulge_tail(pcurve, t: np.ndarray, h: np.ndarray, box: np.ndarray, ends, conic: bool, uv):
    """:func:`_bulge`'s last steps on its ``h, box``: a native arc's exact chord bound
    where smaller (with ``conic``; it holds across the pieces' breaks, which stand for one
    circle or ellipse; docs/guarantee.md section 7, "Native arcs"), then the moved ends
    joining the hull, as in ``chord_bulge`` (``uv``: ``evaluate(pcurve, t)`` when known)."""
    if conic and pcurve.arc is not None:
        h = np.minimum(h, arc_bulge(pcurve.arc, pcurve.error, t))
    if ends is not None:
        h, box = join_moved_ends(h, box, ends, evaluate(pcurve, t) if uv is None else uv)
    return h, box


def _local_gradients(plan: _FacePlan, patch: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Gradient bounds ``(G_u, G_v)`` in face parameters of patch ``patch[i]`` over the
    (u, v) box ``box[i] = (umin, umax, vmin, vmax)`` (widened to a minimum size), one
    batch per patch.  ``patch (K,)``, ``box (K, 4)`` -> ``(K, 2)``, NaN where the
    restricted net is unusable (a non-positive extrapolated weight)."""
    out = np.full((len(patch), 2), np.nan)
    lo, hi = -_CELL_MARGIN, 1.0 + _CELL_MARGIN
    w = 1e-6
    for pi in np.unique(patch):
        sel = np.nonzero(patch == pi)[0]
        p = plan.patches[pi]
        lu = p.u_range[1] - p.u_range[0]
        lv = p.v_range[1] - p.v_range[0]
        a = to_local(box[sel, 0], *p.u_range)
        b = to_local(box[sel, 1], *p.u_range)
        c = to_local(box[sel, 2], *p.v_range)
        d = to_local(box[sel, 3], *p.v_range)
        nu = b - a < w
        a, b = np.where(nu, a - w, a), np.where(nu, b + w, b)
        nv = d - c < w
        c, d = np.where(nv, c - w, c), np.where(nv, d + w, d)
        a, b, c, d = (np.clip(x, lo, hi) for x in (a, b, c, d))
        nets = _surface_restrict_many(p.net, a, b, c, d)
        good = np.all(nets[..., -1] > 0, axis=(1, 2)) & np.all(np.isfinite(nets), axis=(1, 2, 3))
        if good.any():
            g = _gradient_bounds_unchecked(nets[good])  # (good: finite, positive weights)
            gs = sel[good]
            out[gs, 0] = g[:, 0] / ((b[good] - a[good]) * lu)
            out[gs, 1] = g[:, 1] / ((d[good] - c[good]) * lv)
    return out


def _plan_faces_all(model: Model, faces: list, tol: float, method: str, shares: dict) -> list[_FacePlan]:
    """The tessellator's plans of ``faces``: their own and seed plans
    (:func:`_plan_faces_seeded`), the flat and straight-pcurve budget shares, the ruled
    and exact-derivative seeds."""
    plans = _plan_faces_seeded(list(faces), tol, method, shares)
    flat_share = float(shares.get("flat_sliver", _FLAT_SLIVER_SHARE))
    cand = []
    for plan in plans:
        if plan.ok and flat_share > plan.eps_sliver / max(plan.report.eps_interior, 1e-300):
            edge_tol = _edge_tolerance(model, plan.face)
            avail = plan.report.eps_interior
            # the mismatch must leave room: judged by the model's own edge tolerances
            # (the bound is recomputed from the measured mismatch in any case)
            if edge_tol <= 0.05 * avail:
                cand.append(plan)
    flags = _are_flat(cand, [_FLAT_EPS_SHARE * p.report.eps_interior for p in cand])
    for plan, flat in zip(cand, flags):
        if flat:
            plan.flat = True
            plan.eps_sliver = flat_share * plan.report.eps_interior
    # faces whose pcurves are all straight in (u, v) have no chord/arc sliver at all
    # (h_k = 0): their sliver share goes to the boundary triangles (docs/guarantee.md,
    # section 7, "Budget in practice"), where the model's tolerances leave room
    straight_share = float(shares.get("straight_sliver", _STRAIGHT_SLIVER_SHARE))
    for plan in plans:
        if plan.ok and not plan.flat and straight_share < plan.eps_sliver / max(plan.report.eps_interior, 1e-300):
            edge_tol = _edge_tolerance(model, plan.face)
            if edge_tol <= 0.05 * plan.report.eps_interior and _negligible_slivers(
                    plan, straight_share * plan.report.eps_interior):
                plan.eps_sliver = straight_share * plan.report.eps_interior
    _apply_ruled(plans, model, shares)
    _apply_revolution(plans, shares)
    return plans


def _boundary_columns_numpy(edges: list, counts: list, revs: list, loop_n: list):
    """The index columns of :meth:`_Tessellator.boundary` in numpy (the reference of
    ``ratess._cdomain.boundary_columns``): per use (its edge, its point count ``K - 1``,
    whether it is walked against the edge) its points' ``keys`` (edge, sample index) and
    ``owner`` (edge, index of the interval starting there), and the loops' (``loop_n``
    points each, in a row) closed chains ``segs``; each ``(B, 2)`` int64."""
    cnt = np.array(counts, dtype=np.int64)
    B = int(cnt.sum())
    e_col = np.repeat(np.array(edges, dtype=np.int64), cnt)
    c_col = np.repeat(cnt, cnt)
    r_col = np.repeat(np.array(revs, dtype=bool), cnt)
    j = np.arange(B) - np.repeat(np.cumsum(cnt) - cnt, cnt)  # position within its use
    # sample index: j along the edge, K - 1 - j against it; the interval starting at
    # each point: j along, the one between samples K - 2 - j and K - 1 - j against
    idx = np.where(r_col, c_col - j, j)
    own = np.where(r_col, c_col - 1 - j, j)
    ln = np.array(loop_n, dtype=np.int64)
    first = np.repeat(np.cumsum(ln) - ln, ln)  # each point's loop start
    size = np.repeat(ln, ln)
    i = np.arange(B)
    segs = np.stack([i, first + (i - first + 1) % size], axis=1)
    return np.stack([e_col, idx], axis=1), segs, np.stack([e_col, own], axis=1)


def _weighted_cuts(weights: list, c: int) -> list[tuple[int, int]]:
    """At most ``c`` consecutive ranges ``[a, b)`` covering ``range(len(weights))``,
    none empty, each ending where the running sum of the (positive) ``weights`` first
    reaches its share ``i / c`` of the total; ``[]`` for no weights."""
    n = len(weights)
    if n == 0:
        return []
    c = max(min(int(c), n), 1)
    run = np.cumsum(np.asarray(weights, dtype=np.float64))
    ends = np.searchsorted(run, run[-1] * np.arange(1, c) / c) + 1  # (first index reaching each share) + 1
    cuts = [0, *sorted(set(np.minimum(ends, n).tolist()) - {0, n}), n]
    return list(zip(cuts[:-1], cuts[1:]))


def _plan_faces_team(model: Model, tol: float, method: str, shares: dict, team: Team) -> list[_FacePlan]:
    """:func:`_plan_faces_all` of every face by a team: the faces cut into as many
    chunks as the team has processes (balanced by patch count, round robin from the
    largest), one chunk planned per process, every plan then in every process with its
    ``face`` the model's own object again (a plan depends on its own face only)."""
    k = team.size
    order = sorted(range(len(model.faces)), key=lambda i: (-len(model.faces[i].patches), i))
    chunks = [sorted(order[j::k]) for j in range(k)]
    def one(ch):
        out = _plan_faces_all(model, [model.faces[i] for i in ch], tol, method, shares)
        for pl in out:
            _strip_plan(pl)
        return out

    res = team.map(one, chunks, weights=[sum(len(model.faces[i].patches) for i in ch) for ch in chunks],
                   min_items=2)
    plans: list = [None] * len(model.faces)
    for ch, (raised, val) in zip(chunks, res):
        if raised:
            raise val
        for i, pl in zip(ch, val):
            _unstrip_plan(pl, model.faces[i])
            plans[i] = pl
    return plans


# the caches of stacked nets a plan may keep in its __dict__ (_patch_stacks), copies of
# its patches' nets: not sent between processes, recomputed where asked for
_PLAN_CACHES = ("_stacks", "_slots")


def _strip_plan(plan: _FacePlan) -> None:
    """Take out of ``plan`` (and of its seed plans) what every process of a team has:
    the face, and the patches that are the face's own (each replaced by its position in
    ``face.patches``; :func:`_unstrip_plan` puts them back), and drop its caches.  The
    plans of a large model are mostly their faces' patches: sending them cost 0.2 s
    each way on bug31670 (7 MB; session 17)."""
    face = plan.face
    own = {id(q): j for j, q in enumerate(face.patches)}
    for pl in _plan_layers(plan):
        pl.face = None
        pl.patches = [own.get(id(q), q) for q in pl.patches]
        for k in _PLAN_CACHES:
            pl.__dict__.pop(k, None)
        if pl.use_bulge_memo is not None:
            pl.use_bulge_memo = (None, pl.use_bulge_memo[1])


def _unstrip_plan(plan: _FacePlan, face: Face) -> None:
    """Undo :func:`_strip_plan` with the process's own ``face``."""
    for pl in _plan_layers(plan):
        pl.face = face
        pl.patches = [face.patches[q] if isinstance(q, int) else q for q in pl.patches]
        if pl.use_bulge_memo is not None:
            pl.use_bulge_memo = (face, pl.use_bulge_memo[1])


def _plan_layers(plan: _FacePlan) -> list:
    """The plan and the seed plans it holds (its seed, and the one kept in
    ``seed_backup``)."""
    out = [plan]
    for s in (plan.seed, plan.seed_backup[0] if plan.seed_backup is not None else None):
        if s is not None and all(s is not x for x in out):
            out.append(s)
    return out


# ----------------------------------------------------------------------------- faces


def _patch_table(plan: _FacePlan):
    """``(nets, u0, u1, v0, v1 (P,))`` of the plan's patches: ``nets (P, n+1, m+1, 4)``
    stacked for :func:`ratess.bezier.surface_points_many` when they share one net shape
    (one B-spline surface's cells do), else the list of nets.  Kept on the plan while its
    patch list holds the same nets."""
    pats = plan.patches
    memo = plan.patch_table_memo
    if memo is not None and len(memo[0]) == len(pats) and all(a is p.net for a, p in zip(memo[0], pats)):
        return memo[1]
    nets = [p.net for p in pats]
    if nets and all(n.shape == nets[0].shape for n in nets):
        nets = np.stack(nets)
    table = (nets, np.array([p.u_range[0] for p in pats]), np.array([p.u_range[1] for p in pats]),
             np.array([p.v_range[0] for p in pats]), np.array([p.v_range[1] for p in pats]))
    plan.patch_table_memo = ([p.net for p in pats], table)
    return table


def _table_params(plan: _FacePlan, uv: np.ndarray):
    """``(nets, patch, s, t, lu, lv)``: the plan's patch table's nets (:func:`_patch_table`),
    the patch of each point's cell of ``uv (N, 2)`` (face parameters), the point's Bézier
    parameters ``s, t (N,)`` in that patch (not clipped) and the patch's parameter lengths
    ``lu, lv (N,)``."""
    nets, u0, u1, v0, v1 = _patch_table(plan)
    patch, has = plan.cells(uv)
    patch = np.where(has, patch, 0)
    lu, lv = u1[patch] - u0[patch], v1[patch] - v0[patch]
    return nets, patch, (uv[:, 0] - u0[patch]) / lu, (uv[:, 1] - v0[patch]) / lv, lu, lv


class _Tessellator:
    progress: Callable[[int, int], None] | None = None  # see tessellate()

    def __init__(self, model: Model, tol: float, method: str, shares: dict, workers: int = 1,
                 team: Team | None = None):
        self.model = model
        self.workers = workers
        self.team = team  # processes running this tessellation together (ratess.parallel.Team)
        self.tol = tol
        self.method = method
        # (planned in one process without a team: its batches over all faces' patches
        # amortize their numpy calls better than chunks in two forked processes do;
        # docs/benchmarks.md, "Lever 5 (time), session 6: worker processes")
        if team is not None and team.size > 1:
            self.plans = _plan_faces_team(model, tol, method, shares, team)
        else:
            self.plans = _plan_faces_all(model, list(model.faces), tol, method, shares)
        self.restricted = bool(shares.get("restricted", False))
        self.edge_spacing = float(shares.get("edge_spacing", 0.0))
        self.conic_seed = bool(shares.get("conic_seed", True))
        self.fill_gaps = bool(shares.get("fill_gaps", True))
        self.respace = bool(shares.get("respace", True))
        self.edge_must: dict[int, np.ndarray] = {}  # edge -> its uses' mandatory parameters
        self.edge_spacing_of: dict[int, float] = {}  # edge -> the spacing its sampling used
        self.uses_of_edge: dict[int, list[tuple[int, int, int]]] = {}
        for f in model.faces:
            for li, loop in enumerate(f.loops):
                for ui, use in enumerate(loop.uses):
                    self.uses_of_edge.setdefault(use.edge, []).append((f.index, li, ui))
        self.edge_t: dict[int, np.ndarray] = {}
        # boundary repairs (ratess.repair): per face, how far repairs have gone (0 none,
        # 1 projection, 2 untangling; it never goes back), the uses whose samples are
        # projected onto the surface, and the (u, v) (in edge-parameter order) the last
        # meshing of the face used for each use moved off its pcurve
        self.repair_level: dict[int, int] = {}
        self.projected: set[tuple[int, int, int]] = set()
        self.moved_uv: dict[tuple[int, int, int], np.ndarray] = {}
        # results kept for a later call on the same samples (checked by value: an edge's
        # parameters change when it is split or refined for another face)
        self._sliver_memo: dict[tuple[int, int, int], tuple] = {}  # use -> (t, sliver, inside), ends None
        self._mismatch_memo: dict[tuple[int, int, int], tuple] = {}  # use -> (t, uv, value)
        self._points_memo: dict[int, EdgeSamples] = {}
        self._uv_memo: dict[tuple[int, int, int], tuple] = {}  # use -> (t, pcurve(t)); read-only arrays
        self._orient_memo: dict[int, list] = {}  # id(loop) -> _orientations(loop)
        self._fallen_back: set[int] = set()  # faces whose edges got the grid spacing back

    def _map(self, fn, items, *, weights, min_items: int, tick=None) -> list:
        """``fn`` over ``items`` as :func:`ratess.parallel.fork_map` returns it: by the
        team when there is one (every process gets every result), else by processes
        forked for this call."""
        if self.team is not None and self.team.size > 1:
            return self.team.map(fn, items, weights=weights, min_items=min(min_items, _TEAM_MIN_ITEMS), tick=tick)
        return fork_map(fn, items, self.workers, weights=weights, min_items=min_items, tick=tick)

    # -- edges
    def sample_edges(self) -> None:
        n = len(self.model.edges)
        weights = [1 + len(self.uses_of_edge.get(e, [])) for e in range(n)]
        teamed = self.team is not None and self.team.size > 1
        parallel = n >= _TEAM_MIN_ITEMS if teamed else (self.workers > 1 and n >= _PARALLEL_MIN_EDGES)
        size = self.team.size if teamed else self.workers
        chunks = _weighted_cuts(weights, size * _EDGE_CHUNKS_PER_WORKER if parallel else 1)
        res = self._map(self._sample_edge_range, chunks, weights=[sum(weights[a:b]) for a, b in chunks], min_items=2)
        vals = []
        for raised, val in res:
            if raised:  # (the first failing edge's, as in a loop over the edges)
                raise val
            vals.extend(val)
        for e, (t, must_t, spacing, memos) in enumerate(vals):
            if must_t is not None:
                self.edge_must[e] = must_t
            self.edge_spacing_of[e] = spacing
            self._sliver_memo.update(memos)
            self.edge_t[e] = t

    def _sample_edge_range(self, bounds: tuple[int, int]) -> list:
        """:meth:`_sample_edge` of the edges ``a <= e < b`` (``bounds`` ``(a, b)``), in
        order, with the knot crossings of their uses found in one batch
        (:func:`ratess.edges.knot_crossings_many`: a use's crossings depend on its pcurve
        and face only, whatever the batch); raises what the first failing edge raises."""
        a, b = bounds
        keys = [(f, li, ui) for e in range(a, b) for f, li, ui in self.uses_of_edge.get(e, []) if self.plans[f].ok]
        queries = []
        for f, li, ui in keys:
            plan = self.plans[f]
            queries.append((plan.face.loops[li].uses[ui].pcurve, plan.u_knots[1:-1], plan.v_knots[1:-1]))
        crossings = dict(zip(keys, knot_crossings_many(queries)))
        return [self._sample_edge(e, crossings) for e in range(a, b)]

    def _sample_edge(self, e: int, crossings: dict):
        """The samples of edge ``e`` (its seed, its faces' mandatory parameters, every
        use's needs) as ``(t, must_t or None, spacing, sliver memos)``; changes nothing
        (run in a worker process by :meth:`sample_edges`)."""
        uses = self.uses_of_edge.get(e, [])
        eps = min(
            (self.plans[f].report.eps_boundary for f, _, _ in uses if self.plans[f].ok),
            default=self.tol,
        )
        live = [(f, li, ui) for f, li, ui in uses if self.plans[f].ok]
        # the seed (conic pieces: their exact chord distance), with the faces'
        # mandatory samples in place of seed samples (session 4)
        t = _edge_initial_params(self.model, e, max(eps, 1e-300), "new-tw", conic=self.conic_seed)
        must = [_use_must(self.plans[f], self.plans[f].face.loops[li].uses[ui].pcurve, crossings[(f, li, ui)])
                for f, li, ui in live]
        must_t = None
        if must:
            must_t = np.concatenate(must)
            t = _fill_gaps(t, must_t) if self.fill_gaps else merge_params([t, must_t], t[0], t[-1])
        # an edge whose faces are all flat or ruled drops the grid-spacing requirement
        # (edge_spacing, default 0: their boundary triangles ask for the splits they
        # need); one next to a doubly curved face keeps it, whose boundary density
        # suits the grid triangles along it (docs/benchmarks.md, "Lever 3, session 4")
        lean = bool(live) and all(self.plans[f].flat or len(self.plans[f].ruled) == len(self.plans[f].patches)
                                  for f, _, _ in live)
        spacing = self.edge_spacing if lean else 1.0
        memos = {}
        for f, li, ui in live:
            plan = self.plans[f]
            use = plan.face.loops[li].uses[ui]
            memo: list = []
            t = _use_params(plan, use.pcurve, t, memo, spacing)
            if memo:
                memos[(f, li, ui)] = tuple(memo)
        return t, must_t, spacing, memos

    def _spacing_fallback(self, f: int) -> set[int]:
        """Once per face whose edges were sampled without the grid-spacing requirement
        (``edge_spacing < 1``): when its meshing fails (a triangulation error, or a
        refinement that stops uncertified without asking for boundary splits), refine the
        samples of its edges to the grid spacing (as in session 3) and return the faces
        to redo (every face using a changed edge, and ``f``); empty when there is nothing
        to fall back to."""
        if self.edge_spacing >= 1.0 or f in self._fallen_back:
            return set()
        self._fallen_back.add(f)
        plan = self.plans[f]
        redo = set()
        for loop in plan.face.loops:
            for use in loop.uses:
                t = self.edge_t[use.edge]
                t2 = _use_params(plan, use.pcurve, t, None, 1.0)
                if len(t2) != len(t):
                    self.edge_t[use.edge] = t2
                    redo.update(g for g, _, _ in self.uses_of_edge.get(use.edge, []) if self.plans[g].ok)
        return redo | {f} if redo else set()

    def face_mismatch(self, plan: _FacePlan) -> float:
        """Largest |C_e(t_k) - S(uv_k)| over the face's boundary samples, ``uv_k`` the
        sample's (u, v) as meshed (the pcurve's, or a repaired one)."""
        worst = 0.0
        miss = []  # (key, t, uv, points) of the uses to measure, in one surface evaluation
        for li, loop in enumerate(plan.face.loops):
            for ui, use in enumerate(loop.uses):
                key = (plan.face.index, li, ui)
                t = self.edge_t[use.edge]
                uv = self.use_uv(plan, li, ui)
                hit = self._mismatch_memo.get(key)
                # (the same objects first: the memo's arrays are usually the current ones)
                if hit is not None and ((hit[0] is t or np.array_equal(hit[0], t))
                                        and (hit[1] is uv or np.array_equal(hit[1], uv))):
                    worst = max(worst, hit[2])
                else:
                    miss.append((key, t, uv, self.edge_points(use.edge).points))
        if miss:
            S = self.surface_points(plan, np.concatenate([m[2] for m in miss]))
            # every sample's distance in one call, each use's largest by reduceat (the
            # same rows and the same maxima as use by use)
            d = np.linalg.norm(np.concatenate([m[3] for m in miss]) - S, axis=1)
            starts = np.cumsum([0] + [len(m[2]) for m in miss[:-1]])
            for (key, t, uv, _), value in zip(miss, np.maximum.reduceat(d, starts).tolist()):
                self._mismatch_memo[key] = (t, uv, value)
                worst = max(worst, value)
        return worst

    def use_sliver(self, plan: _FacePlan, li: int, ui: int, ends: np.ndarray | None):
        """:func:`_sliver` of use ``ui`` of loop ``li`` on the edge's current samples
        (reusing what edge sampling computed on the same samples, when ``ends`` is None)."""
        use = plan.face.loops[li].uses[ui]
        t = self.edge_t[use.edge]
        if ends is None:
            hit = self._sliver_memo.get((plan.face.index, li, ui))
            if hit is not None and np.array_equal(hit[0], t):
                return hit[1], hit[2]
        return _sliver(plan, use.pcurve, t, ends=ends)

    def use_uv(self, plan: _FacePlan, li: int, ui: int, *, current: bool = True) -> np.ndarray:
        """``(K, 2)`` (u, v) of the samples of use ``ui`` of loop ``li``, in edge-parameter
        order: what the last meshing of the face used (``current``) if a repair moved
        them, else the pcurve's, projected onto the surface where the face asked for it."""
        key = (plan.face.index, li, ui)
        use = plan.face.loops[li].uses[ui]
        t = self.edge_t[use.edge]
        if current and key in self.moved_uv and len(self.moved_uv[key]) == len(t):
            return self.moved_uv[key]
        hit = self._uv_memo.get(key)
        if hit is not None and hit[0] is t:
            uv = hit[1]
        else:
            uv = evaluate(use.pcurve, t)
            uv.flags.writeable = False
            self._uv_memo[key] = (t, uv)
        if key in self.projected:
            uv = uv.copy()
            c = self.edge_points(use.edge).points
            # samples on interior knot lines (knot crossings) stay on them: the knot-line
            # constraints pass through them
            fixed = np.zeros(uv.shape, dtype=bool)
            for axis, kn in ((0, plan.u_knots), (1, plan.v_knots)):
                inner = kn[1:-1]
                if inner.size:
                    j = np.clip(np.searchsorted(inner, uv[:, axis]), 1, inner.size) - 1
                    near = np.minimum(np.abs(uv[:, axis] - inner[j]),
                                      np.abs(uv[:, axis] - inner[np.minimum(j + 1, inner.size - 1)]))
                    fixed[:, axis] = near <= 1e-9 * (kn[-1] - kn[0])
            uv = repair.project_to_surface(uv, c, lambda x: self.surface_derivs_face(plan, x), fixed=fixed)
        return uv

    @staticmethod
    def surface_derivs_face(plan: _FacePlan, uv: np.ndarray):
        """``(S, S_u, S_v)``, each ``(N, 3)``, in face parameters at ``uv (N, 2)``, each
        point on the patch of its cell (extrapolated just outside it): one call over the
        plan's patch table (:func:`ratess.bezier.surface_first_derivs_many`; session 23:
        a loop over the cells' patches, with the second partials, had taken 0.15 s of
        the boundary projections on corpus bug32596 at 1e-3)."""
        nets, patch, s_, t_, lu, lv = _table_params(plan, uv)
        S, Su, Sv = surface_first_derivs_many(nets, patch, s_, t_)
        return S, Su / lu[:, None], Sv / lv[:, None]

    @staticmethod
    def _surface_derivs_face_reference(plan: _FacePlan, uv: np.ndarray):
        """:meth:`surface_derivs_face` patch by patch with :func:`ratess.bezier.surface_derivs`
        (as first written; the tests' reference)."""
        patch, has = plan.cells(uv)
        patch = np.where(has, patch, 0)
        S = np.empty((len(uv), 3))
        Su = np.empty((len(uv), 3))
        Sv = np.empty((len(uv), 3))
        for pi in np.unique(patch):
            sel = patch == pi
            p = plan.patches[pi]
            lu = p.u_range[1] - p.u_range[0]
            lv = p.v_range[1] - p.v_range[0]
            d = surface_derivs(p.net, to_local(uv[sel, 0], *p.u_range), to_local(uv[sel, 1], *p.v_range))
            S[sel], Su[sel], Sv[sel] = d[0], d[1] / lu, d[2] / lv
        return S, Su, Sv

    @classmethod
    def surface_points(cls, plan: _FacePlan, uv: np.ndarray) -> np.ndarray:
        """``S(uv)`` for face parameters ``uv (N, 2)``, each point on the patch of its cell
        (extrapolated just outside it)."""
        return cls._table_points(plan, uv, clip=False, normals=False)

    @classmethod
    def surface_normals(cls, plan: _FacePlan, uv: np.ndarray) -> np.ndarray:
        """``S_u x S_v`` (not normalized, in each patch's Bézier parameters) at face
        parameters ``uv (N, 2)``, each point on the patch of its cell, clipped into it."""
        return cls._table_points(plan, uv, clip=True, normals=True)

    @staticmethod
    def _table_points(plan: _FacePlan, uv: np.ndarray, clip: bool, normals: bool) -> np.ndarray:
        """The points or the normals' cross products of :meth:`surface_points` and
        :meth:`surface_normals`, in each cell's patch at its Bézier parameters:
        :func:`ratess.bezier.surface_points_many` on the stacked nets, or its numpy
        reference patch by patch where the nets differ in shape (:func:`_patch_table`)."""
        nets, patch, s_, t_, _, _ = _table_params(plan, uv)
        if clip:
            s_, t_ = _uclip(s_, 0.0, 1.0), _uclip(t_, 0.0, 1.0)
        if isinstance(nets, list):
            return _surface_points_numpy(nets, patch, s_, t_, normals=normals)
        return surface_points_many(nets, patch, s_, t_, normals=normals)

    def set_boundary_eps(self, plan: _FacePlan) -> None:
        """Give the boundary triangles what the face's allowance leaves once the sliver
        allowance and the measured vertex mismatch (with a 25% margin for samples added
        later) are taken off, but never less than a quarter of it (a flat face: never less
        than :data:`_FLAT_EPS_SHARE` of it, which certifies all of its cells)."""
        self._apply_boundary_eps(plan, self._boundary_eps(plan))

    @staticmethod
    def _apply_boundary_eps(plan: _FacePlan, value) -> None:
        eps_bnd, rows = value
        plan.report.eps_boundary = eps_bnd
        for pl, sets in zip((plan, plan.seed) if plan.seed is not None else (plan,), rows):
            for sel, D, sc in sets:
                pl.D_bnd[sel] = D
                pl.s_bnd[sel] = sc

    def _boundary_eps(self, plan: _FacePlan):
        """What :meth:`set_boundary_eps` sets, as ``(eps_boundary, [[(patches, D_bnd rows,
        s_bnd rows)] per plan layer])``; changes nothing (run in worker processes)."""
        avail = plan.report.eps_interior
        delta = self.face_mismatch(plan)
        # samples a repair moved off their pcurves carry a sliver term of their own, which
        # edge sampling does not keep under the allowance: take it off as measured
        sliver = plan.eps_sliver
        for li, loop in enumerate(plan.face.loops):
            for ui, use in enumerate(loop.uses):
                ends = self.moved_uv.get((plan.face.index, li, ui))
                if ends is not None and len(ends) == len(self.edge_t[use.edge]):
                    sl, _ = _sliver(plan, use.pcurve, self.edge_t[use.edge], ends=ends)
                    sliver = max(sliver, float(sl.max(initial=0.0)))
        floor = _FLAT_EPS_SHARE if plan.flat else 0.25
        eps_bnd = max(avail - sliver - 1.25 * delta, floor * avail)
        rows = []
        for pl in (plan, plan.seed) if plan.seed is not None else (plan,):
            methods = pl.report.methods
            sets = []
            for m in set(methods):
                sel = [i for i in range(len(pl.patches)) if methods[i] == m]
                D, sc = _bounds_many([pl.patches[i].net for i in sel], eps_bnd, m)
                lu = np.array([abs(pl.patches[i].u_range[1] - pl.patches[i].u_range[0]) for i in sel])
                lv = np.array([abs(pl.patches[i].v_range[1] - pl.patches[i].v_range[0]) for i in sel])
                su, sv = 1.0 / lu, 1.0 / lv
                sets.append((sel, np.stack([D[:, 0] * su * su, D[:, 1] * su * sv, D[:, 2] * sv * sv], axis=1), sc))
            rows.append(sets)
        return eps_bnd, rows

    def refine_edge(self, e: int, asked: dict) -> None:
        """The faces ask for intervals ``asked {k: ratio}`` of edge ``e`` to be shorter
        (``ratio``: how much too long, about quadratically; +inf: unknown).  With
        ``shares["respace"]`` (default on), each run of intervals between two of the
        edge's mandatory samples that holds an asked interval is re-sampled with
        ``max(n + 1, ceil(1.02 n sqrt(r)))`` intervals (``n`` its intervals, ``r`` the
        largest asked ratio in it) at equal steps of its current sample index (so the
        seed's density is kept), when that adds no more samples than the midpoint
        splits would; then every use's needs (sliver, spacing) are applied again
        (:func:`_use_params`).  Otherwise the asked intervals are halved
        (:meth:`split_edge`).  Only where samples go changes: every face using the edge
        is meshed and certified again."""
        ks = np.array(sorted(asked), dtype=np.int64)
        if not self.respace:
            self.split_edge(e, ks)
            return
        t = self.edge_t[e]
        must = self.edge_must.get(e)
        if must is None:
            self.split_edge(e, ks)
            return
        # run boundaries: the samples equal to mandatory parameters (and both ends)
        is_must = np.isin(t, must)
        is_must[0] = is_must[-1] = True
        bounds = np.flatnonzero(is_must)
        run_of = np.searchsorted(bounds, np.arange(len(t) - 1), side="right") - 1  # interval -> run
        halve = []
        mids = np.zeros(0)
        parts = [t[:1]]
        changed = False
        for j in range(len(bounds) - 1):
            a, b = int(bounds[j]), int(bounds[j + 1])
            n = b - a
            mine = ks[run_of[ks] == j]
            seg = t[a:b + 1]
            if len(mine):
                r = max(asked[int(k)] for k in mine)
                n_new = max(n + 1, math.ceil(1.02 * n * math.sqrt(r))) if math.isfinite(r) else math.inf
                if n_new - n <= len(mine):
                    seg = np.interp(np.linspace(0.0, float(n), int(n_new) + 1), np.arange(n + 1, dtype=np.float64), seg)
                    seg[0], seg[-1] = t[a], t[b]
                    changed = True
                else:
                    halve.extend(int(k) for k in mine)
            parts.append(seg[1:])
        if halve:
            mids = 0.5 * (t[np.array(halve)] + t[np.array(halve) + 1])
        if changed:
            t2 = np.concatenate(parts)
            # the mandatory samples stay, whatever the run boundaries above found
            t2 = merge_params([t2, must[(must > t[0]) & (must < t[-1])], mids], t[0], t[-1])
            spacing = self.edge_spacing_of.get(e, 1.0)
            for f, li, ui in self.uses_of_edge.get(e, []):
                plan = self.plans[f]
                if plan.ok:
                    t2 = _use_params(plan, plan.face.loops[li].uses[ui].pcurve, t2, None, spacing)
            self.edge_t[e] = t2
        else:
            self.edge_t[e] = merge_params([t, mids], t[0], t[-1])

    def split_edge(self, e: int, k: np.ndarray) -> None:
        """Insert the midpoints of intervals ``k`` of edge ``e``."""
        t = self.edge_t[e]
        mids = 0.5 * (t[k] + t[k + 1])
        self.edge_t[e] = merge_params([t, mids], t[0], t[-1])

    def edge_points(self, e: int) -> EdgeSamples:
        t = self.edge_t[e]
        hit = self._points_memo.get(e)
        if hit is not None and hit.t is t:
            return hit
        hit = self._edge_points(e, t)
        hit.points.flags.writeable = False
        self._points_memo[e] = hit
        return hit

    def _edge_points(self, e: int, t: np.ndarray) -> EdgeSamples:
        edge = self.model.edges[e]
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
        pts = []
        edges, counts, revs = [], [], []  # per use: its edge, its point count (K - 1), reversed
        loop_n = []  # points per loop
        for li, loop in enumerate(plan.face.loops):
            n = 0
            for ui, (use, rev) in enumerate(zip(loop.uses, self._orientations(loop))):
                uv = self.use_uv(plan, li, ui, current=False)
                # every sample but the use's last, in walking order
                pts.append(uv[:0:-1] if rev else uv[:-1])
                edges.append(use.edge)
                counts.append(len(uv) - 1)
                revs.append(rev)
                n += len(uv) - 1
            loop_n.append(n)
        if _compiled_boundary_columns is not None:
            B = sum(counts)
            keys = np.empty((B, 2), dtype=np.int64)
            segs = np.empty((B, 2), dtype=np.int64)
            owner = np.empty((B, 2), dtype=np.int64)
            _compiled_boundary_columns(np.array(edges, dtype=np.int64), np.array(counts, dtype=np.int64),
                                       np.array(revs, dtype=np.uint8), np.array(loop_n, dtype=np.int64),
                                       keys, segs, owner)
        else:
            keys, segs, owner = _boundary_columns_numpy(edges, counts, revs, loop_n)
        return np.concatenate(pts), keys, segs, owner

    def _orientations(self, loop) -> list[bool]:
        """The direction to walk each use of a loop.  The B-rep's own orientation flags
        are taken unless they break the chain of (u, v) end points (seen on degenerate
        edges), in which case the direction that continues the chain wins (computed once
        per loop)."""
        hit = self._orient_memo.get(id(loop))
        if hit is None:
            hit = self._orient_memo[id(loop)] = self._orientations_of(loop)
        return hit

    def _orientations_of(self, loop) -> list[bool]:
        rows = []  # per use: its start and end as (x, y, w) rows, the point (x/w, y/w)
        for use in loop.uses:
            t0, t1 = self.model.edges[use.edge].t_range
            pcs = use.pcurve.pieces
            if t0 == pcs[0].t0 and t1 == pcs[-1].t1:
                # the pcurve's own ends: its first and last control points (evaluate gives
                # them exactly there: Bernstein rows (1, 0, ...) and (..., 0, 1))
                rows.append((pcs[0].net[0], pcs[-1].net[-1]))
                continue
            a, b = evaluate(use.pcurve, np.array([t0, t1]))
            rows.append(((a[0], a[1], 1.0), (b[0], b[1], 1.0)))  # (x / 1.0 is x)
        declared = [u.reversed for u in loop.uses]
        if len(rows) < 2:
            return declared
        R = np.array(rows, dtype=np.float64)  # (n, 2, 3)
        return _chain_orientations(R[..., :2] / R[..., 2:], declared)

    def _record_uv(self, plan: _FacePlan, buv: np.ndarray) -> None:
        """Remember, per use, the (u, v) the face is meshed with where it is not the
        pcurve's (a projection or an untangling moved it), in edge-parameter order."""
        f = plan.face.index
        pos = 0
        for li, loop in enumerate(plan.face.loops):
            n_loop = sum(len(self.edge_t[u.edge]) - 1 for u in loop.uses)
            start = pos
            for ui, (use, rev) in enumerate(zip(loop.uses, self._orientations(loop))):
                K = len(self.edge_t[use.edge])
                walk = buv[start + (pos - start + np.arange(K)) % n_loop]
                pos += K - 1
                uv = walk[::-1] if rev else walk
                key = (f, li, ui)
                if np.array_equal(uv, evaluate(use.pcurve, self.edge_t[use.edge])):
                    self.moved_uv.pop(key, None)
                else:
                    self.moved_uv[key] = uv

    def _repair_boundary(self, plan: _FacePlan, buv, bsegs, bowner, crossing):
        """Escalating repairs of a self-crossing boundary (``self.repair_level``): project
        the samples of the edges involved onto the surface, then cut lobes off.  Returns
        the repaired ``buv`` or None while it still crosses."""
        f = plan.face.index
        level = self.repair_level.get(f, 0)
        if level >= 1:
            # (a degenerate edge's samples are one point in 3D: nothing to project)
            involved = {int(e) for e in bowner[np.unique(crossing.ravel()), 0]
                        if self.model.edges[int(e)].curve is not None}
            new = [(f, li, ui) for li, loop in enumerate(plan.face.loops)
                   for ui, use in enumerate(loop.uses) if use.edge in involved]
            new = [k for k in new if k not in self.projected]
            if new:
                self.projected.update(new)
                buv2, _, _, _ = self.boundary(plan)
                if not len(domain.crossing_segments(buv2, bsegs)):
                    return buv2
                # the projection did not untangle the boundary: keep the pcurves
                self.projected.difference_update(new)
        if level >= 2:
            starts = np.cumsum([0] + [sum(len(self.edge_t[u.edge]) - 1 for u in loop.uses)
                                      for loop in plan.face.loops])
            fixed, moved, clean = repair.untangle_loops(buv, starts)
            if clean:
                log.debug("face %d: %d boundary samples moved to untangle its boundary", f, int(moved.sum()))
                return fixed
        return None

    @staticmethod
    def _face_weight(plan: _FacePlan) -> float:
        """The expected cost of meshing a face: its seed grid's cells (plus a constant)."""
        sp = plan.seeds
        cells = 0.0
        for i, p in enumerate(sp.patches):
            cells += (abs(p.u_range[1] - p.u_range[0]) / sp.du_face[i]) * (abs(p.v_range[1] - p.v_range[0]) / sp.dv_face[i])
        return 50.0 + min(cells, 1e7)

    def _mesh_faces_ahead(self, order: list[int], progress_base: int | None, final: bool = True) -> dict:
        """:meth:`mesh_face` of the faces of ``order`` that need no boundary repair,
        computed ahead in worker processes (:func:`ratess.parallel.fork_map`): ``{face:
        ((raised, value), the edge samples it used)}``; empty when serial.  Meshing a
        face changes nothing unless a repair runs, so a result computed ahead is the one
        the serial loop computes, as long as the face's edges still have the samples it
        was computed with (:meth:`_meshed` checks)."""
        teamed = self.team is not None and self.team.size > 1
        if self.workers <= 1 or len(order) < (_TEAM_MIN_ITEMS if teamed else _PARALLEL_MIN_FACES):
            return {}
        todo = [f for f in order if not self.repair_level.get(f, 0)]
        tick = None
        if progress_base is not None and self.progress is not None:
            count = [progress_base]

            def tick(k):
                count[0] += k
                self.progress(min(count[0], len(self.plans)), len(self.plans))
        res = self._map(lambda f: self.mesh_face(self.plans[f], final), todo,
                        weights=[self._face_weight(self.plans[f]) for f in todo],
                        min_items=_PARALLEL_MIN_FACES, tick=tick)
        return {f: (r, {u.edge: self.edge_t[u.edge] for loop in self.plans[f].face.loops for u in loop.uses})
                for f, r in zip(todo, res)}

    def _meshed(self, plan: _FacePlan, pre: dict, final: bool = True):
        """The face's :meth:`mesh_face`: the one computed ahead, if its edges kept their
        samples since, else computed now."""
        hit = pre.get(plan.face.index)
        if hit is not None:
            (raised, val), used = hit
            if all(self.edge_t[e] is t for e, t in used.items()):
                if raised:
                    raise val
                return val
        return self.mesh_face(plan, final)

    def mesh_face(self, plan: _FacePlan, final: bool = True):
        """Triangulate and certify one face.  Returns (triangulation data, boundary
        splits as (edge, interval) pairs).  ``final`` False: the caller will split the
        boundary intervals asked for and mesh the face again, so the refinement may stop
        at its boundary tail (``domain.refine``'s ``boundary_tail``)."""
        buv, bkeys, bsegs, bowner = self.boundary(plan)
        B = len(buv)
        if B < 3:
            raise ConversionError("boundary has fewer than three points")
        crossing = domain.crossing_segments(buv, bsegs)
        if len(crossing):
            fixed = self._repair_boundary(plan, buv, bsegs, bowner, crossing)
            if fixed is None:
                # chords of two nearby pcurves cross: sample those edges more finely first
                own = bowner[np.unique(crossing.ravel())]
                return None, buv, bkeys, [(int(e), int(k), math.inf) for e, k in own]
            buv = fixed
        if self.repair_level.get(plan.face.index, 0):
            # the repaired (u, v) change the measured mismatch: the boundary triangles
            # get what the allowance leaves with it
            self._record_uv(plan, buv)
            self.set_boundary_eps(plan)
        # grid points, per seed patch, away from the boundary
        sp = plan.seeds
        grids = []
        for i, p in enumerate(sp.patches):
            nu = max(int(round((p.u_range[1] - p.u_range[0]) / sp.du_face[i])), 1)  # exact: du_face = lu/nu
            nv = max(int(round((p.v_range[1] - p.v_range[0]) / sp.dv_face[i])), 1)
            ul = uniform_params(p.u_range[0], p.u_range[1], nu)
            vl = uniform_params(p.v_range[0], p.v_range[1], nv)
            grids.append((ul, vl, (1.0 / sp.du_face[i], 1.0 / sp.dv_face[i])))
        interior = domain.grid_points_many(grids, buv, bsegs, _GRID_GAP)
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
        segs.extend(_knot_constraints(plan, pts, buv, bsegs))
        segs = np.concatenate(segs)
        n_bseg = len(bsegs)
        # certificate: interior eps for triangles away from the boundary, boundary eps
        # for any triangle touching a boundary point

        tiny_u = 1e-9 * (plan.u_knots[-1] - plan.u_knots[0])
        tiny_v = 1e-9 * (plan.v_knots[-1] - plan.v_knots[0])

        # The triangulation runs in coordinates scaled by the face's typical grid steps,
        # so that a grid which is strongly anisotropic in (u, v) is (nearly) square there
        # and Delaunay does not fan long slivers across its rows.  Certificates are
        # computed back in face parameters.
        sc = np.array([1.0 / _median(sp.du_face), 1.0 / _median(sp.dv_face)])

        rev_first = bool(plan.face.native) and bool(plan.patches) and len(plan.revolution) == len(plan.patches)

        def ratio_fn(tri_s, touches):
            # touches: the triangle has a boundary sample as a vertex (refine's boundary_flags)
            tri_uv, patch, has, D, s = _cell_bounds(plan, sp, tri_s, sc, touches, tiny_u, tiny_v)
            if rev_first:
                # every patch has its exact-derivative certificate (a face kept in its own
                # parameters, ratess.native): it first, the others only where it fails
                r = np.full(len(tri_uv), np.inf)
                on = np.nonzero(has)[0]
                if len(on):
                    eps = np.where(touches[on], plan.report.eps_boundary, plan.report.eps_interior)
                    r[on] = _revolution_ratio_tri(plan, patch[on], tri_uv[on], eps)
                redo = np.nonzero(has & (r > 1.0))[0]
                if len(redo):
                    r[redo] = np.minimum(r[redo], triangle_ratio(D[redo], s[redo], tri_uv[redo]))
            else:
                r = triangle_ratio(D, s, tri_uv)
            if plan.ruled:
                redo = np.nonzero(has & (r > 1.0))[0]
                if len(redo):
                    eps = np.where(touches[redo], plan.report.eps_boundary, plan.report.eps_interior)
                    r[redo] = np.minimum(r[redo], _ruled_ratio_tri(plan, patch[redo], tri_uv[redo], eps))
            if plan.revolution and not rev_first:
                redo = np.nonzero(has & (r > 1.0))[0]
                if len(redo):
                    eps = np.where(touches[redo], plan.report.eps_boundary, plan.report.eps_interior)
                    r[redo] = np.minimum(r[redo], _revolution_ratio_tri(plan, patch[redo], tri_uv[redo], eps))
            if self.restricted and not rev_first:
                # a-posteriori: the bounds of the patch restricted to each failing
                # triangle's parameter box (docs/guarantee.md, section 7); not on the
                # faces with exact derivatives everywhere (as tight there, and on their
                # high-degree nets ten times the cost: session 12)
                redo = np.nonzero(has & (r > 1.0))[0]
                if len(redo):
                    eps = np.where(touches[redo], plan.report.eps_boundary, plan.report.eps_interior)
                    r[redo] = np.minimum(r[redo], _restricted_ratio(plan, patch[redo], tri_uv[redo], eps))
            return np.where(has, r, np.inf)

        def metric_fn(c_s):
            patch, has = sp.cells(c_s / sc)
            patch = np.where(has, patch, 0)
            return np.stack([1.0 / (sp.du_face[patch] * sc[0]), 1.0 / (sp.dv_face[patch] * sc[1])], axis=1)

        ref = domain.refine(pts * sc, segs, B, ratio_fn, metric_fn, max_rounds=80, n_boundary_segments=n_bseg,
                            boundary_tail=0.0 if final else _BOUNDARY_TAIL, boundary_flags=True)
        ref = dc_replace(ref, points=ref.points / sc)
        splits = []
        if len(ref.boundary_splits):
            own = bowner[ref.boundary_splits]
            splits = [(int(e), int(k), float(r)) for (e, k), r in zip(own, ref.boundary_split_ratio)]
        return ref, buv, bkeys, splits


    # -- the whole model
    def run(self):
        """Mesh every face; split shared edges where a face asks for it and redo the faces
        using them, until no face asks (or the rounds run out).  A face whose boundary
        keeps crossing itself stops asking after :data:`_MAX_CROSSING_ROUNDS` rounds."""
        self.sample_edges()
        ok = [plan for plan in self.plans if plan.ok]
        res = self._map(self._boundary_eps, ok, weights=[self._face_weight(p) for p in ok],
                        min_items=_PARALLEL_MIN_FACES)
        for plan, (raised, val) in zip(ok, res):
            if raised:
                raise val
            self._apply_boundary_eps(plan, val)
        pending = {p.face.index for p in self.plans if p.ok}
        results: dict[int, tuple] = {}
        crossing: dict[int, int] = {}  # face -> rounds its boundary was found crossing
        asking: set[int] = set()  # faces whose last meshing asked for edge splits
        for rnd in range(_MAX_OUTER_ROUNDS + 1):
            if not pending:
                break
            last = rnd == _MAX_OUTER_ROUNDS
            split_req: dict[int, set] = {}
            again: set[int] = set()  # faces to redo after a spacing fallback
            order = sorted(pending)
            done0 = len(self.plans) - len(pending)  # unmeshable count as done
            pre = self._mesh_faces_ahead(order, done0 if rnd == 0 else None, last)
            for i, f in enumerate(order):
                plan = self.plans[f]
                if rnd == 0 and self.progress is not None and f not in pre:
                    self.progress(done0 + i, len(self.plans))
                try:
                    ref, buv, bkeys, splits = self._meshed(plan, pre, last)
                except RatessError as exc:
                    if not last and plan.seed_backup is not None:
                        # the exact-derivative seeds made a triangulation fail (a seed
                        # point on a degenerate part of the domain): the face's own seeds
                        log.info("face %d: %s; back to its subdivision seeds", f, exc)
                        plan.seed, plan.du_face, plan.dv_face = plan.seed_backup
                        plan.seed_backup = None
                        again.add(f)
                        results.pop(f, None)
                        continue
                    redo = None if last else self._spacing_fallback(f)
                    if redo:
                        log.info("face %d: %s; its edges get the grid spacing", f, exc)
                        again.update(redo)
                        results.pop(f, None)
                        continue
                    plan.report.problems.append(f"triangulation failed: {exc}")
                    plan.ok = False
                    results.pop(f, None)
                    asking.discard(f)
                    continue
                if ref is None:
                    crossing[f] = crossing.get(f, 0) + 1
                    results.pop(f, None)
                    if crossing[f] >= _PROJECT_AFTER:
                        self.repair_level[f] = max(self.repair_level.get(f, 0), 1)
                    if crossing[f] >= _UNTANGLE_AFTER:
                        self.repair_level[f] = 2
                    if crossing[f] > _MAX_CROSSING_ROUNDS:
                        splits = []
                else:
                    crossing.pop(f, None)
                    results[f] = (ref, buv, bkeys)
                    plan.report.refinement_rounds += ref.rounds
                    if not ref.certified and not splits and not last:
                        redo = self._spacing_fallback(f)
                        if redo:
                            again.update(redo)
                            continue
                if splits and not last:
                    asking.add(f)
                    for e, k, r in splits:
                        req = split_req.setdefault(e, {})
                        req[k] = max(req.get(k, 0.0), r)
                elif splits:
                    asking.add(f)
                else:
                    asking.discard(f)
            pending = set(again)
            for e, ks in split_req.items():
                self.refine_edge(e, ks)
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


def _knot_lines(plan, pts: np.ndarray) -> list[tuple]:
    """The interior knot lines of ``plan`` with two points or more of ``pts (P, 2)`` on
    them (within 1e-9 of the knot range): ``(axis, k, scale, a, b)`` each, ``a, b`` the
    index pairs of consecutive points along the line."""
    lines = []
    for axis, knots in ((0, plan.u_knots[1:-1]), (1, plan.v_knots[1:-1])):
        other = 1 - axis
        kn = plan.u_knots if axis == 0 else plan.v_knots
        scale = 1e-9 * (kn[-1] - kn[0])
        for k in knots:
            on = np.nonzero(np.abs(pts[:, axis] - k) <= scale)[0]
            if len(on) < 2:
                continue
            on = on[np.argsort(pts[on, other], kind="stable")]
            lines.append((axis, k, scale, on[:-1], on[1:]))
    return lines


def _knot_line_pairs(pts: np.ndarray, ba: np.ndarray, bb: np.ndarray, line: tuple,
                     inside: np.ndarray) -> np.ndarray | None:
    """The pieces ``(C, 2)`` of one knot line (:func:`_knot_lines`) kept as constraints:
    of positive length, their midpoint ``inside`` the domain, crossed by no boundary
    segment ``ba (S, 2) -> bb (S, 2)``; None when there is none."""
    axis, k, scale, a, b = line
    other = 1 - axis
    lo, hi = pts[a, other], pts[b, other]
    sel = (hi > lo) & inside
    # boundary segments properly crossing the line u = k (ends on the line within
    # `scale` count as on it, not across)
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
    return np.stack([a[sel], b[sel]], axis=1) if sel.any() else None


def _knot_constraints(plan, pts: np.ndarray, buv: np.ndarray, bsegs: np.ndarray) -> list[np.ndarray]:
    """Constraint polylines along interior knot lines, inside the domain: the points
    on a knot line (grid points and boundary samples at pcurve crossings), sorted
    along it, joined where the piece between two of them lies inside the domain and
    crosses no boundary segment: ``[(C, 2)]`` int64 index pairs into ``pts (P, 2)`` (the
    boundary samples ``buv (B, 2)`` first, joined by ``bsegs (S, 2)``).  Every line's
    piece midpoints are classified in one call (each point's class is its own: the
    same arrays as :func:`_knot_constraints_reference`, line by line)."""
    lines = _knot_lines(plan, pts)
    if not lines:
        return []
    inside = domain.inside_domain(np.concatenate([0.5 * (pts[ln[3]] + pts[ln[4]]) for ln in lines]), buv, bsegs)
    ba, bb = buv[bsegs[:, 0]], buv[bsegs[:, 1]]
    out = []
    pos = 0
    for ln in lines:
        got = _knot_line_pairs(pts, ba, bb, ln, inside[pos:pos + len(ln[3])])
        pos += len(ln[3])
        if got is not None:
            out.append(got)
    return out


def _knot_constraints_reference(plan, pts: np.ndarray, buv: np.ndarray, bsegs: np.ndarray) -> list[np.ndarray]:
    """:func:`_knot_constraints` with each line's midpoints classified on their own (as
    first written; the tests' reference)."""
    ba, bb = buv[bsegs[:, 0]], buv[bsegs[:, 1]]
    out = []
    for ln in _knot_lines(plan, pts):
        got = _knot_line_pairs(pts, ba, bb, ln, domain.inside_domain(0.5 * (pts[ln[3]] + pts[ln[4]]), buv, bsegs))
        if got is not None:
            out.append(got)
    return out


def _chain_gaps(E: np.ndarray, flags: list[bool]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For a loop's uses walked in the directions ``flags`` (``E (n, 2, 2)``: each use's
    (start, end) in edge direction, n >= 2): ``(terms, flip_own, flip_prev)``, each
    ``(n,)``.  ``terms[k]``: the distance from use k's last point to use k+1's first (the
    next after the last is the first); with use i alone flipped, ``terms[i]`` becomes
    ``flip_own[i]`` and ``terms[i-1]`` becomes ``flip_prev[i]`` (flipping a use swaps
    its first and last points)."""
    rev = np.array(flags, dtype=bool)[:, None]
    last = np.where(rev, E[:, 0], E[:, 1])
    first = np.where(rev, E[:, 1], E[:, 0])
    n = len(E)
    nxt = np.arange(1, n + 1)
    nxt[-1] = 0
    prv = np.arange(-1, n - 1)
    prv[0] = n - 1

    def dist(d):
        return np.hypot(d[:, 0], d[:, 1])

    return dist(last - first[nxt]), dist(first - first[nxt]), dist(last[prv] - last)


def _chain_orientations(E: np.ndarray, declared: list[bool]) -> list[bool]:
    """The direction to walk each use of a loop (``E (n, 2, 2)``: each use's (start,
    end) in edge direction; ``declared``: the B-rep's reversed flags, n >= 2): the
    declared ones when their chain of end points closes exactly, else single flips,
    taken greedily in use order, that at least halve the chain's summed gap (the
    distances from each use's last point to the next one's first, added left to right
    as a running total).  The same flags as :func:`_chain_orientations_reference`
    (tests compare), with each round's trial gaps from the terms one flip changes."""
    best = list(declared)
    n = len(best)
    terms, own, prev = _chain_gaps(E, best)
    base = terms.tolist()
    g = sum(base)
    if g == 0.0:
        return best
    own_l, prev_l = own.tolist(), prev.tolist()
    i = 0
    while i < n:
        hit = None
        for j in range(i, n):
            trial = list(base)
            trial[j] = own_l[j]
            trial[j - 1] = prev_l[j]  # (j = 0: the last term)
            gt = sum(trial)
            if gt < g * 0.5:
                hit = j
                break
        if hit is None:
            break
        best[hit] = not best[hit]
        g = gt
        terms, own, prev = _chain_gaps(E, best)
        base, own_l, prev_l = terms.tolist(), own.tolist(), prev.tolist()
        i = hit + 1
    return best


def _chain_orientations_reference(E: np.ndarray, declared: list[bool]) -> list[bool]:
    """:func:`_chain_orientations` as it was first written: every trial's chain gap
    computed whole (the reference the tests compare it with)."""
    n = len(E)
    nxt = np.roll(np.arange(n), -1)

    def gap(flags):
        rev = np.array(flags, dtype=bool)
        last = np.where(rev[:, None], E[:, 0], E[:, 1])
        first = np.where(rev[:, None], E[:, 1], E[:, 0])[nxt]
        d = last - first
        return sum(np.hypot(d[:, 0], d[:, 1]).tolist())  # left to right, as a running total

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


def _median(x: np.ndarray) -> float:
    """``float(np.median(x))`` of a short 1-D array without NaN, by sorting a list: the
    middle value, or the two middle values' sum halved (numpy's mean of two); the same
    value, without np.median's overhead (tested against it)."""
    s = sorted(x.tolist())
    n = len(s)
    if n == 0:
        raise InvalidInputError("median of no values")
    return float(s[n // 2]) if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2.0


def _evaluations(tess: "_Tessellator", results: dict, order: list, team: Team | None) -> dict:
    """``{face: _face_evaluations(...)}`` of the meshed faces ``order``: shared out by the
    ``team`` when there is one (session 16: a map costs an exchange of the points and
    normals, not a fork; with forked workers, pickling them back had cost what the
    evaluation saved), else in this process.  The same values either way: every process
    of a team holds the same tessellator."""
    if team is None:
        return {f: _face_evaluations(tess, f, results[f]) for f in order}
    res = team.map(lambda f: _face_evaluations(tess, f, results[f]), order,
                   weights=[len(results[f][0].points) for f in order], min_items=_TEAM_MIN_ITEMS)
    out = {}
    for f, (raised, val) in zip(order, res):
        if raised:
            raise val
        out[f] = val
    return out


def _face_evaluations(tess: "_Tessellator", f: int, result: tuple):
    """What the assembly needs of a meshed face, on the exact surface: ``(inner points
    (N, 3), unit normals at every face point (P, 3), the measured edge/surface mismatch,
    the largest pcurve sliver)`` (the sliver is +inf where its bound does not apply: then
    the face is not certified)."""
    ref, buv, _ = result
    plan = tess.plans[f]
    face = plan.face
    inner_uv = ref.points[len(buv):]
    inner = tess.surface_points(plan, inner_uv) if len(inner_uv) else np.zeros((0, 3))

    # vertex normals from the exact surface at every face point
    nrm = tess.surface_normals(plan, ref.points)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0)
    if face.reversed:
        nrm = -nrm
    mismatch = tess.face_mismatch(plan)
    sliver = 0.0
    for li, loop in enumerate(face.loops):
        for ui, use in enumerate(loop.uses):
            ends = tess.moved_uv.get((f, li, ui))
            stale = ends is not None and len(ends) != len(tess.edge_t[use.edge])
            sl, inside = tess.use_sliver(plan, li, ui, None if stale else ends)
            if len(sl):
                sliver = max(sliver, float(sl.max()))
            if stale or not inside.all():
                sliver = math.inf  # the sliver bound does not apply: not certified
    return inner, nrm, mismatch, sliver


def _sample_lookup(model: Model, tess: "_Tessellator", e_base, e_K, e_deg, V0: int):
    """``sample_of(ids (N,)) -> (edge (N, E), k (N, E))`` for global vertex ids: the
    (non-degenerate) edges each vertex is a sample of and its index on each, ``-1``
    padding (see :func:`ratess.repair.remove_edge_folds`).  The tables are built on the
    first call only (most meshes never need them)."""
    built: list = []

    def sample_of(ids: np.ndarray):
        if not built:
            built.append(_sample_tables(model, tess, e_base, e_K, e_deg, V0))
        return built[0](ids)

    return sample_of


def _sample_tables(model: Model, tess: "_Tessellator", e_base, e_K, e_deg, V0: int):
    inc: list[list[tuple[int, int]]] = [[] for _ in range(V0)]
    for e, edge in enumerate(model.edges):
        if e_deg[e] or e not in tess.edge_t:
            continue
        inc[edge.vertices[0]].append((e, 0))
        if edge.vertices[1] != edge.vertices[0]:
            inc[edge.vertices[1]].append((e, int(e_K[e]) - 1))
    width = max([len(x) for x in inc] + [1])
    vE = np.full((V0, width), -1, dtype=np.int64)
    vK = np.full((V0, width), -1, dtype=np.int64)
    for v, lst in enumerate(inc):
        for j, (e, k) in enumerate(lst):
            vE[v, j], vK[v, j] = e, k
    # edge-interior samples: ids e_base[e] .. e_base[e] + K - 3
    has_curve = np.array([edge.curve is not None for edge in model.edges], dtype=bool).reshape(len(model.edges))
    has_inner = (~e_deg) & (e_K > 2) & has_curve
    edges_in = np.nonzero(has_inner)[0]
    lo = e_base[edges_in]
    order = np.argsort(lo)
    lo, edges_in = lo[order], edges_in[order]

    def sample_of(ids: np.ndarray):
        ids = np.asarray(ids, dtype=np.int64)
        E = np.full((len(ids), width), -1, dtype=np.int64)
        Kx = np.full((len(ids), width), -1, dtype=np.int64)
        mv = ids < V0
        E[mv], Kx[mv] = vE[ids[mv]], vK[ids[mv]]
        if len(edges_in):
            j = np.searchsorted(lo, ids, side="right") - 1
            jj = np.clip(j, 0, len(lo) - 1)
            e = edges_in[jj]
            k = ids - lo[jj] + 1
            ok = (~mv) & (j >= 0) & (k >= 1) & (k <= e_K[e] - 2)
            E[ok, 0], Kx[ok, 0] = e[ok], k[ok]
        return E, Kx

    return sample_of


@pausing_collector
def tessellate(model: Model, tol: float, *, method: str = "best", shares: dict | None = None,
               progress: Callable[[int, int], None] | None = None, workers: int | None = None,
               instances: bool = True, _team: Team | None = None) -> MeshResult:
    """Certified meshes of every body of ``model`` within the absolute tolerance ``tol``.

    ``method``: the surface step method (one of :data:`SURFACE_METHODS`; "best" takes,
    per patch, the proven bound that predicts the fewest triangles).  ``shares``: the
    split of the allowance, see :data:`DEFAULT_SHARES`.  ``progress``: called as
    ``progress(faces_done, faces_total)`` as faces are meshed (first pass), and with
    ``faces_done == faces_total`` at the end.  ``workers``: processes for edge sampling
    and face meshing (:mod:`ratess.parallel`; None: every core this process may use, on
    Linux; 1: all in this process).  The mesh does not depend on it.  ``instances``:
    mesh each part placed several times once and move its mesh to the other placements
    (:mod:`ratess.instances`; each copy's report says so and its bound carries the
    rounding of the move); False meshes every placement anew.

    ``_team`` (for :func:`ratess.api.convert` only): the team its extraction formed
    (:func:`ratess.occ.topology.extract`'s ``_team_slot``), used instead of forming one;
    its children exit here, after the last map (or at an error).
    """
    t_start = time.perf_counter()
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise InvalidInputError(f"tolerance must be a positive number, got {tol!r}")
    if method not in SURFACE_METHODS:
        raise InvalidInputError(f"unknown method {method!r}; choose one of {', '.join(SURFACE_METHODS)}")
    shares = dict(DEFAULT_SHARES, **(shares or {}))
    lat = shares["lattice"]
    if isinstance(lat, bool) or not isinstance(lat, (int, float)) or not (math.isfinite(lat) and lat >= 1.0):
        raise InvalidInputError(f"shares['lattice'] must be a number >= 1, got {lat!r}")
    if not isinstance(instances, bool):
        raise InvalidInputError(f"instances must be True or False, got {instances!r}")
    n_workers = resolve_workers(workers)
    log.debug("meshing with %d process(es)", n_workers)
    copies = find_copies(model) if instances else []
    if not copies:
        res = _tessellate(model, float(tol), method, shares, progress, n_workers, _team)
        res.seconds = time.perf_counter() - t_start
        return res
    sub, face_ids = reduce_model(model, {c.body for c in copies})
    # each representative meshes its faces with the copies' allowance kept aside (counted
    # like a conversion error), so that a copy's bound stays within tol
    keep = {}
    for c in copies:
        keep[c.rep] = max(keep.get(c.rep, 0.0), reserve(model, c))
    position = {int(f): k for k, f in enumerate(face_ids)}
    reserved = np.zeros(len(sub.faces))
    for r, amount in keep.items():
        for f in model.bodies[r].faces:
            reserved[position[f]] = amount
    sub.faces = [dc_replace(F, conversion_error=F.conversion_error + reserved[k]) if reserved[k] else F
                 for k, F in enumerate(sub.faces)]
    n_copied = len(model.faces) - len(sub.faces)
    log.debug("%d bodies are placed copies (%d faces): meshed once", len(copies), n_copied)
    sub_progress = None
    if progress is not None:
        def sub_progress(done: int, total: int) -> None:
            progress(done, total + n_copied)
    res = _tessellate(sub, float(tol), method, shares, sub_progress, n_workers, _team)
    res = _place_copies(model, res, copies, face_ids, reserved)
    if progress is not None:
        progress(len(model.faces), len(model.faces))
    res.seconds = time.perf_counter() - t_start
    return res


def _result_problems(model: Model, reports: list) -> list[str]:
    """The model's own problems, then every face report's, each prefixed by its face."""
    problems = list(model.problems)
    for r in reports:
        problems.extend(f"face {r.index} ({r.surface_type}): {msg}" for msg in r.problems)
    return problems


def _place_copies(model: Model, res: MeshResult, copies: list, face_ids: np.ndarray,
                  reserved: np.ndarray) -> MeshResult:
    """The result for the whole ``model`` from the result ``res`` of its reduced model
    (:func:`ratess.instances.reduce_model`; ``face_ids`` its face numbering, ``reserved``
    the allowance each of its faces kept aside for its copies): the kept bodies and face
    reports renumbered, every copy's body and reports from its representative's, moved by
    the copy's placement."""
    reports: list = [None] * len(model.faces)
    sub_reports: dict[int, FaceReport] = {}
    for k, rep in enumerate(res.faces):
        f = int(face_ids[k])
        sub_reports[f] = rep
        if reserved[k]:
            # the representative's own bound: without the part kept aside for its copies
            rep = dc_replace(rep, conversion_error=model.faces[f].conversion_error,
                             bound=rep.bound - reserved[k] if math.isfinite(rep.bound) else rep.bound)
        reports[f] = dc_replace(rep, index=f)
    by_index = {}
    for b in res.bodies:
        by_index[b.index] = dc_replace(b, triangle_face=face_ids[b.triangle_face])
    for c in copies:
        src = by_index[c.rep]
        M = c.matrix
        body = model.bodies[c.body]
        fmap = dict(c.faces)
        V = place_points(M, src.vertices)
        allowance = rounding_allowance(M, src.vertices) + c.discrepancy
        TF = np.array([fmap[int(f)] for f in src.triangle_face], dtype=np.int64).reshape(-1)
        by_index[c.body] = BodyMesh(
            index=body.index, kind=body.kind, name=body.name, color=body.color, vertices=V,
            triangles=src.triangles.copy(), normals=src.normals @ M[:, :3].T, triangle_face=TF,
            free_brep_edges=src.free_brep_edges,
        )
        for fa, fb in c.faces:
            ra = sub_reports[fa]  # its bound includes the part kept aside (>= allowance)
            face_b = model.faces[fb]
            notes = list(ra.notes)  # (neither face has extraction notes: ratess.instances)
            notes.append(f"mesh of face {fa} (the same part, body {c.rep}) moved to this placement; "
                         f"the bound adds {allowance:.3g} for the rounding of the move and of the placement "
                         f"(the representative kept this aside)")
            bound = reports[fa].bound + allowance  # <= ra.bound: the reserve covers the allowance
            reports[fb] = dc_replace(
                ra, index=fb, name=face_b.name, notes=notes, problems=list(ra.problems), steps=list(ra.steps),
                methods=list(ra.methods), bound=bound, conversion_error=face_b.conversion_error,
            )
    bodies = [by_index[b.index] for b in model.bodies]
    return MeshResult(
        tol=res.tol, method=res.method, bodies=bodies, faces=reports, model_tolerance=model.max_tolerance,
        unit=model.unit, source=model.source, problems=_result_problems(model, reports), seconds=res.seconds,
        copies={c.body: c.rep for c in copies},
    )


def _tessellate(model: Model, tol: float, method: str, shares: dict, progress, n_workers: int,
                team: Team | None = None) -> MeshResult:
    """:func:`tessellate` of every face of ``model`` (arguments checked), on ``team``
    when one is given (the conversion's: its model then comes from the team's own
    extraction, the same in every process of it)."""
    t_start = time.perf_counter()
    # with several processes, one team for the whole run (forked once: session 14); a
    # child of it leaves at team.leave(), after the last map
    if team is None and n_workers > 1 and len(model.faces) >= _TEAM_MIN_FACES:
        team = Team(n_workers)
    try:
        tess = _Tessellator(model, float(tol), method, shares, n_workers, team)
        tess.progress = progress if team is None or not team.is_child else None
        results = tess.run()
        order = sorted(results)
        evals = _evaluations(tess, results, order, team)
        if team is not None:
            team.leave()  # (a child exits here; the parent reads its farewell after the assembly)
        out = _assemble(model, tess, results, order, evals, float(tol), method, progress, t_start)
    except BaseException:
        if team is not None:
            team.abort()  # (a child exits here; the parent kills and waits for its children)
        raise
    if team is not None:
        team.join()
    return out


def _assemble(model: Model, tess: "_Tessellator", results: dict, order: list, evals: dict, tol: float,
              method: str, progress, t_start: float) -> MeshResult:
    """The mesh of the meshed faces ``results`` (``order``: sorted; ``evals``:
    :func:`_evaluations`): the global vertex ids, the bodies' triangles, their repairs,
    the normals and the faces' final bounds (:func:`_tessellate`'s last step)."""
    if progress is not None:
        progress(len(model.faces), len(model.faces))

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
    for f in order:
        ref, buv, bkeys = results[f]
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
        inner_xyz, nrm, mismatch, sliver = evals[f]
        if len(inner_uv):
            points.append(inner_xyz)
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
        normals_acc[f] = (ids, nrm)

    allp = np.concatenate(points) if points else np.zeros((0, 3))
    sample_of = _sample_lookup(model, tess, e_base, e_K, e_deg, V0)
    body_tris = []
    fold_extra: dict[int, float] = {}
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
        T, TF, extra, folded = repair.remove_edge_folds(T, TF, allp, sample_of)
        if folded:
            log.debug("body %d: removed %d triangles of zero-volume folds along edges", body.index, folded)
            for f, r in extra.items():
                fold_extra[f] = max(fold_extra.get(f, 0.0), r)
        body_tris.append((T, TF))
    # mismatch between shared edge points and this face's surface, and the final bounds
    for f, (ref, buv, bkeys) in results.items():
        plan = tess.plans[f]
        face = plan.face
        _, _, mismatch, sliver = evals[f]
        rep = plan.report
        rep.mismatch = mismatch
        # a fold removed along one of its edges: its triangles were within `fold` of a
        # chord that remains (ratess.repair.remove_edge_folds), counted on the boundary side
        if f in fold_extra:
            sliver += fold_extra[f]
            rep.notes.append(f"a zero-volume fold along an edge was removed (its triangles within "
                             f"{fold_extra[f]:.3g} of a remaining chord; counted in the sliver term)")
        moved = [(k, v) for k, v in tess.moved_uv.items() if k[0] == f]
        if moved:
            n_mv = 0
            d_mv = 0.0
            for (_, li, ui), uv in moved:
                use = face.loops[li].uses[ui]
                d = np.sqrt(((uv - evaluate(use.pcurve, tess.edge_t[use.edge])) ** 2).sum(axis=1))
                n_mv += int((d > 0).sum())
                d_mv = max(d_mv, float(d.max()))
            rep.notes.append(f"the boundary crossed itself in (u, v) and was repaired: {n_mv} samples moved off "
                             f"their pcurves (up to {d_mv:.3g} in (u, v)); counted in the mismatch and sliver terms")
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
    for body, (T, TF) in zip(model.bodies, body_tris):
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
    problems = _result_problems(model, [p.report for p in tess.plans])
    return MeshResult(
        tol=float(tol), method=method, bodies=bodies, faces=[p.report for p in tess.plans],
        model_tolerance=model.max_tolerance, unit=model.unit, source=model.source,
        problems=problems, seconds=time.perf_counter() - t_start,
    )
