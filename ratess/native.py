"""Circles, ellipses, cylinders, cones, spheres and tori as polynomial Bézier pieces in
their own (angular) parameters, with a proven bound on the distance (session 12).

OCC's NURBS conversion writes these shapes exactly, but as *rational* quadratics whose
parameter is no longer the angle; so it must re-project every curve-on-surface of a
converted face onto the new parameterization (``ProjLib_ComputeApproxOnPolarSurface``,
about 70 % of the conversion time on the corpus' larger files; docs/benchmarks.md,
"Session 12").  Here the parameterization is kept: ``(cos t, sin t)`` on a span of
length ``h <= pi / 2`` is replaced by its polynomial interpolant of degree
:data:`DEGREE` at the Chebyshev-Lobatto points of the span, written in Bernstein form,
and every point of the surface or curve moves by at most a bound this module proves
(docs/guarantee.md, section 7, "Native parameterization").  The file's own pcurves
(lines, B-splines) then stay exactly as they are.

The bound, for a span of length ``h`` and degree ``n``: each component ``f`` of
``(cos, sin)`` has ``|f^(n+1)| <= 1``, so the interpolation remainder at the ``n + 1``
Lobatto points ``x_k = cos(k pi / n)`` of ``[-1, 1]`` (scaled to the span) is at most
``(h/2)^(n+1) max|w(x)| / (n+1)!`` with ``w(x) = (x^2 - 1) U_{n-1}(x) / 2^(n-1)``, and
``|w| <= 1 / 2^(n-1)`` (``|sqrt(1 - x^2) U_{n-1}(x)| <= 1``).  The vector error is at
most ``sqrt(2)`` times that.  Rounding: the coefficients are computed once per span
length on ``[0, h]`` (a linear solve) and rotated to the span; the interpolant of the
rounded coefficients differs from the exact one by a polynomial whose values at the
Lobatto points are the residuals ``r_k`` there, so by at most ``Lambda_n max |r_k|``
(``Lambda_n <= 1 + 2/pi ln(n + 1)``, the Lebesgue constant of the Lobatto points); the
rotation adds a few units in the last place, covered by :data:`_ROUNDING`; the nets'
coordinates and their evaluation round to a few units in the last place of the
coordinates' magnitude, covered by :data:`_ULPS` (64 units of the origin's largest
coordinate plus the radii).  Pure numpy; shapes in the docstrings.
"""
from __future__ import annotations

import math

import numpy as np

from .bezier import _bernstein

__all__ = ["DEGREE", "MAX_SPAN", "trig_spans", "trig_error", "circle_pieces", "hyperbola_pieces", "cylinder_nets",
           "cone_nets", "sphere_nets", "torus_nets", "revolution_nets", "surface_nets", "cell_net", "arc_bulge", "rounding"]

#: the polynomial degree of every piece (a third of a turn: 2e-13 of the radius)
DEGREE = 12
#: the longest span, in radians
MAX_SPAN = 2.0 * math.pi / 3.0
# relative rounding allowance on top of the proven bound (per unit of the radius)
_ROUNDING = 1e-14
# the nets' coordinates are rounded, and so are their evaluations: an allowance of this
# many units in the last place of the largest coordinate magnitude (origin plus radii)
_ULPS = 64.0 * np.finfo(np.float64).eps


def rounding(origin, *radii) -> float:
    """The rounding allowance of a shape at ``origin`` with extents ``radii``."""
    return _ULPS * (float(np.max(np.abs(np.asarray(origin, dtype=np.float64)))) + sum(abs(float(r)) for r in radii))


# span length -> (coefficients, bound); emptied when it reaches _COEFF_CACHE_MAX entries
# (a model's arcs have as many lengths as it has distinct arcs)
_COEFF_CACHE: dict[float, tuple[np.ndarray, float]] = {}
_COEFF_CACHE_MAX = 4096


def _lobatto(h: float, n: int) -> np.ndarray:
    """The ``n + 1`` Chebyshev-Lobatto points of ``[0, h]``, increasing, ``(n+1,)``."""
    return 0.5 * h * (1.0 - np.cos(np.arange(n + 1) * math.pi / n))


def _reference(h: float) -> tuple[np.ndarray, float]:
    """``(coeffs (n+1, 2), bound)``: the Bernstein coefficients of the interpolant of
    ``(cos s, sin s)`` on ``[0, h]`` and the bound on its vector error (remainder plus the
    rounding of the solve, see the module docstring)."""
    hit = _COEFF_CACHE.get(h)
    if hit is not None:
        return hit
    if not (0.0 < h <= MAX_SPAN * (1.0 + 1e-12)):
        raise ValueError(f"a span of length {h!r}: the pieces need 0 < h <= {MAX_SPAN:.6g}")
    n = DEGREE
    x = _lobatto(h, n)
    B = _bernstein(n, x / h)  # the basis every evaluation of the pieces uses
    f = np.stack([np.cos(x), np.sin(x)], axis=1)
    c = np.linalg.solve(B, f)
    resid = float(np.max(np.abs(B @ c - f)))
    remainder = (0.5 * h) ** (n + 1) / (2.0 ** (n - 1) * math.factorial(n + 1))
    lebesgue = 1.0 + 2.0 / math.pi * math.log(n + 1)
    bound = math.sqrt(2.0) * (remainder + lebesgue * resid) + _ROUNDING
    c.flags.writeable = False
    if len(_COEFF_CACHE) >= _COEFF_CACHE_MAX:
        _COEFF_CACHE.clear()
    _COEFF_CACHE[h] = (c, bound)
    return c, bound


def trig_spans(t0: float, t1: float) -> np.ndarray:
    """``(S+1,)``: ``[t0, t1]`` cut into ``S = ceil((t1 - t0) / MAX_SPAN)`` equal spans
    (at least one), exact ends."""
    n = max(int(math.ceil((t1 - t0) / MAX_SPAN - 1e-12)), 1)
    out = t0 + (t1 - t0) * np.arange(n + 1) / n
    out[0], out[-1] = t0, t1
    return out


def trig_error(h: float) -> float:
    """The bound on ``|(cos, sin) - p|`` over a span of length ``h`` (``p`` the span's
    interpolant, as :func:`trig_coeffs` gives it)."""
    return _reference(float(h))[1]


def trig_coeffs(a: float, b: float) -> tuple[np.ndarray, float]:
    """``(coeffs (n+1, 2), bound)``: the Bernstein coefficients on ``[a, b]`` (local
    parameter ``(t - a) / (b - a)``) of the interpolant of ``(cos t, sin t)``, the
    reference one of ``[0, b - a]`` rotated by ``a`` (a rotation keeps distances: the
    same bound)."""
    c, bound = _reference(float(b - a))
    ca, sa = math.cos(a), math.sin(a)
    rot = np.array([[ca, sa], [-sa, ca]])  # rows: (cos(a+s), sin(a+s)) = (cos s, sin s) @ rot
    return c @ rot, bound


def circle_pieces(origin, xdir, ydir, rx: float, ry: float, t0: float, t1: float):
    """The ellipse ``origin + rx cos t xdir + ry sin t ydir`` (a circle: ``rx == ry``) on
    ``[t0, t1]`` as polynomial pieces in ``t``: ``([(a, b, net (n+1, d+1))], bound)``,
    homogeneous nets with weight 1 (``d`` the length of ``origin``: 2 or 3), ``bound``
    the largest distance from the true curve at equal ``t``."""
    o, x, y = (np.asarray(v, dtype=np.float64) for v in (origin, xdir, ydir))
    ts = trig_spans(t0, t1)
    out, worst = [], 0.0
    for a, b in zip(ts[:-1], ts[1:]):
        cs, e = trig_coeffs(float(a), float(b))
        pts = o + (rx * cs[:, :1]) * x + (ry * cs[:, 1:]) * y
        out.append((float(a), float(b), np.concatenate([pts, np.ones((len(pts), 1))], axis=1)))
        worst = max(worst, max(abs(rx), abs(ry)) * e)
    return out, worst + rounding(o, rx, ry)


def hyperbola_pieces(origin, xdir, ydir, a: float, b: float, t0: float, t1: float):
    """OCC's hyperbola ``origin + a cosh t xdir + b sinh t ydir`` on ``[t0, t1]`` as
    polynomial pieces in ``t`` (session 14): ``([(ta, tb, net (n+1, d+1))], bound)`` as
    :func:`circle_pieces` gives them.  On each span (:func:`trig_spans`) ``(cosh, sinh)``
    is interpolated at the span's Lobatto points; each component ``f`` has ``|f^(n+1)| <=
    cosh T`` there (``T`` the span's largest ``|t|``), so the remainder is at most
    ``(h/2)^(n+1) cosh T / (2^(n-1) (n+1)!)`` a component, and the solve's residuals add
    ``Lambda_n max |r_k|`` (module docstring); the point error is at most ``|a| + |b|``
    times the larger of the two components' bounds."""
    o, x, y = (np.asarray(v, dtype=np.float64) for v in (origin, xdir, ydir))
    n = DEGREE
    lebesgue = 1.0 + 2.0 / math.pi * math.log(n + 1)
    ts = trig_spans(t0, t1)
    out, worst, top = [], 0.0, 0.0
    for ta, tb in zip(ts[:-1], ts[1:]):
        ta, tb = float(ta), float(tb)
        h = tb - ta
        xs = ta + _lobatto(h, n)
        xs[-1] = tb
        B = _bernstein(n, (xs - ta) / h)
        f = np.stack([np.cosh(xs), np.sinh(xs)], axis=1)
        c = np.linalg.solve(B, f)
        resid = float(np.max(np.abs(B @ c - f)))
        big = math.cosh(max(abs(ta), abs(tb)))
        remainder = (0.5 * h) ** (n + 1) * big / (2.0 ** (n - 1) * math.factorial(n + 1))
        e = remainder + lebesgue * resid + _ROUNDING * big
        pts = o + (a * c[:, :1]) * x + (b * c[:, 1:]) * y
        out.append((ta, tb, np.concatenate([pts, np.ones((len(pts), 1))], axis=1)))
        worst = max(worst, (abs(a) + abs(b)) * e)
        top = max(top, big)
    return out, worst + rounding(o, a * top, b * top)


def _tensor(u_spans, v_spans, point):
    """``([(u-span, v-span, net (n+1, m+1, 4))], the largest bound)`` over the cells of
    the spans: ``point(cu (n+1, 2), eu, va, vb) -> (xyz (n+1, m+1, 3), bound)`` gives a
    cell's points from the u-span's coefficients and bound and the v-span's ends."""
    out, worst = [], 0.0
    for ua, ub in zip(u_spans[:-1], u_spans[1:]):
        cu, eu = trig_coeffs(float(ua), float(ub))
        for va, vb in zip(v_spans[:-1], v_spans[1:]):
            xyz, e = point(cu, eu, float(va), float(vb))
            net = np.concatenate([xyz, np.ones(xyz.shape[:2] + (1,))], axis=2)
            out.append(((float(ua), float(ub)), (float(va), float(vb)), net))
            worst = max(worst, e)
    return out, worst


def _radial(frame, cu):
    """``(n+1, 3)``: ``cu[:, 0] X + cu[:, 1] Y`` of the frame ``(origin, X, Y, Z)``."""
    return cu[:, :1] * frame[1] + cu[:, 1:] * frame[2]


def cylinder_nets(frame, R: float, u0: float, u1: float, v0: float, v1: float):
    """OCC's cylinder ``O + R (cos u X + sin u Y) + v Z`` (``frame (4, 3)``: O, X, Y, Z) on
    ``[u0, u1] x [v0, v1]``: ``(patches [(u-span, v-span, net (n+1, 2, 4))], u knots,
    v knots, bound)`` (linear in ``v``: exact there; ``bound = R e_u``)."""
    frame = np.asarray(frame, dtype=np.float64)
    us, vs = trig_spans(u0, u1), np.array([v0, v1], dtype=np.float64)

    def point(cu, eu, va, vb):
        ring = frame[0] + R * _radial(frame, cu)  # (n+1, 3)
        xyz = np.stack([ring + va * frame[3], ring + vb * frame[3]], axis=1)
        return xyz, abs(R) * eu

    pats, bound = _tensor(us, vs, point)
    return pats, us, vs, bound + rounding(frame[0], R, v0, v1)


def cone_nets(frame, R: float, angle: float, u0: float, u1: float, v0: float, v1: float):
    """OCC's cone ``O + (R + v sin a)(cos u X + sin u Y) + v cos a Z``: as
    :func:`cylinder_nets` (linear in ``v``; ``bound = max |R + v sin a| e_u``)."""
    frame = np.asarray(frame, dtype=np.float64)
    us, vs = trig_spans(u0, u1), np.array([v0, v1], dtype=np.float64)
    sa, ca = math.sin(angle), math.cos(angle)

    def point(cu, eu, va, vb):
        rad = _radial(frame, cu)
        xyz = np.stack([frame[0] + (R + va * sa) * rad + va * ca * frame[3],
                        frame[0] + (R + vb * sa) * rad + vb * ca * frame[3]], axis=1)
        return xyz, max(abs(R + va * sa), abs(R + vb * sa)) * eu

    pats, bound = _tensor(us, vs, point)
    return pats, us, vs, bound + rounding(frame[0], R, v0, v1)


def sphere_nets(frame, r: float, u0: float, u1: float, v0: float, v1: float):
    """OCC's sphere ``O + r cos v (cos u X + sin u Y) + r sin v Z``: ``(patches [(u-span,
    v-span, net (n+1, n+1, 4))], u knots, v knots, bound)``, ``bound = r (e_u + 2 e_v +
    e_u e_v)`` (``|cos v U - q_c P| <= e_u + e_v (1 + e_u)``, plus ``e_v`` along Z).  A span
    ending at a pole (``v = +-pi/2``) gets the exact end value ``cos v = 0``: its net's
    last row is one point, as the pole is."""
    return torus_nets(frame, 0.0, r, u0, u1, v0, v1)


def torus_nets(frame, R: float, r: float, u0: float, u1: float, v0: float, v1: float):
    """OCC's torus ``O + (R + r cos v)(cos u X + sin u Y) + r sin v Z`` (a sphere: ``R =
    0``): as :func:`sphere_nets`, ``bound = (|R| + r) e_u + 2 r e_v + r e_u e_v``."""
    frame = np.asarray(frame, dtype=np.float64)
    us, vs = trig_spans(u0, u1), trig_spans(v0, v1)
    half = 0.5 * math.pi

    def point(cu, eu, va, vb):
        cv, ev = trig_coeffs(va, vb)
        cv = cv.copy()
        # the Lobatto interpolant's end coefficients are its end values: exact zeros at
        # the poles (cos(pi/2) rounds to 6e-17)
        for row, v in ((0, va), (-1, vb)):
            if v == half or v == -half:
                cv[row, 0] = 0.0
                cv[row, 1] = 1.0 if v > 0 else -1.0
        rad = _radial(frame, cu)  # (n+1, 3)
        xyz = (frame[0] + (R + r * cv[None, :, 0, None]) * rad[:, None, :]
               + (r * cv[None, :, 1, None]) * frame[3][None, None, :])
        return xyz, (abs(R) + abs(r)) * eu + 2.0 * abs(r) * ev + abs(r) * eu * ev

    pats, bound = _tensor(us, vs, point)
    return pats, us, vs, bound + rounding(frame[0], R, r)


def revolution_nets(origin, axis, pieces, u0: float, u1: float):
    """OCC's surface of revolution of a curve about the axis through ``origin (3,)`` along
    the unit ``axis (3,)``: ``S(u, v) = O + a(v) A + cos u rho(v) + sin u A x rho(v)``,
    with ``C(v) - O = a(v) A + rho(v)`` the curve split along and across the axis (OCC's
    rotation by ``u``), on ``[u0, u1]`` and over the curve's Bézier ``pieces [(v0, v1,
    net (m+1, 4))]`` (homogeneous, weights last).  Returns ``(patches [(u-span, v-span,
    net (n+1, m+1, 4))], u knots, v knots, bound)``.

    Rotation is affine, so each control point ``C_k`` of a piece is rotated with the
    u-span's trig coefficients ``(c_i, s_i)``: ``net[i, k] = (w_k (O + a_k A + c_i rho_k +
    s_i A x rho_k), w_k)``.  At ``(u, v)`` the net's point differs from the surface by
    ``(c(u) - cos u) rho(v) + (s(u) - sin u) A x rho(v)``, whose length is ``|rho(v)|``
    times that of the trig error (``rho`` and ``A x rho`` are orthogonal and of equal
    length); ``rho(v)`` is a convex combination of the ``rho_k`` (positive weights), so
    ``bound = max_k |rho_k| e_u`` plus rounding.  ``v`` is exact: the curve's own pieces."""
    o = np.asarray(origin, dtype=np.float64)
    A = np.asarray(axis, dtype=np.float64)
    us = trig_spans(u0, u1)
    vs = [float(pieces[0][0])] + [float(b) for _, b, _ in pieces]
    rows = []  # per piece: (weights (m+1,), axial points (m+1, 3), rho (m+1, 3), A x rho (m+1, 3))
    top = reach = 0.0
    for _, _, net in pieces:
        net = np.asarray(net, dtype=np.float64)
        w = net[:, 3]
        d = net[:, :3] / w[:, None] - o
        a = d @ A
        rho = d - a[:, None] * A
        rows.append((w, o + a[:, None] * A, rho, np.cross(A, rho)))
        top = max(top, float(np.max(np.linalg.norm(rho, axis=1))))
        reach = max(reach, float(np.max(np.abs(a))))
    out, worst = [], 0.0
    for ua, ub in zip(us[:-1], us[1:]):
        cu, eu = trig_coeffs(float(ua), float(ub))
        for (va, vb, _), (w, axial, rho, arho) in zip(pieces, rows):
            xyz = axial[None, :, :] + cu[:, None, :1] * rho[None, :, :] + cu[:, None, 1:] * arho[None, :, :]
            net = np.concatenate([xyz * w[None, :, None], np.broadcast_to(w, xyz.shape[:2])[..., None]], axis=2)
            out.append(((float(ua), float(ub)), (float(va), float(vb)), net))
        worst = max(worst, top * eu)
    return out, us, np.array(vs, dtype=np.float64), worst + rounding(o, top, reach)


def surface_nets(kind: str, frame, R: float, r: float, u0: float, u1: float, v0: float, v1: float):
    """The nets of the surface ``kind`` over ``[u0, u1] x [v0, v1]``, in the convention of
    ``Face.analytic``: "cylinder" (radius ``R``), "cone" (reference radius ``R``,
    semi-angle ``r``), "sphere" (radius ``r``), "torus" (radii ``R, r``).  Returns what
    :func:`cylinder_nets` and the others return."""
    if kind == "cylinder":
        return cylinder_nets(frame, R, u0, u1, v0, v1)
    if kind == "cone":
        return cone_nets(frame, R, r, u0, u1, v0, v1)
    if kind == "sphere":
        return sphere_nets(frame, r, u0, u1, v0, v1)
    if kind == "torus":
        return torus_nets(frame, R, r, u0, u1, v0, v1)
    raise ValueError(f"no native nets for a {kind!r} surface")


def cell_net(kind: str, frame, R: float, r: float, u: tuple, v: tuple):
    """``(net, bound)`` of one cell ``u x v`` (a span of at most :data:`MAX_SPAN` in each
    angular direction) of the surface ``kind`` (:func:`surface_nets`), as the module's
    nets build it over that cell alone."""
    pats, _, _, bound = surface_nets(kind, frame, R, r, u[0], u[1], v[0], v[1])
    if len(pats) != 1:
        raise ValueError(f"cell {u} x {v} spans more than {MAX_SPAN:.6g} in an angular direction")
    return pats[0][2], bound


#: relative allowance on the arc bounds below for the rounding of ``sin`` and the products
#: (a few units in the last place each; 1e-12 is far above them)
_ARC_SLACK = 1e-12


def arc_bulge(radius: float, error: float, t: np.ndarray) -> np.ndarray:
    """``(K-1,)``: for each interval ``[t_k, t_k+1]`` of ``t (K,)`` (increasing angles),
    a bound on the distance from any point of the convex hull of the pieces' arc over it
    to the chord between the pieces' points at its ends, for pieces within ``error`` of a
    circle or ellipse of largest semi-axis ``radius`` in its own angle (a
    :class:`ratess.brep.PiecewiseCurve` with ``arc``), across piece breaks too:
    ``radius (1 - cos(d / 2)) + 2 error`` with ``d = t_k+1 - t_k <= pi`` (``inf``
    beyond).  The unit circle's arc over an angle ``d <= pi`` lies within ``1 - cos(d/2)``
    of its chord (every point projects onto the chord); the ellipse is its image under a
    linear map of norm ``radius`` (the chord's image is the chord); the pieces and their
    chord's ends are within ``error`` of the true ones; and the ``(radius (1 - cos) +
    2 error)``-neighbourhood of a segment is convex, so it holds the hull
    (docs/guarantee.md, section 7, "Native arcs")."""
    t = np.asarray(t, dtype=np.float64)
    d = t[1:] - t[:-1]
    s = np.sin(0.25 * d)  # 1 - cos(d/2) = 2 sin^2(d/4), without the cancellation
    h = (2.0 * radius * (1.0 + _ARC_SLACK)) * (s * s) + 2.0 * error * (1.0 + _ARC_SLACK)
    return np.where((d >= 0.0) & (d <= math.pi), h, np.inf)

