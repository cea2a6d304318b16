"""An object-height check on a segmenter's output: blobs labelled object that stand too low to be one are dropped.

PointNet labels points one by one (its column features see 0.15 m around a point); what it gets wrong most on
FLS-filtered clouds of the realistic world is hard, low floor debris inside the FLS mask, stones and fragments
whose tops stand 0.05-0.13 m above the floor, against a cinder block's 0.19 m (measured on development recordings:
``docs/design/segment.md``, "Session 7"). A blob is a judgement about a whole object, which a point-wise network
does not make, so it is made here: the points labelled object are grouped into blobs (points within
:data:`BLOB_RADIUS` of each other, in the cloud's floor frame of :func:`fls3d.segment.inputs.floor_frame`), and a
blob whose :data:`TOP_QUANTILE` height above that floor is below ``min_top`` is relabelled background.

The default :data:`MIN_OBJECT_TOP` comes from the objects, not from a test recording: half the height of the lowest
object class the simulator labels (a 0.15 m pipe in the ``mixed`` scene; a cinder block is 0.194 m), so a blob
has to reach half-way up the smallest object of interest to be kept. It is numpy and scipy only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.segment.baseline import as_points
from fls3d.segment.errors import SegmentError
from fls3d.segment.inputs import floor_frame

__all__ = ["BLOB_RADIUS", "MIN_OBJECT_TOP", "TOP_QUANTILE", "drop_low_blobs"]

MIN_OBJECT_TOP = 0.075
"""Metres: half the height of the lowest labelled object (a 0.15 m pipe; a cinder block is 0.194 m)."""
BLOB_RADIUS = 0.06
"""Metres: points labelled object closer than this belong to one blob (the baseline's clustering radius)."""
TOP_QUANTILE = 0.9
"""A blob's top is this quantile of its points' heights, not its highest point (stray returns stand above)."""


def drop_low_blobs(
    points: ArrayLike,
    labels: ArrayLike,
    *,
    min_top: float = MIN_OBJECT_TOP,
    radius: float = BLOB_RADIUS,
    aligned: ArrayLike | None = None,
) -> NDArray[np.uint8]:
    """Relabel background every blob of object points whose top stands below ``min_top`` (module docstring).

    Args:
        points: ``(N, 3)`` cloud in the 3D sonar's frame (FRD, metres): the whole input the labels belong to (its
            floor is fitted on all of it).
        labels: ``(N,)`` labels, nonzero for object.
        min_top: minimum height in metres of a blob's :data:`TOP_QUANTILE` height above the floor; 0 keeps all.
        radius: blob linking distance in metres.
        aligned: ``points`` already in their floor frame (:func:`fls3d.segment.inputs.floor_frame`'s first output,
            ``(N, 3)``), when the caller has it (PointNet's input frame): the floor is then not fitted again.

    Returns:
        ``(N,)`` uint8 labels, 1 object, 0 background.

    Raises:
        SegmentError: on a malformed cloud, labels of another length, or a negative or non-finite setting.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    array = as_points(points)
    marked = np.asarray(labels)
    if marked.shape != (array.shape[0],):
        raise SegmentError(f"labels must have shape ({array.shape[0]},) like the points, got {marked.shape}")
    if not (np.isfinite(min_top) and min_top >= 0.0 and np.isfinite(radius) and radius > 0.0):
        raise SegmentError(f"min_top must be >= 0 and radius > 0 (metres), got {min_top} and {radius}")
    result: NDArray[np.uint8] = (marked != 0).astype(np.uint8)
    chosen = np.flatnonzero(result)
    if min_top == 0.0 or chosen.size == 0:
        return result
    if aligned is None:
        frame = floor_frame(array)[0]
    else:
        frame = as_points(aligned, np.float32)
        if frame.shape != array.shape:
            raise SegmentError(f"aligned points must have the shape {array.shape} of the cloud, got {frame.shape}")
    height = -frame[chosen, 2].astype(np.float64)
    pairs = cKDTree(frame[chosen]).query_pairs(radius, output_type="ndarray")
    size = chosen.size
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(size, size))
    count, blob = connected_components(graph, directed=False)
    # Per blob, the TOP_QUANTILE of its heights: sort by (blob, height) and pick inside each blob's run.
    order = np.lexsort((height, blob))
    sizes = np.bincount(blob, minlength=count)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    top = height[order][starts + np.floor(TOP_QUANTILE * (sizes - 1)).astype(np.int64)]
    result[chosen[top[blob] < min_top]] = 0
    return result
