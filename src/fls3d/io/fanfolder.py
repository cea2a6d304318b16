"""A folder of stamped FLS fan images: an FLS source for recordings that are not bags.

The stamp convention (one of, checked in this order):

* ``DIR/stamps.csv`` with a header ``file,stamp_ns`` and one row per image: the file name relative to ``DIR``
  and its stamp in integer nanoseconds since the epoch (the FLS clock). Rows may come in any order.
* Otherwise every ``*.png`` / ``*.jpg`` / ``*.jpeg`` / ``*.tif`` / ``*.tiff`` / ``*.bmp`` whose name ends in an
  integer of nanoseconds, alone or after the last ``_`` or ``-``: ``1700000000123456789.png``,
  ``fls_1700000000123456789.png``. Files without such a stamp are an error (naming the first), so a stray file
  cannot shift the stream.

Images are fans in fls3d's layout (apex bottom centre, starboard right), all of one size; colour images are
converted to grey, 16-bit ones are scaled as 16-bit sonar samples (``percentile``,
:mod:`fls3d.io.ros.intensity`). They carry no range scale: the caller gives the fan.
"""

from __future__ import annotations

import csv
import itertools
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.data import FlsPing
from fls3d.io.errors import DatasetError
from fls3d.io.ros.intensity import scale_intensity

__all__ = ["STAMPS_CSV", "fan_folder_stamps", "is_fan_folder", "iter_fan_folder"]

STAMPS_CSV: Final = "stamps.csv"
_SUFFIXES: Final = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
_STAMP: Final = re.compile(r"(?:^|[_-])(\d{10,20})$")


def is_fan_folder(path: Path | str) -> bool:
    """True for a directory with ``stamps.csv`` or with at least one image file (and no dataset/bag marker)."""
    folder = Path(path)
    if not folder.is_dir() or (folder / "metadata.yaml").exists() or (folder / "dataset.toml").exists():
        return False
    if (folder / STAMPS_CSV).is_file():
        return True
    return any(child.suffix.lower() in _SUFFIXES for child in folder.iterdir())


def fan_folder_stamps(path: Path | str) -> list[tuple[int, Path]]:
    """``(stamp_ns, file)`` of every image of the folder, sorted by stamp (module docstring for the convention).

    Raises:
        DatasetError: not a directory, a malformed ``stamps.csv``, an image without a stamp, a listed file that
            is missing, duplicate stamps, or no image at all.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder of fan images")
    entries: list[tuple[int, Path]] = []
    listing = folder / STAMPS_CSV
    if listing.is_file():
        try:
            text = listing.read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as error:
            raise DatasetError(f"{listing}: cannot read ({error})") from error
        reader = csv.DictReader(text.splitlines())
        if reader.fieldnames is None or not {"file", "stamp_ns"} <= set(reader.fieldnames):
            raise DatasetError(f"{listing}: header must name the columns file,stamp_ns")
        for row in reader:
            where = f"{listing} line {reader.line_num}"
            name, stamp = (row.get("file") or "").strip(), (row.get("stamp_ns") or "").strip()
            if not stamp.isdigit():
                raise DatasetError(f"{where}: stamp_ns must be an integer of nanoseconds, got {stamp!r}")
            image = folder / name
            if not name or not image.is_file():
                raise DatasetError(f"{where}: image {name!r} not found")
            entries.append((int(stamp), image))
    else:
        for child in sorted(folder.iterdir()):
            if child.suffix.lower() not in _SUFFIXES:
                continue
            match = _STAMP.search(child.stem)
            if match is None:
                raise DatasetError(
                    f"{child}: no stamp in the file name (name images <stamp_ns>.png or PREFIX_<stamp_ns>.png, or "
                    f"list them in {STAMPS_CSV} with columns file,stamp_ns)"
                )
            entries.append((int(match.group(1)), child))
    if not entries:
        raise DatasetError(f"{folder}: no fan images (expected *.png named by their ns stamp, or {STAMPS_CSV})")
    entries.sort(key=lambda item: item[0])
    for (first, a), (second, b) in itertools.pairwise(entries):
        if first == second:
            raise DatasetError(f"{folder}: {a.name} and {b.name} have the same stamp {first} ns")
    return entries


def _grey(path: Path) -> NDArray[np.uint8]:
    image: NDArray[Any] | None = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DatasetError(f"{path}: cannot decode the image")
    if image.dtype == np.uint16:
        # 16-bit fans as 16-bit FLS data: the same default scaling as ProjectedSonarImage (fls3d.io.ros.intensity)
        image = scale_intensity(image, mode="percentile", where=str(path))
    if image.dtype != np.uint8:
        raise DatasetError(f"{path}: unsupported pixel type {image.dtype} (need 8 or 16 bit)")
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return np.ascontiguousarray(image)


def iter_fan_folder(path: Path | str) -> Iterator[FlsPing]:
    """The folder's fan images one by one, in stamp order, as uint8 grey :class:`FlsPing` s.

    Raises:
        DatasetError: see :func:`fan_folder_stamps`; an undecodable image; images of different sizes.
    """
    shape: tuple[int, int] | None = None
    for stamp, file in fan_folder_stamps(path):
        image = _grey(file)
        if shape is None:
            shape = (int(image.shape[0]), int(image.shape[1]))
        elif image.shape != shape:
            raise DatasetError(
                f"{file}: image is {image.shape[1]} x {image.shape[0]} px, the first was {shape[1]} x {shape[0]}"
            )
        yield FlsPing(stamp_ns=stamp, image=image, source=str(file))
