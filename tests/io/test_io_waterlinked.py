"""Water Linked Sonar 3D-15 recordings: the real 6-ping ship-hull recording, the FRD conversion, bad files."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
import wlsonar
import wlsonar.range_image_protocol as rip

from fls3d.cli.app import main
from fls3d.data import Dataset
from fls3d.io import DatasetError, read_dataset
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


def test_points_match_wlsonar_point_for_point_on_the_real_recording() -> None:
    # The vendor's own conversion (wlsonar.range_image_to_xyz) on every range image of ship_short.sonar, pixel by
    # pixel: the reader keeps the vendor's FRD triple unchanged, in raster order.
    ours = read_sonar_recording(RECORDING)
    vendor_clouds = []
    with open(RECORDING, "rb") as handle:
        while True:
            try:
                message = rip.unpack(handle, max_packet_size=1 << 24)
            except EOFError:
                break
            if isinstance(message, rip.RangeImage):
                stamp = message.header.timestamp.seconds * 1_000_000_000 + message.header.timestamp.nanos
                xyz = [p for p in wlsonar.range_image_to_xyz(message) if p is not None]
                vendor_clouds.append((stamp, np.array(xyz, dtype=np.float64)))
    vendor_clouds.sort(key=lambda item: item[0])
    assert len(vendor_clouds) == len(ours.clouds) == 6
    for (stamp, vendor), cloud in zip(vendor_clouds, ours.clouds, strict=True):
        assert cloud.stamp_ns == stamp
        assert cloud.points.shape == vendor.shape
        np.testing.assert_allclose(cloud.points.astype(np.float64), vendor, atol=1e-3, rtol=0)  # millimetre
    assert ours.provenance["cloud_convention"]["frame"] == "FRD"


def test_the_ship_hull_lies_where_the_vendor_puts_it(ship: Dataset) -> None:
    # Row 0 is the bottom of the view: its points lie below the sonar (positive FRD z), the last row's above.
    frames, _ = read_range_images(RECORDING)
    first = frames[0]
    points, pixels = range_image_to_points(first.distances, fov_h=first.fov_h, fov_v=first.fov_v)
    rows = pixels // first.distances.shape[1]
    low, high = rows < 8, rows >= first.distances.shape[0] - 8
    assert low.any()
    assert high.any()
    assert np.all(points[low, 2] > 0)
    assert np.all(points[high, 2] < 0)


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


def test_a_recording_cut_short_keeps_its_complete_pings_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a recording stopped by a power loss ends inside a packet: the pings before the cut are the recording
    data = RECORDING.read_bytes()
    cut = tmp_path / "cut.sonar"
    cut.write_bytes(data[: len(data) // 2])
    whole, kept = read_sonar_recording(RECORDING), read_sonar_recording(cut)
    assert 0 < len(kept.clouds) < len(whole.clouds)
    for got, want in zip(kept.clouds, whole.clouds, strict=False):
        np.testing.assert_array_equal(got.points, want.points)
    (warning,) = kept.provenance["warnings"]
    assert f"the recording ends inside a packet (the last {len(data) // 2 - 88931} bytes" in warning
    assert f"the {len(kept.clouds)} complete range images before it are kept" in warning
    assert main(["extract", str(cut), "--out", str(tmp_path / "ds")]) == 0
    assert "warning: the recording ends inside a packet" in capsys.readouterr().err
    assert len(read_native(tmp_path / "ds").clouds) == len(kept.clouds)


def test_a_damaged_length_field_mid_file_is_an_error_not_a_cut_recording(tmp_path: Path) -> None:
    # no checksum covers the length field: inflated, it reads on to the end of the file like a cut last packet,
    # but the tail is far longer than any packet, so it is damage, never a recording cut short
    data = bytearray(RECORDING.read_bytes())
    first = struct.unpack("<I", data[4:8])[0]
    second = first + struct.unpack("<I", data[first + 4 : first + 8])[0]  # the third packet's offset
    data[second + 4 : second + 8] = struct.pack("<I", len(data))
    damaged = tmp_path / "damaged.sonar"
    damaged.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=rf"damaged\.sonar: damaged or truncated: packet 2 at byte {second}"):
        read_sonar_recording(damaged)


def test_a_damaged_packet_names_the_packet(tmp_path: Path) -> None:
    data = RECORDING.read_bytes()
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
    with pytest.raises(DatasetError, match=r"empty\.sonar: empty file \(0 bytes\)"):
        read_sonar_recording(empty)


def test_read_dataset_sends_every_sonar_suffix_to_the_recording_reader(tmp_path: Path) -> None:
    # an empty or foreign .sonar is not a "directory" problem: the recording reader names what is wrong
    empty = tmp_path / "empty.sonar"
    empty.write_bytes(b"")
    with pytest.raises(DatasetError, match=r"empty\.sonar: empty file"):
        read_dataset(empty)
    foreign = tmp_path / "capture.sonar"
    foreign.write_bytes(b"\x00\x01junk" * 10)
    with pytest.raises(DatasetError, match=r"capture\.sonar: not a Range Image Protocol recording: packet 0"):
        read_dataset(foreign)
    with pytest.raises(DatasetError, match=r"gone\.sonar: file not found"):
        read_dataset(tmp_path / "gone.sonar")
    (tmp_path / "folder.sonar").mkdir()
    with pytest.raises(DatasetError, match=r"folder\.sonar: a directory, not a recording"):
        read_dataset(tmp_path / "folder.sonar")
