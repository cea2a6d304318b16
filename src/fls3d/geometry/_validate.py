"""Up-front input checks shared by the geometry functions, so errors name the argument, not a numpy internal."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.geometry.errors import GeometryError

__all__ = ["as_points", "as_same_shape"]


def as_points(points: ArrayLike, *, name: str = "points", min_columns: int = 2) -> NDArray[np.float64]:
    """Return ``points`` as a float64 ``(N, C)`` array with ``C >= min_columns``, or raise :class:`GeometryError`."""
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] < min_columns:
        raise GeometryError(
            f"{name} must be an (N, {min_columns}+) array of coordinates in metres, got shape {array.shape}"
        )
    if not np.issubdtype(array.dtype, np.number):
        raise GeometryError(f"{name} must be numeric, got dtype {array.dtype}")
    return array.astype(np.float64, copy=False)


def as_same_shape(
    first: ArrayLike, second: ArrayLike, *, names: tuple[str, str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return both arguments as float64 arrays broadcast to one shape, or raise :class:`GeometryError`."""
    a = np.asarray(first, dtype=np.float64)
    b = np.asarray(second, dtype=np.float64)
    try:
        a, b = np.broadcast_arrays(a, b)
    except ValueError as error:
        raise GeometryError(
            f"{names[0]} and {names[1]} must have the same shape, got {a.shape} and {b.shape}"
        ) from error
    return a, b
