"""The setup checks' verdict on the figures of measured runs (docs/design.md, "Issue 11 verdict, session 6"):
each alternative setup (mirrored image, other cloud convention, z negated) is named only when it fits better than
the run's own setup AND covers the FLS targets specifically at its own optimum (its target contrast)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from verdict_cases import judge_checks

from fls3d.calib import CalibrationSettings
from fls3d.calib.checks import MirrorCheck, Overlap, RangeCheck, SetupChecks, setup_check_settings, target_contrast
from fls3d.calib.context import build_frame_context
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate

NAN = math.nan


def _judge(
    ratios: tuple[float, float, float],
    contrasts: tuple[float, float, float],
    median_z: float,
    *,
    overlap_contrast: float = 1.6,
) -> tuple[str, tuple[str, ...]]:
    mirror, convention, zflip = ratios
    checks = SetupChecks(
        control=None,
        mirror=MirrorCheck(
            score=1.0,
            ratio=mirror,
            convention_score=1.0,
            convention_ratio=convention,
            median_z_m=median_z,
            base_score=1.0,
            contrast=contrasts[0],
            convention_contrast=contrasts[1],
            zflip_ratio=zflip,
            zflip_contrast=contrasts[2],
        ),
        range_scale=None,
        offset=None,
        seconds=0.0,
    )
    verdict = judge_checks(
        checks,
        theta=np.array([0.1, 0.05, 1.02, 0.98]),
        overlap=Overlap(coverage=0.3, iou=0.2, n_frames=8, target_coverage=0.2, target_contrast=overlap_contrast),
    )
    return verdict.status, verdict.reasons


# (ratios mirror / convention / z, contrasts mirror / convention / z, median z of the points) measured by the
# exploration of session 6 on the checks' frames (realistic world unless named)
@pytest.mark.parametrize(
    ("case", "ratios", "contrasts", "median_z"),
    [
        ("good 100", (1.49, 1.40, NAN), (NAN, NAN, NAN), 0.4),
        ("good 103 (the lowest mirror ratio)", (1.28, 1.42, NAN), (NAN, NAN, NAN), 0.4),
        ("good 104", (1.57, 1.63, NAN), (1.19, 0.53, NAN), 0.4),
        ("clean good 100", (3.88, 5.09, NAN), (NAN, NAN, NAN), 0.4),
    ],
)
def test_good_runs_name_no_alternative(
    case: str, ratios: tuple[float, float, float], contrasts: tuple[float, float, float], median_z: float
) -> None:
    status, reasons = _judge(ratios, contrasts, median_z)
    assert status == "pass", (case, reasons)


def test_a_mirrored_image_names_fls_mirror() -> None:
    # realistic mirror 200: the mirrored image fits (0.78, contrast 15.3); the convention also scores better (0.88)
    # but only by blanketing the fan with the floor its flipped z leaves in (contrast 2.1)
    status, reasons = _judge((0.78, 0.88, NAN), (15.3, 2.1, NAN), 0.4)
    assert status == "fail"
    assert "--fls-mirror" in reasons[0], reasons
    assert "--cloud-frame" not in reasons[0], reasons


def test_clouds_in_flu_name_cloud_frame() -> None:
    # realistic flu 200 is the mirror run's twin: the convention fits specifically, the mirrored image does not
    status, reasons = _judge((0.86, 0.76, 1.2), (2.1, 15.3, 0.8), -0.4)
    assert status == "fail"
    assert "--cloud-frame" in reasons[0], reasons
    assert "--fls-mirror" not in reasons[0], reasons


def test_clouds_with_z_negated_alone_name_the_cause_not_cloud_frame_as_the_fix() -> None:
    # realistic zflip 200: z negated alone fits (0.89, contrast 13.5); mirror and convention score worse
    status, reasons = _judge((1.17, 1.14, 0.89), (0.7, 0.9, 13.5), -0.4)
    assert status == "fail"
    assert "z negated alone" in reasons[0], reasons
    assert "z axis points up" in reasons[0], reasons
    assert "does not fix this" in reasons[0]


def test_an_alternative_that_scores_better_without_covering_the_targets_names_nothing() -> None:
    # unrelated clouds score better mirrored or flipped without covering the targets there (contrasts 1.2-2.4):
    # no fix is named, and the run's setup being no better than either fails it
    status, reasons = _judge((0.98, 0.91, 0.95), (2.0, 1.2, 1.0), -0.1)
    assert status == "fail"
    assert not any("--fls-mirror" in reason or "--cloud-frame" in reason for reason in reasons), reasons
    assert "same recording" in reasons[0]


def test_both_alike_alternatives_are_told_apart_by_the_clouds_height() -> None:
    # no floor in view (a hull): mirror and convention fit alike; the points above the sonar say FLU
    status, reasons = _judge((0.5, 0.5, NAN), (9.0, 10.0, NAN), -0.5)
    assert status == "fail"
    assert "--cloud-frame" in reasons[0], reasons
    assert "z < 0" in reasons[0], reasons
    status, reasons = _judge((0.5, 0.5, NAN), (9.0, 10.0, NAN), 0.5)
    assert "--fls-mirror" in reasons[0], reasons


def test_the_target_contrast_tells_a_right_setup_from_a_mirrored_one() -> None:
    # a real computation on a small clean recording: at the true theta the cloud covers the FLS targets far
    # better than beside them; on the mirrored images at the mirrored theta (d_y and psi negated: the same
    # projection drawn the other way round) it covers them where the cloud's own mirror image lies, not where
    # the targets are
    data = simulate(SimConfig(frames=3, seed=4, world="clean", fan=FanGeometry(height=240, width=436)))
    assert data.truth is not None
    settings = setup_check_settings(CalibrationSettings())
    truth = data.truth.calibration.as_array()
    frames = [data.frames()[i] for i in range(3)]
    right = [build_frame_context(f.ping.image, f.cloud.points, data.fan, settings, index=f.index) for f in frames]
    flipped = [
        build_frame_context(
            np.ascontiguousarray(f.ping.image[:, ::-1]), f.cloud.points, data.fan, settings, index=f.index
        )
        for f in frames
    ]
    mirrored_theta = truth * np.array([-1.0, -1.0, 1.0, 1.0])
    right_contrast = target_contrast(right, truth)
    assert right_contrast >= 4.0, right_contrast
    assert target_contrast(flipped, mirrored_theta) < right_contrast / 2
    assert math.isnan(target_contrast([], truth))


def test_a_named_fix_comes_before_the_setups_lack_of_specificity() -> None:
    # realistic range8 seed 200 (session 6): the wide range search names --range-max (s_r 1.38) while the run's
    # own, wrong, setup fits hardly better than the mirrored image or the other convention (0.97 / 0.95)
    checks = SetupChecks(
        control=None,
        mirror=MirrorCheck(
            score=1.0, ratio=0.965, convention_score=1.0, convention_ratio=0.954, median_z_m=0.4, contrast=1.3
        ),
        range_scale=RangeCheck(s_r=1.38, score=1.0, ratio=0.6, implied_range_m=5.8),
        offset=None,
        seconds=0.0,
    )
    verdict = judge_checks(
        checks,
        theta=np.array([0.1, 0.05, 1.25, 0.9]),
        overlap=Overlap(coverage=0.3, iou=0.2, n_frames=8, target_coverage=0.2, target_contrast=1.2),
        range_max_m=8.0,
    )
    assert verdict.status == "fail"
    assert "--range-max" in verdict.reasons[0], verdict.reasons
    assert any("hardly better than a mirrored image" in reason for reason in verdict.reasons[1:])


def test_a_low_specificity_does_not_overrule_a_fit_specific_to_the_targets() -> None:
    # realistic good seed 111 (session 6): ratios 1.11 / 1.01 (a warn on the ratios alone), yet the result covers
    # the targets 8.6 times better where they are than beside them, and is accurate (d_y -1.4 cm, psi +0.23 deg);
    # realistic reversed clouds of a slow run, seed 200 (ratios 1.08 / 1.15, contrast 6.1) are accurate too
    # (d_y -0.20 cm, psi -0.18 deg, measured with the truth kept): a pass is right for both
    assert _judge((1.11, 1.01, NAN), (1.3, 0.8, NAN), 0.4, overlap_contrast=8.6)[0] == "pass"
    assert _judge((1.08, 1.15, NAN), (0.8, 0.8, NAN), 0.4, overlap_contrast=6.1)[0] == "pass"
    # where the overlap shows no specific fit, the ratios still decide: below specific_fail a fail, ...
    status, reasons = _judge((1.05, 1.01, NAN), (1.3, 0.8, NAN), 0.4, overlap_contrast=3.0)
    assert status == "fail"
    assert "same recording" in reasons[-1]
    # ... in the warn band a warn (realistic good seed 119: 1.24 / 1.22, contrast 3.8; reversed lively clouds
    # seed 200: 1.18 / 1.11, contrast 2.8, 3 cm and 0.6 deg off)
    assert _judge((1.24, 1.22, NAN), (1.1, 1.0, NAN), 0.4, overlap_contrast=3.8)[0] == "warn"
    assert _judge((1.18, 1.11, NAN), (0.8, 0.7, NAN), 0.4, overlap_contrast=2.8)[0] == "warn"
