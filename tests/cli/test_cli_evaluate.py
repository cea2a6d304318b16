"""``fls3d evaluate`` and ``fls3d denoise`` end to end on a small simulated native dataset, and their bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fls3d.cli.app import main
from fls3d.io import read_dataset, read_ply


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("evaluate")
    assert main(["simulate", str(root / "sim"), "--frames", "5", "--seed", "3", "--world", "clean"]) == 0
    truth = (root / "sim" / "truth" / "calibration.toml").read_text()
    dy = float(truth.split("dy = ")[1].split("\n")[0])
    (root / "manual.toml").write_text(
        f"[calibration_params]\ndy = {dy + 0.015}\npsi = 0.0\nradius_scale = 1.0\naz_scale = 1.0\n"
    )
    return root


def test_evaluate_prints_and_writes_both_tables(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = workspace / "evaluation"
    truth = workspace / "sim" / "truth" / "calibration.toml"
    code = main(
        [
            "evaluate",
            str(workspace / "sim"),
            "-c",
            str(workspace / "manual.toml"),
            "--against",
            str(truth),
            "--out",
            str(out),
        ]
    )
    assert code == 0
    shown = capsys.readouterr().out
    assert "Table I" in shown
    assert "Table II" in shown
    document = json.loads((out / "metrics.json").read_text())
    rows = document["calibrations"]
    assert list(rows) == ["manual", "calibration"]
    assert rows["calibration"]["file"] == str(truth)
    manual, true = rows["manual"], rows["calibration"]
    assert true["labelled"]["dice"] > manual["labelled"]["dice"]
    assert true["labelled"]["reprojection_px"] < manual["labelled"]["reprojection_px"]
    assert true["all_frames"]["iou"] > manual["all_frames"]["iou"]
    assert true["all_frames"]["frames"] == manual["all_frames"]["frames"] > 0
    assert true["parameter_errors"]["dy_m"] == pytest.approx(0.0)
    assert document["labels"]["skipped"] == 0
    markdown = (out / "tables.md").read_text()
    assert markdown.count("| manual |") == 3
    assert "| calibration |" in markdown


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[calibration_params]\ndy = 0.1\npsi = 0.0\nradius_scale = 1.0\n", "lacks az_scale"),
        (
            "[calibration_params]\ndy = nan\npsi = 0.0\nradius_scale = 1.0\naz_scale = 1.0\n",
            "dy must be a finite number",
        ),
        (
            "[calibration_params]\ndy = 0.1\npsi = inf\nradius_scale = 1.0\naz_scale = 1.0\n",
            "psi must be a finite number",
        ),
    ],
)
def test_a_bad_calibration_file_is_refused_with_a_clear_message(
    workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert main(["evaluate", str(workspace / "sim"), "-c", str(workspace / "manual.toml"), "--against", str(bad)]) == 2
    error = capsys.readouterr().err
    assert message in error
    assert str(bad) in error
    assert "Traceback" not in error


def test_labels_pointing_at_missing_frames_are_warned_about_and_counted(
    workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    native = json.loads((workspace / "sim" / "labels.json").read_text())
    labels = native["labels"]
    broken = dict(labels[0], points_frame=40)
    (tmp_path / "labels.json").write_text(
        json.dumps({"version": 1, "order": native.get("order", "polygon"), "labels": [*labels, broken]})
    )
    out = tmp_path / "out"
    code = main(
        [
            "evaluate",
            str(workspace / "sim"),
            "-c",
            str(workspace / "manual.toml"),
            "--labels",
            str(tmp_path / "labels.json"),
            "--out",
            str(out),
        ]
    )
    assert code == 0
    error = capsys.readouterr().err
    assert f"label {len(labels)} (points_frame 40" in error
    assert "cloud 40 does not exist (the dataset has 5 clouds)" in error
    document = json.loads((out / "metrics.json").read_text())
    assert document["labels"]["total"] == len(labels) + 1
    assert document["labels"]["skipped"] == 1
    assert document["calibrations"]["manual"]["labelled"]["frames"] == len(labels)


def test_a_missing_labels_file_is_a_clean_error(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "evaluate",
            str(workspace / "sim"),
            "-c",
            str(workspace / "manual.toml"),
            "--labels",
            str(workspace / "none.json"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "labels file not found" in err
    assert "Traceback" not in err  # the cause is kept (below), the user still sees the message only


def test_a_labels_file_error_keeps_its_cause(tmp_path: Path) -> None:
    from fls3d.cli.evaluate import read_labels_file
    from fls3d.io.errors import DatasetError

    with pytest.raises(DatasetError, match="labels file not found") as missing:
        read_labels_file(tmp_path / "none.json")
    assert isinstance(missing.value.__cause__, FileNotFoundError)
    (tmp_path / "bad.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(DatasetError, match="not a readable JSON labels file") as broken:
        read_labels_file(tmp_path / "bad.json")
    assert isinstance(broken.value.__cause__, json.JSONDecodeError)


def test_denoise_writes_keep_masks_and_clouds_and_resumes(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = workspace / "denoised"
    truth = workspace / "sim" / "truth" / "calibration.toml"
    assert main(["denoise", str(workspace / "sim"), "-c", str(truth), "--out", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "object recall" in shown
    data = read_dataset(workspace / "sim")
    for index, cloud in enumerate(data.clouds):
        keep = np.load(out / "keep" / f"{index:06d}.npy")
        assert keep.dtype == np.bool_
        assert keep.shape == (len(cloud),)
        cleaned = read_ply(out / "clouds" / f"{index:06d}.ply")
        np.testing.assert_array_equal(cleaned.points, cloud.points[keep])
        assert cleaned.labels is not None
        assert cloud.labels is not None
        np.testing.assert_array_equal(cleaned.labels, cloud.labels[keep])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == {"denoised": 5, "reused": 0, "available": 5}
    assert summary["labels"]["object_recall"] >= 0.9
    assert summary["labels"]["clutter_removal"] >= 0.8
    assert summary["points"]["kept"] == sum(frame["kept"] for frame in summary["per_frame"])

    stamp = (out / "keep" / "000002.npy").stat().st_mtime_ns
    assert main(["denoise", str(workspace / "sim"), "-c", str(truth), "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["frames"]["reused"] == 5
    assert (out / "keep" / "000002.npy").stat().st_mtime_ns == stamp

    capsys.readouterr()
    assert main(["denoise", str(workspace / "sim"), "-c", str(truth), "--out", str(out), "--margin", "4"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    args = ["denoise", str(workspace / "sim"), "-c", str(truth), "--out", str(out), "--margin", "4", "--overwrite"]
    assert main(args) == 0
    assert json.loads((out / "summary.json").read_text())["settings"]["margin_px"] == 4.0


def test_denoise_sor_and_bad_options(workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    manual = str(workspace / "manual.toml")
    args = [
        "denoise",
        str(workspace / "sim"),
        "-c",
        manual,
        "--out",
        str(tmp_path / "sor"),
        "--method",
        "sor",
        "--frames",
        "1:3",
    ]
    assert main(args) == 0
    assert sorted(p.name for p in (tmp_path / "sor" / "keep").iterdir()) == ["000001.npy", "000002.npy"]
    capsys.readouterr()
    bad = ["denoise", str(workspace / "sim"), "-c", manual, "--out", str(tmp_path / "x"), "--working-range", "5:1"]
    assert main(bad) == 2
    assert "--working-range" in capsys.readouterr().err


def test_denoise_range_normalised_sor(workspace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np

    args = ["denoise", str(workspace / "sim"), "--method", "sor", "--frames", "1:2"]
    assert main([*args, "--out", str(tmp_path / "metric")]) == 0
    assert main([*args, "--out", str(tmp_path / "range"), "--sor-scale", "range"]) == 0
    assert json.loads((tmp_path / "range" / "summary.json").read_text())["settings"]["sor_scale"] == "range"
    assert "sor_scale" not in json.loads((tmp_path / "metric" / "summary.json").read_text())["settings"]
    metric, ranged = (np.load(tmp_path / name / "keep" / "000001.npy") for name in ("metric", "range"))
    assert metric.shape == ranged.shape
    assert (metric != ranged).any()
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "bad"), "--sor-scale", "log"]) == 2
    assert "--sor-scale" in capsys.readouterr().err
