"""Failed runs leave no empty output folders behind.

A command that creates its ``--out`` folder and then fails (bad input found late, an interrupt before the first
result, a full disk) must not leave that folder behind empty: the next run would find a folder it did not
expect, and a user would take it for a result. :func:`removes_empty_output` wraps a command: it notes which part
of the ``--out`` path did not exist before the command ran and, when the command fails, removes it again if it
holds no result (nothing but empty folders, a run manifest and an empty journal). Results written before the
failure are kept (a rerun resumes from them), and so is any folder that existed before.
"""

from __future__ import annotations

import functools
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import ParamSpec, TypeVar

import typer

__all__ = ["removes_empty_output"]

_P = ParamSpec("_P")
_R = TypeVar("_R")

_BOOKKEEPING = frozenset({"run.json"})
"""Files a command writes before its first result (they say what the run is, not what it found)."""
_JOURNALS = frozenset({"frames.jsonl"})
"""Journals of per-frame results: bookkeeping while empty."""


def _first_missing(path: Path) -> Path | None:
    """The highest folder of ``path`` that does not exist yet (``None`` when ``path`` exists)."""
    probe = path.absolute()
    missing = None
    while not (probe.exists() or probe.is_symlink()) and probe.parent != probe:
        missing = probe
        probe = probe.parent
    return missing


def _holds_results(folder: Path) -> bool:
    for entry in folder.rglob("*"):
        if entry.is_dir() and not entry.is_symlink():
            continue
        if entry.name in _BOOKKEEPING:
            continue
        if entry.name in _JOURNALS and entry.is_file() and entry.stat().st_size == 0:
            continue
        return True
    return False


def removes_empty_output(command: Callable[_P, _R]) -> Callable[_P, _R]:
    """Wrap a typer command whose output folder is its ``out`` parameter (module docstring).

    A ``typer.Exit`` with code 0 is a success; any other exception (an error, a failed verdict's exit 1, an
    interrupt) is a failure.
    """

    @functools.wraps(command)
    def run(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        out = kwargs.get("out")
        created = _first_missing(Path(out)) if isinstance(out, str | Path) else None
        try:
            return command(*args, **kwargs)
        except BaseException as error:
            success = isinstance(error, typer.Exit) and not error.exit_code
            if not success and created is not None and created.is_dir() and not _holds_results(created):
                shutil.rmtree(created, ignore_errors=True)
            raise

    return run
