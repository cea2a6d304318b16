"""The verdict's coverage rule on the figures of measured runs (docs/design.md, "Issue 11 verdict, session 4"):
accurate realistic runs whose Table II mask holds floor texture pass; unrelated clouds fail on either form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from verdict_cases import judge_checks

from fls3d.calib.checks import MirrorCheck, Overlap, SetupChecks
from fls3d.calib.verdict import VerdictThresholds, judge

LOWER = np.array([-1.5, -math.radians(45.0), 0.7, 0.7])
UPPER = np.array([1.5, math.radians(45.0), 1.4, 1.4])


def _status(
    coverage: float,
    target: float,
    *,
    frames_used: int = 18,
    frames_estimated: int = 20,
    target_contrast: float = math.nan,
) -> tuple[str, tuple[str, ...]]:
    verdict = judge(
        theta=np.array([0.1, 0.05, 1.02, 0.98]),
        lower=LOWER,
        upper=UPPER,
        overlap=Overlap(
            coverage=coverage, iou=0.2, n_frames=8, target_coverage=target, target_contrast=target_contrast
        ),
        frames_used=frames_used,
        frames_estimated=frames_estimated,
        loss_start=-5.0,
        loss_final=-9.0,
        start_is_identity=True,
        checks=None,
        range_max_m=6.0,
    )
    return verdict.status, verdict.reasons


@pytest.mark.parametrize(
    ("case", "coverage", "target"),
    [("seed 108", 0.233, 0.219), ("seed 109", 0.249, 0.242), ("seed 117", 0.432, 0.134), ("clean", 0.62, 0.52)],
)
def test_accurate_runs_with_a_poor_mask_pass(case: str, coverage: float, target: float) -> None:
    status, reasons = _status(coverage, target)
    assert status == "pass", (case, reasons)


@pytest.mark.parametrize(
    ("case", "coverage", "target", "contrast"),
    [  # merged code, session 5 (the session-4 figures had no contrast)
        ("realistic unrelated 200", 0.123, 0.017, 0.72),
        ("realistic unrelated 201", 0.150, 0.045, 2.2),
        ("clean unrelated 200", 0.131, 0.118, 1.15),
        ("realistic 1 s offset given as 0, seed 201", 0.155, 0.095, 2.7),
    ],
)
def test_unrelated_clouds_fail_on_the_overlap(case: str, coverage: float, target: float, contrast: float) -> None:
    status, reasons = _status(coverage, target, target_contrast=contrast)
    assert status == "fail", (case, reasons)
    assert any("cover" in reason for reason in reasons)


def test_a_good_table_ii_coverage_does_not_hide_uncovered_targets() -> None:
    status, reasons = _status(0.45, 0.03)
    assert status == "fail"
    assert "3 % of the FLS targets" in reasons[0]


def test_a_cloud_that_covers_next_to_nothing_fails_whatever_its_contrast() -> None:
    status, reasons = _status(0.08, 0.2, target_contrast=20.0)
    assert status == "fail"
    assert "does not cover the FLS targets" in reasons[0]


def test_few_frames_warn_and_name_the_fix() -> None:
    status, reasons = _status(0.6, 0.5, frames_used=3, frames_estimated=3)
    assert status == "warn"
    assert "more frames" in reasons[0]


def _with_mirror(mirror_ratio: float, convention_ratio: float) -> tuple[str, tuple[str, ...]]:
    checks = SetupChecks(
        control=None,
        mirror=MirrorCheck(
            score=1.0, ratio=mirror_ratio, convention_score=1.0, convention_ratio=convention_ratio, median_z_m=0.3
        ),
        range_scale=None,
        offset=None,
        seconds=0.0,
    )
    verdict = judge_checks(
        checks,
        theta=np.array([0.1, 0.05, 1.02, 0.98]),
        overlap=Overlap(coverage=0.3, iou=0.2, n_frames=8, target_coverage=0.2),
    )
    return verdict.status, verdict.reasons


def test_clouds_of_another_recording_from_a_static_vehicle_never_pass() -> None:
    # realistic world, static vehicle, unrelated clouds (seed 200), like-with-like ratios of session 6: the control
    # is uninformative and only the mirror / convention ratios (0.98 / 0.91) tell
    status, reasons = _with_mirror(0.98, 0.91)
    assert status == "fail"
    assert "same recording" in reasons[0]


def test_a_good_run_whose_setup_is_specific_passes() -> None:
    # the least specific good realistic runs of session 6's exploration (seeds 101, 103): 1.36 / 1.36, 1.28 / 1.42
    assert _with_mirror(1.36, 1.36)[0] == "pass"
    assert _with_mirror(1.28, 1.42)[0] == "pass"


# Session 5: figures of runs on the merged code (docs/benchmarks.md, "Issue 11 verdict, session 5"): the Table II
# coverage, the target coverage and the target contrast (target coverage at the result over its best at d_y
# +-0.5 m / psi +-8 deg).
@pytest.mark.parametrize(
    ("case", "coverage", "target", "contrast"),
    [
        ("realistic seed 111, accurate (d_y -0.6 cm, psi +0.11 deg)", 0.188, 0.218, 9.5),
        ("realistic seed 117, accurate", 0.386, 0.102, 8.5),
        ("realistic seed 108, accurate", 0.230, 0.180, 18.0),
    ],
)
def test_accurate_runs_with_low_coverage_but_a_specific_fit_pass(
    case: str, coverage: float, target: float, contrast: float
) -> None:
    status, reasons = _status(coverage, target, target_contrast=contrast)
    assert status == "pass", (case, reasons)


def test_a_low_coverage_is_rescued_only_by_a_clearly_specific_fit() -> None:
    limits = VerdictThresholds()
    between = (limits.target_contrast_fail + limits.target_contrast_rescue) / 2
    status, reasons = _status(0.18, 0.2, target_contrast=between)
    assert status == "fail", reasons
    assert "Table II coverage" in reasons[0], reasons
    assert "rescues" in reasons[0], reasons
    assert _status(0.18, 0.2, target_contrast=limits.target_contrast_rescue + 0.5)[0] == "pass"
    assert _status(0.18, 0.2)[0] == "fail", "without a contrast the coverage alone decides"


def test_a_fit_no_better_on_the_targets_than_beside_them_fails_at_any_coverage() -> None:
    status, reasons = _status(0.6, 0.5, target_contrast=1.2)
    assert status == "fail"
    assert "hardly better at the result than beside it" in reasons[0]
