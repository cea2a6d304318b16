"""Extraction as it reads: the streaming native writer, folders of stamped fan images, two sources joined."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from fls3d.cli.app import main
from fls3d.data import Cloud, Dataset, FlsPing, Sonar3DInfo
from fls3d.geometry import FanGeometry
from fls3d.io import DatasetError
from fls3d.io.extract import extract_pair, extract_recording
from fls3d.io.fanfolder import fan_folder_stamps, iter_fan_folder
from fls3d.io.native import NativeStreamWriter, read_native, write_native
from fls3d.io.ros.writer import write_driver_bag
from fls3d.io.waterlinked import read_sonar_recording, write_sonar_recording

START = 1_700_000_000_000_000_000


def _dataset(n_pings: int = 6, n_clouds: int = 3) -> Dataset:
    fan = FanGeometry(height=40, n_beams=32)
    rng = np.random.default_rng(1)
    pings = []
    for k in range(n_pings):
        image = rng.integers(0, 256, size=fan.shape, dtype=np.uint8)
        image[~fan.fan_mask] = 0
        pings.append(FlsPing(stamp_ns=START + k * 100_000_000, image=image))
    clouds = []
    for k in range(n_clouds):
        points = rng.normal(size=(30, 3)).astype(np.float32) + np.array([4.0, 0.0, 0.5], dtype=np.float32)
        clouds.append(Cloud(stamp_ns=START + 10_000_000 + k * 200_000_000, points=points))
    return Dataset(fan=fan, pings=pings, clouds=clouds)


def test_the_stream_writer_writes_what_write_native_writes(tmp_path: Path) -> None:
    data = _dataset()
    with NativeStreamWriter(tmp_path / "stream") as writer:
        # out of order and interleaved, as bags deliver them
        for ping in reversed(data.pings):
            writer.add_ping(ping)
        for cloud in data.clouds:
            writer.add_cloud(cloud)
        writer.finish(fan=data.fan, sonar3d=data.sonar3d, provenance={"source": "test"})
    write_native(data, tmp_path / "whole")
    streamed, whole = read_native(tmp_path / "stream"), read_native(tmp_path / "whole")
    assert streamed.fan == whole.fan
    for a, b in zip(streamed.pings, whole.pings, strict=True):
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.image, b.image)
    for c, d in zip(streamed.clouds, whole.clouds, strict=True):
        np.testing.assert_array_equal(c.points, d.points)
    with pytest.raises(DatasetError, match="without finish"), NativeStreamWriter(tmp_path / "unfinished") as writer:
        writer.add_ping(data.pings[0])
    assert not (tmp_path / "unfinished").exists()
    small = dataclasses.replace(data.pings[1], image=np.zeros((5, 5), np.uint8))
    with NativeStreamWriter(tmp_path / "sizes") as writer:
        writer.add_ping(data.pings[0])
        with pytest.raises(DatasetError, match="the first was"):
            writer.add_ping(small)
        writer.add_cloud(data.clouds[0])
        writer.finish(fan=data.fan, sonar3d=data.sonar3d, provenance={})
    assert len(read_native(tmp_path / "sizes").pings) == 1


def _folder(tmp_path: Path, data: Dataset, *, csv: bool) -> Path:
    folder = tmp_path / ("csv_fans" if csv else "named_fans")
    folder.mkdir()
    rows = ["file,stamp_ns"]
    for k, ping in enumerate(data.pings):
        name = f"img{k}.png" if csv else f"fls_{ping.stamp_ns}.png"
        cv2.imwrite(str(folder / name), ping.image)
        rows.append(f"{name},{ping.stamp_ns}")
    if csv:
        (folder / "stamps.csv").write_text("\n".join(rows) + "\n")
    return folder


@pytest.mark.parametrize("csv", [False, True])
def test_a_folder_of_stamped_fans_joins_a_sonar_recording(tmp_path: Path, csv: bool) -> None:
    data = _dataset()
    folder = _folder(tmp_path, data, csv=csv)
    assert [stamp for stamp, _ in fan_folder_stamps(folder)] == [p.stamp_ns for p in data.pings]
    sonar = write_sonar_recording(data.clouds, tmp_path / "clouds.sonar")
    summary = extract_pair(folder, sonar, tmp_path / "out", time_offset_s=0.0, options=None)
    assert (summary.n_pings, summary.n_clouds, summary.n_pairs) == (6, 3, 3)
    back = read_native(tmp_path / "out")
    for a, b in zip(back.pings, data.pings, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
    reference = read_sonar_recording(sonar)
    for c, d in zip(back.clouds, reference.clouds, strict=True):
        np.testing.assert_array_equal(c.points, d.points)
    assert back.provenance["cloud_convention"]["frame"] == "FRD"
    assert any("no range scale" in w for w in back.provenance["warnings"])


def test_fan_folder_errors_name_the_file(tmp_path: Path) -> None:
    folder = tmp_path / "fans"
    folder.mkdir()
    cv2.imwrite(str(folder / "snapshot.png"), np.zeros((4, 4), np.uint8))
    with pytest.raises(DatasetError, match=r"snapshot\.png: no stamp in the file name"):
        list(iter_fan_folder(folder))
    (folder / "stamps.csv").write_text("file,stamp_ns\nsnapshot.png,soon\n")
    with pytest.raises(DatasetError, match=r"stamps\.csv line 2: stamp_ns must be an integer"):
        fan_folder_stamps(folder)
    (folder / "stamps.csv").write_text("file,stamp_ns\nmissing.png,1\n")
    with pytest.raises(DatasetError, match=r"missing\.png' not found"):
        fan_folder_stamps(folder)


def test_a_cloud_bag_and_an_fls_bag_join_with_a_time_offset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = _dataset()
    fls_bag = write_driver_bag(dataclasses.replace(data, clouds=[]), tmp_path / "fls", fls_style="image")
    shifted = [dataclasses.replace(c, stamp_ns=c.stamp_ns - 5_000_000_000) for c in data.clouds]
    cloud_bag = write_driver_bag(
        Dataset(fan=data.fan, pings=[], clouds=shifted), tmp_path / "clouds", cloud_frame="sonar_link"
    )
    out = tmp_path / "joined"
    args = ["extract", "--fls", str(fls_bag), "--cloud", str(cloud_bag), "--out", str(out), "--range-max", "6"]
    assert main(args) == 2
    assert "do not overlap in time" in capsys.readouterr().err
    assert main([*args, "--time-offset", "5"]) == 0
    printed = capsys.readouterr().out
    assert "3 clouds paired" in printed
    assert "cloud frame: FRD" in printed
    back = read_native(out)
    assert [c.stamp_ns for c in back.clouds] == [c.stamp_ns for c in data.clouds]
    assert back.provenance["time_offset_applied_s"] == 5.0
    assert main(["extract", str(fls_bag), "--fls", str(fls_bag), "--cloud", str(cloud_bag), "--out", str(out)]) == 2


def test_extract_recording_streams_a_sonar_file(tmp_path: Path) -> None:
    data = _dataset()
    sonar = write_sonar_recording(data.clouds, tmp_path / "c.sonar", info=Sonar3DInfo())
    summary = extract_recording(sonar, tmp_path / "out")
    assert summary.n_clouds == 3
    back = read_native(tmp_path / "out")
    assert back.pings == []
    assert back.sonar3d.width == Sonar3DInfo().width
