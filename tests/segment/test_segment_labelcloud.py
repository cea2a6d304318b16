"""labelCloud centroid-format boxes to per-point labels."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.segment import SegmentError, labels_from_boxes, parse_labelcloud


def _document(rotation_z: float) -> dict[str, object]:
    return {
        "folder": "clouds",
        "filename": "000003.ply",
        "path": "clouds/000003.ply",
        "objects": [
            {
                "name": "cinderblock",
                "centroid": {"x": 2.0, "y": 0.0, "z": 0.5},
                "dimensions": {"length": 0.4, "width": 0.2, "height": 0.2},
                "rotations": {"x": 0, "y": 0, "z": rotation_z},
            }
        ],
    }


def test_points_inside_a_rotated_box_are_object() -> None:
    points = np.array([[2.15, 0.0, 0.5], [2.0, 0.15, 0.5], [2.0, 0.0, 0.65], [3.0, 0.0, 0.5]])
    unrotated = labels_from_boxes(points, parse_labelcloud(_document(0.0)))
    np.testing.assert_array_equal(unrotated, [1, 0, 0, 0])
    # 90 degrees about z: the 0.4 m length now runs along y.
    rotated = labels_from_boxes(points, parse_labelcloud(_document(90.0)))
    np.testing.assert_array_equal(rotated, [0, 1, 0, 0])
    radians = labels_from_boxes(points, parse_labelcloud(_document(np.pi / 2), rotations="radians"))
    np.testing.assert_array_equal(radians, rotated)


def test_class_filter_and_malformed_files() -> None:
    boxes = parse_labelcloud(_document(0.0))
    assert labels_from_boxes(np.array([[2.0, 0.0, 0.5]]), boxes, classes=["rock"]).tolist() == [0]
    with pytest.raises(SegmentError, match="no 'objects' list"):
        parse_labelcloud({"folder": "x"}, source="a.json")
    broken = _document(0.0)
    broken["objects"][0]["dimensions"]["width"] = "wide"  # type: ignore[index]
    with pytest.raises(SegmentError, match=r"a\.json: object 0 dimensions: 'width' must be a finite number"):
        parse_labelcloud(broken, source="a.json")
