"""Rational Bézier curves and surfaces in homogeneous form (numpy; the patch restriction's
loop also compiled, ``ratess/_cbezier.pyx``).

Every net is homogeneous with the weight premultiplied and stored last, float64:

* a curve of degree ``n`` in ``d`` dimensions is ``P`` of shape ``(n+1, d+1)``, row ``i``
  being ``(w_i * P_i, w_i)``;
* a surface of degree ``(n, m)`` is ``S`` of shape ``(n+1, m+1, d+1)``.

Bézier parameters live in [0, 1] (owner parameters map to them only through
:func:`ratess.brep.to_local` / :func:`ratess.brep.from_local`).  Parameter arrays are 1-D,
``(T,)``; a scalar is accepted and treated as ``(1,)``: results always keep the batch
axis, they are never squeezed.  Evaluation outside [0, 1] is plain polynomial
extrapolation (allowed, but no longer convex and no longer guaranteed positive weight).

Evaluation is a tensor product of Bernstein basis matrices; derivatives go through the
hodographs (Bernstein nets of lower degree), which keeps everything stable up to degree
~25 (OCC's maximum).  Projected derivatives follow from the quotient rule
``r = R/w``, ``r' = (R' - r w')/w``, ``r'' = (R'' - 2 r' w' - r w'')/w``.

The Bernstein algebra (:func:`bernstein_multiply`, :func:`bernstein_elevate`,
:func:`bernstein_to_power`, :func:`power_to_bernstein`) works along axis 0 of an
arbitrary coefficient array; trailing axes broadcast.

Inputs are validated with explicit checks raising
:class:`ratess.errors.InvalidInputError`; nothing here keeps a global tolerance.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "as_curve",
    "as_surface",
    "bernstein_matrix",
    "curve_eval_h",
    "curve_derivs_h",
    "curve_eval",
    "curve_derivs",
    "curve_hodograph_h",
    "rational_second_derivative",
    "surface_eval_h",
    "surface_eval_grid_h",
    "surface_eval",
    "surface_derivs_h",
    "surface_derivs",
    "surface_second_nets",
    "curve_split",
    "curve_restrict",
    "curve_elevate",
    "surface_split",
    "surface_restrict",
    "surface_restrict_many",
    "curve_restrict_many",
    "surface_elevate",
    "bernstein_to_power",
    "power_to_bernstein",
    "bernstein_multiply",
    "bernstein_elevate",
]


# np.clip's ufunc: the same kernel (and values, bit for bit) without np.clip's Python-level
# argument handling, which dominates np.clip on small arrays (hot loops call it often)
_uclip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", np.clip)

try:  # the compiled loop of the patch restriction, built at install with a C compiler (setup.py)
    from ._cbezier import max_rows as _compiled_max_rows, surface_restrict as _compiled_restrict
    from ._cbezier import surface_points as _compiled_points
    from ._cbezier import bernstein as _compiled_bernstein
    _COMPILED_ROWS = _compiled_max_rows()
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_restrict = None
    _compiled_points = None
    _compiled_bernstein = None
    _COMPILED_ROWS = 0

#: Whether the patch restriction (:func:`surface_restrict_many`) runs the compiled loop.
COMPILED = _compiled_restrict is not None


# ----------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------

def _as_float_array(x, what: str) -> np.ndarray:
    """Convert ``x`` to a float64 ndarray; ragged, non-numeric or non-finite input raises."""
    if isinstance(x, np.ndarray):
        arr = x
    else:
        try:
            arr = np.asarray(x)
        except (ValueError, TypeError) as exc:  # ragged nested lists, odd objects
            raise InvalidInputError(f"{what} is not a regular numeric array: {exc}") from None
    if arr.dtype == object:
        for x in arr.flat:
            if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
                raise InvalidInputError(f"{what} has a non-numeric entry {x!r}")
        try:
            arr = arr.astype(np.float64)
        except (ValueError, TypeError) as exc:
            raise InvalidInputError(f"{what} is not a regular numeric array: {exc}") from None
    if arr.dtype.kind not in "iuf":
        raise InvalidInputError(
            f"{what} must be real numbers (int or float); got dtype {arr.dtype}"
        )
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = ", ".join(str(i) for i in bad)
        raise InvalidInputError(f"{what} must be finite; got {float(arr[bad])} at index [{where}]")
    return arr


def _check_weights(arr: np.ndarray, what: str) -> None:
    w = arr[..., -1]
    if not np.all(w > 0.0):
        bad = tuple(int(i) for i in np.argwhere(~(w > 0.0))[0])
        idx = ", ".join(str(i) for i in bad)
        raise InvalidInputError(f"{what}: weights must be positive; got w[{idx}] = {float(w[bad])}")


def as_curve(P) -> np.ndarray:
    """Validate a homogeneous curve net.

    ``P``: array-like of shape ``(n+1, d+1)`` (rows ``(w_i P_i, w_i)``), ``n >= 0``,
    ``d >= 1``, all entries finite, all weights ``> 0``.
    Returns the net as a float64 ndarray of the same shape (no copy when it already is one).
    Raises :class:`InvalidInputError` otherwise (ragged, wrong ndim, empty, non-numeric,
    non-finite, non-positive weight).
    """
    arr = _as_float_array(P, "curve net")
    if arr.ndim != 2:
        raise InvalidInputError(
            f"curve net must have shape (n+1, d+1) (2 dimensions); got shape {arr.shape}"
        )
    if arr.shape[0] < 1:
        raise InvalidInputError(f"curve net needs at least one control point; got shape {arr.shape}")
    if arr.shape[1] < 2:
        raise InvalidInputError(
            f"curve net rows must be (w*P, w) with at least one coordinate; got shape {arr.shape}"
        )
    _check_weights(arr, "curve net")
    return arr


def as_surface(S) -> np.ndarray:
    """Validate a homogeneous surface net.

    ``S``: array-like of shape ``(n+1, m+1, d+1)``, ``n, m >= 0``, ``d >= 1``, all entries
    finite, all weights ``> 0``.  Returns a float64 ndarray of the same shape.
    Raises :class:`InvalidInputError` otherwise.
    """
    arr = _as_float_array(S, "surface net")
    if arr.ndim != 3:
        raise InvalidInputError(
            f"surface net must have shape (n+1, m+1, d+1) (3 dimensions); got shape {arr.shape}"
        )
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InvalidInputError(
            f"surface net needs at least one control point in each direction; got shape {arr.shape}"
        )
    if arr.shape[2] < 2:
        raise InvalidInputError(
            f"surface net entries must be (w*P, w) with at least one coordinate; got shape {arr.shape}"
        )
    _check_weights(arr, "surface net")
    return arr


def _as_coeffs(c, what: str) -> np.ndarray:
    """Coefficient array for the Bernstein algebra: ndim >= 1, non-empty axis 0, finite."""
    arr = _as_float_array(c, what)
    if arr.ndim < 1:
        raise InvalidInputError(f"{what} must have at least one axis (the coefficient axis)")
    if arr.shape[0] < 1:
        raise InvalidInputError(f"{what} needs at least one coefficient along axis 0; got shape {arr.shape}")
    return arr


def _as_params(t, what: str = "t") -> np.ndarray:
    """Parameters as a 1-D float64 array ``(T,)``; a scalar becomes ``(1,)``."""
    arr = _as_float_array(t, what)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InvalidInputError(f"{what} must be a scalar or a 1-D array (T,); got shape {arr.shape}")
    return arr


def _as_scalar(x, what: str) -> float:
    arr = _as_float_array(x, what)
    if arr.ndim != 0 and arr.size != 1:
        raise InvalidInputError(f"{what} must be a single number; got shape {arr.shape}")
    return float(arr.reshape(()))


def _as_unit_scalar(x, what: str) -> float:
    s = _as_scalar(x, what)
    if not 0.0 <= s <= 1.0:
        raise InvalidInputError(f"{what} must lie in [0, 1]; got {s!r}")
    return s


def _as_int(k, what: str, minimum: int = 0) -> int:
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, numbers.Integral):
        raise InvalidInputError(f"{what} must be an integer; got {k!r}")
    k = int(k)
    if k < minimum:
        raise InvalidInputError(f"{what} must be >= {minimum}; got {k}")
    return k


# ----------------------------------------------------------------------------------------
# Bernstein basis and curves
# ----------------------------------------------------------------------------------------

def _bernstein(n: int, t: np.ndarray) -> np.ndarray:
    """Unchecked :func:`bernstein_matrix`: ``(T,) -> (T, n+1)`` by the triangular recursion
    ``B_i^k = (1-t) B_i^{k-1} + t B_{i-1}^{k-1}`` (convex combinations on [0, 1]).

    Runs the compiled recursion (``ratess._cbezier.bernstein``, the same operations per
    parameter, bit-identical) when it is built and ``t`` is float64; else
    :func:`_bernstein_numpy`."""
    if _compiled_bernstein is not None and n < _COMPILED_ROWS and t.dtype == np.float64 and t.ndim == 1:
        out = np.empty((t.shape[0], n + 1))
        _compiled_bernstein(n, np.ascontiguousarray(t), out)
        return out
    return _bernstein_numpy(n, t)


def _bernstein_numpy(n: int, t: np.ndarray) -> np.ndarray:
    """The numpy form of :func:`_bernstein` (its fallback, and the reference the compiled
    recursion is tested against).

    The fast form of :func:`_bernstein_reference` (the same values bit for bit,
    ``tests/test_bezier.py`` compares): level 1 is written down (``s * 1`` is ``s`` and
    ``0 + t * 1`` is ``t + 0`` exactly), and the last level is computed straight into
    the columns of the result."""
    T = t.shape[0]
    out = np.empty((T, n + 1))
    if n == 0:
        out[:, 0] = 1.0
        return out
    s = 1.0 - t
    cols = [s, t + 0.0]  # level 1 (t + 0.0: the reference's 0 + t * 1, keeps its zero sign)
    for k in range(2, n):
        new = [s * cols[0]]
        for i in range(1, k):
            new.append(s * cols[i] + t * cols[i - 1])
        new.append(0.0 + t * cols[k - 1])
        cols = new
    o = out.T  # (n+1, T): o[i] is column i of out
    if n == 1:
        o[0] = s
        o[1] = cols[1]
        return out
    np.multiply(s, cols[0], out=o[0])
    for i in range(1, n):
        np.add(s * cols[i], t * cols[i - 1], out=o[i])
    np.add(0.0, t * cols[n - 1], out=o[n])
    return out


def _bernstein_reference(n: int, t: np.ndarray) -> np.ndarray:
    """The plain form of :func:`_bernstein` (the reference its tests compare with)."""
    # column by column (contiguous 1-D arrays; the strided column updates of a (T, n+1)
    # table were the cost for long t), the same operations on every element as the table
    # form: new[0] = s old[0], new[i] = s old[i] + t old[i-1], new[k] = 0 + t old[k-1]
    # (the table's zero-initialized column plus t old[k-1]; keeps the sign of zero)
    s = 1.0 - t
    cols = [np.ones(t.shape[0])]
    for k in range(1, n + 1):
        new = [s * cols[0]]
        for i in range(1, k):
            new.append(s * cols[i] + t * cols[i - 1])
        new.append(0.0 + t * cols[k - 1])
        cols = new
    out = np.empty((t.shape[0], n + 1))  # one C-contiguous array (cheaper than np.stack)
    for i, c in enumerate(cols):
        out[:, i] = c
    return out


def bernstein_matrix(n: int, t) -> np.ndarray:
    """Bernstein basis of degree ``n`` at ``t``.

    ``n``: int >= 0; ``t``: ``(T,)`` (or a scalar).  Returns ``(T, n+1)`` with entry
    ``[k, i] = C(n, i) t_k^i (1 - t_k)^(n-i)``.
    """
    n = _as_int(n, "degree n")
    return _bernstein(n, _as_params(t))


def _hodograph(P: np.ndarray, k: int, axis: int = 0) -> np.ndarray:
    """Unchecked k-th hodograph along ``axis``: ``n!/(n-k)! * Delta^k P`` (empty when k > n)."""
    n = P.shape[axis] - 1
    if k == 0:
        return P.copy()
    if k > n:
        shape = list(P.shape)
        shape[axis] = 0
        return np.zeros(shape)
    factor = float(math.perm(n, k))
    return factor * _diff(P, k, axis)


def _diff(P: np.ndarray, k: int = 1, axis: int = 0) -> np.ndarray:
    """``np.diff(P, n=k, axis=axis)`` for a float array, without its Python-level
    argument handling: the same ``subtract(P[1:], P[:-1])`` along ``axis``, ``k`` times."""
    if axis < 0:
        axis += P.ndim
    hi = (slice(None),) * axis + (slice(1, None),)
    lo = (slice(None),) * axis + (slice(None, -1),)
    for _ in range(k):
        P = P[hi] - P[lo]
    return P


def curve_hodograph_h(P, k: int) -> np.ndarray:
    """Homogeneous k-th derivative net of the curve, factors included.

    ``P``: ``(n+1, d+1)``; ``k``: int >= 0.  Returns ``(n-k+1, d+1)``,
    ``n!/(n-k)! * Delta^k P``, the Bézier net of degree ``n-k`` of ``d^k/dt^k (R, w)``.
    When ``k > n`` the derivative is identically zero and the result has shape ``(0, d+1)``.
    """
    P = as_curve(P)
    k = _as_int(k, "derivative order k")
    return _hodograph(P, k)


def _curve_derivs_h(P: np.ndarray, t: np.ndarray, order: int) -> np.ndarray:
    n = P.shape[0] - 1
    out = np.zeros((order + 1, t.shape[0], P.shape[1]))
    for k in range(min(order, n) + 1):
        H = _hodograph(P, k)
        out[k] = _bernstein(n - k, t) @ H
    return out


def curve_eval_h(P, t) -> np.ndarray:
    """Homogeneous curve points.  ``P``: ``(n+1, d+1)``, ``t``: ``(T,)`` -> ``(T, d+1)``."""
    P = as_curve(P)
    t = _as_params(t)
    return _bernstein(P.shape[0] - 1, t) @ P


def curve_derivs_h(P, t, order: int = 2) -> np.ndarray:
    """Homogeneous derivatives ``d^k/dt^k (R, w)`` for ``k = 0..order``.

    ``P``: ``(n+1, d+1)``, ``t``: ``(T,)``, ``order``: int >= 0.
    Returns ``(order+1, T, d+1)`` (zeros for ``k > n``).
    """
    P = as_curve(P)
    t = _as_params(t)
    order = _as_int(order, "order")
    return _curve_derivs_h(P, t, order)


def curve_eval(P, t) -> np.ndarray:
    """Projected curve points ``R/w``.  ``P``: ``(n+1, d+1)``, ``t``: ``(T,)`` -> ``(T, d)``."""
    H = curve_eval_h(P, t)
    return H[:, :-1] / H[:, -1:]


def _project_derivs(H: np.ndarray) -> np.ndarray:
    """Quotient rule. ``H``: ``(3, T, d+1)`` homogeneous (value, first, second) ->
    ``(3, T, d)`` projected (r, r', r'')."""
    w = H[:, :, -1:]
    R = H[:, :, :-1]
    r = R[0] / w[0]
    r1 = (R[1] - r * w[1]) / w[0]
    r2 = (R[2] - 2.0 * r1 * w[1] - r * w[2]) / w[0]
    return np.stack([r, r1, r2])


def curve_derivs(P, t) -> np.ndarray:
    """Projected point, first and second derivative of the rational curve.

    ``P``: ``(n+1, d+1)``, ``t``: ``(T,)``.  Returns ``(3, T, d)``: ``r(t), r'(t), r''(t)``.
    """
    P = as_curve(P)
    t = _as_params(t)
    return _project_derivs(_curve_derivs_h(P, t, 2))


def rational_second_derivative(P) -> np.ndarray:
    """``r''(t)`` of the rational curve in rational Bernstein form of degree ``3n``.

    ``r'' = N / w^3`` with ``N = R'' w^2 - 2 R' w' w - R w'' w + 2 R w'^2`` (degree
    ``3n - 2``, elevated to ``3n``).  ``P``: ``(n+1, d+1)``.  Returns ``(3n+1, d+1)``:
    the first ``d`` columns are the Bernstein coefficients of ``N``, the last column those
    of ``w^3``; so projecting row ``i`` gives the "rational Bernstein control point"
    ``N_i / W_i`` and projecting the evaluated net gives ``r''(t)``.
    For ``n = 0`` the result is ``(1, d+1)`` with ``N = 0``.  For ``n = 1`` ``N`` has degree 1
    (``R'' = w'' = 0`` but ``r''`` is not zero in general).
    """
    P = as_curve(P)
    n = P.shape[0] - 1
    d = P.shape[1] - 1
    R = P[:, :-1]
    w = P[:, -1:]
    w2 = _multiply(w, w)
    w3 = _multiply(w2, w)
    if n == 0:
        return np.concatenate([np.zeros((1, d)), w3], axis=1)
    H1 = _hodograph(P, 1)
    R1, w1 = H1[:, :-1], H1[:, -1:]
    # each term has degree 3n - 2
    N = -2.0 * _multiply(_multiply(R1, w1), w) + 2.0 * _multiply(R, _multiply(w1, w1))
    if n >= 2:
        H2 = _hodograph(P, 2)
        R2, w2nd = H2[:, :-1], H2[:, -1:]
        N = N + _multiply(R2, w2) - _multiply(_multiply(R, w2nd), w)
    N = _elevate(N, 2)
    return np.concatenate([N, w3], axis=1)


def _decasteljau_split(c: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Unchecked de Casteljau subdivision along axis 0 (trailing axes ride along)."""
    n = c.shape[0] - 1
    left = np.empty_like(c)
    right = np.empty_like(c)
    Q = c.copy()
    for level in range(n + 1):
        left[level] = Q[0]
        right[n - level] = Q[-1]
        if level < n:
            Q = (1.0 - s) * Q[:-1] + s * Q[1:]
    return left, right


def _blossom_restrict(c: np.ndarray, a: float, b: float) -> np.ndarray:
    """Unchecked restriction of a Bézier polynomial to ``[a, b]`` along axis 0.

    Coefficient ``i`` of the result is the blossom ``c[a^(n-i), b^i]``, computed by a
    de Casteljau table in which ``levels[j]`` holds the partial blossom with ``j``
    arguments ``b`` (the others ``a``).
    """
    n = c.shape[0] - 1
    levels = [c.copy()]
    for step in range(n):
        nxt = [(1.0 - a) * levels[0][:-1] + a * levels[0][1:]]
        for j in range(1, step + 2):
            src = levels[j - 1]
            nxt.append((1.0 - b) * src[:-1] + b * src[1:])
        levels = nxt
    return np.concatenate(levels, axis=0)


def _blossom_restrict_many(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unchecked restriction of ``K`` Bézier polynomials along axis 1.

    ``c``: ``(K, n+1, ...)`` (or ``(1, n+1, ...)``, broadcast against ``a``); ``a, b``:
    ``(K,)``.  Returns ``(K, n+1, ...)``: row ``k`` is :func:`_blossom_restrict` of
    ``c[k]`` to ``[a[k], b[k]]``, computed by the same de Casteljau table with the same
    floating-point operations in the same order (bit-identical results)."""
    n = c.shape[1] - 1
    K = a.shape[0]
    shape = (K,) + (1,) * (c.ndim - 1)
    a = a.reshape(shape)
    b = b.reshape(shape)
    a1, b1 = 1.0 - a, 1.0 - b
    # (a (1, n+1, ...) net needs no broadcast copy when there is a step: the first
    # step's products broadcast it against a and b, with the same values)
    levels = [c if n > 0 and c.shape[0] in (1, K) else np.broadcast_to(c, (K,) + c.shape[1:])]
    for step in range(n):
        nxt = [a1 * levels[0][:, :-1] + a * levels[0][:, 1:]]
        for j in range(1, step + 2):
            src = levels[j - 1]
            nxt.append(b1 * src[:, :-1] + b * src[:, 1:])
        levels = nxt
    return np.concatenate(levels, axis=1)


def _as_param_array(x, K: int | None, what: str, extrapolate: bool) -> np.ndarray:
    arr = _as_float_array(x, what)
    if arr.ndim != 1 or (K is not None and arr.shape[0] != K):
        raise InvalidInputError(f"{what} must be a 1-D array{'' if K is None else f' of length {K}'}; got shape {arr.shape}")
    if not extrapolate and (np.any(arr < 0.0) or np.any(arr > 1.0)):
        raise InvalidInputError(f"{what} must lie in [0, 1] (or pass extrapolate=True)")
    return arr


def curve_restrict_many(P, a, b, *, extrapolate: bool = False) -> np.ndarray:
    """:func:`curve_restrict` for many intervals at once.

    ``P``: ``(n+1, d+1)``; ``a, b``: ``(K,)``.  Returns ``(K, n+1, d+1)``, row ``k`` equal
    (bit for bit) to ``curve_restrict(P, a[k], b[k])``.  ``extrapolate`` as there."""
    P = as_curve(P)
    a = _as_param_array(a, None, "restriction starts a", extrapolate)
    b = _as_param_array(b, a.shape[0], "restriction ends b", extrapolate)
    return _blossom_restrict_many(P[None], a, b)


def _surface_restrict_many(S: np.ndarray, u0, u1, v0, v1) -> np.ndarray:
    """Unchecked :func:`surface_restrict_many`; ``S`` ``(n+1, m+1, d+1)`` or ``(K, ...)``.
    Runs the compiled loop (``ratess._cbezier``, bit-identical) when it is built, else
    :func:`_surface_restrict_numpy`."""
    if S.ndim == 3:
        S = S[None]
    K = len(u0)
    if (_compiled_restrict is not None and S.shape[1] <= _COMPILED_ROWS and S.shape[2] <= _COMPILED_ROWS
            and S.shape[0] in (1, K) and K):
        out = np.empty((K,) + S.shape[1:])
        _compiled_restrict(np.ascontiguousarray(S, dtype=np.float64), *(np.ascontiguousarray(x, dtype=np.float64)
                           for x in (u0, u1, v0, v1)), out)
        return out
    return _surface_restrict_numpy(S, u0, u1, v0, v1)


def _surface_restrict_numpy(S: np.ndarray, u0, u1, v0, v1) -> np.ndarray:
    """:func:`_surface_restrict_many` in numpy, ``S (K or 1, n+1, m+1, d+1)``: the
    reference of the compiled loop and its fallback."""
    Q = _blossom_restrict_many(S, u0, u1)  # (K, n+1, m+1, d+1), along u
    Q = _blossom_restrict_many(np.swapaxes(Q, 1, 2), v0, v1)  # along v
    return np.ascontiguousarray(np.swapaxes(Q, 1, 2))


def surface_restrict_many(S, u0, u1, v0, v1, *, extrapolate: bool = False) -> np.ndarray:
    """:func:`surface_restrict` of one patch to ``K`` boxes at once.

    ``S``: ``(n+1, m+1, d+1)``; ``u0, u1, v0, v1``: ``(K,)``.  Returns ``(K, n+1, m+1,
    d+1)``; box ``k`` is ``[u0[k], u1[k]] x [v0[k], v1[k]]``, bit-identical to
    ``surface_restrict(S, u0[k], u1[k], v0[k], v1[k])``.  Restriction is linear in the
    net (one matrix per box and direction), so this is a batched tensor product; no
    Python loop runs per box.  ``extrapolate`` as in :func:`surface_restrict`."""
    S = as_surface(S)
    u0 = _as_param_array(u0, None, "u0", extrapolate)
    K = u0.shape[0]
    u1 = _as_param_array(u1, K, "u1", extrapolate)
    v0 = _as_param_array(v0, K, "v0", extrapolate)
    v1 = _as_param_array(v1, K, "v1", extrapolate)
    return _surface_restrict_many(S, u0, u1, v0, v1)


def curve_split(P, s) -> tuple[np.ndarray, np.ndarray]:
    """De Casteljau subdivision at ``s`` in [0, 1].

    ``P``: ``(n+1, d+1)``.  Returns ``(left, right)``, each ``(n+1, d+1)``, covering
    ``[0, s]`` and ``[s, 1]`` reparameterized to [0, 1].  ``s = 0`` (``s = 1``) gives a
    left (right) side collapsed to the point ``P(0)`` (``P(1)``), repeated ``n+1`` times.
    """
    P = as_curve(P)
    s = _as_unit_scalar(s, "split parameter s")
    return _decasteljau_split(P, s)


def _restrict_end(x, what: str, extrapolate: bool) -> float:
    return _as_scalar(x, what) if extrapolate else _as_unit_scalar(x, what)


def curve_restrict(P, a, b, *, extrapolate: bool = False) -> np.ndarray:
    """The net of the curve restricted to ``[a, b]`` reparameterized to [0, 1] (blossoming).

    ``P``: ``(n+1, d+1)``; ``a, b`` in [0, 1].  Returns ``(n+1, d+1)`` with
    ``Q(s) = P(a + s (b - a))``.  ``a > b`` gives the reversed piece, ``a == b`` a net
    collapsed to the single point ``P(a)``.
    ``extrapolate=True`` lets ``a, b`` be any finite numbers (polynomial extension of the
    curve beyond [0, 1]); the result is then *not* validated: its weights may be
    non-positive and the caller must check them (e.g. with :func:`as_curve`).
    """
    P = as_curve(P)
    a = _restrict_end(a, "restriction start a", extrapolate)
    b = _restrict_end(b, "restriction end b", extrapolate)
    return _blossom_restrict(P, a, b)


def curve_elevate(P, r: int = 1) -> np.ndarray:
    """Degree elevation by ``r >= 0``.  ``P``: ``(n+1, d+1)`` -> ``(n+r+1, d+1)``, same curve."""
    P = as_curve(P)
    r = _as_int(r, "elevation r")
    return _elevate(P, r)


# ----------------------------------------------------------------------------------------
# Bernstein algebra along axis 0
# ----------------------------------------------------------------------------------------

def _comb_row(n: int) -> np.ndarray:
    return np.array([float(math.comb(n, i)) for i in range(n + 1)])


def _multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unchecked Bernstein product along axis 0 (trailing axes broadcast)."""
    p = a.shape[0] - 1
    q = b.shape[0] - 1
    tail = np.broadcast_shapes(a.shape[1:], b.shape[1:])
    ea = (slice(None),) + (None,) * (a.ndim - 1)
    eb = (slice(None),) + (None,) * (b.ndim - 1)
    A = a * _comb_row(p)[ea]
    Bs = b * _comb_row(q)[eb]
    out = np.zeros((p + q + 1,) + tail)
    for i in range(p + 1):
        out[i : i + q + 1] += A[i] * Bs
    eo = (slice(None),) + (None,) * len(tail)
    return out / _comb_row(p + q)[eo]


def _elevate(c: np.ndarray, r: int) -> np.ndarray:
    if r == 0:
        return c.copy()
    return _multiply(c, np.ones((r + 1,) + (1,) * (c.ndim - 1)))


def bernstein_multiply(a, b) -> np.ndarray:
    """Product of two Bernstein polynomials along axis 0.

    ``a``: ``(p+1, ...)``, ``b``: ``(q+1, ...)`` with broadcast-compatible trailing shapes.
    Returns ``(p+q+1, broadcast(...))`` with
    ``c_k = sum_{i+j=k} C(p,i) C(q,j) / C(p+q,k) a_i b_j``.
    """
    a = _as_coeffs(a, "first factor a")
    b = _as_coeffs(b, "second factor b")
    try:
        np.broadcast_shapes(a.shape[1:], b.shape[1:])
    except ValueError:
        raise InvalidInputError(
            f"trailing shapes do not broadcast: {a.shape[1:]} and {b.shape[1:]}"
        ) from None
    return _multiply(a, b)


def bernstein_elevate(c, r: int) -> np.ndarray:
    """Degree elevation by ``r >= 0`` along axis 0: ``(n+1, ...) -> (n+r+1, ...)``."""
    c = _as_coeffs(c, "coefficients c")
    r = _as_int(r, "elevation r")
    return _elevate(c, r)


def _to_power_matrix(n: int) -> np.ndarray:
    """``M[k, i] = C(n,k) C(k,i) (-1)^(k-i)`` (exact integers, then float)."""
    M = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for i in range(k + 1):
            M[k, i] = float(math.comb(n, k) * math.comb(k, i) * (-1) ** (k - i))
    return M


def _to_bernstein_matrix(n: int) -> np.ndarray:
    """``M[i, k] = C(i,k) / C(n,k)`` for ``k <= i``."""
    M = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for k in range(i + 1):
            M[i, k] = math.comb(i, k) / math.comb(n, k)
    return M


def bernstein_to_power(c) -> np.ndarray:
    """Bernstein coefficients -> monomial coefficients along axis 0.

    ``c``: ``(n+1, ...)``; returns ``a`` of the same shape with
    ``sum_i c_i B_i^n(t) = sum_k a_k t^k``, ``a_k = C(n,k) sum_{i<=k} C(k,i)(-1)^(k-i) c_i``.
    """
    c = _as_coeffs(c, "Bernstein coefficients c")
    M = _to_power_matrix(c.shape[0] - 1)
    return np.tensordot(M, c, axes=(1, 0))


def power_to_bernstein(a) -> np.ndarray:
    """Monomial coefficients -> Bernstein coefficients along axis 0.

    ``a``: ``(n+1, ...)``; returns ``c`` of the same shape with
    ``c_i = sum_{k<=i} C(i,k)/C(n,k) a_k``.
    """
    a = _as_coeffs(a, "power coefficients a")
    M = _to_bernstein_matrix(a.shape[0] - 1)
    return np.tensordot(M, a, axes=(1, 0))


# ----------------------------------------------------------------------------------------
# surfaces
# ----------------------------------------------------------------------------------------

def _as_uv(u, v) -> tuple[np.ndarray, np.ndarray]:
    u = _as_params(u, "u")
    v = _as_params(v, "v")
    if u.shape != v.shape:
        raise InvalidInputError(f"u and v must be paired (same length); got {u.shape} and {v.shape}")
    return u, v


def _eval_pairs(S: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unchecked paired evaluation of any (possibly empty-axis) net -> ``(N, d+1)``."""
    if S.shape[0] == 0 or S.shape[1] == 0:
        return np.zeros((u.shape[0], S.shape[2]))
    Bu = _bernstein(S.shape[0] - 1, u)
    Bv = _bernstein(S.shape[1] - 1, v)
    tmp = np.einsum("ni,ijk->njk", Bu, S)
    return np.einsum("njk,nj->nk", tmp, Bv)


def surface_eval_h(S, u, v) -> np.ndarray:
    """Homogeneous surface points at paired parameters.

    ``S``: ``(n+1, m+1, d+1)``; ``u, v``: ``(N,)`` each.  Returns ``(N, d+1)``.
    """
    S = as_surface(S)
    u, v = _as_uv(u, v)
    return _eval_pairs(S, u, v)


def surface_eval_grid_h(S, u, v) -> np.ndarray:
    """Homogeneous surface points on the grid ``u x v``.

    ``S``: ``(n+1, m+1, d+1)``; ``u``: ``(U,)``, ``v``: ``(V,)``.  Returns ``(U, V, d+1)``.
    """
    S = as_surface(S)
    u = _as_params(u, "u")
    v = _as_params(v, "v")
    Bu = _bernstein(S.shape[0] - 1, u)
    Bv = _bernstein(S.shape[1] - 1, v)
    return np.einsum("ai,ijk,bj->abk", Bu, S, Bv, optimize=True)


def surface_eval(S, u, v) -> np.ndarray:
    """Projected surface points.  ``S``: ``(n+1, m+1, d+1)``; ``u, v``: ``(N,)`` -> ``(N, d)``."""
    H = surface_eval_h(S, u, v)
    return H[:, :-1] / H[:, -1:]


def _second_nets(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Huu = _hodograph(S, 2, axis=0)
    Huv = _hodograph(_hodograph(S, 1, axis=0), 1, axis=1)
    Hvv = _hodograph(S, 2, axis=1)
    return Huu, Huv, Hvv


def surface_second_nets(S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bézier nets of the homogeneous second partials, factors included.

    ``S``: ``(n+1, m+1, d+1)``.  Returns ``(Huu, Huv, Hvv)`` of shapes
    ``(n-1, m+1, d+1)`` = ``n(n-1) Delta_u^2 S``, ``(n, m, d+1)`` =
    ``n m Delta_u Delta_v S`` and ``(n+1, m-1, d+1)`` = ``m(m-1) Delta_v^2 S``; an axis has
    size 0 when the degree is too low (``n < 2`` for Huu, ``n < 1`` or ``m < 1`` for Huv,
    ``m < 2`` for Hvv), meaning that partial is identically zero.
    """
    return _second_nets(as_surface(S))


def _eval_pairs_cached(S: np.ndarray, u: np.ndarray, v: np.ndarray, cache: dict) -> np.ndarray:
    """:func:`_eval_pairs` with the Bernstein matrices of each degree computed once per
    ``cache`` (the same matrices, so the same values)."""
    if S.shape[0] == 0 or S.shape[1] == 0:
        return np.zeros((u.shape[0], S.shape[2]))
    nu, nv = S.shape[0] - 1, S.shape[1] - 1
    Bu = cache.get(("u", nu))
    if Bu is None:
        Bu = cache[("u", nu)] = _bernstein(nu, u)
    Bv = cache.get(("v", nv))
    if Bv is None:
        Bv = cache[("v", nv)] = _bernstein(nv, v)
    tmp = np.einsum("ni,ijk->njk", Bu, S)
    return np.einsum("njk,nj->nk", tmp, Bv)


def surface_points_many(nets: np.ndarray, patch: np.ndarray, u: np.ndarray, v: np.ndarray, *,
                        normals: bool = False) -> np.ndarray:
    """Unchecked: point ``k`` of patch ``nets[patch[k]]`` at its Bézier parameters ``(u[k],
    v[k])``, projected (``normals`` False) or the cross product ``s_u x s_v`` of the
    projected partials there (True).  ``nets (P, n+1, m+1, 4)`` validated (positive
    weights), ``patch (N,)`` int, ``u, v (N,)``; returns ``(N, 3)``.  Runs the compiled
    loop (``ratess._cbezier.surface_points``) when it is built, else
    :func:`_surface_points_numpy`; the two agree to rounding (tests/test_compiled_kernels.py)."""
    N = len(patch)
    if (_compiled_points is not None and nets.shape[1] <= _COMPILED_ROWS and nets.shape[2] <= _COMPILED_ROWS
            and nets.shape[3] == 4):
        out = np.empty((N, 3))
        _compiled_points(np.ascontiguousarray(nets, dtype=np.float64), np.ascontiguousarray(patch, dtype=np.int64),
                         np.ascontiguousarray(u, dtype=np.float64), np.ascontiguousarray(v, dtype=np.float64),
                         out, 1 if normals else 0)
        return out
    return _surface_points_numpy(nets, patch, u, v, normals=normals)


def surface_first_derivs_many(nets, patch: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Unchecked: ``(s, s_u, s_v)``, each ``(N, 3)``, of point ``k`` of patch
    ``nets[patch[k]]`` at its Bézier parameters ``(u[k], v[k])`` (anywhere: outside
    [0, 1] the patch is extrapolated), the projected point and its partials in those
    parameters.  ``nets (P, n+1, m+1, 4)`` validated (positive weights), or a list of
    such nets of different shapes; ``patch (N,)`` int, ``u, v (N,)``.  Runs the compiled
    loop (``ratess._cbezier.surface_points``, mode 2; session 23) on stacked nets when it
    is built, else :func:`_surface_first_derivs_numpy`; the two agree bit for bit
    (tests/test_compiled_kernels.py)."""
    N = len(patch)
    if (_compiled_points is not None and not isinstance(nets, list) and nets.shape[1] <= _COMPILED_ROWS
            and nets.shape[2] <= _COMPILED_ROWS and nets.shape[3] == 4):
        out = np.empty((N, 9))
        _compiled_points(np.ascontiguousarray(nets, dtype=np.float64), np.ascontiguousarray(patch, dtype=np.int64),
                         np.ascontiguousarray(u, dtype=np.float64), np.ascontiguousarray(v, dtype=np.float64),
                         out, 2)
        return out[:, 0:3], out[:, 3:6], out[:, 6:9]
    return _surface_first_derivs_numpy(nets, patch, u, v)


def _surface_first_derivs_numpy(nets, patch: np.ndarray, u: np.ndarray, v: np.ndarray):
    """:func:`surface_first_derivs_many` patch by patch in numpy (the reference of the
    compiled loop and its fallback): :func:`_surface_first_derivs` on each patch's
    points."""
    patch = np.asarray(patch, dtype=np.int64)
    out = [np.empty((len(patch), 3)) for _ in range(3)]
    for pi in np.unique(patch):
        sel = patch == pi
        for o, d in zip(out, _surface_first_derivs(nets[int(pi)], u[sel], v[sel])):
            o[sel] = d
    return tuple(out)


def _surface_points_numpy(nets: np.ndarray, patch: np.ndarray, u: np.ndarray, v: np.ndarray, *,
                          normals: bool = False) -> np.ndarray:
    """:func:`surface_points_many` patch by patch in numpy (the reference of the compiled
    loop and its fallback): :func:`surface_eval`'s points, or the cross product of
    :func:`_surface_first_derivs`' partials, on each patch's points in their order."""
    out = np.empty((len(patch), 3))
    order = np.argsort(patch, kind="stable")
    ps = patch[order]
    cut = np.flatnonzero(np.diff(ps)) + 1
    for lo, hi in zip(np.concatenate([[0], cut]).astype(np.int64), np.concatenate([cut, [len(ps)]]).astype(np.int64)):
        if hi <= lo:
            continue
        sel = order[lo:hi]
        net = nets[ps[lo]]
        if normals:
            _, su, sv = _surface_first_derivs(net, u[sel], v[sel])
            out[sel] = np.cross(su, sv)
        else:
            H = _eval_pairs(net, u[sel], v[sel])
            out[sel] = H[:, :-1] / H[:, -1:]
    return out


def _surface_derivs_h(S: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    Hu = _hodograph(S, 1, axis=0)
    Hv = _hodograph(S, 1, axis=1)
    Huu, Huv, Hvv = _second_nets(S)
    cache: dict = {}
    return np.stack([_eval_pairs_cached(H, u, v, cache) for H in (S, Hu, Hv, Huu, Huv, Hvv)])


def _surface_first_derivs(S: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Unchecked projected ``(s, s_u, s_v)``, each ``(N, d)``: the first three rows of
    :func:`surface_derivs` with the same operations (the second partials skipped)."""
    cache: dict = {}
    H0 = _eval_pairs_cached(S, u, v, cache)
    H1 = _eval_pairs_cached(_hodograph(S, 1, axis=0), u, v, cache)
    H2 = _eval_pairs_cached(_hodograph(S, 1, axis=1), u, v, cache)
    w0 = H0[:, -1:]
    s = H0[:, :-1] / w0
    su = (H1[:, :-1] - s * H1[:, -1:]) / w0
    sv = (H2[:, :-1] - s * H2[:, -1:]) / w0
    return s, su, sv


def surface_derivs_h(S, u, v) -> np.ndarray:
    """Homogeneous value and partials up to order 2 at paired parameters.

    ``S``: ``(n+1, m+1, d+1)``; ``u, v``: ``(N,)``.  Returns ``(6, N, d+1)`` in the order
    ``(S, S_u, S_v, S_uu, S_uv, S_vv)`` (zeros where the degree is too low).
    """
    S = as_surface(S)
    u, v = _as_uv(u, v)
    return _surface_derivs_h(S, u, v)


def surface_derivs(S, u, v) -> np.ndarray:
    """Projected value and partials up to order 2 at paired parameters.

    ``S``: ``(n+1, m+1, d+1)``; ``u, v``: ``(N,)``.  Returns ``(6, N, d)`` in the order
    ``(s, s_u, s_v, s_uu, s_uv, s_vv)`` by the quotient rule on ``s = R/w``.
    """
    S = as_surface(S)
    u, v = _as_uv(u, v)
    H = _surface_derivs_h(S, u, v)
    R = H[:, :, :-1]
    w = H[:, :, -1:]
    s = R[0] / w[0]
    su = (R[1] - s * w[1]) / w[0]
    sv = (R[2] - s * w[2]) / w[0]
    suu = (R[3] - 2.0 * su * w[1] - s * w[3]) / w[0]
    suv = (R[4] - su * w[2] - sv * w[1] - s * w[4]) / w[0]
    svv = (R[5] - 2.0 * sv * w[2] - s * w[5]) / w[0]
    return np.stack([s, su, sv, suu, suv, svv])


def _as_axis(axis) -> int:
    if isinstance(axis, (bool, np.bool_)) or not isinstance(axis, numbers.Integral) or int(axis) not in (0, 1):
        raise InvalidInputError(f"axis must be 0 (u) or 1 (v); got {axis!r}")
    return int(axis)


def surface_split(S, s, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """De Casteljau subdivision of a surface at ``s`` in [0, 1] along ``axis``
    (0: u, 1: v).  ``S``: ``(n+1, m+1, d+1)``; returns ``(low, high)``, each of the same
    shape, covering ``[0, s]`` and ``[s, 1]`` in that parameter."""
    S = as_surface(S)
    s = _as_unit_scalar(s, "split parameter s")
    axis = _as_axis(axis)
    if axis == 0:
        return _decasteljau_split(S, s)
    lo, hi = _decasteljau_split(np.swapaxes(S, 0, 1), s)
    return np.swapaxes(lo, 0, 1).copy(), np.swapaxes(hi, 0, 1).copy()


def surface_restrict(S, u0, u1, v0, v1, *, extrapolate: bool = False) -> np.ndarray:
    """The net of the surface restricted to ``[u0, u1] x [v0, v1]`` (each end in [0, 1]),
    reparameterized to the unit square: ``Q(s, t) = S(u0 + s (u1-u0), v0 + t (v1-v0))``.
    ``S``: ``(n+1, m+1, d+1)`` -> same shape.
    ``extrapolate=True`` lets the ends be any finite numbers (polynomial extension beyond
    the unit square); the result is then not validated and its weights may be
    non-positive: the caller must check them (e.g. with :func:`as_surface`)."""
    S = as_surface(S)
    u0 = _restrict_end(u0, "u0", extrapolate)
    u1 = _restrict_end(u1, "u1", extrapolate)
    v0 = _restrict_end(v0, "v0", extrapolate)
    v1 = _restrict_end(v1, "v1", extrapolate)
    Q = _blossom_restrict(S, u0, u1)
    Q = _blossom_restrict(np.swapaxes(Q, 0, 1), v0, v1)
    return np.swapaxes(Q, 0, 1).copy()


def surface_elevate(S, ru: int, rv: int) -> np.ndarray:
    """Degree elevation by ``ru`` in u and ``rv`` in v (ints >= 0).
    ``S``: ``(n+1, m+1, d+1)`` -> ``(n+ru+1, m+rv+1, d+1)``, same surface."""
    S = as_surface(S)
    ru = _as_int(ru, "elevation ru")
    rv = _as_int(rv, "elevation rv")
    Q = _elevate(S, ru)
    Q = _elevate(np.swapaxes(Q, 0, 1), rv)
    return np.swapaxes(Q, 0, 1).copy()
