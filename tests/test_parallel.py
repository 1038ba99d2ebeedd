"""ratess.parallel.fork_map, and meshes computed in worker processes: the same mesh,
bit for bit, as in one process (docs/benchmarks.md, "Lever 5 (time), session 6")."""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.brep import PiecewiseCurve
from ratess.errors import ConversionError, InvalidInputError
from ratess.parallel import available_workers, fork_map, reap_children, resolve_workers

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork_map forks on Linux only")


_ITEMS = list(range(57))
_WEIGHTS = [(i * 37) % 11 + 1 for i in _ITEMS]  # uneven, so that the order of handing out matters


def _square(x):
    return x * x


def _fails_every_seventh(i):
    if i % 7 == 3:
        raise ConversionError(f"item {i}")
    return i


def _check_every_seventh(out):
    """``out`` is the map of :func:`_fails_every_seventh` over ``range(len(out))``."""
    for i, (raised, val) in enumerate(out):
        if i % 7 == 3:
            assert raised and isinstance(val, ConversionError) and str(val) == f"item {i}"
        else:
            assert (raised, val) == (0, i)


def _dies_in_a_child(parent: int):
    """An item function that kills any process but ``parent`` (status 3)."""
    def fn(i):
        if os.getpid() != parent:
            os._exit(3)
        time.sleep(0.005)
        return i
    return fn


@linux
@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_in_item_order(workers):
    out = fork_map(_square, _ITEMS, workers, weights=_WEIGHTS, min_items=2)
    assert out == [(0, i * i) for i in _ITEMS]


@linux
def test_work_is_shared_between_processes():
    def fn(_):
        time.sleep(0.005)  # long enough for the child to start before the parent is done
        return os.getpid()

    pids = fork_map(fn, list(range(40)), 2, min_items=2)
    seen = {p for _, p in pids}
    assert os.getpid() in seen and len(seen) == 2


def test_few_items_run_in_this_process():
    pids = fork_map(lambda _: os.getpid(), list(range(5)), 2, min_items=8)
    assert {p for _, p in pids} == {os.getpid()}


@linux
@pytest.mark.parametrize("workers", [1, 2])
def test_exceptions_come_back_per_item(workers):
    _check_every_seventh(fork_map(_fails_every_seventh, list(range(30)), workers, min_items=2))


@linux
def test_ticks_count_every_item():
    got = []
    fork_map(_square, list(range(100)), 2, min_items=2, tick=got.append)
    assert sum(got) == 100


@linux
def test_a_dead_worker_is_an_error_not_a_silent_loss():
    with pytest.raises(RuntimeError, match="without its results"):
        fork_map(_dies_in_a_child(os.getpid()), list(range(40)), 2, min_items=2)


def _blocking_waits(monkeypatch) -> list:
    """Record the pids that ``os.waitpid`` is asked to wait for, blocking."""
    real, waited = os.waitpid, []

    def waitpid(pid, options):
        if not options & os.WNOHANG:
            waited.append(pid)
        return real(pid, options)

    monkeypatch.setattr(os, "waitpid", waitpid)
    return waited


@linux
def test_finished_workers_are_not_waited_for(monkeypatch):
    """A child that sent complete results exits on its own; the map returns without
    waiting for its exit (several milliseconds: session 23), and the child is reaped
    later, without blocking at the next map, or by ``reap_children``."""
    from ratess import parallel as P

    waited = _blocking_waits(monkeypatch)

    def fn(_):
        time.sleep(0.005)
        return os.getpid()

    out = fork_map(fn, list(range(40)), 2, min_items=2)
    kids = {p for _, p in out} - {os.getpid()}
    assert len(kids) == 1 and waited == []
    assert kids <= set(P._unreaped)
    child = kids.pop()
    deadline = time.monotonic() + 10.0
    while child in P._unreaped and time.monotonic() < deadline:  # the next map reaps it
        time.sleep(0.02)
        fork_map(_square, list(range(4)), 2, min_items=2)
    assert child not in P._unreaped and waited == []
    assert _gone(child) and P._unreaped == []


@linux
def test_team_farewells_are_read_and_the_exits_not_waited_for(monkeypatch):
    """A team's child that leaves says farewell: ``join`` reads it and returns without
    waiting for the child's exit; a child without a farewell is waited for and raises
    (``test_team_exceptions_ticks_and_a_dead_worker``)."""
    from ratess import parallel as P

    waited = _blocking_waits(monkeypatch)
    pids = _in_team(2, lambda team: {p for _, p in team.map(lambda _: (time.sleep(0.005), os.getpid())[1],
                                                          list(range(40)), min_items=2)})
    kids = pids - {os.getpid()}
    assert len(kids) == 1 and waited == [] and kids <= set(P._unreaped)
    assert _gone(kids.pop())


def test_bad_arguments():
    with pytest.raises(InvalidInputError, match="weights"):
        fork_map(_square, [1, 2, 3], 2, weights=[1.0])
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(InvalidInputError, match="workers"):
            resolve_workers(bad)
    assert resolve_workers(1) == 1
    assert resolve_workers(None) in (1, available_workers())


def _meshes(path, tol_rel, workers):
    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    model = extract(load(str(path))).model
    tol = resolve_tolerance(model, None, tol_rel)
    return [tessellate(model, tol, workers=w) for w in workers]


def _same(a, b):
    for x, y in zip(a.combined(), b.combined()):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):  # wall-clock figures are the only thing allowed to differ
        d.pop("seconds", None)
        for f in d.get("faces", []):
            f.pop("seconds", None)
    assert da == db


@linux
def test_mesh_identical_with_workers(samples_dir, corpus_dir, monkeypatch):
    """A model above the parallel thresholds (as1-oc-214: 160 faces, 354 edges), and the
    bracket (23 faces) with the thresholds lowered so that it goes to the workers too."""
    one, two = _meshes(corpus_dir / "asitus" / "as1-oc-214.stp", 1e-2, (1, 2))
    _same(one, two)
    import ratess.meshing as M

    monkeypatch.setattr(M, "_PARALLEL_MIN_FACES", 2)
    monkeypatch.setattr(M, "_PARALLEL_MIN_EDGES", 2)
    one, two = _meshes(samples_dir / "bracket.step", 1e-3, (1, 2))
    _same(one, two)


@linux
@pytest.mark.slow
def test_mesh_identical_through_fallbacks_and_repairs(corpus_dir, monkeypatch):
    """With the thresholds lowered so that small models go to the workers: bug25013 at
    1e-3 (a face whose triangulation raises in a worker and falls back to its own seeds
    in the parent, boundaries that cross and get repaired, i.e. faces meshed in the
    parent on later rounds) and OCC22459 (faces raising on the first rounds)."""
    import ratess.meshing as M

    monkeypatch.setattr(M, "_PARALLEL_MIN_FACES", 2)
    monkeypatch.setattr(M, "_PARALLEL_MIN_EDGES", 2)
    for name in ("bug25013_25013faces.stp", "OCC22459-TEST2.stp"):
        one, two = _meshes(corpus_dir / "occt" / name, 1e-3, (1, 2))
        _same(one, two)


@linux
def test_stale_result_is_recomputed(samples_dir):
    """A face meshed ahead whose edge samples changed since (another face's fallback
    re-sampled a shared edge in the same round) is meshed again, not taken."""
    from ratess.api import resolve_tolerance
    from ratess.meshing import DEFAULT_SHARES, _Tessellator
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    model = extract(load(str(samples_dir / "bracket.step"))).model
    tess = _Tessellator(model, resolve_tolerance(model, None, 1e-2), "best", dict(DEFAULT_SHARES), 2)
    tess.sample_edges()
    plan = next(p for p in tess.plans if p.ok)
    for p in tess.plans:
        if p.ok:
            tess.set_boundary_eps(p)
    edges = {u.edge: tess.edge_t[u.edge] for loop in plan.face.loops for u in loop.uses}
    sentinel = (0, ("stale", None, None, None))
    fresh = {plan.face.index: (sentinel, dict(edges))}
    assert tess._meshed(plan, fresh)[0] == "stale"  # samples unchanged: the result ahead is taken
    e = next(iter(edges))
    tess.edge_t[e] = tess.edge_t[e].copy()  # same values, another array: a re-sampling happened
    ref = tess._meshed(plan, fresh)[0]
    assert ref is not None and ref != "stale" and len(ref.triangles) > 0


def test_options_workers_validated():
    from ratess.batch import Options

    assert Options(tol=1.0, workers=2).workers == 2
    for bad in (0, -3, 1.5, True):
        with pytest.raises(InvalidInputError, match="workers"):
            Options(tol=1.0, workers=bad)


@linux
def test_cli_single_file_jobs_give_the_same_bytes(tmp_path, corpus_dir, capsys):
    """`ratess mesh -j 1` (one process) and `-j 2` (the faces and edges in two) write the
    same file, report included (timings aside)."""
    import json

    from ratess_cli.main import main

    src = corpus_dir / "asitus" / "0081_model_mania_2004-Phase2_colored.stp"  # 82 faces: above the thresholds
    outs = []
    for j in ("1", "2"):
        out, rep = tmp_path / f"b{j}.stl", tmp_path / f"b{j}.json"
        assert main(["mesh", str(src), "-o", str(out), "--tol-rel", "1e-2", "-j", j, "--report", str(rep)]) == 0
        r = json.loads(rep.read_text())
        r.pop("seconds", None)
        for f in r.get("faces", []):
            f.pop("seconds", None)
        outs.append((out.read_bytes(), r))
    assert outs[0][0] == outs[1][0] and outs[0][1] == outs[1][1]


@linux
def test_a_failed_fork_runs_the_items_here(monkeypatch):
    """No more processes (a limit): the caller computes every item itself."""
    def no_fork():
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(os, "fork", no_fork)
    assert fork_map(_square, list(range(20)), 2, min_items=2) == [(0, i * i) for i in range(20)]


@linux
def test_conversion_in_pieces_gives_the_same_meshes(samples_dir, corpus_dir, monkeypatch):
    """Documents NurbsConverted in pieces (ratess.occ.topology._pieces: whole prototypes
    and, within a large one, compounds of its faces), each piece in its own call: on two
    processes (sent back in OCC's binary format) the same model as in one process, so the
    same meshes and reports.  The thresholds are lowered so that a single part (the
    bracket, 23 faces) is cut into pieces too."""
    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ import topology as T
    from ratess.occ.read import load

    monkeypatch.setattr(T, "_PARALLEL_MIN_FACES", 2)
    monkeypatch.setattr(T, "_PIECE_MIN_FACES", 4)
    monkeypatch.setattr(T, "NATIVE", False)  # these parts would be kept in their own parameters
    taken = []
    real = T._convert_pieces

    def spy(pieces, workers):
        taken.append((len(pieces), len({k for k, _, _ in pieces}), workers))
        return real(pieces, workers)

    monkeypatch.setattr(T, "_convert_pieces", spy)
    for path in (samples_dir / "bracket.step", samples_dir / "assembly.step", corpus_dir / "asitus" / "as1-oc-214.stp"):
        doc = load(str(path))
        one = T.extract(doc, workers=1).model
        two = T.extract(doc, workers=2).model
        assert not one.problems and not two.problems
        tol = resolve_tolerance(one, None, 1e-2)
        _same(tessellate(one, tol, workers=1), tessellate(two, tol, workers=1))
    # the bracket: one prototype in several pieces; every document on 1 then 2 processes
    assert taken[0][0] > 1 and taken[0][1] == 1
    assert [w for _, _, w in taken] == [1, 2] * 3


def test_pieces_share_their_edges(samples_dir, monkeypatch):
    """Cut into pieces, a part keeps its topology: the same faces, loops, edges and
    vertices, numbered alike, as converted in one call, and every edge between two
    pieces is one model edge used by both faces (sampled once: the mesh is watertight)."""
    import trimesh

    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ import topology as T
    from ratess.occ.read import load

    monkeypatch.setattr(T, "NATIVE", False)  # the bracket would be kept in its own parameters
    doc = load(str(samples_dir / "bracket.step"))
    whole = T.extract(doc, workers=1).model
    monkeypatch.setattr(T, "_PARALLEL_MIN_FACES", 2)
    monkeypatch.setattr(T, "_PIECE_MIN_FACES", 4)
    cut = T.extract(doc, workers=1).model

    def structure(m):
        return ([[[(u.edge, u.reversed) for u in lp.uses] for lp in f.loops] for f in m.faces],
                [e.vertices for e in m.edges], len(m.vertices))

    assert structure(cut) == structure(whole)
    res = tessellate(cut, resolve_tolerance(cut, None, 1e-2))
    V, T_, _, _ = res.combined()
    assert res.certified and trimesh.Trimesh(V, T_, process=False).is_watertight


# ----------------------------------------------------------------------------- teams


def _in_team(workers, body):
    """``body(team)`` run by every process of a new team; the parent's value.  A child
    whose ``body`` fails exits with status 1, which the parent's ``close`` raises."""
    from ratess.parallel import Team

    team = Team(workers)
    try:
        out = body(team)
    except BaseException:
        team.abort()  # (a child exits here)
        raise
    team.close()  # (a child exits here)
    return out


@linux
@pytest.mark.parametrize("workers", [1, 2, 3])
def test_team_results_in_item_order_in_every_process(workers):
    def body(team):
        assert team.size == workers
        for _ in range(3):  # several maps in a row
            out = team.map(_square, _ITEMS, weights=_WEIGHTS, min_items=2)
            assert out == [(0, i * i) for i in _ITEMS]  # (in a child too: else it exits 1)
        return True

    assert _in_team(workers, body)


@linux
def test_team_size_agreed_when_a_later_fork_fails(monkeypatch):
    """Three processes asked, the second fork fails: the parent and its one child both
    take the team for two (the planning cuts the faces by the size, so a child that
    counted three would plan other chunks than the parent)."""
    real, calls = os.fork, []

    def fork():
        calls.append(1)
        if len(calls) == 2:
            raise OSError("no more processes")
        return real()

    monkeypatch.setattr(os, "fork", fork)

    def body(team):
        out = team.map(lambda _: team.size, list(range(20)), min_items=2)
        return team.size, {v for _, v in out}, {s for s, _ in out}

    assert _in_team(3, body) == (2, {2}, {0})


@linux
def test_team_shares_the_work_and_every_process_sees_all_of_it():
    def fn(_):
        time.sleep(0.005)
        return os.getpid()

    def body(team):
        out = team.map(fn, list(range(40)), min_items=2)
        few = team.map(lambda _: os.getpid(), list(range(5)), min_items=8)
        return out, few, team.is_child

    parent = os.getpid()
    out, few, child = _in_team(2, body)
    assert not child
    seen = {p for _, p in out}
    assert parent in seen and len(seen) == 2
    assert {p for _, p in few} == {parent}  # below min_items: each process computes all


@linux
def test_team_exceptions_ticks_and_a_dead_worker():
    def body(team):
        got = []
        _check_every_seventh(team.map(_fails_every_seventh, list(range(30)), min_items=2, tick=got.append))
        assert sum(got) == (0 if team.is_child else 30)  # ticks in the parent only
        return True

    assert _in_team(2, body)
    dies = _dies_in_a_child(os.getpid())
    with pytest.raises(RuntimeError, match="without its results"):
        _in_team(2, lambda team: team.map(dies, list(range(40)), min_items=2))
    with pytest.raises(RuntimeError, match="failed"):  # a child whose own code fails
        _in_team(2, lambda team: (_ for _ in ()).throw(ValueError("x")) if team.is_child else None)


@linux
def test_team_meshes_identical_through_fallbacks_and_repairs(samples_dir, corpus_dir, monkeypatch, tmp_path):
    """The team (one fork per tessellation: session 14) with its thresholds lowered so
    that small models take it: the same meshes as one process, through the fallbacks and
    repairs of bug25013 and OCC22459; and the caller's progress callback is called by
    the parent alone."""
    import ratess
    import ratess.meshing as M

    monkeypatch.setattr(M, "_TEAM_MIN_FACES", 2)
    monkeypatch.setattr(M, "_CONVERSION_TEAM_MIN_FACES", 2)
    monkeypatch.setattr(M, "_TEAM_MIN_ITEMS", 2)
    for path, tr in ((samples_dir / "bracket.step", 1e-3), (corpus_dir / "occt" / "bug25013_25013faces.stp", 1e-3),
                     (corpus_dir / "occt" / "OCC22459-TEST2.stp", 1e-3)):
        one, two = _meshes(path, tr, (1, 2))
        _same(one, two)
    log = tmp_path / "pids"

    def progress(done, total):
        with open(log, "a") as fh:
            fh.write(f"{os.getpid()}\n")

    ratess.convert(samples_dir / "bracket.step", tol_rel=1e-2, workers=2, progress=progress)
    assert set(log.read_text().split()) == {str(os.getpid())}


def _model_arrays(model) -> list:
    """Every value of ``model``'s curves, pcurves, patches and reports, in order (exact
    doubles as bytes), to compare two extractions bit for bit."""
    out = []

    def curve(c):
        if c is None:
            out.append(None)
            return
        out.append((tuple(c.continuity), c.error, c.arc, len(c.pieces)))
        for p in c.pieces:
            out.append((float(p.t0), float(p.t1), p.net.shape, np.ascontiguousarray(p.net).tobytes()))

    for e in model.edges:
        curve(e.curve)
    for f in model.faces:
        out.append((f.surface_type, tuple(f.problems), f.conversion_error, f.uv_bounds, len(f.loops)))
        out.extend(p.net.tobytes() for p in f.patches)
        for loop in f.loops:
            for use in loop.uses:
                curve(use.pcurve)
    out.append(tuple(model.problems))
    return out


@linux
@pytest.mark.parametrize("path_kind", ["curves", "faces"])
def test_extraction_on_workers_gives_the_same_model(samples_dir, corpus_dir, monkeypatch, path_kind):
    """Extraction on two processes gives the model of one process bit for bit, on both
    parallel paths, their thresholds lowered so that small files take them: "curves",
    only the curve and pcurve conversions cut into chunks (``_convert_curve_jobs``);
    "faces", the faces in chunks, each converting its own pcurves, with the edges' 3D
    curves (``_extract_all``).  The children's results come back as arrays.  The same
    also when a chunk's batched curve check raises (its curves are converted one by one
    by the extraction, as a raising batch's are), and when a face's extraction raises
    (it is recorded as failed, in a child as here)."""
    from ratess.occ import topology as T
    from ratess.occ.read import load

    if path_kind == "curves":
        monkeypatch.setattr(T, "_PARALLEL_CURVE_WORK", 0)
        monkeypatch.setattr(T, "_PARALLEL_EXTRACT_FACES", 10**9)
    else:
        monkeypatch.setattr(T, "_PARALLEL_EXTRACT_FACES", 2)
    calls = []
    real_map = T.fork_map

    def spy_map(fn, items, workers, **kw):
        calls.append((items, workers))
        return real_map(fn, items, workers, **kw)

    monkeypatch.setattr(T, "fork_map", spy_map)
    paths = (samples_dir / "bracket.step", samples_dir / "assembly.step", corpus_dir / "asitus" / "as1-oc-214.stp")
    for path in paths:
        doc = load(str(path))
        one = T.extract(doc, workers=1).model
        calls.clear()
        two = T.extract(doc, workers=2).model
        # the chunks went to the workers, on the path asked for
        kinds = {it[0] for items, w in calls if w == 2 and len(items) > 2 for it in items}
        assert kinds == ({2, 3} if path_kind == "curves" else {"faces", "edges"})
        assert _model_arrays(one) == _model_arrays(two)
    doc = load(str(paths[2]))
    one = T.extract(doc, workers=1).model
    # a chunk whose check raises (in the child or here): its curves fall back, the same model
    real_check = T._check_curves

    def flaky(items, dim):
        if len(items) % 3 == 1:
            raise RuntimeError("a batch that fails")
        return real_check(items, dim)

    monkeypatch.setattr(T, "_check_curves", flaky)
    assert _model_arrays(T.extract(doc, workers=2).model) == _model_arrays(one)
    monkeypatch.setattr(T, "_check_curves", real_check)
    # faces whose extraction raises: failed faces, reported alike
    real_face = T._extract_face

    def fails(index, *args, **kw):
        if index % 7 == 3:
            raise ValueError(f"face {index} cannot be read")
        return real_face(index, *args, **kw)

    monkeypatch.setattr(T, "_extract_face", fails)
    one = T.extract(doc, workers=1).model
    two = T.extract(doc, workers=2).model
    failed = [f.index for f in two.faces if f.problems and "cannot be read" in f.problems[0]]
    assert failed and all(i % 7 == 3 for i in failed)
    assert _model_arrays(one) == _model_arrays(two)


def _team_spy(monkeypatch) -> list:
    """Record, per Team formed in this process, the pids of its children."""
    from ratess import parallel as P

    formed = []
    real_init = P.Team.__init__

    def init(self, workers):
        real_init(self, workers)
        if not self.is_child:
            formed.append([k[0] for k in self._kids])

    monkeypatch.setattr(P.Team, "__init__", init)
    return formed


def _gone(pid: int) -> bool:
    """True when ``pid`` has exited: the maps leave their finished children to exit on
    their own (session 23), so first wait for those (:func:`reap_children`)."""
    reap_children()
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@linux
@pytest.mark.parametrize("name", ["ANC101.stp", "as1-oc-214.stp"])
def test_conversion_extracts_and_tessellates_on_one_team(corpus_dir, monkeypatch, name):
    """With two workers, a conversion of 64 to 99 faces forks once (session 20): the
    processes that extract the faces (ANC101: 87) stay together as the tessellation's
    team, and no other fork happens.  From 100 faces on (as1-oc-214: 160) the extraction
    forks its own workers and the tessellation forms its team, as before.  The model and
    the meshes are those of one process, bit for bit, and the team's children are gone
    afterwards."""
    import ratess
    from ratess.occ import topology as T

    path = corpus_dir / "asitus" / name
    one = ratess.convert(path, tol_rel=1e-2, workers=1)
    formed = _team_spy(monkeypatch)
    forks = []
    real_map = T.fork_map

    def spy_map(fn, items, workers, **kw):
        forks.append(len(items))
        return real_map(fn, items, workers, **kw)

    monkeypatch.setattr(T, "fork_map", spy_map)
    two = ratess.convert(path, tol_rel=1e-2, workers=2)
    n_faces = len(one.model.faces)
    shared = n_faces < T._PARALLEL_EXTRACT_FACES
    assert shared == (name == "ANC101.stp")
    if shared:  # the conversion's team, and no other fork
        assert len(formed) == 1 and len(formed[0]) == 1 and forks == []
    else:  # the extraction's workers (as1-oc-214's 53 meshed faces: the tessellation's team too)
        assert forks and len(formed) == 1 and len(formed[0]) == 1
    assert _model_arrays(one.model) == _model_arrays(two.model)
    _same(one.result, two.result)
    assert all(_gone(pid) for pid in formed[0])


@linux
def test_extract_alone_never_forms_a_team(corpus_dir, monkeypatch):
    """``extract`` called by itself (not by ``convert``) returns in this process only: no
    team is formed, whatever the workers."""
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    formed = _team_spy(monkeypatch)
    extract(load(str(corpus_dir / "asitus" / "as1-oc-214.stp")), workers=2)
    assert formed == []


@linux
def test_conversion_team_ends_at_an_error(corpus_dir, monkeypatch):
    """An error once the conversion's team is formed ends it: a bad tolerance found after
    the extraction raises the clear error in the caller alone, and a face whose
    evaluation raises in the team's child raises in the caller; no child is left."""
    import ratess
    import ratess.meshing as M

    path = corpus_dir / "asitus" / "ANC101.stp"
    formed = _team_spy(monkeypatch)
    with pytest.raises(InvalidInputError, match="tol"):
        ratess.convert(path, tol_rel=-1.0, workers=2)
    assert len(formed) == 1 and all(_gone(pid) for pid in formed[0])
    parent = os.getpid()
    real = M._face_evaluations

    def flaky(tess, f, result):
        if os.getpid() != parent:
            raise ValueError("a face that cannot be evaluated in the child")
        return real(tess, f, result)

    monkeypatch.setattr(M, "_face_evaluations", flaky)
    with pytest.raises((ValueError, RuntimeError)):
        ratess.convert(path, tol_rel=1e-2, workers=2)
    assert len(formed) == 2 and all(_gone(pid) for pid in formed[1])


def test_faces_encoded_and_decoded_exactly(samples_dir, corpus_dir):
    """``_encode_faces`` / ``_decode_faces`` (a child's faces as a few arrays): every
    field the same, nets and knots exact, on faces with names and colours, analytic
    frames, native and NurbsConverted patches, holes and seams."""
    from dataclasses import fields

    from ratess.brep import Face
    from ratess.occ import topology as T
    from ratess.occ.read import load

    faces = []
    for path in (samples_dir / "bracket.step", corpus_dir / "asitus" / "bolt-colored-faces.stp"):
        faces += T.extract(load(str(path)), workers=1).model.faces
    assert any(f.color is not None for f in faces) and any(f.analytic is not None for f in faces)
    assert any(f.native for f in faces) and any(len(f.loops) > 1 for f in faces)
    faces.append(T._failed_face(len(faces), *_a_face_pair(samples_dir), ValueError("x")))
    got = T._decode_faces(T._encode_faces(faces))
    assert len(got) == len(faces)
    assert _model_arrays(_AsModel(faces)) == _model_arrays(_AsModel(got))
    for f, g in zip(faces, got):
        for fld in fields(Face):
            a, b = getattr(f, fld.name), getattr(g, fld.name)
            if fld.name in ("patches", "loops"):
                assert len(a) == len(b)
            elif fld.name == "analytic" and a is not None:
                assert a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1:], b[1:]))
            elif isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and np.array_equal(a, b)
            else:
                assert a == b, fld.name
        for p, q in zip(f.patches, g.patches):
            assert (p.u_range, p.v_range, p.span) == (q.u_range, q.v_range, q.span)
            assert p.net.dtype == q.net.dtype and np.array_equal(p.net, q.net)
        for lp, lq in zip(f.loops, g.loops):
            assert lp.outer == lq.outer and [(u.edge, u.reversed) for u in lp.uses] == [
                (u.edge, u.reversed) for u in lq.uses]
    assert T._decode_faces(T._encode_faces([])) == []


class _AsModel:
    """Faces as :func:`_model_arrays` reads a model."""

    def __init__(self, faces):
        self.faces, self.edges, self.problems = faces, [], []


def _a_face_pair(samples_dir):
    """A (converted, original) OCC face pair for ``_failed_face``."""
    from ratess.occ import topology as T
    from ratess.occ.read import load

    shape = load(str(samples_dir / "bracket.step")).parts[0].shape
    f = T._explore(shape, T.TopAbs_FACE)[0]
    return f, f


def test_curve_results_encoded_and_decoded_exactly(samples_dir):
    """``_encode_curves`` / ``_decode_curves`` (the children's pieces as a few arrays):
    the same pieces, continuities, errors, arcs and problems, and the entries of failed
    conversions (None, or no curve with its problems) as they were."""
    from ratess.occ import topology as T
    from ratess.occ.read import load

    doc = load(str(samples_dir / "bracket.step"))
    model = T.extract(doc, workers=1).model
    edges = [e.curve for e in model.edges if e.curve is not None]
    pcurves = [u.pcurve for f in model.faces for lp in f.loops for u in lp.uses]
    assert any(c.arc is not None for c in edges) and any(len(c.pieces) > 1 for c in pcurves + edges)
    for curves in (edges, pcurves):  # (a chunk holds one dimension)
        results = [(c, [f"problem {i}"] if i % 5 == 0 else []) for i, c in enumerate(curves)]
        results[3:3] = [None, (None, ["bad parameter range"])]
        got = T._decode_curves(T._encode_curves(results))
        assert len(got) == len(results)
        for r, g in zip(results, got):
            if r is None or r[0] is None:
                assert g == r
                continue
            a, b = r[0], g[0]
            assert (a.continuity, a.error, a.arc, r[1]) == (b.continuity, b.error, b.arc, g[1])
            assert [(p.t0, p.t1) for p in a.pieces] == [(p.t0, p.t1) for p in b.pieces]
            assert all(np.array_equal(p.net, q.net) and p.net.dtype == q.net.dtype
                       for p, q in zip(a.pieces, b.pieces))
            # the decoded curve comes with its lookup tables, the ones its pieces give
            assert "_net_table" in b.__dict__ and "_piece_table" in b.__dict__
            fresh = PiecewiseCurve(list(b.pieces), list(b.continuity))
            for x, y in zip(b.net_table() + b.piece_table(), fresh.net_table() + fresh.piece_table()):
                assert (x.dtype, x.shape, x.tobytes()) == (y.dtype, y.shape, y.tobytes()) if isinstance(
                    x, np.ndarray) else x == y
    assert T._decode_curves(T._encode_curves([])) == []


def test_extracted_curves_have_their_tables(samples_dir, corpus_dir):
    """The extraction builds every pcurve's and edge curve's lookup tables (the
    tessellation's processes would each build them), with one process and with two
    (as1-oc-214: 160 faces, extracted on the workers and decoded)."""
    from ratess.occ import topology as T
    from ratess.occ.read import load

    for path, workers in ((samples_dir / "bracket.step", 1), (corpus_dir / "asitus" / "as1-oc-214.stp", 2)):
        model = T.extract(load(str(path)), workers=workers).model
        curves = [u.pcurve for f in model.faces for lp in f.loops for u in lp.uses if u.pcurve is not None]
        curves += [e.curve for e in model.edges if e.curve is not None]
        assert curves and all("_net_table" in c.__dict__ and "_piece_table" in c.__dict__ for c in curves)


_DTYPES = ["<f8", "<f4", "<i8", "<i4", "|b1", "|u1", "<c16", ">f8"]


@given(st.lists(st.tuples(st.sampled_from(_DTYPES), st.lists(st.integers(0, 4), min_size=0, max_size=3),
                          st.sampled_from(["c", "f", "strided", "readonly"]), st.integers(0, 1000)),
                min_size=1, max_size=8))
def test_results_pickler_gives_back_what_pickle_gives(specs):
    """The results' pickler (ratess.parallel._pickle) sends C-contiguous numeric arrays
    as raw bytes: unpickled, every array has the dtype, shape, values, writeable flag
    and memory order that pickle's own round trip gives it (Fortran-ordered, strided
    and object arrays go pickle's way), inside lists, tuples and dicts."""
    import pickle

    from ratess.parallel import _loads, _pickle

    rng = np.random.default_rng(len(specs))
    arrays = []
    for dt, shape, layout, seed in specs:
        a = np.array(np.random.default_rng(seed).normal(size=tuple(shape)) * 100, dtype=dt)  # (0-d too)
        if layout == "f" and a.ndim >= 2:
            a = np.asfortranarray(a)
        elif layout == "strided" and a.ndim >= 1:
            a = np.repeat(a, 2, axis=0)[::2]
        elif layout == "readonly":
            a.flags.writeable = False
        arrays.append(a)
    obj = [{"k": tuple(arrays)}, arrays[::-1], np.array([None, 1.5], dtype=object), rng.normal(size=3)]
    got = _loads(_pickle(obj))
    want = pickle.loads(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
    for g, w in zip(got[0]["k"] + tuple(got[1]) + (got[3],), want[0]["k"] + tuple(want[1]) + (want[3],)):
        assert type(g) is np.ndarray and g.dtype == w.dtype and g.shape == w.shape
        assert g.tobytes() == w.tobytes() and g.flags.writeable == w.flags.writeable
        assert g.flags.c_contiguous == w.flags.c_contiguous and g.flags.f_contiguous == w.flags.f_contiguous
    assert list(got[2]) == [None, 1.5]


@pytest.mark.parametrize("enabled", [True, False])
def test_collector_paused_restores_the_collector_state(enabled):
    """``collector_paused`` turns the cyclic collector off inside and gives back the
    state it found, after a normal exit, an exception and a nested pause alike."""
    import gc

    from ratess.parallel import collector_paused, pausing_collector

    was = gc.isenabled()
    try:
        gc.enable() if enabled else gc.disable()
        with collector_paused():
            assert not gc.isenabled()
            with collector_paused():
                assert not gc.isenabled()
            assert not gc.isenabled()  # the inner pause does not re-enable it
        assert gc.isenabled() == enabled
        with pytest.raises(ConversionError):
            with collector_paused():
                raise ConversionError("inside")
        assert gc.isenabled() == enabled

        @pausing_collector
        def probe(x, *, y):
            """doc"""
            return gc.isenabled(), x + y

        assert probe(1, y=2) == (False, 3)
        assert probe.__name__ == "probe" and probe.__doc__ == "doc"
        assert gc.isenabled() == enabled
    finally:
        gc.enable() if was else gc.disable()


def test_convert_runs_with_the_collector_paused(samples_dir):
    """A conversion runs with the cyclic collector off (seen from its progress
    callback) and leaves it on, as it found it, also when it fails on bad input."""
    import gc

    import ratess
    from ratess.errors import ReadError

    seen = []
    assert gc.isenabled()
    ratess.convert(samples_dir / "sphere.step", tol_rel=1e-2, workers=1,
                   progress=lambda done, total: seen.append(gc.isenabled()))
    assert seen and not any(seen)
    assert gc.isenabled()
    with pytest.raises(ReadError):
        ratess.convert(samples_dir / "no-such-file.step", tol_rel=1e-2)
    assert gc.isenabled()


@given(st.lists(st.integers(1, 50), max_size=300), st.integers(1, 40))
def test_weighted_cuts_cover_the_edges_in_order(weights, c):
    """The edge sampler's chunks (meshing._weighted_cuts): consecutive, non-empty ranges
    covering every edge once, at most ``c`` of them, and none but the last starting
    after its share of the total weight is reached."""
    from ratess.meshing import _weighted_cuts

    cuts = _weighted_cuts(weights, c)
    if not weights:
        assert cuts == []
        return
    assert 1 <= len(cuts) <= min(c, len(weights))
    assert cuts[0][0] == 0 and cuts[-1][1] == len(weights)
    assert all(a < b for a, b in cuts) and all(b == a2 for (_, b), (a2, _) in zip(cuts, cuts[1:]))
    run = np.cumsum(np.asarray(weights, dtype=np.float64))
    shares = run[-1] * np.arange(1, c) / c
    for _, b in cuts[:-1]:
        # a chunk ends at the first edge whose running sum reaches some share j / c
        before = run[b - 2] if b >= 2 else 0.0
        assert ((shares > before) & (shares <= run[b - 1])).any()
