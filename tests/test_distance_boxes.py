"""The verifier's face boxes (ratess.occ.distance.FaceSet._compute_boxes) contain their
faces: the per-point face culling is only sound if they do.

OCC's ``BRepBndLib::Add`` box alone does not always (a torus face of asitus/0081 whose
box misses the face's corner by 0.21 mm made the verifier report 0.108 for mesh points
0.0016 from the face); the boxes are OCC's united with the edge boxes and, on spheres
and tori, the closed-form interior extremes.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.occ.distance import FaceSet, _Elementary

pytestmark = pytest.mark.occ

F0081 = "asitus/0081_model_mania_2004-Phase2_colored.stp"


def _faces(path):
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    return extract(load(path)).original_faces


def _outside(P, box):
    """How far the points ``P (N, 3)`` lie outside ``box (2, 3)`` (0 inside)."""
    return float(np.max(np.maximum(np.maximum(box[0] - P, P - box[1]), 0.0), initial=0.0))


def test_torus_face_of_0081_is_culled_soundly(corpus_dir):
    # mesh points near face 58's corner (uv 2.7233, 3.636/3.646 on the torus, inside the
    # trim): their true distances, from OCC's point-face extrema on the face alone
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_ExtPF
    from OCP.gp import gp_Pnt
    from OCP.TopoDS import TopoDS

    faces = _faces(corpus_dir / F0081)
    fs = FaceSet(faces)
    P = np.array([(-26.981, 18.248, 67.065), (-27.088, 18.225, 67.058)])
    truth = []
    for p in P:
        ex = BRepExtrema_ExtPF(BRepBuilderAPI_MakeVertex(gp_Pnt(*p)).Vertex(), TopoDS.Face(faces[58]))
        truth.append(min(math.sqrt(ex.SquareDistance(i)) for i in range(1, ex.NbExt() + 1)))
    d, f = fs.distance(P)
    np.testing.assert_allclose(d, truth, rtol=1e-9)
    assert np.all(f == 58) and np.all(d < 0.005)
    fast, _ = fs.fast_distance(P, eps=1e-6)
    np.testing.assert_allclose(fast, truth, rtol=1e-6)


@pytest.mark.parametrize("rel", [F0081, "asitus/bolt-colored-faces.stp", "occt/bug27693_cornetta-step.stp",
                                 "asitus/0084_P10_grabcad-high-koncept_colored.step"])
def test_every_face_sample_lies_in_its_box(corpus_dir, rel):
    fs = FaceSet(_faces(corpus_dir / rel))
    S, face, _ = fs.sample(count=60_000)
    worst = max(_outside(S[face == i], fs.boxes[i]) for i in range(fs.n_faces))
    assert worst == 0.0


@given(
    kind=st.sampled_from(["sphere", "torus"]),
    a=st.floats(0.5, 50.0),
    ratio=st.floats(0.05, 1.5),
    angles=st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
    u0=st.floats(-4.0, 8.0),
    du=st.floats(0.01, 2 * math.pi),
    v0=st.floats(-math.pi / 2, math.pi),
    dv=st.floats(0.01, 2 * math.pi),
)
def test_interior_extent_with_the_boundary_bounds_the_surface(kind, a, ratio, angles, u0, du, v0, dv):
    # a uv rectangle of a sphere or torus in a random frame: the box of its boundary
    # lines (densely sampled) and the interior extremes contains the whole patch
    from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt

    al, be, ga = angles
    z = np.array([math.sin(be) * math.cos(al), math.sin(be) * math.sin(al), math.cos(be)])
    x = np.cross(z, [math.cos(ga), math.sin(ga), 0.3])
    x /= np.linalg.norm(x)
    ax = gp_Ax3(gp_Pnt(1.0, -2.0, 3.0), gp_Dir(*z), gp_Dir(*x))
    if kind == "sphere":
        el = _Elementary("sphere", ax, a)
        v0 = max(v0, -math.pi / 2)
        v1 = min(v0 + dv, math.pi / 2)
        if v1 <= v0:
            return
    else:
        el = _Elementary("torus", ax, a, a * ratio)
        v1 = v0 + dv
    u1 = u0 + du
    s = np.linspace(0.0, 1.0, 2001)
    edges = np.concatenate([
        np.column_stack([u0 + du * s, np.full_like(s, v0)]), np.column_stack([u0 + du * s, np.full_like(s, v1)]),
        np.column_stack([np.full_like(s, u0), v0 + (v1 - v0) * s]), np.column_stack([np.full_like(s, u1), v0 + (v1 - v0) * s]),
    ])
    pts = np.concatenate([el.point(edges), el.interior_extent((u0, u1, v0, v1))])
    box = np.stack([pts.min(axis=0), pts.max(axis=0)])
    g = np.linspace(0.0, 1.0, 121)
    UU, VV = np.meshgrid(u0 + du * g, v0 + (v1 - v0) * g, indexing="ij")
    inner = el.point(np.column_stack([UU.ravel(), VV.ravel()]))
    # slack: the boundary samples' chord error, (arc step)^2 / 8 x curvature, tiny here
    step = max(du, v1 - v0) / 2000 * (el.a + el.b if kind == "torus" else el.a)
    assert _outside(inner, box) <= step * step + 1e-9 * (1 + el.a)
