"""The B-rep as plain data: what :mod:`ratess.occ` extracts and every later stage reads.

Nothing here imports OCP.  A :class:`Model` holds vertices, edges, faces and bodies with
indices between them (no pointers, no sentinels: absent things are ``None``).  All
geometry is rational Bézier in homogeneous form, weights premultiplied and stored last:

* a 3D curve segment is an ``(n+1, 4)`` array ``(w*x, w*y, w*z, w)``;
* a 2D pcurve segment is an ``(n+1, 3)`` array ``(w*u, w*v, w)``;
* a surface patch is an ``(n+1, m+1, 4)`` array.

Each Bézier piece carries the parameter interval it covers in its owner's parameter
(the edge parameter ``t`` for curves, the face parameters ``(u, v)`` for patches); the
Bézier parameter ``s`` in [0, 1] maps to it affinely, ``t = t0 + s * (t1 - t0)``, and
:func:`to_local` / :func:`from_local` are the only places that mapping is written.

Coordinates are in the model's length unit (millimetres unless the reader was told
otherwise) and already include every location (assembly placement) of the instance.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import accumulate

import numpy as np


def to_local(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map owner parameters ``x`` (any shape) in ``[lo, hi]`` to Bézier parameters in [0, 1]."""
    return (np.asarray(x, dtype=np.float64) - lo) / (hi - lo)


def from_local(s: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map Bézier parameters ``s`` (any shape) in [0, 1] to owner parameters in ``[lo, hi]``."""
    return lo + np.asarray(s, dtype=np.float64) * (hi - lo)


@dataclass
class BezierCurvePiece:
    """One rational Bézier segment of a piecewise curve, covering ``[t0, t1]``."""

    t0: float
    t1: float
    net: np.ndarray  # (n+1, d+1) homogeneous; d = 3 for edges, 2 for pcurves


@dataclass
class PiecewiseCurve:
    """A curve as consecutive Bézier pieces (the knot spans of a B-spline).

    ``pieces[k].t1 == pieces[k+1].t0``; ``breaks`` lists ``t0`` of every piece and the
    last ``t1``.  ``continuity[k]`` is the parametric continuity order at interior break
    ``k`` (degree minus knot multiplicity; 0 means a possible crease).
    """

    pieces: list[BezierCurvePiece]
    continuity: list[int] = field(default_factory=list)
    # a bound on the distance, at equal parameters, from the curve these pieces stand
    # for: 0.0 where they are exact (lines, B-splines), the proven bound of
    # ratess.native for circles and ellipses kept in their own parameter
    error: float = 0.0
    # the largest semi-axis of the circle or ellipse ``o + rx cos t X + ry sin t Y``
    # (orthonormal X, Y) that the pieces stand for, within ``error``, in its own angle
    # ``t`` (ratess.native); None for any other curve.  Its chords have the exact bound
    # of ratess.native.arc_bulge, also across piece breaks (docs/guarantee.md, section 7)
    arc: float | None = None

    @property
    def breaks(self) -> np.ndarray:
        return self.piece_table()[0].copy()

    def piece_table(self) -> tuple:
        """``(breaks (P+1,), t1 (P,), n1)``: :attr:`breaks`, the pieces' ``t1`` and their
        common row count ``n + 1`` (``None`` for mixed degrees), read-only arrays built
        once (the evaluators' per-call lookups).  The pieces are not modified once the
        curve is built (extraction finishes them first, and the uses of one pcurve
        share its curve); a replaced or resized
        ``pieces`` list is noticed and the table rebuilt."""
        tab = self.__dict__.get("_piece_table")
        if tab is None or tab[3] is not self.pieces or tab[4] != len(self.pieces):
            pcs = self.pieces
            breaks = np.array([p.t0 for p in pcs] + [pcs[-1].t1])
            t1 = np.array([p.t1 for p in pcs])
            breaks.flags.writeable = False
            t1.flags.writeable = False
            n1 = pcs[0].net.shape[0]
            if not all(p.net.shape[0] == n1 for p in pcs):
                n1 = None
            tab = (breaks, t1, n1, pcs, len(pcs))
            self.__dict__["_piece_table"] = tab
        return tab[:3]

    def net_table(self) -> tuple:
        """``(offs (P+1,) int64, nets (N, d+1), rows)``: every piece's net stacked in one
        C-contiguous array, piece ``k`` in rows ``offs[k]:offs[k+1]``, and the largest row
        count of a piece (the compiled loops' input), read-only, built once like
        :meth:`piece_table`."""
        tab = self.__dict__.get("_net_table")
        if tab is None or tab[3] is not self.pieces or tab[4] != len(self.pieces):
            pcs = self.pieces
            # (the running sums in Python: np.cumsum of a short list cost 4.7 us of the
            # 8 us this took per line on the corpus, session 27)
            offs = np.array(list(accumulate([p.net.shape[0] for p in pcs], initial=0)), dtype=np.int64)
            net0 = pcs[0].net
            if len(pcs) == 1 and net0.dtype == np.float64 and net0.ndim == 2:
                nets = np.array(net0, order="C")  # (a copy: np.concatenate's of one array)
            else:
                nets = np.ascontiguousarray(np.concatenate([p.net for p in pcs]), dtype=np.float64)
            offs.flags.writeable = False
            nets.flags.writeable = False
            tab = (offs, nets, int(max(p.net.shape[0] for p in pcs)), pcs, len(pcs))
            self.__dict__["_net_table"] = tab
        return tab[:3]

    @classmethod
    def from_blocks(cls, t0: np.ndarray, t1: np.ndarray, offs: np.ndarray, nets: np.ndarray,
                    continuity: list[int], *, error: float = 0.0, arc: float | None = None) -> PiecewiseCurve:
        """The curve whose piece ``k`` covers ``[t0[k], t1[k]]`` with the net
        ``nets[offs[k]:offs[k+1]]``: ``t0, t1 (P,)`` float64, ``offs (P+1,)`` int64 from 0,
        ``nets (offs[-1], d+1)`` C-contiguous float64, shared (each piece's net is a row
        block of it, not a copy).  :meth:`net_table` and :meth:`piece_table` come with it,
        read from the blocks (the values building them from the pieces gives, without
        concatenating the nets again).  For decoding curves sent between processes."""
        P = len(t0)
        nets = np.ascontiguousarray(nets, dtype=np.float64)  # (as net_table keeps them)
        t0l, t1l, ol = t0.tolist(), t1.tolist(), offs.tolist()
        pieces = [BezierCurvePiece(t0l[k], t1l[k], nets[ol[k]:ol[k + 1]]) for k in range(P)]
        pc = cls(pieces, continuity, error=error, arc=arc)
        rows = [ol[k + 1] - ol[k] for k in range(P)]
        breaks = np.empty(P + 1)
        breaks[:P] = t0
        breaks[P] = t1l[-1]
        t1v = t1.view()
        offv, netv = offs.view(), nets.view()
        for a in (breaks, t1v, offv, netv):
            a.flags.writeable = False
        n1 = rows[0] if all(r == rows[0] for r in rows) else None
        pc.__dict__["_piece_table"] = (breaks, t1v, n1, pieces, P)
        pc.__dict__["_net_table"] = (offv, netv, max(rows), pieces, P)
        return pc

    @property
    def t_range(self) -> tuple[float, float]:
        return self.pieces[0].t0, self.pieces[-1].t1


@dataclass
class Vertex:
    index: int
    point: np.ndarray  # (3,)
    tolerance: float  # the model's own tolerance for this vertex


@dataclass
class Edge:
    """A B-rep edge, shared by the faces that use it; discretized exactly once.

    ``curve`` is the 3D curve on ``t_range`` (``None`` for a degenerate edge: a pole of a
    sphere or cone, whose 3D image is the single vertex ``vertices[0]``).  ``vertices``
    are the start and end vertex indices in the edge's own (FORWARD) direction; equal
    for a closed edge.
    """

    index: int
    t_range: tuple[float, float]
    vertices: tuple[int, int]
    tolerance: float
    degenerate: bool
    curve: PiecewiseCurve | None


@dataclass
class EdgeUse:
    """One occurrence of an edge in a wire of a face.

    ``pcurve`` is the edge's curve on this face's surface, parameterized by the edge
    parameter ``t`` (OCC's SameParameter property): ``surface(pcurve(t)) ~ edge(t)``.
    ``reversed`` is True when the wire runs the edge from ``t1`` to ``t0``.  A seam edge
    appears twice in one face, once with each orientation and each its own pcurve.
    """

    edge: int
    reversed: bool
    pcurve: PiecewiseCurve  # pieces have (n+1, 3) nets in (u, v)


@dataclass
class Loop:
    """A closed wire of a face, its uses in wire order (already oriented, so that walking
    the uses in order with their orientation traces the loop).  ``outer`` marks the
    outer boundary; the others are holes."""

    uses: list[EdgeUse]
    outer: bool


@dataclass
class Patch:
    """One rational Bézier patch of a face's surface, covering ``u_range x v_range`` of
    the face parameters; ``span`` is its (i, j) knot-span index."""

    net: np.ndarray  # (n+1, m+1, 4)
    u_range: tuple[float, float]
    v_range: tuple[float, float]
    span: tuple[int, int]


@dataclass
class Face:
    """A trimmed face: patches of its (converted) surface plus its boundary loops.

    ``reversed``: the face is REVERSED in its shell, so the outward normal is
    ``-(S_u x S_v)`` and triangles must be wound the other way.
    ``u_knots`` / ``v_knots``: the distinct knots of the converted surface (patch
    boundaries); ``u_continuity`` / ``v_continuity`` give the continuity order at each
    interior knot (0: a possible crease, never straddled by a triangle).
    ``conversion_error``: measured distance between the converted surface and the
    original one (0.0 where the conversion is exact), counted against the tolerance.
    """

    index: int
    surface_type: str  # "plane", "cylinder", "cone", "sphere", "torus", "revolution", ...
    reversed: bool
    patches: list[Patch]
    loops: list[Loop]
    uv_bounds: tuple[float, float, float, float]  # umin, umax, vmin, vmax of the trim
    u_knots: np.ndarray
    v_knots: np.ndarray
    u_continuity: list[int]
    v_continuity: list[int]
    conversion_error: float = 0.0
    name: str | None = None
    color: tuple[float, float, float] | None = None
    problems: list[str] = field(default_factory=list)
    # (kind, frame (4, 3): origin, X, Y, Z, R, r) of a torus or sphere face (a sphere as
    # R = 0), from the original surface; checked against the patches before any use
    analytic: tuple | None = None
    # the patches keep the surface's own (angular) parameters (ratess.native, session 12)
    # instead of OCC's rational ones; their bound is in conversion_error
    native: bool = False


@dataclass
class Body:
    """A solid, an (open or closed) shell, or a loose face set: one output mesh.

    ``prototype``: bodies with the same value are placements of one part (its located
    instances in the file), ``placement (3, 4)`` the part's placement ``x -> R x + t`` of
    this body; ``None`` when unknown.  They let :func:`ratess.meshing.tessellate` mesh a
    part once (:mod:`ratess.instances`, which checks them against the geometry).
    """

    index: int
    kind: str  # "solid", "shell" or "faces"
    faces: list[int]
    name: str | None = None
    color: tuple[float, float, float] | None = None
    prototype: int | None = None
    placement: np.ndarray | None = None


@dataclass
class Model:
    """Everything the mesher needs, in plain arrays."""

    vertices: list[Vertex]
    edges: list[Edge]
    faces: list[Face]
    bodies: list[Body]
    unit: str = "mm"
    source: str | None = None
    problems: list[str] = field(default_factory=list)  # model-level problems (not per face)

    @property
    def max_tolerance(self) -> float:
        """The largest tolerance the model itself carries on its edges and vertices."""
        tols = [e.tolerance for e in self.edges] + [v.tolerance for v in self.vertices]
        return max(tols, default=0.0)
