"""Atomic writes: the target holds the old or the new content, and failures leave no temporary behind."""

from __future__ import annotations

import os

import pytest

from fls3d.io import DatasetError, atomic_directory, atomic_write_bytes, atomic_write_text
from fls3d.io import atomic as atomic_module


def test_write_and_replace(tmp_path):
    target = tmp_path / "f.txt"
    atomic_write_text(target, "one\n")
    atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~atomic_module._UMASK)


def test_failed_replace_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "f.txt"
    atomic_write_text(target, "old")

    def failing_replace(source, destination):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic_module.os, "replace", failing_replace)
    with pytest.raises(DatasetError, match=r"f\.txt: cannot write \(No space left on device\)"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]


def test_missing_parent_directory(tmp_path):
    with pytest.raises(DatasetError, match=r"the directory .*nowhere does not exist"):
        atomic_write_bytes(tmp_path / "nowhere" / "f", b"")


def test_directory_appears_only_when_complete(tmp_path):
    target = tmp_path / "out" / "ds"
    with atomic_directory(target) as staging:
        (staging / "dataset.toml").write_text("x")
        assert staging.parent == target.parent
        assert staging.name.startswith("ds.partial-")
        assert not target.exists()
    assert (target / "dataset.toml").read_text() == "x"
    assert sorted(p.name for p in target.parent.iterdir()) == ["ds"]


def write_half_then_fail(target):
    with atomic_directory(target) as staging:
        (staging / "half.png").write_bytes(b"...")
        raise RuntimeError("boom")


def test_directory_failure_removes_the_staging_directory(tmp_path):
    with pytest.raises(RuntimeError, match="boom"):
        write_half_then_fail(tmp_path / "ds")
    assert list(tmp_path.iterdir()) == []


def test_empty_directory_is_replaced_and_files_are_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with atomic_directory(tmp_path / "empty") as staging:
        (staging / "dataset.toml").write_text("x")
    assert (tmp_path / "empty" / "dataset.toml").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="exists and is not a directory"), atomic_directory(tmp_path / "file"):
        pass


def write_while_someone_else_creates_it(target):
    with atomic_directory(target) as staging:
        (staging / "dataset.toml").write_text("new")
        target.mkdir()
        (target / "dataset.toml").write_text("someone else's")


def test_target_created_meanwhile_is_not_clobbered(tmp_path):
    target = tmp_path / "ds"
    with pytest.raises(DatasetError, match="not empty"):
        write_while_someone_else_creates_it(target)
    assert (target / "dataset.toml").read_text() == "someone else's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_failed_final_rename_keeps_the_old_dataset(tmp_path, monkeypatch):
    target = tmp_path / "ds"
    with atomic_directory(target) as staging:
        (staging / "dataset.toml").write_text("old")
    real_replace = os.replace
    calls = []

    def second_replace_fails(source, destination):
        calls.append((source, destination))
        if len(calls) == 2:
            raise OSError(5, "Input/output error")
        real_replace(source, destination)

    monkeypatch.setattr(atomic_module.os, "replace", second_replace_fails)
    with (
        pytest.raises(DatasetError, match="cannot move the finished dataset into place"),
        atomic_directory(target, overwrite=True) as staging,
    ):
        (staging / "dataset.toml").write_text("new")
    # The old dataset was moved aside and back: nothing lost, nothing left over.
    assert (target / "dataset.toml").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_make_parents(tmp_path):
    target = tmp_path / "a" / "b" / "f.txt"
    atomic_write_text(target, "x", make_parents=True)
    assert target.read_text() == "x"
