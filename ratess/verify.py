"""The independent deviation check: a triangle mesh against the ORIGINAL B-rep, both ways.

Nothing here uses ratess's Bézier conversion or anything the mesher computed: the B-rep
side is an OCC face set (:class:`ratess.occ.distance.FaceSet`, built lazily from a shape
or a list of faces), the mesh side is plain arrays.  This module imports no OCP itself.

mesh -> B-rep
-------------
Every triangle is sampled: its vertices, points along its edges (the midpoints always),
its centroid, and a barycentric grid of level ``k`` (even, ``2 <= k <= max_subdiv``)
growing with ``sqrt(longest edge / scale)``, ``scale`` being ``tol`` (or 1e-3 of the
mesh's bounding-box diagonal when no ``tol`` is given).  Shared vertices and edges are
sampled once.  The distance to the face union is 1-Lipschitz, so the deviation anywhere
on the mesh is at most the sampled maximum plus ``mesh_sampling_gap`` (the largest
distance from a mesh point to its triangle's nearest sample), which is reported too.

Fast path (the default, ``fast=True``, when the face set has ``fast_distance``)
----------------------------------------------------------------------------------
Every point first gets ``F``, :meth:`ratess.occ.distance.FaceSet.fast_distance`: a
vectorized Gauss-Newton projection onto per-face evaluators (the face's B-spline as
rational Bézier patches in its own parameters, else a bicubic Hermite interpolant of
OCC samples; planes, cylinders, cones, spheres and tori get their foot in closed form),
the foot evaluated on OCC's surface and classified against the trim (or the face's
edges measured exactly: lines and circular arcs in closed form, other curves by OCC).  ``F`` is the distance to an actual point of a face,
so it is a rigorous UPPER bound of the exact distance whatever the evaluator's error or
a missed minimum.  Points are then given exact OCC queries in decreasing ``F`` (``top_k``
first, then growing batches) until the next ``F`` is at most the exact maximum so far
plus ``eta = 1e-3 scale`` (the interpolation accuracy asked of the evaluators), at most
``exact_budget``; a measured point keeps the smaller of its two values (both are
distances to face points; ``fast_below_exact`` counts where OCC's was the larger by more
than 1e-6 of the diagonal, i.e. OCC missed a nearer foot).  Every unmeasured point is
then certified within ``eta`` of the exact maximum (``F`` bounds it), so
``mesh_to_brep_max`` (the largest value, fast or exact) is an upper bound and
``mesh_to_brep_max_exact`` says it is within ``eta`` of an exact measurement.  Meshes
with at most ``exact_all`` sample points get an exact query for every point as well.
``fast=False`` gives the path below unchanged.

Without the fast path: when there are at most ``exact_budget`` sample points, every one
gets an exact OCC query (``FaceSet.distance``).  Otherwise the points are screened first
(:func:`_screen`):

* ``U``, a rigorous upper bound: the distance to the nearest point known to lie on the
  faces (the B-rep samples of the other direction, and the nodes of the reference mesh
  below, plus the node tolerance);
* ``E + margin_f``, an estimate: ``E`` is the exact distance to an OCC ``BRepMesh`` of the
  faces made on copies of the faces, at ``reference_deflection`` (by default half the
  largest deviation found on ``probe_count`` evenly spread mesh points measured exactly
  first, clipped to ``[scale/100, scale/4]``: a margin well below the mesh's own
  deviation is what lets the screen certify the maximum),
  and ``margin_f`` estimates ``sup d(x, faces)`` over the reference triangles of the
  face ``f`` of the nearest reference triangle, by measurement: the largest exact
  distance at the level-4 grid points of some of that face's reference triangles
  (``calibration`` triangles in all, at least 4 a face, the longest-edged among them).
  BRepMesh's requested and reported deflections are not used: on corpus models its
  triangles stray from some faces by orders of magnitude more.  Since
  ``d(q) <= E(q) + sup d(ref, faces)``, the estimate is an upper bound whenever the
  calibration found the reference mesh's worst point on that face; it is not a proof.

The screened value is ``min(U, E + margin_f)``.  Points are then measured exactly in
decreasing screened value until the next screened value is at most
``min(tol/2, current exact maximum)`` (just the current exact maximum when ``tol`` is
None), at least ``top_k`` of them, and at most ``exact_budget`` (probe points
included).  When the loop ends
before the budget, every unmeasured point's screened value is below the exact maximum,
so ``mesh_to_brep_max`` is an exact measurement (``mesh_to_brep_max_exact``).  The
largest of exact values and ``U`` is reported as ``mesh_to_brep_bound``: rigorous but
loose (it is about the B-rep sample spacing).

Self-check: a B-rep sample is a point of the faces, so an exact distance larger than
the distance to the nearest B-rep sample (plus 1e-6 of the mesh diagonal) is a wrong
OCC answer (a missed extremum); it is replaced by that rigorous bound and counted in
``oracle_inconsistencies``.

Each point's final value is its exact distance when measured, else its screened value;
max and p99 are taken over those values (so p99 is an upper estimate of the exact p99).

Early stop (``stop_above``)
---------------------------
A search that only needs pass/fail for a failing mesh (say the tuned BRepMesh of the
benchmark) passes ``stop_above = tol``.  The B-rep -> mesh distances (below) are then
computed first: they are exact (points of the faces against the mesh triangles), so a
maximum above ``stop_above`` stops the measurement at once.  Otherwise a probe: the
mesh sample points of the triangles nearest to the 256 B-rep samples farthest from the
mesh (where a mesh strays, its farthest points usually are), ranked by their fast bound
(or by their distance to the nearest B-rep sample without the fast path); the 64 highest
above ``stop_above`` get exact OCC queries.  Then the usual measurement, checking after
every batch of exact queries.  A stop needs an exact OCC distance above ``stop_above``
that survives the self-check below (it is then the value the full measurement would
keep for that point, so the early maximum is at most the full one).  The result has
``stopped_early`` set: its maxima are lower bounds over what was measured, and
``within(t)`` is False for ``t`` below them and undecided (an error) above.  A mesh
that passes gets the full measurement (the probe's few extra queries aside).

B-rep -> mesh
-------------
``FaceSet.sample`` points (every face, inside its trim, including its edges) measured to
the mesh with exact point-to-triangle distances (:class:`TriangleIndex`: libigl's AABB
tree when ``igl`` is installed, else a scipy ``cKDTree`` over the centroids of
bisected, size-binned triangle pieces, so a few huge triangles never blow up a query).  A face the mesh does not cover shows up in
``per_face_max`` with a large value (see :meth:`Deviation.faces_over`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .errors import InvalidInputError

__all__ = [
    "Deviation",
    "TriangleIndex",
    "as_face_set",
    "closest_points_on_triangles",
    "measure",
    "mesh_sample_points",
]


# --------------------------------------------------------------------------- kernels


def closest_points_on_triangles(
    P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of triangle ``(A[i], B[i], C[i])`` to ``P[i]``, all ``(N, 3)``.

    Returns ``(dist2 (N,), Q (N, 3))``.  The orthogonal projection onto the plane is
    used when it falls inside the triangle (barycentrics from cross products), else the
    nearest of the three edge segments; degenerate (needle or point) triangles are
    handled by the segments alone.  Computed on coordinate columns (x, y, z separately)
    for speed."""
    P, A, B, C = (np.asarray(x, dtype=np.float64) for x in (P, A, B, C))
    px, py, pz = P[:, 0], P[:, 1], P[:, 2]
    ax, ay, az = A[:, 0], A[:, 1], A[:, 2]
    e0x, e0y, e0z = B[:, 0] - ax, B[:, 1] - ay, B[:, 2] - az
    e1x, e1y, e1z = C[:, 0] - ax, C[:, 1] - ay, C[:, 2] - az
    wx, wy, wz = px - ax, py - ay, pz - az
    nx = e0y * e1z - e0z * e1y
    ny = e0z * e1x - e0x * e1z
    nz = e0x * e1y - e0y * e1x
    nn = nx * nx + ny * ny + nz * nz
    ok = nn > 1e-20 * (e0x * e0x + e0y * e0y + e0z * e0z) * (e1x * e1x + e1y * e1y + e1z * e1z)
    inv = np.divide(1.0, nn, out=np.zeros_like(nn), where=ok)
    # beta = ((W x E1) . n) / nn, gamma = ((E0 x W) . n) / nn
    beta = ((wy * e1z - wz * e1y) * nx + (wz * e1x - wx * e1z) * ny + (wx * e1y - wy * e1x) * nz) * inv
    gamma = ((e0y * wz - e0z * wy) * nx + (e0z * wx - e0x * wz) * ny + (e0x * wy - e0y * wx) * nz) * inv
    inside = ok & (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1)
    qx = ax + beta * e0x + gamma * e1x
    qy = ay + beta * e0y + gamma * e1y
    qz = az + beta * e0z + gamma * e1z
    best = None
    for X, Y in ((A, B), (B, C), (C, A)):
        xx, xy, xz = X[:, 0], X[:, 1], X[:, 2]
        dx, dy, dz = Y[:, 0] - xx, Y[:, 1] - xy, Y[:, 2] - xz
        dd = dx * dx + dy * dy + dz * dz
        t = np.divide((px - xx) * dx + (py - xy) * dy + (pz - xz) * dz, dd, out=np.zeros_like(dd), where=dd > 0)
        np.clip(t, 0.0, 1.0, out=t)
        sx, sy, sz = xx + t * dx, xy + t * dy, xz + t * dz
        d2 = (px - sx) ** 2 + (py - sy) ** 2 + (pz - sz) ** 2
        if best is None:
            best, bx, by, bz = d2, sx, sy, sz
        else:
            m = d2 < best
            best = np.where(m, d2, best)
            bx, by, bz = np.where(m, sx, bx), np.where(m, sy, by), np.where(m, sz, bz)
    qx, qy, qz = np.where(inside, qx, bx), np.where(inside, qy, by), np.where(inside, qz, bz)
    d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
    return d2, np.stack([qx, qy, qz], axis=1)


class TriangleIndex:
    """Exact closest points on a triangle mesh, for many query points.

    ``vertices`` (V, 3), ``triangles`` (T, 3).  For indexing, triangles are cut into
    pieces by longest-edge bisection (the pieces' union is the triangle, so distances
    stay exact; needles become fat pieces at a cost linear in their aspect ratio): down
    to the smallest radius ``r`` (largest distance from the centroid to a vertex; a
    power-of-two fraction of the largest) reachable with at most ``max_pieces`` pieces
    (default ``2 T + 200000``).  Pieces are binned by radius
    (powers of two); each bin has a ``cKDTree`` over its centroids.  A piece whose
    centroid is at distance ``c`` from a point is at distance at least ``c - r``, so
    querying the ``k`` nearest centroids of a bin and doubling ``k`` until the ``k``-th
    centroid is farther than ``best + r_bin`` certifies the nearest triangle exactly,
    with memory bounded by ``max_pairs`` whatever the triangle sizes; a bin is skipped
    for the points whose best distance so far is below their distance to the bin's box.

    ``backend="auto"`` uses libigl's ``point_mesh_squared_distance`` (an AABB tree in
    C++, 30-50x faster) when the ``igl`` package is installed, else the numpy/scipy
    path above; ``"igl"`` / ``"numpy"`` force one."""

    def __init__(self, vertices, triangles, *, max_pieces: int | None = None, backend: str = "auto"):
        V, T = _check_mesh(vertices, triangles)
        self.vertices, self.triangles = V, T
        if backend not in ("auto", "igl", "numpy"):
            raise InvalidInputError(f"backend must be 'auto', 'igl' or 'numpy'; got {backend!r}")
        self._igl = None
        if backend in ("auto", "igl"):
            try:
                import igl  # libigl's AABB tree: C++, much faster

                self._igl = igl
            except ImportError:
                if backend == "igl":
                    raise InvalidInputError("backend='igl' needs the libigl package") from None
        self.backend = "igl" if self._igl is not None else "numpy"
        if self._igl is not None:
            return
        abc = V[T]  # (T, 3, 3)
        nT = len(T)
        if max_pieces is None:
            max_pieces = 2 * nT + 200_000
        max_pieces = _check_count(max_pieces, "max_pieces", nT)
        pieces, parent = abc, np.arange(nT)
        thr = float(_radius(pieces).max())
        while thr > 0:
            trial = _bisect_down_to(pieces, parent, 0.5 * thr, max_pieces)
            if trial is None:
                break
            pieces, parent = trial
            thr *= 0.5
        self._abc, self._parent = pieces, parent
        G = self._abc.mean(axis=1)
        pr = _radius(self._abc)
        rmax = float(pr.max())
        if rmax > 0:
            blev = np.floor(np.log2(np.maximum(pr, rmax * 2.0**-60) / rmax)).astype(np.int64)
        else:
            blev = np.zeros(len(pr), dtype=np.int64)
        self._bins = []
        for b in np.unique(blev):
            idx = np.nonzero(blev == b)[0]
            pts = self._abc[idx].reshape(-1, 3)
            box = np.stack([pts.min(axis=0), pts.max(axis=0)])
            self._bins.append((idx, float(pr[idx].max()), cKDTree(G[idx]), box))

    @property
    def n_pieces(self) -> int:
        return len(self._abc)

    def query(self, points, *, max_pairs: int = 1_000_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``points`` (N, 3) -> ``(dist (N,), triangle (N,) int64, closest (N, 3))``."""
        P = _as_points(points, "query points")
        N = len(P)
        if self._igl is not None:
            if N == 0:
                return np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
            d2, tri, Q = self._igl.point_mesh_squared_distance(
                np.ascontiguousarray(P), np.ascontiguousarray(self.vertices), np.ascontiguousarray(self.triangles)
            )
            return np.sqrt(np.maximum(d2, 0.0)), np.asarray(tri, dtype=np.int64), np.asarray(Q)
        best2 = np.full(N, np.inf)
        tri = np.zeros(N, dtype=np.int64)
        Q = np.zeros((N, 3))
        # a first upper bound from the nearest centroid of every bin
        for idx, _, tree, _ in self._bins:
            _, ii = tree.query(P, k=1)
            cand = idx[np.asarray(ii).reshape(-1)]
            abc = self._abc[cand]
            d2, q = closest_points_on_triangles(P, abc[:, 0], abc[:, 1], abc[:, 2])
            better = d2 < best2
            best2[better], tri[better], Q[better] = d2[better], self._parent[cand[better]], q[better]
        for idx, rbin, tree, box in self._bins:
            nbin = len(idx)
            # skip the points farther from the bin's box than their best so far
            gap = np.maximum(np.maximum(box[0] - P, P - box[1]), 0.0)
            todo = np.nonzero(np.sum(gap * gap, axis=1) < best2)[0]
            k_prev, k = 0, min(8, nbin)
            while len(todo) and k > k_prev:
                still = []
                chunk = max(1, max_pairs // k)
                for s in range(0, len(todo), chunk):
                    sel = todo[s : s + chunk]
                    dd, ii = tree.query(P[sel], k=k)
                    dd = dd.reshape(len(sel), k)
                    ii = ii.reshape(len(sel), k)[:, k_prev:]  # the new candidates only
                    kn = ii.shape[1]
                    cand = idx[ii]  # (n, kn) piece ids
                    abc = self._abc[cand.ravel()]
                    Pr = np.repeat(P[sel], kn, axis=0)
                    d2, q = closest_points_on_triangles(Pr, abc[:, 0], abc[:, 1], abc[:, 2])
                    d2 = d2.reshape(len(sel), kn)
                    j = np.argmin(d2, axis=1)
                    dmin = d2[np.arange(len(sel)), j]
                    better = dmin < best2[sel]
                    bs = sel[better]
                    best2[bs] = dmin[better]
                    tri[bs] = self._parent[cand[better, j[better]]]
                    Q[bs] = q.reshape(len(sel), kn, 3)[better, j[better]]
                    if k < nbin:
                        certified = dd[:, -1] - rbin >= np.sqrt(best2[sel])
                        still.append(sel[~certified])
                todo = np.concatenate(still) if still else np.zeros(0, dtype=np.int64)
                k_prev, k = k, min(2 * k, nbin)
        return np.sqrt(best2), tri, Q


def _radius(abc: np.ndarray) -> np.ndarray:
    """(T, 3, 3) triangles -> (T,) largest distance from the centroid to a vertex."""
    G = abc.mean(axis=1)
    return np.sqrt(np.max(np.sum((abc - G[:, None, :]) ** 2, axis=2), axis=1))


def _bisect_down_to(abc: np.ndarray, parent: np.ndarray, thr: float, max_pieces: int):
    """Longest-edge bisection of the triangles ``abc`` (n, 3, 3) until every piece has
    radius <= ``thr``; ``None`` if that would take more than ``max_pieces`` pieces.
    Returns ``(pieces (m, 3, 3), parent (m,))``."""
    keep_abc, keep_par = [], []
    cur, par = abc, parent
    total = len(abc)
    for _ in range(200):
        big = _radius(cur) > thr
        keep_abc.append(cur[~big])
        keep_par.append(par[~big])
        cur, par = cur[big], par[big]
        if not len(cur):
            break
        total += len(cur)
        if total > max_pieces:
            return None
        # rotate each triangle so that its longest edge is (v0, v1), then cut it at the
        # midpoint m: (v0, m, v2) and (m, v1, v2)
        e = np.stack(
            [
                np.sum((cur[:, 1] - cur[:, 0]) ** 2, axis=1),
                np.sum((cur[:, 2] - cur[:, 1]) ** 2, axis=1),
                np.sum((cur[:, 0] - cur[:, 2]) ** 2, axis=1),
            ],
            axis=1,
        )
        s = np.argmax(e, axis=1)
        rot = (np.arange(3)[None, :] + s[:, None]) % 3
        c = np.take_along_axis(cur, rot[:, :, None], axis=1)
        m = 0.5 * (c[:, 0] + c[:, 1])
        left = np.stack([c[:, 0], m, c[:, 2]], axis=1)
        right = np.stack([m, c[:, 1], c[:, 2]], axis=1)
        cur = np.concatenate([left, right])
        par = np.concatenate([par, par])
    else:
        return None
    return np.concatenate(keep_abc), np.concatenate(keep_par)


# --------------------------------------------------------------------------- validation


def _as_points(points, what: str) -> np.ndarray:
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a numeric (N, 3) array") from exc
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidInputError(f"{what} must have shape (N, 3); got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InvalidInputError(f"{what} contain NaN or infinite coordinates")
    return P


def _check_mesh(vertices, triangles) -> tuple[np.ndarray, np.ndarray]:
    V = _as_points(vertices, "vertices")
    if len(V) == 0:
        raise InvalidInputError("the mesh has no vertices")
    try:
        T0 = np.asarray(triangles)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError("triangles must be an integer (F, 3) array") from exc
    if T0.ndim != 2 or T0.shape[1] != 3 or len(T0) == 0:
        raise InvalidInputError(f"triangles must have shape (F, 3) with F >= 1; got {T0.shape}")
    if T0.dtype.kind not in "iu":
        if T0.dtype.kind != "f" or not np.all(np.isfinite(T0)) or np.any(T0 != np.round(T0)):
            raise InvalidInputError("triangles must hold integer vertex indices")
    T = T0.astype(np.int64)
    if T.min() < 0 or T.max() >= len(V):
        raise InvalidInputError(
            f"triangle vertex indices must lie in [0, {len(V) - 1}]; got [{T.min()}, {T.max()}]"
        )
    return V, T


def _check_positive(x, what: str, allow_none: bool = True):
    if x is None:
        if allow_none:
            return None
        raise InvalidInputError(f"{what} is required")
    try:
        xf = float(x)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a positive number; got {x!r}") from exc
    if not (math.isfinite(xf) and xf > 0):
        raise InvalidInputError(f"{what} must be positive and finite; got {x!r}")
    return xf


def _check_count(x, what: str, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < minimum:
        raise InvalidInputError(f"{what} must be an integer >= {minimum}; got {x!r}")
    return int(x)


# --------------------------------------------------------------------------- mesh samples


def mesh_sample_points(
    vertices, triangles, scale: float, max_subdiv: int = 4
) -> tuple[np.ndarray, np.ndarray, float]:
    """Sample points on every triangle of a mesh.

    Each triangle gets a level ``k`` (even, in ``[2, max_subdiv]``), the smallest even
    number at least ``sqrt(longest edge / scale)``.  Points: the vertices used by the
    triangles (each once), ``k_e - 1`` points along each edge (each edge once, ``k_e``
    the largest level of its triangles; midpoints always included), the strictly
    interior barycentric grid points ``(i, j, l) / k`` and the centroid.

    Returns ``(points (M, 3), triangle (M,) int64 — one triangle containing the point,
    gap)`` with ``gap`` an upper bound of the distance from any point of the mesh to its
    triangle's nearest sample (``longest edge / k`` over all triangles)."""
    V, T = _check_mesh(vertices, triangles)
    scale = _check_positive(scale, "scale", allow_none=False)
    max_subdiv = _check_count(max_subdiv, "max_subdiv", 2)
    max_subdiv -= max_subdiv % 2
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    L = np.max(
        np.stack(
            [np.linalg.norm(B - A, axis=1), np.linalg.norm(C - B, axis=1), np.linalg.norm(A - C, axis=1)]
        ),
        axis=0,
    )
    k = np.ceil(np.sqrt(L / scale)).astype(np.int64)
    k = np.clip(k + (k % 2), 2, max_subdiv)
    nT = len(T)
    pts, owner = [], []
    # vertices, once each
    used = np.unique(T.ravel())
    vt = np.empty(len(V), dtype=np.int64)
    vt[T[:, 0]] = np.arange(nT)
    vt[T[:, 1]] = np.arange(nT)
    vt[T[:, 2]] = np.arange(nT)
    pts.append(V[used])
    owner.append(vt[used])
    # edges, once each, at the largest level of their triangles
    E = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    Et = np.concatenate([np.arange(nT)] * 3)
    Ek = np.concatenate([k] * 3)
    Es = np.sort(E, axis=1)
    uniq, inv = np.unique(Es, axis=0, return_inverse=True)
    inv = inv.ravel()
    ke = np.zeros(len(uniq), dtype=np.int64)
    np.maximum.at(ke, inv, Ek)
    et = np.empty(len(uniq), dtype=np.int64)
    et[inv] = Et
    for kv in np.unique(ke):
        sel = np.nonzero(ke == kv)[0]
        t = np.arange(1, kv) / kv  # (kv-1,)
        X, Y = V[uniq[sel, 0]], V[uniq[sel, 1]]
        P = X[:, None, :] + t[None, :, None] * (Y - X)[:, None, :]
        pts.append(P.reshape(-1, 3))
        owner.append(np.repeat(et[sel], len(t)))
    # centroids
    pts.append((A + B + C) / 3.0)
    owner.append(np.arange(nT))
    # strictly interior grid points (none for k = 2; the centroid for k = 3 is skipped)
    for kv in np.unique(k):
        if kv < 4:
            continue
        sel = np.nonzero(k == kv)[0]
        bary = np.array(
            [(i, j, kv - i - j) for i in range(1, kv) for j in range(1, kv - i) if kv - i - j >= 1],
            dtype=np.float64,
        ) / kv
        if 3 * (kv // 3) == kv:  # drop the centroid, already there
            bary = bary[~np.all(np.isclose(bary, 1.0 / 3.0), axis=1)]
        P = np.einsum("bi,tid->tbd", bary, np.stack([A[sel], B[sel], C[sel]], axis=1))
        pts.append(P.reshape(-1, 3))
        owner.append(np.repeat(sel, len(bary)))
    gap = float(np.max(L / k))
    return np.concatenate(pts), np.concatenate(owner), gap


# --------------------------------------------------------------------------- results


@dataclass
class Deviation:
    """Two-sided deviation between a mesh and the B-rep faces, in model units.

    ``*_worst_point`` is the sample point (on the mesh for mesh->B-rep, on the B-rep
    for B-rep->mesh) where the maximum occurs, ``*_worst_face`` the face it belongs to
    (mesh->B-rep: its nearest face).  ``per_face_max`` maps every face index to the
    largest deviation attributed to it in either direction.  ``measured_exactly`` /
    ``screened``: mesh sample points given an exact OCC query / only screened.

    Also: ``mesh_to_brep_max_exact`` (the mesh->B-rep maximum is an exact measurement,
    not a screened estimate); ``mesh_to_brep_bound`` (a rigorous upper bound over all
    mesh sample points, loose when points were screened); ``mesh_sampling_gap`` (the
    deviation anywhere on the mesh is at most ``mesh_to_brep_max`` plus this, by the
    1-Lipschitz property); ``n_mesh_points`` / ``n_brep_points``; ``screening_margin``
    (largest calibrated per-face margin, None when nothing was screened);
    ``oracle_inconsistencies`` (exact OCC distances found larger than the distance to a
    B-rep sample, i.e. wrong, and replaced by that rigorous bound: should be 0);
    ``occ_fallbacks`` (the face set's query statistics); ``fast_measured`` (mesh points
    whose value is the fast projection's upper bound only, see the module docstring);
    ``fast_below_exact`` (points measured both ways where the fast bound, a distance to
    an actual face point, was below OCC's exact answer: OCC missed a nearer foot);
    ``fast_excess_max`` (largest ``fast - exact`` over the points measured both ways:
    how loose the fast bound was; None when nothing was measured both ways);
    ``stopped_early`` (``measure(..., stop_above=s)`` stopped once one point's
    deviation above ``s`` was confirmed: both maxima, ``per_face_max`` and the counts
    then cover only what was measured, the maxima are LOWER bounds (0 for a direction
    not measured), the p99 values are NaN; :meth:`within` decides only below
    :meth:`max`); ``stop_above`` (the threshold asked, None without one)."""

    mesh_to_brep_max: float
    mesh_to_brep_p99: float
    mesh_to_brep_worst_point: np.ndarray
    mesh_to_brep_worst_face: int | None
    brep_to_mesh_max: float
    brep_to_mesh_p99: float
    brep_to_mesh_worst_point: np.ndarray
    brep_to_mesh_worst_face: int | None
    per_face_max: dict[int, float]
    measured_exactly: int
    screened: int
    mesh_to_brep_max_exact: bool = True
    mesh_to_brep_bound: float = math.nan
    mesh_sampling_gap: float = 0.0
    n_mesh_points: int = 0
    n_brep_points: int = 0
    screening_margin: float | None = None
    oracle_inconsistencies: int = 0
    occ_fallbacks: dict = field(default_factory=dict)
    fast_measured: int = 0
    fast_below_exact: int = 0
    fast_excess_max: float | None = None
    stopped_early: bool = False
    stop_above: float | None = None

    def max(self) -> float:
        """The larger of the two one-sided maxima (the sampled Hausdorff distance); a
        LOWER bound of it when ``stopped_early``."""
        return max(self.mesh_to_brep_max, self.brep_to_mesh_max)

    def within(self, tol: float) -> bool:
        """True when both one-sided maxima are at most ``tol``.  After an early stop
        (``stopped_early``: a deviation above ``stop_above`` was confirmed, the rest not
        measured) only ``tol`` below the confirmed value is decided (False); a larger
        ``tol`` raises :class:`InvalidInputError`."""
        tol = _check_positive(tol, "tol", allow_none=False)
        if self.stopped_early and tol >= self.max():
            raise InvalidInputError(
                f"the measurement stopped early at a deviation of {self.max():.6g} (a lower bound); "
                f"within({tol:.6g}) is undecided"
            )
        return self.max() <= tol

    def faces_over(self, tol: float) -> list[int]:
        """Face indices whose deviation (either direction) exceeds ``tol``, worst first."""
        tol = _check_positive(tol, "tol", allow_none=False)
        bad = [(v, f) for f, v in self.per_face_max.items() if v > tol]
        return [f for v, f in sorted(bad, reverse=True)]

    def to_dict(self) -> dict:
        """JSON-friendly dict (arrays as lists, face keys as strings)."""
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                v = [float(x) for x in v]
            elif k == "per_face_max":
                v = {str(f): float(x) for f, x in v.items()}
            elif isinstance(v, (np.floating, np.integer)):
                v = v.item()
            out[k] = v
        out["max"] = self.max()
        out["max_is_lower_bound"] = bool(self.stopped_early)
        return out


# --------------------------------------------------------------------------- measure


def as_face_set(faces):
    """A FaceSet-like object: ``faces`` itself when it has ``distance`` and ``sample``
    methods, else :class:`ratess.occ.distance.FaceSet` built from it (a shape, anything
    with ``.wrapped`` or ``.shape``, or a list of faces).  OCP is imported only here.

    The protocol :func:`measure` uses: ``n_faces``; ``distance(points (N, 3)) ->
    (dist (N,), face (N,))``; ``sample(spacing) -> (points (M, 3), face (M,), uv)``;
    ``triangulate(deflection)`` returning an object with ``vertices``, ``triangles``,
    ``triangle_face``, ``node_tolerance`` (only when screening); optionally ``stats``."""
    if hasattr(faces, "distance") and hasattr(faces, "sample"):
        return faces
    from .occ.distance import FaceSet

    obj = getattr(faces, "shape", faces)
    if isinstance(obj, (list, tuple)):
        return FaceSet(obj)
    return FaceSet.from_shape(obj)


def _reference_margins(fs, ref, n: int, batch: int) -> np.ndarray:
    """Per-face estimates (F,) of ``sup_{x in ref, face f} d(x, faces)``, measured: the
    largest exact distance to the faces of the edge and interior points of the level-4
    barycentric grid (:func:`mesh_sample_points`; chordal errors peak inside and on the
    edges of the triangles) of some of face ``f``'s reference triangles (half the
    longest-edged, half evenly spread; about ``n`` triangles in all, at least 4 a
    face), plus the node tolerance.  Faces without reference triangles get the largest
    margin of all."""
    T, TF = ref.triangles, ref.triangle_face
    F = int(fs.n_faces)
    V = ref.vertices
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    L = np.max(np.stack([np.linalg.norm(B - A, axis=1), np.linalg.norm(C - B, axis=1), np.linalg.norm(A - C, axis=1)]), axis=0)
    counts = np.bincount(TF, minlength=F)
    share = np.maximum(4, np.ceil(n * counts / max(1, len(T)))).astype(np.int64)
    picks = []
    for f in np.nonzero(counts)[0]:
        idx = np.nonzero(TF == f)[0]
        m = min(len(idx), int(share[f]))
        by_size = idx[np.argsort(-L[idx], kind="stable")[: (m + 1) // 2]]
        spread = idx[np.linspace(0, len(idx) - 1, m // 2 + 1).astype(np.int64)]
        picks.append(np.unique(np.concatenate([by_size, spread])))
    pick = np.concatenate(picks)
    # level-4 grid of each picked triangle, without its vertices (nodes are on the faces)
    bary = np.array([(i, j, 4 - i - j) for i in range(5) for j in range(5 - i)], dtype=np.float64) / 4
    bary = bary[np.max(bary, axis=1) < 1]
    pts = np.einsum("bw,twd->tbd", bary, np.stack([A[pick], B[pick], C[pick]], axis=1)).reshape(-1, 3)
    owner = np.repeat(TF[pick], len(bary))
    worst = np.zeros(F)
    for s in range(0, len(pts), batch):
        d, _ = fs.distance(pts[s : s + batch])
        np.maximum.at(worst, owner[s : s + batch], d)
    out = worst + float(ref.node_tolerance)
    missing = counts == 0
    if missing.any():
        out[missing] = out[~missing].max() if (~missing).any() else np.inf
    return out


def _screen(fs, Pm, S, sface, deflection, calibration, batch):
    """Screened values of mesh points ``Pm`` (M, 3) (module docstring).

    Returns ``(value (M,), face (M,), U (M,), margin)``: ``value = min(E + margin_f, U)``
    with ``E`` the distance to an OCC reference mesh, ``margin_f`` its calibrated
    per-face margin and ``U`` the rigorous bound (distance to the nearest point known
    to lie on the faces: a B-rep sample ``S`` or a reference node, plus the node
    tolerance); ``face`` the face of the reference triangle or cloud point used;
    ``margin`` the largest per-face margin."""
    ref = fs.triangulate(deflection)
    cloud = S
    cloud_face = sface
    tol_nodes = 0.0
    if len(ref.triangles):
        cloud = np.concatenate([S, ref.vertices])
        tol_nodes = float(ref.node_tolerance)
    dU, iU = cKDTree(cloud).query(Pm)
    U = dU + tol_nodes
    if not len(ref.triangles):
        return U.copy(), cloud_face[iU], U, None
    vface = np.zeros(len(ref.vertices), dtype=np.int64)
    vface[ref.triangles.ravel()] = np.repeat(ref.triangle_face, 3)
    cloud_face = np.concatenate([sface, vface])
    E, rtri, _ = TriangleIndex(ref.vertices, ref.triangles).query(Pm)
    margins = _reference_margins(fs, ref, calibration, batch)
    eface = ref.triangle_face[rtri]
    est = E + margins[eface]
    use_u = U < est
    value = np.where(use_u, U, est)
    face = np.where(use_u, cloud_face[iU], eface)
    return value, face, U, float(margins.max())


def measure(
    faces,
    vertices,
    triangles,
    *,
    tol: float | None = None,
    spacing: float | None = None,
    max_brep_samples: int = 200_000,
    exact_budget: int = 500_000,
    top_k: int = 1000,
    max_subdiv: int = 4,
    reference_deflection: float | None = None,
    calibration: int = 2000,
    probe_count: int = 20_000,
    batch: int = 4096,
    face_ids=None,
    fast: bool = True,
    exact_all: int = 20_000,
    stop_above: float | None = None,
) -> Deviation:
    """Measure the two-sided deviation of a mesh from B-rep faces (see the module
    docstring for the method).

    ``faces``: a FaceSet-like object, an OCC shape, or a list of faces.
    ``vertices`` (V, 3), ``triangles`` (F, 3): the mesh, in the faces' coordinates.
    ``tol``: the tolerance the mesh claims (sizes the mesh sampling and the exact-query
    threshold ``tol/2``); ``spacing``: target spacing of the B-rep samples (default:
    half the median mesh edge, coarsened so at most about ``max_brep_samples`` samples
    are taken, and refined to at least about 20000); ``exact_budget``: most exact OCC
    queries for mesh points; ``reference_deflection``: deflection of the screening
    reference mesh (default: half the largest deviation found on ``probe_count`` evenly
    spread mesh points measured exactly first, clipped to ``[scale/100, scale/4]``); ``face_ids``: the label (say the B-rep model's face index) of each
    face of the face set, used for ``per_face_max`` and the worst faces (default: the
    face set's own 0-based order); ``fast``: use the face set's ``fast_distance``
    (when it has one) as described in the module docstring; ``exact_all``: with the
    fast path, meshes with at most this many sample points get an exact query for every
    point too (the smaller of the two values is kept); ``stop_above``: stop as soon as
    one point's deviation above it is confirmed (see "Early stop" in the module
    docstring; the result then has ``stopped_early`` set)."""
    V, T = _check_mesh(vertices, triangles)
    tol = _check_positive(tol, "tol")
    spacing = _check_positive(spacing, "spacing")
    reference_deflection = _check_positive(reference_deflection, "reference_deflection")
    max_brep_samples = _check_count(max_brep_samples, "max_brep_samples", 1)
    exact_budget = _check_count(exact_budget, "exact_budget", 1)
    top_k = _check_count(top_k, "top_k", 0)
    max_subdiv = _check_count(max_subdiv, "max_subdiv", 2)
    batch = _check_count(batch, "batch", 1)
    calibration = _check_count(calibration, "calibration", 1)
    probe_count = _check_count(probe_count, "probe_count", 1)
    exact_all = _check_count(exact_all, "exact_all", 0)
    stop_above = _check_positive(stop_above, "stop_above")
    fs = as_face_set(faces)
    n_faces = int(fs.n_faces)
    if face_ids is None:
        labels = np.arange(n_faces)
    else:
        try:
            labels = np.asarray(face_ids)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError("face_ids must be a sequence of integers") from exc
        if labels.shape != (n_faces,) or labels.dtype.kind not in "iu" or len(np.unique(labels)) != n_faces:
            raise InvalidInputError(f"face_ids must be {n_faces} distinct integers, one per face")

    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    scale = tol if tol is not None else (1e-3 * diag if diag > 0 else 1.0)

    # ---- B-rep samples (also the screening cloud)
    if spacing is None:
        A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        edges = np.concatenate([np.linalg.norm(B - A, axis=1), np.linalg.norm(C - B, axis=1)])
        area = float(np.sum(np.linalg.norm(np.cross(B - A, C - A), axis=1)) / 2)
        med = float(np.median(edges))
        if area > 0:
            spacing = min(0.5 * med, math.sqrt(area / 20_000))
            spacing = max(spacing, math.sqrt(area / max_brep_samples))
        else:
            spacing = scale
    S, sface, _ = fs.sample(spacing)
    S = np.asarray(S, dtype=np.float64).reshape(-1, 3)
    sface = np.asarray(sface, dtype=np.int64).reshape(-1)
    if not len(S):
        raise InvalidInputError("the faces yielded no sample points")

    # ---- mesh -> B-rep
    Pm, owner, gap = mesh_sample_points(V, T, scale, max_subdiv)
    M = len(Pm)
    use_fast = bool(fast) and hasattr(fs, "fast_distance")
    slack = 1e-6 * max(diag, 1e-300)
    eta = 1e-3 * scale  # the fast path's interpolation accuracy asked, and its loop's slack
    b2m = None
    if stop_above is not None:
        b2m = TriangleIndex(V, T).query(S)
        early = _early_stop(fs, Pm, owner, S, sface, b2m, stop_above, use_fast, eta, slack, labels,
                            spacing_gap=gap)
        if early is not None:
            return early
    value = np.empty(M)
    mface = np.zeros(M, dtype=np.int64)
    exact = np.zeros(M, dtype=bool)
    margin = None
    bound = None
    n_fast_below, fast_excess = 0, None
    if use_fast:
        # fast upper bounds for every point, then exact queries in decreasing bound
        # until the next bound is at most the exact maximum (module docstring)
        Fv, Ff = fs.fast_distance(Pm, eps=eta)
        value[:], mface[:] = Fv, Ff
        if M <= min(exact_all, exact_budget):
            sel_all = np.arange(M)
        else:
            sel_all = None
        order = np.argsort(-Fv, kind="stable") if sel_all is None else sel_all
        best = -math.inf
        done = 0
        chunk = batch if sel_all is not None else max(1, min(batch, top_k))
        excess = []
        while done < len(order) and done < exact_budget:
            if sel_all is None and done >= top_k and Fv[order[done]] <= best + eta:
                break
            sel = order[done : min(done + chunk, len(order), exact_budget)]
            chunk = min(batch, 2 * chunk)  # top_k first, then growing batches
            d, f = fs.distance(Pm[sel])
            lower = d < Fv[sel]
            value[sel] = np.where(lower, d, Fv[sel])
            mface[sel] = np.where(lower, f, Ff[sel])
            exact[sel] = True
            n_fast_below += int(np.sum(Fv[sel] < d - slack))
            excess.append(float(np.max(Fv[sel] - d)))
            best = max(best, float(value[sel].max()))
            done += len(sel)
            if stop_above is not None and best > stop_above:
                early = _stop_if_confirmed(Pm, exact, value, mface, S, sface, b2m, stop_above, slack, labels, gap, fs)
                if early is not None:
                    return early
        fast_excess = max(excess) if excess else None
        bound = float(value.max())
        best_exact = best
    elif M <= exact_budget:
        step = M if stop_above is None else batch
        for s0 in range(0, M, step):
            sel = np.arange(s0, min(M, s0 + step))
            value[sel], mface[sel] = fs.distance(Pm[sel])
            exact[sel] = True
            if stop_above is not None and float(value[sel].max()) > stop_above:
                early = _stop_if_confirmed(Pm, exact, value, mface, S, sface, b2m, stop_above, slack, labels, gap, fs)
                if early is not None:
                    return early
    else:
        # probe: an evenly spread subset measured exactly sizes the reference mesh
        probe = np.unique(np.linspace(0, M - 1, min(M, max(1, min(probe_count, exact_budget // 4)))).astype(np.int64))
        dp, fp = fs.distance(Pm[probe])
        m0 = float(dp.max())
        if reference_deflection is None:
            reference_deflection = min(max(0.5 * m0, scale / 100.0), scale / 4.0)
        value[:], mface[:], U, margin = _screen(fs, Pm, S, sface, reference_deflection, calibration, batch)
        value[probe], mface[probe], exact[probe] = dp, fp, True
        best = m0
        budget = exact_budget - len(probe)
        todo = np.nonzero(~exact)[0]
        order = todo[np.argsort(-value[todo], kind="stable")]
        done = 0
        while done < len(order) and done < budget:
            nxt = value[order[done]]
            thr = best if tol is None else min(0.5 * tol, best)
            if done >= top_k and nxt <= thr:
                break
            sel = order[done : min(done + batch, len(order), budget)]
            d, f = fs.distance(Pm[sel])
            value[sel], mface[sel], exact[sel] = d, f, True
            best = max(best, float(d.max()))
            done += len(sel)
            if stop_above is not None and best > stop_above:
                early = _stop_if_confirmed(Pm, exact, value, mface, S, sface, b2m, stop_above, slack, labels, gap, fs)
                if early is not None:
                    return early
        bound = float(np.max(np.where(exact, value, U)))
    # self-check of the oracle: a B-rep sample is a point of the faces, so no exact
    # distance may exceed the distance to the nearest sample (beyond a relative slack
    # for the samples' own position error); an exact query that does was wrong (a
    # missed extremum): it is replaced by the sample distance, and counted
    dS_near, iS_near = cKDTree(S).query(Pm)
    # (the fast bounds are checked the same way: a looser one is replaced, not counted)
    checked = exact | use_fast
    wrong = checked & (value > dS_near + slack)
    n_wrong = int((wrong & exact).sum())
    if wrong.any():
        value[wrong] = dS_near[wrong] + slack
        mface[wrong] = sface[iS_near[wrong]]
        if use_fast:
            bound = float(value.max())
        elif bound is not None:
            bound = float(np.max(np.where(exact, value, U)))
    i = int(np.argmax(value))
    m_max, m_p99 = float(value[i]), float(np.quantile(value, 0.99))
    m_point, m_face, m_exact = Pm[i].copy(), int(labels[mface[i]]), bool(exact[i])
    if use_fast:
        m_exact = m_exact or m_max <= best_exact + eta
    if bound is None:
        bound = m_max

    # ---- B-rep -> mesh
    dS, _, _ = TriangleIndex(V, T).query(S) if b2m is None else b2m
    j = int(np.argmax(dS))
    b_max, b_p99 = float(dS[j]), float(np.quantile(dS, 0.99))

    per = np.zeros(n_faces)
    np.maximum.at(per, sface, dS)
    np.maximum.at(per, mface, value)
    return Deviation(
        mesh_to_brep_max=m_max,
        mesh_to_brep_p99=m_p99,
        mesh_to_brep_worst_point=m_point,
        mesh_to_brep_worst_face=m_face,
        brep_to_mesh_max=b_max,
        brep_to_mesh_p99=b_p99,
        brep_to_mesh_worst_point=S[j].copy(),
        brep_to_mesh_worst_face=int(labels[sface[j]]),
        per_face_max={int(labels[f]): float(per[f]) for f in range(n_faces)},
        measured_exactly=int(exact.sum()),
        screened=0 if use_fast else int(M - exact.sum()),
        mesh_to_brep_max_exact=m_exact,
        mesh_to_brep_bound=bound,
        mesh_sampling_gap=gap,
        n_mesh_points=M,
        n_brep_points=len(S),
        screening_margin=margin,
        oracle_inconsistencies=n_wrong,
        occ_fallbacks=dict(getattr(fs, "stats", {})),
        fast_measured=int(M - exact.sum()) if use_fast else 0,
        fast_below_exact=n_fast_below,
        fast_excess_max=fast_excess,
        stop_above=stop_above,
    )


# --------------------------------------------------------------------------- early stop


def _early_stop(fs, Pm, owner, S, sface, b2m, stop_above, use_fast, eta, slack, labels, *, spacing_gap,
                probe_triangles: int = 256, probe_exact: int = 64):
    """The probe of an early stop (module docstring, "Early stop"): a Deviation with
    ``stopped_early`` when the B-rep -> mesh maximum, or one of the probed mesh points,
    is confirmed above ``stop_above``; else None.

    ``Pm`` (M, 3) mesh sample points, ``owner`` (M,) their triangles, ``S`` (K, 3) /
    ``sface`` (K,) the B-rep samples, ``b2m`` the :meth:`TriangleIndex.query` of ``S``
    (``dist (K,), triangle (K,), closest (K, 3)``)."""
    dS, tri, _ = b2m
    exact = np.zeros(len(Pm), dtype=bool)
    value = np.zeros(len(Pm))
    mface = np.zeros(len(Pm), dtype=np.int64)
    if float(dS.max()) > stop_above:  # exact distances from points of the faces
        return _stopped_deviation(Pm, exact, value, mface, S, sface, b2m, stop_above, labels, spacing_gap, fs)
    # the mesh triangles nearest to the B-rep samples farthest from the mesh: where the
    # mesh strays, its farthest points are usually there
    top = np.argsort(-dS, kind="stable")[:probe_triangles]
    cand = np.nonzero(np.isin(owner, np.unique(tri[top])))[0]
    if not len(cand):
        return None
    if use_fast:
        F, Ff = fs.fast_distance(Pm[cand], eps=eta)
    else:  # distance to the nearest B-rep sample: an upper bound too
        F, iF = cKDTree(S).query(Pm[cand])
        Ff = sface[iF]
    order = np.argsort(-F, kind="stable")
    order = order[F[order] > stop_above][:probe_exact]
    if not len(order):
        return None
    sel = cand[order]
    d, f = fs.distance(Pm[sel])
    lower = d < F[order]
    value[sel] = np.where(lower, d, F[order])
    mface[sel] = np.where(lower, f, Ff[order])
    exact[sel] = True
    return _stop_if_confirmed(Pm, exact, value, mface, S, sface, b2m, stop_above, slack, labels, spacing_gap, fs)


def _stop_if_confirmed(Pm, exact, value, mface, S, sface, b2m, stop_above, slack, labels, gap, fs):
    """A Deviation with ``stopped_early`` when an exactly measured point (``exact``
    (M,) bool) keeps a value above ``stop_above`` after the oracle's self-check (its
    value is at most its distance to the nearest B-rep sample plus ``slack``, as in
    :func:`measure`); else None."""
    idx = np.nonzero(exact)[0]
    dn, inn = cKDTree(S).query(Pm[idx])
    v = value[idx]
    wrong = v > dn + slack
    v = np.where(wrong, dn + slack, v)
    if not len(v) or float(v.max()) <= stop_above:
        return None
    value = value.copy()
    mface = mface.copy()
    value[idx] = v
    mface[idx[wrong]] = sface[inn[wrong]]
    return _stopped_deviation(Pm, exact, value, mface, S, sface, b2m, stop_above, labels, gap, fs,
                              n_wrong=int(wrong.sum()))


def _stopped_deviation(Pm, exact, value, mface, S, sface, b2m, stop_above, labels, gap, fs, n_wrong: int = 0):
    """The Deviation of an early stop: mesh -> B-rep over the exactly measured points
    only (``exact`` (M,) bool, their self-checked ``value`` and ``mface``), B-rep -> mesh
    from ``b2m`` (``dist (K,), ...``, exact over every B-rep sample)."""
    dS = b2m[0]
    n_faces = len(labels)
    idx = np.nonzero(exact)[0]
    nan3 = np.full(3, np.nan)
    if len(idx):
        i = idx[int(np.argmax(value[idx]))]
        m_max, m_point, m_face = float(value[i]), Pm[i].copy(), int(labels[mface[i]])
    else:
        m_max, m_point, m_face = 0.0, nan3, None
    j = int(np.argmax(dS))
    per = np.zeros(n_faces)
    np.maximum.at(per, sface, dS)
    np.maximum.at(per, mface[idx], value[idx])
    return Deviation(
        mesh_to_brep_max=m_max,
        mesh_to_brep_p99=math.nan,
        mesh_to_brep_worst_point=m_point,
        mesh_to_brep_worst_face=m_face,
        brep_to_mesh_max=float(dS[j]),
        brep_to_mesh_p99=math.nan,
        brep_to_mesh_worst_point=S[j].copy(),
        brep_to_mesh_worst_face=int(labels[sface[j]]),
        per_face_max={int(labels[f]): float(per[f]) for f in range(n_faces)},
        measured_exactly=int(len(idx)),
        screened=0,
        mesh_to_brep_max_exact=bool(len(idx)),
        mesh_to_brep_bound=math.nan,
        mesh_sampling_gap=gap,
        n_mesh_points=len(Pm),
        n_brep_points=len(S),
        oracle_inconsistencies=n_wrong,
        occ_fallbacks=dict(getattr(fs, "stats", {})),
        stopped_early=True,
        stop_above=stop_above,
    )
