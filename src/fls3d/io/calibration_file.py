"""Calibration files: the authors' TOML (``[calibration_params]``) and fls3d's ``calibration.json``.

The TOML table is read and written exactly as the paper authors' tool does (``dy``, ``psi``, ``radius_scale``,
``az_scale``; metres, radians, -, -), so a file can be swapped between the two tools; fls3d's own tables (spread,
provenance, ...) follow it and are ignored by their reader.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w

from fls3d.geometry import TOML_KEYS, TOML_TABLE, Calibration, GeometryError
from fls3d.io._checks import json_compatible
from fls3d.io.atomic import atomic_write_text
from fls3d.io.errors import DatasetError

__all__ = ["RIGID6_TABLE", "read_calibration", "write_calibration_toml"]


_DY_LIMIT_M = 10.0
"""Largest ``|dy|`` a calibration file may hold: two sonars on one vehicle are never 10 m apart, while a dy
written in millimetres (-264.5 for -0.2645 m) is; refusing it beats exporting a 264 m transform."""


def _from_params(params: Any, *, where: str) -> Calibration:
    if not isinstance(params, Mapping):
        raise DatasetError(f"{where}: expected an object with {', '.join(TOML_KEYS)}")
    missing = [key for key in TOML_KEYS if key not in params]
    if missing:
        raise DatasetError(f"{where}: lacks {', '.join(missing)}")
    values = []
    for key in TOML_KEYS:
        value = params[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise DatasetError(f"{where}: {key} must be a finite number, got {value!r}")
        if key in ("radius_scale", "az_scale") and value <= 0:
            raise DatasetError(f"{where}: {key} must be positive (a scale of the FLS display), got {value!r}")
        if key == "psi" and abs(value) > math.pi:
            raise DatasetError(
                f"{where}: psi must be in radians within [-pi, pi], got {value!r} (in degrees that would be "
                f"{math.radians(value):.4f} rad)"
            )
        if key == "dy" and abs(value) > _DY_LIMIT_M:
            raise DatasetError(
                f"{where}: dy must be in metres, got {value!r} m, more than {_DY_LIMIT_M:g} m between two sonars "
                f"on one vehicle (in millimetres that would be {value / 1000:.4f} m)"
            )
        values.append(float(value))
    try:
        return Calibration(*values)
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from error


def read_calibration(path: Path | str) -> Calibration:
    """Read theta from a calibration file.

    Two formats, told apart by the ``.json`` suffix or a leading ``{``:

    * TOML with the authors' ``[calibration_params]`` table (other tables ignored);
    * JSON with a ``"params"`` object holding the same four keys.

    A full-model calibration (``"model": "rigid6"`` with a ``"pose"`` in JSON, or a ``[rigid6]`` table in TOML)
    comes back as a ``model="rigid6"`` :class:`Calibration`; other readers still see its theta.

    Args:
        path: the file.

    Returns:
        The :class:`Calibration` (``dy`` metres, ``psi`` radians, ``radius_scale`` -> ``s_r``, ``az_scale`` ->
        ``s_alpha``).

    Raises:
        DatasetError: missing or unreadable file, invalid TOML or JSON, a missing table or key, or a non-finite
            or non-positive-scale value; the message names the file.
    """
    source = Path(path)
    if source.is_dir():
        inside = [name for name in ("calibration.json", "calibration.toml") if (source / name).is_file()]
        hint = f"; did you mean {source / inside[0]}?" if inside else ""
        raise DatasetError(f"{source}: a directory, not a calibration file (.json or .toml){hint}")
    if not source.is_file():
        raise DatasetError(f"{source}: calibration file not found")
    try:
        text = source.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise DatasetError(f"{source}: cannot read ({error})") from error
    if source.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        try:
            document = json.loads(text)
        except json.JSONDecodeError as error:
            raise DatasetError(f"{source}: not valid JSON ({error})") from error
        if not isinstance(document, Mapping) or "params" not in document:
            raise DatasetError(f'{source}: a JSON calibration needs a "params" object')
        theta = _from_params(document["params"], where=f"{source}: params")
        model = document.get("model", "paper")
        if model not in ("paper", "rigid6"):
            # a model this version does not know (a newer fls3d's): its params alone would be applied wrongly
            raise DatasetError(
                f"{source}: calibration model {model!r} is not one this fls3d reads (paper, rigid6); it was written "
                f"by fls3d {document.get('version', '(unknown version)')}"
            )
        if model == "rigid6":
            observable = document.get("observable")
            held = [name for name, seen in observable.items() if not seen] if isinstance(observable, Mapping) else []
            return _rigid6(theta, document.get("pose"), document.get("scales"), held, where=str(source))
        return theta
    try:
        toml_document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise DatasetError(f"{source}: not valid TOML ({error})") from error
    if TOML_TABLE not in toml_document:
        raise DatasetError(f"{source}: no [{TOML_TABLE}] table")
    theta = _from_params(toml_document[TOML_TABLE], where=f"{source}: [{TOML_TABLE}]")
    if RIGID6_TABLE in toml_document:
        table = toml_document[RIGID6_TABLE]
        if not isinstance(table, Mapping):
            raise DatasetError(f"{source}: [{RIGID6_TABLE}] must be a table")
        held = table.get("held", [])
        return _rigid6(theta, table.get("pose"), table.get("scales"), held, where=f"{source}: [{RIGID6_TABLE}]")
    return theta


RIGID6_TABLE = "rigid6"
"""TOML table of a full-model calibration: ``pose`` {x, y, z, roll, pitch, yaw} (m, rad), ``scales`` {s_r,
s_alpha}, ``held`` (names not estimated); ``calibration.json`` holds the same as ``"model": "rigid6"``,
``"pose"``, ``"scales"`` and ``"observable"`` {name: bool}."""


def _rigid6(theta: Calibration, pose: Any, scales: Any, held: Any, *, where: str) -> Calibration:
    """A ``model="rigid6"`` calibration from a pose table and optional scales (default: theta's)."""
    from fls3d.geometry import MountPose, Rigid6, calibration_from_rigid6

    if not isinstance(pose, Mapping):
        raise DatasetError(f"{where}: a rigid6 calibration needs a pose object {{x, y, z, roll, pitch, yaw}}")
    s_r, s_alpha = theta.s_r, theta.s_alpha
    if scales is not None:
        if not isinstance(scales, Mapping) or not {"s_r", "s_alpha"} <= set(scales):
            raise DatasetError(f"{where}: scales must hold s_r and s_alpha")
        s_r, s_alpha = scales["s_r"], scales["s_alpha"]
    try:
        if not isinstance(held, list | tuple) or not all(isinstance(name, str) for name in held):
            raise DatasetError(f"{where}: held must be a list of parameter names")
        model = Rigid6(MountPose.from_dict(pose, source=f"{where} pose"), s_r, s_alpha)
        return calibration_from_rigid6(model, held=held)
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from error


def write_calibration_toml(
    path: Path | str,
    calibration: Calibration,
    *,
    extra_tables: Mapping[str, Mapping[str, Any]] | None = None,
) -> None:
    """Write theta as the authors' TOML, then fls3d's extra tables, atomically.

    The first lines are exactly :meth:`Calibration.to_toml` (``[calibration_params]`` with ``dy``, ``psi``,
    ``radius_scale``, ``az_scale`` in that order); ``extra_tables`` follow, written by ``tomli_w``.

    Args:
        path: the file to create or replace (missing parent directories are created).
        calibration: theta.
        extra_tables: table name -> JSON-compatible table without ``None`` values (TOML has no null), e.g.
            ``{"spread": {...}, "provenance": {...}}``; may not reuse ``calibration_params``.

    Raises:
        DatasetError: an invalid extra table (the message names the key) or an unwritable file.
    """
    target = Path(path)
    text = calibration.to_toml()
    if extra_tables:
        tables: dict[str, Any] = {}
        for name, table in extra_tables.items():
            if name == TOML_TABLE:
                raise DatasetError(f"{target}: extra table name {TOML_TABLE!r} is reserved for theta")
            if not isinstance(table, Mapping):
                raise DatasetError(f"{target}: extra table {name!r} must be a mapping, got {type(table).__name__}")
            tables[name] = json_compatible(table, where=f"{target}: [{name}]", allow_none=False)
        text += "\n" + tomli_w.dumps(tables)
    atomic_write_text(target, text, make_parents=True)
