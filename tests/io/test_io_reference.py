"""Paper snapshots: the authors' layout (mirrored BGR, pickled clouds, Z-order corners) read and written."""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
import pytest

from fls3d.io import DatasetError, read_snapshot, write_snapshot


def object_array(arrays) -> np.ndarray:
    array = np.empty(len(arrays), dtype=object)
    for index, element in enumerate(arrays):
        array[index] = element
    return array


@pytest.fixture
def authors_snapshot(tmp_path):
    """A snapshot made the way the released data is, independently of write_snapshot."""
    rng = np.random.default_rng(7)
    root = tmp_path / "snapshot_0001"
    root.mkdir()
    grey = rng.integers(0, 256, size=(4, 40, 64), dtype=np.uint8)
    grey[:, :, :5] = 255  # a bright port edge: mirrored in the file
    bgr = np.stack([cv2.cvtColor(image[:, ::-1], cv2.COLOR_GRAY2BGR) for image in grey])
    np.save(root / "sonar.npy", bgr)
    np.save(root / "sonar_times.npy", np.arange(4, dtype=np.int64) * 100_000_000 + 10**18)
    clouds = [rng.normal(size=(n, 3)) for n in (7, 0, 12)]
    clouds[2][3] = np.nan
    np.save(root / "points.npy", object_array(clouds), allow_pickle=True)
    np.save(root / "points_times.npy", np.array([0, 170, 320], dtype=np.int64) * 1_000_000 + 10**18)
    np.save(root / "camera.npy", np.zeros(1))
    np.save(root / "camera_times.npy", np.zeros(1, dtype=np.int64))
    uv_z = [[10, 5], [20, 5], [10, 15], [20, 15]]  # Z order: top-left, top-right, bottom-left, bottom-right
    xyz_z = [[1, 0, 0], [1, 1, 0], [2, 0, 0], [2, 1, 0]]
    (root / "correspondences.json").write_text(
        json.dumps([{"points_frame": 2, "sonar_frame": 3, "fls_uv": uv_z, "pcl_points": xyz_z}])
    )
    return root, grey, clouds


def test_reads_the_authors_layout(authors_snapshot):
    root, grey, clouds = authors_snapshot
    dataset = read_snapshot(root)
    assert dataset.kind == "paper"
    assert dataset.source == root
    assert dataset.fan.shape == (40, 64)
    assert dataset.fan.range_max == 6.0
    assert math.isclose(dataset.fan.hfov, math.radians(130))
    assert len(dataset.pings) == 4
    for ping, image in zip(dataset.pings, grey, strict=True):
        np.testing.assert_array_equal(ping.image, image)
    assert np.all(dataset.pings[0].image[:, :5] == 255)
    assert [len(cloud) for cloud in dataset.clouds] == [7, 0, 11]
    assert dataset.clouds[2].dropped_nonfinite == 1
    assert dataset.clouds[0].points.dtype == np.float32
    np.testing.assert_array_equal(dataset.clouds[0].points, clouds[0].astype(np.float32))
    label = dataset.corner_labels[0]
    assert (label.cloud_index, label.fls_index) == (2, 3)
    # Polygon order: top-left, top-right, bottom-right, bottom-left.
    np.testing.assert_array_equal(label.fls_uv, [[10, 5], [20, 5], [20, 15], [10, 15]])
    np.testing.assert_array_equal(label.points, [[1, 0, 0], [1, 1, 0], [2, 1, 0], [2, 0, 0]])
    assert [frame.fls_index for frame in dataset.frames()] == [0, 2, 3]
    assert dataset.provenance["camera"] == "present"


def test_display_range_and_aperture_are_arguments(authors_snapshot):
    root, _, _ = authors_snapshot
    dataset = read_snapshot(root / "sonar.npy", range_max=10.0, hfov=math.radians(90))
    assert dataset.fan.range_max == 10.0
    assert dataset.fan.hfov == math.radians(90)
    with pytest.raises(DatasetError, match="snapshot_0001: fan range_max must be a positive"):
        read_snapshot(root, range_max=-1.0)


def test_grey_images_and_plain_point_stack(authors_snapshot):
    root, grey, _ = authors_snapshot
    np.save(root / "sonar.npy", grey[:, :, ::-1])
    stack = np.arange(3 * 5 * 3, dtype=np.float64).reshape(3, 5, 3)
    np.save(root / "points.npy", stack)
    dataset = read_snapshot(root)
    np.testing.assert_array_equal(dataset.pings[1].image, grey[1])
    np.testing.assert_array_equal(dataset.clouds[2].points, stack[2].astype(np.float32))


def test_write_then_read_round_trip(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False)
    target = write_snapshot(dataset, tmp_path / "snapshot_0002")
    sonar = np.load(target / "sonar.npy")
    assert sonar.shape == (6, *dataset.fan.shape, 3)
    assert sonar.dtype == np.uint8
    np.testing.assert_array_equal(sonar[0, :, :, 1], dataset.pings[0].image[:, ::-1])
    entries = json.loads((target / "correspondences.json").read_text())
    np.testing.assert_array_equal(entries[0]["fls_uv"], dataset.corner_labels[0].fls_uv[[0, 1, 3, 2]])
    read = read_snapshot(target, range_max=dataset.fan.range_max, hfov=dataset.fan.hfov)
    assert read.fan.shape == dataset.fan.shape
    for got, want in zip(read.pings, dataset.pings, strict=True):
        assert got.stamp_ns == want.stamp_ns
        np.testing.assert_array_equal(got.image, want.image)
    for got_cloud, want_cloud in zip(read.clouds, dataset.clouds, strict=True):
        assert got_cloud.stamp_ns == want_cloud.stamp_ns
        assert got_cloud.points.tobytes() == want_cloud.points.tobytes()
    np.testing.assert_array_equal(read.corner_labels[0].fls_uv, dataset.corner_labels[0].fls_uv)
    np.testing.assert_array_equal(read.corner_labels[0].points, dataset.corner_labels[0].points)
    assert read.provenance["camera"] == "absent"


def test_write_refuses_existing_and_invalid(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False)
    target = write_snapshot(dataset, tmp_path / "s")
    with pytest.raises(DatasetError, match="not empty"):
        write_snapshot(dataset, target)
    write_snapshot(dataset, target, overwrite=True)
    dataset.clouds[1].points[0, 0] = np.nan
    with pytest.raises(DatasetError, match="cloud 1 holds non-finite points"):
        write_snapshot(dataset, tmp_path / "t")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


@pytest.mark.parametrize(
    ("name", "array", "message"),
    [
        ("sonar_times.npy", np.arange(3, dtype=np.int64), r"sonar_times\.npy: holds 3 stamps but sonar\.npy holds 4"),
        (
            "points_times.npy",
            np.arange(4, dtype=np.int64),
            r"points_times\.npy: holds 4 stamps but points\.npy holds 3",
        ),
        ("sonar_times.npy", np.arange(4, dtype=np.float64), r"sonar_times\.npy: expected a 1-D integer array"),
        ("sonar_times.npy", np.array([3, 2, 1, 0], dtype=np.int64), r"sonar_times\.npy: FLS images timestamps are not"),
        ("points_times.npy", np.array([5, 1, 9], dtype=np.int64), r"points_times\.npy: 3D-sonar clouds timestamps"),
        ("sonar.npy", np.zeros((4, 40, 64, 3), dtype=np.uint16), r"sonar\.npy: expected uint8 images, got uint16"),
        ("sonar.npy", np.zeros((4, 40), dtype=np.uint8), r"sonar\.npy: expected \(K, H, W, 3\) BGR"),
        ("points.npy", np.zeros((3, 4)), r"points\.npy: expected an object array"),
        # stamps in seconds: the 10 Hz pings of one second share a stamp, and the message says why
        (
            "sonar_times.npy",
            np.array([1_700_000_000] * 3 + [1_700_000_001], dtype=np.int64),
            r"sonar_times\.npy: FLS images stamp 1700000000 ns appears twice .*they look like seconds",
        ),
        # clouds in millimetres: every point kilometres away, outside any fan
        (
            "points.npy",
            object_array([np.full((5, 3), 2000.0), np.full((4, 3), 2500.0), np.full((6, 3), 3000.0)]),
            r"points\.npy: cloud 0: the points lie a median 3464\.1 m from the sonar, .* in millimetres",
        ),
    ],
)
def test_inconsistent_files(authors_snapshot, name, array, message):
    root, _, _ = authors_snapshot
    np.save(root / name, array)
    with pytest.raises(DatasetError, match=message):
        read_snapshot(root)


@pytest.mark.parametrize("name", ["sonar.npy", "sonar_times.npy", "points.npy", "points_times.npy"])
def test_missing_required_file(authors_snapshot, name):
    root, _, _ = authors_snapshot
    (root / name).unlink()
    with pytest.raises(DatasetError, match=rf"{name.replace('.', '[.]')}: file not found"):
        read_snapshot(root)


def test_bad_correspondences(authors_snapshot):
    root, _, _ = authors_snapshot
    entry = {"points_frame": 3, "sonar_frame": 0, "fls_uv": [[0, 0]] * 4, "pcl_points": [[0, 0, 0]] * 4}
    (root / "correspondences.json").write_text(json.dumps([entry]))
    with pytest.raises(DatasetError, match=r"correspondences\.json: label 0: points_frame 3 is outside the 3"):
        read_snapshot(root)
    (root / "correspondences.json").write_text("{oops")
    with pytest.raises(DatasetError, match=r"correspondences\.json: not valid JSON"):
        read_snapshot(root)
    (root / "correspondences.json").write_text(json.dumps({"points_frame": 1}))
    with pytest.raises(DatasetError, match=r"correspondences\.json: expected a list of corner labels"):
        read_snapshot(root)


def test_all_empty_clouds_are_refused(authors_snapshot):
    root, _, _ = authors_snapshot
    np.save(
        root / "points.npy",
        object_array([np.zeros((0, 3)), np.full((2, 3), np.nan), np.zeros((0, 3))]),
        allow_pickle=True,
    )
    with pytest.raises(DatasetError, match=r"points\.npy: all 3 3D-sonar clouds are empty \(2 non-finite"):
        read_snapshot(root)


class Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_malicious_points_file_is_refused(authors_snapshot):
    root, _, _ = authors_snapshot
    marker = root / "pwned"
    np.save(root / "points.npy", object_array([np.zeros((1, 3)), Payload(marker), np.zeros((1, 3))]), allow_pickle=True)
    with pytest.raises(DatasetError, match=r"points\.npy: refused to unpickle the global"):
        read_snapshot(root)
    assert not marker.exists()
