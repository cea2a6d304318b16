"""The measured part of the mount: what the paper's 4-parameter model cannot see (x, z, roll, pitch).

theta estimates the 3D sonar's lateral offset ``d_y`` and yaw ``psi`` in the FLS frame; the forward and vertical
offsets and the roll and pitch between the two sonars are invisible to it and must come from a tape measure or a
CAD drawing. A :class:`Mount` holds them in fls3d's FRD convention (pose of the 3D sonar in the FLS frame,
metres, radians). :func:`parse_mount` reads them from

* a CLI string ``x,z,roll,pitch`` (metres, metres, degrees, degrees; FRD: z down, pitch nose up positive about
  the starboard axis), e.g. ``--mount 0.12,0.08,0,-3``;
* a YAML file with a ``mount`` map (or top-level keys) ``x_m, z_m, roll_deg, pitch_deg`` (FRD), e.g.
  ``mount: {x_m: 0.12, z_m: 0.08, roll_deg: 0, pitch_deg: -3}``, and optionally the measurement's one-sigma
  accuracy ``accuracy_m`` (of x and z) and ``accuracy_deg`` (of roll and pitch);
* a URDF snippet (a file holding ``<origin xyz="x y z" rpy="roll pitch yaw"/>``, REP-103 FLU, radians, the pose
  of the 3D sonar in the FLS frame): converted to FRD (``z``, ``pitch`` negated); its ``y`` and ``yaw`` are
  ignored, as theta estimates them.

:func:`full_pose_frd` merges a mount with an estimated theta into the 6-DoF pose ``[R | t]`` with
``R = Rz(psi) Ry(pitch) Rx(roll)`` and ``t = (x, d_y, z)``; ``calibrate --mount`` can reuse :func:`parse_mount`.

A mount also carries how well it was measured (:attr:`Mount.length_accuracy`, :attr:`Mount.angle_accuracy`:
one sigma; a tape measure's 1 cm and about 0.5 deg unless the user says otherwise): the full model's held values
carry that uncertainty into the estimated ones' intervals.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import TAPE_ANGLE_ACCURACY, TAPE_LENGTH_ACCURACY, Calibration, rotation_rpy
from fls3d.io.errors import DatasetError

__all__ = ["TAPE_ANGLE_ACCURACY", "TAPE_LENGTH_ACCURACY", "Mount", "full_pose_frd", "parse_mount"]


_OFFSET_LIMIT_M = 10.0
"""Largest forward or vertical offset a mount may hold: offsets measured in centimetres (12 for 0.12 m) exceed it."""


@dataclass(frozen=True)
class Mount:
    """Measured pose parts of the 3D sonar in the FLS frame (FRD, metres, radians) and where they came from.

    ``length_accuracy`` (metres, of x and z) and ``angle_accuracy`` (radians, of roll and pitch) are the
    measurement's one-sigma accuracy, positive.
    """

    x: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    source: str = "assumed 0"
    length_accuracy: float = TAPE_LENGTH_ACCURACY
    angle_accuracy: float = TAPE_ANGLE_ACCURACY

    def __post_init__(self) -> None:
        for name in ("x", "z", "roll", "pitch", "length_accuracy", "angle_accuracy"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise DatasetError(f"mount {self.source}: {name} must be a finite number, got {value}")
        for name in ("length_accuracy", "angle_accuracy"):
            if getattr(self, name) <= 0:
                raise DatasetError(f"mount {self.source}: {name} must be positive, got {getattr(self, name)}")
        for name in ("x", "z"):
            value = getattr(self, name)
            if abs(value) > _OFFSET_LIMIT_M:
                raise DatasetError(
                    f"mount {self.source}: {name} {value:g} m is more than {_OFFSET_LIMIT_M:g} m between two sonars on "
                    f"one vehicle; the offsets are in metres (in centimetres that would be {value / 100:g} m)"
                )
        for name in ("roll", "pitch"):
            if abs(getattr(self, name)) > math.pi / 2:
                raise DatasetError(
                    f"mount {self.source}: {name} {math.degrees(getattr(self, name)):.1f} deg is beyond +-90 deg"
                )


def _number(value: Any, *, what: str, where: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: {what} must be a number, got {value!r}") from error
    if not math.isfinite(number):
        raise DatasetError(f"{where}: {what} must be finite, got {value!r}")
    return number


def _from_string(text: str) -> Mount:
    where = f"--mount {text!r}"
    parts = [part.strip() for part in text.split(",")]
    if len(parts) != 4:
        raise DatasetError(f"{where}: expected x_m,z_m,roll_deg,pitch_deg (4 numbers), got {len(parts)}")
    x, z, roll, pitch = (
        _number(p, what=n, where=where) for p, n in zip(parts, ("x", "z", "roll", "pitch"), strict=True)
    )
    return Mount(x=x, z=z, roll=math.radians(roll), pitch=math.radians(pitch), source=f"measured (--mount {text})")


_NEAR_HALF_TURN_RAD = 0.1
"""A URDF roll or pitch this close to +-pi (about 6 deg) is read as a half turn (an upside-down sensor), not as
degrees written where radians belong (3.14 deg would be a plausible value, but so is an exact half turn)."""


def _from_urdf(text: str, where: str) -> Mount:
    try:
        root = ET.fromstring(text.strip())
    except ET.ParseError as error:
        raise DatasetError(f"{where}: not a URDF snippet ({error})") from error
    origin = root if root.tag == "origin" else root.find(".//origin")
    if origin is None:
        raise DatasetError(f"{where}: the URDF snippet has no <origin xyz=... rpy=...> element")
    xyz = (origin.get("xyz") or "0 0 0").split()
    rpy = (origin.get("rpy") or "0 0 0").split()
    if len(xyz) != 3 or len(rpy) != 3:
        raise DatasetError(f"{where}: <origin> needs xyz and rpy of 3 numbers each")
    x, _, z = (_number(v, what="xyz", where=where) for v in xyz)
    roll, pitch, _ = (_number(v, what="rpy", where=where) for v in rpy)
    for name, value in (("roll", roll), ("pitch", pitch)):
        if abs(value) > math.pi / 2 and abs(abs(value) - math.pi) < _NEAR_HALF_TURN_RAD:
            # a correct URDF of a sensor turned upside down, not a unit slip: the mount model cannot hold it
            raise DatasetError(
                f"{where}: URDF {name} {value:g} rad is a half turn ({math.degrees(value):.0f} deg): the mount holds "
                "roll and pitch within +-90 deg. A 3D sonar rolled 180 deg about x is the other cloud convention "
                "(y and z negated): re-extract with the other --cloud-frame (flu / frd) and give the mount without "
                "the half turn"
            )
        if abs(value) > math.pi / 2:
            # the likeliest cause: degrees written where URDF wants radians (a 10 deg pitch written as 10)
            raise DatasetError(
                f"{where}: URDF rpy is in radians, and {name} {value:g} rad is {math.degrees(value):.0f} deg, beyond "
                f"+-90 deg between two sonars on one vehicle. Was it written in degrees? {value:g} deg is "
                f"{math.radians(value):.4f} rad: write that (or give --mount x_m,z_m,roll_deg,pitch_deg)"
            )
    # FLU -> FRD: diag(1, -1, -1) negates z and the rotation about y (pitch); x and roll are unchanged.
    return Mount(x=x, z=-z, roll=roll, pitch=-pitch, source=f"measured ({where}, URDF FLU converted to FRD)")


def _from_yaml(text: str, where: str) -> Mount:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        document = YAML(typ="safe").load(text)
    except YAMLError as error:
        raise DatasetError(f"{where}: not YAML ({error})") from error
    table = document.get("mount", document) if isinstance(document, dict) else None
    if not isinstance(table, dict):
        raise DatasetError(f"{where}: expected a map with x_m, z_m, roll_deg, pitch_deg (optionally under 'mount')")
    known = {"x_m", "z_m", "roll_deg", "pitch_deg", "accuracy_m", "accuracy_deg"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise DatasetError(
            f"{where}: unknown mount keys {', '.join(map(str, unknown))} (known: {', '.join(sorted(known))})"
        )
    values = {
        key: _number(table.get(key, 0.0), what=key, where=where) for key in known - {"accuracy_m", "accuracy_deg"}
    }
    accuracy = {
        "length_accuracy": _number(table.get("accuracy_m", TAPE_LENGTH_ACCURACY), what="accuracy_m", where=where),
        "angle_accuracy": math.radians(
            _number(table.get("accuracy_deg", math.degrees(TAPE_ANGLE_ACCURACY)), what="accuracy_deg", where=where)
        ),
    }
    for key, value in zip(("accuracy_m", "accuracy_deg"), accuracy.values(), strict=True):
        if value <= 0:
            raise DatasetError(f"{where}: {key} must be positive (a one-sigma accuracy), got {table[key]!r}")
    return Mount(
        x=values["x_m"],
        z=values["z_m"],
        roll=math.radians(values["roll_deg"]),
        pitch=math.radians(values["pitch_deg"]),
        source=f"measured ({where})",
        **accuracy,
    )


def parse_mount(value: str | Path) -> Mount:
    """A :class:`Mount` from a CLI string ``x,z,roll_deg,pitch_deg`` or a YAML / URDF file (module docstring).

    Raises:
        DatasetError: a string that is not four numbers, an unreadable or malformed file, a non-finite value, or
            a roll or pitch beyond 90 degrees; the message names the file or the option.
    """
    if isinstance(value, str) and "," in value and not Path(value).exists():
        return _from_string(value)
    path = Path(value)
    if not path.is_file():
        raise DatasetError(f"{path}: mount file not found (or give --mount x_m,z_m,roll_deg,pitch_deg)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path}: cannot read the mount file ({error})") from error
    if text.lstrip().startswith("<"):
        return _from_urdf(text, str(path))
    return _from_yaml(text, str(path))


def full_pose_frd(calibration: Calibration, mount: Mount | None = None) -> NDArray[np.float64]:
    """4 x 4 FRD pose of the 3D sonar in the FLS frame: estimated ``d_y``, ``psi`` merged with ``mount``.

    ``R = Rz(psi) Ry(pitch) Rx(roll)``, ``t = (x, d_y, z)``; without a mount x, z, roll and pitch are 0 (the
    paper's rigid part).
    """
    part = mount or Mount()
    pose = np.eye(4)
    pose[:3, :3] = rotation_rpy(part.roll, part.pitch, calibration.psi)
    pose[:3, 3] = [part.x, calibration.dy, part.z]
    return pose
