"""Per-point Dice and IoU on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.segment import BinaryScores, SegmentError, binary_scores


def test_scores_of_a_hand_made_case() -> None:
    # truth:     1 0 0 1 1 0
    # predicted: 1 1 0 0 1 0  -> TP 2 (idx 0, 4), FP 1 (idx 1), FN 1 (idx 3), TN 2 (idx 2, 5)
    scores = binary_scores([1, 1, 0, 0, 1, 0], [1, 0, 0, 1, 1, 0])
    assert (scores.tp, scores.fp, scores.fn, scores.tn) == (2, 1, 1, 2)
    assert scores.dice == pytest.approx(2 * 2 / (2 * 2 + 1 + 1))
    assert scores.iou == pytest.approx(2 / 4)
    np.testing.assert_array_equal(scores.matrix, [[2, 1], [1, 2]])


def test_counts_pool_over_clouds_and_labels_are_any_non_zero() -> None:
    first = binary_scores(np.array([1, 0]), np.array([1, 1]))
    second = binary_scores(np.array([2, 0, 0]), np.array([0, 0, 5]))
    pooled = first + second
    assert (pooled.tp, pooled.fp, pooled.fn, pooled.tn) == (1, 1, 2, 1)
    assert pooled.dice == pytest.approx(2 / 5)


def test_no_block_anywhere_is_nan_not_a_perfect_score() -> None:
    scores = binary_scores([0, 0, 0], [0, 0, 0])
    assert math.isnan(scores.dice)
    assert math.isnan(scores.iou)
    assert scores.to_dict()["dice"] is None
    assert BinaryScores.zeros().tn == 0


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(SegmentError, match="one length"):
        binary_scores([1, 0], [1, 0, 1])


def test_a_per_input_segmenter_labels_each_input_its_own_way() -> None:
    from fls3d.geometry import Calibration, FanGeometry
    from fls3d.segment import evaluate_frames

    rng = np.random.default_rng(0)
    # 80 points 1-4 m ahead, the first 20 of them block.
    points = np.column_stack([rng.uniform(1, 4, 80), rng.uniform(-0.5, 0.5, 80), rng.uniform(0.3, 0.6, 80)])
    truth = (np.arange(80) < 20).astype(np.uint8)

    def every(points: np.ndarray) -> np.ndarray:
        return np.ones(len(points), dtype=np.uint8)

    def none(points: np.ndarray) -> np.ndarray:
        return np.zeros(len(points), dtype=np.uint8)

    frames = [(0, points.astype(np.float32), truth, None)]
    fan, theta = FanGeometry(), Calibration(0.0, 0.0, 1.0, 1.0)
    table, _ = evaluate_frames(frames, {"split": {"raw": every, "sor": none}}, fan=fan, calibration=theta)
    assert table.scores["split"]["raw"].tp == 20  # every point object on the raw crop
    assert table.scores["split"]["raw"].fp == 60
    assert table.scores["split"]["sor"].tp == 0  # none on the SOR crop
    assert table.scores["split"]["sor"].fn > 0
    with pytest.raises(SegmentError, match="no member for the input 'sor'"):
        evaluate_frames(frames, {"half": {"raw": every}}, fan=fan, calibration=theta)
