"""The one overlay renderer: every layer in its legend colour, crops and enlargement, labels by colour."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.data import PointLabel
from fls3d.features import Crop
from fls3d.report import LABEL_COLOURS_BGR, OVERLAY_COLOURS_BGR, ReportError, draw_overlay


def _square(col: int, row: int, size: int) -> np.ndarray:
    return np.array([[col, row], [col + size, row], [col + size, row + size], [col, row + size]], dtype=np.int32)


def test_layers_are_drawn_in_the_legend_colours() -> None:
    image = np.zeros((200, 300), dtype=np.uint8)
    picture = draw_overlay(
        image,
        fls_contours=[_square(20, 20, 40)],
        cloud_contours=[_square(150, 120, 30)],
        start_contours=[_square(220, 30, 30)],
        points_uv=(np.array([100.5]), np.array([150.5])),
        legend=False,
    )
    assert tuple(picture[150, 100]) == OVERLAY_COLOURS_BGR["points"]
    # contours are anti-aliased: on the line the colour is the layer's within a few levels
    for (row, col), key in (((20, 40), "fls"), ((120, 165), "cloud"), ((30, 235), "start")):
        np.testing.assert_allclose(picture[row, col], OVERLAY_COLOURS_BGR[key], atol=30)


def test_labels_colour_the_points_and_the_crop_enlarges() -> None:
    image = np.full((200, 300), 10, dtype=np.uint8)
    labels = np.array([PointLabel.OBJECT, PointLabel.CLUTTER], dtype=np.uint8)
    crop = Crop(row0=90, col0=90, height=20, width=30)
    picture = draw_overlay(
        image,
        points_uv=(np.array([100.0, 110.0]), np.array([100.0, 105.0])),
        point_labels=labels,
        crop=crop,
        margin_px=10,
        min_height_px=160,
        legend=False,
    )
    assert picture.shape == (160, 200, 3)  # (20 + 2 * 10) rows x (30 + 2 * 10) cols, enlarged 4 times
    assert tuple(picture[(100 - 80) * 4, (100 - 80) * 4]) == LABEL_COLOURS_BGR[PointLabel.OBJECT]
    assert tuple(picture[(105 - 80) * 4, (110 - 80) * 4]) == LABEL_COLOURS_BGR[PointLabel.CLUTTER]


def test_a_malformed_image_is_refused() -> None:
    with pytest.raises(ReportError, match="uint8"):
        draw_overlay(np.zeros((10, 10), dtype=np.float32))
