"""The fast paths of the per-frame inner loop equal the slow computations they replace (issue 8, item 6)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, FrameContext, build_frame_context
from fls3d.calib.losses import loss_inputs
from fls3d.calib.terms import chamfer, mi
from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate


@pytest.fixture(scope="module")
def realistic() -> tuple[Dataset, list[FrameContext]]:
    data = simulate(SimConfig(frames=2, seed=4, fan=FanGeometry(height=300)))
    settings = CalibrationSettings()
    contexts = [
        build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index)
        for frame in data.frames()
    ]
    return data, contexts


def _thetas(data: Dataset, count: int) -> list[np.ndarray]:
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    rng = np.random.default_rng(7)
    # near the truth (the optimiser's region) and far off (most of the cloud outside the crop)
    near = [truth + rng.normal(0.0, [0.02, 0.01, 0.01, 0.01]) for _ in range(count)]
    return [*near, truth + np.array([0.8, 0.3, 0.2, -0.2]), np.array([0.0, 0.0, 1.0, 1.0])]


def test_sparse_mutual_information_is_bit_identical_to_the_full_joint_table(
    realistic: tuple[Dataset, list[FrameContext]],
) -> None:
    data, contexts = realistic
    bins = CalibrationSettings().losses.mi_bins
    for context in contexts:
        grid = mi.mi_grid(context)
        assert mi.mi_grid(context) is grid  # built once per context
        for theta in _thetas(data, 6):
            inputs = loss_inputs(context, theta)
            density = context.mi_levels[inputs.blurred.reshape(-1)[context.mi_flat]]
            full_index = context.mi_fls + density
            counts = mi.sparse_joint_counts(grid, inputs.blurred)
            np.testing.assert_array_equal(counts, np.bincount(full_index, minlength=bins * bins))
            assert mi.SPEC.compute(inputs) == -mi.joint_information(full_index, bins)


def test_sparse_counts_of_a_dense_density_equal_the_full_table(realistic: tuple[Dataset, list[FrameContext]]) -> None:
    _, contexts = realistic
    context = contexts[0]
    rng = np.random.default_rng(3)
    blurred = rng.integers(0, 256, size=context.crop.shape).astype(np.uint8)  # every level, everywhere
    bins = CalibrationSettings().losses.mi_bins
    full = context.mi_fls + context.mi_levels[blurred.reshape(-1)[context.mi_flat]]
    np.testing.assert_array_equal(
        mi.sparse_joint_counts(mi.mi_grid(context), blurred), np.bincount(full, minlength=bins * bins)
    )


def test_chamfer_from_the_tree_equals_the_distance_map_to_float32_rounding(
    realistic: tuple[Dataset, list[FrameContext]],
) -> None:
    data, contexts = realistic
    settings = CalibrationSettings()
    compared = 0
    for context in contexts:
        ppm = context.fan.pixels_per_metre
        for theta in _thetas(data, 4):
            inputs = loss_inputs(context, theta)
            slow = chamfer.chamfer_loss(
                context.fls_distance,
                context.fls_query_points,
                inputs.cloud.contours.points,
                origin=(context.crop.col0, context.crop.row0),
                truncation_px=settings.losses.chamfer_truncation_m * ppm,
            )
            fast = chamfer.SPEC.compute(inputs) * ppm
            assert fast == pytest.approx(slow, rel=1e-6, abs=1e-9)
            compared += inputs.cloud.contours.points.shape[0] > 0
    assert compared >= 4  # the comparison ran on real contours, not only on the empty case


def test_bootstrap_medians_in_blocks_equal_the_one_gather() -> None:
    module = importlib.import_module("fls3d.calib.consolidate")

    rng = np.random.default_rng(5)
    kept = rng.normal(size=(3001, 4))
    draws = rng.integers(0, kept.shape[0], size=(300, kept.shape[0]))
    np.testing.assert_array_equal(module.bootstrap_medians(kept, draws), np.median(kept[draws], axis=1))
    assert draws.size * kept.shape[1] > module._BOOTSTRAP_CHUNK_VALUES  # more than one block was used
