"""Rigid transforms and the FRD <-> FLU change."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fls3d.geometry import (
    FRD_TO_FLU,
    GeometryError,
    apply,
    frd_to_flu,
    invert,
    make_pose,
    rotation_rpy,
    rpy_from_rotation,
)

angles = st.floats(-1.5, 1.5)


def test_rpy_conventions_in_frd() -> None:
    forward = np.array([1.0, 0.0, 0.0])
    assert (rotation_rpy(0, 0, 0.5) @ forward)[1] > 0  # yaw turns forward to starboard
    assert (rotation_rpy(0, 0.5, 0) @ forward)[2] < 0  # pitch raises the nose (z is down)
    assert (rotation_rpy(0.5, 0, 0) @ np.array([0.0, 1.0, 0.0]))[2] > 0  # roll dips starboard


@given(roll=angles, pitch=angles, yaw=angles)
def test_rpy_round_trip(roll: float, pitch: float, yaw: float) -> None:
    assert rpy_from_rotation(rotation_rpy(roll, pitch, yaw)) == pytest.approx((roll, pitch, yaw), abs=1e-9)


@given(roll=angles, pitch=angles, yaw=angles, t=st.tuples(*[st.floats(-5, 5)] * 3))
def test_invert_undoes_apply(roll: float, pitch: float, yaw: float, t: tuple[float, float, float]) -> None:
    pose = make_pose(t, roll=roll, pitch=pitch, yaw=yaw)
    points = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(apply(invert(pose), apply(pose, points)), points, atol=1e-9)


def test_frd_to_flu_keeps_the_physical_transform() -> None:
    pose = make_pose((0.1, -0.26, 0.05), roll=0.01, pitch=0.2, yaw=-0.1)
    point_frd = np.array([[1.0, 2.0, 3.0]])
    moved_frd = apply(pose, point_frd)
    moved_flu = apply(frd_to_flu(pose), point_frd @ FRD_TO_FLU.T)
    np.testing.assert_allclose(moved_flu, moved_frd @ FRD_TO_FLU.T)


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(GeometryError, match="4 x 4"):
        invert(np.eye(3))
    with pytest.raises(GeometryError, match="translation must hold 3 values"):
        make_pose((1.0, 2.0))
