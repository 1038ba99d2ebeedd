# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled fast path of ratess.stepfile.check_entity_ids (session 12): the STEP text's
screens in two linear passes and a cycle check.

``ratess.stepfile.check_entity_ids_reference`` (regular expressions) is the reference.
:func:`strip` is ``_STRING_OR_COMMENT_RE.sub(b"''", data)`` byte for byte;
:func:`scan` finds, on the stripped text, what ``_INSTANCE_RE.findall`` and
``_REF_RE.findall`` find, and whether anything unusual is there (then the caller runs
the reference, which decides); :func:`has_cycle` is ``_has_reference_cycle`` on arrays.
Only integers and bytes: nothing here rounds.
"""
import numpy as np

cdef unsigned char QUOTE = 39, SLASH = 47, STAR = 42, HASH = 35, EQUALS = 61, SEMI = 59
cdef unsigned char PLUS = 43, ZERO = 48


cdef inline bint _ws(unsigned char c) noexcept:
    # Python's bytes \s: space, \t, \n, \v, \f, \r
    return c == 32 or (9 <= c <= 13)


cdef inline bint _digit(unsigned char c) noexcept:
    return 48 <= c <= 57


cdef inline Py_ssize_t _quotes(unsigned char[::1] out, Py_ssize_t o) noexcept:
    """Write the replacement ``''`` at ``out[o]``; the next free position."""
    out[o] = QUOTE
    out[o + 1] = QUOTE
    return o + 2


def strip(const unsigned char[::1] data):
    """``data`` with every string (``'...'``, ``''`` inside it a quote) and every
    comment (``/* ... */``) replaced by ``''``: ``re.sub`` of
    ``stepfile._STRING_OR_COMMENT_RE``, leftmost first, a string as long as the
    expression's backtracking makes it (a string that reaches the end of the text
    closes at the last doubled quote; with none it is no string, and the quote stays).
    Linear: a failed string or comment means there is no closing one further on."""
    cdef Py_ssize_t n = data.shape[0], i = 0, j, o = 0, close, last_pair
    cdef bint strings = True, comments = True
    out_a = bytearray(n)
    cdef unsigned char[::1] out = out_a
    cdef unsigned char c
    while i < n:
        c = data[i]
        if c == QUOTE and strings:
            j = i + 1
            close = -1
            last_pair = -1
            while j < n:
                if data[j] != QUOTE:
                    j += 1
                elif j + 1 < n and data[j + 1] == QUOTE:
                    last_pair = j
                    j += 2
                else:
                    close = j
                    break
            if close < 0:
                close = last_pair  # the expression backtracks to the last doubled quote
            if close >= 0:
                o = _quotes(out, o)
                i = close + 1
                continue
            strings = False  # no quote after i at all: no later string either
        elif c == SLASH and comments and i + 1 < n and data[i + 1] == STAR:
            j = i + 2
            close = -1
            while j + 1 < n:
                if data[j] == STAR and data[j + 1] == SLASH:
                    close = j + 1
                    break
                j += 1
            if close >= 0:
                o = _quotes(out, o)
                i = close + 1
                continue
            comments = False  # no "*/" after i: no later comment closes either
        out[o] = c
        o += 1
        i += 1
    return bytes(out_a[:o])


def scan(const unsigned char[::1] s):
    """``(unusual, ids (N,), offs (N+1,), refs (R,))`` of a stripped STEP text ``s``.

    ``unusual``: a ``#`` followed (after white space) by ten digits or more, an ``e`` or
    ``E`` followed by an optional ``+``, zeros and three digits the first of them not
    zero, or 101 digits in a row (the necessary conditions of the reference's
    ``_LONG_ID_RE`` and ``_BIG_REAL_RE`` matches); the arrays are then empty.  Else
    ``ids[k]`` is the number of the ``k``-th match of ``_INSTANCE_RE`` (``#N = ... ;``)
    in text order and ``refs[offs[k]:offs[k+1]]`` the numbers of the ``#M`` in its body,
    in order (every number has at most nine digits, or the text would be unusual)."""
    cdef Py_ssize_t n = s.shape[0], i, j, k, m, e, p, run = 0, hashes = 0, N = 0, R = 0
    cdef unsigned char c
    cdef long long v
    empty = np.zeros(0, dtype=np.int64)
    for i in range(n):
        c = s[i]
        if _digit(c):
            run += 1
            if run >= 101:
                return True, empty, np.zeros(1, dtype=np.int64), empty
            continue
        run = 0
        if c == HASH:
            hashes += 1
            j = i + 1
            while j < n and _ws(s[j]):
                j += 1
            k = j
            while k < n and _digit(s[k]) and k - j < 10:
                k += 1
            if k - j >= 10:
                return True, empty, np.zeros(1, dtype=np.int64), empty
        elif c == 101 or c == 69:  # e, E
            j = i + 1
            if j < n and s[j] == PLUS:
                j += 1
            while j < n and s[j] == ZERO:
                j += 1
            if j + 2 < n and 49 <= s[j] <= 57 and _digit(s[j + 1]) and _digit(s[j + 2]):
                return True, empty, np.zeros(1, dtype=np.int64), empty
    ids_a = np.empty(hashes, dtype=np.int64)
    offs_a = np.empty(hashes + 1, dtype=np.int64)
    refs_a = np.empty(hashes, dtype=np.int64)
    cdef long long[::1] ids = ids_a, offs = offs_a, refs = refs_a
    offs[0] = 0
    i = 0
    while i < n:
        if s[i] != HASH:
            i += 1
            continue
        j = i + 1
        k = j
        while k < n and _digit(s[k]):
            k += 1
        if k == j:
            i += 1
            continue
        m = k
        while m < n and _ws(s[m]):
            m += 1
        if m >= n or s[m] != EQUALS:
            i += 1
            continue
        e = m + 1
        while e < n and s[e] != SEMI:
            e += 1
        if e >= n:
            break  # no ";" after this "#N =": no later instance either
        v = 0
        for p in range(j, k):
            v = v * 10 + (s[p] - ZERO)
        ids[N] = v
        p = m + 1
        while p < e:
            if s[p] == HASH and p + 1 < e and _digit(s[p + 1]):
                p += 1
                v = 0
                while p < e and _digit(s[p]):
                    v = v * 10 + (s[p] - ZERO)
                    p += 1
                refs[R] = v
                R += 1
            else:
                p += 1
        N += 1
        offs[N] = R
        i = e + 1
    return False, ids_a[:N].copy(), offs_a[:N + 1].copy(), refs_a[:R].copy()


def has_cycle(Py_ssize_t n, const long long[::1] src, const long long[::1] dst):
    """Whether the graph of ``n`` entities with references ``src[k] -> dst[k]`` (entity
    positions, repeats allowed) has a cycle: entities all of whose references are
    removed are removed, one at a time (Kahn's algorithm); any left lie on or above a
    cycle.  ``stepfile._has_reference_cycle`` (one numpy pass per level) is the
    reference."""
    cdef Py_ssize_t E = src.shape[0], k, x, y, head = 0, tail = 0
    left_a = np.zeros(n, dtype=np.int64)
    start_a = np.zeros(n + 1, dtype=np.int64)
    back_a = np.empty(E, dtype=np.int64)
    queue_a = np.empty(n, dtype=np.int64)
    cdef long long[::1] left = left_a, start = start_a, back = back_a, queue = queue_a
    for k in range(E):
        left[src[k]] += 1
        start[dst[k] + 1] += 1
    for x in range(n):
        start[x + 1] += start[x]
    fill_a = start_a[:n].copy()
    cdef long long[::1] fill = fill_a
    for k in range(E):
        back[fill[dst[k]]] = src[k]
        fill[dst[k]] += 1
    for x in range(n):
        if left[x] == 0:
            queue[tail] = x
            tail += 1
    while head < tail:
        x = queue[head]
        head += 1
        for k in range(start[x], start[x + 1]):
            y = back[k]
            left[y] -= 1
            if left[y] == 0:
                queue[tail] = y
                tail += 1
    return tail < n
