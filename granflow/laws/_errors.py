"""The exception raised by the flow-feature analyses (defined in :mod:`granflow.errors`)."""

from granflow.errors import FeatureError

__all__ = ["FeatureError"]
