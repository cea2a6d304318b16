"""Native layout: exact round trips, pairing after reading, and every reading error naming its file."""

from __future__ import annotations

import csv
import json
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import plyfile
import pytest
import tomli_w

from fls3d.data import Cloud, Dataset, FlsPing
from fls3d.geometry import FanGeometry
from fls3d.io import DatasetError, read_native, write_native


def assert_same_dataset(read: Dataset, written: Dataset) -> None:
    assert read.fan.shape == written.fan.shape
    assert read.fan.n_beams == written.fan.n_beams
    assert read.fan.range_max == written.fan.range_max
    assert read.fan.range_min == written.fan.range_min
    assert math.isclose(read.fan.hfov, written.fan.hfov, rel_tol=1e-15)
    assert math.isclose(read.fan.vfov, written.fan.vfov, rel_tol=1e-15)
    assert len(read.pings) == len(written.pings)
    for got, want in zip(read.pings, written.pings, strict=True):
        assert got.stamp_ns == want.stamp_ns
        assert got.image.dtype == np.uint8
        np.testing.assert_array_equal(got.image, want.image)
    assert len(read.clouds) == len(written.clouds)
    for got_cloud, want_cloud in zip(read.clouds, written.clouds, strict=True):
        assert got_cloud.stamp_ns == want_cloud.stamp_ns
        assert got_cloud.points.dtype == np.float32
        np.testing.assert_array_equal(got_cloud.points, want_cloud.points)
        for name in ("intensity", "labels"):
            got_field, want_field = getattr(got_cloud, name), getattr(want_cloud, name)
            if want_field is None:
                assert got_field is None
            else:
                np.testing.assert_array_equal(got_field, want_field)
        assert got_cloud.dropped_nonfinite == 0
    assert len(read.corner_labels) == len(written.corner_labels)
    for got_label, want_label in zip(read.corner_labels, written.corner_labels, strict=True):
        assert (got_label.cloud_index, got_label.fls_index) == (want_label.cloud_index, want_label.fls_index)
        np.testing.assert_array_equal(got_label.fls_uv, want_label.fls_uv)
        np.testing.assert_array_equal(got_label.points, want_label.points)


def test_round_trip_is_exact(tmp_path, small_dataset):
    target = write_native(small_dataset, tmp_path / "ds")
    read = read_native(target)
    assert read.kind == "native"
    assert read.source == target
    assert_same_dataset(read, small_dataset)
    assert read.provenance == small_dataset.provenance
    assert read.sonar3d.model == small_dataset.sonar3d.model
    assert read.sonar3d.range_max == 12.5
    assert math.isclose(read.sonar3d.hfov, small_dataset.sonar3d.hfov, rel_tol=1e-15)
    truth, want = read.truth, small_dataset.truth
    assert truth is not None
    assert want is not None
    assert truth.calibration == want.calibration
    assert truth.time_offset_s == want.time_offset_s
    assert truth.geometry_mode == "physical"
    np.testing.assert_array_equal(truth.sonar3d_to_fls, want.sonar3d_to_fls)
    np.testing.assert_array_equal(truth.cloud_poses, want.cloud_poses)
    np.testing.assert_array_equal(truth.fls_poses, want.fls_poses)
    assert truth.settings == want.settings
    assert truth.settings["noise"]["dropout"] is None


def test_round_trip_without_optional_parts(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False, labels=False, n_pings=0)
    read = read_native(write_native(dataset, tmp_path / "cloud_only"))
    assert_same_dataset(read, dataset)
    assert read.truth is None
    assert not (tmp_path / "cloud_only" / "labels.json").exists()
    assert not (tmp_path / "cloud_only" / "truth").exists()


def test_files_follow_the_documented_layout(tmp_path, small_dataset):
    target = write_native(small_dataset, tmp_path / "ds")
    document = tomllib.loads((target / "dataset.toml").read_text())
    assert document["format"]["version"] == 1
    assert document["fls"]["height"] == 120
    assert document["fls"]["hfov_deg"] == pytest.approx(130.0)
    assert document["truth"]["radius_scale"] == small_dataset.truth.calibration.s_r
    assert np.shape(document["truth"]["sonar3d_to_fls"]) == (4, 4)
    with open(target / "frames.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [int(row["index"]) for row in rows] == list(range(len(rows)))
    # One message per row, sorted by stamp across both streams.
    assert all(bool(row["fls_file"]) != bool(row["cloud_file"]) for row in rows)
    stamps = [int(row["fls_stamp_ns"] or row["cloud_stamp_ns"]) for row in rows]
    assert stamps == sorted(stamps)
    assert rows[0]["fls_file"] == "fls/000000.png"
    assert sum(bool(row["cloud_file"]) for row in rows) == 3
    labels = json.loads((target / "labels.json").read_text())
    assert labels["order"] == "polygon"
    assert labels["version"] == 1
    assert labels["labels"][0]["points_frame"] == 2
    with np.load(target / "truth" / "poses.npz", allow_pickle=False) as poses:
        assert poses["cloud_poses"].shape == (3, 4, 4)
    png = cv2.imread(str(target / "fls" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint8
    assert png.shape == (120, 218)
    assert not list(tmp_path.glob("*.partial-*"))


def test_pairing_two_rates_after_reading(tmp_path, make_dataset):
    dataset = make_dataset(n_pings=20, n_clouds=8, extras=False, truth=False, labels=False)
    read = read_native(write_native(dataset, tmp_path / "ds"))
    frames = read.frames()
    assert [frame.index for frame in frames] == list(range(8))
    # Clouds at 4 Hz starting 30 ms after the first 10 Hz ping pair with ping round(2.5 m + 0.3).
    for frame in frames:
        expected = int(np.argmin(np.abs(read.fls_stamps_ns - frame.cloud.stamp_ns)))
        assert frame.fls_index == expected
        assert frame.gap_ns == read.pings[expected].stamp_ns - frame.cloud.stamp_ns
    assert len(read.frames(max_gap_s=0.025)) < len(frames)


def test_rows_with_both_streams_are_accepted(tmp_path, make_dataset):
    dataset = make_dataset(n_pings=3, n_clouds=3, extras=False, truth=False, labels=False)
    # Paired by hand: each ping 5 ms before its cloud.
    dataset.pings = [
        FlsPing(stamp_ns=cloud.stamp_ns - 5_000_000, image=ping.image)
        for ping, cloud in zip(dataset.pings, dataset.clouds, strict=True)
    ]
    target = write_native(dataset, tmp_path / "ds")
    lines = ["index,fls_file,fls_stamp_ns,cloud_file,cloud_stamp_ns"]
    for k in range(3):
        fls_stamp, cloud_stamp = dataset.pings[k].stamp_ns, dataset.clouds[k].stamp_ns
        lines.append(f"{k},fls/{k:06d}.png,{fls_stamp},cloud/{k:06d}.ply,{cloud_stamp}")
    (target / "frames.csv").write_text("\n".join(lines) + "\n")
    read = read_native(target)
    assert len(read.pings) == 3
    assert len(read.clouds) == 3
    assert [frame.fls_index for frame in read.frames()] == [0, 1, 2]
    assert [frame.gap_ns for frame in read.frames()] == [-5_000_000] * 3
    np.testing.assert_array_equal(read.pings[2].image, dataset.pings[2].image)


def test_refuses_to_overwrite_unless_asked(tmp_path, make_dataset):
    first = make_dataset(seed=1, truth=False, labels=False)
    second = make_dataset(seed=2, truth=False, labels=False)
    target = write_native(first, tmp_path / "ds")
    with pytest.raises(DatasetError, match="not empty"):
        write_native(second, target)
    write_native(second, target, overwrite=True)
    np.testing.assert_array_equal(read_native(target).pings[0].image, second.pings[0].image)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_overwrite_never_deletes_a_foreign_directory(tmp_path, small_dataset):
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(DatasetError, match="does not look like a dataset"):
        write_native(small_dataset, foreign, overwrite=True)
    assert (foreign / "thesis.tex").read_text() == "precious"


def test_failed_write_leaves_nothing_behind(tmp_path, make_dataset):
    dataset = make_dataset(truth=False, labels=False)
    bad = Cloud(stamp_ns=dataset.clouds[-1].stamp_ns, points=np.array([[0.0, np.nan, 1.0]], dtype=np.float32))
    broken = Dataset(fan=dataset.fan, pings=dataset.pings, clouds=[*dataset.clouds[:-1], bad])
    with pytest.raises(DatasetError, match=r"cloud/000002\.ply.*non-finite"):
        write_native(broken, tmp_path / "ds")
    assert list(tmp_path.iterdir()) == []


def test_failed_overwrite_keeps_the_old_dataset(tmp_path, make_dataset):
    old = make_dataset(seed=3, truth=False, labels=False)
    target = write_native(old, tmp_path / "ds")
    bad = Cloud(stamp_ns=old.clouds[-1].stamp_ns + 1, points=np.full((2, 3), np.inf, dtype=np.float32))
    broken = Dataset(fan=old.fan, pings=old.pings, clouds=[*old.clouds, bad])
    with pytest.raises(DatasetError):
        write_native(broken, target, overwrite=True)
    assert_same_dataset(read_native(target), old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: setattr(d, "pings", [d.pings[0], FlsPing(0, d.pings[0].image)]), "FLS timestamps are not sorted"),
        (
            lambda d: setattr(d, "fan", FanGeometry(height=100)),
            r"ds: FLS image 0: has shape \(120, 218\), the fan needs \(100, 182\)",
        ),
        (lambda d: setattr(d, "provenance", {"operator": None}), r"provenance: operator is None"),
        (lambda d: setattr(d, "provenance", {"when": object()}), "not JSON-compatible"),
    ],
)
def test_writer_validates_before_writing(tmp_path, small_dataset, change, message):
    change(small_dataset)
    with pytest.raises(DatasetError, match=message):
        write_native(small_dataset, tmp_path / "ds")
    assert list(tmp_path.iterdir()) == []


# --- reading errors ------------------------------------------------------------------------------------------


@pytest.fixture
def written(tmp_path, small_dataset) -> Path:
    return write_native(small_dataset, tmp_path / "ds")


def edit_toml(target: Path, edit) -> None:
    document = tomllib.loads((target / "dataset.toml").read_text())
    edit(document)
    (target / "dataset.toml").write_text(tomli_w.dumps(document))


def test_missing_dataset_toml(written):
    (written / "dataset.toml").unlink()
    with pytest.raises(DatasetError, match=r"dataset\.toml: file not found"):
        read_native(written)


def test_missing_directory(tmp_path):
    with pytest.raises(DatasetError, match="nowhere: dataset directory not found"):
        read_native(tmp_path / "nowhere")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["format"].update(version=2), r"dataset\.toml: unsupported \[format\] version 2"),
        (lambda d: d.pop("fls"), r"dataset\.toml: missing the \[fls\] table"),
        (lambda d: d["fls"].pop("height"), r"dataset\.toml \[fls\]: missing height"),
        (lambda d: d["fls"].update(range_max_m=float("nan")), r"\[fls\]: range_max_m must be a finite number"),
        (lambda d: d["fls"].update(range_max_m=-1.0), r"\[fls\]: fan range_max must be a positive"),
        (lambda d: d["truth"].pop("psi"), r"\[truth\]: missing psi"),
        (lambda d: d["truth"].update(radius_scale=0.0), r"\[truth\]: calibration scales must be positive"),
        (lambda d: d["truth"].update(sonar3d_to_fls=[[1, 0], [0, 1]]), r"\[truth\]: sonar3d_to_fls must be"),
        (lambda d: d["sonar3d"].update(range_min_m=20.0), r"\[sonar3d\]: needs 0 <= range_min_m"),
    ],
)
def test_bad_dataset_toml(written, edit, message):
    edit_toml(written, edit)
    with pytest.raises(DatasetError, match=message):
        read_native(written)


def test_invalid_toml_text(written):
    (written / "dataset.toml").write_text("[fls\nheight = ")
    with pytest.raises(DatasetError, match=r"dataset\.toml: not valid TOML"):
        read_native(written)


def test_image_size_differing_from_the_fan(written):
    edit_toml(written, lambda d: d["fls"].update(height=100, width=182))
    with pytest.raises(DatasetError, match=r"fls/000000\.png: FLS image has shape \(120, 218\).*\(100, 182\)"):
        read_native(written)


def test_missing_png_names_the_file_and_line(written):
    (written / "fls" / "000003.png").unlink()
    with pytest.raises(DatasetError, match=r"fls/000003\.png: FLS image listed in frames\.csv line \d+ not found"):
        read_native(written)


def test_missing_ply_names_the_file(written):
    (written / "cloud" / "000001.ply").unlink()
    with pytest.raises(DatasetError, match=r"cloud/000001\.ply: cloud listed in frames\.csv line \d+ not found"):
        read_native(written)


def test_corrupt_png(written):
    (written / "fls" / "000001.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=r"fls/000001\.png: not a readable image"):
        read_native(written)


def test_empty_png_is_named_not_an_opencv_assertion(written):
    (written / "fls" / "000001.png").write_bytes(b"")
    with pytest.raises(DatasetError, match=r"fls/000001\.png: empty file \(0 bytes\), not an image"):
        read_native(written)


def test_a_cloud_in_millimetres_is_refused_with_the_hint(written):
    ply = written / "cloud" / "000001.ply"
    points = plyfile.PlyData.read(str(ply))["vertex"].data
    millimetres = np.zeros(len(points), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    for axis in "xyz":
        millimetres[axis] = points[axis] * 1000.0 + 5000.0
    plyfile.PlyData([plyfile.PlyElement.describe(millimetres, "vertex")]).write(str(ply))
    with pytest.raises(DatasetError, match=r"cloud/000001\.ply: the points lie a median .* times the 3D sonar's range"):
        read_native(written)
    with pytest.raises(DatasetError, match=r"is the cloud in millimetres \(or centimetres\)\? fls3d reads metres"):
        read_native(written, lazy=True).clouds[1]


def test_colour_png_is_converted_to_grey(written, small_dataset):
    grey = small_dataset.pings[2].image
    cv2.imwrite(str(written / "fls" / "000002.png"), cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    np.testing.assert_array_equal(read_native(written).pings[2].image, grey)


def test_sixteen_bit_png_is_refused(written, small_dataset):
    cv2.imwrite(str(written / "fls" / "000002.png"), small_dataset.pings[2].image.astype(np.uint16) * 256)
    with pytest.raises(DatasetError, match=r"fls/000002\.png: FLS image must be 8-bit grey, got uint16"):
        read_native(written)


def rewrite_frames(target: Path, edit) -> None:
    lines = (target / "frames.csv").read_text().splitlines()
    (target / "frames.csv").write_text("\n".join(edit(lines)) + "\n")


def swap_first_two_fls_stamps(lines):
    rows = [line.split(",") for line in lines]
    fls_rows = [i for i, row in enumerate(rows) if i > 0 and row[1]]
    a, b = fls_rows[0], fls_rows[1]
    rows[a][2], rows[b][2] = rows[b][2], rows[a][2]
    return [",".join(row) for row in rows]


def repeat_first_cloud_stamp(lines):
    rows = [line.split(",") for line in lines]
    cloud_rows = [i for i, row in enumerate(rows) if i > 0 and row[3]]
    rows[cloud_rows[1]][4] = rows[cloud_rows[0]][4]
    return [",".join(row) for row in rows]


def stamps_in_seconds(lines):
    rows = [line.split(",") for line in lines]
    for row in rows[1:]:
        for column in (2, 4):
            row[column] = str(int(row[column]) // 1_000_000_000) if row[column] else ""
    return [",".join(row) for row in rows]


def stamps_in_milliseconds(lines):
    rows = [line.split(",") for line in lines]
    for row in rows[1:]:
        for column in (2, 4):
            row[column] = str(int(row[column]) // 1_000_000) if row[column] else ""
    return [",".join(row) for row in rows]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            repeat_first_cloud_stamp,
            r"frames\.csv: 3D-sonar stamp \d+ ns appears twice \(line \d+ and line \d+; 1 repeated in all\); each "
            r"message needs its own stamp$",
        ),
        # 10 Hz pings stamped in whole seconds collide; the message says why
        (stamps_in_seconds, r"FLS stamp \d+ ns appears twice .*they look like seconds or milliseconds"),
        # in milliseconds they stay distinct but 100 "ns" apart: a 10 MHz sonar
        (stamps_in_milliseconds, r"frames\.csv: the FLS stamps are a median 100 ns apart, a rate no sonar pings at"),
    ],
)
def test_repeated_or_mis_scaled_stamps_are_refused(written, edit, message):
    rewrite_frames(written, edit)
    with pytest.raises(DatasetError, match=message):
        read_native(written)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda lines: ["index,fls_file,cloud_file", *lines[1:]], "header lacks fls_stamp_ns, cloud_stamp_ns"),
        (lambda lines: [lines[0], *lines[2:]], r"frames\.csv line 2: index is 1, expected the row number 0"),
        (lambda lines: [*lines, f"{len(lines) - 1},,,,"], "names neither an FLS image nor a cloud"),
        (lambda lines: [*lines, f"{len(lines) - 1},fls/000000.png,,,"], "must be both filled or both empty"),
        (lambda lines: [*lines, f"{len(lines) - 1},fls/x.png,soon,,"], "fls_stamp_ns must be an integer"),
        (lambda lines: [*lines, f"{len(lines) - 1},../escape.png,{2**62},,"], "must be a path inside the dataset"),
        (
            swap_first_two_fls_stamps,
            r"frames\.csv line 4: FLS stamp .* is older than the previous FLS message .*line 2\)",
        ),
    ],
)
def test_bad_frames_csv(written, edit, message):
    rewrite_frames(written, edit)
    with pytest.raises(DatasetError, match=message):
        read_native(written)


def test_missing_frames_csv(written):
    (written / "frames.csv").unlink()
    with pytest.raises(DatasetError, match=r"frames\.csv: file not found"):
        read_native(written)


def test_nonfinite_points_are_dropped_and_counted(written, small_dataset):
    points = small_dataset.clouds[1].points.copy()
    points[[0, 3], 1] = [np.nan, np.inf]
    # Written with plyfile directly: fls3d's PLY writer refuses non-finite points on purpose.
    vertex = np.empty(len(points), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex")]).write(str(written / "cloud" / "000001.ply"))
    cloud = read_native(written).clouds[1]
    assert cloud.dropped_nonfinite == 2
    np.testing.assert_array_equal(cloud.points, np.delete(points, [0, 3], axis=0))


def test_empty_clouds_are_kept_but_not_all(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False, labels=False)
    empty = Cloud(stamp_ns=dataset.clouds[1].stamp_ns, points=np.zeros((0, 3), dtype=np.float32))
    dataset.clouds = [dataset.clouds[0], empty, dataset.clouds[2]]
    read = read_native(write_native(dataset, tmp_path / "some_empty"))
    assert [len(cloud) for cloud in read.clouds] == [len(dataset.clouds[0]), 0, len(dataset.clouds[2])]
    dataset.clouds = [Cloud(stamp_ns=c.stamp_ns, points=np.zeros((0, 3), np.float32)) for c in dataset.clouds]
    target = write_native(dataset, tmp_path / "all_empty")
    with pytest.raises(DatasetError, match="all_empty: all 3 3D-sonar clouds are empty"):
        read_native(target)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(version=7), r"labels\.json: unsupported labels version 7"),
        (lambda d: d["labels"][0].pop("fls_uv"), r"labels\.json: label 0 lacks fls_uv"),
        (lambda d: d["labels"][0].update(fls_uv=[[1, 2]]), r"label 0: fls_uv must be a 4 x 2 list"),
        (lambda d: d["labels"][0].update(points_frame=9), r"label 0: points_frame 9 is outside the 3 clouds"),
        (lambda d: d["labels"][0].update(sonar_frame=-1), r"label 0: sonar_frame -1 is outside the 6 FLS"),
        (lambda d: d["labels"][0].update(points_frame="2"), "points_frame must be an integer index"),
    ],
)
def test_bad_labels_json(written, edit, message):
    document = json.loads((written / "labels.json").read_text())
    edit(document)
    (written / "labels.json").write_text(json.dumps(document))
    with pytest.raises(DatasetError, match=message):
        read_native(written)


def test_z_order_labels_are_converted(written, small_dataset):
    document = json.loads((written / "labels.json").read_text())
    label = document["labels"][0]
    label["fls_uv"] = [label["fls_uv"][i] for i in (0, 1, 3, 2)]
    label["pcl_points"] = [label["pcl_points"][i] for i in (0, 1, 3, 2)]
    document["order"] = "z"
    (written / "labels.json").write_text(json.dumps(document))
    read = read_native(written).corner_labels[0]
    np.testing.assert_array_equal(read.fls_uv, small_dataset.corner_labels[0].fls_uv)
    np.testing.assert_array_equal(read.points, small_dataset.corner_labels[0].points)


def test_bad_truth_poses(written):
    np.savez(written / "truth" / "poses.npz", cloud_poses=np.zeros((2, 4, 4)), fls_poses=np.zeros((0, 4, 4)))
    with pytest.raises(DatasetError, match=r"poses\.npz: cloud_poses holds 2 poses for 3 messages"):
        read_native(written)


def test_pickled_truth_poses_are_refused(written):
    np.savez(written / "truth" / "poses.npz", cloud_poses=np.array([None, 1], dtype=object))
    with pytest.raises(DatasetError, match=r"poses\.npz: not a readable \.npz of plain arrays"):
        read_native(written)


def test_numpy_values_in_settings_become_plain_json(tmp_path, small_dataset):
    small_dataset.truth.settings.update(
        sigma=np.float32(0.25), count=np.int64(7), shape=(120, 218), matrix=np.eye(2), flag=np.bool_(True)
    )
    settings = read_native(write_native(small_dataset, tmp_path / "ds")).truth.settings
    assert settings["sigma"] == 0.25
    assert settings["count"] == 7
    assert settings["shape"] == [120, 218]
    assert settings["matrix"] == [[1.0, 0.0], [0.0, 1.0]]
    assert settings["flag"] is True


def with_truth(dataset: Dataset, **changes) -> Dataset:
    return replace(dataset, truth=replace(dataset.truth, **changes))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: with_truth(d, settings={"limit": math.inf}), r"truth settings: limit is inf"),
        (lambda d: with_truth(d, settings={"a": {3: "x"}}), "truth settings: a has a non-string key 3"),
        (lambda d: with_truth(d, time_offset_s=math.nan), "time_offset_s must be finite"),
        (lambda d: with_truth(d, cloud_poses=np.zeros((2, 4, 4))), "cloud_poses holds 2 poses for 3"),
        (lambda d: with_truth(d, fls_poses=np.zeros((6, 3, 3))), r"fls_poses must be a numeric \(n, 4, 4\)"),
        (lambda d: with_truth(d, sonar3d_to_fls=np.eye(3)), "sonar3d_to_fls must be a finite 4 x 4"),
        (
            lambda d: replace(d, corner_labels=[replace(d.corner_labels[0], points=np.full((4, 3), np.nan))]),
            "labels: label 0: pcl_points holds non-finite",
        ),
        (
            lambda d: replace(d, pings=[FlsPing(p.stamp_ns, p.image.astype(np.uint16)) for p in d.pings]),
            "FLS image 0: must be uint8, got uint16",
        ),
    ],
)
def test_writer_validates_truth_and_labels(tmp_path, small_dataset, change, message):
    with pytest.raises(DatasetError, match=message):
        write_native(change(small_dataset), tmp_path / "ds")
    assert list(tmp_path.iterdir()) == []


def test_hand_made_minimal_dataset(tmp_path, small_dataset):
    """Only the required keys, a byte-order mark in frames.csv and a paired row: defaults fill the rest."""
    root = tmp_path / "by_hand"
    (root / "cloud").mkdir(parents=True)
    (root / "dataset.toml").write_text(
        "[format]\nversion = 1\n\n[fls]\nheight = 120\nrange_max_m = 6\nhfov_deg = 130\n"
    )
    cv2.imwrite(str(root / "ping.png"), small_dataset.pings[0].image)
    write_native(small_dataset, tmp_path / "source")
    (root / "cloud" / "a.ply").write_bytes((tmp_path / "source" / "cloud" / "000000.ply").read_bytes())
    (root / "frames.csv").write_text(
        "\ufeffindex,fls_file,fls_stamp_ns,cloud_file,cloud_stamp_ns\n0,ping.png,100,cloud/a.ply,120\n",
        encoding="utf-8",
    )
    read = read_native(root)
    assert read.fan == FanGeometry(height=120)
    assert read.sonar3d.model == "Water Linked Sonar 3D-15"
    assert read.truth is None
    assert read.provenance == {}
    np.testing.assert_array_equal(read.clouds[0].points, small_dataset.clouds[0].points)
    assert read.frames()[0].gap_ns == -20
