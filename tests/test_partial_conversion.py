"""Prototypes NurbsConverted in part (ratess.occ.topology._faces_to_convert).

A B-spline face whose curves are B-splines or lines is kept as read: its neighbours'
conversion leaves its geometry alone, and NurbsConvert would only re-project its
pcurves.  The reference is the whole prototype converted (``_faces_to_convert``
patched to convert every face); the independent oracle is OCC's distance to the
original faces (ratess.verify)."""
from __future__ import annotations

import pytest

MIXED = ["samples/freeform.step", "corpus/asitus/as1-oc-214.stp", "corpus/occt/bug27693_cornetta-step.stp"]


def _path(name, samples_dir, corpus_dir):
    head, rest = name.split("/", 1)
    return (samples_dir if head == "samples" else corpus_dir) / rest


def _structure(model):
    """Everything of the topology the tessellator relies on, in the model's numbering."""
    return (
        [(f.surface_type, f.reversed, [[(u.edge, u.reversed) for u in lp.uses] for lp in f.loops]) for f in model.faces],
        [(e.vertices, e.degenerate, e.curve is None) for e in model.edges],
        len(model.vertices),
        [(b.faces, b.prototype) for b in model.bodies],
    )


def _kept(doc, model) -> set[int]:
    """The model indices of the faces kept as read (not converted)."""
    from ratess.occ import topology as T

    kept = set()
    for part, body in zip(doc.parts, model.bodies):
        pick = T._faces_to_convert(part.shape)
        if pick is not None and not T._already_spline(part.shape):
            n = len(T._explore(part.shape, T.TopAbs_FACE))
            assert len(body.faces) == n
            kept |= {body.faces[j] for j in set(range(n)) - set(pick)}
    return kept


@pytest.mark.parametrize("name", MIXED)
def test_partial_conversion_keeps_the_topology(name, samples_dir, corpus_dir, monkeypatch):
    """Converting only the faces that need it gives the same faces, loops, edges and
    vertices, numbered alike, as converting the whole prototype; the kept faces read
    their own pcurves (lines stay degree 1) and their edges are their converted
    neighbours' (one index: the edge is sampled once for both)."""
    from ratess.occ import topology as T
    from ratess.occ.read import load

    doc = load(str(_path(name, samples_dir, corpus_dir)))
    part = T.extract(doc, workers=1).model
    kept_faces = _kept(doc, part)
    assert kept_faces  # the case under test: some faces are kept
    with monkeypatch.context() as m:
        m.setattr(T, "_faces_to_convert", lambda proto: None)
        whole = T.extract(doc, workers=1).model
    assert _structure(part) == _structure(whole)
    assert not part.problems
    # an edge between a kept face and a converted one: one edge, both faces use it
    users: dict[int, set] = {}
    for f in part.faces:
        for lp in f.loops:
            for u in lp.uses:
                users.setdefault(u.edge, set()).add(f.index)
    shared = [e for e, fs in users.items() if fs & kept_faces and fs - kept_faces]
    if name.startswith("samples/freeform"):
        assert shared  # the B-spline skin meets its extruded neighbours
        degrees = {u.pcurve.pieces[0].net.shape[0] - 1 for i in kept_faces for lp in part.faces[i].loops
                   for u in lp.uses}
        assert degrees == {1}  # the file's own straight pcurves, not re-projected ones


@pytest.mark.slow
@pytest.mark.parametrize("name", MIXED)
def test_partial_conversion_meshes_within_tol(name, samples_dir, corpus_dir):
    """The meshes of partly converted prototypes are certified, watertight where the
    model is closed, and within tol of the original faces by OCC's distances, both ways."""
    import trimesh

    from ratess.api import resolve_tolerance
    from ratess.export import collapse_float32_collisions
    from ratess.meshing import tessellate
    from ratess.occ.distance import FaceSet
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure

    ext = extract(load(str(_path(name, samples_dir, corpus_dir))), workers=1)
    fs = FaceSet(ext.original_faces)
    for rel in (1e-2, 1e-3):
        tol = resolve_tolerance(ext.model, None, rel)
        res = tessellate(ext.model, tol)
        assert not res.problems and res.certified
        assert res.bound <= tol
        V, T, _, _ = res.combined()
        V, T, _ = collapse_float32_collisions(V, T, groups=res.vertex_body())
        d = measure(fs, V, T, tol=tol)
        assert d.mesh_to_brep_max <= tol, (rel, d.mesh_to_brep_max / tol)
        assert d.brep_to_mesh_max <= tol, (rel, d.brep_to_mesh_max / tol)
        assert trimesh.Trimesh(V, T, process=False).is_watertight
