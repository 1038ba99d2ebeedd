"""Bound tightness (issue 5): how far ratess's a-priori patch step is from the largest
uniform step that truly meets the tolerance, by dense measurement.  Pure numpy on the
Bézier patches (no OCC), importable by ``benchmarks/run.py`` and the tests.

For a patch ``S`` (homogeneous ``(n+1, m+1, 4)`` over the unit square) and a tolerance
``eps``:

* ratess's step ``(du, dv) = surface_step(S, eps, method)`` (Theorem 4: every right
  triangle with legs ``(du, dv)`` is within ``eps``);
* the measured deviation of the uniform grid with steps ``(l du, l dv)`` (cells
  ``ceil(1 / (l du)) x ceil(1 / (l dv))``, each split along its ``(0,0)-(1,1)``
  diagonal, steps capped at 1): :func:`grid_deviation`, the largest
  ``|r(u, v) - L(u, v)|`` over a level-``level`` barycentric grid of every triangle,
  ``r = R / w`` the patch and ``L`` the fractional-linear triangle interpolating it at
  the triangle's vertices -- the quantity Theorem 4 bounds (it bounds the distance
  between the flat triangle and the surface piece both ways);
* ``l*``: the largest ``l`` whose grid measures within ``eps`` (doubling, then
  bisection; the aspect ``du : dv`` of ratess's step is kept);
* the tightness ratio ``1 / l*`` = ratess's step over the largest uniform step that
  meets ``eps``: 1 is a perfectly tight bound, 0.25 means the steps could be 4x longer.
  A ratio above 1 (ratess's own grid measured above ``eps``) would be a broken bound.

Patches whose step is 1 both ways already (``rule == "flat"`` or both steps capped: a
plane, or ``eps`` large against the patch) have nothing to measure and are counted
apart.  Very fine grids are measured on a strided subset of their cells (at most
``max_cells``; a lower estimate of the grid's maximum, so ``l*`` may come out a little
too large there and the ratio a little too small).
"""
from __future__ import annotations

import math
import statistics
import time

import numpy as np

from ratess.bezier import surface_eval_h
from ratess.steps.surfaces import surface_step

__all__ = ["grid_deviation", "grid_deviation_naive", "patch_tightness", "model_tightness"]


def _bary(level: int) -> np.ndarray:
    """(K, 3) barycentric grid of level ``level`` without the vertices (K = (l+1)(l+2)/2 - 3)."""
    b = np.array([(i, j, level - i - j) for i in range(level + 1) for j in range(level + 1 - i)], dtype=np.float64)
    b = b[np.max(b, axis=1) < level] / level
    return b


def _cells(du: float, dv: float) -> tuple[int, int]:
    return max(1, math.ceil(1.0 / min(du, 1.0) - 1e-12)), max(1, math.ceil(1.0 / min(dv, 1.0) - 1e-12))


def grid_deviation(S: np.ndarray, du: float, dv: float, *, level: int = 4, max_cells: int = 2000) -> float:
    """Largest sampled ``|r - L|`` over the triangles of the uniform grid with steps
    ``(du, dv)`` (see the module docstring).  ``S`` (n+1, m+1, 4) homogeneous."""
    S = np.asarray(S, dtype=np.float64)
    nu, nv = _cells(du, dv)
    iu, iv = np.arange(nu), np.arange(nv)
    if nu * nv > max_cells:  # strided subset of rows and columns, ends included
        k = math.ceil(math.sqrt(nu * nv / max_cells))
        iu = np.unique(np.concatenate([iu[::k], [nu - 1]]))
        iv = np.unique(np.concatenate([iv[::k], [nv - 1]]))
    I, J = np.meshgrid(iu, iv, indexing="ij")
    u0, u1 = I.ravel() / nu, (I.ravel() + 1) / nu
    v0, v1 = J.ravel() / nv, (J.ravel() + 1) / nv
    # two triangles a cell: (00, 10, 11) and (00, 11, 01); vertices (C, 2 tri, 3, 2)
    tri = np.stack([
        np.stack([np.stack([u0, v0], -1), np.stack([u1, v0], -1), np.stack([u1, v1], -1)], 1),
        np.stack([np.stack([u0, v0], -1), np.stack([u1, v1], -1), np.stack([u0, v1], -1)], 1),
    ], 1).reshape(-1, 3, 2)
    B = _bary(level)  # (K, 3)
    Hv = surface_eval_h(S, tri[:, :, 0].ravel(), tri[:, :, 1].ravel()).reshape(-1, 3, S.shape[2])  # (T, 3, 4)
    uv = np.einsum("kv,tvd->tkd", B, tri)  # (T, K, 2)
    H = surface_eval_h(S, uv[..., 0].ravel(), uv[..., 1].ravel()).reshape(len(tri), len(B), S.shape[2])
    r = H[..., :-1] / H[..., -1:]
    Lh = np.einsum("kv,tvd->tkd", B, Hv)  # fractional-linear: barycentric mix of the homogeneous vertices
    L = Lh[..., :-1] / Lh[..., -1:]
    return float(np.max(np.linalg.norm(r - L, axis=2)))


def grid_deviation_naive(S: np.ndarray, du: float, dv: float, *, level: int = 4) -> float:
    """:func:`grid_deviation` the slow way (loops over cells, triangles and points, every
    cell): the reference in the tests."""
    from ratess.bezier import surface_eval

    S = np.asarray(S, dtype=np.float64)
    nu, nv = _cells(du, dv)
    worst = 0.0
    for i in range(nu):
        for j in range(nv):
            a, b = (i / nu, j / nv), ((i + 1) / nu, (j + 1) / nv)
            for t in (((a[0], a[1]), (b[0], a[1]), (b[0], b[1])), ((a[0], a[1]), (b[0], b[1]), (a[0], b[1]))):
                hv = [surface_eval_h(S, np.array([p[0]]), np.array([p[1]]))[0] for p in t]
                for x in range(level + 1):
                    for y in range(level + 1 - x):
                        z = level - x - y
                        if max(x, y, z) == level:
                            continue
                        w = (x / level, y / level, z / level)
                        u = sum(w[k] * t[k][0] for k in range(3))
                        v = sum(w[k] * t[k][1] for k in range(3))
                        r = surface_eval(S, np.array([u]), np.array([v]))[0]
                        h = sum(w[k] * hv[k] for k in range(3))
                        worst = max(worst, float(np.linalg.norm(r - h[:-1] / h[-1])))
    return worst


def patch_tightness(S, eps: float, *, method: str = "best", level: int = 4, max_cells: int = 2000,
                    iters: int = 12) -> dict:
    """``{"ratio", "lam", "du", "dv", "dev_at_step", "flat"}`` for one patch (module
    docstring).  ``ratio`` is None for a flat patch (nothing to measure)."""
    st = surface_step(S, eps, method)
    du, dv = float(st.du), float(st.dv)
    out = {"du": du, "dv": dv, "rule": st.rule, "flat": False}
    if st.rule == "flat" or (du >= 1.0 and dv >= 1.0):
        out.update(flat=True, ratio=None, lam=None, dev_at_step=None)
        return out

    def dev(lam):
        return grid_deviation(S, min(1.0, lam * du), min(1.0, lam * dv), level=level, max_cells=max_cells)

    d1 = dev(1.0)
    out["dev_at_step"] = d1
    lo, hi = 1.0, None
    lam_cap = 1.0 / min(du, dv)  # beyond it both steps are 1
    if d1 > eps:  # ratess's own grid measured above eps: the bound would be broken
        lo, hi = 0.0, 1.0
    else:
        lam = 2.0
        while True:
            lam_t = min(lam, lam_cap)
            if dev(lam_t) <= eps:
                lo = lam_t
                if lam_t >= lam_cap:
                    break
                lam *= 2.0
            else:
                hi = lam_t
                break
    if hi is not None:
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if dev(mid) <= eps:
                lo = mid
            else:
                hi = mid
    lam = lo if lo > 0 else 0.5 * hi
    out.update(lam=lam, ratio=1.0 / lam, capped=hi is None)
    return out


def model_tightness(path: str, tol: float, *, max_patches: int = 200, method: str = "best") -> dict:
    """Tightness over the patches of a STEP model at absolute ``tol`` (ratess's own
    extraction; at most ``max_patches`` patches, evenly spread over the model's list).
    Returns median / worst (smallest ratio) / tightest (largest) over the non-flat
    patches, with counts."""
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    t0 = time.perf_counter()
    model = extract(load(path)).model
    nets = [p.net for f in model.faces for p in f.patches]
    pick = np.unique(np.linspace(0, len(nets) - 1, min(len(nets), max_patches)).astype(np.int64)) if nets else []
    ratios, flat, broken = [], 0, 0
    for k in pick:
        r = patch_tightness(nets[int(k)], tol, method=method)
        if r["flat"]:
            flat += 1
            continue
        ratios.append(r["ratio"])
        broken += int(r["ratio"] > 1.0)
    return {
        "n_patches": len(nets), "measured": len(ratios), "flat": flat, "broken": broken,
        "median": statistics.median(ratios) if ratios else None,
        "worst": min(ratios) if ratios else None, "tightest": max(ratios) if ratios else None,
        "tight_s": time.perf_counter() - t0,
    }


def main(argv=None) -> int:
    """``python benchmarks/tightness.py --tol-rel 1e-3 FILE...``: one JSON line a file."""
    import argparse
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+")
    ap.add_argument("--tol-rel", type=float, nargs="+", default=[1e-3])
    ap.add_argument("--max-patches", type=int, default=60)
    args = ap.parse_args(argv)
    from ratess.api import model_diagonal
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    for f in args.files:
        diag = model_diagonal(extract(load(f)).model)
        for tr in args.tol_rel:
            res = model_tightness(f, tr * diag, max_patches=args.max_patches)
            print(json.dumps({"file": Path(f).name, "tol_rel": tr, **res}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
