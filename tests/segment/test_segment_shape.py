"""The object-height check: a hand-made floor with a block-sized box and a low slab, both labelled object."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.segment import SegmentError
from fls3d.segment.shape import MIN_OBJECT_TOP, drop_low_blobs


def _scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Sensor frame FRD, floor 0.6 m below the sensor (z = +0.6), flat: a 3 x 2 m grid of floor points.
    grid = np.stack(np.meshgrid(np.arange(1.0, 4.0, 0.04), np.arange(-1.0, 1.0, 0.04)), axis=-1).reshape(-1, 2)
    floor = np.column_stack([grid, np.full(len(grid), 0.6)])

    # A cinder block (0.39 x 0.19, 0.19 m high) at x 2, and a stone-like slab (0.3 x 0.2, 0.05 m high) at x 3.
    def box(x0: float, y0: float, lx: float, ly: float, height: float) -> np.ndarray:
        xs, ys, zs = np.meshgrid(
            np.arange(x0, x0 + lx, 0.02), np.arange(y0, y0 + ly, 0.02), np.arange(0.0, height + 1e-9, 0.02)
        )
        return np.column_stack([xs.ravel(), ys.ravel(), 0.6 - zs.ravel()])

    block, slab = box(2.0, 0.0, 0.39, 0.19, 0.19), box(3.0, -0.5, 0.3, 0.2, 0.05)
    points = np.concatenate([floor, block, slab]).astype(np.float32)
    is_block = np.zeros(len(points), bool)
    is_block[len(floor) : len(floor) + len(block)] = True
    is_slab = np.zeros(len(points), bool)
    is_slab[len(floor) + len(block) :] = True
    return points, is_block, is_slab


def test_low_blob_dropped_block_kept() -> None:
    points, is_block, is_slab = _scene()
    labels = (is_block | is_slab).astype(np.uint8)
    checked = drop_low_blobs(points, labels)
    assert checked.dtype == np.uint8
    assert checked[is_block].all()  # 0.19 m tall: kept
    assert not checked[is_slab].any()  # 0.05 m < MIN_OBJECT_TOP: dropped
    assert not checked[~(is_block | is_slab)].any()
    assert 0.05 < MIN_OBJECT_TOP < 0.19  # between the slab and the block
    # min_top 0 keeps everything; a higher bar than the block drops it too.
    assert (drop_low_blobs(points, labels, min_top=0.0) == labels).all()
    assert not drop_low_blobs(points, labels, min_top=0.25).any()


def test_bad_input_named() -> None:
    points, is_block, _ = _scene()
    with pytest.raises(SegmentError, match="labels must have shape"):
        drop_low_blobs(points, is_block[:-1])
    with pytest.raises(SegmentError, match="min_top"):
        drop_low_blobs(points, is_block, min_top=-1.0)


def test_the_network_s_floor_frame_is_reused_not_refitted() -> None:
    from fls3d.segment.inputs import floor_frame

    points, is_block, is_slab = _scene()
    labels = (is_block | is_slab).astype(np.uint8)
    aligned = floor_frame(points)[0]
    np.testing.assert_array_equal(drop_low_blobs(points, labels, aligned=aligned), drop_low_blobs(points, labels))
    # The frame given is the one used: a floor lifted by 0.15 m puts the block's top below the bar too.
    lifted = aligned + np.array([0.0, 0.0, 0.15], dtype=np.float32)
    assert not drop_low_blobs(points, labels, aligned=lifted)[is_block].any()
    with pytest.raises(SegmentError, match="aligned"):
        drop_low_blobs(points, labels, aligned=aligned[:-1])
