"""Synthetic fan images with the statistics measured on 99 real ARIS tank images (issue 10).

The real images are not ours to ship, so this fixture draws images that match what was measured on them:
objects about 1.7x their background and never saturated, background speckle std/mean about 0.19 with a
long-tailed texture, a bright seabed band (range profile peak / median about 1.9), a fall-off to 0.8 at the fan
edges, bright radial streaks in the nearest 10 % of range, about 0.85 % zero pixels, a bright tank wall at the
far edge, and objects covering about 4 % of the fan. Each image comes with its object and wall masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import FanGeometry


@dataclass(frozen=True)
class RealLikeImage:
    image: NDArray[np.uint8]
    objects: NDArray[np.int32]  # (H, W) 0 = background, k = object k
    wall: NDArray[np.bool_]


def _to_fan(polar: NDArray[np.float32], fan: FanGeometry, *, nearest: bool = False) -> NDArray[np.float32]:
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    bin_m = fan.range_max / polar.shape[0]
    step = fan.hfov / polar.shape[1]
    map_y = (r / bin_m - 0.5).astype(np.float32)
    map_x = ((a + fan.half_fov) / step - 0.5).astype(np.float32)
    method = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    image = cv2.remap(polar, map_x, map_y, method, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    image[~fan.fan_mask] = 0
    return np.asarray(image, dtype=np.float32)


def real_like_image(
    fan: FanGeometry, seed: int, *, n_objects: int = 5, contrast: float = 1.7, wall: bool = True
) -> RealLikeImage:
    rng = np.random.default_rng(seed)
    bins, beams = fan.height, fan.n_beams
    r = (np.arange(bins) + 0.5) / bins  # fraction of range
    a = (np.arange(beams) + 0.5) / beams * 2 - 1  # -1 .. 1 across the fan
    band_centre = rng.uniform(0.45, 0.7)
    ring = 1.0 + 0.9 * np.exp(-0.5 * ((r - band_centre) / 0.07) ** 2)
    ring *= 0.9 + 0.1 * r
    azimuth = 1.0 - 0.18 * a**2
    mean = 62.0 * ring[:, None] * azimuth[None, :]
    objects = np.zeros((bins, beams), dtype=np.int32)
    gain = np.ones((bins, beams))
    for k in range(n_objects):
        centre_r = rng.uniform(0.2, 0.85)
        centre_a = rng.uniform(-0.7, 0.7)
        half_r = rng.uniform(0.02, 0.05)
        half_a = rng.uniform(0.3, 0.6) * half_r / max(centre_r, 0.2) * 2.2
        inside = ((r[:, None] - centre_r) / half_r) ** 2 + ((a[None, :] - centre_a) / half_a) ** 2 <= 1
        objects[inside & (objects == 0)] = k + 1
        gain[inside] = contrast * rng.uniform(0.85, 1.15)
    wall_polar = np.zeros((bins, beams), dtype=bool)
    if wall:
        wall_r = 0.93 + 0.03 * np.sin(3.0 * a + rng.uniform(0, 6))
        wall_polar = (r[:, None] > wall_r[None, :]) & (r[:, None] < wall_r[None, :] + 0.025)
        gain[wall_polar] = 1.9
    # Near-field radial streaks (unlabelled, the detector must ignore them).
    streaks = rng.choice(beams, size=max(2, beams // 40), replace=False)
    near = r < 0.1
    for beam in streaks:
        gain[near, max(0, beam - 1) : beam + 2] *= rng.uniform(1.8, 2.6)
    texture = np.exp(0.08 * cv2.GaussianBlur(rng.standard_normal((bins, beams)).astype(np.float32), (0, 0), 4) * 14)
    speckle = rng.gamma(9.0, 1 / 9.0, size=(bins, beams)).astype(np.float32)
    speckle = cv2.GaussianBlur(speckle, (0, 0), 0.6)
    speckle /= speckle.mean()
    polar = (mean * gain * texture * speckle).astype(np.float32)
    image = _to_fan(polar, fan)
    image += rng.normal(0, 3.0, size=image.shape).astype(np.float32)
    image = np.clip(image, 1, 250)
    dropouts = rng.random(image.shape) < 0.0085
    image[dropouts] = 0
    image[~fan.fan_mask] = 0
    object_fan = _to_fan(objects.astype(np.float32), fan, nearest=True).astype(np.int32)
    wall_fan = _to_fan(wall_polar.astype(np.float32), fan, nearest=True) > 0.5
    return RealLikeImage(image=image.astype(np.uint8), objects=object_fan, wall=wall_fan)
