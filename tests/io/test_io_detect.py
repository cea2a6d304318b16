"""read_dataset picks the layout by its marker file; parse_frame_slice turns --frames text into slices."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.data import parse_frame_slice
from fls3d.io import DatasetError, detect_layout, read_dataset, write_native, write_snapshot


def test_native_and_paper_are_told_apart(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False)
    native = write_native(dataset, tmp_path / "native")
    paper = write_snapshot(dataset, tmp_path / "paper")
    assert detect_layout(native) == "native"
    assert detect_layout(paper / "sonar.npy") == "paper"
    assert read_dataset(native).kind == "native"
    snapshot = read_dataset(paper)
    assert snapshot.kind == "paper"
    assert snapshot.fan.range_max == 6.0
    np.testing.assert_array_equal(snapshot.pings[3].image, dataset.pings[3].image)


def test_range_max_override(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False, labels=False)
    native = write_native(dataset, tmp_path / "native")
    paper = write_snapshot(dataset, tmp_path / "paper")
    assert read_dataset(paper, range_max=8.0).fan.range_max == 8.0
    overridden = read_dataset(native / "dataset.toml", range_max=12.0)
    assert overridden.fan.range_max == 12.0
    assert overridden.fan.shape == dataset.fan.shape
    with pytest.raises(DatasetError, match="range_max must be a positive number of metres"):
        read_dataset(native, range_max=0.0)


def test_not_a_dataset_lists_what_was_expected(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DatasetError, match=r"not a dataset: expected dataset\.toml .* or sonar\.npy"):
        read_dataset(tmp_path)
    with pytest.raises(DatasetError, match=r"missing: no such dataset, bag or recording \(no such file or directory\)"):
        read_dataset(tmp_path / "missing")
    with pytest.raises(DatasetError, match=r"notes\.txt: not a recording fls3d reads .*\.sonar recording"):
        read_dataset(tmp_path / "notes.txt")


def test_max_gap_requires_some_pair(tmp_path, make_dataset):
    dataset = make_dataset(extras=False, truth=False, labels=False)
    native = write_native(dataset, tmp_path / "native")
    assert len(read_dataset(native, max_gap_s=0.05).clouds) == 3
    # The clouds lie 30 ms and more from every ping.
    with pytest.raises(DatasetError, match=r"no cloud has an FLS ping within 0\.01 s \(the closest pair is 0\.020 s"):
        read_dataset(native, max_gap_s=0.01)
    with pytest.raises(DatasetError, match="max_gap_s must be a non-negative"):
        read_dataset(native, max_gap_s=-1.0)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("10:50:2", slice(10, 50, 2)),
        (":20", slice(None, 20)),
        ("5:", slice(5, None)),
        ("::5", slice(None, None, 5)),
        (" -10 : ", slice(-10, None)),
        ("7", slice(7, 8)),
        ("-1", slice(-1, None)),
        ("-3", slice(-3, -2)),
    ],
)
def test_parse_frame_slice(text, expected):
    assert parse_frame_slice(text) == expected


def test_single_index_selects_one_frame():
    frames = list(range(10))
    assert frames[parse_frame_slice("-1")] == [9]
    assert frames[parse_frame_slice("-3")] == [7]
    assert frames[parse_frame_slice("4")] == [4]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "frame selection is empty"),
        ("1:2:3:4", "has 4 parts"),
        ("a:5", "start 'a' is not an integer"),
        ("1:2.5", r"stop '2\.5' is not an integer"),
        ("::0", "step must not be zero"),
    ],
)
def test_parse_frame_slice_errors(text, message):
    with pytest.raises(DatasetError, match=message):
        parse_frame_slice(text)
