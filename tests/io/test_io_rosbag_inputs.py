"""Bags as broken recordings leave them (session 10, docs/design/io.md): a topic recorded with no message, clouds
that are all NaN, clouds in millimetres. Each gets a DatasetError naming the bag, the topic and the problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _bagfixtures import _BagWriter

from fls3d.data import Cloud, Dataset, FlsPing
from fls3d.geometry import FanGeometry
from fls3d.io import DatasetError, read_dataset
from fls3d.io.extract import extract_recording
from fls3d.io.ros.writer import write_driver_bag
from fls3d.io.rosbag import PROJECTED_SONAR_TYPE, BagReadOptions


def _dataset(points: list[np.ndarray]) -> Dataset:
    fan = FanGeometry(height=30, n_beams=16, hfov=np.radians(90.0))
    rng = np.random.default_rng(1)
    pings = []
    for k in range(4):
        image = rng.integers(0, 256, size=fan.shape, dtype=np.uint8)
        image[~fan.fan_mask] = 0
        pings.append(FlsPing(stamp_ns=2_000_000_000 + k * 100_000_000, image=image))
    clouds = [
        Cloud(stamp_ns=2_000_000_000 + k * 200_000_000, points=p.astype(np.float32)) for k, p in enumerate(points)
    ]
    return Dataset(fan=fan, pings=pings, clouds=clouds)


def test_a_topic_recorded_without_messages_is_named_as_such(tmp_path: Path) -> None:
    bag = tmp_path / "silent_fls"
    with _BagWriter(bag, "mcap") as writer:
        writer.connections["/oculus/sonar_image"] = writer.writer.add_connection(
            "/oculus/sonar_image", PROJECTED_SONAR_TYPE, typestore=writer.store
        )
    with pytest.raises(DatasetError, match=r"silent_fls: the FLS topic /oculus/sonar_image \(.*\) holds no message"):
        read_dataset(bag)


def test_clouds_that_are_all_nan_are_refused_when_read_and_never_extracted(tmp_path: Path) -> None:
    # Cloud holds finite points only, so the bag is written from finite clouds and its bytes poisoned:
    # write_driver_bag stores each point as float32 x, y, z (then intensity) in 16 bytes
    finite = _dataset([np.ones((5, 3)), np.ones((5, 3))])
    bag = write_driver_bag(finite, tmp_path / "nan_clouds")
    mcap = next(bag.glob("*.mcap"))
    raw = mcap.read_bytes()
    one = np.float32(1.0).tobytes()
    mcap.write_bytes(raw.replace(one * 3, np.float32(np.nan).tobytes() * 3))
    with pytest.raises(DatasetError, match=r"nan_clouds: /sonar_point_cloud: all 2 3D-sonar clouds are empty \(10 non"):
        read_dataset(bag)
    out = tmp_path / "extracted"
    with pytest.raises(DatasetError, match=r"extracted: all 2 3D-sonar clouds are empty \(10 non-finite points"):
        extract_recording(bag, out, options=BagReadOptions())
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bag]


def test_a_cloud_in_millimetres_is_refused_with_the_hint(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    metres = [rng.uniform(2.0, 12.0, size=(30, 3)) for _ in range(2)]
    assert len(read_dataset(write_driver_bag(_dataset(metres), tmp_path / "m")).clouds) == 2
    millimetres = [p * 1000.0 for p in metres]
    with pytest.raises(
        DatasetError, match=r"mm: /sonar_point_cloud message 0: the points lie a median .* in millimetres"
    ):
        read_dataset(write_driver_bag(_dataset(millimetres), tmp_path / "mm"))


def test_a_cut_bag_directory_gets_the_repair_hint_of_its_storage(tmp_path: Path) -> None:
    # the hint used to follow the path's suffix, so a ROS 2 bag directory (no suffix) got none
    bag = write_driver_bag(_dataset([np.ones((5, 3))]), tmp_path / "run_2026")
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(DatasetError, match=r"run_2026: cannot open the bag .* salvaged with `mcap recover`\.$"):
        read_dataset(bag)
