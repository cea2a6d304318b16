"""Skinny matrix products without BLAS.

``(N, 3) @ (3, k)`` products are memory-bound; through a multi-threaded BLAS on a busy 2-core machine they were
measured at 32 ms instead of 0.2 ms for N = 65536 (thread contention), while ``einsum`` (single-threaded, no
BLAS) takes 1.5-2.5 ms whatever the load. The renderers use these helpers for their per-ray products.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["rows_dot", "rows_dot_vector"]


def rows_dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a @ b.T`` for ``a`` ``(N, d)`` and ``b`` ``(k, d)``: ``(N, k)``."""
    result: NDArray[np.float64] = np.einsum("ij,kj->ik", a, b)
    return result


def rows_dot_vector(a: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a @ w`` for ``a`` ``(N, d)`` and ``w`` ``(d,)``: ``(N,)``."""
    result: NDArray[np.float64] = np.einsum("ij,j->i", a, w)
    return result
