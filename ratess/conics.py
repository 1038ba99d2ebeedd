"""Exact chord distance of rational quadratic (conic) arcs (docs/guarantee.md, section 7,
"Conic slivers").

A rational quadratic Bézier arc with positive weights ``w0, w1, w2`` is, after a
Möbius reparameterization, the same point set in *standard form* (end weights 1, middle
weight ``w = w1 / sqrt(w0 w2)``).  In standard form the signed distance of the point at
``t`` from the chord line ``P0 P2`` is ``2 w s d / (1 - 2 s + 2 w s)`` with
``s = t (1 - t)`` and ``d`` the distance of ``P1`` from that line; it increases with
``s``, so its maximum, at ``t = 1/2``, is ``w d / (1 + w)`` — about half of ``d``, the
bound the control hull gives.  When the foot of ``P1`` on the chord line lies on the
chord segment, the whole control triangle (which holds the arc) projects onto the
segment, so the distance of an arc point to the chord *segment* is its distance to the
line.  The convex hull of the arc (which lies in the control triangle) then has every
point within that value of the segment (the distance to a convex set is a convex
function, so its maximum over a convex hull is reached at a point of the arc).

Numpy (the chord bulges' loop also compiled, in ratess._cedges); shapes in the docstrings.
"""
from __future__ import annotations

import numpy as np

from .bezier import _blossom_restrict_many
from .brep import PiecewiseCurve, to_local
from .edges import _chord_bulge_compiled, _chord_bulge_parts, piece_index

__all__ = ["conic_chord_distance", "conic_bulge", "chord_and_conic_bulge"]

# relative margin on the computed distance (rounding of the restriction and of the formula)
_MARGIN = 1e-9


def conic_chord_distance(nets: np.ndarray) -> np.ndarray:
    """Largest distance of the arc of each rational quadratic ``nets (I, 3, d+1)``
    (homogeneous: ``(w x, w)``) from its chord segment, ``(I,)``; ``inf`` where the exact
    form does not apply (a non-positive or non-finite weight, a degenerate chord, or the
    foot of the middle control point off the chord segment)."""
    nets = np.asarray(nets, dtype=np.float64)
    w = nets[:, :, -1]  # (I, 3)
    out = np.full(nets.shape[0], np.inf)
    ok = np.all(w > 0, axis=1) & np.all(np.isfinite(nets), axis=(1, 2))
    if not ok.any():
        return out
    n = nets[ok]
    ww = w[ok]
    P = n[:, :, :-1] / ww[:, :, None]  # (J, 3, d)
    ab = P[:, 2] - P[:, 0]
    L2 = (ab * ab).sum(axis=1)
    rel = P[:, 1] - P[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (rel * ab).sum(axis=1) / L2
        off = rel - s[:, None] * ab
        d = np.sqrt((off * off).sum(axis=1))
        wm = ww[:, 1] / np.sqrt(ww[:, 0] * ww[:, 2])
        h = wm / (1.0 + wm) * d
    good = (L2 > 0) & (s >= 0.0) & (s <= 1.0) & np.isfinite(h)
    scale = np.sqrt(np.maximum(L2, 0.0)) + np.abs(P).max(axis=(1, 2))
    h = h * (1.0 + _MARGIN) + _MARGIN * 1e-3 * scale
    res = np.full(len(n), np.inf)
    res[good] = h[good]
    out[ok] = res
    return out


def conic_bulge(curve: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    """:func:`conic_chord_distance` of the curve restricted to each interval
    ``[t_k, t_k+1]``, ``t (K,)`` increasing, each interval inside one piece (the callers
    include the breaks); ``inf`` for intervals on pieces that are not quadratic.
    Returns ``(K-1,)``."""
    t = np.asarray(t, dtype=np.float64)
    K = t.shape[0]
    out = np.full(max(K - 1, 0), np.inf)
    if K < 2:
        return out
    pieces = curve.pieces
    k = piece_index(curve, 0.5 * (t[:-1] + t[1:]))
    for j in np.unique(k):
        p = pieces[j]
        if p.net.shape[0] != 3:
            continue
        sel = np.nonzero(k == j)[0]
        a = np.clip(to_local(t[sel], p.t0, p.t1), 0.0, 1.0)
        b = np.clip(to_local(t[sel + 1], p.t0, p.t1), 0.0, 1.0)
        sub = _blossom_restrict_many(p.net[None], a, b)
        out[sel] = conic_chord_distance(sub)
    return out


def chord_and_conic_bulge(curve: PiecewiseCurve, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``chord_bulge(curve, t)`` and ``conic_bulge(curve, t)`` in one pass: the quadratic
    intervals' restricted nets, which both compute, are computed once (the restriction
    and :func:`conic_chord_distance` are element-wise over the intervals, so the values
    are bit for bit those of the two calls; ``tests/test_conic_edges.py`` compares).
    ``t (K,)`` as there.  Returns ``h (K-1,)``, ``box (K-1, 4)``, ``hc (K-1,)``."""
    t = np.asarray(t, dtype=np.float64)
    got = _chord_bulge_compiled(curve, t)
    if got is not None:  # the compiled loop: the same values (tests/test_compiled_kernels.py)
        return got
    h, box, quad = _chord_bulge_parts(curve, t)
    hc = np.full(len(h), np.inf)
    for idx, sub in quad:
        hc[idx] = conic_chord_distance(sub)
    return h, box, hc
