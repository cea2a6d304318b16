"""Geometric metrics of Table I/II against hand-computed values and brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fls3d.evaluate import (
    EvaluationError,
    boundary_chamfer,
    hausdorff_distance,
    polygon_overlap,
    reprojection_error,
    sample_boundary,
)

RECTANGLE = np.array([[100.0, 50.0], [140.0, 50.0], [140.0, 70.0], [100.0, 70.0]])


def test_convex_overlap_is_exact() -> None:
    shifted = RECTANGLE + np.array([10.0, 5.0])
    overlap = polygon_overlap(RECTANGLE, shifted)
    assert overlap.exact
    assert overlap.area_first == pytest.approx(800.0)
    assert overlap.intersection == pytest.approx(30.0 * 15.0, rel=1e-6)
    assert overlap.iou == pytest.approx(450.0 / (1600.0 - 450.0), rel=1e-6)
    assert overlap.dice == pytest.approx(2 * 450.0 / 1600.0, rel=1e-6)


def test_overlap_ignores_orientation_and_is_one_for_identical_and_zero_for_disjoint() -> None:
    assert polygon_overlap(RECTANGLE, RECTANGLE[::-1]).iou == pytest.approx(1.0)
    assert polygon_overlap(RECTANGLE, RECTANGLE[::-1]).dice == pytest.approx(1.0)
    far = polygon_overlap(RECTANGLE, RECTANGLE + np.array([100.0, 0.0]))
    assert far.iou == 0.0
    assert far.dice == 0.0


def test_non_convex_overlap_uses_the_raster_and_stays_within_a_percent() -> None:
    # An L: the 40 x 20 rectangle without its top-right 20 x 10 quarter (area 600).
    ell = np.array([[100.0, 50.0], [140.0, 50.0], [140.0, 60.0], [120.0, 60.0], [120.0, 70.0], [100.0, 70.0]])
    overlap = polygon_overlap(ell, RECTANGLE + np.array([5.25, 0.0]))
    assert not overlap.exact
    assert overlap.area_first == pytest.approx(600.0, rel=0.01)
    # Intersection: the L clipped to x >= 105.25: 34.75 x 10 bottom strip + 14.75 x 10 top-left part.
    expected = 34.75 * 10 + 14.75 * 10
    assert overlap.intersection == pytest.approx(expected, rel=0.01)
    assert overlap.iou == pytest.approx(expected / (600 + 800 - expected), rel=0.01)


def test_sample_boundary_spacing_and_corners() -> None:
    samples = sample_boundary(RECTANGLE, step_px=0.5)
    assert samples.shape == (240, 2)  # perimeter 120 px in 0.5 px steps
    steps = np.hypot(*np.diff(np.vstack([samples, samples[:1]]), axis=0).T)
    assert steps.max() <= 0.5 + 1e-9
    for corner in RECTANGLE:
        assert np.any(np.all(np.isclose(samples, corner), axis=1))


def _brute_force_chamfer(a: np.ndarray, b: np.ndarray) -> float:
    dense_a, dense_b = sample_boundary(a, step_px=0.002), sample_boundary(b, step_px=0.002)
    coarse_a, coarse_b = sample_boundary(a, step_px=0.1), sample_boundary(b, step_px=0.1)
    to_b = cKDTree(dense_b).query(coarse_a)[0].mean()
    to_a = cKDTree(dense_a).query(coarse_b)[0].mean()
    return float(0.5 * (to_a + to_b))


def test_boundary_chamfer_matches_brute_force_and_is_zero_for_identical_polygons() -> None:
    rng = np.random.default_rng(4)
    other = RECTANGLE + rng.normal(0.0, 2.0, RECTANGLE.shape)
    assert boundary_chamfer(RECTANGLE, other) == pytest.approx(_brute_force_chamfer(RECTANGLE, other), abs=2e-3)
    assert boundary_chamfer(RECTANGLE, RECTANGLE[[1, 2, 3, 0]]) == pytest.approx(0.0, abs=1e-9)


def test_boundary_chamfer_of_a_shift_along_the_long_side() -> None:
    # Shifted 2 px along x: the two 20 px vertical edges are 2 px off, the horizontal ones mostly coincide.
    value = boundary_chamfer(RECTANGLE, RECTANGLE + np.array([2.0, 0.0]))
    assert 0.5 < value < 2.0
    assert boundary_chamfer(RECTANGLE, RECTANGLE + np.array([4.0, 0.0])) > value


def test_reprojection_error_is_the_mean_corner_distance() -> None:
    moved = RECTANGLE + np.array([[3.0, 4.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    assert reprojection_error(moved, RECTANGLE) == pytest.approx((5.0 + 0.0 + 1.0 + 0.0) / 4)


def test_hausdorff_distance() -> None:
    a = np.array([[0.0, 0.0], [10.0, 0.0]])
    b = np.array([[0.0, 1.0], [10.0, 0.0], [30.0, 0.0]])
    assert hausdorff_distance(a, b) == pytest.approx(20.0)
    assert hausdorff_distance(b, a) == pytest.approx(20.0)
    assert hausdorff_distance(a, np.zeros((0, 2))) == math.inf
    assert hausdorff_distance(np.zeros((0, 2)), np.zeros((0, 2))) == 0.0


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: polygon_overlap(RECTANGLE[:2], RECTANGLE), "n >= 3"),
        (lambda: polygon_overlap(RECTANGLE, np.full((4, 2), np.nan)), "non-finite"),
        (lambda: boundary_chamfer(RECTANGLE, RECTANGLE, step_px=0.0), "positive"),
        (lambda: reprojection_error(RECTANGLE, RECTANGLE[:3]), "same non-empty shape"),
        (lambda: hausdorff_distance(np.zeros((3, 3)), RECTANGLE), "(n, 2)"),
    ],
)
def test_bad_input_is_refused_with_a_message(call: object, message: str) -> None:
    assert callable(call)
    with pytest.raises(EvaluationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        call()
