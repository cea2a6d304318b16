"""The restricted .npy loader: real object arrays load, crafted pickles are refused before anything runs."""

from __future__ import annotations

import builtins
import io
import os
import pickle

import numpy as np
import pytest

from fls3d.io import DatasetError, load_npy, load_point_clouds
from fls3d.io.safe_pickle import ALLOWED_GLOBALS


def object_array(*elements) -> np.ndarray:
    array = np.empty(len(elements), dtype=object)
    for index, element in enumerate(elements):
        array[index] = element
    return array


def test_object_array_of_clouds_loads_exactly(tmp_path):
    rng = np.random.default_rng(0)
    clouds = [rng.normal(size=(n, 3)).astype(dtype) for n, dtype in ((5, np.float32), (0, np.float64), (9, np.int16))]
    np.save(tmp_path / "points.npy", object_array(*clouds), allow_pickle=True)
    loaded = load_npy(tmp_path / "points.npy", allow_object=True)
    assert loaded.dtype == object
    assert loaded.shape == (3,)
    for got, want in zip(loaded, clouds, strict=True):
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
    as_clouds = load_point_clouds(tmp_path / "points.npy")
    assert [cloud.shape for cloud in as_clouds] == [(5, 3), (0, 3), (9, 3)]
    assert all(cloud.dtype == np.float64 for cloud in as_clouds)


class RecordingUnpickler(pickle.Unpickler):
    def __init__(self, handle):
        super().__init__(handle)
        self.requested: set[tuple[str, str]] = set()

    def find_class(self, module, name):
        self.requested.add((module, name))
        return super().find_class(module, name)


def test_allowed_globals_are_exactly_what_numpy_emits(tmp_path):
    clouds = object_array(np.zeros((2, 3), np.float32), np.ones((1, 3)), np.zeros((0, 3), np.int64))
    np.save(tmp_path / "p.npy", clouds, allow_pickle=True)
    with open(tmp_path / "p.npy", "rb") as handle:
        np.lib.format.read_magic(handle)
        np.lib.format.read_array_header_1_0(handle)
        recorder = RecordingUnpickler(handle)
        recorder.load()
    current = {key for key in ALLOWED_GLOBALS if not key[0].startswith("numpy.core")}
    assert recorder.requested == current


def test_plain_arrays_and_plain_cloud_stacks(tmp_path):
    stack = np.arange(24, dtype=np.float32).reshape(2, 4, 3)
    np.save(tmp_path / "stack.npy", stack)
    np.testing.assert_array_equal(load_npy(tmp_path / "stack.npy"), stack)
    clouds = load_point_clouds(tmp_path / "stack.npy")
    assert len(clouds) == 2
    np.testing.assert_array_equal(clouds[1], stack[1])


def test_object_arrays_need_permission(tmp_path):
    np.save(tmp_path / "o.npy", object_array(np.zeros((1, 3))), allow_pickle=True)
    with pytest.raises(DatasetError, match=r"o\.npy: holds a pickled object array"):
        load_npy(tmp_path / "o.npy")


class RunsShell:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class OpensFile:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (builtins.open, (str(self.marker), "w"))


class Evaluates:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (builtins.eval, (f"open({str(self.marker)!r}, 'w')",))


@pytest.mark.parametrize(
    ("payload", "refused"),
    [(RunsShell, r"(posix|os)\.system"), (OpensFile, r"(io|builtins)\.open"), (Evaluates, r"builtins\.eval")],
)
def test_crafted_payload_inside_an_object_array_is_refused(tmp_path, payload, refused):
    marker = tmp_path / "pwned"
    np.save(tmp_path / "points.npy", object_array(np.zeros((2, 3)), payload(marker)), allow_pickle=True)
    with pytest.raises(DatasetError, match=rf"points\.npy: refused to unpickle the global {refused}"):
        load_npy(tmp_path / "points.npy", allow_object=True)
    assert not marker.exists()
    with pytest.raises(DatasetError, match="refused"):
        load_point_clouds(tmp_path / "points.npy")
    assert not marker.exists()


def test_crafted_bare_pickle_behind_an_object_header_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "|O", "fortran_order": False, "shape": (1,)})
    buffer.write(pickle.dumps(RunsShell(marker), protocol=2))
    (tmp_path / "evil.npy").write_bytes(buffer.getvalue())
    with pytest.raises(DatasetError, match=r"evil\.npy: refused to unpickle the global (posix|os)\.system"):
        load_npy(tmp_path / "evil.npy", allow_object=True)
    assert not marker.exists()


def test_numpy_scalars_are_not_admitted(tmp_path):
    np.save(tmp_path / "s.npy", object_array(np.float64(1.5)), allow_pickle=True)
    with pytest.raises(DatasetError, match=r"refused to unpickle the global numpy\._core\.multiarray\.scalar"):
        load_npy(tmp_path / "s.npy", allow_object=True)


def test_pickle_that_is_not_the_announced_array(tmp_path):
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "|O", "fortran_order": False, "shape": (2,)})
    buffer.write(pickle.dumps([1, 2], protocol=2))
    (tmp_path / "list.npy").write_bytes(buffer.getvalue())
    with pytest.raises(DatasetError, match=r"list\.npy: the pickle does not hold the object array of shape \(2,\)"):
        load_npy(tmp_path / "list.npy", allow_object=True)


@pytest.mark.parametrize(
    ("elements", "message"),
    [
        ((np.zeros((2, 3)), "text"), "cloud 1 is a str, expected an"),
        ((np.zeros((2, 2)),), r"cloud 0 has shape \(2, 2\), expected \(N, 3\)"),
        ((np.array(["a", "b", "c"]).reshape(1, 3),), "cloud 0 has dtype <U1, expected real numbers"),
        ((np.zeros((1, 3), dtype=complex),), "cloud 0 has dtype complex128"),
        ((object_array(np.zeros((1, 3))),), "cloud 0 has dtype object"),
    ],
)
def test_object_elements_must_be_numeric_clouds(tmp_path, elements, message):
    np.save(tmp_path / "points.npy", object_array(*elements), allow_pickle=True)
    with pytest.raises(DatasetError, match=rf"points\.npy: {message}"):
        load_point_clouds(tmp_path / "points.npy")


def test_wrong_plain_layout(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((4, 3)))
    with pytest.raises(
        DatasetError, match=r"flat\.npy: expected an object array .* got float64 array of shape \(4, 3\)"
    ):
        load_point_clouds(tmp_path / "flat.npy")


def test_missing_truncated_and_foreign_files(tmp_path):
    with pytest.raises(DatasetError, match=r"nope\.npy: file not found"):
        load_npy(tmp_path / "nope.npy")
    (tmp_path / "text.npy").write_text("hello")
    with pytest.raises(DatasetError, match=r"text\.npy: not a valid \.npy file"):
        load_npy(tmp_path / "text.npy")
    np.save(tmp_path / "full.npy", np.zeros(100))
    (tmp_path / "cut.npy").write_bytes((tmp_path / "full.npy").read_bytes()[:-10])
    with pytest.raises(DatasetError, match=r"cut\.npy: cannot load the array"):
        load_npy(tmp_path / "cut.npy")
    np.save(tmp_path / "o.npy", object_array(np.zeros((30, 3))), allow_pickle=True)
    (tmp_path / "cut_o.npy").write_bytes((tmp_path / "o.npy").read_bytes()[:-40])
    with pytest.raises(DatasetError, match=r"cut_o\.npy: corrupt pickled object array"):
        load_npy(tmp_path / "cut_o.npy", allow_object=True)
