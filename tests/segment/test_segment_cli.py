"""``fls3d segment train | evaluate | sweep`` end to end on a tiny network and a small simulated recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

from fls3d.cli.app import main

TINY = ["--source", "both", "--clouds", "8", "--recordings", "1", "--width", "0.125", "--global-features", "16"]
TINY += ["--points", "128", "--batch-size", "4"]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("segment")
    assert main(["simulate", str(root / "sim"), "--frames", "2", "--seed", "4", "--world", "realistic"]) == 0
    assert main(["segment", "train", "--out", str(root / "model"), *TINY, "--epochs", "2", "--threads", "1"]) == 0
    return root


def test_train_writes_the_model_and_a_rerun_resumes(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = workspace / "model"
    document = json.loads((model / "model.json").read_text())
    assert document["epochs_done"] == 2
    assert document["source"] == "both"
    assert document["clouds"] == 8
    assert document["recordings"] == 1
    assert document["training_seeds"][0] >= 1_000_000  # never a seed a held-out recording uses
    assert 0.0 < document["threshold"] < 1.0
    # A cut per input kind, each chosen on that kind's validation clouds (kinds without one have no entry).
    assert document["thresholds"]
    assert set(document["thresholds"]) <= {"raw", "sor", "fls", "synthetic"}
    assert all(0.05 <= cut <= 0.95 for cut in document["thresholds"].values())
    assert [record["epoch"] for record in document["history"]] == [1, 2]
    assert (model / "model.pt").is_file()
    assert (model / "checkpoint.pt").is_file()
    capsys.readouterr()
    # Same settings, more epochs: a different run, refused without --overwrite.
    code = main(["segment", "train", "--out", str(model), *TINY, "--epochs", "3", "--threads", "1"])
    assert code == 2
    assert "other settings" in capsys.readouterr().err
    # Same settings: resumes after epoch 2 and runs nothing more.
    assert main(["segment", "train", "--out", str(model), *TINY, "--epochs", "2", "--threads", "1"]) == 0
    assert "best epoch" in capsys.readouterr().out
    assert json.loads((model / "model.json").read_text())["history"] == document["history"]


def test_evaluate_writes_table_metrics_and_pictures(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = workspace / "evaluation"
    sim = workspace / "sim"
    code = main(
        [
            *["segment", "evaluate", str(sim), "--model", str(workspace / "model")],
            *["--calibration", str(sim / "truth" / "calibration.toml"), "--out", str(out)],
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "FLS-filtered" in printed
    assert "raw < SOR < FLS" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 2
    rows = {"pointnet", "pointnet-0.5", "pointnet-height", "pointnet-height-0.5", "baseline", "all-object"}
    assert set(metrics["scores"]) == rows
    # The pointnet rows cut at the model's per-input thresholds, the -0.5 rows at 0.5: a higher cut labels a
    # subset of the points object, so never more positives.
    document = json.loads((workspace / "model" / "model.json").read_text())
    cuts = metrics["decision_thresholds"]["pointnet"]
    assert set(cuts) == {"raw", "sor", "sor_range", "fls"}
    for name, cut in cuts.items():
        kind = "sor" if name == "sor_range" else name
        assert cut == document["thresholds"].get(kind, document["threshold"])
        chosen, half = metrics["scores"]["pointnet"][name], metrics["scores"]["pointnet-0.5"][name]
        assert chosen["tp"] + chosen["fn"] == half["tp"] + half["fn"]
        if cut >= 0.5:
            assert chosen["tp"] + chosen["fp"] <= half["tp"] + half["fp"]
        else:
            assert chosen["tp"] + chosen["fp"] >= half["tp"] + half["fp"]
    assert set(metrics["scores"]["pointnet"]) == {"raw", "sor", "sor_range", "fls"}
    assert "range-normalised SOR" in printed
    # Both SORs are subsets of the raw crop; the range-normalised one is a different subset.
    kept = metrics["kept_fraction"]
    assert kept["sor"] < kept["raw"]
    assert kept["sor_range"] < kept["raw"]
    assert kept["sor"] != kept["sor_range"]
    # The height check only relabels the network's object points background: never more true positives.
    for name in ("raw", "sor", "sor_range", "fls"):
        network, checked = metrics["scores"]["pointnet"][name], metrics["scores"]["pointnet-height"][name]
        assert checked["tp"] <= network["tp"]
        assert checked["fp"] <= network["fp"]
        assert checked["tp"] + checked["fn"] == network["tp"] + network["fn"]
    raw = metrics["scores"]["baseline"]["raw"]
    assert raw["tp"] + raw["fn"] > 0  # the recording's blocks are labelled
    for name in ("table.md", "confusion_pointnet.png", "confusion_pointnet-height.png", "segmentation.png"):
        assert (out / name).read_bytes()[:4] in (b"\x89PNG", b"## S")


def test_evaluate_with_labelcloud_boxes(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    labels = workspace / "labels"
    labels.mkdir()
    # One box over the whole working range: every point of frame 0 is "object".
    box = {
        "name": "block",
        "centroid": {"x": 3.0, "y": 0.0, "z": 0.0},
        "dimensions": {"length": 6.0, "width": 12.0, "height": 12.0},
        "rotations": {"x": 0, "y": 0, "z": 0},
    }
    (labels / "000000.json").write_text(json.dumps({"folder": "cloud", "filename": "000000.ply", "objects": [box]}))
    sim = workspace / "sim"
    out = workspace / "evaluation_labelcloud"
    code = main(
        [
            *["segment", "evaluate", str(sim), "--model", str(workspace / "model"), "--no-baseline"],
            *["--calibration", str(sim / "truth" / "calibration.toml"), "--labels", str(labels), "--out", str(out)],
            *["--min-object-top", "0"],
        ]
    )
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 1
    assert metrics["min_object_top_m"] == 0.0
    # A height check of 0 m keeps every blob: the checked rows equal the network's.
    assert metrics["scores"]["pointnet-height"] == metrics["scores"]["pointnet"]
    assert metrics["scores"]["pointnet-height-0.5"] == metrics["scores"]["pointnet-0.5"]
    assert metrics["labels"].startswith("labelCloud")
    raw = metrics["scores"]["pointnet"]["raw"]
    assert raw["fp"] == 0  # nothing is background under that box
    assert raw["tn"] == 0
    capsys.readouterr()
    (labels / "000000.json").write_text("{not json")
    assert (
        main(
            [
                *["segment", "evaluate", str(sim), "--model", str(workspace / "model")],
                *["--calibration", str(sim / "truth" / "calibration.toml"), "--labels", str(labels)],
            ]
        )
        == 2
    )
    assert "000000.json: not JSON" in capsys.readouterr().err


def test_sweep_writes_the_table_plot_and_verdict(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = workspace / "sweep"
    argv = ["segment", "sweep", "--model", str(workspace / "model"), "--out", str(out)]
    argv += ["--levels", "0,2", "--frames", "1", "--no-baseline"]
    assert main(argv) == 0
    table = (out / "sweep.md").read_text()
    assert "| 0 | pointnet |" in table
    assert "range-normalised SOR" in table
    assert "| 2 | pointnet |" in table
    assert "turbidity" in table
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert len(json.loads((out / "sweep.json").read_text())["levels"]) == 2
    capsys.readouterr()
    assert main(argv) == 0  # a rerun reuses both levels
    assert capsys.readouterr().out.count("reused") == 2


def test_a_missing_model_is_a_clear_error(workspace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sim = workspace / "sim"
    code = main(
        [
            *["segment", "evaluate", str(sim), "--model", str(workspace / "nowhere")],
            *["--calibration", str(sim / "truth" / "calibration.toml")],
        ]
    )
    assert code == 2
    assert "model.pt: missing" in capsys.readouterr().err
