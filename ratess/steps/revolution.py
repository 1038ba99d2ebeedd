"""A certificate for triangles on torus and sphere patches from their exact second
derivatives (session 5).  In numpy, but for the bounds of rows in the angles' own
parameters, which a compiled loop computes (session 30, :func:`revolution_bounds`).

OCC converts a torus ``O + (R + r cos v)(cos u X + sin u Y) + r sin v Z`` (a sphere: the
same with ``R = 0``, ``r`` its radius) into rational biquadratic patches that are, on each
knot cell ``[u_a, u_b] x [v_a, v_b]`` (knots at angles), the tensor product of two
circular arcs in standard form (weights ``1, cos(Δ/2), 1``).  In the face parameters the
angles are then

    θ(u) = θ_m + 2 atan(k x),  x = 2 (u - u_a) / Δ - 1 ∈ [-1, 1],  k = tan(Δ/4),

(``Δ = u_b - u_a``, ``θ_m`` the middle angle; likewise ``φ(v)``), so, with
``ρ(φ) = R + r cos φ`` the distance from the axis and ``e_r, e_θ`` the radial and
tangential unit vectors,

    S_uu = ρ (θ'' e_θ - θ'^2 e_r)        |S_uu| = ρ sqrt(θ''^2 + θ'^4)
    S_uv = θ' φ' ρ_φ e_θ                 |S_uv| = |θ'| |φ'| r |sin φ|
    S_vv = r (φ'' t_φ + φ'^2 n_φ)        |S_vv| = r sqrt(φ''^2 + φ'^4)

(``t_φ, n_φ`` orthonormal), with ``θ' = (4k/Δ) / (1 + k²x²)`` and
``|θ''| = (16 k³/Δ²) |x| / (1 + k²x²)²``.  Over a parameter box each factor is bounded
by its largest value on the box (closed forms below; products and square roots of
bounds bound the products).  For a parameter triangle ``T`` in the box and the *linear*
interpolant ``M_T(x) = Σ l_i S(p_i)`` (which maps ``T`` onto ``conv{S(p_i)}``, edges onto
edges), Taylor's formula at ``x`` with integral remainder gives
``|S(x) - M_T(x)| <= 1/2 Σ l_i Q(p_i - x)`` with ``Q(du, dv) = M_uu du² + 2 M_uv |du dv| +
M_vv dv²``, the quadratic form of :mod:`ratess.steps.triangles`: the triangle is
certified at ``eps`` when ``triangle_ratio((M_uu, M_uv, M_vv), 8 eps, T) <= 1`` (the
argument of :mod:`ratess.steps.extrusion`, with ``S_vv`` no longer zero).

Nothing here is trusted from the file: :func:`expected_net` builds the net the formula
above gives for a cell, and the mesher uses the certificate only on patches whose net
equals it to rounding: :func:`matches` bounds ``zeta = sup |S - S_exact|`` from the two
nets, and since ``M_T - M_T^exact = Σ l_i (S - S_exact)(p_i)``, ``|S - M_T| <=
|S_exact - M_T^exact| + 2 zeta``: the certificate is taken at ``eps - 2 zeta``.  See ``docs/guarantee.md``, section 7 ("Tori and spheres").
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidInputError
from .triangles import triangle_ratio

try:  # the native rows' bounds in C (session 30); None: numpy's alone
    from ._csurfaces import revolution_bounds_native as _compiled_native
except ImportError:  # pragma: no cover - built without a C compiler
    _compiled_native = None

#: Whether :func:`revolution_bounds` runs the compiled loop on native rows
#: (``ratess.steps._csurfaces.revolution_bounds_native``).
COMPILED = _compiled_native is not None

__all__ = ["expected_net", "matches", "matches_many", "angle_bounds", "revolution_bounds", "revolution_ratio"]

# a cell whose arc spans more than this is not a standard OCC arc (OCC uses at most 120
# degrees per span); the closed forms below hold for any span below pi, this only keeps
# the check honest
_MAX_SPAN = 2.0 * math.pi / 3.0 + 1e-9


def _arc_h(a: float, b: float) -> np.ndarray:
    """Homogeneous control points ``(3, 3)`` ``(w cos, w sin, w)`` of the unit-circle arc
    from angle ``a`` to ``b`` in standard form."""
    m, h = 0.5 * (a + b), 0.5 * (b - a)
    c = math.cos(h)
    return np.array([[math.cos(a), math.sin(a), 1.0], [math.cos(m), math.sin(m), c], [math.cos(b), math.sin(b), 1.0]])


def expected_net(frame: np.ndarray, R: float, r: float, u: tuple, v: tuple, kind: str = "torus") -> np.ndarray:
    """The homogeneous net of the surface with ``frame (4, 3)`` = origin, X, Y, Z over
    the cell ``u x v`` (module docstring): ``kind`` "torus" or "sphere" (``R = 0``), the
    tensor product of two standard-form arcs, ``(3, 3, 4)``; "cylinder" (radius ``R``) or
    "cone" (reference radius ``R``, semi-angle ``r``), arc times line, ``(3, 2, 4)``."""
    O, X, Y, Z = (np.asarray(f, dtype=np.float64) for f in frame)
    A = _arc_h(*u)  # (3, 3): w cos θ, w sin θ, w
    if kind in ("cylinder", "cone"):
        sa, ca = (math.sin(r), math.cos(r)) if kind == "cone" else (0.0, 1.0)
        H = np.empty((3, 2, 4))
        for i in range(3):
            for j, vj in enumerate(v):
                H[i, j, :3] = (R + vj * sa) * (A[i, 0] * X + A[i, 1] * Y) + (O + vj * ca * Z) * A[i, 2]
                H[i, j, 3] = A[i, 2]
        return H
    B = _arc_h(*v)  # (3, 3): w cos φ, w sin φ, w
    H = np.empty((3, 3, 4))
    for i in range(3):
        for j in range(3):
            rad = R * B[j, 2] + r * B[j, 0]  # (R + r cos φ) w_φ
            H[i, j, :3] = rad * (A[i, 0] * X + A[i, 1] * Y) + r * B[j, 1] * A[i, 2] * Z + O * A[i, 2] * B[j, 2]
            H[i, j, 3] = A[i, 2] * B[j, 2]
    return H


def matches(net: np.ndarray, expected: np.ndarray) -> float:
    """How far the surface of ``net`` can be from that of ``expected``: ``inf`` unless the
    shapes agree and the weights are positive; else, with the homogeneous coordinates
    scaled to a common first weight, ``dP + 2 dw / (1 - dw) rho`` (``dP`` the largest
    distance between corresponding control points, ``dw < 1/2`` the largest relative
    weight difference, ``rho`` the largest distance of ``net``'s points from their box
    centre; ``inf`` if ``dw >= 1/2``).  With ``expected``'s weights in place of
    ``net``'s every rational basis function changes by a factor within
    ``1 +- 2 dw / (1 - dw)`` (as for the ruled patches, ``ratess.steps.extrusion``), and the
    points then move by at most ``dP`` (a convex combination)."""
    net = np.asarray(net, dtype=np.float64)
    if net.shape != expected.shape or not np.all(np.isfinite(net)) or np.any(net[..., 3] <= 0):
        return math.inf
    s = net[0, 0, 3] / expected[0, 0, 3]
    dw = float(np.abs(net[..., 3] / s / expected[..., 3] - 1.0).max())
    if not dw < 0.5:
        return math.inf
    P = net[..., :3] / net[..., 3:]
    Pe = expected[..., :3] / expected[..., 3:]
    dP = float(np.linalg.norm(P - Pe, axis=-1).max())
    c = 0.5 * (P.min(axis=(0, 1)) + P.max(axis=(0, 1)))
    rho = float(np.linalg.norm(P - c, axis=-1).max())
    return dP + 2.0 * dw / (1.0 - dw) * rho


def matches_many(nets: list, expected: list) -> np.ndarray:
    """:func:`matches` of each pair ``nets[k], expected[k]`` (lists of ``K`` nets),
    ``(K,)``: the pairs of one shape in one stacked computation (every reduction is per
    pair, over the same elements in the same order: the values :func:`matches` gives)."""
    K = len(nets)
    if len(expected) != K:
        raise InvalidInputError(f"{K} nets and {len(expected)} expected nets")
    out = np.full(K, math.inf)
    groups: dict = {}
    for k, (n, e) in enumerate(zip(nets, expected)):
        n = np.asarray(n, dtype=np.float64)
        if n.shape == e.shape and n.ndim == 3 and n.shape[2] == 4:
            groups.setdefault(n.shape, []).append((k, n, e))
    for items in groups.values():
        idx = np.array([k for k, _, _ in items], dtype=np.int64)
        N = np.stack([n for _, n, _ in items])  # (G, n+1, m+1, 4)
        E = np.stack([e for _, _, e in items])
        ok = np.isfinite(N).all(axis=(1, 2, 3)) & (N[..., 3] > 0).all(axis=(1, 2))
        if not ok.any():
            continue
        idx, N, E = idx[ok], N[ok], E[ok]
        s = N[:, 0, 0, 3] / E[:, 0, 0, 3]
        dw = np.abs(N[..., 3] / s[:, None, None] / E[..., 3] - 1.0).max(axis=(1, 2))
        P = N[..., :3] / N[..., 3:]
        Pe = E[..., :3] / E[..., 3:]
        dP = np.linalg.norm(P - Pe, axis=-1).max(axis=(1, 2))
        c = 0.5 * (P.min(axis=(1, 2)) + P.max(axis=(1, 2)))
        rho = np.linalg.norm(P - c[:, None, None, :], axis=-1).max(axis=(1, 2))
        good = dw < 0.5
        with np.errstate(divide="ignore", invalid="ignore"):
            val = dP + 2.0 * dw / (1.0 - dw) * rho
        out[idx[good]] = val[good]
    return out


def angle_bounds(span, lo: np.ndarray, hi: np.ndarray, native=False) -> tuple[np.ndarray, np.ndarray]:
    """Largest ``θ'`` and ``|θ''|`` over ``[lo, hi]`` (face parameters) for the
    standard-form arc over ``span = (u_a, u_b)`` (scalars, or ``(K,)`` arrays: one span
    per row).  ``(K,)`` each.  ``native`` (a bool, or one per row): the face keeps the
    angle as its parameter (``ratess.native``, session 12): ``θ = u``, so ``θ' = 1`` and
    ``θ'' = 0`` there."""
    if np.any(native):
        nat = np.asarray(native, dtype=bool)
        if nat.all():  # every row native: the arcs' values are not needed
            shape = np.broadcast(np.asarray(span[0]), np.asarray(span[1]), np.asarray(lo), np.asarray(hi), nat).shape
            return np.ones(shape), np.zeros(shape)
        d1, d2 = angle_bounds(span, lo, hi)
        return np.where(nat, 1.0, d1), np.where(nat, 0.0, d2)
    a = np.asarray(span[0], dtype=np.float64)
    b = np.asarray(span[1], dtype=np.float64)
    D = b - a
    k = np.tan(D / 4.0)
    x0 = 2.0 * (np.asarray(lo, dtype=np.float64) - a) / D - 1.0
    x1 = 2.0 * (np.asarray(hi, dtype=np.float64) - a) / D - 1.0
    # θ' = c1 / (1 + k² x²): largest at the x of the interval closest to 0
    xm = np.where((x0 <= 0.0) & (x1 >= 0.0), 0.0, np.minimum(np.abs(x0), np.abs(x1)))
    d1 = (4.0 * k / D) / (1.0 + k * k * xm * xm)
    # |θ''| = c2 |x| / (1 + k² x²)²: increasing in |x| up to 1/(k sqrt 3), decreasing after
    c2 = 16.0 * k ** 3 / (D * D)

    def g(x):
        return np.abs(x) / (1.0 + k * k * x * x) ** 2

    best = np.maximum(g(x0), g(x1))
    with np.errstate(divide="ignore"):
        xc = np.where(k > 0, 1.0 / (k * math.sqrt(3.0)), np.inf)
    for c in (xc, -xc):
        inside = (x0 <= c) & (c <= x1)
        best = np.where(inside, np.maximum(best, g(np.where(inside, c, 0.0))), best)
    return d1, c2 * best


def _cos_sin_ranges(lo: np.ndarray, hi: np.ndarray):
    """Largest and smallest ``cos`` and largest ``|sin|`` over each angle interval
    ``[lo, hi]``."""
    def has(t):  # an angle t + 2 pi n inside [lo, hi]
        n = np.ceil((lo - t) / (2.0 * math.pi))
        return t + 2.0 * math.pi * n <= hi

    cmax = np.where(has(0.0), 1.0, np.maximum(np.cos(lo), np.cos(hi)))
    cmin = np.where(has(math.pi), -1.0, np.minimum(np.cos(lo), np.cos(hi)))
    smax = np.where(has(0.5 * math.pi) | has(-0.5 * math.pi), 1.0, np.maximum(np.abs(np.sin(lo)), np.abs(np.sin(hi))))
    return cmax, cmin, smax


def _angle(span, u: np.ndarray, native=False) -> np.ndarray:
    a = np.asarray(span[0], dtype=np.float64)
    b = np.asarray(span[1], dtype=np.float64)
    D = b - a
    if np.all(native):  # the angle is the parameter (a + b: only the shape the arcs' would have)
        return np.where(native, np.asarray(u, dtype=np.float64), a + b)
    phi = 0.5 * (a + b) + 2.0 * np.arctan(np.tan(D / 4.0) * (2.0 * (u - a) / D - 1.0))
    return np.where(native, u, phi) if np.any(native) else phi


KINDS = ("torus", "sphere", "cylinder", "cone")


def revolution_bounds(R, r, uspan, vspan, box: np.ndarray, kind="torus", native=False) -> np.ndarray:
    """``(K, 3)``: ``(M_uu, M_uv, M_vv)`` bounding ``|S_uu|, |S_uv|, |S_vv|`` over each
    ``box (K, 4)`` = ``u0, u1, v0, v1`` (face parameters) of the torus/sphere ``(R, r)``
    over the cell ``uspan x vspan`` (module docstring), or of the cylinder/cone
    ``S = O + (R + v sin a) e_r + v cos a Z`` (``r = a``, 0 for a cylinder; ``vspan``
    unused): ``|S_uu| = |R + v sin a| sqrt(θ''² + θ'⁴)``, ``|S_uv| = |θ'| |sin a|``,
    ``S_vv = 0``.  ``R, r``, the spans' ends and ``kind`` (a name of :data:`KINDS`, or an
    array of their indices) are scalars or one per row.  ``native`` (a bool, or one per
    row): the face's parameters are the angles themselves (:func:`angle_bounds`)."""
    box = np.asarray(box, dtype=np.float64)
    K = len(box)
    native = np.broadcast_to(np.asarray(native, dtype=bool), (K,))
    code = np.broadcast_to(np.asarray(KINDS.index(kind) if isinstance(kind, str) else kind), (K,))
    R = np.broadcast_to(np.asarray(R, dtype=np.float64), (K,))
    r = np.broadcast_to(np.asarray(r, dtype=np.float64), (K,))
    if _compiled_native is not None and box.shape == (K, 4) and native.all():
        return _revolution_bounds_compiled(R, r, code, box)
    return _revolution_bounds_numpy(R, r, uspan, vspan, box, code, native)


def _revolution_bounds_compiled(R, r, code, box) -> np.ndarray:
    """:func:`revolution_bounds` of rows that are all native, by the compiled loop (the
    same values as :func:`_revolution_bounds_numpy`: ``tests/test_compiled_kernels.py``);
    ``R, r, code`` ``(K,)`` (broadcast views allowed), ``box (K, 4)``.  ``(K, 3)``."""
    out = np.empty((len(box), 3))
    _compiled_native(np.ascontiguousarray(R, dtype=np.float64), np.ascontiguousarray(r, dtype=np.float64),
                     np.ascontiguousarray(code, dtype=np.int64), np.ascontiguousarray(box, dtype=np.float64), out)
    return out


def _revolution_bounds_numpy(R, r, uspan, vspan, box, code, native) -> np.ndarray:
    """:func:`revolution_bounds` in numpy (the reference of the compiled loop, and the path
    of rows that are not all native): arguments as it has broadcast them, each ``(K,)``
    but the spans and ``box (K, 4)``.  ``(K, 3)``."""
    K = len(box)
    t1, t2 = angle_bounds(uspan, box[:, 0], box[:, 1], native)
    line = code >= 2
    out = np.empty((K, 3))
    if line.any():
        sa = np.where(code[line] == 3, np.sin(r[line]), 0.0)
        rho = np.maximum(np.abs(R[line] + box[line, 2] * sa), np.abs(R[line] + box[line, 3] * sa))
        out[line] = np.stack([rho * np.sqrt(t2[line] ** 2 + t1[line] ** 4), t1[line] * np.abs(sa),
                              np.zeros(int(line.sum()))], axis=1)
    surf = ~line
    if surf.any():
        va = np.broadcast_to(np.asarray(vspan[0], dtype=np.float64), (K,))[surf]
        vb = np.broadcast_to(np.asarray(vspan[1], dtype=np.float64), (K,))[surf]
        bx = box[surf]
        ns = native[surf]
        p1, p2 = angle_bounds((va, vb), bx[:, 2], bx[:, 3], ns)
        phi0, phi1 = _angle((va, vb), bx[:, 2], ns), _angle((va, vb), bx[:, 3], ns)  # φ is increasing in v
        cmax, cmin, smax = _cos_sin_ranges(phi0, phi1)
        Rs, rs = R[surf], r[surf]
        rho = np.maximum(np.abs(Rs + rs * cmax), np.abs(Rs + rs * cmin))  # largest |ρ| on the box
        out[surf] = np.stack([rho * np.sqrt(t2[surf] ** 2 + t1[surf] ** 4), t1[surf] * p1 * rs * smax,
                              rs * np.sqrt(p2 * p2 + p1 ** 4)], axis=1)
    return out


def revolution_ratio(R, r, uspan, vspan, tri_uv: np.ndarray, eps: np.ndarray, kind="torus",
                     native=False) -> np.ndarray:
    """Certificate ratio (<= 1: certified at ``eps (K,)``) of each triangle ``tri_uv
    (K, 3, 2)`` (face parameters, inside the cell) with the linear interpolant; the other
    arguments as for :func:`revolution_bounds` (scalars or one per triangle).  ``(K,)``;
    +inf where ``eps <= 0``."""
    tri = np.asarray(tri_uv, dtype=np.float64)
    K = len(tri)
    eps = np.broadcast_to(np.asarray(eps, dtype=np.float64), (K,))
    ok = eps > 0
    every = K > 0 and bool(ok.all())  # (the usual case: no row to leave out)
    out = None if every else np.full(K, np.inf)
    if every or ok.any():
        t = tri if every else tri[ok]
        box = np.stack([t[:, :, 0].min(1), t[:, :, 0].max(1), t[:, :, 1].min(1), t[:, :, 1].max(1)], axis=1)

        def rows(x):
            x = np.asarray(x)
            return x[ok] if not every and x.ndim and len(x) == K else x

        code = KINDS.index(kind) if isinstance(kind, str) else rows(kind)
        D = revolution_bounds(rows(R), rows(r), (rows(uspan[0]), rows(uspan[1])), (rows(vspan[0]), rows(vspan[1])),
                              box, code, rows(native))
        ratio = triangle_ratio(D, 8.0 * (eps if every else eps[ok]), t, iterations=4)
        if every:
            return ratio
        out[ok] = ratio
    return out
