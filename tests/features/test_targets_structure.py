"""The structure background of the target detector: a wall or hull that fills the rings beyond its face."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray
from real_like import _to_fan

from fls3d.features import TargetSettings, detect_targets, target_mask
from fls3d.features.errors import FeatureError
from fls3d.geometry import FanGeometry

FAN = FanGeometry(height=300)
STRUCTURE = TargetSettings(background="structure")


def _wall_image(seed: int, *, wall: bool = True) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """Speckle with a fan-edge fall-off and, with ``wall``, a pier wall at a 15 deg slant: its echo starts at the
    face (3.7 m ahead at its nearest) and, from the parts above and below the horizontal plane, fills every
    range beyond it, 2x the background. Returns the image and the fan mask of the face's echo (its first
    0.3 m, where the 3D sonar's points project to)."""
    rng = np.random.default_rng(seed)
    bins, beams = FAN.height, FAN.n_beams
    r = (np.arange(bins) + 0.5) / bins * FAN.range_max
    a = FAN.beam_azimuths()
    mean = 60.0 * (1.0 - 0.18 * (a / FAN.half_fov) ** 2)[None, :] * np.ones((bins, 1))
    cosine = np.cos(a - math.radians(15.0))
    face = np.where(cosine > 0.1, 3.7 / np.maximum(cosine, 0.1), np.inf)
    behind = r[:, None] >= face[None, :]
    gain = np.where(behind, 2.0, 1.0)
    on_face = behind & (r[:, None] < face[None, :] + 0.3)
    if not wall:
        gain[:] = 1.0
    texture = np.exp(0.08 * cv2.GaussianBlur(rng.standard_normal((bins, beams)).astype(np.float32), (0, 0), 4) * 10)
    speckle = rng.gamma(9.0, 1 / 9.0, size=(bins, beams)).astype(np.float32)
    speckle = cv2.GaussianBlur(speckle, (0, 0), 0.6)
    polar = (mean * gain * texture * speckle / speckle.mean()).astype(np.float32)
    image = np.clip(_to_fan(polar, FAN) + rng.normal(0, 3.0, size=FAN.shape), 1, 250)
    image[~FAN.fan_mask] = 0
    wall_fan = _to_fan(on_face.astype(np.float32), FAN, nearest=True) > 0.5
    return image.astype(np.uint8), wall_fan & FAN.fan_mask & wall


def _behind_face() -> NDArray[np.bool_]:
    rows, cols = np.mgrid[0 : FAN.height, 0 : FAN.w]
    r, a = FAN.pixel_to_polar(cols + 0.5, rows + 0.5)
    cosine = np.cos(a - math.radians(15.0))
    # a few pixels of slack for the smoothing and the closing at the face
    return np.asarray((cosine > 0.1) & (r >= 3.7 / np.maximum(cosine, 0.1) - 0.1))


def test_the_structure_background_keeps_a_wall_the_band_background_suppresses() -> None:
    for seed in range(2):
        image, wall = _wall_image(seed)
        band = target_mask(image, FAN)
        structure = target_mask(image, FAN, STRUCTURE)
        band_recall = (band & wall).sum() / wall.sum()
        structure_recall = (structure & wall).sum() / wall.sum()
        # The wall covers most of the far rings: as their median, the band background takes it for background.
        assert structure_recall > 0.6
        assert structure_recall > band_recall + 0.2
        # and what it keeps is the wall (the face or the echo behind it), not the empty water in front
        in_front = FAN.fan_mask & ~_behind_face()
        assert (structure & in_front).sum() < 0.05 * structure.sum()


def test_the_structure_background_gives_an_empty_mask_when_nothing_stands_out() -> None:
    for seed in range(2):
        image, _ = _wall_image(10 + seed, wall=False)
        mask, report = detect_targets(image, FAN, STRUCTURE)
        assert not mask.any()
        assert report.reason.startswith("refused")


def test_an_unknown_background_is_named() -> None:
    with pytest.raises(FeatureError, match="background"):
        TargetSettings(background="floor")  # type: ignore[arg-type]
