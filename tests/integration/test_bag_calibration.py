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
