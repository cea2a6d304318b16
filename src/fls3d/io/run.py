"""Run folders: the one owner of what ``fls3d calibrate`` and ``fls3d denoise`` write, and of reading it back.

A run folder holds one run. ``run.json`` (the manifest, written before any result) says which: the command, the
dataset (its resolved path and a cheap fingerprint of its files: names, sizes and modification stamps, see
:func:`dataset_fingerprint`) and a key of every option that shapes the results. A rerun into the same folder

* resumes when the command, the dataset path and the options match (frames whose data changed are recomputed:
  the per-frame results carry a digest of their own data, :func:`fls3d.calib.frame_key`);
* is refused, with a one-line :class:`RunFolderError`, when the folder holds another run (another dataset,
  other options) or files that look like a run without a manifest; ``overwrite=True`` removes the old run's
  files (every entry the layout owns, stale overlays and clouds included) before the new run starts.

The layouts (:data:`CALIBRATE_LAYOUT`, :data:`DENOISE_LAYOUT`) list the entries a run owns; files the layout
does not own are never touched. :func:`check_output_dir` checks, before any work starts, that a folder can be
created and written, without creating it, so a run that fails early leaves no empty folder behind
(:meth:`RunFolder.discard_if_empty`).

The calibration run's files: ``calibration.json`` (:meth:`RunFolder.read_json` / :meth:`RunFolder.write_json`),
``calibration.toml``, ``frames.csv`` (:meth:`RunFolder.read_csv` / :meth:`RunFolder.write_csv`), ``frames.jsonl``
(the journal: :meth:`RunFolder.read_journal`, :meth:`RunFolder.journal`, :meth:`RunFolder.compact_journal`) and
``overlays/``. Everything is plain data (dicts, lists, strings), so this module needs nothing above
:mod:`fls3d.data`; every write is atomic (:mod:`fls3d.io.atomic`) except the journal's appends, which are
flushed and fsynced line by line (a torn last line is skipped on reading).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fls3d.io.atomic import atomic_write_text
from fls3d.io.errors import DatasetError

__all__ = [
    "CALIBRATE_LAYOUT",
    "CALIBRATION_JSON",
    "CALIBRATION_TOML",
    "DENOISE_LAYOUT",
    "FRAMES_CSV",
    "JOURNAL",
    "MANIFEST",
    "OVERLAYS",
    "RunFolder",
    "RunFolderError",
    "RunLayout",
    "check_output_dir",
    "dataset_fingerprint",
    "find_run_folder",
]

MANIFEST = "run.json"
CALIBRATION_JSON = "calibration.json"
CALIBRATION_TOML = "calibration.toml"
FRAMES_CSV = "frames.csv"
JOURNAL = "frames.jsonl"
OVERLAYS = "overlays"


class RunFolderError(DatasetError):
    """An output folder that cannot be used: not creatable, a file, not writable, or holding another run."""


@dataclass(frozen=True)
class RunLayout:
    """What a command's run folder holds.

    Attributes:
        command: the command that writes it (``"calibrate"``, ``"denoise"``).
        entries: the files and folders a run owns (removed by ``overwrite``).
        markers: entries whose presence without a manifest means an older run is there.
    """

    command: str
    entries: tuple[str, ...]
    markers: tuple[str, ...]


CALIBRATE_LAYOUT = RunLayout(
    command="calibrate",
    entries=(MANIFEST, CALIBRATION_JSON, CALIBRATION_TOML, FRAMES_CSV, JOURNAL, OVERLAYS),
    markers=(CALIBRATION_JSON, CALIBRATION_TOML, FRAMES_CSV, JOURNAL),
)
DENOISE_LAYOUT = RunLayout(
    command="denoise",
    entries=(MANIFEST, "summary.json", "clouds", "keep", "frames"),
    markers=("summary.json", "clouds", "keep", "frames"),
)


def check_output_dir(path: Path, *, option: str = "--out") -> None:
    """Check, without creating anything, that ``path`` is or can become a writable folder.

    Raises:
        RunFolderError: ``path`` is a file, lies under a file, or the folder (or its nearest existing parent)
            is not writable.
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise RunFolderError(f"{option} {target}: is a file, not a folder")
    probe = target
    while not probe.exists():
        parent = probe.parent
        if parent == probe:
            break
        probe = parent
    if not probe.is_dir():
        raise RunFolderError(f"{option} {target}: cannot be created, {probe} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        what = "is not writable" if probe == target else f"cannot be created ({probe} is not writable)"
        raise RunFolderError(f"{option} {target}: {what}")


def dataset_fingerprint(path: Path) -> str:
    """A cheap fingerprint of a dataset's files: a hash of every file's relative name, size and modification
    stamp (nanoseconds), for a folder (recursively) or a single file (a bag, a ``.sonar`` recording). Changes
    when a file is added, removed, rewritten or touched; reads no file content."""
    source = Path(path)
    digest = hashlib.sha256()
    files = [source] if source.is_file() else sorted(p for p in source.rglob("*") if p.is_file())
    for file in files:
        stat = file.stat()
        name = file.name if file == source else file.relative_to(source).as_posix()
        digest.update(f"{name}\0{stat.st_size}\0{stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()[:16]


def find_run_folder(path: Path) -> Path:
    """The folder of a calibration run given either the folder or a file in it (``calibration.json``/``.toml``)."""
    source = Path(path)
    return source if source.is_dir() else source.parent


class RunFolder:
    """One run's folder (module docstring). Nothing is created until :meth:`claim`."""

    def __init__(self, path: Path, layout: RunLayout) -> None:
        self.path = Path(path)
        self.layout = layout
        self._created: Path | None = None

    def file(self, name: str) -> Path:
        """The path of entry ``name`` inside the folder."""
        return self.path / name

    def manifest(self) -> dict[str, Any] | None:
        """The manifest of the run in the folder, ``None`` when there is none (or it is unreadable)."""
        document = self.read_json(MANIFEST)
        return document if isinstance(document, dict) else None

    def holds_a_run(self) -> bool:
        """True when the folder holds a manifest or any of the layout's marker entries."""
        return self.file(MANIFEST).exists() or any(self.file(name).exists() for name in self.layout.markers)

    def claim(self, identity: dict[str, Any], *, overwrite: bool) -> str:
        """Make the folder this run's, creating it when needed.

        Args:
            identity: ``{"dataset": resolved path, "fingerprint": ..., "options": key, ...}``, JSON-compatible.
            overwrite: remove another run's files instead of refusing.

        Returns:
            ``"new"`` (empty or new folder), ``"resume"`` (the same run: its results may be reused),
            ``"resume-changed"`` (the same run, but the dataset's files changed since) or ``"replaced"``.

        Raises:
            RunFolderError: the folder holds another run and ``overwrite`` is False, or it cannot be written.
        """
        check_output_dir(self.path)
        previous = self.manifest()
        state = "new"
        if self.holds_a_run():
            same = (
                previous is not None
                and previous.get("command") == self.layout.command
                and previous.get("dataset") == identity.get("dataset")
                and previous.get("options") == identity.get("options")
            )
            if overwrite:
                self.remove_run()
                state = "replaced"
            elif not same or previous is None:
                raise RunFolderError(self._refusal(previous, identity))
            else:
                state = "resume" if previous.get("fingerprint") == identity.get("fingerprint") else "resume-changed"
        if not self.path.exists():
            highest = self.path
            while not highest.parent.exists():
                highest = highest.parent
            try:
                self.path.mkdir(parents=True)
            except OSError as error:
                raise RunFolderError(f"--out {self.path}: cannot be created ({error.strerror})") from error
            self._created = highest
        self.write_json(MANIFEST, {"command": self.layout.command, **identity})
        return state

    def _refusal(self, previous: dict[str, Any] | None, identity: dict[str, Any]) -> str:
        if previous is None:
            what = "files of an earlier run without its run.json"
        elif previous.get("command") != self.layout.command:
            what = f"a {previous.get('command')} run"
        elif previous.get("dataset") != identity.get("dataset"):
            what = f"a run of another dataset ({previous.get('dataset')})"
        else:
            what = "a run with other options"
        return f"--out {self.path} holds {what}; pass --overwrite to replace that run, or choose another --out"

    def remove_run(self) -> None:
        """Remove every entry the layout owns (files and folders), nothing else."""
        for name in self.layout.entries:
            entry = self.file(name)
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            elif entry.exists() or entry.is_symlink():
                entry.unlink()

    def discard_if_empty(self) -> bool:
        """After a failed run: remove the folder (and the parents this run created for it) if this run created it
        and it holds nothing but the manifest and an empty journal. Returns True when removed."""
        if self._created is None or not self.path.is_dir():
            return False
        for entry in self.path.iterdir():
            if entry.name == MANIFEST:
                continue
            if entry.name == JOURNAL and entry.is_file() and entry.stat().st_size == 0:
                continue
            if entry.is_dir() and not any(entry.iterdir()):
                continue
            return False
        shutil.rmtree(self._created)
        return True

    def read_json(self, name: str) -> Any:
        """The JSON document ``name``; ``None`` when it is missing or unreadable."""
        path = self.file(name)
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return None

    def write_json(self, name: str, document: Any) -> None:
        """Write ``document`` as ``name`` (atomically, indented)."""
        atomic_write_text(self.file(name), json.dumps(document, indent=2) + "\n")

    def write_csv(self, name: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        """Write a CSV table (atomically)."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)
        atomic_write_text(self.file(name), buffer.getvalue())

    def read_csv(self, name: str) -> list[dict[str, str]]:
        """The rows of CSV table ``name`` as dicts keyed by the header.

        Raises:
            RunFolderError: the file is missing or not a CSV table.
        """
        path = self.file(name)
        try:
            with open(path, encoding="utf-8", newline="") as handle:
                return list(csv.DictReader(handle))
        except (OSError, UnicodeDecodeError, csv.Error) as error:
            raise RunFolderError(f"{path}: not a readable table ({error})") from error

    def read_journal(self) -> list[dict[str, Any]]:
        """The journal's records; unreadable lines (a torn last line) are skipped."""
        path = self.file(JOURNAL)
        if not path.is_file():
            return []
        records = []
        with open(path, encoding="utf-8", errors="replace") as handle:
            for line in handle:
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(record, dict):
                    records.append(record)
        return records

    @contextlib.contextmanager
    def journal(self) -> Iterator[Callable[[dict[str, Any]], None]]:
        """Open the journal for appending; yields ``append(record)``, which flushes and fsyncs each line."""
        with open(self.file(JOURNAL), "a", encoding="utf-8") as handle:

            def append(record: dict[str, Any]) -> None:
                handle.write(json.dumps(record) + "\n")
                handle.flush()
                os.fsync(handle.fileno())

            yield append

    def compact_journal(self, records: Sequence[dict[str, Any]]) -> None:
        """Replace the journal by ``records`` (atomically): a finished run keeps only its own results."""
        atomic_write_text(self.file(JOURNAL), "".join(json.dumps(record) + "\n" for record in records))
