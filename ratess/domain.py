"""The trimmed-domain triangulation stage: a face's (u, v) domain as certified triangles.

A trimmed face lives in its parameter domain.  Its boundary loops arrive as closed
polylines of uv points that are the *shared edge samples* (each one becomes a mesh vertex
and keeps its index, which is what makes the mesh watertight).  Inside, the mesher adds
grid points and constraint polylines along patch boundaries (knot lines).  This module

* classifies points against the boundary (:func:`inside_domain`, even-odd rule) and
  measures distances to it (:func:`distance_to_segments`);
* picks the grid points that are safely inside (:func:`grid_points`);
* builds a conforming constrained Delaunay triangulation of exactly the domain
  (:func:`triangulate`, on pythoncdt);
* refines it by longest-edge bisection until a caller-supplied certificate accepts every
  triangle, reporting the boundary segments that must be split on the shared edge
  (:func:`refine`).

Conventions
-----------
* ``points (P, 2)`` float64; the first ``boundary_count`` rows are the boundary points.
* ``segments (S, 2)`` int indices into ``points``.  Unless the caller says otherwise
  (``n_boundary_segments``), a segment is a *boundary* segment when both its endpoints are
  boundary points, otherwise it is an interior constraint.  Boundary segments must form
  closed loops (every boundary point has an even, non-zero number of them); their
  orientation does not matter (the domain is the even-odd region of the loops), although
  the B-rep convention is outer loops counter-clockwise and holes clockwise.
* Output triangles are counter-clockwise in (u, v) (by pythoncdt's exact orientation
  predicate; for extreme slivers the floating-point signed area may round to zero).
* Every tolerance is an argument; there is none at module level.

Inside/outside classification of the CDT triangles
--------------------------------------------------
pythoncdt's "erase outer triangles and holes" counts every constraint edge for the
even-odd depth, so interior knot lines would break it.  :func:`triangulate` instead
labels the triangles topologically: two triangles sharing an edge have the same
inside/outside state unless that edge lies on an odd number of boundary segments, in
which case the state flips; the triangles touching CDT's super-triangle are outside.
The labelling is a 2-colouring solved with one connected-components call on a doubled
graph (exact, no floating-point point-in-polygon test, O(T)); an inconsistent colouring
(open or crossing loops) raises :class:`~ratess.errors.ConversionError`.

Compiled loops (session 10, ``ratess/_cdomain.pyx``, optional): the bookkeeping of
:func:`triangulate` around pythoncdt (there the colouring is one walk over pythoncdt's
neighbour table: the same labels) and the pair loop of :func:`inside_domain`, each giving
the numpy code's values (``_triangulate_numpy`` and the loop in :func:`inside_domain` are
the references; ``COMPILED`` says which runs).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np
import pythoncdt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ratess.errors import ConversionError, InvalidInputError

try:  # the compiled bookkeeping of triangulate (setup.py; optional)
    from ratess import _cdomain
except ImportError:  # no C compiler at install: the same in numpy
    _cdomain = None

COMPILED = _cdomain is not None  # whether triangulate's bookkeeping and inside_domain's loop run in C

__all__ = [
    "DomainMesh",
    "Refinement",
    "distance_to_segments",
    "grid_points",
    "grid_points_many",
    "inside_domain",
    "point_segment_distance",
    "refine",
    "triangulate",
]

# Work-array budget (number of point/segment pairs handled at once).  A memory knob,
# not a tolerance.
_PAIR_BUDGET = 1 << 21

#: grid_points_many tests every (candidate, boundary segment) pair in one compiled loop up
#: to this many pairs (beyond, the sorted sweep and the k-d tree of its numpy path cost
#: less than all pairs)
_GRID_BRUTE_PAIRS = 1 << 17
# refine stops, uncertified, after this many rounds in a row without progress: no fewer
# failing triangles than the round before, and none of the failing ratios (sorted, the
# k-th smallest against the k-th smallest) lower by a share _STALL_GAIN.  Progress is a
# failing triangle split, which divides its ratio by about 4.  Without it the insertions
# only re-make a failing triangle at the same ratio, as a point converging on a boundary
# segment does: a face of bm2_ec_t4-A at 1e-3 ran its 80 rounds so, the point's v halving
# towards 0 and the largest of its 19 failing ratios converging on 7.2129534669825
# (changes below 1e-4 from round 15 on).  The mesher then gives the face's edges the grid
# spacing, as after 80 rounds.  A LEPP walk's path shortens round by round, so a
# failing triangle that a walk can reach is split within a few; session 15
_STALL_ROUNDS = 8
_STALL_GAIN = 1e-4


# --------------------------------------------------------------------------- validation


def _as_points(x, name: str, *, allow_empty: bool = False) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a float array of shape (N, 2): {exc}") from None
    if a.ndim != 2 or a.shape[1] != 2:
        raise InvalidInputError(f"{name} must have shape (N, 2), got {a.shape}")
    if not allow_empty and a.shape[0] == 0:
        raise InvalidInputError(f"{name} is empty")
    if not np.isfinite(a).all():
        raise InvalidInputError(f"{name} contains non-finite values")
    return a + 0.0  # a fresh array, and -0.0 becomes 0.0 (exact duplicate detection)


def _as_segments(x, n_points: int, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InvalidInputError(f"{name} must have shape (S, 2), got {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        if not np.issubdtype(a.dtype, np.floating) or not np.all(a == np.round(a)):
            raise InvalidInputError(f"{name} must hold integer point indices")
    a = a.astype(np.int64)
    if a.min() < 0 or a.max() >= n_points:
        raise InvalidInputError(
            f"{name} indices must lie in [0, {n_points}), got [{a.min()}, {a.max()}]"
        )
    return a


def _as_scale(scale) -> np.ndarray:
    if scale is None:
        return np.ones(2)
    s = np.asarray(scale, dtype=np.float64)
    if s.ndim == 0:
        s = np.full(2, float(s))
    if s.shape != (2,) or not np.isfinite(s).all() or (s <= 0).any():
        raise InvalidInputError(f"scale must be a positive finite scalar or (2,), got {scale!r}")
    return s


def _as_nonneg(x, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number, got {x!r}") from None
    if not np.isfinite(v) or v < 0:
        raise InvalidInputError(f"{name} must be finite and >= 0, got {x!r}")
    return v


def _as_count(x, name: str, lo: int, hi: int) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise InvalidInputError(f"{name} must be an integer, got {x!r}")
    v = int(x)
    if v < lo or v > hi:
        raise InvalidInputError(f"{name} must lie in [{lo}, {hi}], got {v}")
    return v


# ------------------------------------------------------------------------ point queries


def inside_domain(uv, points, boundary_segments, *, on_boundary: bool = False) -> np.ndarray:
    """Even-odd classification of query points against boundary polylines.

    ``uv (N, 2)`` query points, ``points (P, 2)``, ``boundary_segments (B, 2)`` int indices
    into ``points`` (closed loops, any orientation).  Returns ``(N,)`` bool.

    A point is inside when a ray towards +u crosses an odd number of segments, with the
    half-open rule ``min(v_a, v_b) <= v < max(v_a, v_b)`` per segment, so a partition of
    the plane into loops classifies every point into exactly one region.  Points lying
    *exactly* on a segment (the floating-point orientation is 0 and the point is within
    the segment's bounding box; exact for axis-aligned segments) get ``on_boundary``
    (default False: the open domain).  The orientation is evaluated in floating point,
    so points within a few ulps of a slanted segment may go either way.

    Cost: only (point, segment) pairs whose v-ranges overlap are formed (sorted sweep),
    in chunks of bounded size; for a grid of N points and a boundary of B segments that
    is about N times the number of boundary crossings of a grid row.
    """
    uv = _as_points(uv, "uv", allow_empty=True)
    pts = _as_points(points, "points")
    segs = _as_segments(boundary_segments, len(pts), "boundary_segments")
    n = len(uv)
    if n == 0 or len(segs) == 0:
        return np.zeros(n, dtype=bool)
    a = pts[segs[:, 0]]
    b = pts[segs[:, 1]]
    up = a[:, 1] <= b[:, 1]
    lo = np.where(up[:, None], a, b)  # lower endpoint
    hi = np.where(up[:, None], b, a)
    order = np.argsort(uv[:, 1], kind="stable")
    ys = uv[order, 1]
    start = np.searchsorted(ys, lo[:, 1], side="left")
    stop = np.searchsorted(ys, hi[:, 1], side="right")
    crossings = np.zeros(n, dtype=np.int64)
    on = np.zeros(n, dtype=bool)
    if _cdomain is not None:  # the pair loop in C: the same operations (tests compare)
        _cdomain.inside_counts(uv if uv.flags.c_contiguous else np.ascontiguousarray(uv), np.ascontiguousarray(lo),
                               np.ascontiguousarray(hi), order.astype(np.int64, copy=False),
                               start.astype(np.int64, copy=False), stop.astype(np.int64, copy=False), crossings,
                               on.view(np.uint8))
        inside = (crossings % 2) == 1
        inside[on] = on_boundary
        return inside
    counts = stop - start
    for idx, rep, pos in _pair_chunks(start, counts):
        q = order[pos]
        p = uv[q]
        A = lo[rep]
        B = hi[rep]
        cross = (B[:, 0] - A[:, 0]) * (p[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (
            p[:, 0] - A[:, 0]
        )
        half = (A[:, 1] <= p[:, 1]) & (p[:, 1] < B[:, 1])
        crossings += np.bincount(q[half & (cross > 0)], minlength=n)
        xmin = np.minimum(A[:, 0], B[:, 0])
        xmax = np.maximum(A[:, 0], B[:, 0])
        hit = (cross == 0) & (p[:, 0] >= xmin) & (p[:, 0] <= xmax)
        on[q[hit]] = True
    inside = (crossings % 2) == 1
    inside[on] = on_boundary
    return inside


def _pair_chunks(start: np.ndarray, counts: np.ndarray):
    """Yield ``(segment_ids, rep, pos)`` chunks enumerating, for every segment ``s``, the
    sorted positions ``start[s] .. start[s] + counts[s] - 1``; ``rep`` is the segment of
    each pair, ``pos`` the position.  Chunks hold about ``_PAIR_BUDGET`` pairs (at least
    one segment)."""
    s_total = len(counts)
    cum = np.concatenate([[0], np.cumsum(counts)])
    s0 = 0
    while s0 < s_total:
        s1 = int(np.searchsorted(cum, cum[s0] + _PAIR_BUDGET, side="right")) - 1
        s1 = min(max(s1, s0 + 1), s_total)
        idx = np.arange(s0, s1)
        c = counts[idx]
        total = int(c.sum())
        if total:
            rep = np.repeat(idx, c)
            within = np.arange(total) - np.repeat(cum[idx] - cum[s0], c)
            yield idx, rep, start[rep] + within
        s0 = s1


def point_segment_distance(p, a, b) -> np.ndarray:
    """Euclidean distance from points to segments, broadcasting.

    ``p``, ``a``, ``b`` of shapes broadcasting to ``(..., 2)``; returns ``(...)``.
    A zero-length segment is its point."""
    p = np.asarray(p, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ab = b - a
    ap = p - a
    den = np.einsum("...i,...i->...", ab, ab)
    num = np.einsum("...i,...i->...", ap, ab)
    t = np.divide(num, den, out=np.zeros(np.broadcast_shapes(num.shape, den.shape)), where=den > 0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.hypot(d[..., 0], d[..., 1])


def distance_to_segments(uv, points, segments, *, scale=None, max_distance=None) -> np.ndarray:
    """Exact distance from each query point to the nearest of the segments.

    ``uv (N, 2)``, ``points (P, 2)``, ``segments (S, 2)`` int into ``points``;
    ``scale``: None, a positive scalar or ``(2,)`` per-axis factors ``(su, sv)``: the
    distance is measured between ``(su*u, sv*v)`` coordinates.  ``max_distance``: None
    (exact everywhere) or a cap >= 0: distances above it are returned as ``inf``, which is
    much faster for points far from the segments.  Returns ``(N,)`` (``inf`` everywhere
    when ``S == 0``).

    Method: the segments are cut into sub-segments of length at most ``L`` (about the
    median segment length, capped so there are at most ~5 S of them) whose midpoints go
    into a cKDTree.  For each point the ``k`` nearest midpoints are fetched and the exact
    distance to their *parent* segments gives an upper bound ``d``; the true nearest
    segment has a midpoint within ``d + L/2``, so once the ``k``-th midpoint is farther
    than that the answer is exact; otherwise ``k`` grows (x4) for those points only.
    Work arrays stay below a fixed number of pairs.  Without a cap, points far from the
    segments compared with the segment length are expensive (a kd-tree nearest-neighbour
    query from the middle of a circle of samples visits every sample); measured
    10-16 s for 1.6e5 grid points against 1.2e4 segments (2 shared cores), 0.3-1.2 s
    with ``max_distance`` of a few segment lengths (as :func:`grid_points` uses).
    """
    uv = _as_points(uv, "uv", allow_empty=True)
    pts = _as_points(points, "points")
    segs = _as_segments(segments, len(pts), "segments")
    sc = _as_scale(scale)
    cap = np.inf if max_distance is None else _as_nonneg(max_distance, "max_distance")
    n = len(uv)
    out = np.full(n, np.inf)
    if n == 0 or len(segs) == 0:
        return out
    P = uv * sc
    A = pts[segs[:, 0]] * sc
    B = pts[segs[:, 1]] * sc
    s_count = len(segs)
    seglen = np.hypot(*(B - A).T)
    L = max(float(np.median(seglen)), float(seglen.sum()) / (4 * s_count))
    if L <= 0:
        nsub = np.ones(s_count, dtype=np.int64)
    else:
        nsub = np.maximum(1, np.ceil(seglen / L)).astype(np.int64)
    owner = np.repeat(np.arange(s_count), nsub)
    first = np.repeat(np.cumsum(nsub) - nsub, nsub)
    k_in = np.arange(len(owner)) - first
    frac = (k_in + 0.5) / nsub[owner]
    mid = A[owner] + frac[:, None] * (B - A)[owner]
    half = float(np.max(seglen / (2 * nsub)))
    tree = cKDTree(mid)
    m = len(mid)
    todo = np.arange(n)
    k = min(8, m)
    while todo.size:
        step = max(1, _PAIR_BUDGET // k)
        remaining = []
        for c0 in range(0, todo.size, step):
            q = todo[c0 : c0 + step]
            dk, jk = tree.query(P[q], k=k, distance_upper_bound=cap + half)
            dk = dk.reshape(len(q), k)
            jk = jk.reshape(len(q), k)
            found = jk < m
            o = owner[np.where(found, jk, 0)]
            dist = point_segment_distance(P[q][:, None, :], A[o], B[o])
            ub = np.where(found, dist, np.inf).min(axis=1)
            # every sub-segment nearer than min(ub, cap) has its midpoint within + half
            done = (k >= m) | (dk[:, -1] > np.minimum(ub, cap) + half)
            out[q[done]] = np.where(ub[done] <= cap, ub[done], np.inf)
            remaining.append(q[~done])
        todo = np.concatenate(remaining)
        k = min(4 * k, m)
    return out


def grid_points(u_lines, v_lines, points, boundary_segments, min_gap, *, scale=None) -> np.ndarray:
    """Grid-line intersections safely inside the domain.

    ``u_lines (U,)`` and ``v_lines (V,)`` parameter values (duplicates removed, sorted);
    ``points (P, 2)``, ``boundary_segments (B, 2)`` the boundary polylines; ``min_gap``
    >= 0, measured in the ``scale``-d metric (see :func:`distance_to_segments`).
    Returns ``(N, 2)`` the points ``(u_i, v_j)`` (u-major order) strictly inside the
    domain (:func:`inside_domain`, boundary excluded) at distance >= ``min_gap`` from
    every boundary segment.
    """
    gap = _as_nonneg(min_gap, "min_gap")
    uv = _grid_candidates(u_lines, v_lines)
    keep = inside_domain(uv, points, boundary_segments, on_boundary=False)
    uv = uv[keep]
    if gap > 0 and len(uv):
        d = distance_to_segments(uv, points, boundary_segments, scale=scale, max_distance=gap)
        uv = uv[d >= gap]
    return uv


def _grid_candidates(u_lines, v_lines) -> np.ndarray:
    """``(N, 2)`` the points ``(u_i, v_j)`` of the grid (u-major order), the lines
    validated (1-D, finite) and deduplicated."""
    lines = []
    for name, x in (("u_lines", u_lines), ("v_lines", v_lines)):
        a = np.asarray(x, dtype=np.float64)
        if a.ndim != 1:
            raise InvalidInputError(f"{name} must be 1-D, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise InvalidInputError(f"{name} contains non-finite values")
        a = a + 0.0
        # (lines already strictly increasing, the common case, are their own np.unique)
        lines.append(a if a.shape[0] < 2 or (a[1:] > a[:-1]).all() else np.unique(a))
    u, v = lines
    out = np.empty((u.shape[0] * v.shape[0], 2))  # meshgrid(u, v, indexing="ij"), raveled
    grid = out.reshape(u.shape[0], v.shape[0], 2)
    grid[:, :, 0] = u[:, None]
    grid[:, :, 1] = v[None, :]
    return out


def grid_points_many(grids, points, boundary_segments, min_gap) -> list[np.ndarray]:
    """:func:`grid_points` of several grids against one boundary: ``grids`` a list of
    ``(u_lines, v_lines, scale)``.  Returns one ``(N_i, 2)`` array per grid, equal to
    ``grid_points(u_lines, v_lines, points, boundary_segments, min_gap, scale=scale)``.

    The inside test runs once over the candidates of all grids (each point's
    classification depends on that point alone), and each grid's distance test only
    looks at the segments whose bounding box comes within ``min_gap`` (in that grid's
    metric, with a margin) of the box of its remaining points: every segment nearer
    than ``min_gap`` to one of them is among those, so the nearest distance is the same
    exact value wherever it is below ``min_gap`` and above it either way.  Up to
    :data:`_GRID_BRUTE_PAIRS` (candidate, segment) pairs, one compiled loop tests every
    pair instead, with the same results (:func:`_grid_points_many_compiled`)."""
    gap = _as_nonneg(min_gap, "min_gap")
    pts = _as_points(points, "points")
    segs = _as_segments(boundary_segments, len(pts), "boundary_segments")
    cand = []
    scales = []
    for u_lines, v_lines, scale in grids:
        cand.append(_grid_candidates(u_lines, v_lines))
        scales.append(_as_scale(scale))
    if not cand:
        return []
    if _cdomain is not None and sum(len(c) for c in cand) * len(segs) <= _GRID_BRUTE_PAIRS:
        return _grid_points_many_compiled(cand, scales, pts, segs, gap)
    return _grid_points_many_numpy(cand, scales, pts, segs, gap)


def _grid_points_many_compiled(cand: list, scales: list, pts: np.ndarray, segs: np.ndarray, gap: float) -> list:
    """:func:`grid_points_many` of validated candidates (``cand``: one ``(N_i, 2)`` per
    grid, ``scales``: its ``(2,)`` metric) by one compiled loop over every (point,
    segment) pair (``ratess._cdomain.grid_keep``: the inside test's operations, and the
    distance's but for the C library's ``hypot``); the points whose distance it finds
    within rounding of ``gap`` are decided by :func:`distance_to_segments`, as
    :func:`_grid_points_many_numpy` decides every point.  The same arrays as that
    reference (``tests/test_domain.py``)."""
    allc = cand[0] if len(cand) == 1 else np.concatenate(cand)
    n = len(allc)
    keep = np.zeros(n, dtype=bool)
    doubt = np.zeros(n, dtype=bool)
    gid = np.repeat(np.arange(len(cand), dtype=np.int64), [len(c) for c in cand])
    _cdomain.grid_keep(np.ascontiguousarray(allc), gid, np.ascontiguousarray(np.stack(scales)), pts,
                       np.ascontiguousarray(segs, dtype=np.int64), gap, keep.view(np.uint8), doubt.view(np.uint8))
    out = []
    pos = 0
    unsure = bool(doubt.any())
    for uv, sc in zip(cand, scales):
        k = keep[pos:pos + len(uv)]
        if unsure:
            dq = np.flatnonzero(doubt[pos:pos + len(uv)])
            if len(dq):
                k[dq] = distance_to_segments(uv[dq], pts, segs, scale=sc, max_distance=gap) >= gap
        pos += len(uv)
        out.append(uv[k])
    return out


def _grid_points_many_numpy(cand: list, scales: list, pts: np.ndarray, segs: np.ndarray, gap: float) -> list:
    """:func:`grid_points_many` of validated candidates in numpy (the reference of
    :func:`_grid_points_many_compiled`, and the path for many pairs: a sorted sweep for
    the inside test, a k-d tree for the distances)."""
    allc = np.concatenate(cand)
    keep_all = inside_domain(allc, pts, segs, on_boundary=False)
    out = []
    pos = 0
    a_pts, b_pts = pts[segs[:, 0]], pts[segs[:, 1]]
    s_lo = np.minimum(a_pts, b_pts)
    s_hi = np.maximum(a_pts, b_pts)
    for uv, sc in zip(cand, scales):
        keep = keep_all[pos:pos + len(uv)]
        pos += len(uv)
        uv = uv[keep]
        if gap > 0 and len(uv):
            # segments possibly within gap of the points' box (|du| <= gap / su, |dv| <= gap / sv)
            reach = 2.0 * gap / sc + 1e-12 * (np.abs(uv).max(axis=0) + 1.0)
            lo, hi = uv.min(axis=0) - reach, uv.max(axis=0) + reach
            near = np.all((s_hi >= lo) & (s_lo <= hi), axis=1)
            if near.any():
                d = distance_to_segments(uv, pts, segs[near], scale=sc, max_distance=gap)
                uv = uv[d >= gap]
        out.append(uv)
    return out


# -------------------------------------------------------------------------- triangulate


class DomainMesh(NamedTuple):
    """Result of :func:`triangulate`.

    ``points (Q, 2)``: the input points (all rows, unchanged, so input indices stay
    valid) followed by the ``Q - P`` Steiner points pythoncdt added where interior
    constraints cross (ideally none).
    ``triangles (T, 3)`` int64, counter-clockwise, indexing ``points``, each starting
    at its smallest index; they use only representative points (see ``vertex_map``)
    and cover exactly the domain.
    ``vertex_map (P,)`` int64: the representative of each input point; ``i`` itself
    unless it coincided with an earlier point (the smallest index wins, so a boundary
    point is never replaced by an interior one; two coinciding boundary points are
    identified this way).
    ``edges (E, 2)`` int64: the constraint edges as they appear in the triangulation
    (input segments, split where points lie on them or Steiner points were added).
    ``edge_origin (E,)`` int64: the input segment each edge lies on (the smallest index
    when several overlap).
    ``edge_boundary (E,)`` bool: the edge lies on a boundary segment.
    """

    points: np.ndarray
    triangles: np.ndarray
    vertex_map: np.ndarray
    edges: np.ndarray
    edge_origin: np.ndarray
    edge_boundary: np.ndarray

    @property
    def steiner_count(self) -> int:
        return len(self.points) - len(self.vertex_map)


def _merge_points(pts: np.ndarray, tol: float) -> np.ndarray:
    """``(P,)`` representative (smallest index of its group) of points closer than
    ``tol`` (transitively); exact duplicates when ``tol == 0``."""
    n = len(pts)
    if tol == 0:
        order = np.lexsort((np.arange(n), pts[:, 1], pts[:, 0]))  # stable within groups
        sp = pts[order]
        new_group = np.concatenate([[True], np.any(sp[1:] != sp[:-1], axis=1)])
        first = order[new_group]  # smallest index of each group (stable sort)
        rep = np.empty(n, dtype=np.int64)
        rep[order] = first[np.cumsum(new_group) - 1]
        return rep
    pairs = cKDTree(pts).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n, dtype=np.int64)
    lab = _components(n, pairs[:, 0], pairs[:, 1])
    rep_of_label = np.full(lab.max() + 1, n, dtype=np.int64)
    np.minimum.at(rep_of_label, lab, np.arange(n))
    return rep_of_label[lab]


def _components(n: int, src: np.ndarray, dst: np.ndarray, max_rounds: int = 64) -> np.ndarray:
    """Connected components of the undirected graph on ``n`` nodes with edges ``(src[i],
    dst[i])``: ``(n,)`` int64 labels, equal exactly for nodes of one component (the
    labels themselves are not those of :func:`_components_reference`; callers compare
    labels only).  Min-label hooking of roots with full pointer jumping, in numpy
    (a triangulation's adjacency takes a few rounds; scipy's graph set-up cost more
    than the search on these small graphs); after ``max_rounds`` rounds (not seen)
    :func:`_components_reference` answers."""
    lab = np.arange(n, dtype=np.int64)
    if not len(src):
        return lab
    src = np.asarray(src, dtype=np.int64)
    dst = np.asarray(dst, dtype=np.int64)
    for _ in range(max_rounds):
        ls, ld = lab[src], lab[dst]
        diff = ls != ld
        if not diff.any():
            return lab
        ls, ld = ls[diff], ld[diff]
        # hook: every root that is the larger end of an edge between two trees points to
        # the smallest root it meets (roots only ever point lower: no cycles)
        np.minimum.at(lab, np.maximum(ls, ld), np.minimum(ls, ld))
        while True:  # pointer jumping until every node points at its root
            nxt = lab[lab]
            if np.array_equal(nxt, lab):
                break
            lab = nxt
    return _components_reference(n, src, dst)


def _components_reference(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """:func:`_components` by scipy's ``connected_components`` (the reference)."""
    g = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    return connected_components(g, directed=False)[1].astype(np.int64)


def _piece_incidences(piece: np.ndarray, lo: np.ndarray, hi: np.ndarray, nv: int, p2o: dict):
    """The (piece, input pair) incidences of :func:`triangulate`: ``piece (F, 2)`` the
    CDT's constraint pieces (each row sorted), ``lo, hi (Q,)`` the input pairs' CDT
    vertices (``lo < hi``, distinct pairs), ``nv`` the CDT vertex count, ``p2o``
    pythoncdt's piece -> original edges map.  Returns ``inc_piece, inc_pair`` (int64):
    those of :func:`_piece_incidences_reference`, with the pieces looked up by key in
    one search when no constraint was split or merged (``p2o`` empty)."""
    n_fixed = len(piece)
    if p2o or not n_fixed:
        return _piece_incidences_reference(piece, lo, hi, p2o)
    pair_key = lo * nv + hi
    korder = np.argsort(pair_key, kind="stable")
    skey = pair_key[korder]
    pkey = piece[:, 0] * nv + piece[:, 1]
    if len(skey):
        pos = np.minimum(np.searchsorted(skey, pkey), len(skey) - 1)
        found = skey[pos] == pkey
    else:
        pos = np.zeros(n_fixed, dtype=np.int64)
        found = np.zeros(n_fixed, dtype=bool)
    if not found.all():
        oa, ob = piece[int(np.flatnonzero(~found)[0])].tolist()
        raise ConversionError(f"pythoncdt reported an unknown constraint edge ({oa}, {ob})")
    return np.arange(n_fixed, dtype=np.int64), korder[pos].astype(np.int64)


def _piece_incidences_reference(piece: np.ndarray, lo: np.ndarray, hi: np.ndarray, p2o: dict):
    """:func:`_piece_incidences` piece by piece (the plain form, and the path for split
    or merged constraints)."""
    pair_index = {(a, b): j for j, (a, b) in enumerate(zip(lo.tolist(), hi.tolist()))}
    inc_piece, inc_pair = [], []
    for f, (a, b) in enumerate(piece.tolist()):
        origs = p2o.get((a, b)) or p2o.get((b, a)) or [(a, b)]
        for oa, ob in origs:
            j = pair_index.get((min(oa, ob), max(oa, ob)))
            if j is None:
                raise ConversionError(f"pythoncdt reported an unknown constraint edge ({oa}, {ob})")
            inc_piece.append(f)
            inc_pair.append(j)
    return np.array(inc_piece, dtype=np.int64), np.array(inc_pair, dtype=np.int64)


def _canonical_rotation(tri: np.ndarray) -> np.ndarray:
    """``(T, 3)`` triangles rotated (orientation kept) so the smallest index comes first:
    one canonical vertex order per triangle, whatever order pythoncdt produced."""
    k = np.argmin(tri, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(tri, idx, axis=1)


def _fmt(p) -> str:
    return f"({p[0]:.17g}, {p[1]:.17g})"


def triangulate(
    points,
    segments,
    boundary_count: int,
    *,
    n_boundary_segments: int | None = None,
    merge_tol: float = 0.0,
    on_segment_tol: float = 0.0,
) -> DomainMesh:
    """Conforming constrained Delaunay triangulation of a trimmed domain.

    ``points (P, 2)``: boundary points first (``boundary_count`` rows), then interior
    points.  ``segments (S, 2)`` int: boundary loop edges and interior constraint
    polylines.  Boundary segments are the first ``n_boundary_segments`` rows when given
    (they must join boundary points), otherwise every segment joining two boundary
    points.  ``merge_tol`` >= 0: points closer than this are merged (0: exact duplicates
    only).  ``on_segment_tol`` >= 0: pythoncdt's ``min_dist_to_constraint_edge``, points
    that close to a constraint are treated as lying on it (0: exactly on it).

    Returns a :class:`DomainMesh` (``points, triangles, vertex_map, edges, edge_origin,
    edge_boundary``); ``points`` is the input plus appended Steiner points.

    Raises :class:`InvalidInputError` for malformed arguments and
    :class:`ConversionError` when the domain cannot be triangulated as given: boundary
    loops not closed or crossing, an interior point or a Steiner point on a boundary
    segment (that would break the sharing of edge samples), an interior point outside
    the domain, or a boundary point no triangle uses.
    """
    pts = _as_points(points, "points")
    n_pts = len(pts)
    segs = _as_segments(segments, n_pts, "segments")
    bc = _as_count(boundary_count, "boundary_count", 3, n_pts)
    merge_tol = _as_nonneg(merge_tol, "merge_tol")
    on_segment_tol = _as_nonneg(on_segment_tol, "on_segment_tol")
    s_count = len(segs)
    if n_boundary_segments is None:
        is_bnd = np.all(segs < bc, axis=1)
    else:
        nbs = _as_count(n_boundary_segments, "n_boundary_segments", 0, s_count)
        is_bnd = np.arange(s_count) < nbs
        if not np.all(segs[:nbs] < bc):
            raise InvalidInputError("a boundary segment joins a non-boundary point")
    if not np.any(is_bnd):
        raise InvalidInputError("no boundary segments")

    if _cdomain is not None and merge_tol == 0:
        return _triangulate_compiled(pts, segs, bc, is_bnd, on_segment_tol)
    return _triangulate_numpy(pts, segs, bc, is_bnd, merge_tol, on_segment_tol)


def _run_cdt(xy: np.ndarray, cdt_edges: np.ndarray, on_segment_tol: float):
    """pythoncdt on the representative points ``xy (U, 2)`` and the constraint pairs
    ``cdt_edges (Q, 2)`` (indices into ``xy``): ``(vertices, triangles, fixed edges,
    piece_to_originals)`` as arrays, list and dict."""
    try:
        cdt = pythoncdt.Triangulation(
            pythoncdt.VertexInsertionOrder.AUTO,
            pythoncdt.IntersectingConstraintEdges.TRY_RESOLVE,
            on_segment_tol,
        )
        cdt.insert_vertices(np.ascontiguousarray(xy))
        if len(cdt_edges):
            cdt.insert_edges(np.ascontiguousarray(cdt_edges, dtype=np.uint32))
        va = cdt.vertices_array()
        ta = cdt.triangles_array()
        fixed = [(e.v1, e.v2) for e in cdt.fixed_edges]
        p2o = {(k.v1, k.v2): [(e.v1, e.v2) for e in v] for k, v in cdt.piece_to_originals.items()}
    except RuntimeError as exc:
        raise ConversionError(f"constrained Delaunay triangulation failed: {exc}") from None
    return va, ta, fixed, p2o


def _triangulate_compiled(pts, segs, bc, is_bnd, on_segment_tol) -> DomainMesh:
    """:func:`_triangulate_numpy` with exact duplicates only, its bookkeeping in C
    (``ratess._cdomain``): the same arrays and errors.  A triangulation where pythoncdt
    split or merged constraints (rare: crossing or overlapping ones) goes on in numpy."""
    pts = np.ascontiguousarray(pts)
    order = np.lexsort((np.arange(len(pts)), pts[:, 1], pts[:, 0]))
    rep, uniq, to_cdt, pair_lo, pair_hi, pair_flip, pair_bnd, pair_origin, cdt_edges = _cdomain.before_cdt(
        pts, np.ascontiguousarray(segs), bc, np.ascontiguousarray(is_bnd).view(np.uint8), order)
    va, ta, fixed, p2o = _run_cdt(pts[uniq], cdt_edges, on_segment_tol)
    if p2o:
        return _after_cdt_numpy(pts, segs, bc, rep, uniq, to_cdt, pair_lo, pair_hi, pair_flip, pair_bnd,
                                pair_origin, va, ta, fixed, p2o)
    cdt_xy = np.stack([va["x"], va["y"]], axis=1)
    points_out, triangles, edges, origin, boundary = _cdomain.after_cdt(
        pts, bc, rep, uniq, to_cdt, pair_lo, pair_hi, pair_flip.view(np.uint8), pair_bnd.view(np.uint8),
        pair_origin, cdt_xy, np.ascontiguousarray(ta["vertices"]), np.ascontiguousarray(ta["neighbors"]),
        np.array(fixed, dtype=np.int64).reshape(-1, 2))
    return DomainMesh(points=points_out, triangles=triangles, vertex_map=rep, edges=edges,
                      edge_origin=origin, edge_boundary=boundary)


def _triangulate_numpy(pts, segs, bc, is_bnd, merge_tol, on_segment_tol) -> DomainMesh:
    """The bookkeeping of :func:`triangulate` in numpy (the reference, and the path with
    ``merge_tol > 0`` or without the compiled module); arguments validated by it."""
    n_pts = len(pts)
    s_count = len(segs)
    rep = _merge_points(pts, merge_tol)
    seg_r = rep[segs]
    keep = seg_r[:, 0] != seg_r[:, 1]
    lo = np.minimum(seg_r[:, 0], seg_r[:, 1])
    hi = np.maximum(seg_r[:, 0], seg_r[:, 1])
    key = lo * n_pts + hi
    ukey, inv = np.unique(key[keep], return_inverse=True)
    inv = inv.ravel()
    kept_ids = np.flatnonzero(keep)
    n_pairs = len(ukey)
    pair_lo = ukey // n_pts
    pair_hi = ukey % n_pts
    bnd_mult = np.bincount(inv, weights=is_bnd[kept_ids].astype(np.float64), minlength=n_pairs)
    bnd_mult = bnd_mult.astype(np.int64)
    pair_flip = (bnd_mult % 2) == 1
    pair_bnd = bnd_mult > 0
    pair_origin = np.full(n_pairs, s_count, dtype=np.int64)
    np.minimum.at(pair_origin, inv, kept_ids)

    # closed loops: every point has an even number of (parity) boundary segments
    deg = np.bincount(np.concatenate([pair_lo[pair_flip], pair_hi[pair_flip]]), minlength=n_pts)
    odd = np.flatnonzero(deg % 2 == 1)
    if odd.size:
        i = int(odd[0])
        raise ConversionError(
            f"boundary loops are not closed: point {i} at {_fmt(pts[i])} ends an odd number "
            f"({deg[i]}) of boundary segments ({odd.size} such points); an interior constraint"
            " joining two boundary points must be declared with n_boundary_segments"
        )
    bnd_any = np.zeros(n_pts, dtype=bool)
    bnd_any[pair_lo[pair_bnd]] = True
    bnd_any[pair_hi[pair_bnd]] = True
    lonely = np.flatnonzero((rep[:bc] == np.arange(bc)) & ~bnd_any[:bc])
    if lonely.size:
        i = int(lonely[0])
        raise ConversionError(
            f"boundary point {i} at {_fmt(pts[i])} lies on no boundary segment"
            f" ({lonely.size} such points)"
        )

    uniq = np.flatnonzero(rep == np.arange(n_pts))
    to_cdt = np.cumsum(rep == np.arange(n_pts)) - 1  # CDT vertex of each representative
    cdt_edges = np.stack([to_cdt[pair_lo], to_cdt[pair_hi]], axis=1)
    va, ta, fixed, p2o = _run_cdt(pts[uniq], cdt_edges, on_segment_tol)
    return _after_cdt_numpy(pts, segs, bc, rep, uniq, to_cdt, pair_lo, pair_hi, pair_flip, pair_bnd,
                            pair_origin, va, ta, fixed, p2o)


def _after_cdt_numpy(pts, segs, bc, rep, uniq, to_cdt, pair_lo, pair_hi, pair_flip, pair_bnd, pair_origin,
                     va, ta, fixed, p2o) -> DomainMesh:
    """The part of :func:`_triangulate_numpy` after pythoncdt (also the compiled path's
    where pythoncdt split or merged constraints)."""
    n_pts = len(pts)
    s_count = len(segs)
    n_uniq = len(uniq)
    # CDT index c: 0..2 super triangle, 3..3+n_uniq-1 our points, then Steiner points
    nv = len(va)
    n_steiner = nv - 3 - n_uniq
    cdt_xy = np.stack([va["x"], va["y"]], axis=1)
    # (the three super-triangle rows map to 0; they are never looked up: the kept
    # triangles and the constraint pieces do not touch the super triangle)
    cdt_to_out = np.concatenate(
        [np.zeros(3, dtype=np.int64), uniq, n_pts + np.arange(n_steiner, dtype=np.int64)]
    )
    points_out = np.concatenate([pts, cdt_xy[3 + n_uniq :]], axis=0)

    # constraint pieces and what they carry
    piece = np.sort(np.array(fixed, dtype=np.int64).reshape(-1, 2), axis=1)
    n_fixed = len(piece)
    # (piece, input pair) incidences: a piece is its own pair unless pythoncdt split or
    # merged constraints, which it records in piece_to_originals
    inc_piece, inc_pair = _piece_incidences(piece, to_cdt[pair_lo] + 3, to_cdt[pair_hi] + 3, nv, p2o)
    piece_flip = np.bincount(inc_piece, weights=pair_flip[inc_pair], minlength=n_fixed) % 2 == 1
    piece_bnd = np.bincount(inc_piece, weights=pair_bnd[inc_pair], minlength=n_fixed) > 0
    piece_origin = np.full(n_fixed, s_count, dtype=np.int64)
    np.minimum.at(piece_origin, inc_piece, pair_origin[inc_pair])

    # adjacency and the even-odd labelling (doubled graph 2-colouring)
    tri = ta["vertices"].astype(np.int64)
    n_tri = len(tri)
    he_a = tri.ravel()
    he_b = tri[:, [1, 2, 0]].ravel()
    he_key = np.minimum(he_a, he_b) * nv + np.maximum(he_a, he_b)
    he_tri = np.repeat(np.arange(n_tri), 3)
    order = np.argsort(he_key, kind="stable")
    sk = he_key[order]
    twin = np.flatnonzero(sk[1:] == sk[:-1])
    t1 = he_tri[order[twin]]
    t2 = he_tri[order[twin + 1]]
    ekey = sk[twin]
    flip_key = np.sort(piece[piece_flip, 0] * nv + piece[piece_flip, 1])
    pos = np.searchsorted(flip_key, ekey)
    eflip = (pos < len(flip_key)) & (flip_key[np.minimum(pos, len(flip_key) - 1)] == ekey)
    src = np.concatenate([t1, t1 + n_tri])
    dst = np.concatenate([np.where(eflip, t2 + n_tri, t2), np.where(eflip, t2, t2 + n_tri)])
    lab = _components(2 * n_tri, src, dst)
    touch = np.flatnonzero(np.any(tri < 3, axis=1))
    if not len(touch):
        raise ConversionError("the triangulation has no triangle outside the domain (no area?)")
    seed = int(touch[0])
    if np.any(lab[:n_tri] == lab[n_tri:]):
        raise ConversionError(
            "boundary loops are inconsistent (crossing or overlapping loops): a region is"
            " both inside and outside"
        )
    inside = lab[n_tri:] == lab[seed]
    if np.any(inside & np.any(tri < 3, axis=1)):
        raise ConversionError("boundary loops do not close off the domain from the outside")
    triangles = _canonical_rotation(cdt_to_out[tri[inside]])

    edges = cdt_to_out[piece]
    # boundary edges must join boundary points (shared samples)
    bad = edges[piece_bnd][~np.all(edges[piece_bnd] < bc, axis=1)]
    if bad.size:
        v = int(bad[0][bad[0] >= bc][0])
        what = "interior point"
        if v >= n_pts:
            what = "a Steiner point (constraints cross the boundary)"
        raise ConversionError(
            f"{what} {v} at {_fmt(points_out[v])} lies on a boundary segment; boundary"
            " segments may only be split at boundary points"
        )
    used = np.zeros(len(points_out), dtype=bool)
    used[triangles.ravel()] = True
    missing = np.flatnonzero(~used[:n_pts] & (rep == np.arange(n_pts)))
    if missing.size:
        i = int(missing[0])
        kind = "boundary point" if i < bc else "interior point"
        raise ConversionError(
            f"{kind} {i} at {_fmt(pts[i])} is used by no triangle (outside the domain or on"
            f" a degenerate part of it; {missing.size} such points)"
        )
    return DomainMesh(
        points=points_out,
        triangles=triangles,
        vertex_map=rep,
        edges=edges,
        edge_origin=piece_origin,
        edge_boundary=piece_bnd,
    )


# ------------------------------------------------------------------------------- refine


@dataclass
class Refinement:
    """Result of :func:`refine`.

    ``points (Q, 2)``: the input points, then the inserted (and Steiner) points.
    ``triangles (T, 3)`` int64 counter-clockwise; ``ratio (T,)`` the certificate ratio
    of each final triangle; ``rounds``: refinement rounds that inserted points;
    ``boundary_splits (K,)`` sorted unique int64 indices into the input ``segments`` of
    the boundary segments that are the (metric) longest edge of a failing final
    triangle: the caller must split them on the shared edge and call again;
    ``certified``: every ``ratio <= 1``.  ``vertex_map (P,)`` as in
    :class:`DomainMesh`; ``segments (E, 2)`` the final constraint edges and
    ``segment_origin (E,)`` the input segment each lies on.  ``boundary_split_ratio
    (K,)``: for each of ``boundary_splits``, the largest ratio of the failing triangles
    whose longest edge lies on it (how much too long it is: ratios grow about like the
    square of a triangle's size).
    """

    points: np.ndarray
    triangles: np.ndarray
    ratio: np.ndarray
    rounds: int
    boundary_splits: np.ndarray
    certified: bool
    vertex_map: np.ndarray
    segments: np.ndarray
    segment_origin: np.ndarray
    boundary_split_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))


class _RatioCache:
    """Certificate ratios keyed by the sorted vertex triple (points never move; the
    triangles come in the canonical rotation, so a cached value is bit-identical to a
    fresh evaluation)."""

    def __init__(self, ratio_fn, boundary_count: int | None = None):
        self.fn = ratio_fn
        # with a count, fn also gets whether each triangle has one of the first
        # boundary_count points as a vertex (refine's boundary_flags)
        self.bc = boundary_count
        self.keys = np.zeros(0, dtype=np.int64)
        self.vals = np.zeros(0)

    def __call__(self, points: np.ndarray, tri: np.ndarray) -> np.ndarray:
        n = len(points)
        t = len(tri)
        if n >= 1 << 21:  # keys would overflow int64: no caching
            return self._eval(points, tri)
        s = np.sort(tri, axis=1)
        key = (s[:, 0] * n + s[:, 1]) * n + s[:, 2]
        # keys depend on n: re-key the cache when the point count changed
        out = np.empty(t)
        if len(self.keys):
            pos = np.searchsorted(self.keys, key)
            pos = np.minimum(pos, len(self.keys) - 1)
            hit = self.keys[pos] == key
        else:
            pos = np.zeros(t, dtype=np.int64)
            hit = np.zeros(t, dtype=bool)
        out[hit] = self.vals[pos[hit]]
        miss = ~hit
        if miss.any():
            out[miss] = self._eval(points, tri[miss])
        order = np.argsort(key)
        self.keys = key[order]
        self.vals = out[order]
        return out

    def rekey(self, old_n: int, new_n: int) -> None:
        if len(self.keys) == 0 or old_n == new_n:
            return
        if new_n >= 1 << 21:
            self.keys = np.zeros(0, dtype=np.int64)
            self.vals = np.zeros(0)
            return
        k = self.keys
        i, r = np.divmod(k, old_n * old_n)
        j, l = np.divmod(r, old_n)
        k2 = (i * new_n + j) * new_n + l
        order = np.argsort(k2)
        self.keys = k2[order]
        self.vals = self.vals[order]

    def _eval(self, points, tri):
        if self.bc is None:
            r = np.asarray(self.fn(points[tri]), dtype=np.float64)
        else:
            r = np.asarray(self.fn(points[tri], (tri < self.bc).any(axis=1)), dtype=np.float64)
        if r.shape != (len(tri),):
            raise InvalidInputError(f"ratio_fn must return shape ({len(tri)},), got {r.shape}")
        if np.any(np.isnan(r)):
            raise ConversionError("ratio_fn returned NaN")
        return r


def _edge_structure(tri: np.ndarray, n_points: int):
    """Unique undirected edges of ``tri (T, 3)``: ``tri_edge (T, 3)`` edge id of the edge
    from vertex k to vertex k+1, ``edge (E, 2)`` sorted endpoints, ``edge_tris (E, 2)``
    the adjacent triangles (second = first when the edge has one triangle)."""
    a = tri.ravel()
    b = tri[:, [1, 2, 0]].ravel()
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    key = lo * n_points + hi
    ukey, first, inv = np.unique(key, return_index=True, return_inverse=True)
    inv = inv.ravel()
    n_e = len(ukey)
    tri_edge = inv.reshape(-1, 3)
    he_tri = np.repeat(np.arange(len(tri)), 3)
    t_a = np.zeros(n_e, dtype=np.int64)
    t_b = np.full(n_e, len(tri), dtype=np.int64)
    np.maximum.at(t_a, inv, he_tri)
    np.minimum.at(t_b, inv, he_tri)  # every edge has a half-edge: both get overwritten
    edge = np.stack([lo[first], hi[first]], axis=1)
    return tri_edge, edge, np.stack([t_b, t_a], axis=1)


def refine(
    points,
    segments,
    boundary_count: int,
    ratio_fn: Callable[[np.ndarray], np.ndarray],
    metric_fn: Callable[[np.ndarray], np.ndarray],
    max_rounds: int = 40,
    *,
    n_boundary_segments: int | None = None,
    merge_tol: float = 0.0,
    boundary_tail: float = 0.0,
    boundary_flags: bool = False,
) -> Refinement:
    """Longest-edge (Rivara LEPP) refinement of the domain until every triangle is
    certified.

    ``points``, ``segments``, ``boundary_count``, ``n_boundary_segments``, ``merge_tol``:
    as for :func:`triangulate`.  ``ratio_fn(tri_uv (T, 3, 2)) -> (T,)``: each triangle's
    certificate ratio (<= 1 certified; +inf allowed, NaN raises); it must depend on the
    three vertices only (results are cached per vertex triple).  With ``boundary_flags``
    it is called as ``ratio_fn(tri_uv, on_boundary (T,) bool)``, ``on_boundary`` true
    for a triangle with a boundary point (one of the first ``boundary_count``) among its
    vertices: the points never move and new ones are appended, and a triangle's vertices
    are the first of any exactly equal points (:func:`triangulate`), so this is the
    same as asking whether one of its corners equals a boundary point.
    ``metric_fn(centroids (T, 2)) -> (T, 2)``: positive per-triangle scales ``(su, sv)``;
    the length of an edge ``(du, dv)`` is ``hypot(su*du, sv*dv)``, and a shared edge
    takes the larger of its two triangles' lengths (one length per edge keeps the LEPP
    strictly increasing, so each walk terminates).

    Each round triangulates (:func:`triangulate`), evaluates the ratios, and for every
    failing triangle walks its longest-edge propagation path: from the triangle across
    its longest edge while the neighbour's longest edge is longer.  The walk ends at a
    terminal edge (longest of both its triangles), whose midpoint is inserted; an
    interior constraint edge is split with it (the knot line stays a constraint).  The
    walk never crosses a boundary edge: when the failing triangle's own longest edge is
    a boundary edge nothing is inserted for it (it is reported in ``boundary_splits``);
    when the walk reaches a triangle whose longest edge is a boundary edge, the last
    interior edge of the walk is split instead, unless that triangle fails itself (it is
    boundary-limited, so reported): then the walk inserts nothing either, as a point on
    the shared edge would only make a thinner copy of that triangle (session 11; before,
    such walks crowded points onto the boundary chord round after round until
    ``max_rounds``).  Stops when certified, when a round
    inserts nothing (every remaining failure is boundary-limited, or its edge is too
    short to have a distinct midpoint in floating point), after ``max_rounds``
    rounds, or once :data:`_STALL_ROUNDS` rounds in a row made no progress (no fewer
    failing triangles, none of their sorted ratios lower by a share :data:`_STALL_GAIN`:
    the insertions only re-make failing triangles), with ``certified`` False.

    ``boundary_tail`` (0 to 1; 0 = off): also stop, uncertified, once a boundary split is
    pending and a round would insert fewer than ``boundary_tail`` times the point count.
    For a caller that redoes the face from scratch after the boundary splits (the
    mesher, in every outer round but its last): the tail of few-point rounds, each a
    whole triangulation, would be thrown away (session 11).
    """
    pts = _as_points(points, "points")
    n_in = len(pts)
    segs = _as_segments(segments, n_in, "segments")
    bc = _as_count(boundary_count, "boundary_count", 3, n_in)
    rounds_max = _as_count(max_rounds, "max_rounds", 0, 1 << 30)
    if isinstance(boundary_tail, bool) or not isinstance(boundary_tail, float | int) or not 0.0 <= boundary_tail <= 1.0:
        raise InvalidInputError(f"boundary_tail must be a number in [0, 1], got {boundary_tail!r}")
    if not callable(ratio_fn) or not callable(metric_fn):
        raise InvalidInputError("ratio_fn and metric_fn must be callable")
    if not isinstance(boundary_flags, bool):
        raise InvalidInputError(f"boundary_flags must be True or False, got {boundary_flags!r}")
    cache = _RatioCache(ratio_fn, bc if boundary_flags else None)

    origin = np.arange(len(segs), dtype=np.int64)
    nbs = n_boundary_segments
    cur_pts = pts
    n_prev = len(cur_pts)
    rounds = 0
    # stall guard: the rounds in a row without progress (_STALL_ROUNDS; session 15)
    stalled, prev_fail = 0, None
    while True:
        dm = triangulate(cur_pts, segs, bc, n_boundary_segments=nbs, merge_tol=merge_tol)
        # constraint pieces become the segments of the next round (boundary first)
        e_origin = origin[dm.edge_origin]
        border = np.argsort(~dm.edge_boundary, kind="stable")
        segs = dm.edges[border]
        origin = e_origin[border]
        nbs = int(dm.edge_boundary.sum())
        is_bnd_edge = dm.edge_boundary[border]
        cur_pts = dm.points
        cache.rekey(n_prev, len(cur_pts))
        n_prev = len(cur_pts)
        tri = dm.triangles
        ratio = cache(cur_pts, tri)
        fail = ratio > 1
        if not fail.any():
            return _finish(dm, tri, ratio, rounds, np.zeros(0, dtype=np.int64), n_in, segs, origin, np.zeros(0))

        tri_edge, edge, edge_tris = _edge_structure(tri, len(cur_pts))
        n_e = len(edge)
        cen = cur_pts[tri].mean(axis=1)
        met = np.asarray(metric_fn(cen), dtype=np.float64)
        if met.shape != (len(tri), 2) or not np.all(np.isfinite(met)) or np.any(met <= 0):
            raise InvalidInputError(
                f"metric_fn must return positive finite scales of shape ({len(tri)}, 2)"
            )
        d = cur_pts[edge[:, 1]] - cur_pts[edge[:, 0]]  # (E, 2)
        len_te = np.hypot(d[tri_edge, 0] * met[:, None, 0], d[tri_edge, 1] * met[:, None, 1])
        elen = np.zeros(n_e)
        np.maximum.at(elen, tri_edge.ravel(), len_te.ravel())
        # strict total order on edges: (length, id)
        rank = np.empty(n_e, dtype=np.int64)
        rank[np.lexsort((np.arange(n_e), elen))] = np.arange(n_e)
        longest = tri_edge[np.arange(len(tri)), np.argmax(rank[tri_edge], axis=1)]  # (T,)
        n_cur = len(cur_pts)
        seg_key = np.minimum(segs[:, 0], segs[:, 1]) * n_cur + np.maximum(segs[:, 0], segs[:, 1])
        ekey = edge[:, 0] * len(cur_pts) + edge[:, 1]
        sorder = np.argsort(seg_key)
        spos = np.searchsorted(seg_key[sorder], ekey)
        spos = np.minimum(spos, len(seg_key) - 1)
        e_is_seg = seg_key[sorder][spos] == ekey
        e_seg = np.where(e_is_seg, sorder[spos], 0)
        e_bnd = e_is_seg & is_bnd_edge[e_seg]

        failing = np.flatnonzero(fail)
        fail_ratios = np.sort(ratio[failing])
        if prev_fail is not None and len(fail_ratios) >= len(prev_fail) and not np.any(
                fail_ratios[:len(prev_fail)] < prev_fail * (1.0 - _STALL_GAIN)):
            stalled += 1
        else:
            stalled = 0
        prev_fail = fail_ratios
        first_e = longest[failing]
        blimited = e_bnd[first_e]
        boundary_splits, inv = np.unique(origin[e_seg[first_e[blimited]]], return_inverse=True)
        split_ratio = np.zeros(len(boundary_splits))
        np.maximum.at(split_ratio, inv.ravel(), ratio[failing[blimited]])
        # LEPP walks, vectorized over the failing triangles that are not boundary-limited
        cur = failing[~blimited]
        cur_e = longest[cur]
        terminal = []
        while cur.size:
            t_other = np.where(edge_tris[cur_e, 0] == cur, edge_tris[cur_e, 1], edge_tris[cur_e, 0])
            nxt_e = longest[t_other]
            at_bnd = e_bnd[nxt_e]
            stop = (nxt_e == cur_e) | at_bnd
            # a walk into a failing boundary-limited triangle inserts nothing: that
            # triangle waits for its boundary edge's split (boundary_splits), and a
            # point on the shared edge would only make a thinner copy of it, round after
            # round (bm2_ec_t4-A at 1e-4: points converging on the boundary, 80 rounds)
            terminal.append(cur_e[stop & ~(at_bnd & fail[t_other])])
            cur = t_other[~stop]
            cur_e = nxt_e[~stop]
        term = np.unique(np.concatenate(terminal)) if terminal else np.zeros(0, dtype=np.int64)
        a = cur_pts[edge[term, 0]]
        b = cur_pts[edge[term, 1]]
        mid = 0.5 * (a + b)
        ok = np.any(mid != a, axis=1) & np.any(mid != b, axis=1)
        term, mid = term[ok], mid[ok]
        tail = len(boundary_splits) > 0 and term.size < boundary_tail * len(cur_pts)
        if rounds >= rounds_max or term.size == 0 or tail or stalled >= _STALL_ROUNDS:
            return _finish(dm, tri, ratio, rounds, boundary_splits, n_in, segs, origin, split_ratio)
        rounds += 1
        new_idx = len(cur_pts) + np.arange(len(term))
        cur_pts = np.concatenate([cur_pts, mid], axis=0)
        split = e_is_seg[term]
        if split.any():
            rows = e_seg[term[split]]
            ends = segs[rows]
            m_idx = new_idx[split]
            keep = np.ones(len(segs), dtype=bool)
            keep[rows] = False
            segs = np.concatenate(
                [segs[keep], np.stack([ends[:, 0], m_idx], 1), np.stack([m_idx, ends[:, 1]], 1)]
            )
            origin = np.concatenate([origin[keep], origin[rows], origin[rows]])
            # only interior constraints are ever split, so the boundary rows stay first
            nbs = int(is_bnd_edge.sum())


def _finish(dm, tri, ratio, rounds, boundary_splits, n_in, segs, origin, split_ratio) -> Refinement:
    return Refinement(
        points=dm.points,
        triangles=tri,
        ratio=ratio,
        rounds=rounds,
        boundary_splits=np.asarray(boundary_splits, dtype=np.int64),
        certified=bool(np.all(ratio <= 1)),
        vertex_map=dm.vertex_map[:n_in],
        segments=segs,
        segment_origin=origin,
        boundary_split_ratio=np.asarray(split_ratio, dtype=np.float64),
    )


# ----------------------------------------------------------------- boundary self-crossings


def crossing_segments(points, segments) -> np.ndarray:
    """Pairs of segments that cross each other (a proper crossing or a touching at a
    point that is not a shared end point).

    ``points (P, 2)``, ``segments (S, 2)`` int.  Returns ``(K, 2)`` int64 indices into
    ``segments``, each pair once (``i < j``), sorted.  Segments sharing an end point are
    not tested against each other.  Candidate pairs: every pair up to
    :data:`_ALL_PAIRS_MAX` segments, else :func:`_near_segment_pairs`'s (a kd-tree over
    short pieces of the segments), so the cost and the memory follow
    the number of nearby pairs, not S², also when a few segments are much longer than
    the rest.  :func:`_crossing_segments_naive` is the reference (every pair).  Used
    before triangulating: crossing boundary chords of two nearby pcurves are resolved by
    sampling those edges more finely.
    """
    return _crossings(points, segments, _candidate_pairs)


# up to this many segments every pair is a candidate (at most 8,128 pairs: cheaper than
# the kd-tree's set-up, and the same result)
_ALL_PAIRS_MAX = 128


def _candidate_pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`crossing_segments`' candidates among the segments ``a (S, 2) -> b (S, 2)``."""
    return _all_pairs(len(a)) if len(a) <= _ALL_PAIRS_MAX else _near_segment_pairs(a, b)


def _all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``(i, j)``, ``i < j < n``, sorted: ``(n (n - 1) / 2,)`` int64 twice."""
    i, j = np.triu_indices(n, k=1)
    return i.astype(np.int64), j.astype(np.int64)


def _crossing_segments_naive(points, segments) -> np.ndarray:
    """:func:`crossing_segments` testing every pair of segments (``S (S - 1) / 2``):
    the reference the broad phase is tested against; for small inputs only."""
    return _crossings(points, segments, lambda a, b: _all_pairs(len(a)))


def _crossings(points, segments, candidates) -> np.ndarray:
    """:func:`crossing_segments` with the broad phase ``candidates(a, b) -> (i, j)``."""
    pts = _as_points(points, "points")
    segs = _as_segments(segments, len(pts), "segments")
    if len(segs) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    a = pts[segs[:, 0]]
    b = pts[segs[:, 1]]
    mid = 0.5 * (a + b)
    half = 0.5 * np.sqrt(((b - a) ** 2).sum(axis=1))
    if candidates is _candidate_pairs and len(a) <= _ALL_PAIRS_MAX and _cdomain is not None:
        # every pair, tested in C (ratess._cdomain.crossing_pairs_all: the same tests)
        return _cdomain.crossing_pairs_all(a, b, mid, half, np.ascontiguousarray(segs, dtype=np.int64))
    i, j = candidates(a, b)
    return _crossing_pairs(segs, a, b, mid, half, i, j)


def _near_segment_pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs ``(i, j)``, ``i < j``, sorted, of the segments ``a (S, 2) -> b (S, 2)``:
    every pair of segments that come closer than rounding to each other is among them.

    Each segment is cut into ``n_i = ceil(len_i / L)`` equal pieces, with ``L`` the
    median length, or the total length over ``4 S`` when that is larger (so there are at
    most ``5 S`` pieces).  A piece lies in the disc of radius ``L / 2`` around its
    midpoint; two segments that meet have two pieces whose midpoints are within ``L``:
    the kd-tree's pairs at that radius (widened for rounding), mapped to their segments.
    A radius of the longest segment instead (sessions 1-10) made every pair a candidate
    when one chord was long: ``S²`` pairs, out of memory at fine tolerances."""
    S = len(a)
    length = np.sqrt(((b - a) ** 2).sum(axis=1))
    L = max(float(np.median(length)), float(length.sum()) / (4.0 * S))
    scale = float(np.abs(np.concatenate([a, b])).max()) + L
    if not L > 0.0:
        L = 0.0  # every segment is a point: pieces are the points themselves
    n = np.ones(S, dtype=np.int64) if L == 0.0 else np.maximum(np.ceil(length / L).astype(np.int64), 1)
    owner = np.repeat(np.arange(S, dtype=np.int64), n)
    first = np.cumsum(n) - n
    f = (np.arange(len(owner), dtype=np.int64) - first[owner] + 0.5) / n[owner]
    centre = a[owner] + f[:, None] * (b - a)[owner]
    radius = L * (1.0 + 1e-6) + 1e-12 * scale + 1e-300
    pp = cKDTree(centre).query_pairs(radius, output_type="ndarray")
    if len(pp) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    si, sj = owner[pp[:, 0]], owner[pp[:, 1]]
    lo, hi = np.minimum(si, sj), np.maximum(si, sj)
    key = np.unique((lo * S + hi)[lo != hi])
    return key // S, key % S


def _crossing_pairs(segs, a, b, mid, half, i, j) -> np.ndarray:
    """Of the candidate pairs ``(i, j)``, those that cross (:func:`crossing_segments`)."""
    if len(i) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    # close enough for their discs to meet
    dm = np.sqrt(((mid[i] - mid[j]) ** 2).sum(axis=1))
    keep = dm <= half[i] + half[j]
    si, sj = segs[i], segs[j]
    share = (si[:, :1] == sj).any(axis=1) | (si[:, 1:] == sj).any(axis=1)
    keep &= ~share
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    p1, p2, q1, q2 = a[i], b[i], a[j], b[j]

    def orient(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    d1 = orient(q1, q2, p1)
    d2 = orient(q1, q2, p2)
    d3 = orient(p1, p2, q1)
    d4 = orient(p1, p2, q2)
    hit = (d1 * d2 <= 0) & (d3 * d4 <= 0)
    # collinear, non-overlapping pairs satisfy the sign test with zeros: require overlap
    coll = (d1 == 0) & (d2 == 0)
    if coll.any():
        lo_p = np.minimum(p1, p2)
        hi_p = np.maximum(p1, p2)
        lo_q = np.minimum(q1, q2)
        hi_q = np.maximum(q1, q2)
        overlap = np.all((lo_p <= hi_q) & (lo_q <= hi_p), axis=1)
        hit &= ~coll | overlap
    out = np.stack([i[hit], j[hit]], axis=1).astype(np.int64)
    return out
