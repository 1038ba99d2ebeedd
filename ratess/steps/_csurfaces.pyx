# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled fast path of :func:`ratess.steps.surfaces.surface_bounds_many` (session 9).

One C loop over the patches does, patch by patch, what the numpy code does with arrays
over all of them, with the same floating-point operations in the same order: the
translation to the centre of the control points' box (``new-t``, ``new-tw``), the
distance ``r`` of the farthest point, the homogeneous second hodographs (the factors
``n (n-1)``, ``n m``, ``m (m-1)`` applied as numpy applies them), Farin's weight points
(``new-w``, ``new-tw``), and the largest ``|R| + k |w|`` of each net.  No library
function other than ``sqrt`` is used, so the values are bit-identical to numpy's
(``tests/test_compiled_kernels.py`` compares).  The numpy code stays the reference and
the fallback; inputs are validated by the caller.

Two more loops in the same way (session 15): :func:`gradient_bounds`
(``ratess.steps.gradients.surface_gradient_bounds_many``, the edge sampler's local
gradients) and :func:`ruled_bounds` (``ratess.steps.extrusion.ruled_bounds``, the ruled
patches' certificate, which checks its nets itself), and the float part of the steps'
ulp rounding into (31), :func:`round_into_31`.

And (session 30) :func:`revolution_bounds_native`, ``ratess.steps.revolution.revolution_bounds``
of the rows whose face keeps the angles as its parameters: it also calls ``sin`` and
``cos``, which give numpy's values on this build (numpy's own ``tan``, ``arctan`` and
``hypot`` do not, so the rows that need them stay in numpy; the tests compare).
"""
from libc.math cimport sqrt, fabs, nextafter, INFINITY, sin, cos, ceil

DEF MAXN = 32  # rows per parameter direction handled (degree <= 31)
DEF MAXW = 34  # after the weight points: two more


def max_rows() -> int:
    return MAXN


cdef inline double _max(double a, double b) noexcept nogil:
    return a if a >= b else b


cdef inline double _min(double a, double b) noexcept nogil:
    return a if a <= b else b


cdef inline double _norm(double* x, int dd) noexcept nogil:
    # np.sqrt((x * x).sum(axis=-1)) of one point: the squares summed in order
    cdef double s = x[0] * x[0]
    cdef int c
    for c in range(1, dd):
        s = s + x[c] * x[c]
    return sqrt(s)


cdef double _net_max(double (*H)[MAXW][4], int p, int q, int dd, int weights, double k,
                     double (*W)[MAXW][4]) noexcept nogil:
    # max over the net (after weight points when asked) of sqrt(sum R^2) + k |w|;
    # H: p x q entries of dd + 1 coordinates; W: scratch of (p + 2) x (q + 2)
    cdef int a, b, c, pp, qq
    cdef double v, best
    cdef double (*X)[MAXW][4]
    if weights:
        # along the first axis: first row, midpoints, last row (bezier/_weight_points_1d)
        for b in range(q):
            for c in range(dd + 1):
                W[0][b][c] = H[0][b][c]
                for a in range(p - 1):
                    W[a + 1][b][c] = 0.5 * (H[a][b][c] + H[a + 1][b][c])
                W[p][b][c] = H[p - 1][b][c]
        pp = p + 1
        # along the second axis, from W into H (H is no longer needed)
        for a in range(pp):
            for c in range(dd + 1):
                H[a][0][c] = W[a][0][c]
                for b in range(q - 1):
                    H[a][b + 1][c] = 0.5 * (W[a][b][c] + W[a][b + 1][c])
                H[a][q][c] = W[a][q - 1][c]
        qq = q + 1
        X = H
    else:
        pp = p
        qq = q
        X = H
    best = 0.0
    for a in range(pp):
        for b in range(qq):
            v = _norm(X[a][b], dd) + k * fabs(X[a][b][dd])
            if (a == 0 and b == 0) or v > best:
                best = v
    return best


def surface_bounds(const double[:, :, :, ::1] S, const double[::1] eps, int translate, int weights,
                   double[:, ::1] D, double[::1] scale, double[::1] r_out, double[::1] w_min_out,
                   double[::1] k_out, unsigned char[::1] flat_out, double[:, ::1] center_out):
    """The fields of ``surface_bounds_many(S, eps, method)`` written into the output
    arrays: ``translate`` for the ``-t`` methods, ``weights`` for the ``-w`` ones.

    ``S (K, n+1, m+1, d+1)`` with ``n, m < max_rows()`` and ``d <= 3``; ``eps (K,)``;
    ``D (K, 3)``, ``scale, r_out, w_min_out, k_out (K,)``, ``flat_out (K,)`` (0/1),
    ``center_out (K, d)``."""
    cdef Py_ssize_t K = S.shape[0]
    cdef int n1 = <int>S.shape[1]
    cdef int m1 = <int>S.shape[2]
    cdef int dd = <int>S.shape[3] - 1
    cdef int n = n1 - 1
    cdef int m = m1 - 1
    cdef Py_ssize_t i
    cdef int a, b, c
    cdef double wm, w, x, rr, e, k, mn, mx, fu, fv
    cdef double T[MAXN][MAXN][4]      # the (translated) net
    cdef double P[MAXN][MAXN][3]      # its points
    cdef double Q[MAXN][MAXN][4]      # first differences
    cdef double H[MAXW][MAXW][4]
    cdef double W[MAXW][MAXW][4]
    cdef double cen[3]
    fu = <double>(n * (n - 1)) if n >= 2 else 0.0
    fv = <double>(m * (m - 1)) if m >= 2 else 0.0
    with nogil:
        for i in range(K):
            wm = S[i, 0, 0, dd]
            for a in range(n1):
                for b in range(m1):
                    wm = _min(wm, S[i, a, b, dd])
            for a in range(n1):
                for b in range(m1):
                    w = S[i, a, b, dd]
                    for c in range(dd):
                        P[a][b][c] = S[i, a, b, c] / w
                        T[a][b][c] = S[i, a, b, c]
                    T[a][b][dd] = w
            for c in range(dd):
                cen[c] = 0.0
            if translate:
                for c in range(dd):
                    mn = P[0][0][c]
                    mx = P[0][0][c]
                    for a in range(n1):
                        for b in range(m1):
                            mn = _min(mn, P[a][b][c])
                            mx = _max(mx, P[a][b][c])
                    cen[c] = 0.5 * (mn + mx)
                for a in range(n1):
                    for b in range(m1):
                        for c in range(dd):
                            T[a][b][c] = S[i, a, b, c] - S[i, a, b, dd] * cen[c]
                            P[a][b][c] = P[a][b][c] - cen[c]
            for c in range(dd):
                center_out[i, c] = cen[c]
            rr = 0.0
            for a in range(n1):
                for b in range(m1):
                    x = _norm(P[a][b], dd)
                    if (a == 0 and b == 0) or x > rr:
                        rr = x
            e = eps[i]
            flat_out[i] = 0 if e < 2.0 * rr else 1
            k = rr - e if e < rr else 0.0
            k_out[i] = k
            r_out[i] = rr
            w_min_out[i] = wm
            scale[i] = 8.0 * e * wm
            D[i, 0] = 0.0
            D[i, 1] = 0.0
            D[i, 2] = 0.0
            if flat_out[i]:
                continue
            # S_uu: n (n-1) * the second difference along u
            if n >= 2:
                for a in range(n - 1):
                    for b in range(m1):
                        for c in range(dd + 1):
                            H[a][b][c] = fu * ((T[a + 2][b][c] - T[a + 1][b][c]) - (T[a + 1][b][c] - T[a][b][c]))
                D[i, 0] = _net_max(H, n - 1, m1, dd, weights, k, W)
            # S_uv: m * the v difference of (n * the u difference)
            if n >= 1 and m >= 1:
                for a in range(n):
                    for b in range(m1):
                        for c in range(dd + 1):
                            Q[a][b][c] = <double>n * (T[a + 1][b][c] - T[a][b][c])
                for a in range(n):
                    for b in range(m):
                        for c in range(dd + 1):
                            H[a][b][c] = <double>m * (Q[a][b + 1][c] - Q[a][b][c])
                D[i, 1] = _net_max(H, n, m, dd, weights, k, W)
            # S_vv: m (m-1) * the second difference along v
            if m >= 2:
                for a in range(n1):
                    for b in range(m - 1):
                        for c in range(dd + 1):
                            H[a][b][c] = fv * ((T[a][b + 2][c] - T[a][b + 1][c]) - (T[a][b + 1][c] - T[a][b][c]))
                D[i, 2] = _net_max(H, n1, m - 1, dd, weights, k, W)


def gradient_bounds(const double[:, :, :, ::1] S, double[:, ::1] out):
    """:func:`ratess.steps.gradients.surface_gradient_bounds_many` patch by patch
    (session 15), with its floating-point operations in its order: the points ``P / w``,
    the centre of their box, the farthest point's distance ``rho``, ``R~ = R - c w``, and
    per direction ``deg * max(|Delta R~| + rho |Delta w|) / w_min``.  ``S (K, n+1, m+1,
    d+1)`` finite with positive weights (checked by the caller), ``d <= 3``; ``out (K,
    2)``."""
    cdef Py_ssize_t K = S.shape[0], k
    cdef int n1 = <int>S.shape[1], m1 = <int>S.shape[2], D = <int>S.shape[3]
    cdef int dd = D - 1
    cdef int i, j, c, di, dj, axis, deg
    cdef double lo[3]
    cdef double hi[3]
    cdef double cc[3]
    cdef double x[3]
    cdef double w, w_min, rho, s, v, best, wa, wb
    for k in range(K):
        w_min = S[k, 0, 0, dd]
        for c in range(dd):
            lo[c] = S[k, 0, 0, c] / w_min
            hi[c] = lo[c]
        for i in range(n1):
            for j in range(m1):
                w = S[k, i, j, dd]
                if w < w_min:
                    w_min = w
                for c in range(dd):
                    v = S[k, i, j, c] / w
                    if v < lo[c]:
                        lo[c] = v
                    if v > hi[c]:
                        hi[c] = v
        for c in range(dd):
            cc[c] = 0.5 * (lo[c] + hi[c])
        rho = 0.0
        for i in range(n1):
            for j in range(m1):
                w = S[k, i, j, dd]
                for c in range(dd):
                    x[c] = S[k, i, j, c] / w - cc[c]
                s = x[0] * x[0]
                for c in range(1, dd):
                    s = s + x[c] * x[c]
                s = sqrt(s)
                if (i == 0 and j == 0) or s > rho:
                    rho = s
        for axis in range(2):
            deg = n1 - 1 if axis == 0 else m1 - 1
            if deg == 0:
                out[k, axis] = 0.0
                continue
            di = 1 if axis == 0 else 0
            dj = 1 - di
            best = 0.0
            for i in range(n1 - di):
                for j in range(m1 - dj):
                    wa = S[k, i, j, dd]
                    wb = S[k, i + di, j + dj, dd]
                    for c in range(dd):
                        x[c] = (S[k, i + di, j + dj, c] - cc[c] * wb) - (S[k, i, j, c] - cc[c] * wa)
                    s = x[0] * x[0]
                    for c in range(1, dd):
                        s = s + x[c] * x[c]
                    v = sqrt(s) + rho * fabs(wb - wa)
                    if (i == 0 and j == 0) or v > best:
                        best = v
            out[k, axis] = deg * best / w_min


cdef inline double _maxn(double best, double v) noexcept nogil:
    # numpy's max of (best, v): NaN once either is NaN
    if best != best:
        return best
    if v != v or v > best:
        return v
    return best


cdef inline double _minn(double best, double v) noexcept nogil:
    # numpy's min of (best, v): NaN once either is NaN
    if best != best:
        return best
    if v != v or v < best:
        return v
    return best


cdef void _curve_bounds(double (*P)[3], double* w, int n1, double* G, double* M) noexcept nogil:
    # ratess.steps.extrusion.curve_derivative_bounds of one curve, in its order
    cdef int n = n1 - 1, i, c
    cdef double lo[3]
    cdef double hi[3]
    cdef double cc[3]
    cdef double x[3]
    cdef double rho, wmin, dQ, dw, d2Q, d2w, s, g
    for c in range(3):
        lo[c] = P[0][c]
        hi[c] = P[0][c]
    wmin = w[0]
    for i in range(n1):
        for c in range(3):
            lo[c] = _minn(lo[c], P[i][c])
            hi[c] = _maxn(hi[c], P[i][c])
        wmin = _minn(wmin, w[i])
    for c in range(3):
        cc[c] = 0.5 * (lo[c] + hi[c])
    rho = 0.0
    for i in range(n1):
        for c in range(3):
            x[c] = P[i][c] - cc[c]
        s = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        rho = s if i == 0 else _maxn(rho, s)
    dQ = 0.0
    dw = 0.0
    for i in range(n):
        for c in range(3):
            x[c] = (P[i + 1][c] - cc[c]) * w[i + 1] - (P[i][c] - cc[c]) * w[i]
        s = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        dQ = s if i == 0 else _maxn(dQ, s)
        s = fabs(w[i + 1] - w[i])
        dw = s if i == 0 else _maxn(dw, s)
    g = (n * dQ + n * dw * rho) / wmin
    d2Q = 0.0
    d2w = 0.0
    if n >= 2:
        for i in range(n - 1):
            for c in range(3):
                x[c] = (((P[i + 2][c] - cc[c]) * w[i + 2] - (P[i + 1][c] - cc[c]) * w[i + 1])
                        - ((P[i + 1][c] - cc[c]) * w[i + 1] - (P[i][c] - cc[c]) * w[i]))
            s = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
            d2Q = s if i == 0 else _maxn(d2Q, s)
            s = fabs((w[i + 2] - w[i + 1]) - (w[i + 1] - w[i]))
            d2w = s if i == 0 else _maxn(d2w, s)
    G[0] = g
    M[0] = (<double>(n * (n - 1)) * d2Q + 2.0 * n * dw * g + <double>(n * (n - 1)) * d2w * rho) / wmin


def ruled_bounds(const double[:, :, :, ::1] H, double[:, ::1] out):
    """:func:`ratess.steps.extrusion.ruled_bounds` net by net (session 15), the same
    operations in the same order: ``(M_A + M_D, G_D, 0)`` of the ruled nets ``H (K, n+1,
    2, 4)``, ``n + 1 <= 32``, +inf rows where a weight is not positive or an entry not
    finite; ``out (K, 3)``."""
    cdef Py_ssize_t K = H.shape[0], k
    cdef int n1 = <int>H.shape[1], i, c, r, good
    cdef double P0[MAXN][3]
    cdef double Dd[MAXN][3]
    cdef double w[MAXN]
    cdef double v, GA, MA, GD, MD
    for k in range(K):
        good = 1
        for i in range(n1):
            for r in range(2):
                if not H[k, i, r, 3] > 0:
                    good = 0
                for c in range(4):
                    v = H[k, i, r, c]
                    if v != v or v - v != 0.0:  # NaN or infinite
                        good = 0
        if not good:
            out[k, 0] = INFINITY
            out[k, 1] = INFINITY
            out[k, 2] = INFINITY
            continue
        for i in range(n1):
            w[i] = H[k, i, 0, 3]
            for c in range(3):
                P0[i][c] = H[k, i, 0, c] / H[k, i, 0, 3]
                Dd[i][c] = H[k, i, 1, c] / H[k, i, 1, 3] - P0[i][c]
        _curve_bounds(P0, w, n1, &GA, &MA)
        _curve_bounds(Dd, w, n1, &GD, &MD)
        out[k, 0] = MA + MD
        out[k, 1] = GD
        out[k, 2] = 0.0


def round_into_31(const double[:, ::1] D, const double[::1] scale, double[::1] du, double[::1] dv,
                  const unsigned char[::1] move_u, const unsigned char[::1] move_v,
                  unsigned char[::1] status, long[::1] at, double safe, int float_ulps, int max_steps):
    """The float part of :func:`ratess.steps.surfaces._round_into_31`, patch by patch
    (session 15), in place on ``du, dv (K,)``: each step moves ``du`` down one ulp where
    ``move_u`` (``dv`` where ``move_v``) until the float left side of (31) passes with the
    margin ``safe``.  ``status[k]``: 0
    passed; 1 the float test was inconclusive at step ``at[k] >= float_ulps`` (the
    caller goes on from there with exact arithmetic, the steps not yet moved); 2 no pass
    within ``max_steps`` steps."""
    cdef Py_ssize_t K = du.shape[0], k
    cdef int it, mu, mv
    cdef double u, v, lhs, st
    for k in range(K):
        u = du[k]
        v = dv[k]
        st = scale[k]
        mu = move_u[k]
        mv = move_v[k]
        status[k] = 2
        at[k] = max_steps
        for it in range(max_steps):
            lhs = D[k, 0] * u * u + 2.0 * D[k, 1] * u * v + D[k, 2] * v * v
            if lhs * safe <= st:
                status[k] = 0
                at[k] = it
                break
            if it >= float_ulps and lhs <= st * safe:
                status[k] = 1
                at[k] = it
                break
            if mu:
                u = nextafter(u, 0.0)
            if mv:
                v = nextafter(v, 0.0)
        du[k] = u
        dv[k] = v


# 2 pi and pi / 2 as revolution._cos_sin_ranges computes them (2.0 * math.pi, 0.5 * math.pi:
# exact scalings of the double nearest pi)
cdef double _TWO_PI = 2.0 * 3.141592653589793
cdef double _PI = 3.141592653589793
cdef double _HALF_PI = 0.5 * 3.141592653589793


cdef inline bint _has_angle(double t, double lo, double hi) noexcept nogil:
    # revolution._cos_sin_ranges.has: an angle t + 2 pi n inside [lo, hi]
    cdef double n = ceil((lo - t) / _TWO_PI)
    return t + _TWO_PI * n <= hi


def revolution_bounds_native(const double[::1] R, const double[::1] r, const long[::1] code,
                             const double[:, ::1] box, double[:, ::1] out):
    """``ratess.steps.revolution.revolution_bounds`` of ``K`` rows whose face keeps the
    angles as its parameters (``native`` true on every row): ``R, r, code (K,)`` (the
    kind's index in ``revolution.KINDS``), ``box (K, 4)``; fills ``out (K, 3)``.

    There ``angle_bounds`` gives ``θ' = φ' = 1`` and ``θ'' = φ'' = 0`` and the angles are
    the parameters, so numpy's rows reduce, exactly, to the ones below:
    ``rho sqrt(0² + 1⁴) = rho``, ``1 |sin a|``, ``(1 · 1 · r) smax = r smax`` and
    ``r sqrt(0² + 1⁴) = r`` (each factor 1 or a square root of 1 is exact).  The rest is
    numpy's operations in numpy's order."""
    cdef Py_ssize_t K = box.shape[0], i
    cdef double sa, lo, hi, cl, ch, cmax, cmin, smax, rho
    for i in range(K):
        if code[i] >= 2:  # cylinder (sin a = 0) and cone (r = a)
            sa = sin(r[i]) if code[i] == 3 else 0.0
            rho = _maxn(fabs(R[i] + box[i, 2] * sa), fabs(R[i] + box[i, 3] * sa))
            out[i, 0] = rho
            out[i, 1] = fabs(sa)
            out[i, 2] = 0.0
        else:  # torus and sphere: phi over [box[i, 2], box[i, 3]]
            lo = box[i, 2]
            hi = box[i, 3]
            cl = cos(lo)
            ch = cos(hi)
            cmax = 1.0 if _has_angle(0.0, lo, hi) else _maxn(cl, ch)
            cmin = -1.0 if _has_angle(_PI, lo, hi) else _minn(cl, ch)
            if _has_angle(_HALF_PI, lo, hi) or _has_angle(-_HALF_PI, lo, hi):
                smax = 1.0
            else:
                smax = _maxn(fabs(sin(lo)), fabs(sin(hi)))
            rho = _maxn(fabs(R[i] + r[i] * cmax), fabs(R[i] + r[i] * cmin))
            out[i, 0] = rho
            out[i, 1] = r[i] * smax
            out[i, 2] = r[i]
