"""The real Water Linked recording through the CLI: info, extract, and SOR denoising without a calibration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fls3d.cli.app import main

RECORDING = Path(__file__).resolve().parents[1] / "data" / "waterlinked" / "ship_short.sonar"


def test_info_reads_the_recording(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(RECORDING)]) == 0
    shown = capsys.readouterr().out
    assert "6 clouds" in shown
    assert "0 pings" in shown


def test_extract_then_sor_denoise_without_a_calibration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dataset = tmp_path / "ship"
    assert main(["extract", str(RECORDING), "--out", str(dataset)]) == 0
    assert len(list((dataset / "cloud").glob("*.ply"))) == 6
    out = tmp_path / "denoised"
    assert main(["denoise", str(dataset), "--method", "sor", "--out", str(out)]) == 0
    keeps = sorted((out / "keep").glob("*.npy"))
    assert [k.name for k in keeps] == [f"{i:06d}.npy" for i in range(6)]
    kept = np.load(keeps[0])
    assert kept.dtype == np.bool_
    assert 0.8 < kept.mean() < 1.0  # SOR drops a few isolated returns, not the hull
    assert json.loads((out / "run.json").read_text())["calibration"] is None


def test_the_fls_filter_needs_a_calibration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["denoise", str(RECORDING), "--out", str(tmp_path / "o")]) == 2
    assert "give --calibration" in capsys.readouterr().err
