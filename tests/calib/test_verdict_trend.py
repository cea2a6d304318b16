"""The verdict's drift check (issue 11, session 7; docs/design.md, "Issue 11 verdict, session 7"): per-frame
estimates that trend with time warn, or fail where the drift is large against the reported interval, naming the
pairing (clock drift, order, --time-offset) and a moved mount; noise, a tiny trend and too few frames do not.

The figures of real runs are checked where those runs already calibrate: a good 10-frame clean run reports the
trend of its accepted frames (tests/calib/test_calib_verdict.py), a 3-frame run says the trend was not tested
(tests/calib/test_verdict_unseen.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.calib import CalibrationError
from fls3d.calib.checks import Overlap
from fls3d.calib.trend import TREND_MIN_FRAMES, frame_trend
from fls3d.calib.verdict import Verdict, VerdictThresholds, judge

LOWER = np.array([-1.5, -math.radians(45.0), 0.7, 0.7])
UPPER = np.array([1.5, math.radians(45.0), 1.4, 1.4])
THETA = np.array([0.1, 0.05, 1.0, 1.0])
DRIFT = "per-frame estimates drift"


def _estimates(
    n: int, *, drift_dy: float, noise_dy: float, drift_psi: float = 0.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` frames 0.2 s apart (a 5 Hz 3D sonar) whose d_y and psi change linearly by the drifts, plus noise."""
    rng = np.random.default_rng(seed)
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 200_000_000
    ramp = np.linspace(-0.5, 0.5, n)
    estimates = np.tile(THETA, (n, 1))
    estimates[:, 0] += drift_dy * ramp + noise_dy * rng.standard_normal(n)
    estimates[:, 1] += drift_psi * ramp + 0.004 * rng.standard_normal(n)
    estimates[:, 2:] += 0.005 * rng.standard_normal((n, 2))
    return estimates, stamps


def _interval(width_dy: float, width_psi: float = 0.05) -> np.ndarray:
    widths = np.array([width_dy, width_psi, 0.04, 0.04])
    return np.stack([THETA - widths / 2, THETA + widths / 2], axis=1)


def _verdict(estimates: np.ndarray, stamps: np.ndarray, interval: np.ndarray) -> Verdict:
    return judge(
        theta=THETA,
        lower=LOWER,
        upper=UPPER,
        overlap=Overlap(coverage=0.6, iou=0.4, n_frames=8, target_coverage=0.5, target_contrast=6.0),
        frames_used=len(estimates),
        frames_estimated=len(estimates),
        loss_start=-5.0,
        loss_final=-9.0,
        start_is_identity=True,
        checks=None,
        range_max_m=6.0,
        trend=frame_trend(estimates, stamps, interval),
    )


def test_a_drifting_pairing_warns_and_names_its_causes() -> None:
    # the clean world's reversed lively clouds (seed 200): d_y drifted 23 cm over 20 frames, 0.5 x the interval
    estimates, stamps = _estimates(20, drift_dy=-0.23, noise_dy=0.03, drift_psi=0.09)
    verdict = _verdict(estimates, stamps, _interval(0.44, 0.17))
    assert verdict.status == "warn", verdict.reasons
    (reason,) = [r for r in verdict.reasons if DRIFT in r]
    for needle in ("d_y by -", "psi by +", "--time-offset", "clock", "order", "mount moved"):
        assert needle in reason, (needle, reason)
    figures = verdict.figures
    assert figures["trend_tested"] is True
    assert figures["trend_frames"] == 20.0
    assert isinstance(figures["trend_rho_d_y"], float)
    assert figures["trend_rho_d_y"] < -0.6
    assert "trend_drift_sigma_psi" in figures
    assert "trend_drift_interval_s_r" in figures


def test_a_drift_large_against_the_interval_fails() -> None:
    estimates, stamps = _estimates(20, drift_dy=-0.23, noise_dy=0.03)
    verdict = _verdict(estimates, stamps, _interval(0.08))
    assert verdict.status == "fail", verdict.reasons
    assert any(DRIFT in r and "d_y" in r for r in verdict.reasons)


@pytest.mark.parametrize("seed", range(5))
def test_estimates_that_only_scatter_do_not_warn(seed: int) -> None:
    estimates, stamps = _estimates(20, drift_dy=0.0, noise_dy=0.03, seed=seed)
    verdict = _verdict(estimates, stamps, _interval(0.1))
    assert not any(DRIFT in r for r in verdict.reasons), verdict.reasons
    assert verdict.figures["trend_tested"] is True


def test_a_significant_but_tiny_trend_does_not_warn() -> None:
    # monotone (rho ~1) and clear of the frames' noise, but 4 cm across the recording against a 20 cm interval
    estimates, stamps = _estimates(20, drift_dy=0.04, noise_dy=0.0005)
    verdict = _verdict(estimates, stamps, _interval(0.2))
    trend = frame_trend(estimates, stamps, _interval(0.2))
    limits = VerdictThresholds()
    assert trend.rho[0] > max(0.9, limits.trend_rho_warn)
    assert trend.drift_sigma[0] > limits.trend_sigma_warn
    assert trend.drift_interval[0] < limits.trend_interval_warn
    assert verdict.status == "pass", verdict.reasons


def test_too_few_frames_skip_the_check_and_say_so() -> None:
    estimates, stamps = _estimates(TREND_MIN_FRAMES - 1, drift_dy=-0.5, noise_dy=0.01)
    verdict = _verdict(estimates, stamps, _interval(0.08))
    assert verdict.figures["trend_tested"] is False
    assert verdict.figures["trend_frames"] == TREND_MIN_FRAMES - 1
    assert verdict.figures["trend_rho_d_y"] is not None
    assert math.isnan(float(verdict.figures["trend_rho_d_y"]))
    assert verdict.to_dict()["figures"]["trend_rho_d_y"] is None
    assert not any(DRIFT in r for r in verdict.reasons)


def test_the_trend_is_against_the_stamps_not_the_order_given() -> None:
    estimates, stamps = _estimates(20, drift_dy=-0.23, noise_dy=0.01)
    order = np.random.default_rng(3).permutation(20)
    shuffled = frame_trend(estimates[order], stamps[order], _interval(0.2))
    straight = frame_trend(estimates, stamps, _interval(0.2))
    np.testing.assert_allclose(shuffled.rho, straight.rho)
    np.testing.assert_allclose(shuffled.drift, straight.drift)
    # frames bunched in time: the drift is per recording, so the same values at the same stamps give the same drift
    assert straight.span_s == pytest.approx(3.8)
    assert straight.drift[0] == pytest.approx(-0.23, abs=0.02)


def test_bad_inputs_name_the_problem() -> None:
    estimates, stamps = _estimates(10, drift_dy=0.0, noise_dy=0.01)
    with pytest.raises(CalibrationError, match="estimates must be"):
        frame_trend(estimates[:, :3], stamps, _interval(0.1))
    with pytest.raises(CalibrationError, match="integer nanoseconds"):
        frame_trend(estimates, stamps.astype(np.float64), _interval(0.1))
    bad = estimates.copy()
    bad[2, 0] = math.nan
    with pytest.raises(CalibrationError, match="finite"):
        frame_trend(bad, stamps, _interval(0.1))
