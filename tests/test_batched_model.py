"""The model-wide batches of the mesher (all faces planned at once, the knot crossings of
all edge uses at once, the flat-face test over all faces) must give every face exactly
what it gets alone, bit for bit; and the unchecked evaluation shortcuts must equal the
checked functions they stand in for."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.api import resolve_tolerance
from ratess.bezier import _eval_pairs, _hodograph, _second_nets, _surface_derivs_h, _surface_first_derivs, surface_derivs
from ratess.edges import knot_crossings, knot_crossings_many
from ratess.meshing import (
    DEFAULT_SHARES,
    _are_flat,
    _extend_patches,
    _extend_patches_many,
    _is_flat,
    _plan_face,
    _plan_faces,
    _plan_faces_all,
    _plan_revolution,
    _subdivide_patches,
    _subdivide_patches_many,
)

SAMPLES = Path(__file__).resolve().parent.parent / "samples"


@pytest.fixture(scope="module", params=["bracket.step", "freeform.step", "vase.step"])
def model(request):
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    return extract(load(str(SAMPLES / request.param))).model


def _same_plan(a, b):
    assert a.ok == b.ok
    assert len(a.patches) == len(b.patches)
    for p, q in zip(a.patches, b.patches):
        assert np.array_equal(p.net, q.net) and p.u_range == q.u_range and p.v_range == q.v_range
    for name in ("u_knots", "v_knots", "cell_patch", "cell_has", "du_face", "dv_face",
                 "D_int", "s_int", "D_bnd", "s_bnd", "grad"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.eps_sliver == b.eps_sliver
    assert a.report.steps == b.report.steps and a.report.methods == b.report.methods
    assert a.report.problems == b.report.problems


@pytest.mark.parametrize("tol_rel", [1e-2, 1e-3])
def test_plan_faces_equals_each_face_alone(model, tol_rel):
    tol = resolve_tolerance(model, None, tol_rel)
    shares = dict(DEFAULT_SHARES)
    batch = _plan_faces(list(model.faces), tol, "best", shares)
    assert len(batch) == len(model.faces)
    for face, plan in zip(model.faces, batch):
        _same_plan(plan, _plan_face(face, tol, "best", shares))
    # flat-face test: all at once == one by one
    ok = [p for p in batch if p.ok]
    eps = [0.05 * p.report.eps_interior for p in ok]
    assert _are_flat(ok, eps) == [_is_flat(p, e) for p, e in zip(ok, eps)]


def _check_extend_many(faces) -> int:
    many = _extend_patches_many(faces)
    n_extended = 0
    for face, (got, msg) in zip(faces, many):
        want, want_msg = _extend_patches(face)
        assert msg == want_msg
        assert (got is None) == (want is None)
        for p, q in zip(got or [], want or []):
            assert p.net.tobytes() == q.net.tobytes() and p.u_range == q.u_range and p.v_range == q.v_range
        assert len(got or []) == len(want or [])
        n_extended += sum(all(p is not q for q in face.patches) for p in got or [])
    return n_extended


def test_extend_patches_many_equals_each_face_alone(model, corpus_dir):
    """All faces' patch extensions at once (the pcurve hulls by net shape, the
    restrictions by net shape) give each face what _extend_patches gives it alone: on
    the samples, and on OCC22459-TEST2, where 50 patches get extended."""
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    _check_extend_many(list(model.faces))
    corpus = extract(load(str(corpus_dir / "occt" / "OCC22459-TEST2.stp"))).model
    assert _check_extend_many(list(corpus.faces)) >= 10


def test_extend_patches_many_in_blocks_of_pieces(model, corpus_dir, monkeypatch):
    """The pcurve hull samples taken in blocks of 1, 7 and 256 pieces (a block's
    temporaries stay small; session 19) give each face what _extend_patches gives it."""
    from ratess import meshing
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    corpus = extract(load(str(corpus_dir / "occt" / "OCC22459-TEST2.stp"))).model
    for block in (1, 7, 256):
        monkeypatch.setattr(meshing, "_HULL_BLOCK", block)
        _check_extend_many(list(model.faces))
        assert _check_extend_many(list(corpus.faces)) >= 10


def test_extend_patches_many_reports_what_each_face_reports():
    """A pcurve far outside its surface's range: the batch gives that face the message
    _extend_patches gives, and the other faces their patches."""
    from dataclasses import replace

    from ratess.brep import BezierCurvePiece, PiecewiseCurve
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    faces = list(extract(load(str(SAMPLES / "bracket.step"))).model.faces)
    f = next(f for f in faces if f.loops and f.patches)
    use = f.loops[0].uses[0]
    (u0, u1), (v0, v1) = f.patches[0].u_range, f.patches[0].v_range
    far = np.array([[u0 - 5.0 * (u1 - u0), v0, 1.0], [u1, v1, 1.0]])
    pc = PiecewiseCurve([BezierCurvePiece(net=far, t0=0.0, t1=1.0)])
    loop = replace(f.loops[0], uses=[replace(use, pcurve=pc)] + list(f.loops[0].uses[1:]))
    bad = replace(f, loops=[loop] + list(f.loops[1:]))
    many = _extend_patches_many([faces[1], bad, faces[2]])
    assert many[1] == _extend_patches(bad) and many[1][0] is None and "leave the surface" in many[1][1]
    for got, face in zip((many[0], many[2]), (faces[1], faces[2])):
        want = _extend_patches(face)
        assert got[1] == want[1] and [p.net.tobytes() for p in got[0]] == [p.net.tobytes() for p in want[0]]


@pytest.mark.parametrize("tol_rel", [1e-2, 1e-3])
def test_only_cut_plans_the_cut_faces_as_the_full_call_does(model, tol_rel):
    """_plan_faces with only_cut gives the faces the subdivision cuts the plans the full
    call gives them, and None to the others (whose subdivided plan the seeded planner
    would drop)."""
    tol = resolve_tolerance(model, None, tol_rel)
    shares = dict(DEFAULT_SHARES)
    faces = list(model.faces)
    own = _plan_faces(faces, tol, "best", shares, subdivide=False)
    full = _plan_faces(faces, tol, "best", shares, subdivide=True)
    some = _plan_faces(faces, tol, "best", shares, subdivide=True, only_cut=True)
    for a, b, c in zip(own, full, some):
        if a.ok and b.ok and len(b.patches) > len(a.patches):
            _same_plan(c, b)
        elif a.ok:
            assert c is None
        else:
            assert c is not None and not c.ok and c.report.problems == b.report.problems


def test_revolution_planning_of_all_faces_equals_each_face_alone(model):
    """The exact-derivative planning of all faces in one batch gives each face what
    _plan_revolution gives it alone: the same certificates and the same seed steps."""
    tol = resolve_tolerance(model, None, 1e-3)
    shares = dict(DEFAULT_SHARES)
    batch = _plan_faces_all(model, list(model.faces), tol, "best", shares)
    shares_off = dict(shares, revolution=False)
    alone = _plan_faces_all(model, list(model.faces), tol, "best", shares_off)
    n_full = 0
    for a, b in zip(batch, alone):
        if b.ok:
            _plan_revolution(b, float(shares["grid"]) * b.report.eps_interior, float(shares.get("lattice", 1.0)))
        assert a.revolution == b.revolution
        assert np.array_equal(a.du_face, b.du_face) and np.array_equal(a.dv_face, b.dv_face)
        assert (a.seed is None) == (b.seed is None)
        n_full += bool(a.revolution) and len(a.revolution) == len(a.patches)
    if model.faces[0].surface_type is not None and any(f.analytic for f in model.faces):
        assert n_full > 0


def test_subdivide_many_equals_each_face_alone(model):
    tol = resolve_tolerance(model, None, 1e-3)
    faces = [f for f in model.faces if f.patches and f.loops]
    patches = [_extend_patches(f)[0] for f in faces]
    eps = [0.85 * (tol - f.conversion_error) * (1 + 0.1 * (i % 3)) for i, f in enumerate(faces)]  # differing eps
    many = _subdivide_patches_many(patches, eps, "best")
    for ps, e, got in zip(patches, eps, many):
        alone = _subdivide_patches(ps, e, "best")
        assert len(alone) == len(got)
        for p, q in zip(alone, got):
            assert np.array_equal(p.net, q.net) and p.u_range == q.u_range and p.v_range == q.v_range


def test_knot_crossings_many_equals_each_use_alone(model):
    tol = resolve_tolerance(model, None, 1e-3)
    plans = [p for p in _plan_faces(list(model.faces), tol, "best", dict(DEFAULT_SHARES)) if p.ok]
    queries = [(use.pcurve, p.u_knots[1:-1], p.v_knots[1:-1]) for p in plans for lp in p.face.loops for use in lp.uses]
    # knot lines that the pcurves certainly cross, besides the faces' own
    queries += [(pc, np.linspace(u.min(), u.max(), 7)[1:-1], np.linspace(v.min(), v.max(), 5)[1:-1])
                for pc, u, v in ((q[0], *np.concatenate([pp.net[:, :2] / pp.net[:, 2:] for pp in q[0].pieces]).T)
                                 for q in queries[:20])]
    many = knot_crossings_many(queries)
    assert len(many) == len(queries)
    found = 0
    for (pc, u, v), got in zip(queries, many):
        alone = knot_crossings(pc, u, v)
        assert np.array_equal(np.sort(alone), np.sort(got))
        found += len(got)
    assert found > 0


def _net(seed, n, m):
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(n + 1, m + 1, 4))
    S[..., -1] = rng.uniform(0.2, 3.0, size=(n + 1, m + 1))
    S[..., :3] *= S[..., -1:]
    return S


@given(st.integers(0, 10**6), st.integers(0, 4), st.integers(0, 4), st.integers(1, 40))
def test_surface_first_derivs_equal_surface_derivs(seed, n, m, N):
    S = _net(seed, n, m)
    rng = np.random.default_rng(seed + 1)
    u, v = rng.uniform(-0.1, 1.1, size=(2, N))
    d = surface_derivs(S, u, v)
    s, su, sv = _surface_first_derivs(S, u, v)
    assert np.array_equal(s, d[0]) and np.array_equal(su, d[1]) and np.array_equal(sv, d[2])
    # the shared Bernstein matrices change nothing in the homogeneous derivatives
    Hu, Hv = _hodograph(S, 1, axis=0), _hodograph(S, 1, axis=1)
    ref = np.stack([_eval_pairs(H, u, v) for H in (S, Hu, Hv, *_second_nets(S))])
    assert np.array_equal(_surface_derivs_h(S, u, v), ref)


@given(st.integers(0, 10**6), st.integers(1, 6), st.sampled_from([0.0, 0.05, 0.3, 1.0]))
def test_grid_points_many_equals_grid_points(seed, G, gap):
    from ratess import domain as D

    rng = np.random.default_rng(seed)
    # a wobbly closed loop around the unit disc and a hole
    th = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    r = 1.0 + 0.2 * np.sin(3 * th + rng.uniform(0, 6))
    outer = np.c_[r * np.cos(th), r * np.sin(th)]
    hole = 0.3 * np.c_[np.cos(-th[::6]), np.sin(-th[::6])] + rng.uniform(-0.1, 0.1, 2)
    pts = np.vstack([outer, hole])
    n0, n1 = len(outer), len(hole)
    segs = np.vstack([np.c_[np.arange(n0), (np.arange(n0) + 1) % n0],
                      n0 + np.c_[np.arange(n1), (np.arange(n1) + 1) % n1]])
    grids = []
    for _ in range(G):  # sub-rectangles with their own lines and metric, as patches have
        u0, v0 = rng.uniform(-1.3, 0.8, 2)
        lu, lv = rng.uniform(0.1, 1.0, 2)
        grids.append((np.linspace(u0, u0 + lu, rng.integers(2, 15)), np.linspace(v0, v0 + lv, rng.integers(2, 15)),
                      tuple(rng.uniform(1.0, 40.0, 2))))
    many = D.grid_points_many(grids, pts, segs, gap)
    assert len(many) == G
    for (ul, vl, sc), got in zip(grids, many):
        assert np.array_equal(got, D.grid_points(ul, vl, pts, segs, gap, scale=sc))


def _plan_ruled_patch_by_patch(plan, eps_grid, max_cells=4096):
    """The ruled seed-step search one patch at a time (the form _plan_ruled_many batches)."""
    import math

    from ratess.bezier import _surface_restrict_many
    from ratess.meshing import _ruled_ratio_local
    from ratess.steps.extrusion import ruled_axis

    found = {}
    for i, p in enumerate(plan.patches):
        r = ruled_axis(p.net)
        if r is None or 2.0 * r[1] >= eps_grid:
            continue
        axis, zeta = r
        n = 1
        while n <= max_cells:
            k = np.arange(n, dtype=np.float64)
            lo, hi, z0, z1 = k / n, (k + 1) / n, np.zeros(n), np.ones(n)
            nets = _surface_restrict_many(p.net, lo, hi, z0, z1) if axis == 1 else \
                _surface_restrict_many(p.net, z0, z1, lo, hi)
            if float(_ruled_ratio_local(nets, axis, np.full(n, eps_grid), zeta).max()) <= 1.0:
                break
            n = max(n + 1, int(math.ceil(n * 1.25)))
        if n > max_cells:
            continue
        found[i] = (axis, zeta)
        lu, lv = p.u_range[1] - p.u_range[0], p.v_range[1] - p.v_range[0]
        if axis == 1:
            plan.du_face[i], plan.dv_face[i] = max(plan.du_face[i], lu / n), lv
        else:
            plan.dv_face[i], plan.du_face[i] = max(plan.dv_face[i], lv / n), lu
    plan.ruled = found


@pytest.mark.parametrize("tol_rel", [1e-2, 1e-3])
def test_ruled_search_of_all_faces_equals_patch_by_patch(model, tol_rel):
    from ratess.meshing import _plan_ruled_many

    tol = resolve_tolerance(model, None, tol_rel)
    shares = dict(DEFAULT_SHARES)
    batch = [p for p in _plan_faces(list(model.faces), tol, "best", shares) if p.ok]
    alone = [p for p in _plan_faces(list(model.faces), tol, "best", shares) if p.ok]
    eps = [shares["grid"] * p.report.eps_interior for p in batch]
    _plan_ruled_many(batch, eps, max_cells=64)  # small cap: some patches run out of cells
    for p, e in zip(alone, eps):
        _plan_ruled_patch_by_patch(p, e, max_cells=64)
    assert any(p.ruled for p in alone)
    for a, b in zip(batch, alone):
        assert a.ruled == b.ruled and list(a.ruled) == list(b.ruled)
        assert np.array_equal(a.du_face, b.du_face) and np.array_equal(a.dv_face, b.dv_face)


@given(seed=st.integers(0, 10_000), n=st.integers(1, 9), P=st.integers(1, 40))
def test_stacked_hull_samples_equal_each_net_alone(seed, n, P):
    """_extend_patches multiplies the hull-sample basis with all pcurve nets of a shape in
    one stacked product: each equals the product with that net alone, bit for bit."""
    from ratess.meshing import _hull_samples_basis

    rng = np.random.default_rng(seed)
    nets = np.concatenate([rng.normal(size=(P, n + 1, 2)) * rng.uniform(0.01, 100.0),
                           rng.uniform(0.2, 3.0, size=(P, n + 1, 1))], axis=2)
    B = _hull_samples_basis(n)
    stacked = np.matmul(B, nets)
    for i in range(P):
        assert np.array_equal(stacked[i], B @ nets[i])



@pytest.mark.occ
def test_shortcuts_of_session_13_equal_the_general_code(model):
    """Session 13's shortcuts give what the general code gives on every use of every face
    (bracket, freeform, vase): a pcurve's end points read off its nets are its
    evaluations at the ends of its range, bit for bit; a one-piece straight pcurve's
    bulge summary (0, 0, 0) is what chord_bulge and the chord distances give (to
    rounding: its break points are the chord's ends)."""
    from ratess.edges import chord_bulge, evaluate
    from ratess.meshing import _Tessellator, _use_bulge

    tol = resolve_tolerance(model, None, 1e-2)
    tess = _Tessellator(model, tol, "best", dict(DEFAULT_SHARES))
    n_ends = n_lines = 0
    for plan in tess.plans:
        for li, loop in enumerate(plan.face.loops):
            for ui, use in enumerate(loop.uses):
                pcs = use.pcurve.pieces
                got = evaluate(use.pcurve, np.array([pcs[0].t0, pcs[-1].t1]))
                want = np.stack([pcs[0].net[0, :-1] / pcs[0].net[0, -1], pcs[-1].net[-1, :-1] / pcs[-1].net[-1, -1]])
                assert got.tobytes() == want.tobytes()
                n_ends += 1
                if len(pcs) == 1 and pcs[0].net.shape[0] == 2:
                    assert _use_bulge(plan, li, ui) == (0.0, 0.0, 0.0)
                    h, _ = chord_bulge(use.pcurve, use.pcurve.breaks)
                    assert float(h.max()) == 0.0
                    n_lines += 1
    assert n_ends > 10


@st.composite
def _crossing_queries(draw):
    """Queries ``(pcurve, u_lines, v_lines)``: pcurves of 1-4 pieces of mixed degrees
    (rational, weights 0.5-2) in the unit square, 0-4 lines per axis (some empty)."""
    from ratess.brep import BezierCurvePiece, PiecewiseCurve

    out = []
    for _ in range(draw(st.integers(1, 6))):
        n_p = draw(st.integers(1, 4))
        t = np.cumsum([0.0] + [draw(st.floats(0.1, 2.0)) for _ in range(n_p)])
        pieces = []
        for k in range(n_p):
            deg = draw(st.sampled_from([1, 2, 3, 5]))
            seed = draw(st.integers(0, 2**31 - 1))
            rng = np.random.default_rng(seed)
            w = rng.uniform(0.5, 2.0, size=deg + 1)
            uv = rng.uniform(0.0, 1.0, size=(deg + 1, 2))
            pieces.append(BezierCurvePiece(float(t[k]), float(t[k + 1]), np.column_stack([uv * w[:, None], w])))
        lines = [np.sort(np.array(draw(st.lists(st.floats(0.0, 1.0), max_size=4)))) for _ in range(2)]
        out.append((PiecewiseCurve(pieces, [0] * (n_p - 1)), lines[0], lines[1]))
    return out


@given(_crossing_queries())
def test_knot_crossings_many_equals_its_piece_loop(queries):
    """The array form of ``knot_crossings_many`` gives its reference loop's arrays bit for
    bit, in the same order, whatever the degrees, pieces and lines."""
    from ratess.edges import _knot_crossings_many_reference

    got = knot_crossings_many(queries)
    ref = _knot_crossings_many_reference(queries)
    assert len(got) == len(ref) == len(queries)
    for a, b in zip(got, ref):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def test_plans_sent_between_processes_come_back_whole(model):
    """A team sends plans without what every process has (_strip_plan: the face, its
    own patches as positions, the caches); unpickled and put back (_unstrip_plan) they
    are the plans planned in place: the face's own patch objects, the same nets, steps,
    seeds and certificates."""
    import pickle

    from ratess.meshing import _patch_stacks, _plan_layers, _strip_plan, _unstrip_plan

    tol = resolve_tolerance(model, None, 1e-3)
    shares = dict(DEFAULT_SHARES)
    plans = _plan_faces_all(model, list(model.faces), tol, "best", shares)
    ref = _plan_faces_all(model, list(model.faces), tol, "best", shares)
    n_own = n_seeds = 0
    for pl in plans:
        _patch_stacks(pl)  # (a cache of net copies: not sent)
        _strip_plan(pl)
        assert pl.face is None and "_stacks" not in pl.__dict__
    back = pickle.loads(pickle.dumps(plans, protocol=pickle.HIGHEST_PROTOCOL))
    for pl, want, face in zip(back, ref, model.faces):
        _unstrip_plan(pl, face)
        assert pl.face is face
        layers, want_layers = _plan_layers(pl), _plan_layers(want)
        assert len(layers) == len(want_layers)
        n_seeds += len(layers) - 1
        for a, b in zip(layers, want_layers):
            assert a.face is face
            for p, q in zip(a.patches, b.patches):
                if any(q is x for x in face.patches):
                    assert p is q
                    n_own += 1
                assert p.net.tobytes() == q.net.tobytes() and (p.u_range, p.v_range) == (q.u_range, q.v_range)
            assert len(a.patches) == len(b.patches)
            for name in ("du_face", "dv_face", "D_int", "D_bnd", "s_int", "s_bnd", "grad", "u_knots", "v_knots"):
                assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
            assert a.revolution == b.revolution and a.ruled == b.ruled and a.eps_sliver == b.eps_sliver
    assert n_own > 0


def test_results_are_unpickled_with_the_collector_paused():
    """ratess.parallel._loads: the collector is off while it unpickles and back in its
    state afterwards (on or off), also when the data is bad."""
    import gc
    import pickle

    from ratess import parallel

    seen = _PROBE_SEEN

    class Probe:
        def __reduce__(self):
            return (_probe_state, ())

    data = pickle.dumps([Probe()])
    was = gc.isenabled()
    try:
        for state in (True, False):
            (gc.enable if state else gc.disable)()
            parallel._loads(data)
            assert seen[-1] is False and gc.isenabled() is state
            with pytest.raises(Exception):
                parallel._loads(b"not a pickle")
            assert gc.isenabled() is state
    finally:
        (gc.enable if was else gc.disable)()


_PROBE_SEEN: list = []  # (the collector's state, as the unpickled probes saw it)


def _probe_state():
    import gc

    _PROBE_SEEN.append(gc.isenabled())
