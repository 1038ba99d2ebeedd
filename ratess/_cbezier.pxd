# The compiled loops' shared de Casteljau restriction and Bernstein recursion (inlined into
# each module that cimports them: ratess/_cbezier.pyx, ratess/_cedges.pyx).

cdef enum:
    MAXN = 32  # rows per parameter direction handled (degree <= 31; OCC's B-splines stop at 25)


cdef inline void _restrict_strided(double* base, Py_ssize_t stride, int n1, double a, double b) noexcept nogil:
    # the n1 coefficients base[0], base[stride], ... along one direction -> the blossoms
    # c[a^(n-i), b^i], in place: levels[j] holds the partial blossoms with j arguments b;
    # level 0 is updated in place from the first row up, level lev from level lev-1,
    # highest level first (each reads what is not yet rewritten)
    cdef double L[MAXN][MAXN]
    cdef int n = n1 - 1, step, lev, r
    cdef double a1 = 1.0 - a, b1 = 1.0 - b
    for r in range(n1):
        L[0][r] = base[r * stride]
    for step in range(n):
        for lev in range(step + 1, 0, -1):
            for r in range(n - step):
                L[lev][r] = b1 * L[lev - 1][r] + b * L[lev - 1][r + 1]
        for r in range(n - step):
            L[0][r] = a1 * L[0][r] + a * L[0][r + 1]
    for r in range(n1):
        base[r * stride] = L[r][0]


cdef inline void _bern(int n, double t, double* out) noexcept nogil:
    # bezier._bernstein for one parameter: the triangular recursion with its operations
    # (level 1 written down, 0 + t * B at the top), so the values are numpy's
    cdef double s = 1.0 - t
    cdef int k, i
    if n == 0:
        out[0] = 1.0
        return
    out[0] = s
    out[1] = t + 0.0
    for k in range(2, n + 1):
        out[k] = 0.0 + t * out[k - 1]
        for i in range(k - 1, 0, -1):
            out[i] = s * out[i] + t * out[i - 1]
        out[0] = s * out[0]
