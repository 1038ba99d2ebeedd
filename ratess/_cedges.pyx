# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled fast paths of ratess.edges (session 9): :func:`evaluate_points`, the
piecewise curves' evaluation, and :func:`chord_bulges`, the pcurve chord bulges
:func:`ratess.edges.chord_bulge` and :func:`ratess.conics.chord_and_conic_bulge` for
intervals inside pieces (``ratess.edges._chord_bulge_parts``, the numpy reference).

One C loop over the intervals: the piece lookup, the restriction of the piece's net to
the interval by the same de Casteljau (blossom) table as ``bezier._blossom_restrict_many``
(the same operations in the same order, so the restricted nets are bit-identical), the
largest distance of the restricted control points to their chord, their box, and on
quadratic pieces the exact conic chord distance (``conics.conic_chord_distance``).  The
one place the values may differ from numpy in the last bits is a degree-one piece, whose
end points numpy takes from a matrix product (BLAS may fuse its multiply-adds); its bulge
is 0 either way.  Inputs are validated by the caller.
"""
import numpy as np

from libc.math cimport sqrt, fabs, fma, ceil, floor, hypot, INFINITY, isfinite

from ratess._cbezier cimport MAXN, _bern, _restrict_strided

cdef double _MARGIN = 1e-9  # conics._MARGIN


cdef inline double _max(double a, double b) noexcept nogil:
    return a if a >= b else b


cdef inline double _min(double a, double b) noexcept nogil:
    return a if a <= b else b


cdef inline double _clip01(double x) noexcept nogil:
    # umath.clip(x, 0, 1) for a number
    return _min(_max(x, 0.0), 1.0)


cdef inline Py_ssize_t _piece(const double[::1] breaks, Py_ssize_t P, double x) noexcept nogil:
    # edges.piece_index: searchsorted(breaks, x, "right") - 1, clipped to [0, P - 1]
    cdef Py_ssize_t lo_ = 0, hi_ = P + 1, md
    if P == 1:
        return 0
    while lo_ < hi_:
        md = (lo_ + hi_) // 2
        if breaks[md] <= x:
            lo_ = md + 1
        else:
            hi_ = md
    lo_ -= 1
    if lo_ < 0:
        return 0
    if lo_ > P - 1:
        return P - 1
    return lo_


cdef double _conic(double (*sub)[3]) noexcept nogil:
    # conics.conic_chord_distance of one restricted quadratic net (rows 0..2)
    cdef double w0 = sub[0][2], w1 = sub[1][2], w2 = sub[2][2]
    cdef int i, c
    if not (w0 > 0 and w1 > 0 and w2 > 0):
        return INFINITY
    for i in range(3):
        for c in range(3):
            if not isfinite(sub[i][c]):
                return INFINITY
    cdef double P[3][2]
    for i in range(3):
        P[i][0] = sub[i][0] / sub[i][2]
        P[i][1] = sub[i][1] / sub[i][2]
    cdef double ab0 = P[2][0] - P[0][0], ab1 = P[2][1] - P[0][1]
    cdef double L2 = ab0 * ab0 + ab1 * ab1
    cdef double r0 = P[1][0] - P[0][0], r1 = P[1][1] - P[0][1]
    cdef double s = (r0 * ab0 + r1 * ab1) / L2
    cdef double o0 = r0 - s * ab0, o1 = r1 - s * ab1
    cdef double d = sqrt(o0 * o0 + o1 * o1)
    cdef double wm = w1 / sqrt(w0 * w2)
    cdef double h = wm / (1.0 + wm) * d
    if not ((L2 > 0) and (s >= 0.0) and (s <= 1.0) and isfinite(h)):
        return INFINITY
    cdef double pmax = 0.0
    for i in range(3):
        pmax = _max(pmax, _max(fabs(P[i][0]), fabs(P[i][1])))
    cdef double scale = sqrt(_max(L2, 0.0)) + pmax
    return h * (1.0 + _MARGIN) + _MARGIN * 1e-3 * scale


def max_rows() -> int:
    """The largest net row count (degree + 1) :func:`chord_bulges` handles."""
    return MAXN


cdef void _bulge_one(double tk, double tk1, const double[::1] breaks, const double[::1] t1s,
                     Py_ssize_t P, const long[::1] offs, const double[:, ::1] nets,
                     double* h, double* box, double* hc) noexcept nogil:
    # chord_bulges of the one interval [tk, tk1]: h, box (4), hc
    cdef Py_ssize_t j
    cdef int n1, n, c, i
    cdef double t0, t1, a, b
    cdef double sub[MAXN][3]
    cdef double pu[MAXN]
    cdef double pv[MAXN]
    cdef double au, av, abu, abv, l2, s, fu, fv, dist, hmax
    cdef double H0[3]
    cdef double H1[3]
    j = _piece(breaks, P, 0.5 * (tk + tk1))  # the piece of the interval's middle
    t0 = breaks[j]
    t1 = t1s[j]
    a = _clip01((tk - t0) / (t1 - t0))
    b = _clip01((tk1 - t0) / (t1 - t0))
    n1 = <int>(offs[j + 1] - offs[j])
    hc[0] = INFINITY
    if n1 <= 2:
        # the end points (bezier._bernstein rows times the net)
        for c in range(3):
            if n1 == 1:
                H0[c] = nets[offs[j], c]
                H1[c] = nets[offs[j], c]
            else:
                H0[c] = (1.0 - a) * nets[offs[j], c] + a * nets[offs[j] + 1, c]
                H1[c] = (1.0 - b) * nets[offs[j], c] + b * nets[offs[j] + 1, c]
        pu[0] = H0[0] / H0[2]
        pv[0] = H0[1] / H0[2]
        pu[1] = H1[0] / H1[2]
        pv[1] = H1[1] / H1[2]
        h[0] = 0.0
        box[0] = _min(pu[0], pu[1])
        box[1] = _max(pu[0], pu[1])
        box[2] = _min(pv[0], pv[1])
        box[3] = _max(pv[0], pv[1])
        return
    # bezier._blossom_restrict_many's table, coordinate by coordinate (the
    # restriction ratess._cbezier runs on patches)
    n = n1 - 1
    for i in range(n1):
        for c in range(3):
            sub[i][c] = nets[offs[j] + i, c]
    for c in range(3):
        _restrict_strided(&sub[0][c], 3, n1, a, b)
    if n1 == 3:
        hc[0] = _conic(sub)
    for i in range(n1):
        pu[i] = sub[i][0] / sub[i][2]
        pv[i] = sub[i][1] / sub[i][2]
    # edges._max_distances_to_segments against the chord pts[0] -> pts[n]
    au = pu[0]
    av = pv[0]
    abu = pu[n] - au
    abv = pv[n] - av
    l2 = abu * abu + abv * abv
    hmax = 0.0
    for i in range(n1):
        if l2 > 0.0:
            s = _clip01(((pu[i] - au) * abu + (pv[i] - av) * abv) / l2)
        else:
            s = 0.0
        fu = au + s * abu
        fv = av + s * abv
        dist = sqrt((pu[i] - fu) * (pu[i] - fu) + (pv[i] - fv) * (pv[i] - fv))
        if i == 0 or dist > hmax:
            hmax = dist
    h[0] = hmax
    box[0] = pu[0]
    box[1] = pu[0]
    box[2] = pv[0]
    box[3] = pv[0]
    for i in range(1, n1):
        box[0] = _min(box[0], pu[i])
        box[1] = _max(box[1], pu[i])
        box[2] = _min(box[2], pv[i])
        box[3] = _max(box[3], pv[i])


def chord_bulges(const double[::1] t, const double[::1] breaks, const double[::1] t1s,
                 const long[::1] offs, const double[:, ::1] nets,
                 double[::1] h, double[:, ::1] box, double[::1] hc):
    """For each interval ``[t[k], t[k+1]]`` of a pcurve of ``P`` pieces: ``h[k]`` the
    largest distance of the restricted control points from their chord, ``box[k]`` =
    (umin, umax, vmin, vmax) of those points, ``hc[k]`` the exact conic chord distance
    on a quadratic piece (+inf elsewhere).

    ``t (K,)`` increasing; ``breaks (P+1,)``, ``t1s (P,)`` as ``PiecewiseCurve.piece_table``;
    ``offs (P+1,)`` the first row of each piece in ``nets (N, 3)`` (homogeneous ``(w u,
    w v, w)``), every piece with at most :func:`max_rows` rows; ``h, hc (K-1,)``, ``box
    (K-1, 4)`` outputs.  ``h`` is 0 on degree-one pieces (their own chord)."""
    cdef Py_ssize_t K = t.shape[0]
    cdef Py_ssize_t P = t1s.shape[0]
    cdef Py_ssize_t k
    with nogil:
        for k in range(K - 1):
            _bulge_one(t[k], t[k + 1], breaks, t1s, P, offs, nets, &h[k], &box[k, 0], &hc[k])


cdef inline void _eval_one(double x, const double[::1] breaks, const double[::1] t1s, Py_ssize_t P,
                           const long[::1] offs, const double[:, ::1] nets, int dd, double* out) noexcept nogil:
    # evaluate_points of one parameter x: out[0 .. dd-2]
    cdef Py_ssize_t j, o
    cdef int n1, n, r, c
    cdef double u, t0, acc
    cdef double B[MAXN]
    cdef double H[4]
    j = _piece(breaks, P, x)
    t0 = breaks[j]
    u = (x - t0) / (t1s[j] - t0)
    o = offs[j]
    n1 = <int>(offs[j + 1] - o)
    n = n1 - 1
    _bern(n, u, B)  # bezier._bernstein's recursion
    for c in range(dd):
        acc = B[0] * nets[o, c]
        for r in range(1, n1):
            acc = fma(B[r], nets[o + r, c], acc)
        H[c] = acc
    for c in range(dd - 1):
        out[c] = H[c] / H[dd - 1]


def evaluate_points(const double[::1] t, const double[::1] breaks, const double[::1] t1s,
                    const long[::1] offs, const double[:, ::1] nets, double[:, ::1] out):
    """``out[i]`` = the projected point of the piecewise curve at ``t[i]`` (as
    :func:`ratess.edges.evaluate`: the piece by ``searchsorted(breaks, t, "right") - 1``
    clipped, the Bernstein row by ``bezier._bernstein``'s recursion, then the row times
    the net, accumulated in row order with fused multiply-adds, as OpenBLAS's product
    kernels do: numpy's values in most cases, and within an ulp or two of them in all,
    since numpy's own rounding depends on the row count BLAS is given).  ``t (T,)``,
    ``out (T, d)``; nets ``(N, d+1)``, ``d + 1 <= 4``."""
    cdef Py_ssize_t T = t.shape[0]
    cdef Py_ssize_t P = t1s.shape[0]
    cdef Py_ssize_t i
    cdef int dd = nets.shape[1]
    with nogil:
        for i in range(T):
            _eval_one(t[i], breaks, t1s, P, offs, nets, dd, &out[i, 0])


# ---------------------------------------------------------------- the edge seed (session 10)

cdef double _new_tw(const double[:, ::1] nets, Py_ssize_t o, int n1, int d1, double eps, bint* bad) noexcept nogil:
    # steps.curves._new_tw_step of the net nets[o:o + n1] (d1 columns, the last the
    # weight), its operations in its order; bad: a net its checks send to curve_step
    cdef int i, c, d = d1 - 1, n = n1 - 1
    cdef double w, w_min = INFINITY, r = 0.0, q, x, D = 0.0, nr, hw
    cdef double lo[MAXN]
    cdef double hi[MAXN]
    cdef double ctr[MAXN]
    cdef double pts[MAXN][MAXN]
    cdef double Pt[MAXN][MAXN]
    cdef double d1a[MAXN][MAXN]
    cdef double H[MAXN][MAXN]
    cdef double Hw[MAXN][MAXN]
    cdef double fac
    for i in range(n1):
        for c in range(d1):
            if not isfinite(nets[o + i, c]):
                bad[0] = True
                return 1.0
        if not (nets[o + i, d] > 0.0):
            bad[0] = True
            return 1.0
    for c in range(d):
        lo[c] = INFINITY
        hi[c] = -INFINITY
    for i in range(n1):
        w = nets[o + i, d]
        if w < w_min:
            w_min = w
        for c in range(d):
            x = nets[o + i, c] / w
            pts[i][c] = x
            if x < lo[c]:
                lo[c] = x
            if x > hi[c]:
                hi[c] = x
    for c in range(d):
        ctr[c] = 0.5 * (lo[c] + hi[c])
    for i in range(n1):
        w = nets[o + i, d]
        for c in range(d):
            pts[i][c] = pts[i][c] - ctr[c]
            Pt[i][c] = pts[i][c] * w
            if not isfinite(Pt[i][c]):
                bad[0] = True
                return 1.0
        Pt[i][d] = w
        q = 0.0
        for c in range(d):
            q = q + pts[i][c] * pts[i][c]
        q = sqrt(q)
        if q > r:
            r = q
    if eps >= 2.0 * r or n < 2:
        return 1.0
    for i in range(n):
        for c in range(d1):
            d1a[i][c] = Pt[i + 1][c] - Pt[i][c]
    fac = <double>(n * (n - 1))
    for i in range(n - 1):
        for c in range(d1):
            H[i][c] = fac * (d1a[i + 1][c] - d1a[i][c])
    # the weight points: H0, the means of neighbours, H_last (n rows)
    for c in range(d1):
        Hw[0][c] = H[0][c]
        Hw[n - 1][c] = H[n - 2][c]
    for i in range(1, n - 1):
        for c in range(d1):
            Hw[i][c] = 0.5 * (H[i - 1][c] + H[i][c])
    for i in range(n):
        nr = 0.0
        for c in range(d):
            nr = nr + Hw[i][c] * Hw[i][c]
        nr = sqrt(nr)
        if eps < r:
            hw = nr + (r - eps) * fabs(Hw[i][d])
        else:
            hw = nr
        if i == 0 or hw > D:
            D = hw
    if D <= 0.0:
        return 1.0
    x = sqrt(8.0 * w_min * eps / D)
    return x if x < 1.0 else 1.0


cdef double _conic_nd(double (*sub)[MAXN], int d1) noexcept nogil:
    # conics.conic_chord_distance of one quadratic net (rows 0..2, d1 columns)
    cdef int i, c, d = d1 - 1
    cdef double w0 = sub[0][d], w1 = sub[1][d], w2 = sub[2][d]
    cdef double P[3][MAXN]
    cdef double L2 = 0.0, s = 0.0, dd = 0.0, o, pmax = 0.0, ab, rel, wm, h
    if not (w0 > 0 and w1 > 0 and w2 > 0):
        return INFINITY
    for i in range(3):
        for c in range(d1):
            if not isfinite(sub[i][c]):
                return INFINITY
    for i in range(3):
        for c in range(d):
            P[i][c] = sub[i][c] / sub[i][d]
    for c in range(d):
        ab = P[2][c] - P[0][c]
        L2 = L2 + ab * ab
    for c in range(d):
        s = s + (P[1][c] - P[0][c]) * (P[2][c] - P[0][c])
    s = s / L2
    for c in range(d):
        o = (P[1][c] - P[0][c]) - s * (P[2][c] - P[0][c])
        dd = dd + o * o
    dd = sqrt(dd)
    wm = w1 / sqrt(w0 * w2)
    h = wm / (1.0 + wm) * dd
    if not ((L2 > 0) and (s >= 0.0) and (s <= 1.0) and isfinite(h)):
        return INFINITY
    for i in range(3):
        for c in range(d):
            pmax = _max(pmax, fabs(P[i][c]))
    return h * (1.0 + _MARGIN) + _MARGIN * 1e-3 * (sqrt(_max(L2, 0.0)) + pmax)


cdef long _conic_count(const double[:, ::1] nets, Py_ssize_t o, int d1, double eps, long cap) noexcept nogil:
    # meshing._conic_count of the quadratic nets[o:o + 3]
    cdef double sub[3][MAXN]
    cdef double h1, worst, a, b, x
    cdef long n, k
    cdef int i, c
    for i in range(3):
        for c in range(d1):
            sub[i][c] = nets[o + i, c]
    h1 = _conic_nd(sub, d1)
    if not isfinite(h1):
        return cap
    x = floor(sqrt(h1 / eps))
    n = cap if x >= <double>cap else <long>x
    if n < 1:
        n = 1
    while n < cap:
        worst = -INFINITY
        for k in range(n):
            a = (<double>k) / (<double>n)
            b = (<double>(k + 1)) / (<double>n)
            for i in range(3):
                for c in range(d1):
                    sub[i][c] = nets[o + i, c]
            for c in range(d1):
                _restrict_strided(&sub[0][c], MAXN, 3, a, b)
            h1 = _conic_nd(sub, d1)
            if not (h1 <= worst):  # (numpy's max: NaN never occurs; inf propagates)
                worst = h1
        if worst <= eps:
            return n
        x = ceil(<double>n * 1.1)
        n = n + 1 if <double>(n + 1) >= x else <long>x
    return cap


def edge_seed(const double[::1] t0s, const double[::1] t1s, const long[::1] offs, const double[:, ::1] nets,
              double eps, bint conic, long max_segments):
    """The seed samples of ``meshing._edge_initial_params`` before ``merge_params``: per
    piece the uniform count of its "new-tw" step at ``eps`` (a quadratic piece's exact
    chord count with ``conic``), at most ``max_segments``, a piece break dropped where the
    intervals it closes and the next one need at most one segment together.  Pieces
    ``[t0s[k], t1s[k]]`` with nets ``nets[offs[k]:offs[k+1]]`` (at most
    :func:`max_rows` rows each, columns ``(w x, w)``).  Returns the kept ``(T,)``
    parameters, or None where a net is one ``_new_tw_step`` hands to ``curve_step``
    (the caller then runs the numpy path, which raises as before)."""
    cdef Py_ssize_t P = t0s.shape[0], j, i, total = 1, m
    cdef int d1 = <int>nets.shape[1], n1
    cdef bint bad = False
    cdef double step, x, pt0, pt1, dens, inv, acc
    counts_a = np.empty(P, dtype=np.int64)
    steps_a = np.empty(P)
    cdef long[::1] counts = counts_a
    cdef double[::1] steps = steps_a
    with nogil:
        for j in range(P):
            n1 = <int>(offs[j + 1] - offs[j])
            step = _new_tw(nets, offs[j], n1, d1, eps, &bad)
            if bad or not (step > 0.0):
                bad = True
                break
            x = ceil(1.0 / step - 1e-12)
            counts[j] = max_segments if x >= <double>max_segments else <long>x
            if conic and n1 == 3 and counts[j] > 1:
                counts[j] = _conic_count(nets, offs[j], d1, eps, counts[j])
            steps[j] = step
            total += counts[j]
    if bad:
        return None
    tt_a = np.empty(total)
    nd_a = np.empty(total)
    br_a = np.empty(total, dtype=np.uint8)
    cdef double[::1] tt = tt_a, nd = nd_a
    cdef unsigned char[::1] br = br_a
    m = 0
    with nogil:
        for j in range(P):
            pt0 = t0s[j]
            pt1 = t1s[j]
            inv = 1.0 / (<double>counts[j])
            dens = (1.0 / steps[j]) / _max(pt1 - pt0, 1e-300)
            if j == 0:
                tt[0] = pt0
                br[0] = 1
                nd[0] = 0.0
                m = 1
            # uniform_params: from_local(linspace(0, 1, count + 1)), exact ends
            x = pt0  # the previous parameter of this piece
            for i in range(1, counts[j] + 1):
                if i == counts[j]:
                    tt[m] = pt1
                else:
                    tt[m] = pt0 + ((<double>i) * inv + 0.0) * (pt1 - pt0)
                br[m] = i == counts[j]
                nd[m] = (tt[m] - x) * dens
                x = tt[m]
                m += 1
    # the kept samples: a break closing intervals that need at most one segment with the
    # next one goes
    keep_a = np.ones(total, dtype=np.uint8)
    cdef unsigned char[::1] keep = keep_a
    with nogil:
        acc = 0.0
        for i in range(1, total - 1):
            acc += nd[i]
            if br[i] and acc + nd[i + 1] <= 1.0:
                keep[i] = 0
            else:
                acc = 0.0
    return tt_a[keep_a.view(bool)]


# ------------------------------------------------------- a round of the edge sampler (session 10)

cdef inline double _seg_dist(const double* p, const double* a, const double* b) noexcept nogil:
    # edges._max_distances_to_segments of one point and one segment a -> b (a degenerate
    # segment is its point)
    cdef double abu = b[0] - a[0], abv = b[1] - a[1]
    cdef double L2 = abu * abu + abv * abv
    cdef double s, fu, fv
    s = _clip01(((p[0] - a[0]) * abu + (p[1] - a[1]) * abv) / (L2 if L2 > 0.0 else 1.0))
    if not (L2 > 0.0):
        s = 0.0
    fu = a[0] + s * abu
    fv = a[1] + s * abv
    return sqrt((p[0] - fu) * (p[0] - fu) + (p[1] - fv) * (p[1] - fv))


cdef inline Py_ssize_t _cell(const double[::1] knots, double x) noexcept nogil:
    # meshing._cell_index along one axis: searchsorted(knots, x, "right") - 1 clipped to
    # [0, len(knots) - 2], the piece lookup over the knots
    return _piece(knots, knots.shape[0] - 1, x)


cdef inline long _ceil_count(double x) noexcept nogil:
    # np.ceil(x).astype(np.int64), out-of-range and NaN as numpy gives them on x86-64
    cdef double c = ceil(x)
    if not (c < 9.2e18 and c > -9.2e18):
        return -9223372036854775807 - 1
    return <long>c


def use_round(const double[::1] t, const double[::1] breaks, const double[::1] t1s, const long[::1] offs,
              const double[:, ::1] nets, const double[::1] u_knots, const double[::1] v_knots,
              const unsigned char[:, ::1] cell_has, const long[:, ::1] cell_patch, const double[:, ::1] grad,
              const double[::1] s_u_knots, const double[::1] s_v_knots, const unsigned char[:, ::1] s_cell_has,
              const long[:, ::1] s_cell_patch, const double[::1] du_face, const double[::1] dv_face,
              bint seeds_differ, double spacing, double eps_sliver, double margin,
              long[::1] counts_sp, long[::1] counts, double[::1] sl, unsigned char[::1] inside,
              double[::1] h, double[:, ::1] box, long[::1] patch, const unsigned char[::1] jump):
    """One round of ``meshing._use_params_pass`` on a 2D pcurve (pieces as in
    :func:`chord_bulges`) for the samples ``t (K,)``: per interval the spacing count
    ``counts_sp``, the sliver term ``sl`` with the patch-wide gradient bound, whether the
    hull's box lies in its cell (``inside``), ``h`` and ``box`` of the bulge, the patch
    of its middle and ``counts`` (the split count before any local-gradient
    tightening).  The plan's knots, cell tables and gradient bounds; the seed layer's
    (``seeds_differ``: the seeds are not the plan itself).  An interval with pcurve
    breaks strictly inside gets ``meshing._bulge``'s cut values (session 13): the cuts'
    bulges, each plus the larger distance of its ends from the interval's chord, their
    largest, and the union of their boxes.  Returns False, computing nothing, when a
    break flagged in ``jump (P+1,)`` (the pieces do not meet there) lies strictly inside
    an interval (``_bulge`` raises there: left to numpy)."""
    cdef Py_ssize_t K = t.shape[0], P = t1s.shape[0], k, j, lo_, hi_, md, iu, iv, p, sp_p, ju, jv
    cdef double b, du0, dv0, need, u_lo, u_hi, v_lo, v_hi, su, sv, hc, g, s0, s1, hs, hk, dA, dB
    cdef double uv0[2]
    cdef double uv1[2]
    cdef double m[2]
    cdef double q0[2]
    cdef double q1[2]
    cdef double bx[4]
    cdef long c2
    cdef bint ins, cut = False
    with nogil:
        # every jump strictly inside the sampled range must be a sample
        for j in range(P + 1):
            b = breaks[j]
            if not (b > t[0] and b < t[K - 1]) or not jump[j]:
                continue
            lo_ = 0
            hi_ = K
            while lo_ < hi_:
                md = (lo_ + hi_) // 2
                if t[md] < b:
                    lo_ = md + 1
                else:
                    hi_ = md
            if lo_ >= K or t[lo_] != b:
                cut = True
                break
    if cut:
        return False
    with nogil:
        _eval_one(t[0], breaks, t1s, P, offs, nets, 3, uv1)
        for k in range(K - 1):
            uv0[0] = uv1[0]
            uv0[1] = uv1[1]
            _eval_one(t[k + 1], breaks, t1s, P, offs, nets, 3, uv1)
            _eval_one(0.5 * (t[k] + t[k + 1]), breaks, t1s, P, offs, nets, 3, m)
            iu = _cell(u_knots, m[0])
            iv = _cell(v_knots, m[1])
            p = cell_patch[iu, iv] if cell_has[iu, iv] else 0
            patch[k] = p
            if spacing > 0:
                sp_p = p
                if seeds_differ:
                    ju = _cell(s_u_knots, m[0])  # the seed cell
                    jv = _cell(s_v_knots, m[1])
                    sp_p = s_cell_patch[ju, jv] if s_cell_has[ju, jv] else 0
                du0 = fabs(uv1[0] - uv0[0]) / du_face[sp_p]
                dv0 = fabs(uv1[1] - uv0[1]) / dv_face[sp_p]
                # np.maximum (NaN wins), then / spacing
                if du0 != du0 or dv0 != dv0:
                    need = du0 + dv0
                else:
                    need = du0 if du0 >= dv0 else dv0
                need = need / spacing
                counts_sp[k] = _ceil_count(need - 1e-9)
            else:
                counts_sp[k] = 1
            # the first break after t[k] (breaks increasing)
            lo_ = 0
            hi_ = P + 1
            while lo_ < hi_:
                md = (lo_ + hi_) // 2
                if breaks[md] <= t[k]:
                    lo_ = md + 1
                else:
                    hi_ = md
            j = lo_
            if j <= P and breaks[j] < t[k + 1]:
                # _bulge's cut path: cut at every break inside; each cut's bulge (the
                # smaller of hull and conic) plus the larger distance of its two ends from
                # the chord uv0 -> uv1; the largest over the cuts (from 0), their boxes' union
                hk = 0.0
                box[k, 0] = INFINITY
                box[k, 1] = -INFINITY
                box[k, 2] = INFINITY
                box[k, 3] = -INFINITY
                s0 = t[k]
                q0[0] = uv0[0]
                q0[1] = uv0[1]
                while True:
                    if j <= P and breaks[j] < t[k + 1]:
                        s1 = breaks[j]
                        _eval_one(s1, breaks, t1s, P, offs, nets, 3, q1)
                    else:
                        s1 = t[k + 1]
                        q1[0] = uv1[0]
                        q1[1] = uv1[1]
                    _bulge_one(s0, s1, breaks, t1s, P, offs, nets, &hs, bx, &hc)
                    hs = _min(hs, hc)
                    dA = _seg_dist(q0, uv0, uv1)
                    dB = _seg_dist(q1, uv0, uv1)
                    hk = _max(hk, hs + _max(dA, dB))
                    box[k, 0] = _min(box[k, 0], bx[0])
                    box[k, 1] = _max(box[k, 1], bx[1])
                    box[k, 2] = _min(box[k, 2], bx[2])
                    box[k, 3] = _max(box[k, 3], bx[3])
                    if s1 == t[k + 1]:
                        break
                    s0 = s1
                    q0[0] = q1[0]
                    q0[1] = q1[1]
                    j += 1
                h[k] = hk
            else:
                _bulge_one(t[k], t[k + 1], breaks, t1s, P, offs, nets, &h[k], &box[k, 0], &hc)
                if hc < h[k]:
                    h[k] = hc
            u_lo = u_knots[iu]
            u_hi = u_knots[iu + 1]
            v_lo = v_knots[iv]
            v_hi = v_knots[iv + 1]
            su = margin * (u_hi - u_lo)
            sv = margin * (v_hi - v_lo)
            ins = (cell_has[iu, iv] != 0 and box[k, 0] >= u_lo - su and box[k, 1] <= u_hi + su
                   and box[k, 2] >= v_lo - sv and box[k, 3] <= v_hi + sv)
            inside[k] = ins
            g = hypot(grad[p, 0], grad[p, 1])
            sl[k] = h[k] * g
            c2 = 2 if (sl[k] > eps_sliver or not ins) else 1
            c2 = counts_sp[k] if counts_sp[k] >= c2 else c2
            counts[k] = 1 if c2 < 1 else (64 if c2 > 64 else c2)
    return True
