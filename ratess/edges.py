"""Edges sampled once: the parameters at which every B-rep edge is discretized.

Every edge gets one increasing parameter array ``t`` (its own parameter, the one its 3D
curve and all its pcurves share).  Every face that uses the edge takes exactly these
parameters: the 3D mesh vertices are the edge curve's points ``C(t_k)`` and the face's
boundary in (u, v) is ``pcurve(t_k)``.  That sharing is what makes the mesh watertight;
nothing is merged by coordinates afterwards.

The parameters are the union of what the edge and each adjacent face need:

* the 3D curve's Bézier breaks and the curve bound of ``ratess.steps.curves`` on each
  piece (chords within ``eps`` of the edge curve);
* per face use: the pcurve's own breaks, its crossings with the face's knot lines (so
  that no boundary chord leaves a Bézier patch), and a spacing no coarser than the face's
  grid step in each direction;
* the sliver bound: the (u, v) region between a pcurve piece and its chord, mapped
  through the surface, must stay within the face's sliver allowance.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bezier import _bernstein, _blossom_restrict_many, _uclip
from .brep import PiecewiseCurve, from_local, to_local

__all__ = [
    "COMPILED",
    "EdgeSamples",
    "bernstein_roots",
    "bernstein_roots_many",
    "chord_bulge",
    "evaluate",
    "merge_params",
    "subdivide",
    "uniform_params",
]


@dataclass
class EdgeSamples:
    """The discretization of one edge: ``t (K,)`` increasing from ``t0`` to ``t1`` and the
    3D points ``points (K, 3)`` (all equal to the vertex for a degenerate edge)."""

    t: np.ndarray
    points: np.ndarray


try:  # the compiled loops of evaluate and _chord_bulge_parts, built at install with a C compiler (setup.py)
    from ._cedges import chord_bulges as _compiled_bulges, evaluate_points as _compiled_points
    from ._cedges import max_rows as _compiled_max_rows
    _COMPILED_ROWS = _compiled_max_rows()
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_bulges = _compiled_points = None
    _COMPILED_ROWS = 0

#: Whether the curve evaluation and the pcurve chord bulges run the compiled loops
#: (``ratess._cedges``); False: the numpy paths, the same values up to rounding.
COMPILED = _compiled_bulges is not None


def piece_index(curve: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    """Index of the piece holding each parameter.  ``t (K,)`` -> ``(K,)`` int, clipped to
    the first/last piece outside the range."""
    if len(curve.pieces) == 1:
        return np.zeros(np.shape(t), dtype=np.intp)
    breaks = curve.breaks
    k = np.searchsorted(breaks, t, side="right") - 1
    return _uclip(k, 0, len(curve.pieces) - 1)


def evaluate(curve: PiecewiseCurve, t) -> np.ndarray:
    """Projected points of a piecewise rational Bézier curve.  ``t (K,)`` -> ``(K, d)``.

    Runs the compiled loop (``ratess._cedges.evaluate_points``) when it is built, else
    :func:`_evaluate_numpy`, its reference: the same Bernstein rows; the products may
    differ in the last bit or two (tests/test_compiled_kernels.py)."""
    if not (isinstance(t, np.ndarray) and t.ndim == 1 and t.dtype == np.float64):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if _compiled_points is not None:
        offs, nets, rows = curve.net_table()
        if rows <= _COMPILED_ROWS and nets.shape[1] <= 4:
            breaks, t1s, _ = curve.piece_table()
            out = np.empty((t.shape[0], nets.shape[1] - 1))
            if t.shape[0]:
                _compiled_points(t if t.flags.c_contiguous else np.ascontiguousarray(t), breaks, t1s, offs, nets, out)
            return out
    return _evaluate_numpy(curve, t)


def _evaluate_numpy(curve: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    """:func:`evaluate` in numpy (``t (K,)`` float64): the reference of the compiled loop
    and its fallback."""
    pieces = curve.pieces
    # the pieces' nets were validated when the curve was built: evaluate them unchecked
    # (the same Bernstein products as curve_eval)
    if len(pieces) == 1:  # (the same products as the loop below, without its selections)
        p = pieces[0]
        H = _bernstein(p.net.shape[0] - 1, to_local(t, p.t0, p.t1)) @ p.net
        return H[:, :-1] / H[:, -1:]
    d = pieces[0].net.shape[1] - 1
    nT = t.shape[0]
    out = np.empty((nT, d))
    breaks, t1s, n1 = curve.piece_table()  # (curve.breaks, the pieces' t1, one degree's n + 1)
    k = _uclip(np.searchsorted(breaks, t, side="right") - 1, 0, len(pieces) - 1)  # piece_index
    if nT and n1 is not None:
        # one degree: every point's Bernstein row in one call (the recursion is
        # element-wise, so the rows equal those of per-piece calls bit for bit), then each
        # piece's product on its rows: grouped by a stable sort (each piece's rows in the
        # order B[k == j] gives them), each group from a fresh copy as before (a product's
        # rounding depends on its row count, so the groups must stay the same), one
        # projection
        t1 = t1s[k]
        B = _bernstein(n1 - 1, (t - breaks[:-1][k]) / (t1 - breaks[:-1][k]))  # to_local
        if k[0] == k[-1] and (nT < 3 or not (k != k[0]).any()):  # one piece: one group
            H = B @ pieces[int(k[0])].net
            return H[:, :-1] / H[:, -1:]
        order = np.argsort(k, kind="stable")
        ks = k[order]
        Bs = B[order]
        cuts = [0, *(np.flatnonzero(ks[1:] != ks[:-1]) + 1).tolist(), nT]
        js = ks[cuts[:-1]].tolist()
        parts = [Bs[a:b].copy() @ pieces[j].net for a, b, j in zip(cuts[:-1], cuts[1:], js)]
        H = np.concatenate(parts)
        out[order] = H[:, :-1] / H[:, -1:]
        return out
    for j in np.unique(k):
        sel = k == j
        p = pieces[j]
        H = _bernstein(p.net.shape[0] - 1, to_local(t[sel], p.t0, p.t1)) @ p.net
        out[sel] = H[:, :-1] / H[:, -1:]
    return out


_UNIT_STEPS: dict = {}  # count -> np.linspace(0, 1, count + 1), read-only


def uniform_params(t0: float, t1: float, count: int) -> np.ndarray:
    """``count`` equal intervals on ``[t0, t1]``: ``(count+1,)`` parameters, exact ends."""
    count = max(int(count), 1)
    s = _UNIT_STEPS.get(count)
    if s is None:
        s = np.linspace(0.0, 1.0, count + 1)
        if count <= 4096:
            s.flags.writeable = False
            _UNIT_STEPS[count] = s
    out = from_local(s, t0, t1)
    out[0], out[-1] = t0, t1
    return out


def merge_params(arrays, t0: float, t1: float) -> np.ndarray:
    """Sorted union of parameter arrays clipped to ``[t0, t1]``, with both ends, dropping
    values closer than a relative 1e-9 of the range to a kept neighbour (the same
    parameter found twice — a knot crossing seen from two faces, a pcurve break — must
    give one sample, not two samples a rounding error apart)."""
    allt = np.concatenate([np.asarray(a, dtype=np.float64).ravel() for a in arrays] + [np.array([t0, t1])])
    allt = _uclip(allt, t0, t1)
    allt.sort()
    gap = 1e-9 * max(abs(t1 - t0), 1e-300)
    keep = np.empty(allt.shape[0], dtype=bool)
    keep[0] = True
    np.greater(allt[1:] - allt[:-1], gap, out=keep[1:])  # np.diff(allt) > gap
    out = allt[keep]
    out[0] = t0
    if out[-1] != t1:
        if t1 - out[-1] <= gap:
            out[-1] = t1
        else:
            out = np.append(out, t1)
    return out


def subdivide(t: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Split interval ``[t_k, t_k+1]`` into ``counts[k]`` equal parts.  ``t (K,)``,
    ``counts (K-1,)`` int >= 1 -> the refined ``(K',)`` parameters."""
    counts = np.maximum(np.asarray(counts, dtype=np.int64), 1)
    if np.all(counts == 1):
        return t
    parts = [t[:1]]
    for a, b, c in zip(t[:-1], t[1:], counts):
        if c == 1:
            parts.append(np.array([b]))
        else:
            parts.append(a + (b - a) * np.arange(1, c + 1) / c)
            parts[-1][-1] = b
    return np.concatenate(parts)


def bernstein_roots(c: np.ndarray, *, max_depth: int = 60, xtol: float = 1e-14) -> np.ndarray:
    """Roots in [0, 1] of the polynomial with Bernstein coefficients ``c (n+1,)``.

    Subdivision with the convex-hull (sign) test: an interval is discarded when all its
    coefficients have one strict sign, split at 1/2 otherwise, and reported (its midpoint)
    when narrower than ``xtol``; a degree-one piece is solved exactly.  Returns sorted
    roots ``(R,)``; a polynomial that vanishes identically has no isolated roots (``(0,)``).
    """
    c = np.asarray(c, dtype=np.float64)
    scale = np.abs(c).max() if c.size else 0.0
    if scale == 0.0:
        return np.zeros(0)
    roots: list[float] = []
    stack = [(c / scale, 0.0, 1.0, 0)]
    while stack:
        cc, a, b, depth = stack.pop()
        if np.all(cc > 0) or np.all(cc < 0):
            continue
        n = cc.shape[0] - 1
        if n == 1 or (b - a) < xtol or depth >= max_depth:
            if n == 1 and cc[0] != cc[1]:
                s = cc[0] / (cc[0] - cc[1])
                if 0.0 <= s <= 1.0:
                    roots.append(a + s * (b - a))
            elif n == 1:
                continue  # constant zero piece: not isolated
            else:
                roots.append(0.5 * (a + b))
            continue
        left, right = _split_half(cc)
        mid = 0.5 * (a + b)
        stack.append((left, a, mid, depth + 1))
        stack.append((right, mid, b, depth + 1))
    if not roots:
        return np.zeros(0)
    r = np.sort(np.array(roots))
    keep = np.concatenate([[True], np.diff(r) > 1e-12])
    return r[keep]


def _split_half(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau at 1/2 of a 1-D coefficient array."""
    n = c.shape[0] - 1
    left = np.empty_like(c)
    right = np.empty_like(c)
    work = c.copy()
    left[0] = work[0]
    right[n] = work[n]
    for r in range(1, n + 1):
        work = 0.5 * (work[:-1] + work[1:])
        left[r] = work[0]
        right[n - r] = work[-1]
    return left, right


def bernstein_roots_many(C: np.ndarray, *, max_depth: int = 60, xtol: float = 1e-14) -> list[np.ndarray]:
    """:func:`bernstein_roots` of every row of ``C (R, n+1)`` at once: the same
    subdivision, run level by level on the whole frontier of intervals of all rows (no
    Python loop per interval).  Returns ``R`` sorted arrays of roots."""
    C = np.asarray(C, dtype=np.float64)
    R, n1 = C.shape
    n = n1 - 1
    found_row: list[np.ndarray] = []
    found_x: list[np.ndarray] = []
    scale = np.abs(C).max(axis=1) if n1 else np.zeros(R)
    live = scale > 0.0
    cc = C[live] / scale[live, None]
    row = np.nonzero(live)[0]
    a = np.zeros(len(row))
    b = np.ones(len(row))
    depth = 0
    while len(row):
        keep = ~(np.all(cc > 0, axis=1) | np.all(cc < 0, axis=1))
        cc, row, a, b = cc[keep], row[keep], a[keep], b[keep]
        if not len(row):
            break
        if n == 1:
            c0, c1 = cc[:, 0], cc[:, 1]
            ok = c0 != c1  # equal ends that are not of one strict sign: the zero polynomial
            s = c0[ok] / (c0[ok] - c1[ok])
            inr = (s >= 0.0) & (s <= 1.0)
            found_row.append(row[ok][inr])
            found_x.append((a[ok] + s * (b[ok] - a[ok]))[inr])
            break
        leaf = ((b - a) < xtol) | (depth >= max_depth)
        if leaf.any():
            found_row.append(row[leaf])
            found_x.append(0.5 * (a[leaf] + b[leaf]))
            go = ~leaf
            cc, row, a, b = cc[go], row[go], a[go], b[go]
        left = np.empty_like(cc)
        right = np.empty_like(cc)
        work = cc
        left[:, 0] = work[:, 0]
        right[:, n] = work[:, n]
        for r in range(1, n + 1):
            work = 0.5 * (work[:, :-1] + work[:, 1:])
            left[:, r] = work[:, 0]
            right[:, n - r] = work[:, -1]
        mid = 0.5 * (a + b)
        cc = np.concatenate([left, right])
        row = np.concatenate([row, row])
        a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
        depth += 1
    out = [np.zeros(0) for _ in range(R)]
    if found_row:
        fr = np.concatenate(found_row)
        fx = np.concatenate(found_x)
        order = np.lexsort((fx, fr))
        fr, fx = fr[order], fx[order]
        for r_ in np.unique(fr):
            x = fx[fr == r_]
            out[r_] = x[np.concatenate([[True], np.diff(x) > 1e-12])]
    return out


def knot_crossings(pcurve: PiecewiseCurve, u_lines: np.ndarray, v_lines: np.ndarray) -> np.ndarray:
    """Edge parameters where a pcurve crosses the lines ``u = u_lines[i]`` or
    ``v = v_lines[j]`` (the interior knot lines of its face).  Returns ``(R,)``.
    All (piece, line) polynomials of one degree are solved in one batch."""
    return knot_crossings_many([(pcurve, u_lines, v_lines)])[0]


def knot_crossings_many(queries) -> list[np.ndarray]:
    """:func:`knot_crossings` of every ``(pcurve, u_lines, v_lines)`` of ``queries`` at
    once: the (piece, line) polynomials of all queries are solved in one
    :func:`bernstein_roots_many` batch per degree (each row's roots depend on that row
    only, so the values are those of one call per query).  Returns one ``(R_i,)`` array
    per query, in the order of the roots of each (piece, line) row.

    The rows are found by array operations over all pieces of a degree (the lines of
    each query padded with NaN, which no comparison accepts), in the order, and with
    the values, of :func:`_knot_crossings_many_reference`'s loop over the pieces (tested
    equal): by query, piece, axis (u, then v) and line; degrees in the order of their
    first row."""
    Q = len(queries)
    sel = [q for q, (_, u_lines, v_lines) in enumerate(queries) if u_lines.size or v_lines.size]
    if not sel:
        return [np.zeros(0) for _ in range(Q)]
    tabs = [queries[q][0].net_table() for q in sel]
    ptabs = [queries[q][0].piece_table() for q in sel]
    n_pieces = np.array([len(t[0]) - 1 for t in tabs], dtype=np.int64)
    base = np.cumsum([0] + [len(t[1]) for t in tabs])
    # every piece's first row in the stacked nets, and the end (the nets are contiguous)
    offs = np.concatenate([t[0][:-1] + b for t, b in zip(tabs, base[:-1])] + [base[-1:]])
    starts = offs[:-1]
    n1s = offs[1:] - starts
    nets = np.concatenate([t[1] for t in tabs])  # (N, 3): (w u, w v, w)
    t0s = np.concatenate([pt[0][:-1] for pt in ptabs])
    t1s = np.concatenate([pt[1] for pt in ptabs])
    owner = np.repeat(np.arange(len(sel)), n_pieces)  # the selected query of each piece
    lines = []
    for axis in (0, 1):
        ln = [queries[q][1 + axis] for q in sel]
        L = np.full((len(sel), max(1, max(x.size for x in ln))), np.nan)
        for i, x in enumerate(ln):
            L[i, :x.size] = x
        lines.append(L)
    groups = []  # (first piece with a row, degree rows, C, row piece)
    for n1 in np.unique(n1s).tolist():
        k = np.flatnonzero(n1s == n1)
        N = nets[starts[k][:, None] + np.arange(n1)[None, :]]  # (K, n1, 3)
        w = N[:, :, 2]
        uv = N[:, :, :2] / w[:, :, None]
        lo = uv.min(axis=1)
        hi = uv.max(axis=1)
        parts = []
        for axis in (0, 1):
            lk = lines[axis][owner[k]]  # (K, L)
            hit = (lk > lo[:, axis:axis + 1]) & (lk < hi[:, axis:axis + 1])
            kk, jj = np.nonzero(hit)  # by piece, then line
            c = N[kk, :, axis] - lk[kk, jj][:, None] * w[kk]
            parts.append((k[kk], np.full(len(kk), axis), jj, c))
        piece = np.concatenate([p[0] for p in parts])
        if not len(piece):
            continue
        order = np.lexsort((np.concatenate([p[2] for p in parts]), np.concatenate([p[1] for p in parts]), piece))
        groups.append((int(piece[order[0]]), piece[order], np.concatenate([p[3] for p in parts])[order]))
    groups.sort(key=lambda g: g[0])
    out: list[list] = [[] for _ in queries]
    for _, piece, C in groups:
        roots = bernstein_roots_many(C)
        t0 = t0s[piece]
        t1 = t1s[piece]
        qs = owner[piece]
        for r, s_ in enumerate(roots):
            if len(s_):
                out[sel[qs[r]]].append(t0[r] + s_ * (t1[r] - t0[r]))  # from_local
    return [np.concatenate(o) if o else np.zeros(0) for o in out]


def _knot_crossings_many_reference(queries) -> list[np.ndarray]:
    """:func:`knot_crossings_many` by a loop over the pieces (the reference it is tested
    against; sessions 1-15).  :func:`knot_crossings` of every ``(pcurve, u_lines,
    v_lines)`` of ``queries`` at once: the (piece, line) polynomials of all queries are solved in one
    :func:`bernstein_roots_many` batch per degree (each row's roots depend on that row
    only, so the values are those of one call per query).  Returns one ``(R_i,)`` array
    per query, in the order of the roots of each (piece, line) row."""
    rows: dict[int, list] = {}  # degree -> [(coefficients (L, n+1), t0, t1, query)]
    for q, (pcurve, u_lines, v_lines) in enumerate(queries):
        for p in pcurve.pieces:
            net = p.net  # (n+1, 3): (w u, w v, w)
            w = net[:, 2]
            uv = net[:, :2] / w[:, None]
            for axis, lines in ((0, u_lines), (1, v_lines)):
                if lines.size == 0:
                    continue
                lo, hi = uv[:, axis].min(), uv[:, axis].max()
                ks = lines[(lines > lo) & (lines < hi)]
                if ks.size:
                    c = net[None, :, axis] - ks[:, None] * w[None, :]
                    rows.setdefault(net.shape[0], []).append((c, p.t0, p.t1, q))
    out: list[list] = [[] for _ in queries]
    for group in rows.values():
        C = np.concatenate([g[0] for g in group])
        owner = [(g[1], g[2], g[3]) for g in group for _ in range(len(g[0]))]
        for r, s in enumerate(bernstein_roots_many(C)):
            if len(s):
                t0, t1, q = owner[r]
                out[q].append(from_local(s, t0, t1))
    return [np.concatenate(o) if o else np.zeros(0) for o in out]


def _chord_bulge_compiled(pcurve: PiecewiseCurve, t: np.ndarray):
    """``(h, box, hc)`` of :func:`_chord_bulge_parts` and the conic distances of
    :func:`ratess.conics.chord_and_conic_bulge` (``hc (K-1,)``, +inf off quadratic
    pieces) from the compiled loop, or ``None`` where it does not apply (not built, not a
    2D pcurve, a piece of more than its row limit)."""
    if _compiled_bulges is None:
        return None
    offs, nets, rows = pcurve.net_table()
    if nets.shape[1] != 3 or rows > _COMPILED_ROWS:
        return None
    breaks, t1s, _ = pcurve.piece_table()
    n = max(t.shape[0] - 1, 0)
    h = np.empty(n)
    box = np.empty((n, 4))
    hc = np.empty(n)
    if n:
        _compiled_bulges(np.ascontiguousarray(t, dtype=np.float64), breaks, t1s, offs, nets, h, box, hc)
    return h, box, hc


def chord_bulge(pcurve: PiecewiseCurve, t: np.ndarray, ends: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For each interval ``[t_k, t_k+1]`` of a pcurve: ``h (K-1,)``, an upper bound of the
    distance from any point of the convex hull ``H_k`` of the restricted arc's control
    points to the chord segment (the arc, the chord and the sliver between them all lie
    in ``H_k``), and ``box (K-1, 4)`` = (umin, umax, vmin, vmax) of ``H_k``.

    ``t (K,)``.  Intervals must not straddle a pcurve break (the callers include the
    breaks in ``t``).  A degree-one piece is its own chord: ``h = 0``.

    ``ends (K, 2)``: where the boundary samples actually are when a repair moved them off
    the pcurve (``ratess.repair``).  ``H_k`` then also holds ``ends[k]`` and
    ``ends[k+1]``, the chord is the one between them, and ``h`` becomes ``max(h_k,
    |ends[k] - pcurve(t_k)|, |ends[k+1] - pcurve(t_k+1)|)``: every point of the
    enlarged hull is within ``h_k`` of the pcurve's chord plus that displacement of the
    new one, and the old chord is within ``h_k`` of the arc (docs/guarantee.md, section 7).
    """
    got = _chord_bulge_compiled(pcurve, t)
    h, box = got[:2] if got is not None else _chord_bulge_parts(pcurve, t)[:2]
    if ends is not None and len(h):
        h, box = join_moved_ends(h, box, ends, evaluate(pcurve, t))
    return h, box


def _chord_bulge_parts(pcurve: PiecewiseCurve, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """:func:`chord_bulge` without ``ends``, and the restricted nets it computed for the
    quadratic intervals: ``h (K-1,)``, ``box (K-1, 4)``, ``quad``, a list of ``(idx (I,),
    sub (I, 3, 3))``: ``sub[i]`` is the pcurve restricted to interval ``idx[i]`` (the
    same restriction :func:`ratess.conics.conic_bulge` computes, bit for bit: the
    blossom table is element-wise), for every interval on a quadratic piece."""
    quad = []
    K = t.shape[0]
    h = np.zeros(max(K - 1, 0))
    box = np.zeros((max(K - 1, 0), 4))
    if K < 2:
        return h, box, quad
    pieces = pcurve.pieces
    if len(pieces) == 1:
        h, box = _chord_bulge_one(pieces[0], t, h, box, quad)
        return h, box, quad
    mids = 0.5 * (t[:-1] + t[1:])
    breaks, t1s, _ = pcurve.piece_table()  # (curve.breaks, the pieces' t1)
    k = _uclip(np.searchsorted(breaks, mids, side="right") - 1, 0, len(pieces) - 1)  # piece_index
    t0 = breaks[:-1][k]
    t1 = t1s[k]
    a_all = _uclip(to_local(t[:-1], t0, t1), 0.0, 1.0)
    b_all = _uclip(to_local(t[1:], t0, t1), 0.0, 1.0)
    shape = pieces[0].net.shape
    one_shape = all(p.net.shape == shape for p in pieces)
    if one_shape:  # one degree: every interval at once (the same values as selected)
        groups = [(shape[0], np.arange(K - 1), a_all, b_all)]
    else:
        deg = np.array([p.net.shape[0] for p in pieces])[k]
        groups = []
        for n1 in np.unique(deg):
            idx = np.nonzero(deg == n1)[0]
            groups.append((n1, idx, a_all[idx], b_all[idx]))
    for n1, idx, a, b in groups:
        if n1 <= 2:
            pts = np.empty((len(idx), 2, 2))
            # the Bernstein rows of all intervals of this degree at once (element-wise:
            # the same rows as per-piece calls), then curve_eval's products per piece,
            # unchecked (the nets were validated at construction)
            Ba, Bb = _bernstein(n1 - 1, a), _bernstein(n1 - 1, b)
            kk = k[idx]
            for j in np.unique(kk):
                s_ = kk == j
                H = np.concatenate([Ba[s_], Bb[s_]]) @ pieces[j].net
                ev = H[:, :-1] / H[:, -1:]
                m_ = ev.shape[0] // 2
                pts[s_] = ev.reshape(2, m_, -1).transpose(1, 0, 2)  # (I, 2, 2): (ev[:m_], ev[m_:]) stacked
        else:
            # every interval's restricted net at once (one batched blossom table over
            # the intervals of all pieces of this degree)
            nets = np.stack([p.net for p in pieces]) if one_shape else None
            if nets is not None:
                sub = _blossom_restrict_many(nets[k[idx]], a, b)  # (I, n+1, 3)
            else:
                sub = np.concatenate([_blossom_restrict_many(pieces[j].net[None], a[k[idx] == j], b[k[idx] == j])
                                      for j in np.unique(k[idx])])
                idx = np.concatenate([idx[k[idx] == j] for j in np.unique(k[idx])])
            if n1 == 3:
                quad.append((idx, sub))
            pts = sub[..., :2] / sub[..., 2:3]
            h[idx] = _max_distances_to_segments(pts, pts[:, 0], pts[:, -1])
        pu, pv = pts[..., 0], pts[..., 1]
        bx = box if one_shape else np.empty((len(idx), 4))  # (one shape: idx is every interval in order)
        pu.min(1, out=bx[:, 0])
        pu.max(1, out=bx[:, 1])
        pv.min(1, out=bx[:, 2])
        pv.max(1, out=bx[:, 3])
        if bx is not box:
            box[idx] = bx
    return h, box, quad


def _chord_bulge_one(piece, t: np.ndarray, h: np.ndarray, box: np.ndarray, quad: list | None = None):
    """:func:`chord_bulge` of a one-piece pcurve (no piece lookup): the same operations
    on the same values as the general path (``h``, ``box``: its zero arrays, filled;
    ``quad``: receives ``(idx, sub)`` as in :func:`_chord_bulge_parts`)."""
    a = _uclip(to_local(t[:-1], piece.t0, piece.t1), 0.0, 1.0)
    b = _uclip(to_local(t[1:], piece.t0, piece.t1), 0.0, 1.0)
    net = piece.net
    n1 = net.shape[0]
    if n1 <= 2:
        m_ = len(a)
        H = np.concatenate([_bernstein(n1 - 1, a), _bernstein(n1 - 1, b)]) @ net
        ev = H[:, :-1] / H[:, -1:]
        pts = ev.reshape(2, m_, -1).transpose(1, 0, 2)  # (I, 2, 2): (ev[:m_], ev[m_:]) stacked
    else:
        sub = _blossom_restrict_many(net[None], a, b)  # (I, n+1, 3)
        if n1 == 3 and quad is not None:
            quad.append((np.arange(len(a)), sub))
        pts = sub[..., :2] / sub[..., 2:3]
        h = _max_distances_to_segments(pts, pts[:, 0], pts[:, -1])
    pu, pv = pts[..., 0], pts[..., 1]
    pu.min(1, out=box[:, 0])
    pu.max(1, out=box[:, 1])
    pv.min(1, out=box[:, 2])
    pv.max(1, out=box[:, 3])
    return h, box


def join_moved_ends(h: np.ndarray, box: np.ndarray, ends, on_curve: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add moved sample ends to interval hulls: ``h (K-1,)`` bulges and ``box (K-1, 4)``
    hull boxes of the intervals between ``K`` samples whose pcurve points are
    ``on_curve (K, 2)`` and whose meshed (u, v) are ``ends (K, 2)``.  Each interval's
    bulge grows to the displacement of its ends, its box to hold them."""
    ends = np.asarray(ends, dtype=np.float64)
    disp = np.sqrt(((ends - on_curve) ** 2).sum(axis=1))
    h = np.maximum(h, np.maximum(disp[:-1], disp[1:]))
    box = box.copy()
    box[:, 0] = np.minimum(box[:, 0], np.minimum(ends[:-1, 0], ends[1:, 0]))
    box[:, 1] = np.maximum(box[:, 1], np.maximum(ends[:-1, 0], ends[1:, 0]))
    box[:, 2] = np.minimum(box[:, 2], np.minimum(ends[:-1, 1], ends[1:, 1]))
    box[:, 3] = np.maximum(box[:, 3], np.maximum(ends[:-1, 1], ends[1:, 1]))
    return h, box


def _max_distances_to_segments(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``max_j dist(pts[i, j], segment [a_i, b_i])``: ``pts (I, J, 2)``, ``a, b (I, 2)`` -> ``(I,)``
    (a degenerate segment is its point)."""
    ab = b - a
    L2 = (ab * ab).sum(axis=1)
    rel = pts - a[:, None, :]
    s = _uclip((rel * ab[:, None, :]).sum(axis=2) / np.where(L2 > 0.0, L2, 1.0)[:, None], 0.0, 1.0)
    s = np.where(L2[:, None] > 0.0, s, 0.0)
    foot = a[:, None, :] + s[..., None] * ab[:, None, :]
    return np.sqrt(((pts - foot) ** 2).sum(axis=2)).max(axis=1)
