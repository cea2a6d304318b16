"""A simulated recording written into every bag flavour extracts and calibrates exactly as the native dataset."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from fls3d.calib import calibrate_dataset
from fls3d.data import Dataset
from fls3d.io.detect import read_dataset
from fls3d.io.native import write_native
from fls3d.sim import SimConfig, simulate

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "io"))
from _bagfixtures import bag_path, write_dataset_bag


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Dataset, Path]:
    directory = tmp_path_factory.mktemp("bagcal")
    data = simulate(SimConfig(seed=21, frames=6, world="clean"))
    write_native(data, directory / "native")
    return read_dataset(directory / "native"), directory


@pytest.fixture(scope="module")
def native_estimate(recording: tuple[Dataset, Path]) -> np.ndarray:
    return calibrate_dataset(recording[0]).calibration.as_array()


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_bag_extracts_and_calibrates_like_the_native_dataset(
    recording: tuple[Dataset, Path], native_estimate: np.ndarray, kind: str
) -> None:
    native, directory = recording
    path = bag_path(directory, f"sim_{kind}", kind)  # type: ignore[arg-type]
    write_dataset_bag(native, path, kind=kind)  # type: ignore[arg-type]
    extracted = read_dataset(path, range_max=native.fan.range_max)
    assert extracted.kind == "bag"
    assert extracted.fan.shape == native.fan.shape
    assert [p.stamp_ns for p in extracted.pings] == [p.stamp_ns for p in native.pings]
    assert [c.stamp_ns for c in extracted.clouds] == [c.stamp_ns for c in native.clouds]
    for got, want in zip(extracted.pings, native.pings, strict=True):
        np.testing.assert_array_equal(got.image, want.image)
    for got_cloud, want_cloud in zip(extracted.clouds, native.clouds, strict=True):
        np.testing.assert_array_equal(got_cloud.points, want_cloud.points)
    estimate = calibrate_dataset(extracted).calibration.as_array()
    np.testing.assert_array_equal(estimate, native_estimate)


def test_info_and_calibrate_read_a_bag_directly(
    recording: tuple[Dataset, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from fls3d.cli.app import main

    native, directory = recording
    path = bag_path(directory, "cli_mcap", "mcap")
    write_dataset_bag(native, path, kind="mcap")
    assert main(["info", str(path), "--range-max", "6"]) == 0
    shown = capsys.readouterr().out
    assert "(bag)" in shown
    assert f"{len(native.clouds)} clouds" in shown
    out = tmp_path / "cal"
    assert main(["calibrate", str(path), "--range-max", "6", "--out", str(out), "--overlays", "0"]) == 0
    assert (out / "calibration.toml").read_text().startswith("[calibration_params]\n")


DRIVER_BAGS = [
    # (a) ROS 1, the APL driver's acoustic_msgs with beam_count 0, Water Linked cloud under sonar_link
    ("ros1", "legacy-projected", "sonar_link", "/sonar/points"),
    # (b) ROS 2 mcap, marine_acoustic_msgs, Water Linked cloud under sonar_frame on /sonar_point_cloud
    ("mcap", "projected", "sonar_frame", "/sonar_point_cloud"),
    # (c) ROS 2 mcap, a drawn sensor_msgs/Image fan
    ("mcap", "image", "sonar_frame", "/sonar_point_cloud"),
]


@pytest.mark.parametrize(("flavour", "style", "cloud_frame", "cloud_topic"), DRIVER_BAGS)
def test_bags_shaped_like_real_drivers_calibrate_without_flags(
    recording: tuple[Dataset, Path],
    native_estimate: np.ndarray,
    flavour: str,
    style: str,
    cloud_frame: str,
    cloud_topic: str,
) -> None:
    from fls3d.io.ros.writer import write_driver_bag

    native, directory = recording
    path = directory / (f"driver_{style}.bag" if flavour == "ros1" else f"driver_{style}_{flavour}")
    write_driver_bag(
        native,
        path,
        flavour=flavour,
        fls_style=style,
        cloud_frame=cloud_frame,
        cloud_topic=cloud_topic,  # type: ignore[arg-type]
    )
    # No convention flag: only the display range of a drawn fan (it carries none) is given.
    extracted = read_dataset(path, range_max=native.fan.range_max if style == "image" else None)
    assert extracted.provenance["cloud_convention"]["frame"] == "FRD"
    for got, want in zip(extracted.clouds, native.clouds, strict=True):
        np.testing.assert_array_equal(got.points, want.points)
    assert extracted.fan.shape == native.fan.shape
    assert extracted.fan.range_max == pytest.approx(native.fan.range_max, rel=1e-6)
    assert extracted.fan.hfov == pytest.approx(native.fan.hfov, rel=1e-6)
    estimate = calibrate_dataset(extracted).calibration.as_array()
    assert native.truth is not None
    truth = native.truth.calibration.as_array()
    native_error = np.abs(native_estimate - truth)
    error = np.abs(estimate - truth)
    # As accurate as the native layout: within its own error plus 5 mm, 0.25 deg, 1 % in the scales.
    assert np.all(error <= native_error + np.array([0.005, np.radians(0.25), 0.01, 0.01])), (estimate, truth)
