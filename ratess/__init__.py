"""ratess: STEP to watertight triangle meshes within a guaranteed absolute tolerance.

The pipeline, one module a stage:

read (ratess.occ.read) -> faces (ratess.brep, ratess.occ.topology) -> Bézier patches
(ratess.bezier) -> step sizes (ratess.steps) -> edges sampled once (ratess.edges) ->
trimmed-domain triangulation (ratess.domain) -> mesh (ratess.mesh) -> verification
(ratess.verify) -> export (ratess.export).

The Bézier maths and the bounds are pure numpy; every OpenCASCADE call sits in
:mod:`ratess.occ`.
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
