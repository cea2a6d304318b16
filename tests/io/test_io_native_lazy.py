"""A lazily read native dataset: the same data, read one frame at a time, with a bounded number kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fls3d.data import Dataset, LazyStream
from fls3d.io import DatasetError
from fls3d.io.native import read_native, write_native


def test_lazy_reading_gives_the_eager_data(small_dataset: Dataset, tmp_path: Path) -> None:
    write_native(small_dataset, tmp_path / "d")
    eager = read_native(tmp_path / "d")
    lazy = read_native(tmp_path / "d", lazy=True)
    assert isinstance(lazy.pings, LazyStream)
    assert isinstance(lazy.clouds, LazyStream)
    np.testing.assert_array_equal(lazy.fls_stamps_ns, eager.fls_stamps_ns)
    np.testing.assert_array_equal(lazy.cloud_stamps_ns, eager.cloud_stamps_ns)
    for a, b in zip(lazy.frames(), eager.frames(), strict=True):
        assert (a.index, a.fls_index, a.gap_ns) == (b.index, b.fls_index, b.gap_ns)
        np.testing.assert_array_equal(a.ping.image, b.ping.image)
        np.testing.assert_array_equal(a.cloud.points, b.cloud.points)


def test_items_are_read_on_access_and_few_are_kept() -> None:
    loads: list[int] = []

    def load(index: int) -> int:
        loads.append(index)
        return index * 10

    stream = LazyStream(np.arange(8) * 1000, load, cache=2)
    assert len(stream) == 8
    assert loads == []  # nothing read up front
    assert stream[3] == 30
    assert stream[3] == 30
    assert loads == [3]  # kept
    assert [stream[i] for i in (4, 5, 3)] == [40, 50, 30]
    assert loads == [3, 4, 5, 3]  # 3 left the cache of two
    assert stream[-1] == 70
    with pytest.raises(IndexError):
        stream[8]


def test_pairing_reads_no_item_until_a_frame_is_used(small_dataset: Dataset) -> None:
    loads: list[int] = []

    def ping(index: int) -> object:
        loads.append(index)
        return small_dataset.pings[index]

    stamps = small_dataset.fls_stamps_ns
    lazy = Dataset(fan=small_dataset.fan, pings=LazyStream(stamps, ping), clouds=small_dataset.clouds)
    frames = lazy.frames()
    assert len(frames) == len(small_dataset.clouds)
    assert loads == []
    chosen = frames[1:3]
    assert loads == []
    assert chosen[0].fls_index == frames[1].fls_index
    assert loads == [frames.fls_index[1]]


def test_a_missing_file_is_found_up_front(small_dataset: Dataset, tmp_path: Path) -> None:
    write_native(small_dataset, tmp_path / "d")
    next((tmp_path / "d" / "cloud").glob("*.ply")).unlink()
    with pytest.raises(DatasetError, match=r"cloud listed in frames\.csv line \d+ not found"):
        read_native(tmp_path / "d", lazy=True)
