# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled fast path of :func:`ratess.steps.triangles.triangle_ratio` (session 9).

One C loop over the triangles does what the vectorized numpy code does with arrays:
the same floating-point operations in the same order, triangle by triangle (edges,
normalization, the three edge-slope candidates, the golden-section search in ``log a``
on the proven bracket).  Only ``exp``/``log`` come from the C library instead of numpy's
own loops, so a value may differ from the numpy path in its last bits; every value is
still ``diam_a(T)^2`` at an ``a`` the search evaluated (or the exact degenerate /
diagonal formula), which is what makes it a certificate (docs/bounds.md, sections 2-5):
``tests/test_compiled_kernels.py`` recomputes each value from the ``a`` returned here.

The numpy implementation stays the reference (``triangles._min_diam2``) and the
fallback when this module is not built.  Inputs are validated by the caller.
"""
from libc.math cimport sqrt, exp, log, fabs, INFINITY

cdef double _GOLD = 0.5 * (sqrt(5.0) - 1.0)
cdef double _ONE_PLUS = 1.0 + 8.0 * 2.220446049250313e-16


cdef inline double _max(double a, double b) noexcept nogil:
    # np.maximum without NaN (none arises here): the larger value
    return a if a >= b else b


cdef inline double _min(double a, double b) noexcept nogil:
    return a if a <= b else b


cdef inline double _diam2(double A, double B, double* U, double* W, double cross2) noexcept nogil:
    # triangles._diam2 for one triangle
    cdef double e0 = A * U[0] + B * W[0]
    cdef double e1 = A * U[1] + B * W[1]
    cdef double e2 = A * U[2] + B * W[2]
    cdef double emax = _max(_max(e0, e1), e2)
    cdef double den = A * B * cross2
    cdef bint acute = (2.0 * emax < e0 + e1 + e2) and (den > 0.0)
    cdef double circ
    if acute:
        circ = (e0 * e1) * e2 / den
        return _max(circ, emax)
    return emax


cdef inline double _f_log(double t, double Du, double Dm, double Dv, double* U, double* W,
                          double c2, double* a_at) noexcept nogil:
    cdef double a = exp(t)
    a_at[0] = a
    return _diam2(Du + a * Dm, Dv + Dm / a, U, W, c2)


cdef double _min_diam2_one(double Duu, double Duv, double Dvv, double* du, double* dv,
                           double cross, int iterations, double* a_best) noexcept nogil:
    # triangles._min_diam2 for one triangle; a_best receives the a of the returned value
    # (0 where no a is chosen: collinear, or D_uv = 0)
    cdef double U[3]
    cdef double W[3]
    cdef double q[3]
    cdef double s[3]
    cdef double dk[3]
    cdef double cross2 = cross * cross
    cdef double a, V, c, lo, hi, s_min, s_max, a_lo, a_hi
    cdef double x1, x2, f1, f2, best, w, xn, fn, a1, a2, an, best_a
    cdef bint settled, ok, left
    cdef int k, it
    for k in range(3):
        U[k] = du[k] * du[k]
        W[k] = dv[k] * dv[k]
        q[k] = Duu * U[k] + 2.0 * Duv * fabs(du[k] * dv[k]) + Dvv * W[k]
    a_best[0] = 0.0
    if cross == 0.0:
        return _max(_max(q[0], q[1]), q[2])
    if Duv == 0.0:
        return _diam2(Duu, Dvv, U, W, cross2)
    settled = False
    V = INFINITY
    best_a = 0.0
    for k in range(3):
        ok = (U[k] > 0.0) and (W[k] > 0.0)
        if ok:
            a = sqrt(W[k] / U[k])
            dk[k] = _diam2(Duu + a * Duv, Dvv + Duv / a, U, W, cross2)
            if dk[k] <= q[k] * _ONE_PLUS:
                settled = True
            if dk[k] < V:  # (np.minimum keeps the first of equal values: the same value)
                V = dk[k]
                best_a = a
    a_best[0] = best_a
    if iterations <= 0 or settled:
        return V
    # the bracket of the optimum (triangles._min_diam2_reference)
    lo = 0.0
    hi = INFINITY
    for k in range(3):
        s[k] = sqrt(W[k] / U[k]) if U[k] > 0.0 else INFINITY
        c = _max(V - Duu * U[k] - Dvv * W[k], 0.0)
        a_hi = c / (Duv * U[k]) if U[k] > 0.0 else INFINITY
        a_lo = Duv * W[k] / c if (W[k] > 0.0 and c > 0.0) else 0.0
        lo = _max(lo, a_lo)
        hi = _min(hi, a_hi)
    s_min = _min(_min(s[0], s[1]), s[2])
    s_max = _max(_max(s[0], s[1]), s[2])
    lo = _max(lo, s_min)
    hi = _min(hi, s_max)
    hi = _max(hi, lo)
    if not ((lo > 0.0) and (hi < INFINITY)):
        return V
    # triangles._golden_min_fast on [log lo, log hi]
    lo = log(lo)
    hi = log(hi)
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = _f_log(x1, Duu, Duv, Dvv, U, W, cross2, &a1)
    f2 = _f_log(x2, Duu, Duv, Dvv, U, W, cross2, &a2)
    if f2 < f1:
        best, best_a = f2, a2
    else:
        best, best_a = f1, a1
    for it in range(iterations):
        left = f1 < f2
        if left:
            hi = x2
        else:
            lo = x1
        w = _GOLD * (hi - lo)
        xn = hi - w if left else lo + w
        fn = _f_log(xn, Duu, Duv, Dvv, U, W, cross2, &an)
        if left:
            x2, x1, f2, f1, a2, a1 = x1, xn, f1, fn, a1, an
        else:
            x1, x2, f1, f2, a1, a2 = x2, xn, f2, fn, a2, an
        if fn < best:
            best, best_a = fn, an
    if best < V:
        a_best[0] = best_a
        return best
    return V


def triangle_ratios(const double[:, ::1] D, const double[::1] scale, const double[:, :, ::1] tri,
                    int iterations, double[::1] out, double[::1] a_out):
    """``out[i]`` = :func:`ratess.steps.triangles.triangle_ratio` of triangle ``i``;
    ``a_out[i]`` the metric parameter ``a`` (in the normalized bounds' terms, the same
    ``a`` as unnormalized) of that value, 0 where none is chosen.

    ``D (T, 3)``, ``scale (T,)``, ``tri (T, 3, 2)``, ``out, a_out (T,)``; all float64,
    C-contiguous, validated by the caller (finite, ``D >= 0``, ``scale > 0``)."""
    cdef Py_ssize_t T = tri.shape[0]
    cdef Py_ssize_t i
    cdef int k
    cdef double ed[3][2]
    cdef double du[3]
    cdef double dv[3]
    cdef double h, cross, Dmax, dn, d2, ab
    with nogil:
        for i in range(T):
            # edge k is opposite vertex k: tri[[2, 0, 1]] - tri[[1, 2, 0]]
            ed[0][0] = tri[i, 2, 0] - tri[i, 1, 0]
            ed[0][1] = tri[i, 2, 1] - tri[i, 1, 1]
            ed[1][0] = tri[i, 0, 0] - tri[i, 2, 0]
            ed[1][1] = tri[i, 0, 1] - tri[i, 2, 1]
            ed[2][0] = tri[i, 1, 0] - tri[i, 0, 0]
            ed[2][1] = tri[i, 1, 1] - tri[i, 0, 1]
            h = 0.0
            for k in range(3):
                h = _max(h, fabs(ed[k][0]))
                h = _max(h, fabs(ed[k][1]))
            a_out[i] = 0.0
            if not (h > 0.0):
                out[i] = 0.0
                continue
            for k in range(3):
                du[k] = ed[k][0] / h
                dv[k] = ed[k][1] / h
            cross = -(du[2] * dv[1] - dv[2] * du[1])
            Dmax = _max(_max(D[i, 0], D[i, 1]), D[i, 2])
            dn = Dmax if Dmax > 0.0 else 1.0
            d2 = _min_diam2_one(D[i, 0] / dn, D[i, 1] / dn, D[i, 2] / dn, du, dv, cross, iterations, &ab)
            a_out[i] = ab
            out[i] = d2 * Dmax * (h * h) / scale[i]
