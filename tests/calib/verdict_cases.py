"""One call of :func:`fls3d.calib.verdict.judge` on hand-made checks, for the verdict tests: a run that used 18 of
20 frames, lowered its loss from -5 to -9 from the identity start, inside the default search bounds."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.checks import Overlap, SetupChecks
from fls3d.calib.verdict import Verdict, judge

LOWER = np.array([-1.5, -math.radians(45.0), 0.7, 0.7])
UPPER = np.array([1.5, math.radians(45.0), 1.4, 1.4])


def judge_checks(
    checks: SetupChecks, *, theta: NDArray[np.float64], overlap: Overlap, range_max_m: float = 6.0
) -> Verdict:
    """The verdict of a run at ``theta`` with ``overlap`` and the setup ``checks``."""
    return judge(
        theta=theta,
        lower=LOWER,
        upper=UPPER,
        overlap=overlap,
        frames_used=18,
        frames_estimated=20,
        loss_start=-5.0,
        loss_final=-9.0,
        start_is_identity=True,
        checks=checks,
        range_max_m=range_max_m,
    )
