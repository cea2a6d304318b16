"""A calibration as a transform a robot can use: ROS 2 / ROS 1 static transform commands, URDF, YAML and JSON.

The paper's theta is a rigid part ``(d_y, psi)`` and a non-rigid part ``(s_r, s_alpha)``. The rigid part maps a
3D-sonar point to the FLS frame (both FRD, metres)::

    x_f = cos(psi) x - sin(psi) y
    y_f = sin(psi) x + cos(psi) y + d_y
    z_f = z

so the pose of the 3D sonar in the FLS frame is a yaw ``psi`` about FRD z (down) and a translation
``(0, d_y, 0)``: ``T_fls_sonar3d = [Rz(psi) | (0, d_y, 0)]`` (:func:`rigid_pose_frd`).

ROS uses REP-103 FLU frames (x forward, y left, z up). The same physical pose between the FLU twins of the two
frames is ``C T C`` with ``C = diag(1, -1, -1)`` (:func:`fls3d.geometry.frd_to_flu`): translation
``(0, -d_y, 0)`` and a yaw of ``-psi`` about FLU z (a turn about z-down is the opposite turn about z-up).

Every export states its direction: parent (the FLS, default ``fls_link``) -> child (the 3D sonar, default
``sonar3d_link``), i.e. the pose of the child frame in the parent frame, ``p_parent = R p_child + t``, which is
what ``static_transform_publisher`` and a URDF fixed joint mean. The scales ``s_r`` and ``s_alpha`` are FLS
display scales (range and azimuth of the fan image), not part of any rigid transform; they are written where a
ROS user would look for them (a comment, a custom URDF element, a ``projection`` map) and read back when present.

The functions here build and parse text; :func:`write_export` is the only one that writes a file (atomically).
"""

from __future__ import annotations

import json
import math
import re
import shlex
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.geometry import Calibration, GeometryError, frd_to_flu, rotation_rpy, rpy_from_rotation
from fls3d.io.atomic import atomic_write_text
from fls3d.io.errors import DatasetError
from fls3d.io.mount import Mount, full_pose_frd

__all__ = [
    "DEFAULT_CHILD_FRAME",
    "DEFAULT_PARENT_FRAME",
    "EXPORT_FORMATS",
    "EXPORT_TARGETS",
    "ExportTarget",
    "RosTransform",
    "calibration_from_pose_frd",
    "export_calibration",
    "parse_export",
    "quaternion_to_rotation",
    "rigid_pose_frd",
    "ros_transform",
    "rotation_to_quaternion",
    "write_export",
]

"""Formats :func:`export_calibration` writes and :func:`parse_export` reads."""

DEFAULT_PARENT_FRAME: Final = "fls_link"
DEFAULT_CHILD_FRAME: Final = "sonar3d_link"

_CONVENTION = "REP-103 FLU (x forward, y left, z up), converted from fls3d's FRD frames with diag(1, -1, -1)"
_SCALES_NOTE = (
    "radius_scale and az_scale are FLS display scales of the paper's model (fan range and azimuth), "
    "not part of the rigid transform"
)
_ROS1_PERIOD_MS = 100
_FRAME_NAME = re.compile(r"^[A-Za-z0-9_./~-]+$")
_SCALES_LINE = re.compile(r"fls3d projection:\s*radius_scale=(\S+)\s+az_scale=(\S+)")


# --- poses and rotations -------------------------------------------------------------------------------------


def rigid_pose_frd(calibration: Calibration) -> NDArray[np.float64]:
    """4 x 4 pose of the 3D sonar in the FLS frame, both FRD: ``[Rz(psi) | (0, d_y, 0)]`` (module docstring).

    ``p_fls = T @ p_sonar3d`` reproduces the rigid part of the paper's model (``z`` unchanged).
    """
    pose = np.eye(4)
    pose[:3, :3] = rotation_rpy(0.0, 0.0, calibration.psi)
    pose[1, 3] = calibration.dy
    return pose


def calibration_from_pose_frd(
    pose: ArrayLike, *, s_r: float = 1.0, s_alpha: float = 1.0, where: str = "pose"
) -> tuple[Calibration, dict[str, float]]:
    """The paper's theta closest to a 6-DoF FRD pose of the 3D sonar in the FLS frame, and what it leaves out.

    ``psi`` is the pose's yaw (Z-Y-X, about FRD z) and ``d_y`` its lateral (FRD y, starboard) translation; the
    model has no place for the forward and vertical offsets or for roll and pitch, which are returned (metres,
    radians) as ``{"dx_m", "dz_m", "roll_rad", "pitch_rad"}`` so a caller can report them.

    Args:
        pose: 4 x 4 rigid pose ``T_fls_sonar3d`` (FRD, metres).
        s_r, s_alpha: the non-rigid scales to put in the result (a pose carries none).
        where: names the source in error messages.

    Raises:
        DatasetError: not a finite 4 x 4 rigid pose.
    """
    matrix = _checked_pose(pose, where=where)
    roll, pitch, yaw = rpy_from_rotation(matrix[:3, :3])
    try:
        calibration = Calibration(dy=float(matrix[1, 3]), psi=yaw, s_r=s_r, s_alpha=s_alpha)
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from error
    dropped = {"dx_m": float(matrix[0, 3]), "dz_m": float(matrix[2, 3]), "roll_rad": roll, "pitch_rad": pitch}
    return calibration, dropped


def _checked_pose(pose: ArrayLike, *, where: str) -> NDArray[np.float64]:
    try:
        matrix = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: a pose must be a 4 x 4 matrix of numbers") from error
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise DatasetError(f"{where}: a pose must be a finite 4 x 4 matrix, got shape {matrix.shape}")
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise DatasetError(f"{where}: the 3 x 3 block of the pose is not a rotation")
    return matrix


def rotation_to_quaternion(rotation: ArrayLike) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` of a 3 x 3 rotation (ROS order), with ``w >= 0``."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise GeometryError(f"rotation must be 3 x 3, got shape {r.shape}")
    # Shepperd's method: branch on the largest diagonal term so the square root never sees a tiny number.
    trace = float(np.trace(r))
    if trace > max(r[0, 0], r[1, 1], r[2, 2]):
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        w, x, y, z = (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        w, x, y, z = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        w, x, y, z = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    sign = 1.0 if w >= 0 else -1.0
    return (sign * x / norm, sign * y / norm, sign * z / norm, sign * w / norm)


def quaternion_to_rotation(quaternion: ArrayLike) -> NDArray[np.float64]:
    """3 x 3 rotation of a quaternion ``(x, y, z, w)`` (ROS order); it is normalised first.

    Raises:
        GeometryError: not 4 finite numbers, or a zero quaternion.
    """
    q = np.asarray(quaternion, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise GeometryError(f"a quaternion must be 4 finite numbers (x, y, z, w), got {q.tolist()}")
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise GeometryError("a quaternion must not be zero")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# --- the exported transform ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RosTransform:
    """A static transform as ROS means it: the pose of ``child`` in ``parent`` (REP-103 FLU, metres, radians).

    Attributes:
        parent: parent frame id (the FLS).
        child: child frame id (the 3D sonar).
        translation: ``(x, y, z)`` of the child origin in the parent frame, metres, FLU.
        rotation_xyzw: unit quaternion of the child axes in the parent frame, ``(x, y, z, w)``.
        radius_scale: the FLS range display scale ``s_r``, if the text carried it.
        az_scale: the FLS azimuth display scale ``s_alpha``, if the text carried it.
    """

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]
    radius_scale: float | None = None
    az_scale: float | None = None
    measured: Mount | None = None
    rpy_exact: tuple[float, float, float] | None = None

    @property
    def matrix(self) -> NDArray[np.float64]:
        """4 x 4 pose ``T_parent_child`` in FLU: ``p_parent = T @ p_child``."""
        pose = np.eye(4)
        pose[:3, :3] = quaternion_to_rotation(self.rotation_xyzw)
        pose[:3, 3] = self.translation
        return pose

    @property
    def rpy(self) -> tuple[float, float, float]:
        """``(roll, pitch, yaw)`` radians, fixed axes X-Y-Z (``R = Rz(yaw) Ry(pitch) Rx(roll)``), as ROS uses."""
        return rpy_from_rotation(quaternion_to_rotation(self.rotation_xyzw))

    def calibration(self) -> Calibration:
        """The paper's theta of this transform (FLU -> FRD, then :func:`calibration_from_pose_frd`).

        Scales default to 1 when the text did not carry them. Offsets outside the model (x, z, roll, pitch)
        are ignored; :func:`calibration_from_pose_frd` reports them.
        """
        calibration, _ = calibration_from_pose_frd(
            frd_to_flu(self.matrix),
            s_r=1.0 if self.radius_scale is None else self.radius_scale,
            s_alpha=1.0 if self.az_scale is None else self.az_scale,
            where=f"transform {self.parent} -> {self.child}",
        )
        return calibration

    def mount(self) -> Mount:
        """The parts of this transform theta cannot hold (x, z, roll, pitch), as an FRD :class:`Mount`."""
        roll, pitch, _ = rpy_from_rotation(frd_to_flu(self.matrix)[:3, :3])
        pose = frd_to_flu(self.matrix)
        return Mount(
            x=float(pose[0, 3]),
            z=float(pose[2, 3]),
            roll=roll,
            pitch=pitch,
            source=f"transform {self.parent} -> {self.child}",
        )


def _check_frame(name: str, *, role: str) -> str:
    if not _FRAME_NAME.match(name):
        raise DatasetError(f"{role} frame id {name!r} must be letters, digits and _ . / ~ - (no spaces or quotes)")
    return name


def ros_transform(
    calibration: Calibration,
    *,
    parent: str = DEFAULT_PARENT_FRAME,
    child: str = DEFAULT_CHILD_FRAME,
    mount: Mount | None = None,
) -> RosTransform:
    """The ROS (FLU) static transform parent (FLS) -> child (3D sonar) of ``calibration``, with its scales.

    ``mount`` supplies the measured x, z, roll and pitch (:func:`fls3d.io.mount.full_pose_frd`); without it they
    are 0 and the header says they were assumed.

    Raises:
        DatasetError: a frame id with characters that would break a command line or a URDF attribute.
    """
    _check_frame(parent, role="parent")
    _check_frame(child, role="child")
    if parent == child:
        raise DatasetError(f"parent and child frame ids must differ, both are {parent!r}")
    if calibration.model == "rigid6" and calibration.pose is not None:  # the full model carries the whole pose
        pose = frd_to_flu(calibration.pose.sonar3d_to_fls())
        mount = None
    else:
        pose = frd_to_flu(full_pose_frd(calibration, mount))
    translation = (float(pose[0, 3]) + 0.0, float(pose[1, 3]) + 0.0, float(pose[2, 3]) + 0.0)
    return RosTransform(
        parent=parent,
        child=child,
        translation=translation,
        rotation_xyzw=rotation_to_quaternion(pose[:3, :3]),
        radius_scale=calibration.s_r,
        az_scale=calibration.s_alpha,
        measured=mount,
        # Straight from the rotation matrix: a detour through the quaternion would add rounding to psi.
        rpy_exact=rpy_from_rotation(pose[:3, :3]),
    )


# --- writing -------------------------------------------------------------------------------------------------


def _num(value: float) -> str:
    # repr() is the shortest text that parses back to the same double; "+ 0.0" turns -0.0 into 0.0.
    return repr(float(value) + 0.0)


def _header_lines(transform: RosTransform, calibration: Calibration, *, what: str) -> list[str]:
    return [
        f"fls3d calibration export: {what}.",
        f"Convention: {_CONVENTION}.",
        f"Direction: parent {transform.parent} -> child {transform.child}: the pose of {transform.child} in "
        f"{transform.parent} (p_parent = R p_child + t).",
        "Units: metres and radians; rotations roll, pitch, yaw about fixed X, Y, Z (R = Rz(yaw) Ry(pitch) Rx(roll)).",
        f"Paper's theta (FRD): dy = {_num(calibration.dy)} m, psi = {_num(calibration.psi)} rad "
        f"({math.degrees(calibration.psi):.4f} deg).",
        _fields_line(transform.measured) if calibration.model != "rigid6" else _rigid6_fields_line(calibration),
        f"Note: {_SCALES_NOTE}.",
        f"fls3d projection: radius_scale={_num(calibration.s_r)} az_scale={_num(calibration.s_alpha)}",
    ]


def _rigid6_fields_line(calibration: Calibration) -> str:
    from fls3d.geometry import RIGID6_NAMES

    held = [name for name in RIGID6_NAMES if name in calibration.held]
    estimated = [name for name in RIGID6_NAMES if name not in calibration.held]
    assert calibration.pose is not None
    pose = calibration.pose
    return (
        "Fields: the full model (fls3d calibrate --model rigid6; FLS pose in the 3D-sonar FRD frame x "
        f"{_num(pose.x)} m, y {_num(pose.y)} m, z {_num(pose.z)} m, roll {_num(pose.roll)}, pitch {_num(pose.pitch)}, "
        f"yaw {_num(pose.yaw)} rad): ESTIMATED {', '.join(estimated) or 'none'}; HELD (the data could not see them, "
        f"kept at the measured mount or 0) {', '.join(held) or 'none'}."
    )


def _fields_line(mount: Mount | None) -> str:
    if mount is None:
        return (
            "Fields: y and yaw estimated by fls3d calibrate; x, z, roll and pitch ASSUMED 0 (the model cannot see "
            "them: give the measured ones with fls3d export --mount x_m,z_m,roll_deg,pitch_deg or a mount file)."
        )
    return (
        f"Fields: y and yaw estimated by fls3d calibrate; x, z, roll and pitch {mount.source}: FRD x "
        f"{_num(mount.x)} m, z {_num(mount.z)} m, roll {math.degrees(mount.roll):.4f} deg, pitch "
        f"{math.degrees(mount.pitch):.4f} deg."
    )


def _flu_rpy(transform: RosTransform) -> tuple[float, float, float]:
    return transform.rpy_exact if transform.rpy_exact is not None else transform.rpy


def _ros2_text(transform: RosTransform, calibration: Calibration) -> str:
    roll, pitch, yaw = _flu_rpy(transform)
    x, y, z = transform.translation
    lines = [f"# {line}" for line in _header_lines(transform, calibration, what="ROS 2 static transform")]
    command = (
        "ros2 run tf2_ros static_transform_publisher "
        f"--x {_num(x)} --y {_num(y)} --z {_num(z)} --roll {_num(roll)} --pitch {_num(pitch)} --yaw {_num(yaw)} "
        f"--frame-id {transform.parent} --child-frame-id {transform.child}"
    )
    return "\n".join([*lines, command]) + "\n"


def _ros1_text(transform: RosTransform, calibration: Calibration) -> str:
    roll, pitch, yaw = _flu_rpy(transform)
    x, y, z = transform.translation
    lines = [f"# {line}" for line in _header_lines(transform, calibration, what="ROS 1 static transform (tf)")]
    lines.append(f"# Arguments: x y z yaw pitch roll frame_id child_frame_id period_ms ({_ROS1_PERIOD_MS} ms).")
    command = (
        "rosrun tf static_transform_publisher "
        f"{_num(x)} {_num(y)} {_num(z)} {_num(yaw)} {_num(pitch)} {_num(roll)} "
        f"{transform.parent} {transform.child} {_ROS1_PERIOD_MS}"
    )
    return "\n".join([*lines, command]) + "\n"


def _urdf_text(transform: RosTransform, calibration: Calibration) -> str:
    roll, pitch, yaw = _flu_rpy(transform)
    x, y, z = transform.translation
    comment = "\n".join(f"     {line}" for line in _header_lines(transform, calibration, what="URDF fixed joint"))
    return (
        '<?xml version="1.0"?>\n'
        f"<!--\n{comment.replace('--', '- -')}\n-->\n"
        '<robot name="fls3d_calibration">\n'
        f'  <link name="{transform.parent}"/>\n'
        f'  <link name="{transform.child}"/>\n'
        f'  <joint name="{transform.parent}_to_{transform.child}" type="fixed">\n'
        f'    <parent link="{transform.parent}"/>\n'
        f'    <child link="{transform.child}"/>\n'
        f'    <origin xyz="{_num(x)} {_num(y)} {_num(z)}" rpy="{_num(roll)} {_num(pitch)} {_num(yaw)}"/>\n'
        "  </joint>\n"
        "  <!-- FLS display scales of the paper's model: not part of the rigid transform; URDF parsers ignore "
        "this element. -->\n"
        f'  <fls3d_projection link="{transform.parent}" radius_scale="{_num(calibration.s_r)}" '
        f'az_scale="{_num(calibration.s_alpha)}"/>\n'
        "</robot>\n"
    )


def _mapping_document(transform: RosTransform, calibration: Calibration) -> dict[str, Any]:
    x, y, z = transform.translation
    qx, qy, qz, qw = transform.rotation_xyzw
    return {
        "header": {"frame_id": transform.parent},
        "child_frame_id": transform.child,
        "transform": {
            "translation": {"x": x + 0.0, "y": y + 0.0, "z": z + 0.0},
            "rotation": {"x": qx + 0.0, "y": qy + 0.0, "z": qz + 0.0, "w": qw + 0.0},
        },
        "projection": {"radius_scale": calibration.s_r, "az_scale": calibration.s_alpha, "note": _SCALES_NOTE},
        "fls3d_theta": {"frame": "FRD", **calibration.to_toml_table()},
    }


def _yaml_text(transform: RosTransform, calibration: Calibration) -> str:
    document = _mapping_document(transform, calibration)
    t, q = document["transform"]["translation"], document["transform"]["rotation"]
    lines = [f"# {line}" for line in _header_lines(transform, calibration, what="geometry_msgs/TransformStamped")]
    lines += [
        "header:",
        f"  frame_id: {json.dumps(transform.parent)}",
        f"child_frame_id: {json.dumps(transform.child)}",
        "transform:",
        "  translation:",
        *(f"    {key}: {_num(value)}" for key, value in t.items()),
        "  rotation:",
        *(f"    {key}: {_num(value)}" for key, value in q.items()),
        "projection:",
        f"  radius_scale: {_num(calibration.s_r)}",
        f"  az_scale: {_num(calibration.s_alpha)}",
        f"  note: {json.dumps(_SCALES_NOTE)}",
        "fls3d_theta:",
        '  frame: "FRD"',
        *(f"  {key}: {_num(value)}" for key, value in calibration.to_toml_table().items()),
    ]
    return "\n".join(lines) + "\n"


def _json_text(transform: RosTransform, calibration: Calibration) -> str:
    document = {
        "comment": _header_lines(transform, calibration, what="geometry_msgs/TransformStamped as JSON")[:-1],
        **_mapping_document(transform, calibration),
    }
    return json.dumps(document, indent=2, allow_nan=False) + "\n"


def export_calibration(
    calibration: Calibration,
    fmt: str,
    *,
    parent: str = DEFAULT_PARENT_FRAME,
    child: str = DEFAULT_CHILD_FRAME,
    mount: Mount | None = None,
) -> str:
    """The text of ``calibration`` in export format ``fmt`` (one of :data:`EXPORT_FORMATS`).

    ``ros2``: a ``ros2 run tf2_ros static_transform_publisher --x .. --frame-id P --child-frame-id C`` line;
    ``ros1``: ``rosrun tf static_transform_publisher x y z yaw pitch roll P C period_ms``; ``urdf``: a robot with
    the two links and a fixed joint; ``yaml`` / ``json``: a ``geometry_msgs/TransformStamped``-shaped document
    with a ``projection`` map for the scales. All are FLU, parent (FLS) -> child (3D sonar); each says so in a
    comment (JSON: a ``comment`` list), and which fields are estimated, measured (``mount``) or assumed 0.

    Raises:
        DatasetError: an unknown format or an unusable frame id.
    """
    if fmt not in EXPORT_TARGETS:
        raise DatasetError(f"unknown export format {fmt!r}; choose one of {', '.join(EXPORT_TARGETS)}")
    transform = ros_transform(calibration, parent=parent, child=child, mount=mount)
    return EXPORT_TARGETS[fmt].write(transform, calibration)


def write_export(path: Path | str, text: str) -> Path:
    """Write an export text to ``path`` atomically (a reader sees the old file or the new one, never a mix).

    Raises:
        DatasetError: the directory is missing or the file cannot be written.
    """
    target = Path(path)
    atomic_write_text(target, text)
    return target


# --- parsing -------------------------------------------------------------------------------------------------


def _float(text: Any, *, what: str, where: str) -> float:
    if isinstance(text, bool):
        raise DatasetError(f"{where}: {what} must be a number, got {text!r}")
    try:
        value = float(text)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: {what} must be a number, got {text!r}") from error
    if not math.isfinite(value):
        raise DatasetError(f"{where}: {what} must be finite, got {text!r}")
    return value


def _from_rpy(
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    scales: tuple[float | None, float | None],
) -> RosTransform:
    rotation = rotation_rpy(*rpy)
    return RosTransform(parent, child, xyz, rotation_to_quaternion(rotation), *scales)


def _comment_scales(text: str, *, where: str) -> tuple[float | None, float | None]:
    match = _SCALES_LINE.search(text)
    if match is None:
        return None, None
    return (
        _float(match.group(1), what="radius_scale", where=where),
        _float(match.group(2), what="az_scale", where=where),
    )


def _command_tokens(text: str, program: str, *, where: str) -> list[str]:
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            tokens = shlex.split(stripped, comments=True)
        except ValueError as error:
            raise DatasetError(f"{where}: cannot split the command line ({error})") from error
        if program in tokens:
            return tokens[tokens.index(program) + 1 :]
    raise DatasetError(f"{where}: no line runs {program}")


def _parse_ros2(text: str, *, where: str) -> RosTransform:
    tokens = _command_tokens(text, "static_transform_publisher", where=where)
    options: dict[str, str] = {}
    for position in range(0, len(tokens) - 1, 2):
        key, value = tokens[position], tokens[position + 1]
        if not key.startswith("--"):
            raise DatasetError(f"{where}: expected --option value pairs (ROS 2 style), got {key!r}")
        options[key[2:]] = value
    if len(tokens) % 2:
        raise DatasetError(f"{where}: option {tokens[-1]!r} has no value")
    for frame_key in ("frame-id", "child-frame-id"):
        if frame_key not in options:
            raise DatasetError(f"{where}: --{frame_key} missing")

    def number(key: str, default: float) -> float:
        return _float(options.get(key, default), what=f"--{key}", where=where)

    xyz = (number("x", 0.0), number("y", 0.0), number("z", 0.0))
    scales = _comment_scales(text, where=where)
    parent, child = options["frame-id"], options["child-frame-id"]
    if any(key in options for key in ("qx", "qy", "qz", "qw")):
        rotation = quaternion_to_rotation([number("qx", 0.0), number("qy", 0.0), number("qz", 0.0), number("qw", 1.0)])
        return RosTransform(parent, child, xyz, rotation_to_quaternion(rotation), *scales)
    return _from_rpy(parent, child, xyz, (number("roll", 0.0), number("pitch", 0.0), number("yaw", 0.0)), scales)


def _parse_ros1(text: str, *, where: str) -> RosTransform:
    tokens = _command_tokens(text, "static_transform_publisher", where=where)
    scales = _comment_scales(text, where=where)
    # tf's publisher takes "x y z yaw pitch roll frame child period_ms" or "x y z qx qy qz qw frame child
    # period_ms"; tf2_ros's ROS 1 publisher takes the same without the period.
    first_name = next((i for i, token in enumerate(tokens) if not _is_number(token)), len(tokens))
    tail = tokens[first_name + 2 :]
    if first_name not in (6, 7) or len(tokens) < first_name + 2 or len(tail) > 1 or not all(map(_is_number, tail)):
        raise DatasetError(
            f"{where}: expected x y z yaw pitch roll (or x y z qx qy qz qw) frame_id child_frame_id [period_ms], "
            f"got {' '.join(tokens)!r}"
        )
    values = [_float(token, what="argument", where=where) for token in tokens[:first_name]]
    parent, child = tokens[first_name], tokens[first_name + 1]
    xyz = (values[0], values[1], values[2])
    if first_name == 6:
        return _from_rpy(parent, child, xyz, (values[5], values[4], values[3]), scales)
    rotation = quaternion_to_rotation(values[3:7])
    return RosTransform(parent, child, xyz, rotation_to_quaternion(rotation), *scales)


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _triple(text: str | None, *, what: str, where: str) -> tuple[float, float, float]:
    parts = (text or "0 0 0").split()
    if len(parts) != 3:
        raise DatasetError(f"{where}: {what} must hold 3 numbers, got {text!r}")
    a, b, c = (_float(part, what=what, where=where) for part in parts)
    return a, b, c


def _parse_urdf(text: str, *, where: str) -> RosTransform:
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as error:
        raise DatasetError(f"{where}: not valid XML ({error})") from error
    joints = [joint for joint in robot.iter("joint") if joint.get("type") == "fixed"]
    if len(joints) != 1:
        raise DatasetError(f"{where}: expected exactly one fixed joint, found {len(joints)}")
    joint = joints[0]
    parent, child, origin = joint.find("parent"), joint.find("child"), joint.find("origin")
    if parent is None or child is None or parent.get("link") is None or child.get("link") is None:
        raise DatasetError(f"{where}: the fixed joint needs <parent link=...> and <child link=...>")
    xyz = _triple(None if origin is None else origin.get("xyz"), what="origin xyz", where=where)
    rpy = _triple(None if origin is None else origin.get("rpy"), what="origin rpy", where=where)
    projection = robot.find("fls3d_projection")
    scales: tuple[float | None, float | None] = (None, None)
    if projection is not None:
        scales = (
            _float(projection.get("radius_scale"), what="radius_scale", where=where),
            _float(projection.get("az_scale"), what="az_scale", where=where),
        )
    return _from_rpy(str(parent.get("link")), str(child.get("link")), xyz, rpy, scales)


def _member(document: Any, key: str, *, where: str) -> Any:
    if not isinstance(document, Mapping) or key not in document:
        raise DatasetError(f"{where}: missing {key!r}")
    return document[key]


def _from_mapping(document: Any, *, where: str) -> RosTransform:
    parent = _member(_member(document, "header", where=where), "frame_id", where=f"{where} header")
    child = _member(document, "child_frame_id", where=where)
    if not isinstance(parent, str) or not isinstance(child, str):
        raise DatasetError(f"{where}: frame ids must be strings")
    transform = _member(document, "transform", where=where)
    translation = _member(transform, "translation", where=f"{where} transform")
    rotation = _member(transform, "rotation", where=f"{where} transform")
    t = [_float(_member(translation, k, where=f"{where} translation"), what=k, where=where) for k in "xyz"]
    quaternion = [_float(_member(rotation, k, where=f"{where} rotation"), what=k, where=where) for k in "xyzw"]
    scales: tuple[float | None, float | None] = (None, None)
    projection = document.get("projection") if isinstance(document, Mapping) else None
    if projection is not None:
        scales = (
            _float(_member(projection, "radius_scale", where=f"{where} projection"), what="radius_scale", where=where),
            _float(_member(projection, "az_scale", where=f"{where} projection"), what="az_scale", where=where),
        )
    try:
        unit = rotation_to_quaternion(quaternion_to_rotation(quaternion))
    except GeometryError as error:
        raise DatasetError(f"{where}: rotation {error}") from error
    return RosTransform(parent, child, (t[0], t[1], t[2]), unit, *scales)


def _parse_yaml(text: str, *, where: str) -> RosTransform:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        document = YAML(typ="safe", pure=True).load(text)
    except YAMLError as error:
        raise DatasetError(f"{where}: not valid YAML ({error})") from error
    return _from_mapping(document, where=where)


def _parse_json(text: str, *, where: str) -> RosTransform:
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise DatasetError(f"{where}: not valid JSON ({error})") from error
    return _from_mapping(document, where=where)


def parse_export(text: str, fmt: str, *, source: str = "export") -> RosTransform:
    """Read back a transform written by :func:`export_calibration` (or hand-written in the same format).

    ROS 2 commands may give the rotation as ``--roll/--pitch/--yaw`` or ``--qx/--qy/--qz/--qw``; ROS 1 commands
    as ``yaw pitch roll`` or a quaternion. Scales are read from the ``fls3d projection:`` comment line, the URDF
    ``<fls3d_projection>`` element or the ``projection`` map, and are ``None`` where absent.

    Args:
        text: the exported text.
        fmt: one of :data:`EXPORT_FORMATS`.
        source: names the text (a file name) in error messages.

    Raises:
        DatasetError: an unknown format or text that does not hold a transform (the message says what is wrong).
    """
    if fmt not in EXPORT_TARGETS:
        raise DatasetError(f"unknown export format {fmt!r}; choose one of {', '.join(EXPORT_TARGETS)}")
    try:
        return EXPORT_TARGETS[fmt].parse(text, where=source)
    except GeometryError as error:
        raise DatasetError(f"{source}: {error}") from error


# --- the export targets: one table ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ExportTarget:
    """One export format: how to write a transform and how to read it back (a round trip)."""

    write: Callable[[RosTransform, Calibration], str]
    parse: Callable[..., RosTransform]
    suffix: str


EXPORT_TARGETS: dict[str, ExportTarget] = {
    "ros2": ExportTarget(_ros2_text, _parse_ros2, ".sh"),
    "ros1": ExportTarget(_ros1_text, _parse_ros1, ".sh"),
    "urdf": ExportTarget(_urdf_text, _parse_urdf, ".urdf"),
    "yaml": ExportTarget(_yaml_text, _parse_yaml, ".yaml"),
    "json": ExportTarget(_json_text, _parse_json, ".json"),
}
"""Format name -> writer and parser. Adding a target is one module with the two functions plus one line here."""

EXPORT_FORMATS: Final = tuple(EXPORT_TARGETS)
