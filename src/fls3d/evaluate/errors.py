"""Errors of the evaluate subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["EvaluationError"]


class EvaluationError(Fls3dError):
    """Invalid input to an evaluation metric or table (wrong shapes, nothing to evaluate, bad options)."""
