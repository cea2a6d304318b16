"""A fan narrower than the 3D sonar's view warns (docs/design/calib.md, "Setups nobody tuned on, session 10"): on
a 70 deg fan over the blocks scene the calibration passed 11-17 cm and 3.5-5.4 deg off with every other check
content (before the narrow-fan start rule), and the share of the cloud beyond the fan's aperture, in the 3D
sonar's own azimuth, is what tells such a setup."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fls3d.calib.checks import Overlap, beyond_aperture_share
from fls3d.calib.verdict import VerdictThresholds, judge
from fls3d.geometry import Calibration
from fls3d.sim import SimConfig, simulate, with_setup

LOWER = np.array([-1.5, -math.radians(45.0), 0.7, 0.7])
UPPER = np.array([1.5, math.radians(45.0), 1.4, 1.4])


def _verdict(beyond: float) -> tuple[str, tuple[str, ...], dict[str, float | bool | None]]:
    verdict = judge(
        theta=np.array([-0.26, 0.0, 1.03, 1.03]),
        lower=LOWER,
        upper=UPPER,
        overlap=Overlap(coverage=0.34, iou=0.2, n_frames=8, target_coverage=0.19, target_contrast=9.5),
        frames_used=10,
        frames_estimated=10,
        loss_start=-7.0,
        loss_final=-14.0,
        start_is_identity=True,
        checks=None,
        range_max_m=6.0,
        hfov=math.radians(70.0),
        beyond_aperture=beyond,
    )
    return verdict.status, verdict.reasons, verdict.figures


def test_a_cloud_beside_the_fan_warns() -> None:
    status, reasons, figures = _verdict(0.19)
    assert status == "warn"
    assert "19 % of the 3D sonar's points lie beyond the FLS's 70 deg aperture" in reasons[0]
    assert figures["beyond_aperture"] == pytest.approx(0.19)


@pytest.mark.parametrize("beyond", [0.0, math.nan, 0.1])
def test_a_cloud_inside_the_fan_changes_nothing(beyond: float) -> None:
    status, reasons, figures = _verdict(beyond)
    assert status == "pass", reasons
    assert ("beyond_aperture" in figures) == math.isfinite(beyond)


@pytest.fixture(scope="module")
def blocks() -> SimConfig:
    return SimConfig(frames=2, seed=3, world="clean")


def test_the_default_fan_holds_the_whole_cloud_and_a_70_degree_fan_does_not(blocks: SimConfig) -> None:
    # the share reads the two sensors' views, not a theta: a mount yawed 30 deg on the default fan (whose
    # +-65 deg holds the 3D-15's +-45 deg) is as content as a straight one; only a narrower fan trips it
    wide = simulate(blocks)
    assert beyond_aperture_share(wide.frames(), wide.fan) == 0.0
    yawed = simulate(
        dataclasses.replace(blocks, theta=Calibration(dy=0.5, psi=math.radians(30.0), s_r=1.0, s_alpha=1.0))
    )
    assert beyond_aperture_share(yawed.frames(), yawed.fan) == 0.0
    narrow_config, _ = with_setup(blocks, hfov_deg=70.0)
    narrow = simulate(narrow_config)
    share = beyond_aperture_share(narrow.frames(), narrow.fan)
    assert VerdictThresholds().beyond_aperture_warn < share < 0.4  # about a fifth of the 3D-15's points
