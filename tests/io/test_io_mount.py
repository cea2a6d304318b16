"""A full transform: measured x, z, roll, pitch merged with the estimated y and yaw; every export target reads
its own output back; a toy export target is one function pair plus one table line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fls3d.cli.app import main
from fls3d.geometry import Calibration, frd_to_flu
from fls3d.io import DatasetError
from fls3d.io import export as export_module
from fls3d.io.calibration_file import write_calibration_toml
from fls3d.io.export import EXPORT_FORMATS, ExportTarget, RosTransform, export_calibration, parse_export
from fls3d.io.mount import TAPE_ANGLE_ACCURACY, TAPE_LENGTH_ACCURACY, Mount, full_pose_frd, parse_mount

THETA = Calibration(dy=-0.2645, psi=math.radians(-1.7), s_r=1.03, s_alpha=0.98)
MOUNT = Mount(x=0.12, z=0.08, roll=math.radians(1.5), pitch=math.radians(-4.0), source="measured (test)")


@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
def test_the_six_numbers_round_trip_in_every_format(fmt: str) -> None:
    text = export_calibration(THETA, fmt, mount=MOUNT)
    assert "y and yaw estimated" in text
    assert "measured (test)" in text
    back = parse_export(text, fmt)
    theta = back.calibration()
    mount = back.mount()
    assert theta.dy == pytest.approx(THETA.dy, abs=1e-12)
    assert theta.psi == pytest.approx(THETA.psi, abs=1e-12)
    for name in ("x", "z", "roll", "pitch"):
        assert getattr(mount, name) == pytest.approx(getattr(MOUNT, name), abs=1e-12), name
    # FLU -> FRD is its own inverse (diag(1, -1, -1) on both sides).
    np.testing.assert_allclose(frd_to_flu(back.matrix), full_pose_frd(THETA, MOUNT), atol=1e-12)


def test_without_a_mount_the_header_says_assumed_zero() -> None:
    text = export_calibration(THETA, "ros2")
    assert "ASSUMED 0" in text
    back = parse_export(text, "ros2").mount()
    assert (back.x, back.z, back.roll, back.pitch) == (0.0, 0.0, 0.0, 0.0)


def test_mount_sources(tmp_path: Path) -> None:
    cli = parse_mount("0.12,0.08,1.5,-4")
    assert cli.x == 0.12
    assert cli.pitch == pytest.approx(math.radians(-4.0))
    yaml_file = tmp_path / "mount.yaml"
    yaml_file.write_text("mount:\n  x_m: 0.12\n  z_m: 0.08\n  roll_deg: 1.5\n  pitch_deg: -4\n")
    assert parse_mount(yaml_file).z == 0.08
    urdf = tmp_path / "mount.urdf"
    urdf.write_text('<joint name="j" type="fixed"><origin xyz="0.12 0.3 -0.08" rpy="0.02 0.05 0.4"/></joint>')
    from_urdf = parse_mount(urdf)
    assert (from_urdf.x, from_urdf.z, from_urdf.roll, from_urdf.pitch) == (0.12, 0.08, 0.02, -0.05)
    with pytest.raises(DatasetError, match="4 numbers"):
        parse_mount("1,2,3")
    with pytest.raises(DatasetError, match="not found"):
        parse_mount(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("mount: {x_m: 0.1, height: 2}\n")
    with pytest.raises(DatasetError, match="unknown mount keys height"):
        parse_mount(bad)
    with pytest.raises(DatasetError, match="beyond"):
        parse_mount("0,0,0,120")


def test_offsets_measured_in_centimetres_are_refused(tmp_path: Path) -> None:
    # a tape read in centimetres: 12 cm forward typed as 12 would export a 12 m transform
    with pytest.raises(DatasetError, match=r"x 12 m is more than 10 m .*in centimetres that would be 0\.12 m"):
        parse_mount("12,8,0,-3")
    yaml_file = tmp_path / "mount.yaml"
    yaml_file.write_text("mount: {x_m: 0.12, z_m: -80, roll_deg: 0, pitch_deg: 0}\n")
    with pytest.raises(DatasetError, match=r"mount\.yaml.*: z -80 m is more than 10 m"):
        parse_mount(yaml_file)
    assert parse_mount("9.5,-2,0,0").x == 9.5  # a large vehicle's offsets stay accepted


def test_degrees_written_in_a_urdf_are_refused_naming_the_radians(tmp_path: Path) -> None:
    # a 10 deg pitch typed into URDF's rpy (radians) as 10: 573 deg, and the fix in radians is quoted
    urdf = tmp_path / "mount.urdf"
    urdf.write_text('<origin xyz="0.1 0 -0.2" rpy="0 10 0"/>')
    with pytest.raises(DatasetError, match=r"mount\.urdf: URDF rpy is in radians.*pitch 10 rad is 573 deg.*0\.1745"):
        parse_mount(urdf)
    urdf.write_text('<origin xyz="0.1 0 -0.2" rpy="0 0.1745 0"/>')
    assert parse_mount(urdf).pitch == pytest.approx(-0.1745)


def test_a_urdf_half_turn_is_named_as_an_upside_down_sensor_not_as_degrees(tmp_path: Path) -> None:
    # rpy="3.14159 0 0" is a correct URDF of a sensor rolled 180 deg; "write 0.0548 rad" would be a wrong fix
    urdf = tmp_path / "upside.urdf"
    urdf.write_text('<robot><joint name="j"><origin xyz="0.1 0 0.05" rpy="3.14159 0 0"/></joint></robot>')
    with pytest.raises(DatasetError, match=r"upside\.urdf: URDF roll 3\.14159 rad is a half turn") as refused:
        parse_mount(urdf)
    assert "other --cloud-frame" in str(refused.value)
    assert "deg is" not in str(refused.value)


def test_a_mount_says_how_well_it_was_measured(tmp_path: Path) -> None:
    assert (parse_mount("0.12,0.08,1.5,-4").length_accuracy, parse_mount("0,0,0,0").angle_accuracy) == (
        TAPE_LENGTH_ACCURACY,
        TAPE_ANGLE_ACCURACY,
    )
    surveyed = tmp_path / "surveyed.yaml"
    surveyed.write_text(
        "mount: {x_m: 0.12, z_m: 0.08, roll_deg: 0, pitch_deg: -3, accuracy_m: 0.002, accuracy_deg: 0.1}\n"
    )
    mount = parse_mount(surveyed)
    assert mount.length_accuracy == 0.002
    assert mount.angle_accuracy == pytest.approx(math.radians(0.1))
    assert mount.pitch == pytest.approx(math.radians(-3.0))
    zero = tmp_path / "zero.yaml"
    zero.write_text("x_m: 0.1\naccuracy_m: 0\n")
    with pytest.raises(DatasetError, match="accuracy_m must be positive"):
        parse_mount(zero)


def test_cli_export_with_mount_round_trips(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    calibration = tmp_path / "calibration.toml"
    write_calibration_toml(calibration, THETA)
    out = tmp_path / "tf.json"
    assert main(["export", str(calibration), "--to", "json", "--mount", "0.12,0.08,1.5,-4", "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    assert any("measured (--mount" in line for line in document["comment"])
    back = parse_export(out.read_text(), "json")
    assert back.mount().z == pytest.approx(0.08, abs=1e-12)
    assert back.calibration().dy == pytest.approx(THETA.dy, abs=1e-12)
    capsys.readouterr()
    assert main(["export", str(calibration), "--to", "json", "--mount", "1,2"]) == 2
    assert "4 numbers" in capsys.readouterr().err


def _toy_write(transform: RosTransform, calibration: Calibration) -> str:
    del calibration
    x, y, z = transform.translation
    return (
        " ".join(repr(float(v)) for v in (x, y, z, *transform.rotation_xyzw))
        + f" {transform.parent} {transform.child}\n"
    )


def _toy_parse(text: str, *, where: str) -> RosTransform:
    del where
    *numbers, parent, child = text.split()
    values = [float(v) for v in numbers]
    return RosTransform(parent, child, (values[0], values[1], values[2]), (values[3], values[4], values[5], values[6]))


def test_a_toy_export_target_is_one_module_and_one_table_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(export_module.EXPORT_TARGETS, "toy", ExportTarget(_toy_write, _toy_parse, ".txt"))
    text = export_calibration(THETA, "toy", mount=MOUNT)
    back = parse_export(text, "toy")
    assert back.calibration().dy == pytest.approx(THETA.dy, abs=1e-12)
    assert back.mount().pitch == pytest.approx(MOUNT.pitch, abs=1e-12)
