"""Writes that never leave a half-written file or dataset directory behind.

A file is written to a temporary file in the same directory, flushed and fsynced, then moved over the target with
:func:`os.replace` (atomic on POSIX and Windows when both lie on one file system). A dataset directory is written
into a sibling ``NAME.partial-<random>`` directory and renamed into place once every file is written; a failure
removes the partial directory and leaves any previous dataset untouched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from fls3d.io.errors import DatasetError

__all__ = [
    "DATASET_MARKERS",
    "atomic_directory",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_file_synced",
]

DATASET_MARKERS = ("dataset.toml", "sonar.npy")
"""Files that mark a directory as a dataset fls3d reads: only such a directory may be replaced by a writer."""


def _current_umask() -> int:
    # The temporary file is created 0600; give the final file the mode a plain open() would have given it.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _current_umask()
_FILE_MODE = 0o666 & ~_UMASK
_DIRECTORY_MODE = 0o777 & ~_UMASK


def _fsync_directory(directory: Path) -> None:
    # Makes the rename itself durable; not possible (nor needed) on Windows.
    if os.name != "posix":
        return
    descriptor = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def write_file_synced(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` (created or truncated) and fsync it; for files inside an :func:`atomic_directory`.

    Raises:
        DatasetError: the file cannot be written (the message names it).
    """
    target = Path(path)
    try:
        with open(target, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as error:
        raise DatasetError(f"{target}: cannot write ({error.strerror or error})") from error


def atomic_write_bytes(path: Path | str, data: bytes, *, make_parents: bool = False) -> None:
    """Replace ``path`` with ``data`` atomically: readers see the old content or the new, never a mix.

    The temporary file ``.NAME.<random>.tmp`` lives next to the target and is removed if anything fails.

    Args:
        path: the file to create or replace.
        data: its new content.
        make_parents: create missing parent directories; otherwise the parent must exist.

    Raises:
        DatasetError: the parent directory is missing or the file cannot be written (the message names it).
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if make_parents and not directory.exists():
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise DatasetError(f"{target}: cannot create {directory} ({error.strerror or error})") from error
    if not directory.is_dir():
        raise DatasetError(f"{target}: cannot write, the directory {directory} does not exist")
    try:
        descriptor, temporary_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as error:
        raise DatasetError(f"{target}: cannot write ({error.strerror or error})") from error
    temporary = Path(temporary_name)
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, _FILE_MODE)
        os.replace(temporary, target)
    except BaseException as error:
        with contextlib.suppress(OSError):
            temporary.unlink()
        if isinstance(error, OSError):
            raise DatasetError(f"{target}: cannot write ({error.strerror or error})") from error
        raise
    _fsync_directory(directory)


def atomic_write_text(path: Path | str, text: str, *, encoding: str = "utf-8", make_parents: bool = False) -> None:
    """Replace ``path`` with ``text`` atomically (see :func:`atomic_write_bytes`); newlines are written as ``\\n``."""
    atomic_write_bytes(path, text.encode(encoding), make_parents=make_parents)


def _is_replaceable(directory: Path, markers: Sequence[str]) -> bool:
    return not any(directory.iterdir()) or any((directory / marker).exists() for marker in markers)


def _check_target(target: Path, *, overwrite: bool, markers: Sequence[str]) -> None:
    if not target.exists() and not target.is_symlink():
        return
    if not target.is_dir() or target.is_symlink():
        raise DatasetError(f"{target}: exists and is not a directory; refusing to replace it")
    if not any(target.iterdir()):
        return
    if not overwrite:
        raise DatasetError(
            f"{target}: directory exists and is not empty "
            "(pass --overwrite, or overwrite=True from Python, to replace it)"
        )
    if not _is_replaceable(target, markers):
        raise DatasetError(
            f"{target}: refusing to overwrite a directory that does not look like a dataset "
            f"(it holds none of {', '.join(markers)})"
        )


@contextlib.contextmanager
def atomic_directory(
    path: Path | str, *, overwrite: bool = False, markers: Sequence[str] = DATASET_MARKERS
) -> Iterator[Path]:
    """Build a directory under a temporary name and move it to ``path`` only if the block completes.

    Usage::

        with atomic_directory("out/run1") as staging:
            write_file_synced(staging / "dataset.toml", data)

    The staging directory is ``NAME.partial-<random>`` beside ``path`` (same file system, so the final rename is
    atomic). If the block raises, the staging directory is removed and ``path`` is untouched. An empty existing
    directory is replaced; a non-empty one only with ``overwrite=True`` and only if it holds one of ``markers``
    (so a mistyped path cannot delete unrelated files). Replacing is two renames (old aside, new in) followed by
    removing the old tree; if the second rename fails the old dataset is moved back, and a crash in between leaves
    it as ``NAME.old-<random>``, never a mix.

    Raises:
        DatasetError: ``path`` exists and may not be replaced, or the file system refuses an operation.
    """
    target = Path(path)
    _check_target(target, overwrite=overwrite, markers=markers)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f"{target.name}.partial-", dir=target.parent))
    except OSError as error:
        raise DatasetError(f"{target}: cannot create the directory ({error.strerror or error})") from error
    try:
        yield staging
        _commit(staging, target, overwrite=overwrite, markers=markers)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _commit(staging: Path, target: Path, *, overwrite: bool, markers: Sequence[str]) -> None:
    os.chmod(staging, _DIRECTORY_MODE)
    _fsync_directory(staging)
    # Checked again: the target may have appeared while the dataset was being written.
    _check_target(target, overwrite=overwrite, markers=markers)
    try:
        if target.is_dir() and any(target.iterdir()):
            aside = Path(tempfile.mkdtemp(prefix=f"{target.name}.old-", dir=target.parent))
            os.replace(target, aside)
            try:
                os.replace(staging, target)
            except OSError:
                os.replace(aside, target)
                raise
            shutil.rmtree(aside, ignore_errors=True)
        else:
            if target.is_dir():
                target.rmdir()
            os.replace(staging, target)
    except OSError as error:
        raise DatasetError(
            f"{target}: cannot move the finished dataset into place ({error.strerror or error})"
        ) from error
    _fsync_directory(target.parent)
