"""Public testing helpers: small plain-data models built without OCC.

``patch_model(net)`` turns one rational Bézier patch into a one-face :class:`Model`
whose boundary is the patch's four iso-curves, exactly — handy to test the mesher on
surfaces whose geometry is known in closed form, and for users to check their own
patches.
"""
from __future__ import annotations

import numpy as np

from .bezier import as_surface
from .brep import (
    BezierCurvePiece,
    Body,
    Edge,
    EdgeUse,
    Face,
    Loop,
    Model,
    Patch,
    PiecewiseCurve,
    Vertex,
)

__all__ = ["patch_model"]


def _line(p0, p1, t0=0.0, t1=1.0) -> PiecewiseCurve:
    net = np.array([[p0[0], p0[1], 1.0], [p1[0], p1[1], 1.0]])
    return PiecewiseCurve([BezierCurvePiece(t0, t1, net)])


def patch_model(net, *, name: str | None = None, reversed: bool = False) -> Model:
    """A one-face model: the patch ``net (n+1, m+1, 4)`` on [0, 1]^2 trimmed by its own
    boundary.  Edges (all parameterized by the running u or v in [0, 1]):
    0: v = 0, 1: u = 1, 2: v = 1, 3: u = 0; the outer loop runs counter-clockwise in
    (u, v): edge 0 forward, 1 forward, 2 reversed, 3 reversed."""
    S = as_surface(net)
    if S.shape[-1] != 4:
        from .errors import InvalidInputError

        raise InvalidInputError("patch_model needs a 3D patch: net of shape (n+1, m+1, 4)")
    corners = [S[0, 0], S[-1, 0], S[-1, -1], S[0, -1]]
    vertices = [Vertex(i, c[:3] / c[3], 0.0) for i, c in enumerate(corners)]
    curves = [S[:, 0], S[-1, :], S[:, -1], S[0, :]]
    ends = [(0, 1), (1, 2), (3, 2), (0, 3)]
    edges = [
        Edge(index=i, t_range=(0.0, 1.0), vertices=ends[i], tolerance=0.0, degenerate=False,
             curve=PiecewiseCurve([BezierCurvePiece(0.0, 1.0, np.array(curves[i]))]))
        for i in range(4)
    ]
    pcurves = [
        _line((0, 0), (1, 0)),
        _line((1, 0), (1, 1)),
        _line((0, 1), (1, 1)),
        _line((0, 0), (0, 1)),
    ]
    uses = [EdgeUse(0, False, pcurves[0]), EdgeUse(1, False, pcurves[1]),
            EdgeUse(2, True, pcurves[2]), EdgeUse(3, True, pcurves[3])]
    n, m = S.shape[0] - 1, S.shape[1] - 1
    face = Face(
        index=0, surface_type="bezier", reversed=reversed,
        patches=[Patch(S, (0.0, 1.0), (0.0, 1.0), (0, 0))],
        loops=[Loop(uses, outer=True)], uv_bounds=(0.0, 1.0, 0.0, 1.0),
        u_knots=np.array([0.0, 1.0]), v_knots=np.array([0.0, 1.0]),
        u_continuity=[], v_continuity=[], name=name,
    )
    del n, m
    return Model(vertices=vertices, edges=edges, faces=[face],
                 bodies=[Body(0, "faces", [0], name=name)], source=name or "patch")
