"""``fls3d calibrate`` end to end on a small toy dataset written in the native layout."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
from toy_scene import toy_dataset

from fls3d.cli.app import main
from fls3d.cli.calibrate import JOURNAL_NAME, read_journal
from fls3d.geometry import Calibration, FanGeometry

native = pytest.importorskip("fls3d.io.native")


@pytest.fixture(scope="module")
def toy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    truth = Calibration(dy=0.1, psi=math.radians(4.0), s_r=1.03, s_alpha=0.97)
    path = tmp_path_factory.mktemp("toy") / "dataset"
    native.write_native(toy_dataset(5, truth, fan=FanGeometry(height=240), seed=2), path)
    return path


def test_calibrate_writes_every_output_and_resumes(toy_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "cal"
    assert main(["calibrate", str(toy_dir), "--out", str(out), "--overlays", "1"]) == 0
    table = tomllib.loads((out / "calibration.toml").read_text())
    theta = Calibration.from_toml((out / "calibration.toml").read_text())
    assert (out / "calibration.toml").read_text().startswith(theta.to_toml())
    assert {"spread", "interval95", "frames", "time_offset", "settings", "fls3d"} <= set(table)
    document = json.loads((out / "calibration.json").read_text())
    for key in (
        "params",
        "spread",
        "interval95",
        "frames_used",
        "frames_total",
        "time_offset_s",
        "loss_start",
        "loss_final",
        "weights",
        "settings",
        "version",
    ):
        assert key in document
    assert abs(document["params"]["dy"] - 0.1) < 0.05
    rows = (out / "frames.csv").read_text().splitlines()
    assert len(rows) == 6
    assert rows[0].startswith("index,fls_index,status,reason")
    assert (out / "overlays" / "estimates.png").read_bytes()[:4] == b"\x89PNG"
    assert len(list((out / "overlays").glob("frame_*.png"))) == 1
    journal = read_journal(out / JOURNAL_NAME)
    assert len(journal) == 5

    with open(out / JOURNAL_NAME, "a", encoding="utf-8") as handle:
        handle.write('{"index": 3, "torn')
    assert main(["calibrate", str(toy_dir), "--out", str(out), "--overlays", "0"]) == 0
    assert len(read_journal(out / JOURNAL_NAME)) == 5, "a resumed run must reuse the journal, not recompute"
    assert json.loads((out / "calibration.json").read_text())["params"] == document["params"]


def test_bad_input_gives_a_clear_error(toy_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "no such dataset" in capsys.readouterr().err
    assert main(["calibrate", str(toy_dir), "--out", str(tmp_path / "o"), "--time-offset", "soon"]) != 0
    assert main(["calibrate", str(toy_dir), "--out", str(tmp_path / "o"), "--init", "9,0,1,1"]) == 2
    assert "outside the search bounds" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("magic", "expected mi, spearman"),
        ("1,2", "4 numbers"),
        ("0,0,0,0", "not all 0"),
        ("mi=1,bogus=2", "unknown loss 'bogus'"),
        ("mi=-1", "must be a finite number >= 0"),
    ],
)
def test_bad_weights_are_refused(
    toy_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str, message: str
) -> None:
    assert main(["calibrate", str(toy_dir), "--out", str(tmp_path / "o"), "--weights", value]) != 0
    assert message in capsys.readouterr().err
