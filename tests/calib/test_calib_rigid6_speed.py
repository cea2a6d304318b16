"""The full-model stage's fast paths give the reference's values: the boxed loss, the joint projection, reuse."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, LossWeights
from fls3d.calib.boxed_mi import boxed_pixel_loss
from fls3d.calib.rigid6 import _STEPS, Rigid6Frame, _FramesLoss, _imaged, _information, rigid6_frames, rigid6_loss
from fls3d.geometry import MountPose, Rigid6, project_rigid6
from fls3d.sim import SimConfig, simulate
from fls3d.sim.mounts import true_model

MOUNT = MountPose(x=0.05, y=-0.25, z=0.15, roll=math.radians(2.0), pitch=math.radians(8.0), yaw=math.radians(3.0))
MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


@pytest.fixture(scope="module")
def scene() -> tuple[list[Rigid6Frame], Rigid6]:
    config = SimConfig(frames=3, seed=3, geometry_mode="physical")
    config = dataclasses.replace(config, rig=dataclasses.replace(config.rig, mount=MOUNT))
    data = simulate(config)
    assert data.truth is not None
    frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=3)
    return frames, true_model(data.truth)


def _models(truth: Rigid6, count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    spread = np.array([0.03, 0.05, 0.08, 0.03, 0.06, 0.03, 0.03, 0.03])
    # near the truth, then far enough that whole frames leave the crop (the boxed form's empty and edge cases)
    models = [truth.as_array() + rng.normal(0.0, 1.0, 8) * spread for _ in range(count)]
    models.append(truth.as_array() + np.array([0.0, 3.0, 0, 0, 0, 0, 0, 0]))
    models.append(truth.as_array() * np.array([1, 1, 1, 1, 1, 1, 1.6, 1]))
    return models


@pytest.mark.parametrize("aperture", [1.5 * math.radians(20.0) / 2, math.inf])
def test_the_frames_loss_equals_the_reference_loss_to_the_bit(
    scene: tuple[list[Rigid6Frame], Rigid6], aperture: float
) -> None:
    frames, truth = scene
    frames_loss = _FramesLoss(frames, MI, aperture)
    for params in _models(truth, 40, seed=1):
        fast = frames_loss.per_frame(params)
        reference = [rigid6_loss(frame, params, MI, aperture=aperture) for frame in frames]
        assert fast == reference


def test_the_boxed_loss_applies_to_mi_alone_and_weighted_frames_take_the_generic_path(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    frames, truth = scene
    assert boxed_pixel_loss(frames[0].context, MI) is not None
    two = LossWeights(("mi", "chamfer"), np.ones(2), np.ones(2), np.full(2, np.nan), n_samples=0)
    assert boxed_pixel_loss(frames[0].context, two) is None
    # beam-weighted rasters (per-point weights) are not the boxed form's: the generic path, the same values
    weighted = [dataclasses.replace(frame, weights=np.linspace(0.2, 1.0, frame.points.shape[0])) for frame in frames]
    frames_loss = _FramesLoss(weighted, MI, math.inf)
    for params in _models(truth, 5, seed=2):
        assert frames_loss.per_frame(params) == [rigid6_loss(f, params, MI, aperture=math.inf) for f in weighted]
    for params in _models(truth, 5, seed=3):
        fast = _FramesLoss(frames, two, math.inf).per_frame(params)
        assert fast == [rigid6_loss(f, params, two, aperture=math.inf) for f in frames]


def test_the_joint_information_equals_the_frame_by_frame_jacobian(scene: tuple[list[Rigid6Frame], Rigid6]) -> None:
    frames, truth = scene
    params = truth.as_array()
    aperture = 1.5 * math.radians(20.0) / 2
    blocks = []
    for frame in frames:  # the Jacobian as the stage computed it before session 9: one frame at a time
        inside = _imaged(frame, params, aperture)[2]
        columns = []
        for i, step in enumerate(_STEPS):
            plus, minus = params.copy(), params.copy()
            plus[i] += step
            minus[i] -= step
            u1, v1, *_ = project_rigid6(frame.points[inside], plus, frame.context.fan)
            u0, v0, *_ = project_rigid6(frame.points[inside], minus, frame.context.fan)
            columns.append(np.concatenate([u1 - u0, v1 - v0]) / (2 * step))
        blocks.append(np.column_stack(columns))
    jacobian = np.vstack(blocks)
    information, n_points = _information(frames, params, aperture)
    assert n_points == jacobian.shape[0] // 2 > 100
    assert np.array_equal(information, jacobian.T @ jacobian / n_points)
