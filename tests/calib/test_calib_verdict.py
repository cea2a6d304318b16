"""The verdict: good runs pass; every broken setup users make gets ``fail`` with the fix named, never ``pass``.

Small clean-world recordings (10 clouds) and light settings keep each calibration to a few seconds; the rates
over many random cases are measured by ``benchmarks/accuracy_verdict.py`` (docs/benchmarks.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationResult, CalibrationSettings, calibrate_dataset
from fls3d.calib.trend import frame_trend
from fls3d.calib.verdict import Verdict, VerdictThresholds
from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate
from fls3d.sim.config import BlockPlacement, SceneConfig, TrajectoryConfig

FRAMES = 10
SMALL_FAN = FanGeometry(height=300, width=544)


def _light() -> CalibrationSettings:
    settings = CalibrationSettings()
    return dataclasses.replace(
        settings,
        refine=dataclasses.replace(settings.refine, n_frames=4, max_evals=60),
        consolidation=dataclasses.replace(settings.consolidation, held_out_frames=5, n_bootstrap=200),
    )


def _calibrate(data: Dataset, **options: object) -> CalibrationResult:
    return calibrate_dataset(data, settings=_light(), **options)  # type: ignore[arg-type]


def _verdict(result: CalibrationResult) -> Verdict:
    assert result.verdict is not None
    return result.verdict


@pytest.fixture(scope="module")
def clean() -> Dataset:
    return simulate(SimConfig(frames=FRAMES, seed=4, world="clean", fan=SMALL_FAN))


def test_a_good_run_passes_and_the_verdict_is_in_the_document(clean: Dataset) -> None:
    result = _calibrate(clean)
    verdict = _verdict(result)
    assert verdict.status == "pass", verdict.reasons
    document = result.to_dict()
    assert document["verdict"]["status"] == "pass"
    assert document["verdict"]["reasons"] == []
    assert document["verdict"]["figures"]["coverage"] > VerdictThresholds().coverage_warn
    assert document["checks"]["mirror"]["ratio"] > 2.0
    assert document["verdict"]["figures"]["slide_ratio"] < VerdictThresholds().slide_warn
    # the fit covers the targets far better where they are than with d_y or psi moved (checks.CONTRAST_SHIFTS)
    assert document["verdict"]["figures"]["target_contrast"] > 2 * VerdictThresholds().target_contrast_fail
    # the drift check ran on the accepted frames' own estimates and stamps (tests/calib/test_verdict_trend.py)
    accepted = [record.result for record in result.frames if record.accepted]
    trend = frame_trend(
        np.array([r.theta for r in accepted]), clean.fls_stamps_ns[[r.fls_index for r in accepted]], result.interval95
    )
    figures = document["verdict"]["figures"]
    assert figures["trend_tested"] is True
    assert figures["trend_frames"] == len(accepted)
    assert figures["trend_rho_psi"] == pytest.approx(trend.rho[1])
    assert figures["trend_drift_sigma_d_y"] == pytest.approx(trend.drift_sigma[0])
    assert abs(figures["trend_rho_d_y"]) < VerdictThresholds().trend_rho_warn


def test_wrong_range_fails_and_quotes_the_implied_range(clean: Dataset) -> None:
    stated = dataclasses.replace(clean, fan=dataclasses.replace(clean.fan, range_max=8.0), truth=None)
    verdict = _verdict(_calibrate(stated))
    assert verdict.status == "fail"
    text = " ".join(verdict.reasons)
    assert "--range-max" in text
    assert "about 6." in text or "implies 6." in text, text


def test_a_mirrored_image_fails_and_names_fls_mirror(clean: Dataset) -> None:
    pings = [dataclasses.replace(p, image=np.ascontiguousarray(p.image[:, ::-1])) for p in clean.pings]
    verdict = _verdict(_calibrate(dataclasses.replace(clean, pings=pings, truth=None)))
    assert verdict.status == "fail"
    assert "--fls-mirror" in verdict.reasons[0]


def test_the_other_cloud_convention_fails_and_names_cloud_frame(clean: Dataset) -> None:
    flip = np.array([1.0, -1.0, -1.0], dtype=np.float32)
    clouds = [dataclasses.replace(c, points=(c.points * flip).astype(np.float32)) for c in clean.clouds]
    data = dataclasses.replace(clean, clouds=clouds, truth=None, provenance={"cloud_convention": "flu"})
    verdict = _verdict(_calibrate(data))
    assert verdict.status == "fail"
    assert "--cloud-frame frd" in verdict.reasons[0]


def test_clouds_of_another_recording_never_pass(clean: Dataset) -> None:
    other_field = SceneConfig(
        blocks=(
            BlockPlacement(2.0, -0.26, 1.0),
            BlockPlacement(3.2, 0.35, 0.0),
            BlockPlacement(1.6, 0.6, -0.7),
        )
    )
    other = simulate(SimConfig(frames=FRAMES, seed=1004, world="clean", scene=other_field, fan=SMALL_FAN))
    verdict = _verdict(_calibrate(dataclasses.replace(clean, clouds=list(other.clouds), truth=None)))
    assert verdict.status == "fail", verdict.reasons


def test_a_one_second_offset_given_as_zero_fails_with_the_offset_named() -> None:
    lively = simulate(
        SimConfig(
            frames=FRAMES,
            seed=6,
            world="clean",
            fan=SMALL_FAN,
            time_offset_s=1.0,
            trajectory=TrajectoryConfig.lively(),
        )
    )
    verdict = _verdict(_calibrate(lively, time_offset=0.0))
    assert verdict.status == "fail"
    assert any("--time-offset" in reason for reason in verdict.reasons), verdict.reasons


def test_a_wall_that_looks_the_same_slid_sideways_never_passes() -> None:
    # Along a long wall every lateral offset fits about as well: the estimate lands metres off with every frame
    # agreeing and a narrow interval, so only the objective's breadth in d_y can tell.
    wall = simulate(SimConfig(frames=FRAMES, seed=4, world="clean", fan=SMALL_FAN, scene=SceneConfig(kind="wall")))
    verdict = _verdict(_calibrate(wall))
    assert verdict.status == "fail", verdict.reasons
    assert verdict.figures["slide_ratio"] > VerdictThresholds().slide_fail  # type: ignore[operator]
    assert any("d_y is not determined" in reason for reason in verdict.reasons)


def test_thresholds_are_validated() -> None:
    from fls3d.calib import CalibrationError

    with pytest.raises(CalibrationError, match="coverage_fail"):
        VerdictThresholds(coverage_fail=float("nan"))
    with pytest.raises(CalibrationError, match="must not exceed"):
        VerdictThresholds(coverage_fail=0.9, coverage_warn=0.5)
    with pytest.raises(CalibrationError, match="must not exceed"):
        VerdictThresholds(slide_warn=0.7, slide_fail=0.6)


def test_auto_time_offset_on_a_slow_run_is_never_worse_than_keeping_zero(clean: Dataset) -> None:
    assert clean.truth is not None
    auto = _calibrate(clean, time_offset="auto", checks=False)
    kept = _calibrate(clean, time_offset=0.0, checks=False)
    assert auto.time_offset is not None
    if auto.time_offset.uncertainty_s > 0.1:
        assert auto.time_offset_s == 0.0, "an estimate it cannot trust must not be applied"
        assert any("NOT applied" in warning for warning in auto.warnings)
    truth = clean.truth.calibration.as_array()
    error_auto = np.abs(auto.calibration.as_array() - truth)
    error_kept = np.abs(kept.calibration.as_array() - truth)
    assert np.all(error_auto <= error_kept + np.array([0.005, 0.002, 0.002, 0.002]))
