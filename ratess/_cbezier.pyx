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
