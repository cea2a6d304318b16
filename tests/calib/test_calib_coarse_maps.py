"""The coarse maps live on the box around the targets, only where asked for, and score as full-image maps would."""

from __future__ import annotations

import cv2
import numpy as np

from fls3d.calib import CalibrationSettings, FrameContext, build_frame_context, cheap_score
from fls3d.data import Dataset
from fls3d.features import fls_contours, fls_mask
from fls3d.geometry import ThetaBlock, inside_fan, project_many


def test_maps_are_built_only_when_asked_and_are_small(toy_data: Dataset, toy_contexts: list[FrameContext]) -> None:
    frame = toy_data.frames()[0]
    plain = build_frame_context(frame.ping.image, frame.cloud.points, toy_data.fan, CalibrationSettings())
    assert plain.coarse is None
    maps = toy_contexts[0].coarse
    assert maps is not None
    assert maps.distance_to_mask.shape == maps.crop.shape
    assert maps.distance_to_mask.size < 0.5 * toy_data.fan.height * toy_data.fan.w
    assert toy_contexts[0].without_coarse().coarse is None


def test_the_box_scores_exactly_as_a_full_image_map(toy_data: Dataset, toy_contexts: list[FrameContext]) -> None:
    settings = CalibrationSettings()
    fan = toy_data.fan
    truncation_px = settings.coarse.truncation_m * fan.pixels_per_metre
    rng = np.random.default_rng(2)
    thetas = np.array([0.12, -0.1, 1.04, 0.96]) + rng.uniform(-1, 1, (60, 4)) * np.array([0.4, 0.3, 0.1, 0.1])
    for frame, context in zip(toy_data.frames()[:3], toy_contexts[:3], strict=True):
        grey = frame.ping.image
        mask = fls_mask(grey, fan, settings.fls)
        if settings.fls.detector == "percentile":
            mask = fls_contours(grey, fan, settings.fls, mask=mask).filled
        full = cv2.distanceTransform(np.where(mask, 0, 255).astype(np.uint8), cv2.DIST_L2, 5)
        x = context.x.astype(np.float32)
        y = context.y.astype(np.float32)
        # the score's own even subsample of the points
        picks = np.linspace(0, x.size - 1, min(x.size, settings.coarse.n_points)).round().astype(np.intp)
        u, v, display_range, display_azimuth = project_many(x[picks], y[picks], ThetaBlock.of(thetas), fan)
        inside = inside_fan(u, v, display_range, display_azimuth, fan, border_px=1.0)
        rows = np.where(inside, v, 0).astype(np.intp)
        cols = np.where(inside, u, 0).astype(np.intp)
        expected = np.where(inside, np.minimum(full[rows, cols], truncation_px), truncation_px).mean(axis=1)
        scores = cheap_score(
            [context],
            thetas,
            n_points=settings.coarse.n_points,
            truncation_m=settings.coarse.truncation_m,
            targets=False,
            bilinear=False,
        )
        np.testing.assert_allclose(scores, expected / truncation_px, atol=1e-6)
