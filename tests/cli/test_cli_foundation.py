"""The foundation commands end to end: simulate (both layouts), info, overlay, and their error messages."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from fls3d.cli.app import main


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "native"
    assert (
        main(["simulate", str(out), "--frames", "4", "--seed", "11", "--time-offset", "0.05", "--world", "clean"]) == 0
    )
    return out


def test_simulate_writes_a_native_dataset_with_its_truth(native_dir: Path) -> None:
    assert (native_dir / "dataset.toml").is_file()
    assert len(list((native_dir / "cloud").glob("*.ply"))) == 4
    assert len(list((native_dir / "fls").glob("*.png"))) == 8  # the FLS runs at twice the 3D sonar's rate
    truth = (native_dir / "truth" / "calibration.toml").read_text()
    assert truth.startswith("[calibration_params]\ndy = -0.2645\n")
    assert "time_offset_s = 0.05" in truth


def test_info_summarises_a_native_dataset(native_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(native_dir)]) == 0
    shown = capsys.readouterr().out
    assert "8 pings" in shown
    assert "4 clouds" in shown
    assert "4 frames paired" in shown
    assert "time offset +0.050 s" in shown


def test_same_seed_gives_the_same_files(native_dir: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert (
        main(["simulate", str(again), "--frames", "4", "--seed", "11", "--time-offset", "0.05", "--world", "clean"])
        == 0
    )
    for name in ("cloud/000003.ply", "fls/000007.png", "frames.csv", "labels.json"):
        assert (again / name).read_bytes() == (native_dir / name).read_bytes(), name


def test_info_reads_a_paper_snapshot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "snapshot_0001"
    assert main(["simulate", str(out), "--frames", "3", "--seed", "2", "--format", "paper", "--world", "clean"]) == 0
    assert (out / "sonar.npy").is_file()
    assert (out / "points.npy").is_file()
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "(paper)" in shown
    assert "3 clouds" in shown
    assert "range 6 m" in shown


def test_random_theta_differs_from_the_default(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "random"
    assert main(["simulate", str(out), "--frames", "1", "--seed", "5", "--random-theta", "--world", "clean"]) == 0
    assert "dy = -0.2645" not in (out / "truth" / "calibration.toml").read_text()


def test_overlay_writes_one_png_per_selected_frame(native_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "overlays"
    calibration = native_dir / "truth" / "calibration.toml"
    assert (
        main(["overlay", str(native_dir), "--calibration", str(calibration), "--out", str(out), "--frames", "0:4:2"])
        == 0
    )
    pictures = sorted(out.glob("*.png"))
    assert [p.name for p in pictures] == ["overlay_000000.png", "overlay_000002.png"]
    image = cv2.imread(str(pictures[0]))
    assert image.shape == (600, 1088, 3)
    # Object points are drawn in green on the grey fan.
    green = (image[:, :, 1] > 200) & (image[:, :, 0] < 100) & (image[:, :, 2] < 100)
    assert green.sum() > 200


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["info", "{tmp}/missing"], "missing"),
        (["simulate", "{tmp}/x", "--theta", "1,2"], "4 comma-separated"),
        (["simulate", "{tmp}/x", "--theta", "0,0,-1,1"], "positive"),
        (["simulate", "{tmp}/x", "--theta", "0,0,1,1", "--random-theta"], "either --theta or --random-theta"),
    ],
)
def test_bad_input_gives_a_message_and_no_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    code = main([a.format(tmp=tmp_path) for a in argv])
    captured = capsys.readouterr()
    assert code != 0
    assert message in captured.err
    assert "Traceback" not in captured.err


def test_overlay_refuses_a_calibration_with_missing_keys(
    native_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[calibration_params]\ndy = 0.1\npsi = 0.0\n")
    code = main(["overlay", str(native_dir), "--calibration", str(broken), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "broken.toml" in err
    assert "radius_scale" in err


def test_simulate_writes_a_tape_measured_manual_calibration(native_dir: Path) -> None:
    from fls3d.io.calibration_file import read_calibration

    truth = read_calibration(native_dir / "truth" / "calibration.toml")
    manual = read_calibration(native_dir / "truth" / "manual.toml")
    assert 0.01 <= abs(manual.dy - truth.dy) <= 0.02
    assert (manual.psi, manual.s_r, manual.s_alpha) == (0.0, 1.0, 1.0)
