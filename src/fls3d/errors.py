"""The root of fls3d's exception tree.

Every subpackage raises its own subclass (``GeometryError``, ``DatasetError``, ...), so a caller can catch one
concern or, with :class:`Fls3dError`, all of them. The CLI turns any :class:`Fls3dError` into a one-line message
and a non-zero exit code instead of a traceback.
"""

__all__ = ["Fls3dError"]


class Fls3dError(Exception):
    """Base class of every error fls3d raises on purpose (bad input, impossible request)."""
