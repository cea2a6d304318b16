"""The wall path's options on the points in front of a structure's face: ``CloudSelectionSettings.face_front_keep``
(thinned in the selection, and only there) and ``RefineSettings.structure_face_only`` (left out of the joint
refinement)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fls3d.calib import CloudSelectionSettings, FrameContext, RefineSettings, select_points
from fls3d.calib.errors import CalibrationError
from fls3d.calib.pipeline import _face_only
from fls3d.calib.selection import face_plane_distance


def _wall(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A vertical wall about 4 m ahead at a 15 deg slant (FRD), and a fender-like cylinder 0.2-0.4 m in front."""
    yaw = math.radians(15.0)
    along = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    normal = np.array([-math.cos(yaw), -math.sin(yaw), 0.0])  # towards the sonar
    centre = np.array([4.0, 0.2, 0.0])
    s, h = rng.uniform(-2.5, 2.5, 3000), rng.uniform(-0.7, 0.7, 3000)
    face = (
        centre + s[:, None] * along + h[:, None] * np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.005, (3000, 1)) * normal
    )
    angle = rng.uniform(-math.pi / 2, math.pi / 2, 600)  # the half facing the sonar
    axis = centre + 0.3 * normal + 0.8 * along
    ring = np.cos(angle)[:, None] * normal + np.sin(angle)[:, None] * along
    fender = axis + 0.12 * ring + rng.uniform(-0.5, 0.5, 600)[:, None] * np.array([0.0, 0.0, 1.0])
    return face, fender


def _kept(selected_xy: np.ndarray, points: np.ndarray) -> int:
    keys = {tuple(np.round(p, 6)) for p in selected_xy}
    return sum(tuple(np.round(p, 6)) in keys for p in points[:, :2])


def test_the_face_plane_puts_what_stands_out_towards_the_sonar_in_front() -> None:
    face, fender = _wall(np.random.default_rng(5))
    distance = face_plane_distance(np.vstack([face, fender]))
    assert distance is not None
    assert np.all(np.abs(distance[: face.shape[0]]) < 0.03)
    assert np.all(distance[face.shape[0] :] < -0.15)
    # a blob with no dominant plane has no face
    assert face_plane_distance(np.random.default_rng(6).normal(size=(2000, 3))) is None


def test_the_points_in_front_of_a_wall_are_thinned_to_the_share_asked() -> None:
    face, fender = _wall(np.random.default_rng(7))
    cloud = np.vstack([face, fender])
    plain = select_points(cloud, CloudSelectionSettings(elevation_margin=None), range_max_default=8.0)
    assert plain.floor is None
    assert plain.xy.shape[0] == cloud.shape[0]  # the default keeps every point (main's path)
    half = select_points(
        cloud, CloudSelectionSettings(elevation_margin=None, face_front_keep=0.5), range_max_default=8.0
    )
    assert _kept(half.xy, face) == face.shape[0]
    assert _kept(half.xy, fender) == fender.shape[0] // 2
    none = select_points(
        cloud, CloudSelectionSettings(elevation_margin=None, face_front_keep=0.0), range_max_default=8.0
    )
    assert _kept(none.xy, fender) == 0
    assert none.z is not None
    assert none.z.shape[0] == none.xy.shape[0] == face.shape[0]


def test_a_cloud_with_a_floor_is_not_thinned() -> None:
    _, fender = _wall(np.random.default_rng(8))
    rng = np.random.default_rng(9)
    floor = np.column_stack([rng.uniform(1, 5, 6000), rng.uniform(-2, 2, 6000), rng.normal(1.5, 0.005, 6000)])
    fender_on_floor = fender + np.array([-2.0, 0.0, 0.8])  # a post standing on the floor in front of nothing
    cloud = np.vstack([floor, fender_on_floor])
    settings = CloudSelectionSettings(elevation_margin=None, isolation_neighbours=0)
    plain = select_points(cloud, settings, range_max_default=8.0)
    thinned = select_points(
        cloud,
        CloudSelectionSettings(elevation_margin=None, isolation_neighbours=0, face_front_keep=0.0),
        range_max_default=8.0,
    )
    assert plain.floor is not None
    np.testing.assert_array_equal(plain.xy, thinned.xy)


@pytest.mark.parametrize("keep", [-0.1, 1.5, math.nan])
def test_the_share_must_lie_between_0_and_1(keep: float) -> None:
    with pytest.raises(CalibrationError, match="face_front_keep"):
        CloudSelectionSettings(face_front_keep=keep)


def test_the_band_must_be_positive() -> None:
    with pytest.raises(CalibrationError, match="face_band_m"):
        CloudSelectionSettings(face_band_m=0.0)


def test_the_joint_refinement_s_face_contexts_drop_what_stands_out(toy_contexts: list[FrameContext]) -> None:
    # RefineSettings.structure_face_only: the wall path's joint refinement reads the face and what lies behind it
    face, fender = _wall(np.random.default_rng(10))
    cloud = np.vstack([face, fender])
    context = toy_contexts[0]
    wall = dataclasses.replace(
        context,
        x=np.ascontiguousarray(cloud[:, 0]),
        y=np.ascontiguousarray(cloud[:, 1]),
        selection=dataclasses.replace(context.selection, xy=cloud[:, :2].copy(), z=cloud[:, 2].copy()),
    )
    kept = _face_only(wall, 0.06)
    assert kept.x.shape[0] == face.shape[0]
    assert _kept(np.column_stack([kept.x, kept.y]), fender) == 0
    assert kept.selection.z is not None
    assert kept.selection.z.shape[0] == face.shape[0]
    # without the points' heights there is no face plane to measure from: the context is left as it is
    flat = dataclasses.replace(wall, selection=dataclasses.replace(wall.selection, z=None))
    assert _face_only(flat, 0.06) is flat
    assert RefineSettings().structure_face_only is False  # an option: main's path by default
