"""Water Linked Sonar 3D-15 recordings: the real 6-ping ship-hull recording, the FRD conversion, bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import wlsonar
import wlsonar.range_image_protocol as rip

from fls3d.cli.app import main
from fls3d.data import Dataset
from fls3d.io import DatasetError
from fls3d.io.native import read_native, write_native
from fls3d.io.waterlinked import (
    MODEL_NAME,
    is_sonar_recording,
    range_image_to_points,
    read_range_images,
    read_sonar_recording,
)

RECORDING = Path(__file__).resolve().parents[1] / "data" / "waterlinked" / "ship_short.sonar"


@pytest.fixture(scope="module")
def ship() -> Dataset:
    return read_sonar_recording(RECORDING)


def test_the_ship_recording_has_the_expected_scene(ship: Dataset) -> None:
    assert is_sonar_recording(RECORDING)
    assert len(ship.clouds) == 6
    assert ship.pings == []
    assert ship.kind == "sonar"
    info = ship.sonar3d
    assert info.model == MODEL_NAME
    assert (info.width, info.height) == (256, 64)
    assert math.degrees(info.hfov) == pytest.approx(90.0)
    assert math.degrees(info.vfov) == pytest.approx(40.0)
    for cloud in ship.clouds:
        assert 9_500 <= len(cloud) <= 11_500  # about 10 k returns per ping
        points = cloud.points.astype(np.float64)
        distance = np.linalg.norm(points, axis=1)
        assert 1.6 < distance.min() < 2.0
        assert distance.max() < 12.7
        azimuth = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
        elevation = np.degrees(np.arcsin(points[:, 2] / distance))
        assert azimuth.min() >= -45.001
        assert azimuth.max() <= 45.001
        assert azimuth.max() - azimuth.min() > 89.0
        assert elevation.min() >= -20.001
        assert elevation.max() <= 20.001
        assert elevation.max() - elevation.min() > 39.0
        assert cloud.intensity is not None
        assert cloud.intensity.shape == (len(cloud),)
        assert cloud.intensity.min() >= 1
        assert cloud.intensity.max() <= 255
    everything = np.concatenate([np.linalg.norm(c.points, axis=1) for c in ship.clouds])
    assert everything.min() == pytest.approx(1.73, abs=0.01)
    assert everything.max() == pytest.approx(12.57, abs=0.01)
    stamps = ship.cloud_stamps_ns
    assert np.all(np.diff(stamps) > 0)
    assert np.median(np.diff(stamps)) / 1e9 == pytest.approx(1 / 6, rel=0.05)


def test_points_match_the_vendor_formula_with_z_flipped(ship: Dataset) -> None:
    with open(RECORDING, "rb") as handle:
        first = rip.unpack(handle, max_packet_size=1 << 24)
    assert isinstance(first, rip.RangeImage)
    vendor = np.array([p for p in wlsonar.range_image_to_xyz(first) if p is not None], dtype=np.float64)
    ours = ship.clouds[0].points.astype(np.float64)
    assert ours.shape == vendor.shape
    np.testing.assert_allclose(ours, vendor * [1.0, 1.0, -1.0], atol=2e-5)


def test_frd_orientation_of_the_raster() -> None:
    # Top row, left column is up and to port; bottom row, right column is down and to starboard.
    distances = np.zeros((5, 7), dtype=np.float32)
    distances[0, 0] = 2.0
    distances[4, 6] = 3.0
    points, pixels = range_image_to_points(distances, fov_h=math.radians(90), fov_v=math.radians(40))
    assert pixels.tolist() == [0, 34]
    top_left, bottom_right = points.astype(np.float64)
    assert top_left[1] < 0  # port
    assert top_left[2] < 0  # up
    assert bottom_right[1] > 0  # starboard
    assert bottom_right[2] > 0  # down
    expected = 2.0 * np.array(
        [
            math.cos(math.radians(-20)) * math.cos(math.radians(-45)),
            math.cos(math.radians(-20)) * math.sin(math.radians(-45)),
            math.sin(math.radians(-20)),
        ]
    )
    np.testing.assert_allclose(top_left, expected, atol=1e-6)
    with pytest.raises(DatasetError, match="2 x 2"):
        range_image_to_points(np.zeros((1, 5)), fov_h=1.0, fov_v=0.5)
    with pytest.raises(DatasetError, match="fov_v"):
        range_image_to_points(np.zeros((3, 5)), fov_h=1.0, fov_v=4.0)


def test_packets_are_counted_and_strength_matched() -> None:
    frames, counts = read_range_images(RECORDING)
    assert counts == {"range_images": 6, "strength_images": 6, "other_bitmaps": 0, "imu_batches": 0, "unknown": 0}
    assert all(frame.strength is not None for frame in frames)
    assert [frame.sequence_id for frame in frames] == list(range(4448, 4454))


def test_a_cloud_only_dataset_round_trips_through_the_native_layout(ship: Dataset, tmp_path: Path) -> None:
    write_native(ship, tmp_path / "ship")
    back = read_native(tmp_path / "ship")
    assert back.pings == []
    assert back.frames() == []
    assert back.sonar3d == ship.sonar3d
    for a, b in zip(back.clouds, ship.clouds, strict=True):
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.intensity, b.intensity)


def test_cli_extract_turns_a_recording_into_a_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ship"
    assert main(["extract", str(RECORDING), "--out", str(out)]) == 0
    assert "0 FLS images, 6 clouds" in capsys.readouterr().out
    assert len(read_native(out).clouds) == 6


def test_truncated_recording_names_the_packet(tmp_path: Path) -> None:
    data = RECORDING.read_bytes()
    cut = tmp_path / "cut.sonar"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"cut\.sonar: damaged or truncated: packet \d+ at byte \d+"):
        read_sonar_recording(cut)
    corrupt = tmp_path / "corrupt.sonar"
    corrupt.write_bytes(data[:100] + bytes([data[100] ^ 0xFF]) + data[101:])
    with pytest.raises(DatasetError, match=r"corrupt\.sonar: .*CRC mismatch"):
        read_sonar_recording(corrupt)


def test_foreign_and_missing_files_are_refused(tmp_path: Path) -> None:
    foreign = tmp_path / "notes.sonar"
    foreign.write_text("hello, this is not a sonar recording")
    assert not is_sonar_recording(foreign)
    with pytest.raises(DatasetError, match=r"notes\.sonar: not a Range Image Protocol recording"):
        read_sonar_recording(foreign)
    with pytest.raises(DatasetError, match="file not found"):
        read_sonar_recording(tmp_path / "missing.sonar")
    empty = tmp_path / "empty.sonar"
    empty.write_bytes(b"")
    with pytest.raises(DatasetError, match="no range images"):
        read_sonar_recording(empty)
