"""Errors of the segment subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["SegmentError"]


class SegmentError(Fls3dError):
    """Invalid input to segmentation (bad clouds, labels, model files or settings)."""
