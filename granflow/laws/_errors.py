"""The exception raised by the flow-feature analyses."""

from __future__ import annotations


class FeatureError(ValueError):
    """A flow feature cannot be computed from the data given; the message says why.

    Raised for input that is not of the granflow Dataset contract, for an empty or static
    bed, for too few points, and for fits that are undefined (collinear points, no spread).
    A subclass of :class:`ValueError`.
    """
