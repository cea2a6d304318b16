"""The full-model stage after a 4-parameter calibration: what ``calibrate --model rigid6`` runs.

It chains the pieces of :mod:`fls3d.calib.rigid6`: the frames the stage uses, the start from the 4-parameter
result (matched to a measured mount where one is given), the held values' uncertainty, the recovery of a
failed 4-parameter result from the vertical aperture (:func:`~fls3d.calib.rigid6.aperture_search`,
:func:`~fls3d.calib.rigid6.recover_start`), the refinement, and the full model's own verdict
(:func:`~fls3d.calib.rigid6.rigid6_verdict`). A 4-parameter result that warns or fails is not refined (every
parameter held) unless a recovery passes its check; only a failed one is recovered (docs/design/fullmodel.md,
sessions 6-8).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from fls3d.calib.errors import CalibrationError
from fls3d.calib.pipeline import CalibrationResult
from fls3d.calib.rigid6 import (
    HELD_AT_ZERO_UNCERTAINTY,
    Rigid6Result,
    Rigid6Settings,
    alignment_resolution_px,
    aperture_search,
    matched_start,
    recover_start,
    refine_rigid6,
    rigid6_frames,
    rigid6_start,
    rigid6_verdict,
)
from fls3d.data import Frame
from fls3d.geometry import TAPE_ANGLE_ACCURACY, TAPE_LENGTH_ACCURACY, FanGeometry, MountPose

__all__ = ["TAPE_UNCERTAINTY", "held_uncertainty", "run_rigid6_stage"]

TAPE_UNCERTAINTY = (TAPE_LENGTH_ACCURACY, TAPE_ANGLE_ACCURACY)
"""One-sigma accuracy of a tape-measured mount: its offsets x, z (metres) and its roll, pitch (radians: about
0.5 deg), the default of ``run_rigid6_stage(mount_accuracy=...)``; the other held values keep
:data:`HELD_AT_ZERO_UNCERTAINTY`."""

_LENGTH_INDICES = (0, 2)  # x, z in the full model's order
_ANGLE_INDICES = (3, 4)  # roll, pitch


def held_uncertainty(mount_accuracy: tuple[float, float] | None) -> tuple[float, ...]:
    """The held values' one-sigma uncertainty in the full model's order (x, y, z, roll, pitch, yaw, s_r, s_alpha).

    Args:
        mount_accuracy: a measured mount's one-sigma accuracy, (offset in metres for x and z, angle in radians
            for roll and pitch), or None without a measured mount.

    Returns:
        :data:`~fls3d.calib.rigid6.HELD_AT_ZERO_UNCERTAINTY` (the issue's mount spread) with x, z, roll and pitch
        replaced by the mount's accuracy where one is given.

    Raises:
        CalibrationError: an accuracy that is not two positive finite numbers.
    """
    uncertainty = list(HELD_AT_ZERO_UNCERTAINTY)
    if mount_accuracy is None:
        return tuple(uncertainty)
    length, angle = (float(value) for value in mount_accuracy)
    if not all(math.isfinite(value) and value > 0 for value in (length, angle)):
        raise CalibrationError(f"mount_accuracy must be two positive finite numbers (m, rad), got {mount_accuracy}")
    for index in _LENGTH_INDICES:
        uncertainty[index] = length
    for index in _ANGLE_INDICES:
        uncertainty[index] = angle
    return tuple(uncertainty)


def run_rigid6_stage(
    frames: Sequence[Frame],
    fan: FanGeometry,
    result: CalibrationResult,
    *,
    mount: MountPose | None = None,
    mount_source: str = "assumed 0",
    mount_accuracy: tuple[float, float] = TAPE_UNCERTAINTY,
    settings: Rigid6Settings | None = None,
) -> Rigid6Result:
    """The full-model stage from a 4-parameter ``result`` (module docstring).

    Args:
        frames: the recording's frames (pings and clouds, 3D-sonar frame FRD, metres), paired with the result's
            time offset, in the selection the 4-parameter run used.
        fan: the FLS fan geometry.
        result: the 4-parameter calibration (its verdict decides what the stage may estimate).
        mount: the measured FLS pose relative to the 3D sonar (FRD, metres and radians), or None.
        mount_source: where ``mount`` came from, for the held values' provenance (``"assumed 0"`` without one).
        mount_accuracy: the measured mount's one-sigma accuracy (offsets x and z in metres, roll and pitch in
            radians), carried by its held values into the estimated ones' intervals; unused without ``mount``.
        settings: the stage's settings (default :class:`~fls3d.calib.rigid6.Rigid6Settings`); its
            ``resolution_px`` is replaced by the 4-parameter run's
            (:func:`~fls3d.calib.rigid6.alignment_resolution_px`).

    Raises:
        CalibrationError: a ``mount_accuracy`` that is not two positive finite numbers (checked with or without
            ``mount``).

    Returns:
        The :class:`~fls3d.calib.rigid6.Rigid6Result`, with its search, recovery and (where the 4-parameter run
        was judged) verdict.
    """
    measured_uncertainty = held_uncertainty(mount_accuracy)  # validated even when no mount will use it
    uncertainty = list(measured_uncertainty if mount is not None else held_uncertainty(None))
    stage = settings or Rigid6Settings()
    chosen, indices = rigid6_frames(frames, fan, result.settings, count=stage.n_frames)
    stage = dataclasses.replace(stage, resolution_px=alignment_resolution_px(result.spread, chosen))
    # Refine only a 4-parameter result that passed its checks: one that warns or fails is kept as it is (every
    # parameter held) rather than dressed in more numbers (docs/design/fullmodel.md, session 6).
    status = result.verdict.status if result.verdict is not None else "pass"
    failed = status != "pass"
    start = rigid6_start(result.calibration, mount)
    if mount is not None:  # theta's projection, not its numbers, with the measured mount
        start = matched_start(chosen, result.calibration, start)
    held_source = (f"4-parameter result did not pass its checks ({status}); " if failed else "") + mount_source
    estimate = not failed
    search = recovery = None
    if status == "fail":  # a warned result is held whole: the recovery once made a 2 px warn 6 px (session 8)
        # A failed 4-parameter result at a large pitch: find where the vertical aperture points (or take the
        # measured mount), then a start from a grid scored on the points that aperture images; refine only if
        # that start passes its own per-frame check (docs/design/fullmodel.md, session 7).
        held = mount
        if held is None:
            search = aperture_search(frames, fan, result.settings, count=stage.n_frames)
            if search.found:
                held = search.pose
                uncertainty[4], uncertainty[2] = search.spread()
        if held is not None:
            recovery = recover_start(chosen, held, result.weights)
            if recovery.status == "pass":  # else keep the 4-parameter start, everything held
                start, estimate = recovery.start, True
            held_source += (
                f"; recovered start ({recovery.status}: wins {recovery.frame_wins} of {recovery.n_frames} frames) "
                + (
                    f"from the aperture search (pitch, z at {search.pitch:+.3f} rad, {search.z:+.2f} m)"
                    if search
                    else ""
                )
            )
    full = refine_rigid6(
        chosen,
        start,
        result.weights,
        held_source=held_source,
        settings=stage,
        frame_indices=indices,
        estimate=estimate,
        held_uncertainty=uncertainty,
    )
    full = dataclasses.replace(full, search=search, recovery=recovery)
    if result.verdict is None:  # --no-checks: nothing to judge the full model by either
        return full
    return dataclasses.replace(full, verdict=rigid6_verdict(status, full))
