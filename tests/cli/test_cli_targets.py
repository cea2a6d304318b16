"""``fls3d targets``: contact sheets and a line per ping of what the FLS detector sees."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from fls3d.cli.app import main


def test_targets_draws_every_ping_and_writes_a_line_per_ping(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", str(tmp_path / "sim"), "--frames", "3", "--seed", "2"]) == 0
    out = tmp_path / "targets"
    assert main(["targets", str(tmp_path / "sim"), "--out", str(out), "--background-pings", "3"]) == 0
    rows = list(csv.DictReader((out / "targets.csv").open()))
    pings = len(list((tmp_path / "sim" / "fls").glob("*.png")))
    assert len(rows) == pings
    # The simulated blocks stand out on every ping of this short recording.
    assert all(row["kept"] == "1" for row in rows)
    assert all(int(row["patches"]) >= 1 and float(row["contrast"]) > 1.4 for row in rows)
    sheet = cv2.imread(str(out / "targets_01.png"))
    assert sheet is not None
    assert sheet.shape[1] == 6 * 320
    assert (np.all(sheet == (0, 0, 255), axis=2)).any()  # the outlines are drawn
    assert f"targets found on {pings} of {pings} pings" in capsys.readouterr().out


def test_targets_on_a_blank_recording_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", str(tmp_path / "sim"), "--frames", "2", "--seed", "1"]) == 0
    for path in (tmp_path / "sim" / "fls").glob("*.png"):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(path), np.zeros_like(image))
    out = tmp_path / "targets"
    assert main(["targets", str(tmp_path / "sim"), "--out", str(out), "--pings", "0:2"]) == 0
    text = capsys.readouterr().out
    assert "targets found on 0 of 2 pings" in text
    assert "calibration would fail" in text
    rows = list(csv.DictReader((out / "targets.csv").open()))
    assert [row["kept"] for row in rows] == ["0", "0"]
    assert "blank" in rows[0]["reason"]
