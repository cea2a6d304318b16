"""Pairing of the two sensor streams by timestamp.

Time offset convention: ``time_offset_s`` is added to the 3D-sonar stamps to put them on the FLS clock, so a
cloud stamped ``t`` pairs with the ping nearest to ``t + time_offset_s``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fls3d.data.errors import DatasetError

__all__ = ["NS_PER_S", "pair_by_timestamp"]

NS_PER_S = 1_000_000_000


def pair_by_timestamp(
    fls_stamps_ns: NDArray[np.int64],
    cloud_stamps_ns: NDArray[np.int64],
    *,
    max_gap_s: float | None = None,
    time_offset_s: float = 0.0,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.int64]]:
    """Pair each cloud with the FLS ping nearest in time.

    Args:
        fls_stamps_ns: ``(K,)`` sorted FLS stamps, int64 nanoseconds.
        cloud_stamps_ns: ``(M,)`` sorted 3D-sonar stamps, int64 nanoseconds.
        max_gap_s: largest accepted ``|gap|`` in seconds, or ``None`` for no limit.
        time_offset_s: seconds added to the cloud stamps first (see the module docstring).

    Returns:
        ``(cloud_index, fls_index, gap_ns)`` of the accepted pairs, in cloud order; ``gap_ns`` is the signed
        ``fls_stamp - (cloud_stamp + offset)``.
    """
    fls = np.asarray(fls_stamps_ns, dtype=np.int64)
    clouds = np.asarray(cloud_stamps_ns, dtype=np.int64)
    for name, stamps in (("FLS", fls), ("3D-sonar", clouds)):
        if stamps.ndim != 1:
            raise DatasetError(f"{name} stamps must be a 1-D array, got shape {stamps.shape}")
        if stamps.size > 1 and np.any(np.diff(stamps) < 0):
            raise DatasetError(f"{name} stamps are not sorted")
    if max_gap_s is not None and not (np.isfinite(max_gap_s) and max_gap_s >= 0):
        raise DatasetError(f"max_gap_s must be a non-negative number of seconds, got {max_gap_s}")
    if not np.isfinite(time_offset_s):
        raise DatasetError(f"time_offset_s must be finite, got {time_offset_s}")
    empty = np.zeros(0, dtype=np.intp)
    if fls.size == 0 or clouds.size == 0:
        return empty, empty, np.zeros(0, dtype=np.int64)
    shifted = clouds + np.int64(round(time_offset_s * NS_PER_S))
    right = np.clip(np.searchsorted(fls, shifted), 1, fls.size - 1) if fls.size > 1 else np.zeros_like(shifted)
    left = np.maximum(right - 1, 0)
    take_left = np.abs(fls[left] - shifted) <= np.abs(fls[right] - shifted)
    nearest = np.where(take_left, left, right).astype(np.intp)
    gaps = fls[nearest] - shifted
    keep = np.ones(clouds.size, dtype=bool)
    if max_gap_s is not None:
        keep = np.abs(gaps) <= max_gap_s * NS_PER_S
    return np.flatnonzero(keep).astype(np.intp), nearest[keep], gaps[keep]
