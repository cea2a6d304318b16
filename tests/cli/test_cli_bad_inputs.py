"""What users get wrong at the command line (session 10's adversarial pass; docs/design/io.md): each mistake
gives one line naming the file and the problem, exit code 2 (130 for Ctrl-C), and no traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fls3d.cli.app import main

SONAR = Path(__file__).parents[1] / "data" / "waterlinked" / "ship_short.sonar"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("bad_inputs")
    assert main(["simulate", str(root / "sim"), "--frames", "4", "--seed", "5", "--world", "clean"]) == 0
    return root


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    error = capsys.readouterr().err
    assert "Traceback" not in error
    lines = [line for line in error.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, error
    return lines[0]


def test_a_frame_slice_that_selects_nothing_is_an_error_in_evaluate_and_report(
    workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim, truth = str(workspace / "sim"), str(workspace / "sim" / "truth" / "calibration.toml")
    assert main(["evaluate", sim, "-c", truth, "--frames", "90:"]) == 2
    assert "--frames 90: selects no paired frame (of 4)" in _one_line_error(capsys)
    assert main(["report", sim, "-c", truth, "-o", str(tmp_path / "r"), "--frames", "90:"]) == 2
    assert "--frames 90: selects no paired frame (of 4)" in _one_line_error(capsys)
    assert not (tmp_path / "r").exists()


def test_a_report_calibration_dir_without_a_run_is_refused(
    workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "not_a_run"
    empty.mkdir()
    truth = str(workspace / "sim" / "truth" / "calibration.toml")
    code = main(
        ["report", str(workspace / "sim"), "-c", truth, "-o", str(tmp_path / "r"), "--calibration-dir", str(empty)]
    )
    assert code == 2
    assert f"--calibration-dir {empty}: holds no calibration.json or frames.csv" in _one_line_error(capsys)


def test_a_stored_time_offset_that_is_not_a_number_is_refused(
    workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # applying 0 s instead of a damaged offset would pair the wrong frames without a word
    damaged = tmp_path / "calibration.json"
    params = {"dy": -0.26, "psi": 0.0, "radius_scale": 1.03, "az_scale": 1.03}
    damaged.write_text(json.dumps({"params": params, "time_offset_s": float("nan")}))
    assert main(["evaluate", str(workspace / "sim"), "-c", str(damaged)]) == 2
    assert f"{damaged}: the stored time offset must be a finite number of seconds, got nan" in _one_line_error(capsys)


def test_scoring_a_recording_without_fls_images_says_so(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth = str(workspace / "sim" / "truth" / "calibration.toml")
    assert main(["evaluate", str(SONAR), "-c", truth]) == 2
    line = _one_line_error(capsys)
    assert f"{SONAR}: the dataset has no FLS images" in line
    assert "extract --fls FLS --cloud CLOUD" in line


def test_ctrl_c_outside_a_journalled_loop_still_says_interrupted(
    workspace: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # typer turns KeyboardInterrupt into exit code 130 without a word; main says what happened
    import fls3d.io.detect

    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(fls3d.io.detect, "read_dataset", interrupt)
    assert main(["info", str(workspace / "sim")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "interrupted"


def test_an_earlier_reported_interruption_does_not_silence_a_later_one(
    workspace: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # one process, two runs: the first command said what its Ctrl-C kept; the second's bare Ctrl-C must still speak
    import fls3d.io.detect
    from fls3d.cli._options import interrupted_exit

    interrupted_exit()

    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(fls3d.io.detect, "read_dataset", interrupt)
    assert main(["info", str(workspace / "sim")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "interrupted"


@pytest.mark.parametrize(("status", "warned"), [("fail", True), ("pass", False), (None, False)])
def test_exporting_a_calibration_whose_run_failed_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], status: str | None, warned: bool
) -> None:
    document: dict[str, object] = {"params": {"dy": -0.26, "psi": 0.0, "radius_scale": 1.03, "az_scale": 1.03}}
    if status is not None:
        document["verdict"] = {"status": status, "reasons": ["the cloud covers 2 % of the FLS targets"]}
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(document))
    assert main(["export", str(path), "--to", "yaml"]) == 0
    error = capsys.readouterr().err
    expected = f"warning: {path}: fls3d calibrate's verdict on this calibration was FAIL (the cloud covers 2 % of"
    assert (expected in error) is warned
