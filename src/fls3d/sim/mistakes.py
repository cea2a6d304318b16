"""Recordings as a user's setup mistake would leave them, for the verdict's tests and benchmarks.

``redrawn_with_hfov`` re-draws a dataset's fan images as ``extract --fls-hfov`` would with a wrong aperture.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fls3d.data import Dataset
from fls3d.geometry import FanGeometry

__all__ = ["redrawn_with_hfov"]


def redrawn_with_hfov(data: Dataset, stated: float) -> Dataset:
    """``data`` with its images re-drawn for a stated horizontal aperture of ``stated`` radians.

    The true fan's beams spread over ``stated``: each stated azimuth ``a`` shows the true azimuth
    ``a * true / stated`` (nearest pixel); pixels outside the true fan are 0. The fan geometry becomes the stated
    one (height, range, vertical aperture, beams and minimum range kept) and the truth is dropped, because it no
    longer describes the re-drawn images.
    """
    true_fan = data.fan
    fan = FanGeometry(
        height=true_fan.height,
        range_max=true_fan.range_max,
        hfov=stated,
        vfov=true_fan.vfov,
        n_beams=true_fan.n_beams,
        range_min=true_fan.range_min,
    )
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    u, v = true_fan.polar_to_pixel(r, a * true_fan.hfov / stated)
    col = np.clip(np.floor(u).astype(np.intp), 0, true_fan.w - 1)
    row = np.clip(np.floor(v).astype(np.intp), 0, true_fan.height - 1)
    inside = fan.fan_mask & true_fan.contains_pixel(u, v)
    pings = []
    for ping in data.pings:
        image = ping.image[row, col]
        image[~inside] = 0
        pings.append(dataclasses.replace(ping, image=np.ascontiguousarray(image)))
    return dataclasses.replace(data, fan=fan, pings=pings, truth=None)
