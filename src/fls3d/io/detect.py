"""Open any recording fls3d reads: native datasets and paper snapshots (by their marker file), ROS bags and
Water Linked ``.sonar`` recordings (by their suffix or magic bytes)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from fls3d.data import NS_PER_S, Dataset, pair_by_timestamp
from fls3d.geometry import GeometryError
from fls3d.io.errors import DatasetError
from fls3d.io.native import DATASET_TOML, read_native
from fls3d.io.reference import DEFAULT_RANGE_MAX, SONAR_NPY, read_snapshot

__all__ = ["detect_layout", "read_dataset"]


def detect_layout(path: Path | str) -> str:
    """``"native"`` for a directory holding ``dataset.toml``, ``"paper"`` for one holding ``sonar.npy``.

    A path to either marker file counts as its directory.

    Raises:
        DatasetError: the path is missing or holds neither marker (the message lists what was expected).
    """
    root = Path(path)
    if root.is_file() and root.name in (DATASET_TOML, SONAR_NPY):
        root = root.parent
    if not root.exists():
        raise DatasetError(f"{root}: no such dataset, bag or recording (no such file or directory)")
    if not root.is_dir():
        raise DatasetError(
            f"{root}: not a recording fls3d reads (expected a dataset or snapshot directory, a ROS bag "
            "(.bag, .mcap, .db3 or a folder with metadata.yaml) or a Water Linked .sonar recording)"
        )
    if (root / DATASET_TOML).is_file():
        return "native"
    if (root / SONAR_NPY).is_file():
        return "paper"
    raise DatasetError(
        f"{root}: not a dataset: expected {DATASET_TOML} (native layout: fls3d simulate / extract) or "
        f"{SONAR_NPY} with sonar_times.npy, points.npy, points_times.npy (the paper's snapshot layout)"
    )


def _check_pairs(dataset: Dataset, max_gap_s: float) -> None:
    if not (math.isfinite(max_gap_s) and max_gap_s >= 0):
        raise DatasetError(f"max_gap_s must be a non-negative number of seconds, got {max_gap_s}")
    if not dataset.pings or dataset.frames(max_gap_s=max_gap_s):
        return
    _, _, gaps_ns = pair_by_timestamp(dataset.fls_stamps_ns, dataset.cloud_stamps_ns)
    nearest = float(np.min(np.abs(gaps_ns))) / NS_PER_S
    raise DatasetError(
        f"{dataset.source}: no cloud has an FLS ping within {max_gap_s} s (the closest pair is {nearest:.3f} s "
        "apart); raise the maximum gap or check the time offset"
    )


def read_dataset(
    path: Path | str,
    *,
    range_max: float | None = None,
    max_gap_s: float | None = None,
    cloud_convention: str = "auto",
    lazy: bool = False,
) -> Dataset:
    """Read a native dataset, a paper snapshot, a ROS bag or a Water Linked recording, whichever ``path`` holds.

    Args:
        path: the dataset directory (or its ``dataset.toml`` / ``sonar.npy``), a ROS 1 ``.bag``, a ROS 2 bag
            (directory with ``metadata.yaml``, or its ``.mcap`` / ``.db3``), or a ``.sonar`` recording. Bags
            are read with their topics detected automatically (see :func:`fls3d.io.rosbag.read_bag` for the
            options ``fls3d extract`` exposes).
        range_max: display range of the FLS images in metres. Snapshots do not store it (default 6 m); for a
            native dataset it replaces the ``dataset.toml`` value (same pixels, another scale).
        cloud_convention: for bags, how PointCloud2 points are read: ``"auto"`` (the known drivers' FRD frames,
            else REP-103 FLU; :func:`fls3d.io.rosbag.cloud_convention_for`), ``"flu"`` or ``"frd"``
            (``--cloud-frame``); ignored for the other layouts, whose clouds are FRD already.
        max_gap_s: if given, require at least one cloud with an FLS ping within this many seconds, so a
            dataset whose two streams do not overlap fails here with the closest gap in the message. The
            dataset itself is returned whole: pairing is :meth:`Dataset.frames`.
        lazy: a native dataset reads each image and cloud when it is accessed (see
            :func:`~fls3d.io.native.read_native`); the other layouts are read whole.

    Returns:
        The :class:`Dataset` (``kind`` ``"native"``, ``"paper"``, ``"bag"`` or ``"sonar"``).

    Raises:
        DatasetError: not a dataset, any reading error (naming the file), an invalid ``range_max``, or no pair
            within ``max_gap_s``.
    """
    if range_max is not None and not (math.isfinite(range_max) and range_max > 0):
        raise DatasetError(f"range_max must be a positive number of metres, got {range_max}")
    from fls3d.io.rosbag import is_bag, read_bag
    from fls3d.io.waterlinked import is_sonar_recording, read_sonar_recording

    if is_bag(path) and Path(path).exists():
        if cloud_convention not in ("auto", "flu", "frd"):
            raise DatasetError(f"cloud_convention must be 'auto', 'flu' or 'frd', got {cloud_convention!r}")
        dataset = read_bag(path, range_max=range_max, cloud_convention=cloud_convention)  # type: ignore[arg-type]
        if max_gap_s is not None:
            _check_pairs(dataset, max_gap_s)
        return dataset
    if is_sonar_recording(path) or Path(path).suffix.lower() == ".sonar":
        # by suffix too, so an empty or foreign ".sonar" file gets the recording reader's message
        return read_sonar_recording(path)
    layout = detect_layout(path)
    if layout == "paper":
        dataset = read_snapshot(path, range_max=DEFAULT_RANGE_MAX if range_max is None else range_max)
    else:
        dataset = read_native(path, lazy=lazy)
        if range_max is not None and range_max != dataset.fan.range_max:
            try:
                fan = dataset.fan.with_range_max(range_max)
            except GeometryError as error:
                raise DatasetError(f"{dataset.source}: {error}") from error
            dataset = replace(dataset, fan=fan)
    if max_gap_s is not None:
        _check_pairs(dataset, max_gap_s)
    return dataset
