# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled fast path of :func:`ratess.bezier._surface_restrict_many` (session 9): the
restriction of patches to parameter boxes by blossoming, along u then along v, with the
de Casteljau table of ``bezier._blossom_restrict_many`` (the same operations in the same
order, element by element, so the restricted nets are bit-identical to numpy's;
``tests/test_compiled_kernels.py`` compares).  The numpy code stays the reference and
the fallback; inputs are validated by the caller.
"""



def max_rows() -> int:
    return MAXN


def surface_restrict(const double[:, :, :, ::1] S, const double[::1] u0, const double[::1] u1,
                     const double[::1] v0, const double[::1] v1, double[:, :, :, ::1] out):
    """``out[k]`` = the net ``S[k]`` (or ``S[0]`` when ``S`` holds one net) restricted to
    ``[u0[k], u1[k]] x [v0[k], v1[k]]`` in its Bézier parameters.  ``S (1 or K, n+1,
    m+1, D)``, ``out (K, n+1, m+1, D)`` C-contiguous, ``n, m < max_rows()``."""
    cdef Py_ssize_t K = out.shape[0]
    cdef Py_ssize_t Ks = S.shape[0]
    cdef int n1 = <int>S.shape[1], m1 = <int>S.shape[2], D = <int>S.shape[3]
    cdef Py_ssize_t k, ks
    cdef int i, j, c
    with nogil:
        for k in range(K):
            ks = k if Ks > 1 else 0
            for i in range(n1):
                for j in range(m1):
                    for c in range(D):
                        out[k, i, j, c] = S[ks, i, j, c]
            for j in range(m1):  # along u: each (j, c) column
                for c in range(D):
                    _restrict_strided(&out[k, 0, j, c], m1 * D, n1, u0[k], u1[k])
            for i in range(n1):  # then along v: each (i, c) row of the result
                for c in range(D):
                    _restrict_strided(&out[k, i, 0, c], D, m1, v0[k], v1[k])


cdef inline void _pair(const double[:, :, :, ::1] S, Py_ssize_t p, int n1, int m1, const double* Bu,
                       const double* Bv, int du, int dv, double f, double* H) noexcept nogil:
    # the homogeneous point sum_j (sum_i Bu_i Q_ij) Bv_j of the net Q = S[p] (du = dv = 0),
    # or of its u (du = 1) or v (dv = 1) hodograph f (Q_i+1,j - Q_ij), as
    # bezier._eval_pairs' two contractions (over i, then over j)
    cdef int i, j, c
    cdef double tmp, acc
    for c in range(4):
        acc = 0.0
        for j in range(m1 - dv):
            tmp = 0.0
            for i in range(n1 - du):
                if du:
                    tmp = tmp + Bu[i] * (f * (S[p, i + 1, j, c] - S[p, i, j, c]))
                elif dv:
                    tmp = tmp + Bu[i] * (f * (S[p, i, j + 1, c] - S[p, i, j, c]))
                else:
                    tmp = tmp + Bu[i] * S[p, i, j, c]
            acc = acc + tmp * Bv[j]
        H[c] = acc


def surface_points(const double[:, :, :, ::1] S, const long[::1] patch, const double[::1] s,
                   const double[::1] t, double[:, ::1] out, int mode):
    """Point ``k`` of the patch ``S[patch[k]]`` at its Bézier parameters ``(s[k], t[k])``:
    ``out[k]`` = the projected point (``mode`` 0), the cross product ``s_u x s_v`` of
    its projected partials (1; the quotient rule of ``bezier._surface_first_derivs`` on
    the hodographs' points), or the point and both partials, ``(s, s_u, s_v)`` in a row
    of 9 (2; session 23).  ``S (P, n+1, m+1, 4)`` with ``n, m < max_rows()``, positive
    weights (validated nets); ``out (N, 3)`` (modes 0, 1) or ``(N, 9)`` (mode 2)."""
    cdef Py_ssize_t N = out.shape[0], k, p
    cdef int n1 = <int>S.shape[1], m1 = <int>S.shape[2], c
    cdef double Bu[MAXN]
    cdef double Bv[MAXN]
    cdef double Bu1[MAXN]
    cdef double Bv1[MAXN]
    cdef double H[4]
    cdef double Hu[4]
    cdef double Hv[4]
    cdef double P[3]
    cdef double su[3]
    cdef double sv[3]
    cdef double w0
    cdef double fu = <double>(n1 - 1), fv = <double>(m1 - 1)
    with nogil:
        for k in range(N):
            p = patch[k]
            _bern(n1 - 1, s[k], Bu)
            _bern(m1 - 1, t[k], Bv)
            _pair(S, p, n1, m1, Bu, Bv, 0, 0, 1.0, H)
            w0 = H[3]
            for c in range(3):
                P[c] = H[c] / w0
            if mode == 0:
                for c in range(3):
                    out[k, c] = P[c]
                continue
            if n1 > 1:
                _bern(n1 - 2, s[k], Bu1)
                _pair(S, p, n1, m1, Bu1, Bv, 1, 0, fu, Hu)
            else:
                Hu[0] = Hu[1] = Hu[2] = Hu[3] = 0.0
            if m1 > 1:
                _bern(m1 - 2, t[k], Bv1)
                _pair(S, p, n1, m1, Bu, Bv1, 0, 1, fv, Hv)
            else:
                Hv[0] = Hv[1] = Hv[2] = Hv[3] = 0.0
            for c in range(3):
                su[c] = (Hu[c] - P[c] * Hu[3]) / w0
                sv[c] = (Hv[c] - P[c] * Hv[3]) / w0
            if mode == 2:
                for c in range(3):
                    out[k, c] = P[c]
                    out[k, 3 + c] = su[c]
                    out[k, 6 + c] = sv[c]
                continue
            out[k, 0] = su[1] * sv[2] - su[2] * sv[1]
            out[k, 1] = su[2] * sv[0] - su[0] * sv[2]
            out[k, 2] = su[0] * sv[1] - su[1] * sv[0]


def bernstein(int n, const double[::1] t, double[:, ::1] out):
    """``out[k]`` = the Bernstein basis of degree ``n`` at ``t[k]``: the rows of
    ``bezier._bernstein`` (its recursion, operation by operation, so the values are
    bit-identical).  ``t (T,)``, ``out (T, n+1)`` C-contiguous, ``n < max_rows()``."""
    cdef Py_ssize_t T = t.shape[0], k
    with nogil:
        for k in range(T):
            _bern(n, t[k], &out[k, 0])
