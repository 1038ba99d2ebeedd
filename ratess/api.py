"""The library entry points: ``ratess.mesh(...)`` and ``ratess.convert(...)``.

They wire the stages together: read (``ratess.occ.read``) -> extract the plain-data
B-rep (``ratess.occ.topology``) -> tessellate (``ratess.meshing``).  The OCC layer is
imported lazily, so ``import ratess`` stays cheap and pure-numpy users never load OCP.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import meshing as _meshing
from .brep import Model
from .errors import ConversionError, InvalidInputError
from .meshing import SURFACE_METHODS, MeshResult, tessellate
from .parallel import pausing_collector

log = logging.getLogger(__name__)

__all__ = ["Conversion", "convert", "mesh", "resolve_tolerance", "model_diagonal", "tolerance_hint"]


@dataclass
class Conversion:
    """The outcome of :func:`convert`: the meshes and reports (``result``), the plain-data
    model, and the extraction (which keeps the original OCC faces for verification)."""

    result: MeshResult
    model: Model
    extraction: object

    @property
    def mesh(self):
        """All bodies as one ``trimesh.Trimesh``."""
        return self.result.to_trimesh()


def model_diagonal(model: Model) -> float:
    """Diagonal of the axis-aligned box of every patch control point and vertex: a box
    that contains the whole model (convex-hull property of the rational patches)."""
    pts = [v.point[None, :] for v in model.vertices]
    for f in model.faces:
        for p in f.patches:
            pts.append((p.net[..., :3] / p.net[..., 3:]).reshape(-1, 3))
    if not pts:
        return 0.0
    allp = np.concatenate(pts)
    return float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0)))


def resolve_tolerance(model: Model, tol: float | None, tol_rel: float | None) -> float:
    """The absolute tolerance: ``tol`` as given, or ``tol_rel`` times the model's
    bounding-box diagonal.  Exactly one of them must be given."""
    if (tol is None) == (tol_rel is None):
        raise InvalidInputError("give exactly one of an absolute tolerance (tol) or a relative one (tol_rel)")
    if tol is not None:
        value, what = tol, "tol"
    else:
        value, what = tol_rel, "tol_rel"
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise InvalidInputError(f"{what} must be a positive finite number, got {value!r}")
    if tol is not None:
        return value
    diag = model_diagonal(model)
    if not (diag > 0 and math.isfinite(diag)):
        where = model.source or "the model"
        raise InvalidInputError(f"{where}: tol_rel needs a model with a non-empty, finite bounding box "
                                f"(its diagonal is {diag!r})")
    return value * diag


def tolerance_hint(doc, tol, tol_rel) -> float | None:
    """The absolute tolerance a conversion will mesh within, as far as it is known before
    the extraction (``extract``'s ``mesh_tol``; ``doc`` a loaded document): ``tol``, or
    ``tol_rel`` times the diagonal of OCC's box of the document (the model's own box,
    which :func:`resolve_tolerance` measures ``tol_rel`` on, exists only after it); None
    for arguments that :func:`resolve_tolerance` refuses, which it then reports.  Whoever
    resolves ``tol_rel`` on an extracted model (``ratess check``) extracts with this hint,
    so that the model, hence its diagonal, is the conversion's."""
    from .occ.topology import document_diagonal

    if (tol is None) == (tol_rel is None):
        return None
    try:
        value = float(tol if tol is not None else tol_rel)
    except (TypeError, ValueError):
        return None
    if tol_rel is not None:
        value *= document_diagonal(doc)
    return value if math.isfinite(value) and value > 0 else None


@pausing_collector
def convert(
    source,
    tol: float | None = None,
    *,
    tol_rel: float | None = None,
    method: str = "best",
    unit: str = "mm",
    allow_partial: bool = False,
    codepage: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
) -> Conversion:
    """Read ``source`` (a STEP path, an OCP shape, a cadquery or build123d object) and
    mesh it within ``tol`` (absolute, in ``unit``) or ``tol_rel`` (times the bounding-box
    diagonal).

    Raises :class:`ratess.ReadError` for unreadable input, :class:`InvalidInputError` for
    bad arguments, and :class:`ConversionError` when a face could not be meshed within
    the tolerance, unless ``allow_partial`` (the problems are then in
    ``result.problems`` and every face's report).  ``codepage``: how raw non-ASCII bytes
    in a STEP file's names are decoded ("UTF8", "CP1251", ...; default: UTF8 when the file
    is valid UTF-8, else CP1252).  ``progress(faces_done, faces_total)`` is called as
    faces are meshed (see :func:`ratess.meshing.tessellate`).  ``workers``: processes
    for the conversion and the meshing (None: every core, on Linux; 1: this process
    only; the mesh is the same either way).  Python's cyclic garbage collector is paused
    while it runs, and given back its state after (:func:`ratess.parallel.collector_paused`;
    ``extract`` and ``tessellate`` do the same).
    """
    if method not in SURFACE_METHODS:
        raise InvalidInputError(f"unknown method {method!r}; choose one of {', '.join(SURFACE_METHODS)}")
    from .occ.read import load
    from .occ.topology import extract

    doc = load(source, unit=unit, codepage=codepage)
    # with several workers and enough faces, the extraction's processes stay together as
    # the tessellation's team (session 20): the model is then built in each process's own
    # pages, and the team is forked once; from its forming on, this code runs in each of
    # its processes until the tessellation's last map, where its children exit (at an
    # error before that, here)
    slot: dict = {"min_faces": _meshing._CONVERSION_TEAM_MIN_FACES}
    try:
        ext = extract(doc, mesh_tol=tolerance_hint(doc, tol, tol_rel), workers=workers, _team_slot=slot)
        model = ext.model
        where = model.source or "input"
        if not model.faces:
            raise ConversionError(f"{where}: no faces to mesh")
        if model.faces and not any(f.patches for f in model.faces):
            why = next((p for f in model.faces for p in f.problems), "no surface geometry")
            raise ConversionError(f"{where}: none of its {len(model.faces)} faces has surface geometry "
                                  f"(face 0: {why})")
        abs_tol = resolve_tolerance(model, tol, tol_rel)
        result = tessellate(model, abs_tol, method=method, progress=progress, workers=workers,
                            _team=slot.get("team"))
    except BaseException:
        team = slot.get("team")
        if team is not None:
            team.abort()  # (a child exits here; the parent kills and waits for its children)
        raise
    if result.problems and not allow_partial:
        first = result.problems[0]
        more = f" (and {len(result.problems) - 1} more)" if len(result.problems) > 1 else ""
        raise ConversionError(f"{where}: {first}{more}")
    return Conversion(result=result, model=model, extraction=ext)


def mesh(source, tol: float | None = None, *, tol_rel: float | None = None, method: str = "best",
         unit: str = "mm", allow_partial: bool = False):
    """Mesh ``source`` within the absolute tolerance ``tol`` and return one
    ``trimesh.Trimesh`` holding every body (see :func:`convert` for the richer result)."""
    return convert(source, tol, tol_rel=tol_rel, method=method, unit=unit, allow_partial=allow_partial).mesh
