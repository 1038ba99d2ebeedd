# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled fast path of ratess.domain.triangulate (session 10): the bookkeeping around
pythoncdt, in two C passes, :func:`before_cdt` and :func:`after_cdt`.

``ratess.domain._triangulate_numpy`` is the reference: the same inputs give the same
arrays (integers and copied coordinates only: nothing here rounds) and the same errors
with the same messages.  What differs is how the triangles are labelled inside or
outside: the reference 2-colours a doubled graph built by sorting half-edges; here one
depth-first walk over pythoncdt's own neighbour table colours the triangles, flipping
across an edge that lies on an odd number of boundary segments.  Both give the one
colouring there is (the walk reaches every triangle of a triangulation) and fail on the
same inconsistency (an odd cycle).  Exact duplicate points only (``merge_tol == 0``);
inputs are validated by the caller.

Later loops here, each with its numpy reference: the even-odd pair loop of
``inside_domain``, the boundary crossings, the certificate's cell lookups, and (session
30) the boundary polylines' index columns (:func:`boundary_columns`) and the grid points'
inside and gap tests (:func:`grid_keep`).
"""
from libc.math cimport sqrt, hypot

import numpy as np

from ratess.errors import ConversionError

cdef unsigned int _NO_NEIGHBOUR = 4294967295u  # pythoncdt's "no neighbour" (uint32 max)


def _fmt(double x, double y):
    return f"({x:.17g}, {y:.17g})"


def before_cdt(double[:, ::1] pts, long[:, ::1] segs, Py_ssize_t bc, const unsigned char[::1] is_bnd,
               long[::1] order):
    """The representatives, the distinct constraint pairs and the checks before pythoncdt.

    ``order (P,)``: ``np.lexsort((arange, y, x))`` of ``pts`` (equal points adjacent,
    smallest index first).  Returns ``(rep, uniq, to_cdt, pair_lo, pair_hi, pair_flip,
    pair_bnd, pair_origin, cdt_edges)`` as ``domain._triangulate_numpy`` computes them."""
    cdef Py_ssize_t n = pts.shape[0], S = segs.shape[0], i, j, k, a, b, first, cnt
    rep_a = np.empty(n, dtype=np.int64)
    cdef long[::1] rep = rep_a
    # exact duplicates: runs of equal points in lexsort order share their first index
    first = order[0]
    for k in range(n):
        i = order[k]
        if k > 0:
            j = order[k - 1]
            if pts[i, 0] != pts[j, 0] or pts[i, 1] != pts[j, 1]:
                first = i
        rep[i] = first
    # distinct pairs (lo < hi) of the segments with two distinct representatives
    key_a = np.empty(S, dtype=np.int64)
    seg_a = np.empty(S, dtype=np.int64)
    cdef long[::1] key = key_a, sid = seg_a
    cdef Py_ssize_t K = 0
    for k in range(S):
        a = rep[segs[k, 0]]
        b = rep[segs[k, 1]]
        if a == b:
            continue
        if a > b:
            a, b = b, a
        key[K] = a * n + b
        sid[K] = k
        K += 1
    korder_a = np.argsort(key_a[:K], kind="stable")
    cdef long[::1] korder = korder_a
    lo_a = np.empty(K, dtype=np.int64)
    hi_a = np.empty(K, dtype=np.int64)
    mult_a = np.zeros(K, dtype=np.int64)
    orig_a = np.empty(K, dtype=np.int64)
    cdef long[::1] plo = lo_a, phi = hi_a, mult = mult_a, porig = orig_a
    cdef Py_ssize_t Q = 0
    cdef long last = -1, kk
    for k in range(K):
        j = korder[k]
        kk = key[j]
        if Q == 0 or kk != last:
            plo[Q] = kk // n
            phi[Q] = kk % n
            porig[Q] = sid[j]
            Q += 1
            last = kk
        elif sid[j] < porig[Q - 1]:
            porig[Q - 1] = sid[j]
        if is_bnd[sid[j]]:
            mult[Q - 1] += 1
    pair_lo, pair_hi = lo_a[:Q], hi_a[:Q]
    flip_a = np.empty(Q, dtype=bool)
    bndp_a = np.empty(Q, dtype=bool)
    cdef unsigned char[::1] flip = flip_a.view(np.uint8), bndp = bndp_a.view(np.uint8)
    deg_a = np.zeros(n, dtype=np.int64)
    any_a = np.zeros(n, dtype=np.uint8)
    cdef long[::1] deg = deg_a
    cdef unsigned char[::1] bnd_any = any_a
    for k in range(Q):
        flip[k] = (mult[k] % 2) == 1
        bndp[k] = mult[k] > 0
        if flip[k]:
            deg[plo[k]] += 1
            deg[phi[k]] += 1
        if bndp[k]:
            bnd_any[plo[k]] = 1
            bnd_any[phi[k]] = 1
    first = -1
    cnt = 0
    for i in range(n):
        if deg[i] % 2 == 1:
            if first < 0:
                first = i
            cnt += 1
    if cnt:
        raise ConversionError(
            f"boundary loops are not closed: point {first} at {_fmt(pts[first, 0], pts[first, 1])} ends an odd number "
            f"({deg[first]}) of boundary segments ({cnt} such points); an interior constraint"
            " joining two boundary points must be declared with n_boundary_segments"
        )
    first = -1
    cnt = 0
    for i in range(bc):
        if rep[i] == i and not bnd_any[i]:
            if first < 0:
                first = i
            cnt += 1
    if cnt:
        raise ConversionError(
            f"boundary point {first} at {_fmt(pts[first, 0], pts[first, 1])} lies on no boundary segment"
            f" ({cnt} such points)"
        )
    to_a = np.empty(n, dtype=np.int64)
    cdef long[::1] to_cdt = to_a
    cdef Py_ssize_t U = 0
    for i in range(n):
        if rep[i] == i:
            U += 1
        to_cdt[i] = U - 1
    uniq_a = np.empty(U, dtype=np.int64)
    cdef long[::1] uniq = uniq_a
    U = 0
    for i in range(n):
        if rep[i] == i:
            uniq[U] = i
            U += 1
    edges_a = np.empty((Q, 2), dtype=np.uint32)
    cdef unsigned int[:, ::1] ce = edges_a
    for k in range(Q):
        ce[k, 0] = <unsigned int>to_cdt[plo[k]]
        ce[k, 1] = <unsigned int>to_cdt[phi[k]]
    return (rep_a, uniq_a, to_a, pair_lo, pair_hi, flip_a, bndp_a, orig_a[:Q], edges_a)


def after_cdt(double[:, ::1] pts, Py_ssize_t bc, long[::1] rep, long[::1] uniq,
              long[::1] to_cdt, long[::1] pair_lo, long[::1] pair_hi, const unsigned char[::1] pair_flip,
              const unsigned char[::1] pair_bnd, long[::1] pair_origin, double[:, ::1] cdt_xy,
              unsigned int[:, ::1] tv, unsigned int[:, ::1] tn, long[:, ::1] fixed):
    """What ``domain._triangulate_numpy`` makes of pythoncdt's output when no constraint
    was split or merged (``piece_to_originals`` empty): ``cdt_xy (V, 2)`` its vertices,
    ``tv, tn (T, 3)`` its triangles' vertices and neighbours (neighbour ``k`` across
    the edge from vertex ``k`` to vertex ``k + 1``), ``fixed (F, 2)`` its constraint
    edges.  Returns ``(points_out, triangles, edges, edge_origin, edge_boundary)``."""
    cdef Py_ssize_t n_pts = pts.shape[0], n_uniq = uniq.shape[0], nv = cdt_xy.shape[0]
    cdef Py_ssize_t T = tv.shape[0], F = fixed.shape[0], Q = pair_lo.shape[0]
    cdef Py_ssize_t n_steiner = nv - 3 - n_uniq, i, j, k, t, lo_, hi_, md, a, b
    cdef long pk, ka, kb
    # the points: the input, then pythoncdt's Steiner points
    out_a = np.empty((n_pts + n_steiner, 2))
    cdef double[:, ::1] pout = out_a
    for i in range(n_pts):
        pout[i, 0] = pts[i, 0]
        pout[i, 1] = pts[i, 1]
    for i in range(n_steiner):
        pout[n_pts + i, 0] = cdt_xy[3 + n_uniq + i, 0]
        pout[n_pts + i, 1] = cdt_xy[3 + n_uniq + i, 1]
    c2o_a = np.empty(nv, dtype=np.int64)
    cdef long[::1] c2o = c2o_a
    for i in range(3):
        c2o[i] = 0
    for i in range(n_uniq):
        c2o[3 + i] = uniq[i]
    for i in range(n_steiner):
        c2o[3 + n_uniq + i] = n_pts + i
    # the pieces (rows sorted), each one input pair: the pairs' CDT keys increase with
    # the pair order (to_cdt is increasing on the representatives), so a binary search
    piece_a = np.empty((F, 2), dtype=np.int64)
    pf_a = np.empty(F, dtype=bool)
    pb_a = np.empty(F, dtype=bool)
    po_a = np.empty(F, dtype=np.int64)
    cdef long[:, ::1] piece = piece_a
    cdef unsigned char[::1] pflip = pf_a.view(np.uint8), pbnd = pb_a.view(np.uint8)
    cdef long[::1] porig = po_a
    cdef Py_ssize_t n_flip = 0
    for k in range(F):
        a = fixed[k, 0]
        b = fixed[k, 1]
        if a > b:
            a, b = b, a
        piece[k, 0] = a
        piece[k, 1] = b
        pk = a * nv + b
        lo_ = 0
        hi_ = Q
        while lo_ < hi_:
            md = (lo_ + hi_) // 2
            if (to_cdt[pair_lo[md]] + 3) * nv + (to_cdt[pair_hi[md]] + 3) < pk:
                lo_ = md + 1
            else:
                hi_ = md
        if lo_ >= Q or (to_cdt[pair_lo[lo_]] + 3) * nv + (to_cdt[pair_hi[lo_]] + 3) != pk:
            raise ConversionError(f"pythoncdt reported an unknown constraint edge ({a}, {b})")
        pflip[k] = pair_flip[lo_]
        pbnd[k] = pair_bnd[lo_]
        porig[k] = pair_origin[lo_]
        if pflip[k]:
            n_flip += 1
    fk_a = np.empty(n_flip, dtype=np.int64)
    cdef long[::1] fkey = fk_a
    j = 0
    for k in range(F):
        if pflip[k]:
            fkey[j] = piece[k, 0] * nv + piece[k, 1]
            j += 1
    fk_a.sort()
    # the colouring: a walk from the first triangle touching the super triangle
    col_a = np.zeros(T, dtype=np.uint8)
    seen_a = np.zeros(T, dtype=np.uint8)  # 1: reached by the seed's walk, 2: by a later one
    stack_a = np.empty(T, dtype=np.int64)
    cdef unsigned char[::1] col = col_a, seen = seen_a
    cdef long[::1] stack = stack_a
    cdef Py_ssize_t seed = -1, top, start, s0
    cdef unsigned int nb
    cdef unsigned char c, mark
    for t in range(T):
        if tv[t, 0] < 3 or tv[t, 1] < 3 or tv[t, 2] < 3:
            seed = t
            break
    if seed < 0:
        raise ConversionError("the triangulation has no triangle outside the domain (no area?)")
    cdef bint bad = False
    for start in range(-1, T):
        # (the seed's walk first; then any triangle it did not reach, as the reference
        # labels every component)
        s0 = seed if start < 0 else start
        if seen[s0]:
            continue
        mark = 1 if start < 0 else 2
        seen[s0] = mark
        col[s0] = 0
        top = 0
        stack[top] = s0
        top += 1
        while top > 0:
            top -= 1
            t = stack[top]
            for k in range(3):
                nb = tn[t, k]
                if nb == _NO_NEIGHBOUR:
                    continue
                ka = tv[t, k]
                kb = tv[t, (k + 1) % 3]
                if ka > kb:
                    ka, kb = kb, ka
                pk = ka * nv + kb
                lo_ = 0
                hi_ = n_flip
                while lo_ < hi_:
                    md = (lo_ + hi_) // 2
                    if fkey[md] < pk:
                        lo_ = md + 1
                    else:
                        hi_ = md
                c = col[t] ^ (1 if (lo_ < n_flip and fkey[lo_] == pk) else 0)
                if seen[nb]:
                    if col[nb] != c:
                        bad = True
                else:
                    seen[nb] = mark
                    col[nb] = c
                    stack[top] = nb
                    top += 1
    if bad:
        raise ConversionError(
            "boundary loops are inconsistent (crossing or overlapping loops): a region is"
            " both inside and outside"
        )
    # inside: the other colour than the seed's (0), in the seed's walk
    cdef Py_ssize_t n_in = 0
    for t in range(T):
        if col[t] == 1 and seen[t] == 1:
            if tv[t, 0] < 3 or tv[t, 1] < 3 or tv[t, 2] < 3:
                raise ConversionError("boundary loops do not close off the domain from the outside")
            n_in += 1
    tri_a = np.empty((n_in, 3), dtype=np.int64)
    cdef long[:, ::1] tri = tri_a
    cdef long x0, x1, x2
    j = 0
    for t in range(T):
        if col[t] == 1 and seen[t] == 1:
            x0 = c2o[tv[t, 0]]
            x1 = c2o[tv[t, 1]]
            x2 = c2o[tv[t, 2]]
            # the canonical rotation: the smallest index first (the first smallest)
            if x0 <= x1 and x0 <= x2:
                tri[j, 0], tri[j, 1], tri[j, 2] = x0, x1, x2
            elif x1 <= x2:
                tri[j, 0], tri[j, 1], tri[j, 2] = x1, x2, x0
            else:
                tri[j, 0], tri[j, 1], tri[j, 2] = x2, x0, x1
            j += 1
    edges_a = np.empty((F, 2), dtype=np.int64)
    cdef long[:, ::1] edges = edges_a
    for k in range(F):
        edges[k, 0] = c2o[piece[k, 0]]
        edges[k, 1] = c2o[piece[k, 1]]
    # boundary edges must join boundary points (shared samples)
    for k in range(F):
        if pbnd[k] and not (edges[k, 0] < bc and edges[k, 1] < bc):
            v = edges[k, 0] if edges[k, 0] >= bc else edges[k, 1]
            what = "interior point"
            if v >= n_pts:
                what = "a Steiner point (constraints cross the boundary)"
            raise ConversionError(
                f"{what} {v} at {_fmt(pout[v, 0], pout[v, 1])} lies on a boundary segment; boundary"
                " segments may only be split at boundary points"
            )
    used_a = np.zeros(n_pts + n_steiner, dtype=np.uint8)
    cdef unsigned char[::1] used = used_a
    for j in range(n_in):
        used[tri[j, 0]] = 1
        used[tri[j, 1]] = 1
        used[tri[j, 2]] = 1
    cdef Py_ssize_t first = -1, cnt = 0
    for i in range(n_pts):
        if not used[i] and rep[i] == i:
            if first < 0:
                first = i
            cnt += 1
    if cnt:
        kind = "boundary point" if first < bc else "interior point"
        raise ConversionError(
            f"{kind} {first} at {_fmt(pts[first, 0], pts[first, 1])} is used by no triangle (outside the domain or on"
            f" a degenerate part of it; {cnt} such points)"
        )
    return out_a, tri_a, edges_a, po_a, pb_a


def inside_counts(double[:, ::1] uv, double[:, ::1] lo, double[:, ::1] hi, long[::1] order, long[::1] start,
                  long[::1] stop, long[::1] crossings, unsigned char[::1] on):
    """The pair loop of ``domain.inside_domain`` (the numpy path its reference): for every
    segment ``s`` (lower end ``lo[s]``, upper end ``hi[s]``) and every query point
    ``q = order[k]``, ``start[s] <= k < stop[s]`` (the points sorted by v whose v lies in
    the segment's v-range), count a crossing of the +u ray (half-open in v, the
    orientation positive) in ``crossings[q]`` and mark ``on[q]`` where the point lies
    exactly on the segment; the same floating-point operations as numpy's."""
    cdef Py_ssize_t S = lo.shape[0], s, k, q
    cdef double ax, ay, bx, by, px, py, cross, xmin, xmax
    with nogil:
        for s in range(S):
            ax = lo[s, 0]
            ay = lo[s, 1]
            bx = hi[s, 0]
            by = hi[s, 1]
            xmin = ax if ax <= bx else bx
            xmax = ax if ax >= bx else bx
            for k in range(start[s], stop[s]):
                q = order[k]
                px = uv[q, 0]
                py = uv[q, 1]
                cross = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
                if ay <= py and py < by and cross > 0:
                    crossings[q] += 1
                if cross == 0 and px >= xmin and px <= xmax:
                    on[q] = 1


def boundary_columns(const long[::1] edges, const long[::1] counts, const unsigned char[::1] revs,
                     const long[::1] loop_n, long[:, ::1] keys, long[:, ::1] segs, long[:, ::1] owner):
    """The index columns of ``meshing._Tessellator.boundary`` (its numpy reference:
    ``meshing._boundary_columns_numpy``): per use ``u`` (edge ``edges[u]``, ``counts[u]``
    points, walked against the edge where ``revs[u]``) its points' ``keys`` (edge, sample
    index) and ``owner`` (edge, interval index), then each loop's (``loop_n`` points in
    a row) closed chain of ``segs``; every array ``(B, 2)``, ``B`` the counts' sum."""
    cdef Py_ssize_t U = counts.shape[0], L = loop_n.shape[0], u, j, l, i, pos = 0, first = 0
    cdef long c, e, n
    for u in range(U):
        c = counts[u]
        e = edges[u]
        for j in range(c):
            keys[pos, 0] = e
            owner[pos, 0] = e
            if revs[u]:
                keys[pos, 1] = c - j
                owner[pos, 1] = c - 1 - j
            else:
                keys[pos, 1] = j
                owner[pos, 1] = j
            pos += 1
    for l in range(L):
        n = loop_n[l]
        for i in range(first, first + n):
            segs[i, 0] = i
            segs[i, 1] = first + (i - first + 1) % n
        first += n


#: the relative band around the gap within which grid_keep leaves the distance test
#: to numpy (its hypot may round differently from the C library's, by an ulp or two)
cdef double _DOUBT = 1e-12


def grid_keep(const double[:, ::1] uv, const long[::1] gid, const double[:, ::1] scale,
              const double[:, ::1] pts, const long[:, ::1] segs, double gap,
              unsigned char[::1] keep, unsigned char[::1] doubt):
    """``domain.grid_points_many``'s tests of the candidates ``uv (N, 2)`` (grid
    ``gid[q]`` of each, its metric ``scale[gid[q]]``), every pair formed (the caller
    keeps ``N * S`` small): ``keep[q]`` 1 when the point is strictly inside the boundary
    ``pts, segs`` (``domain.inside_domain``'s even-odd rule, boundary excluded: the same
    pairs, those whose v-range holds the point, and the same floating-point operations)
    and, when ``gap > 0``, at distance ``>= gap`` from every segment
    (``domain.point_segment_distance``'s operations in the scaled coordinates, but the
    C library's ``hypot``).  ``doubt[q]`` 1 (and ``keep[q]`` 0) where a segment's
    distance lies within a relative :data:`_DOUBT` of ``gap`` and none is surely nearer:
    the caller decides those with numpy's distance."""
    cdef Py_ssize_t N = uv.shape[0], S = segs.shape[0], q, s
    cdef double px, py, ax, ay, bx, by, lx, ly, hx, hy, cross, xmin, xmax
    cdef double su, sv, Px, Py, Ax, Ay, Bx, By, abx, aby, apx, apy, den, num, t, d
    cdef double lo_gap = gap * (1.0 - _DOUBT), hi_gap = gap * (1.0 + _DOUBT)
    cdef long count
    cdef bint on, near, unsure
    with nogil:
        for q in range(N):
            px = uv[q, 0]
            py = uv[q, 1]
            count = 0
            on = False
            for s in range(S):
                ax = pts[segs[s, 0], 0]
                ay = pts[segs[s, 0], 1]
                bx = pts[segs[s, 1], 0]
                by = pts[segs[s, 1], 1]
                if ay <= by:  # the lower end first (inside_domain's lo, hi)
                    lx, ly, hx, hy = ax, ay, bx, by
                else:
                    lx, ly, hx, hy = bx, by, ax, ay
                if not (ly <= py and py <= hy):  # not a pair of the sorted sweep
                    continue
                xmin = lx if lx <= hx else hx
                xmax = lx if lx >= hx else hx
                cross = (hx - lx) * (py - ly) - (hy - ly) * (px - lx)
                if py < hy and cross > 0:  # (ly <= py holds here)
                    count += 1
                if cross == 0 and px >= xmin and px <= xmax:
                    on = True
            keep[q] = 0
            doubt[q] = 0
            if on or count % 2 == 0:
                continue
            if not gap > 0:
                keep[q] = 1
                continue
            su = scale[gid[q], 0]
            sv = scale[gid[q], 1]
            Px = px * su
            Py = py * sv
            near = False
            unsure = False
            for s in range(S):
                Ax = pts[segs[s, 0], 0] * su
                Ay = pts[segs[s, 0], 1] * sv
                Bx = pts[segs[s, 1], 0] * su
                By = pts[segs[s, 1], 1] * sv
                # farther than the gap along an axis (with room for rounding): not near
                if ((Ax if Ax <= Bx else Bx) - Px > hi_gap or Px - (Ax if Ax >= Bx else Bx) > hi_gap
                        or (Ay if Ay <= By else By) - Py > hi_gap or Py - (Ay if Ay >= By else By) > hi_gap):
                    continue
                abx = Bx - Ax
                aby = By - Ay
                apx = Px - Ax
                apy = Py - Ay
                den = abx * abx + aby * aby
                num = apx * abx + apy * aby
                t = num / den if den > 0 else 0.0
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
                d = hypot(apx - t * abx, apy - t * aby)
                if d < lo_gap:
                    near = True
                    break
                if d <= hi_gap:
                    unsure = True
            if near:
                continue
            if unsure:
                doubt[q] = 1
            else:
                keep[q] = 1


def crossing_pairs_all(const double[:, ::1] a, const double[:, ::1] b, const double[:, ::1] mid,
                       const double[::1] half, const long[:, ::1] segs):
    """``domain._crossing_pairs`` of every pair ``i < j`` of the segments ``a[k] -> b[k]``
    (``domain._all_pairs``' candidates), with its operations pair by pair (the same
    sign tests on the same products, so the same pairs; finite input): ``(K, 2)`` int64,
    sorted."""
    cdef Py_ssize_t S = a.shape[0], i, j, k = 0
    out_arr = np.empty((max(S * (S - 1) // 2, 0), 2), dtype=np.int64)
    cdef long[:, ::1] out = out_arr
    cdef double dx, dy, d1, d2, d3, d4, lo, hi, lo2, hi2
    cdef bint hit, overlap
    cdef int c
    with nogil:
        for i in range(S):
            for j in range(i + 1, S):
                dx = mid[i, 0] - mid[j, 0]
                dy = mid[i, 1] - mid[j, 1]
                if not (sqrt(dx * dx + dy * dy) <= half[i] + half[j]):
                    continue
                if (segs[i, 0] == segs[j, 0] or segs[i, 0] == segs[j, 1]
                        or segs[i, 1] == segs[j, 0] or segs[i, 1] == segs[j, 1]):
                    continue
                # orient(p, q, r) = (q - p) x (r - p), p1 p2 = segment i, q1 q2 = segment j
                d1 = (b[j, 0] - a[j, 0]) * (a[i, 1] - a[j, 1]) - (b[j, 1] - a[j, 1]) * (a[i, 0] - a[j, 0])
                d2 = (b[j, 0] - a[j, 0]) * (b[i, 1] - a[j, 1]) - (b[j, 1] - a[j, 1]) * (b[i, 0] - a[j, 0])
                d3 = (b[i, 0] - a[i, 0]) * (a[j, 1] - a[i, 1]) - (b[i, 1] - a[i, 1]) * (a[j, 0] - a[i, 0])
                d4 = (b[i, 0] - a[i, 0]) * (b[j, 1] - a[i, 1]) - (b[i, 1] - a[i, 1]) * (b[j, 0] - a[i, 0])
                hit = (d1 * d2 <= 0) and (d3 * d4 <= 0)
                if hit and d1 == 0 and d2 == 0:
                    # collinear: the boxes must overlap
                    overlap = True
                    for c in range(2):
                        lo = a[i, c] if a[i, c] <= b[i, c] else b[i, c]
                        hi = b[i, c] if a[i, c] <= b[i, c] else a[i, c]
                        lo2 = a[j, c] if a[j, c] <= b[j, c] else b[j, c]
                        hi2 = b[j, c] if a[j, c] <= b[j, c] else a[j, c]
                        if not (lo <= hi2 and lo2 <= hi):
                            overlap = False
                    hit = overlap
                if hit:
                    out[k, 0] = i
                    out[k, 1] = j
                    k += 1
    return out_arr[:k].copy()


# ----------------------------------------------------------------------------- cells

cdef inline Py_ssize_t _right(const double[::1] k, double x) noexcept nogil:
    # np.searchsorted(k, x, side="right") for finite x: the count of entries <= x
    cdef Py_ssize_t lo = 0, hi = k.shape[0], mid
    while lo < hi:
        mid = (lo + hi) >> 1
        if k[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


cdef inline bint _straddles(double lo, double hi, const double[::1] k, double tiny) noexcept nogil:
    # meshing's straddles() for one triangle: a knot strictly inside (lo + tiny, hi - tiny)
    cdef Py_ssize_t K = k.shape[0], i
    if K == 0:
        return False
    i = _right(k, lo + tiny)
    return i < K and k[i if i < K - 1 else K - 1] < hi - tiny


cdef inline Py_ssize_t _cell(const double[::1] kn, double x) noexcept nogil:
    # _FacePlan.cells' index along one axis: searchsorted(right) - 1, clipped to [0, len - 2]
    cdef Py_ssize_t i = _right(kn, x) - 1
    if i < 0:
        i = 0
    if i > kn.shape[0] - 2:
        i = kn.shape[0] - 2
    return i


cdef inline void _box(const double[:, :, ::1] tri, Py_ssize_t i, double* box) noexcept nogil:
    # (u min, u max, v min, v max) of triangle i's corners, as numpy's min/max give them
    cdef int k
    cdef double x, y
    box[0] = box[1] = tri[i, 0, 0]
    box[2] = box[3] = tri[i, 0, 1]
    for k in range(1, 3):
        x = tri[i, k, 0]
        y = tri[i, k, 1]
        if x < box[0]:
            box[0] = x
        if x > box[1]:
            box[1] = x
        if y < box[2]:
            box[2] = y
        if y > box[3]:
            box[3] = y


cdef inline void _take(const double[:, ::1] Dp, const double[::1] sp, Py_ssize_t p, double[:, ::1] D, double[::1] s,
                       Py_ssize_t i) noexcept nogil:
    # triangle i gets patch p's bounds
    D[i, 0] = Dp[p, 0]
    D[i, 1] = Dp[p, 1]
    D[i, 2] = Dp[p, 2]
    s[i] = sp[p]


def cell_bounds(const double[:, :, ::1] tri_s, double sc0, double sc1, const unsigned char[::1] touches,
                const double[::1] uk, const double[::1] vk, const long[:, ::1] cell_patch,
                const unsigned char[:, ::1] cell_has, const double[::1] inner_u, const double[::1] inner_v,
                double tiny_u, double tiny_v, const double[:, ::1] D_int, const double[:, ::1] D_bnd,
                const double[::1] s_int, const double[::1] s_bnd,
                double[:, :, ::1] tri_uv, long[::1] patch, unsigned char[::1] has, double[:, ::1] D,
                double[::1] s):
    """The certificate's inputs of each triangle of a face (``meshing._cell_bounds_numpy``
    for one layer of patches, the same values): ``tri_uv = tri_s / (sc0, sc1)``; the
    patch of the cell holding its centroid (0 where no patch covers it), whether it has
    one and lies within it (no knot line strictly inside its u or v range, by
    ``tiny_u``/``tiny_v``), and that patch's bounds ``D (T, 3)``, ``s (T,)``: the
    boundary ones where ``touches``.  All arrays C-contiguous, validated by the caller."""
    cdef Py_ssize_t T = tri_s.shape[0], i, k, iu, iv, p
    cdef double cu, cv
    cdef double box[4]
    cdef bint h
    with nogil:
        for i in range(T):
            for k in range(3):
                tri_uv[i, k, 0] = tri_s[i, k, 0] / sc0
                tri_uv[i, k, 1] = tri_s[i, k, 1] / sc1
            # the centroid as numpy's mean: ((a + b) + c) / 3
            cu = (tri_uv[i, 0, 0] + tri_uv[i, 1, 0] + tri_uv[i, 2, 0]) / 3.0
            cv = (tri_uv[i, 0, 1] + tri_uv[i, 1, 1] + tri_uv[i, 2, 1]) / 3.0
            iu = _cell(uk, cu)
            iv = _cell(vk, cv)
            h = cell_has[iu, iv] != 0
            p = cell_patch[iu, iv] if h else 0
            _box(tri_uv, i, box)
            if h and _straddles(box[0], box[1], inner_u, tiny_u):
                h = False
            if h and _straddles(box[2], box[3], inner_v, tiny_v):
                h = False
            patch[i] = p
            has[i] = h
            if touches[i]:
                _take(D_bnd, s_bnd, p, D, s, i)
            else:
                _take(D_int, s_int, p, D, s, i)


def seed_bounds(const double[:, :, ::1] tri_uv, const unsigned char[::1] touches, const unsigned char[::1] has,
                const double[::1] uk, const double[::1] vk, const long[:, ::1] cell_patch,
                const unsigned char[:, ::1] cell_has, const double[::1] seed_u, const double[::1] seed_v,
                double tiny_u, double tiny_v, const double[:, ::1] D_int, const double[:, ::1] D_bnd,
                const double[::1] s_int, const double[::1] s_bnd, double[:, ::1] D, double[::1] s):
    """The seed layer's override of :func:`cell_bounds`' ``D`` and ``s`` (in place), as
    ``meshing._cell_bounds_numpy`` makes it: where a triangle ``has`` its patch and its
    centroid's seed cell has a seed patch whose cut lines (``seed_u``, ``seed_v``) do not
    cross it, that seed patch's bounds."""
    cdef Py_ssize_t T = tri_uv.shape[0], i, iu, iv, p
    cdef double cu, cv
    cdef double box[4]
    with nogil:
        for i in range(T):
            if not has[i]:
                continue
            cu = (tri_uv[i, 0, 0] + tri_uv[i, 1, 0] + tri_uv[i, 2, 0]) / 3.0
            cv = (tri_uv[i, 0, 1] + tri_uv[i, 1, 1] + tri_uv[i, 2, 1]) / 3.0
            iu = _cell(uk, cu)
            iv = _cell(vk, cv)
            if cell_has[iu, iv] == 0:
                continue
            _box(tri_uv, i, box)
            if _straddles(box[0], box[1], seed_u, tiny_u) or _straddles(box[2], box[3], seed_v, tiny_v):
                continue
            p = cell_patch[iu, iv]
            if touches[i]:
                _take(D_bnd, s_bnd, p, D, s, i)
            else:
                _take(D_int, s_int, p, D, s, i)
