"""The small error hierarchy of ratess.

Every error a user can cause derives from :class:`RatessError`; the command line turns
these into one-line messages and exit code 2, never a traceback.
"""
from __future__ import annotations


class RatessError(Exception):
    """Base class of every error ratess raises on purpose."""


class InvalidInputError(RatessError, ValueError):
    """An argument is malformed: a non-positive tolerance, NaN coordinates, a ragged or
    empty control net, non-positive weights, an unknown method name..."""


class ReadError(RatessError):
    """A file could not be read as a B-rep (missing, not STEP, truncated, no shapes)."""


class ConversionError(RatessError):
    """One or more faces or edges could not be turned into certified triangles."""


class VerificationError(RatessError):
    """A measured deviation exceeds the requested tolerance."""
