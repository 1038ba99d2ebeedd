"""Repairs of boundary data that the model's tolerances make inconsistent (pure numpy).

Three situations the mesher meets on real STEP files, and what is done about each
(``docs/guarantee.md`` section 7 gives why the certified bound still holds):

* **pcurves that disagree with their 3D edge** (within the edge tolerance) so much that
  the boundary polyline of a face crosses itself in (u, v) while the 3D edges do not:
  :func:`project_to_surface` re-derives the (u, v) of boundary samples by a Gauss-Newton
  projection of the shared 3D edge point onto the surface, starting from the pcurve's
  (u, v);
* **a real self-crossing** that remains (a pcurve hooking around a corner, two nearly
  coincident pcurves that cross twice): :func:`untangle_loops` cuts the lobe off or
  unfolds the lens, whichever moves the samples least;
* **a zero-area fold** left where a pcurve oscillates in (u, v) while its 3D edge is
  straight (a cone generator at the apex): :func:`remove_edge_folds` removes closed,
  balanced sets of triangles whose vertices are all samples of one edge.

In the first two cases the repaired (u, v) of a sample is not the pcurve's any more; the
vertex mismatch ``|C_e(t_k) - S(uv_k)|`` is re-measured at every sample and the sliver
term accounts for the displacement (:func:`ratess.edges.chord_bulge` with ``ends``).
Vertices are never merged: every sample keeps its shared vertex id.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .domain import crossing_segments

__all__ = ["project_to_surface", "untangle_loops", "remove_edge_folds"]


def project_to_surface(
    uv0: np.ndarray,
    target: np.ndarray,
    derivs: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
    *,
    fixed: np.ndarray | None = None,
    iterations: int = 12,
) -> np.ndarray:
    """Gauss-Newton projection of 3D points onto a surface, from starting parameters.

    ``uv0 (N, 2)`` start parameters, ``target (N, 3)`` the points, ``derivs(uv (M, 2))``
    returns ``(S, S_u, S_v)`` each ``(M, 3)``.  ``fixed (N, 2)`` bool: coordinates that
    must not move (a sample on a knot line stays on it; both fixed: the point stays).  A
    step is taken only where it lowers the distance (otherwise it is halved, up to four
    times), so the result is never farther from its target than ``uv0``.  Returns
    ``uv (N, 2)``.
    """
    uv = np.array(uv0, dtype=np.float64, copy=True)
    fix = np.zeros(uv.shape, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    if len(uv) == 0:
        return uv
    S, Su, Sv = derivs(uv)
    r = target - S
    dist = np.sqrt((r * r).sum(axis=1))
    active = np.ones(len(uv), dtype=bool)
    for _ in range(iterations):
        idx = np.nonzero(active)[0]
        if len(idx) == 0:
            break
        a, b = Su[idx], Sv[idx]
        g11 = (a * a).sum(1)
        g12 = (a * b).sum(1)
        g22 = (b * b).sum(1)
        r1 = (a * r[idx]).sum(1)
        r2 = (b * r[idx]).sum(1)
        det = g11 * g22 - g12 * g12
        # a tiny Levenberg term keeps a (near-)degenerate Jacobian (a pole) solvable
        lam = 1e-12 * (g11 + g22) + 1e-300
        det_l = (g11 + lam) * (g22 + lam) - g12 * g12
        ok = np.isfinite(det) & (det_l > 0)
        du = np.where(ok, ((g22 + lam) * r1 - g12 * r2) / np.where(ok, det_l, 1.0), 0.0)
        dv = np.where(ok, ((g11 + lam) * r2 - g12 * r1) / np.where(ok, det_l, 1.0), 0.0)
        fu, fv = fix[idx, 0], fix[idx, 1]
        # one coordinate fixed: the one-dimensional Newton step in the other
        du = np.where(fv & ~fu, r1 / (g11 + lam), du)
        dv = np.where(fu & ~fv, r2 / (g22 + lam), dv)
        du = np.where(fu, 0.0, du)
        dv = np.where(fv, 0.0, dv)
        step = np.stack([du, dv], axis=1)
        improved = np.zeros(len(idx), dtype=bool)
        for _half in range(5):
            trial = uv[idx] + step
            S2, Su2, Sv2 = derivs(trial)
            r2v = target[idx] - S2
            d2 = np.sqrt((r2v * r2v).sum(1))
            better = (d2 < dist[idx]) & ~improved & np.isfinite(d2)
            if better.any():
                j = idx[better]
                uv[j] = trial[better]
                S[j], Su[j], Sv[j] = S2[better], Su2[better], Sv2[better]
                r[j] = r2v[better]
                dist[j] = d2[better]
                improved |= better
            if improved.all():
                break
            step = 0.5 * step
        # converged (no improvement or a negligible step) points stop
        tiny = np.abs(step).max(axis=1) <= 1e-15 * (1.0 + np.abs(uv[idx]).max(axis=1))
        active[idx[~improved | tiny]] = False
    return uv


def _segment_intersection(p1, p2, q1, q2) -> np.ndarray | None:
    """The point where segments ``[p1, p2]`` and ``[q1, q2]`` (each ``(2,)``) cross, or
    None when they are parallel."""
    r = p2 - p1
    s = q2 - q1
    den = r[0] * s[1] - r[1] * s[0]
    if den == 0.0:
        return None
    qp = q1 - p1
    t = (qp[0] * s[1] - qp[1] * s[0]) / den
    return p1 + min(max(t, 0.0), 1.0) * r


def _onto_chord(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points ``pts (n, 2)`` placed on the chord from ``a`` to ``b``, in their order and
    distinct: near their own feet on it (nondecreasing), blended with an even spacing so
    that the parameters strictly increase inside (0, 1)."""
    n = len(pts)
    d = b - a
    L2 = float(d @ d)
    even = np.arange(1, n + 1) / (n + 1)
    if L2 == 0.0:
        return np.repeat(a[None, :], n, axis=0)
    foot = np.maximum.accumulate(np.clip(((pts - a) @ d) / L2, 0.0, 1.0))
    s = 0.9 * foot + 0.1 * even
    return a + s[:, None] * d[None, :]


def untangle_loops(
    uv: np.ndarray, loop_starts: np.ndarray, *, max_cuts: int = 64
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Remove self-crossings of closed polylines by the smallest local moves.

    ``uv (B, 2)`` the boundary points, loop by loop; ``loop_starts (L+1,)`` the index of
    each loop's first point and ``B`` at the end (the segments of loop ``l`` join its
    points cyclically).  While two segments of one loop cross, the candidate repairs are

    * **cutting a lobe off**: two crossing segments ``i < j`` split the loop into the
      points after ``i`` up to ``j`` and the rest; one side has its points placed, in
      loop order and distinct, near their feet on the chord from the last point before
      it to the first point after it (a pcurve hooking around a corner);
    * **unfolding a lens**: two crossings ``X1`` (segments ``i1``, ``j1``) and ``X2``
      (``i2``, ``j2``) with ``i1 <= i2 < j2 <= j1`` bound a lens where two chains of the
      loop (points ``i1+1 .. i2`` and ``j2+1 .. j1``) run on each other's wrong side (two
      nearly coincident pcurves that cross twice); those points are mirrored across the
      line ``X1 X2``, which puts each chain back on its own side.

    and the one that moves points least is made; the loop is then checked again.
    Crossings between different loops are left alone.

    Returns ``(uv (B, 2)`` repaired, ``moved (B,)`` bool, ``clean`` whether no crossing
    is left``)``.
    """
    uv = np.array(uv, dtype=np.float64, copy=True)
    B = len(uv)
    moved = np.zeros(B, dtype=bool)
    starts = np.asarray(loop_starts, dtype=np.int64)
    segs = []
    for l in range(len(starts) - 1):
        s0, s1 = int(starts[l]), int(starts[l + 1])
        i = np.arange(s0, s1)
        segs.append(np.stack([i, np.where(i + 1 < s1, i + 1, s0)], axis=1))
    segs = np.concatenate(segs) if segs else np.zeros((0, 2), dtype=np.int64)
    loop_of = np.searchsorted(starts, np.arange(B), side="right") - 1
    for _ in range(max_cuts):
        cr = crossing_segments(uv, segs)
        if len(cr) == 0:
            return uv, moved, True
        same = loop_of[segs[cr[:, 0], 0]] == loop_of[segs[cr[:, 1], 0]]
        cr = cr[same]
        if len(cr) == 0:
            return uv, moved, False
        best = None  # (displacement, indices, new positions)
        for l in np.unique(loop_of[segs[cr[:, 0], 0]]):
            s0, nq = int(starts[l]), int(starts[l + 1] - starts[l])
            mine = cr[loop_of[segs[cr[:, 0], 0]] == l]
            lo = np.minimum(mine[:, 0], mine[:, 1]) - s0
            hi = np.maximum(mine[:, 0], mine[:, 1]) - s0
            for a, b in zip(lo, hi):
                for first, count in ((a + 1, b - a), (b + 1, nq - (b - a))):
                    if count < 1 or count >= nq - 2:
                        continue
                    idx = s0 + (first + np.arange(count)) % nq
                    before = uv[s0 + (first - 1) % nq]
                    after = uv[s0 + (first + count) % nq]
                    new = _onto_chord(uv[idx], before, after)
                    d = float(np.sqrt(((new - uv[idx]) ** 2).sum(axis=1)).max())
                    if best is None or d < best[0]:
                        best = (d, idx, new)
            # lenses: nested pairs of crossings
            for p in range(len(lo)):
                for q in range(len(lo)):
                    a1, b1, a2, b2 = lo[p], hi[p], lo[q], hi[q]
                    if p == q or not (a1 <= a2 < b2 <= b1) or (a1, b1) == (a2, b2):
                        continue
                    x1 = _segment_intersection(uv[s0 + a1], uv[s0 + (a1 + 1) % nq], uv[s0 + b1], uv[s0 + (b1 + 1) % nq])
                    x2 = _segment_intersection(uv[s0 + a2], uv[s0 + (a2 + 1) % nq], uv[s0 + b2], uv[s0 + (b2 + 1) % nq])
                    if x1 is None or x2 is None:
                        continue
                    axis = x2 - x1
                    L = float(np.hypot(*axis))
                    if L == 0.0:
                        continue
                    axis = axis / L
                    idx = s0 + np.concatenate([np.arange(a1 + 1, a2 + 1), np.arange(b2 + 1, b1 + 1)]) % nq
                    if len(idx) == 0:
                        continue
                    rel = uv[idx] - x1
                    along = rel @ axis
                    new = x1 + 2.0 * along[:, None] * axis[None, :] - rel
                    d = float(np.sqrt(((new - uv[idx]) ** 2).sum(axis=1)).max())
                    if best is None or d < best[0]:
                        best = (d, idx, new)
        if best is None:
            return uv, moved, False
        _, idx, new = best
        uv[idx] = new
        moved[idx] = True
    return uv, moved, len(crossing_segments(uv, segs)) == 0


def remove_edge_folds(
    T: np.ndarray,
    TF: np.ndarray,
    points: np.ndarray,
    sample_of: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, dict[int, float], int]:
    """Remove closed zero-volume folds along edges that make the mesh non-manifold.

    ``T (F, 3)`` triangles by global vertex id, ``TF (F,)`` their faces, ``points (V, 3)``,
    ``sample_of(ids (N,)) -> (edge (N, E), k (N, E))``: for each vertex, up to ``E`` edges
    it is a sample of and its sample index on each (edge ``-1`` pads; a B-rep vertex is a
    sample of every edge it bounds, an edge-interior sample of its edge only, a face point
    of none).

    Only undirected edges used more than twice are looked at.  The triangles all of whose
    vertices are samples of one B-rep edge ``e`` (its "ears", from any face) are grouped
    into sets connected through shared vertices; a set that touches a non-manifold edge is
    removed when (1) it is balanced (every directed edge in it has its reverse in it, as
    often), so that what remains keeps every edge count even and every direction paired,
    and (2) the chord ``sigma`` between its extreme samples (smallest and largest ``k``)
    is still used by a remaining triangle.  Every removed triangle lies in the convex hull
    of the samples, hence within ``r`` = their largest distance to ``sigma`` (measured)
    of the remaining mesh.  Returns ``(T, TF, extra, removed)``: the kept triangles and
    faces, ``extra[f]`` the largest ``r`` over the sets removed from face ``f`` (to be
    added to its bound), and the number of triangles removed.
    """
    nV = len(points)
    if len(T) == 0:
        return T, TF, {}, 0
    a = T.ravel()
    b = T[:, [1, 2, 0]].ravel()
    und = np.minimum(a, b) * nV + np.maximum(a, b)
    uk, inv, cnt = np.unique(und, return_inverse=True, return_counts=True)
    bad_edge = cnt[inv.ravel()].reshape(-1, 3) > 2
    cand = np.nonzero(bad_edge.any(axis=1))[0]
    if len(cand) == 0:
        return T, TF, {}, 0
    # ears: all three vertices samples of one common edge
    ears: dict[int, set[int]] = {}
    E_all, K_all = sample_of(T.ravel())
    E_all = E_all.reshape(len(T), 3, -1)
    K_all = K_all.reshape(len(T), 3, -1)

    def common_edges(t: int) -> set[int]:
        sets = [set(int(x) for x in E_all[t, i] if x >= 0) for i in range(3)]
        return sets[0] & sets[1] & sets[2]

    for t in cand:
        for e in common_edges(int(t)):
            ears.setdefault(e, set())
    if not ears:
        return T, TF, {}, 0
    # every ear of those edges (not only the ones on bad edges)
    tri_all = np.arange(len(T))
    near = np.isin(E_all, np.array(sorted(ears))).any(axis=2).all(axis=1)
    for t in tri_all[near]:
        for e in common_edges(int(t)):
            if e in ears:
                ears[e].add(int(t))
    drop = np.zeros(len(T), dtype=bool)
    extra: dict[int, float] = {}
    for e, tris in ears.items():
        tris = np.array(sorted(tris), dtype=np.int64)
        # connected sets through shared vertices (union-find on triangles)
        parent = np.arange(len(tris))

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        first_of: dict[int, int] = {}
        for i, t in enumerate(tris):
            for v in T[t]:
                v = int(v)
                if v in first_of:
                    ra, rb = find(i), find(first_of[v])
                    if ra != rb:
                        parent[ra] = rb
                else:
                    first_of[v] = i
        roots = np.array([find(i) for i in range(len(tris))])
        for r0 in np.unique(roots):
            group = tris[roots == r0]
            if not bad_edge[group].any() or drop[group].any():
                continue
            G = T[group]
            ga = G.ravel()
            gb = G[:, [1, 2, 0]].ravel()
            fwd = np.unique(ga * nV + gb, return_counts=True)
            rev = np.unique(gb * nV + ga, return_counts=True)
            if not (np.array_equal(fwd[0], rev[0]) and np.array_equal(fwd[1], rev[1])):
                continue  # not balanced: removing it would open the mesh
            verts = np.unique(G.ravel())
            Ev, Kv = sample_of(verts)
            kv = np.array([Kv[i][list(Ev[i]).index(e)] for i in range(len(verts))])
            va = int(verts[np.argmin(kv)])
            vc = int(verts[np.argmax(kv)])
            # sigma must survive in the remaining mesh
            keep_mask = ~drop
            keep_mask[group] = False
            rest = T[keep_mask]
            has = ((rest == va).any(axis=1) & (rest == vc).any(axis=1)).any()
            if not has:
                continue
            P, Q = points[va], points[vc]
            d = Q - P
            L2 = float(d @ d)
            X = points[verts]
            s = np.clip(((X - P) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(X))
            r = float(np.sqrt(((X - P - s[:, None] * d) ** 2).sum(axis=1)).max())
            drop[group] = True
            for f in np.unique(TF[group]):
                extra[int(f)] = max(extra.get(int(f), 0.0), r)
    return T[~drop], TF[~drop], extra, int(drop.sum())
