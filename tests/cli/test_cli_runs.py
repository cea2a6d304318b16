"""Run folders and exit codes: interrupts exit 130 and resume, bad ``--out`` is one line before any work, runs
never mix (another dataset is refused, ``--overwrite`` replaces the whole run, a changed cloud is recomputed)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fls3d.cli.app import main
from fls3d.geometry import FanGeometry
from fls3d.io import read_ply, write_native, write_ply
from fls3d.sim import SimConfig, simulate

FAN = FanGeometry(height=240, width=436)


def _write(path: Path, *, frames: int, seed: int) -> Path:
    write_native(simulate(SimConfig(frames=frames, seed=seed, world="clean", fan=FAN)), path)
    return path


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("runs")
    return _write(root / "a", frames=6, seed=11), _write(root / "b", frames=6, seed=12)


def _journal(out: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines() if line.strip()]


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from fls3d import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"fls3d {__version__}"


@pytest.mark.parametrize(
    "command", ["calibrate", "denoise", "overlay", "report", "evaluate", "targets", "fuse", "extract", "simulate"]
)
def test_a_file_or_a_path_under_a_file_as_out_is_one_line_before_any_work(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder\n")
    calibration = tmp_path / "c.toml"
    calibration.write_text("[calibration_params]\ndy = 0.0\npsi = 0.0\nradius_scale = 1.0\naz_scale = 1.0\n")
    # the dataset does not exist: the output check must come first, so the message is about --out
    for out, message in ((blocker, "is a file"), (blocker / "sub", "cannot be created")):
        argv = [command, str(tmp_path / "no-dataset"), "--out", str(out)]
        if command in ("denoise", "overlay", "report", "evaluate", "fuse"):
            argv += ["--calibration", str(calibration)]
        if command == "simulate":  # its folder is an argument; it checks it as write_native does
            argv, message = ["simulate", str(out), "--frames", "2"], "not a directory" if out == blocker else "cannot"
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err, err
        assert "--out" in err or command == "simulate", err
        assert "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1, err


def test_a_failed_run_leaves_no_folder(datasets: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "deep" / "cal"
    assert main(["calibrate", str(datasets[0]), "--out", str(out), "--frames", "50:60"]) == 2
    assert not (tmp_path / "deep").exists()


def test_another_datasets_run_is_refused_and_overwrite_replaces_it(
    datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first, second = datasets
    out = tmp_path / "cal"
    base = ["--out", str(out), "--no-checks", "--overlays", "1"]
    assert main(["calibrate", str(first), *base]) in (0, 1)
    stale = out / "overlays" / "frame_999999.png"
    stale.write_bytes(b"stale")
    capsys.readouterr()
    assert main(["calibrate", str(second), *base]) == 2
    err = capsys.readouterr().err
    assert "holds a run of another dataset" in err
    assert "--overwrite" in err
    assert json.loads((out / "run.json").read_text())["dataset"] == str(first.resolve())
    assert main(["calibrate", str(second), *base, "--overwrite"]) in (0, 1)
    assert not stale.exists(), "--overwrite must replace the whole run, stale overlays included"
    assert json.loads((out / "calibration.json").read_text())["dataset"] == str(second)
    assert len(_journal(out)) == 6, "the journal holds this run's frames only"
    capsys.readouterr()
    assert main(["calibrate", str(second), *base, "--weights", "spearman"]) == 2
    assert "other options" in capsys.readouterr().err


def test_a_changed_cloud_is_recomputed_and_the_rest_reused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 10 frames: the coarse stage uses 6 of them (0, 2, 4, 5, 7, 9); a change to another frame's cloud leaves
    # the coarse theta and the weights, hence every other frame's result, unchanged
    data = _write(tmp_path / "data", frames=10, seed=11)
    out = tmp_path / "cal"
    base = ["calibrate", str(data), "--out", str(out), "--no-checks", "--overlays", "0"]
    assert main(base) in (0, 1)
    before = {record["index"]: record for record in _journal(out)}
    cloud_path = sorted((data / "cloud").glob("*.ply"))[8]
    cloud = read_ply(cloud_path)
    write_ply(cloud_path, dataclasses.replace(cloud, points=(cloud.points + np.float32(0.03)).astype(np.float32)))
    capsys.readouterr()
    assert main(base) in (0, 1)
    err = capsys.readouterr().err
    assert "changed" in err
    assert "9 reused" in err, err
    after = {record["index"]: record for record in _journal(out)}
    assert [index for index in after if after[index]["key"] != before[index]["key"]] == [8]
    assert after[8]["theta"] != before[8]["theta"]


def _sigint_disposition(pid: int) -> str | None:
    """``"caught"``, ``"ignored"`` or ``"default"`` for SIGINT in process ``pid`` (``None`` without ``/proc``)."""
    status = Path(f"/proc/{pid}/status")
    if not status.is_file():
        return None
    fields = dict(line.split(":", 1) for line in status.read_text().splitlines() if ":" in line)
    bit = 1 << (signal.SIGINT - 1)
    if int(fields["SigIgn"], 16) & bit:
        return "ignored"
    return "caught" if int(fields["SigCgt"], 16) & bit else "default"


def test_sigint_exits_130_says_what_was_kept_and_the_rerun_resumes(tmp_path: Path) -> None:
    # 40 frames: the per-frame stage takes a few seconds, so the interrupt lands inside it, not after it.
    data = _write(tmp_path / "data", frames=40, seed=13)
    out = tmp_path / "cal"
    argv = [sys.executable, "-m", "fls3d.cli.app", "calibrate", str(data), "--out", str(out), "--no-checks"]
    env = {**os.environ, "COLUMNS": "200"}
    # A user's shell delivers Ctrl-C to a process whose SIGINT is at its default; a test runner's worker may
    # ignore SIGINT, and a child inheriting that would never see it.
    process = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    journal = out / "frames.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if journal.is_file() and journal.read_text().count("\n") >= 2:
            break
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before it could be interrupted"
    # Python turns SIGINT into KeyboardInterrupt only if SIGINT was at its default when it started: a shell runs
    # a background job (`make test &`, a CI script) with SIGINT ignored, and the child of a test run there
    # ignored the interrupt and exited 0. Check the child's disposition, so such a run says so instead.
    disposition = _sigint_disposition(process.pid)
    assert disposition in ("caught", None), f"the child's SIGINT is {disposition}: it cannot see the interrupt"
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "Traceback" not in err
    assert "interrupted:" in err, err
    assert "run the same command again" in err, err
    kept = len(_journal(out))
    assert 2 <= kept < 40
    rerun = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    assert rerun.returncode in (0, 1), rerun.stderr
    assert f"{kept} reused" in rerun.stderr, rerun.stderr


def test_the_messages_users_tripped_on(
    datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = str(datasets[0])
    out = tmp_path / "cal"
    cases = [
        (["--init", "0.1,5,1"], ["--init", "psi_DEGREES"]),
        (["--init", "9,30,1,1"], ["--init", "psi 30 deg", "|psi| <= 45 deg"]),
        (["--scheduler", "tcp://cluster.local"], ["--scheduler", "HOST:PORT"]),
        (["--frames", "10:0"], ["--frames", "10:0", "leaves no frame"]),
    ]
    for options, messages in cases:
        assert main(["calibrate", first, "--out", str(out), *options]) == 2
        err = capsys.readouterr().err
        for message in messages:
            assert message in err, (options, err)
        assert not out.exists(), f"{options}: a failed run must leave no folder"
    zero = tmp_path / "zero.toml"
    zero.write_text("[calibration_params]\ndy = 0.0\npsi = 0.0\nradius_scale = 0.0\naz_scale = 1.0\n")
    assert main(["overlay", first, "--calibration", str(zero), "--out", str(tmp_path / "o")]) == 2
    assert "radius_scale must be positive" in capsys.readouterr().err
    assert main(["calibrate", "--help"]) == 0
    assert ".sonar" in capsys.readouterr().out


def test_info_on_a_recording_without_fls_invents_no_fan(capsys: pytest.CaptureFixture[str]) -> None:
    sonar = Path(__file__).resolve().parents[1] / "data" / "waterlinked"
    recording = next(iter(sorted(sonar.glob("*.sonar"))), None)
    if recording is None:
        pytest.skip("no Water Linked recording in tests/data")
    assert main(["info", str(recording)]) == 0
    out = capsys.readouterr().out
    assert "no FLS images" in out
    assert "beams" not in out


@pytest.mark.parametrize(
    "command",
    [
        ["calibrate", "{data}", "--no-checks", "--overlays", "0"],
        ["denoise", "{data}", "--calibration", "{cal}", "--frames", "0:2"],
        ["overlay", "{data}", "--calibration", "{cal}", "--frames", "0:2"],
        ["report", "{data}", "--calibration", "{cal}", "--frames", "0:2", "--overlays", "1", "--profile-frames", "1"],
        ["evaluate", "{data}", "--calibration", "{cal}", "--frames", "0:2"],
        ["targets", "{data}", "--pings", "0:2"],
        ["fuse", "{data}", "--calibration", "{cal}", "--frames", "0:2"],
        ["simulate", "--frames", "2", "--world", "clean"],
    ],
    ids=lambda argv: argv[0],
)
def test_a_run_that_fails_after_creating_its_folder_leaves_none(
    command: list[str],
    datasets: tuple[Path, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # A full disk: every atomic write fails once the command has created its folder and starts writing.
    def full(source: object, target: object) -> None:
        raise OSError(28, "No space left on device")

    calibration = tmp_path / "c.toml"
    calibration.write_text("[calibration_params]\ndy = 0.0\npsi = 0.0\nradius_scale = 1.0\naz_scale = 1.0\n")
    out = tmp_path / "deep" / "out"
    argv = [part.format(data=datasets[0], cal=calibration) for part in command]
    argv = [*argv, str(out)] if argv[0] == "simulate" else [*argv, "--out", str(out)]
    monkeypatch.setattr(os, "replace", full)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err, err
    assert "Traceback" not in err, err
    assert not (tmp_path / "deep").exists(), f"{argv[0]}: a failed run left {sorted(tmp_path.rglob('*'))}"
