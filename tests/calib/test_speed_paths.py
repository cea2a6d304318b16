"""The fast paths of the per-frame inner loop equal the slow computations they replace (issue 8, item 6)."""

from __future__ import annotations

import dataclasses
import importlib
import json
from collections.abc import Callable

import cv2
import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, FrameContext, LossWeights, build_frame_context, optimize
from fls3d.calib.losses import loss_inputs, loss_vector
from fls3d.calib.optimize import optimize_frame, weighted_loss_vector
from fls3d.calib.parallel import FrameResult
from fls3d.calib.registry import loss_names
from fls3d.calib.selection import select_points
from fls3d.calib.terms import chamfer, mi, mi_psf
from fls3d.data import Dataset
from fls3d.features import as_grey, detect_targets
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


def test_the_per_frame_loss_vector_holds_the_weighted_losses_exactly_and_nan_for_the_rest(
    realistic: tuple[Dataset, list[FrameContext]],
) -> None:
    data, contexts = realistic
    names = loss_names()
    two = LossWeights(("mi", "chamfer"), np.array([0.7, 0.3]), np.array([0.05, 0.01]), np.full(2, np.nan), 0)
    mi_only = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), 0)
    for weights in (two, mi_only):
        weighted = [name for name, weight in zip(weights.names, weights.weights, strict=True) if weight > 0]
        for theta in _thetas(data, 2):
            full = loss_vector(contexts[0], theta)
            cheap = weighted_loss_vector(contexts[0], theta, weights)
            for position, name in enumerate(names):
                if name in weighted:
                    assert cheap[position] == full[position]
                else:
                    assert np.isnan(cheap[position])
    # what the per-frame stage keeps of it survives frames.jsonl: null for the losses not computed
    context = contexts[0]
    estimate = optimize_frame(context, _thetas(data, 1)[0], mi_only, CalibrationSettings().optimizer)
    result = FrameResult(index=0, fls_index=0, status="ok", theta=estimate.theta, losses=estimate.losses)
    record = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert record["losses"][names.index("mi")] == estimate.losses[names.index("mi")]
    assert sum(value is None for value in record["losses"]) == len(names) - 1
    back = FrameResult.from_dict(record).losses
    assert back is not None
    np.testing.assert_array_equal(np.isnan(back), np.isnan(estimate.losses))
    # the estimate itself is the objective's: its weighted loss is the one Powell kept
    assert estimate.loss == pytest.approx(
        float(np.nansum(estimate.losses * np.array([0.0 if n != "mi" else 1 / 0.05 for n in names]))), rel=1e-12
    )


def test_mutual_information_of_a_drawn_raster_is_bit_identical_to_the_full_joint_table(
    realistic: tuple[Dataset, list[FrameContext]],
) -> None:
    data, contexts = realistic
    bins = CalibrationSettings().losses.mi_bins
    for context in contexts:
        for theta in _thetas(data, 3):
            raster = mi_psf.tail_raster(loss_inputs(context, theta), context.settings.losses.psf_tail_power)
            density = context.mi_levels[context.extractor.blur(raster).reshape(-1)[context.mi_flat]]
            assert mi.raster_information(context, raster) == mi.joint_information(context.mi_fls + density, bins)


def test_the_coarse_brightness_map_by_lookup_equals_the_per_pixel_form(
    realistic: tuple[Dataset, list[FrameContext]],
) -> None:
    data, _ = realistic
    settings = CalibrationSettings()
    fan = data.fan
    for frame in data.frames():
        maps = build_frame_context(frame.ping.image, frame.cloud.points, fan, settings, coarse=True).coarse
        assert maps is not None
        assert maps.brightness is not None
        grey = frame.ping.image
        sigma = max(0.5, settings.coarse.brightness_blur_m * fan.pixels_per_metre)
        smooth = np.asarray(cv2.GaussianBlur(grey, (0, 0), sigmaX=sigma), dtype=np.uint8)
        counts = np.bincount(smooth[fan.fan_mask], minlength=256).astype(np.float64)
        rank = (np.cumsum(counts) - 0.5 * counts) / max(1.0, counts.sum())
        credit = (np.maximum(0.0, 2.0 * rank - 1.0) ** 2).astype(np.float32)
        former = np.where(fan.fan_mask, np.rint(255.0 * credit[smooth]), 0.0).astype(np.uint8)
        np.testing.assert_array_equal(maps.brightness, former)
        assert maps.brightness.any()


def test_remembered_losses_leave_the_searches_unchanged(
    realistic: tuple[Dataset, list[FrameContext]], monkeypatch: pytest.MonkeyPatch
) -> None:
    data, contexts = realistic
    settings = CalibrationSettings()
    weights = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), 0)
    start = _thetas(data, 1)[0]
    computed = []
    original = optimize._remembered

    def counting(known: dict[bytes, float], theta: np.ndarray, compute: Callable[[], float]) -> float:
        def counted() -> float:
            computed.append(1)
            return compute()

        return original(known, theta, counted)

    def run() -> tuple[object, object]:
        frame = optimize.optimize_frame(contexts[0], start, weights, settings.optimizer)
        joint = optimize.refine_jointly(contexts, start, weights, settings.bridge, settings.optimizer)
        return frame, joint

    monkeypatch.setattr(optimize, "_remembered", counting)
    frame, joint = run()
    remembered = len(computed)
    monkeypatch.setattr(optimize, "_remembered", lambda known, theta, compute: compute())
    frame_plain, joint_plain = run()
    for cached, plain in ((frame, frame_plain), (joint, joint_plain)):
        for name in ("theta", "loss", "loss_start", "n_evaluations"):
            np.testing.assert_array_equal(getattr(cached, name), getattr(plain, name))
    assert remembered < frame.n_evaluations + joint.n_evaluations  # some points were scored twice by Powell


def test_probing_usable_frames_builds_only_the_kept_ones_and_keeps_the_same(toy_data: Dataset) -> None:
    pipeline = importlib.import_module("fls3d.calib.pipeline")
    settings = CalibrationSettings()
    frames = toy_data.frames()
    for wanted in (1, 2, 3):
        full, _ = pipeline._probe_contexts(frames, toy_data, settings, wanted)
        short, _ = pipeline._probe_contexts(frames, toy_data, settings, wanted, all_usable=True)
        assert [context.index for context in short] == [context.index for context in full]
        for a, b in zip(short, full, strict=True):
            np.testing.assert_array_equal(a.x, b.x)
            np.testing.assert_array_equal(a.mi_fls, b.mi_fls)
    # a frame that is not usable after all: the full search decides, as without the flag
    blank = [
        dataclasses.replace(frame, ping=dataclasses.replace(frame.ping, image=np.zeros_like(frame.ping.image)))
        for frame in frames[:3]
    ]
    mixed = [*blank, *frames[3:]]
    full, reasons = pipeline._probe_contexts(mixed, toy_data, settings, 2)
    short, _ = pipeline._probe_contexts(mixed, toy_data, settings, 2, all_usable=True)
    assert [context.index for context in short] == [context.index for context in full]
    assert sum(reasons.values()) >= 1


def test_target_pixels_found_on_the_crop_are_those_of_the_whole_mask(
    realistic: tuple[Dataset, list[FrameContext]],
) -> None:
    data, contexts = realistic
    settings = CalibrationSettings()
    context_module = importlib.import_module("fls3d.calib.context")
    for frame, context in zip(data.frames(), contexts, strict=True):
        # The detector settings the context used (the structure background where the cloud has no floor).
        selection = select_points(
            frame.cloud.points,
            settings.selection,
            range_max_default=data.fan.range_max / settings.optimizer.scale_min,
            fls_half_aperture=data.fan.vfov / 2,
        )
        targets = context_module._detector_settings(settings, selection, data.fan)
        mask, _ = detect_targets(as_grey(frame.ping.image), data.fan, targets)
        rows, cols = np.nonzero(mask)
        range_m, azimuth = data.fan.pixel_to_polar(cols + 0.5, rows + 0.5)
        assert context.target_range_m == float(np.median(range_m))
        x, y = range_m * np.cos(azimuth), range_m * np.sin(azimuth)
        assert context.target_centre == (float(np.mean(x)), float(np.mean(y)))
