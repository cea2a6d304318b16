"""Calibration exports: the FLU transform reproduces the paper's FRD model, and every format reads back the same."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fls3d.cli.app import main
from fls3d.geometry import Calibration, FanGeometry, make_pose, project_points
from fls3d.io import DatasetError
from fls3d.io.calibration_file import write_calibration_toml
from fls3d.io.export import (
    EXPORT_FORMATS,
    calibration_from_pose_frd,
    export_calibration,
    parse_export,
    quaternion_to_rotation,
    rigid_pose_frd,
    ros_transform,
    rotation_to_quaternion,
    write_export,
)

THETAS = [
    Calibration(dy=-0.2645, psi=-0.0004, s_r=1.0294, s_alpha=1.0304),
    Calibration(dy=0.31, psi=0.35, s_r=0.97, s_alpha=1.1),
    Calibration(dy=0.0, psi=-2.5, s_r=1.0, s_alpha=1.0),
    Calibration(dy=1e-05, psi=3e-07, s_r=1.000001, s_alpha=0.999),
]
FLU_FROM_FRD = np.array([1.0, -1.0, -1.0])


def paper_rigid(points: np.ndarray, theta: Calibration) -> np.ndarray:
    """The paper's rigid part written out: 3D-sonar FRD points to the FLS FRD frame (z unchanged)."""
    x, y, z = points.T
    c, s = math.cos(theta.psi), math.sin(theta.psi)
    return np.stack([c * x - s * y, s * x + c * y + theta.dy, z], axis=1)


@pytest.fixture(scope="module")
def sample_points() -> np.ndarray:
    return np.random.default_rng(3).uniform(-8, 8, size=(200, 3))


@pytest.mark.parametrize("theta", THETAS)
def test_flu_transform_moves_points_like_the_frd_model(theta: Calibration, sample_points: np.ndarray) -> None:
    transform = ros_transform(theta)
    # A point of the 3D sonar, expressed in its FLU frame, goes to the FLS FLU frame with p = R p_child + t ...
    child_flu = sample_points * FLU_FROM_FRD
    parent_flu = child_flu @ transform.matrix[:3, :3].T + transform.matrix[:3, 3]
    # ... which, back in FRD, is exactly the paper's rigid model.
    np.testing.assert_allclose(parent_flu * FLU_FROM_FRD, paper_rigid(sample_points, theta), atol=1e-12)


@pytest.mark.parametrize("theta", THETAS)
def test_rigid_pose_frd_reproduces_the_projection(theta: Calibration, sample_points: np.ndarray) -> None:
    fan = FanGeometry(height=200)
    moved = sample_points @ rigid_pose_frd(theta)[:3, :3].T + rigid_pose_frd(theta)[:3, 3]
    scales_only = Calibration(dy=0.0, psi=0.0, s_r=theta.s_r, s_alpha=theta.s_alpha)
    direct = project_points(sample_points, theta, fan)
    via_pose = project_points(moved, scales_only, fan)
    np.testing.assert_allclose(via_pose.u, direct.u, atol=1e-9)
    np.testing.assert_allclose(via_pose.v, direct.v, atol=1e-9)


def test_flu_pose_signs_for_a_starboard_offset_and_yaw() -> None:
    # 3D sonar 0.3 m to starboard of the FLS, turned 10 deg to starboard: in FLU that is y = -0.3 and yaw -10 deg.
    transform = ros_transform(Calibration(dy=0.3, psi=math.radians(10.0)))
    np.testing.assert_allclose(transform.translation, (0.0, -0.3, 0.0), atol=1e-15)
    roll, pitch, yaw = transform.rpy
    assert roll == pytest.approx(0.0, abs=1e-15)
    assert pitch == pytest.approx(0.0, abs=1e-15)
    assert yaw == pytest.approx(math.radians(-10.0), abs=1e-15)


@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
@pytest.mark.parametrize("theta", THETAS)
def test_every_format_round_trips(fmt: str, theta: Calibration) -> None:
    text = export_calibration(theta, fmt, parent="fls_front", child="wl3d")
    parsed = parse_export(text, fmt, source=f"export.{fmt}")
    assert (parsed.parent, parsed.child) == ("fls_front", "wl3d")
    np.testing.assert_allclose(parsed.matrix, ros_transform(theta).matrix, atol=1e-12)
    back = parsed.calibration()
    np.testing.assert_allclose(back.as_array(), theta.as_array(), atol=1e-12)


@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
def test_every_format_states_convention_and_direction(fmt: str) -> None:
    text = export_calibration(THETAS[0], fmt)
    assert "REP-103 FLU" in text
    assert "fls_link -> child sonar3d_link" in text
    assert "not part of the rigid transform" in text


def test_ros_commands_have_their_argument_styles() -> None:
    theta = Calibration(dy=0.3, psi=0.2, s_r=1.0, s_alpha=1.0)
    ros2 = export_calibration(theta, "ros2").splitlines()[-1].split()
    assert ros2[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"]
    options = dict(zip(ros2[4::2], ros2[5::2], strict=True))
    assert float(options["--y"]) == -0.3
    assert float(options["--yaw"]) == pytest.approx(-0.2, abs=1e-15)
    assert (options["--frame-id"], options["--child-frame-id"]) == ("fls_link", "sonar3d_link")
    ros1 = export_calibration(theta, "ros1").splitlines()[-1].split()
    assert ros1[:3] == ["rosrun", "tf", "static_transform_publisher"]
    x, y, z, yaw, pitch, roll = (float(v) for v in ros1[3:9])
    assert (x, y, z, pitch, roll) == (0.0, -0.3, 0.0, 0.0, 0.0)
    assert yaw == pytest.approx(-0.2, abs=1e-15)
    assert ros1[9:] == ["fls_link", "sonar3d_link", "100"]


def test_hand_written_quaternion_commands_parse() -> None:
    q = rotation_to_quaternion(make_pose(yaw=0.25)[:3, :3])
    ros2 = (
        f"ros2 run tf2_ros static_transform_publisher --x 0.1 --y 0.2 --z 0.3 --qx {q[0]} --qy {q[1]} --qz {q[2]} "
        f"--qw {q[3]} --frame-id a --child-frame-id b"
    )
    ros1 = f"rosrun tf2_ros static_transform_publisher 0.1 0.2 0.3 {q[0]} {q[1]} {q[2]} {q[3]} a b"
    for text, fmt in ((ros2, "ros2"), (ros1, "ros1")):
        parsed = parse_export(text, fmt)
        assert parsed.rpy[2] == pytest.approx(0.25, abs=1e-12)
        assert parsed.translation == (0.1, 0.2, 0.3)
        assert parsed.radius_scale is None


def test_quaternions_round_trip_and_are_canonical() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        roll, pitch, yaw = rng.uniform(-3.1, 3.1), rng.uniform(-1.5, 1.5), rng.uniform(-3.1, 3.1)
        rotation = make_pose(roll=roll, pitch=pitch, yaw=yaw)[:3, :3]
        q = rotation_to_quaternion(rotation)
        assert q[3] >= 0
        assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
        np.testing.assert_allclose(quaternion_to_rotation(q), rotation, atol=1e-12)


def test_calibration_from_pose_reports_what_the_model_drops() -> None:
    pose = make_pose([0.5, -0.2, 0.1], roll=0.02, pitch=-0.03, yaw=0.4)
    theta, dropped = calibration_from_pose_frd(pose)
    assert theta.dy == pytest.approx(-0.2)
    assert theta.psi == pytest.approx(0.4)
    assert (theta.s_r, theta.s_alpha) == (1.0, 1.0)
    assert dropped == pytest.approx({"dx_m": 0.5, "dz_m": 0.1, "roll_rad": 0.02, "pitch_rad": -0.03})
    with pytest.raises(DatasetError, match="not a rotation"):
        calibration_from_pose_frd(np.diag([1.0, 1.0, -1.0, 1.0]))


@pytest.mark.parametrize(
    ("fmt", "text", "message"),
    [
        ("ros2", "echo nothing", "no line runs static_transform_publisher"),
        ("ros2", "ros2 run tf2_ros static_transform_publisher --x 1 --frame-id a", "--child-frame-id missing"),
        ("ros1", "rosrun tf static_transform_publisher 1 2 a b 100", "expected x y z yaw pitch roll"),
        ("urdf", "<robot><joint", "not valid XML"),
        ("urdf", "<robot/>", "exactly one fixed joint"),
        ("yaml", "header: [1, 2", "not valid YAML"),
        ("json", "{}", "missing 'header'"),
        ("json", json.dumps({"header": {"frame_id": "a"}, "child_frame_id": "b"}), "missing 'transform'"),
        ("toml", "", "unknown export format"),
    ],
)
def test_bad_exports_are_refused_clearly(fmt: str, text: str, message: str) -> None:
    with pytest.raises(DatasetError, match=message):
        parse_export(text, fmt, source="bad")


def test_bad_frame_ids_are_refused() -> None:
    with pytest.raises(DatasetError, match="frame id"):
        export_calibration(THETAS[0], "urdf", parent='fls"link')
    with pytest.raises(DatasetError, match="must differ"):
        export_calibration(THETAS[0], "ros2", parent="a", child="a")


def test_write_export_is_atomic_and_names_missing_directories(tmp_path: Path) -> None:
    target = write_export(tmp_path / "tf.launch.sh", export_calibration(THETAS[1], "ros2"))
    assert parse_export(target.read_text(), "ros2").calibration().dy == pytest.approx(THETAS[1].dy)
    assert [p.name for p in tmp_path.iterdir()] == ["tf.launch.sh"]
    with pytest.raises(DatasetError, match="does not exist"):
        write_export(tmp_path / "missing" / "tf.yaml", "x")


@pytest.mark.parametrize("fmt", ["urdf", "yaml"])
def test_cli_export_reads_a_calibration_file(tmp_path: Path, fmt: str, capsys: pytest.CaptureFixture[str]) -> None:
    theta = THETAS[1]
    calibration = tmp_path / "calibration.toml"
    write_calibration_toml(calibration, theta)
    out = tmp_path / f"sonar3d.{fmt}"
    code = main(["export", str(calibration), "--to", fmt, "--parent", "oculus", "--child", "wl", "--out", str(out)])
    assert code == 0
    parsed = parse_export(out.read_text(), fmt)
    assert (parsed.parent, parsed.child) == ("oculus", "wl")
    np.testing.assert_allclose(parsed.calibration().as_array(), theta.as_array(), atol=1e-12)
    assert main(["export", str(calibration), "--to", "json"]) == 0
    printed = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    assert printed["fls3d_theta"]["dy"] == theta.dy
    assert main(["export", str(tmp_path / "none.toml"), "--to", "json"]) == 2
    assert "calibration file not found" in capsys.readouterr().err
