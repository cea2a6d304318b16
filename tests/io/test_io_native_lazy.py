"""A lazily read native dataset: the same data, read one frame at a time, with a bounded number kept."""

from __future__ import annotations

import operator
import pickle
import threading
import time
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


def test_threads_reading_one_stream_get_their_items_and_never_load_at_once() -> None:
    # the calibration reads frames from two threads (the per-frame stage's jobs and the setup checks beside them)
    active: list[int] = []
    overlapped: list[int] = []

    def load(index: int) -> int:
        active.append(index)
        if len(active) > 1:
            overlapped.append(index)
        time.sleep(0.0002)  # lets the other thread run, as a file read does
        active.remove(index)
        return index * 10

    stream = LazyStream(np.arange(16) * 1000, load, cache=2)
    seen: list[list[tuple[int, int]]] = [[], []]

    def read(order: list[int], out: list[tuple[int, int]]) -> None:
        for index in order:
            out.append((index, stream[index]))

    orders = [[(7 * i) % 16 for i in range(300)], [(5 * i + 3) % 16 for i in range(300)]]
    threads = [threading.Thread(target=read, args=(order, out)) for order, out in zip(orders, seen, strict=True)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert overlapped == []
    for order, out in zip(orders, seen, strict=True):
        assert out == [(index, index * 10) for index in order]
    copy = pickle.loads(pickle.dumps(LazyStream(np.arange(4), operator.neg)))  # its lock is not pickled
    assert copy[3] == -3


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
