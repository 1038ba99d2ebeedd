"""Issue 5, "local translation": the bounds translate each (sub-)patch to its own centre,
so moving a model far from the origin must not change its mesh much.  Models moved by
1e3 and 1e6 times their size, as a placed instance (a location, as STEP assemblies place
parts) and with the translation baked into the geometry (BRepBuilderAPI_Transform)."""
from __future__ import annotations

import pytest

pytest.importorskip("OCP")

from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform  # noqa: E402
from OCP.gp import gp_Trsf, gp_Vec  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402

from ratess.api import resolve_tolerance  # noqa: E402
from ratess.meshing import tessellate  # noqa: E402
from ratess.occ.brepmesh import read_step_plain  # noqa: E402
from ratess.occ.read import from_object  # noqa: E402
from ratess.occ.topology import extract  # noqa: E402


def _count(shape, tol):
    ext = extract(from_object(shape))
    res = tessellate(ext.model, tol)
    assert not res.problems and res.certified and res.bound <= tol * (1 + 1e-12)
    return ext, res


def _moved(shape, k: float, size: float, baked: bool):
    t = gp_Trsf()
    t.SetTranslation(gp_Vec(k * size, -0.5 * k * size, 0.25 * k * size))
    return BRepBuilderAPI_Transform(shape, t, True).Shape() if baked else shape.Moved(TopLoc_Location(t))


# (model, factor, baked, largest relative change of the triangle count); bracket baked at
# 1e6 is left out: OCC's NurbsConvert re-approximates its pcurves there so that they run
# 2 % outside the surfaces' ranges, the patches get extended and the tori need +50 %
# (docs/benchmarks.md, session 5) -- a conversion effect, not the bounds'
CASES = [
    ("bracket.step", 1e3, False, 0.02), ("bracket.step", 1e6, False, 0.02), ("bracket.step", 1e3, True, 0.10),
    ("sphere.step", 1e3, True, 0.10), ("sphere.step", 1e6, True, 0.10), ("sphere.step", 1e6, False, 0.02),
    ("torus.step", 1e3, True, 0.10), ("torus.step", 1e6, True, 0.10),
]


@pytest.mark.parametrize("name,k,baked,rel", CASES)
def test_far_from_origin_keeps_the_triangle_count(samples_dir, name, k, baked, rel):
    shape = read_step_plain(str(samples_dir / name))
    ext0 = extract(from_object(shape))
    tol = resolve_tolerance(ext0.model, None, 1e-2)
    n0 = len(tessellate(ext0.model, tol).combined()[1])
    size = tol / 1e-2  # the diagonal: the same absolute tolerance for the moved model
    _, res = _count(_moved(shape, k, size, baked), tol)
    n = len(res.combined()[1])
    assert abs(n - n0) <= rel * n0, (n0, n)


def test_far_torus_within_tol_by_measurement(samples_dir):
    """At 1e6 times its size (coordinates ~1e8), the moved torus is within tol by OCC's
    exact distances, both directions."""
    from ratess.verify import measure

    shape = read_step_plain(str(samples_dir / "torus.step"))
    tol = resolve_tolerance(extract(from_object(shape)).model, None, 1e-2)
    ext, res = _count(_moved(shape, 1e6, tol / 1e-2, True), tol)
    V, T, N, TF = res.combined()
    dev = measure(ext.original_faces, V, T, tol=tol).to_dict()
    assert dev["mesh_to_brep_max"] <= tol and dev["brep_to_mesh_max"] <= tol
