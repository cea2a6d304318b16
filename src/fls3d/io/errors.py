"""Errors of the io subpackage.

Readers raise :class:`~fls3d.data.errors.DatasetError`, the error of the types they produce, so a caller catches
one class whether a dataset failed while being read or while being built in memory.
"""

from fls3d.data.errors import DatasetError

__all__ = ["DatasetError"]
