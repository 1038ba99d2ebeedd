"""ratess: STEP to watertight triangle meshes within a guaranteed absolute tolerance.

The pipeline, one module a stage:

read (ratess.occ.read) -> faces (ratess.brep, ratess.occ.topology) -> Bézier patches
(ratess.bezier) -> step sizes (ratess.steps) -> edges sampled once (ratess.edges) ->
trimmed-domain triangulation (ratess.domain) -> mesh (ratess.mesh) -> verification
(ratess.verify) -> export (ratess.export).

The Bézier maths and the bounds are numpy (five inner loops also compiled, with the numpy
code as their reference and fallback); every OpenCASCADE call sits in :mod:`ratess.occ`.
"""
from __future__ import annotations

from .errors import (
    ConversionError,
    InvalidInputError,
    RatessError,
    ReadError,
    VerificationError,
)

__version__ = "0.1.0"

__all__ = [
    "ConversionError",
    "InvalidInputError",
    "RatessError",
    "ReadError",
    "VerificationError",
    "__version__",
]


def convert(source, tol=None, **kwargs):
    """Read and mesh ``source``; the full result.  See :func:`ratess.api.convert`."""
    from .api import convert as _convert

    return _convert(source, tol, **kwargs)


def mesh(source, tol=None, **kwargs):
    """Mesh ``source`` within ``tol``; one ``trimesh.Trimesh``.  See :func:`ratess.api.mesh`."""
    from .api import mesh as _mesh

    return _mesh(source, tol, **kwargs)


__all__ += ["convert", "mesh"]
