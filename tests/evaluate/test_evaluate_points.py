"""Point-level scores of a denoising filter against the truth labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.data import PointLabel
from fls3d.evaluate import EvaluationError, label_counts


def test_scores_follow_their_definitions() -> None:
    labels = np.array(
        [PointLabel.OBJECT] * 10
        + [PointLabel.SEAFLOOR] * 20
        + [PointLabel.CLUTTER] * 6
        + [PointLabel.WATER_COLUMN] * 3
        + [PointLabel.OUTLIER] * 1,
        dtype=np.uint8,
    )
    keep = np.zeros(labels.size, dtype=bool)
    keep[:9] = True  # 9 of 10 object points
    keep[10:12] = True  # 2 of 20 seafloor points
    keep[30] = True  # 1 of 6 clutter points
    counts = label_counts(keep, labels)
    assert counts.object_recall == pytest.approx(0.9)
    assert counts.clutter_removal == pytest.approx(9 / 10)  # 1 of the 10 noise points kept
    assert counts.precision == pytest.approx(9 / 12)
    assert counts.seafloor_removal == pytest.approx(18 / 20)
    assert counts.kept_fractions() == pytest.approx(
        {"object": 0.9, "seafloor": 0.1, "clutter": 1 / 6, "water_column": 0.0, "outlier": 0.0}
    )
    pooled = counts + counts
    assert pooled.object_recall == pytest.approx(0.9)
    assert int(pooled.total.sum()) == 2 * labels.size
    document = counts.to_dict()
    assert document["counts"]["object"] == {"kept": 9, "total": 10}


def test_missing_classes_give_nan_not_a_crash() -> None:
    counts = label_counts(np.zeros(3, dtype=bool), np.full(3, PointLabel.SEAFLOOR, dtype=np.uint8))
    assert math.isnan(counts.object_recall)
    assert math.isnan(counts.precision)
    assert counts.to_dict()["object_recall"] is None


def test_bad_input_is_refused() -> None:
    with pytest.raises(EvaluationError, match="bool"):
        label_counts(np.zeros(3), np.zeros(3, dtype=np.uint8))
    with pytest.raises(EvaluationError, match="shape"):
        label_counts(np.zeros(3, dtype=bool), np.zeros(4, dtype=np.uint8))
    with pytest.raises(EvaluationError, match="PointLabel"):
        label_counts(np.zeros(1, dtype=bool), np.array([9], dtype=np.uint8))
