"""Step sizes: the bounds of Zheng & Sederberg (1998), in one package (numpy; the triangle
certificate's and the patch bounds' inner loops also compiled: ``_ctriangles.pyx``,
``_csurfaces.pyx``).

* :mod:`.curves` — rational Bézier curves: Cheng's step, eq. (17) "new", the weight-point
  and translated variants, approx-D and exact-D (eq. 25);
* :mod:`.surfaces` — Theorem 4, eq. (31)-(33), the du/dv rules, Cheng's surface step,
  translated and weight-point variants;
* :mod:`.triangles` — the certificate of an arbitrary parameter triangle
  (``docs/bounds.md``);
* :mod:`.gradients` — first-derivative bounds for the sliver term of the error budget.
"""
from .curves import CURVE_METHODS, CurveStep, curve_step
from .gradients import curve_speed_bound, surface_gradient_bound
from .surfaces import SURFACE_METHODS, SurfaceBounds, SurfaceStep, surface_bounds, surface_step
from .triangles import triangle_ratio, triangle_ratio_for

__all__ = [
    "CURVE_METHODS",
    "CurveStep",
    "curve_step",
    "curve_speed_bound",
    "surface_gradient_bound",
    "SURFACE_METHODS",
    "SurfaceBounds",
    "SurfaceStep",
    "surface_bounds",
    "surface_step",
    "triangle_ratio",
    "triangle_ratio_for",
]
