"""Tables I and II on simulated data: the truth and the automatic calibration beat a tape-measured one."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fls3d.calib import calibrate_dataset
from fls3d.data import CornerLabel, Dataset
from fls3d.evaluate import (
    CONTOUR_METRICS,
    LABELLED_METRICS,
    Comparison,
    EvaluationError,
    compare_calibrations,
    comparison_tables,
    comparison_to_dict,
    evaluate_labelled,
    tables_markdown,
)
from fls3d.geometry import Calibration
from fls3d.sim import SimConfig, simulate

HIGHER_IS_BETTER = {"dice": True, "iou": True, "chamfer_px": False, "reprojection_px": False}
HIGHER_IS_BETTER_II = {"coverage": True, "iou": True, "mi": True, "hausdorff_px": False}


@pytest.fixture(scope="module")
def data() -> Dataset:
    return simulate(SimConfig(frames=10, seed=5, world="clean"))


def manual_of(truth: Calibration) -> Calibration:
    """A tape-measure calibration: d_y 1.5 cm off, no yaw, unit scales."""
    return dataclasses.replace(truth, dy=truth.dy + 0.015, psi=0.0, s_r=1.0, s_alpha=1.0)


def assert_beats(comparison: Comparison, better: str, worse: str) -> None:
    rows = {score.name: score for score in comparison.scores}
    for name in LABELLED_METRICS:
        good, bad = rows[better].labelled.mean(name), rows[worse].labelled.mean(name)
        assert (good > bad) if HIGHER_IS_BETTER[name] else (good < bad), (name, good, bad)
    for name in CONTOUR_METRICS:
        good, bad = rows[better].contours.mean(name), rows[worse].contours.mean(name)
        assert (good > bad) if HIGHER_IS_BETTER_II[name] else (good < bad), (name, good, bad)


def test_truth_beats_the_manual_calibration_on_every_metric(data: Dataset) -> None:
    assert data.truth is not None
    truth = data.truth.calibration
    comparison = compare_calibrations(data, {"manual": manual_of(truth), "truth": truth})
    assert_beats(comparison, "truth", "manual")
    rows = {score.name: score for score in comparison.scores}
    # The simulator's labels are exact projections of the true corners.
    assert rows["truth"].labelled.mean("reprojection_px") < 0.1
    assert rows["truth"].labelled.mean("iou") > 0.99
    assert rows["truth"].parameter_errors == pytest.approx(
        {"dy_m": 0, "psi_deg": 0, "s_r": 0, "s_alpha": 0, "corners_px": 0}
    )
    assert rows["manual"].parameter_errors is not None
    assert rows["manual"].parameter_errors["dy_m"] == pytest.approx(0.015)
    assert len(rows["truth"].labelled.frames) == len(data.corner_labels) > 0
    assert len(rows["truth"].contours.frames) == comparison.frames_total - sum(comparison.frames_skipped.values())


def test_the_automatic_calibration_beats_the_manual_one(data: Dataset) -> None:
    assert data.truth is not None
    auto = calibrate_dataset(data).calibration
    comparison = compare_calibrations(data, [("manual", manual_of(data.truth.calibration)), ("auto", auto)])
    assert_beats(comparison, "auto", "manual")


def test_tables_and_json_hold_one_row_per_calibration(data: Dataset) -> None:
    assert data.truth is not None
    truth = data.truth.calibration
    comparison = compare_calibrations(data, {"manual": manual_of(truth), "truth": truth}, frames=slice(0, 4))
    tables = comparison_tables(comparison)
    assert [table.rows[0][0] for table in tables] == ["manual"] * 3
    assert tables[0].best[1][1:5] == (True, True, True, True)  # the truth row wins all of Table I
    text = tables_markdown(tables)
    assert "| **1.000** |" in text
    assert text.count("| manual |") == 3
    document = json.loads(json.dumps(comparison_to_dict(comparison, files={"truth": "t.toml"}), allow_nan=False))
    entry = document["calibrations"]["truth"]
    assert entry["file"] == "t.toml"
    assert set(entry["labelled"]) == {*LABELLED_METRICS, "frames"}
    assert set(entry["all_frames"]) >= {*CONTOUR_METRICS, "frames"}
    assert entry["all_frames"]["frames"] <= 4
    assert document["labels"]["skipped"] == 0


def test_labels_pointing_at_missing_frames_are_skipped_and_reported(data: Dataset) -> None:
    assert data.truth is not None
    good = data.corner_labels[0]
    labels = [
        good,
        CornerLabel(cloud_index=999, fls_index=good.fls_index, fls_uv=good.fls_uv, points=good.points),
        CornerLabel(cloud_index=good.cloud_index, fls_index=-1, fls_uv=good.fls_uv, points=good.points),
    ]
    comparison = compare_calibrations(data, {"truth": data.truth.calibration}, labels=labels, frames=slice(0, 2))
    assert comparison.labels_total == 3
    assert [s.number for s in comparison.labels_skipped] == [1, 2]
    assert "cloud 999 does not exist" in comparison.labels_skipped[0].reason
    assert "FLS image -1 does not exist" in comparison.labels_skipped[1].reason
    assert len(comparison.scores[0].labelled.frames) == 1
    document = comparison_to_dict(comparison)
    assert document["labels"]["skipped"] == 2
    assert document["labels"]["skipped_labels"][0]["points_frame"] == 999


def test_labelled_metrics_respond_to_a_shift(data: Dataset) -> None:
    assert data.truth is not None
    truth = data.truth.calibration
    counts = {"n_clouds": len(data.clouds), "n_pings": len(data.pings)}
    exact = evaluate_labelled(data.corner_labels, truth, data.fan, **counts)
    shifted = evaluate_labelled(data.corner_labels, dataclasses.replace(truth, dy=truth.dy + 0.03), data.fan, **counts)
    # 3 cm at 100 px/m moves every corner by about 3 px (times the display scales, ~1.03).
    assert shifted.mean("reprojection_px") == pytest.approx(3.0 * truth.s_r, rel=0.03)
    assert shifted.mean("iou") < exact.mean("iou") - 0.1
    assert np.all([frame.dice >= frame.iou for frame in shifted.frames])


def test_nothing_to_evaluate_is_an_error(data: Dataset) -> None:
    with pytest.raises(EvaluationError, match="at least one calibration"):
        compare_calibrations(data, {})
    with pytest.raises(EvaluationError, match="unique"):
        compare_calibrations(data, [("a", Calibration()), ("a", Calibration())])
    with pytest.raises(EvaluationError, match="nothing to evaluate"):
        compare_calibrations(data, {"x": Calibration()}, labels=[], frames=slice(0, 0))
