"""Ray casting: exact floor and box intersections, nearest-hit occlusion, and culling that loses nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.sim import Box, Scene, SimulationError, cast_rays


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_floor_distance_is_height_over_vertical_component() -> None:
    rng = np.random.default_rng(0)
    scene = Scene(floor_z=1.5)
    directions = _unit(rng.normal(size=(500, 3)))
    hits = cast_rays(scene, (0.2, -0.1, 0.3), directions)
    down = directions[:, 2] > 1e-6
    np.testing.assert_allclose(hits.distance[down], (1.5 - 0.3) / directions[down, 2], rtol=1e-12)
    assert np.all(hits.surface[down] == 0)
    assert np.all(np.isinf(hits.distance[~down]))
    assert np.all(hits.surface[~down] == -1)
    np.testing.assert_array_equal(hits.normal[down], np.tile([0.0, 0.0, -1.0], (int(down.sum()), 1)))


def test_box_face_distance_and_normal() -> None:
    box = Box(center=(3.0, 0.0, 0.0), size=(0.4, 0.2, 0.2), yaw=0.0)
    scene = Scene(floor_z=10.0, boxes=(box,))
    hits = cast_rays(scene, (0.0, 0.0, 0.0), np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    assert hits.distance[0] == pytest.approx(2.8)
    np.testing.assert_allclose(hits.normal[0], [-1.0, 0.0, 0.0])
    assert hits.body[0] == 1
    assert hits.surface[1] == -1


def test_yawed_box_hit_points_lie_on_its_surface_and_rays_enter_there() -> None:
    rng = np.random.default_rng(1)
    box = Box(center=(2.0, 0.5, 0.4), size=(0.397, 0.194, 0.194), yaw=math.radians(37.0))
    scene = Scene(floor_z=100.0, boxes=(box,))
    origin = np.zeros(3)
    target = np.asarray(box.center) + rng.uniform(-0.25, 0.25, size=(2000, 3))
    directions = _unit(target - origin)
    hits = cast_rays(scene, origin, directions)
    hit = hits.surface > 0
    assert 200 < hit.sum() < 2000
    points = directions[hit] * hits.distance[hit, None]
    local = np.abs((points - np.asarray(box.center)) @ box.rotation)
    on_face = np.isclose(local, box.half_size, atol=1e-9).any(axis=1)
    assert np.all(on_face & np.all(local <= box.half_size + 1e-9, axis=1))
    before = directions[hit] * (hits.distance[hit, None] - 1e-4)
    after = directions[hit] * (hits.distance[hit, None] + 1e-4)
    assert not box.contains(before).any()
    assert box.contains(after).mean() > 0.99  # a few rays clip an edge
    # Normals face the sensor.
    assert np.all(np.einsum("ij,ij->i", hits.normal[hit], directions[hit]) < 0)
    # Rays reported as misses never pass through the box (sampled every 5 mm).
    misses = directions[~hit]
    samples = misses[:, None, :] * np.arange(1.0, 3.5, 0.005)[None, :, None]
    assert not box.contains(samples.reshape(-1, 3)).any()


def test_nearest_box_occludes_the_one_behind() -> None:
    front = Box(center=(2.0, 0.0, 0.0), size=(0.2, 0.4, 0.4))
    back = Box(center=(3.0, 0.0, 0.0), size=(0.2, 1.0, 1.0))
    directions = _unit(np.array([[1.0, 0.0, 0.0], [1.0, 0.08, 0.0], [1.0, 0.0, 0.06]]))
    both = cast_rays(Scene(floor_z=10.0, boxes=(back, front)), np.zeros(3), directions)
    assert np.all(both.body == 2)  # the front box is box index 1 -> body 2
    alone = cast_rays(Scene(floor_z=10.0, boxes=(back,)), np.zeros(3), directions)
    assert np.all(alone.body == 1)
    assert np.all(alone.distance > both.distance)


def test_many_boxes_equal_the_nearest_of_single_box_casts() -> None:
    """Culling plus nearest-hit selection must agree with casting against each box alone."""
    rng = np.random.default_rng(2)
    boxes = tuple(
        Box(
            center=(float(rng.uniform(1, 4)), float(rng.uniform(-1.5, 1.5)), 0.6 - 0.1),
            size=(0.4, 0.2, 0.2),
            yaw=float(rng.uniform(0, np.pi)),
        )
        for _ in range(8)
    )
    floor_z = 0.6
    directions = _unit(np.column_stack([np.ones(4000), rng.uniform(-0.7, 0.7, 4000), rng.uniform(-0.1, 0.5, 4000)]))
    together = cast_rays(Scene(floor_z=floor_z, boxes=boxes), np.zeros(3), directions)
    singles = np.stack([cast_rays(Scene(floor_z=floor_z, boxes=(b,)), np.zeros(3), directions).distance for b in boxes])
    np.testing.assert_allclose(together.distance, singles.min(axis=0), rtol=1e-12)
    assert (together.body > 0).sum() > 100


@pytest.mark.parametrize(
    ("origin", "directions"),
    [((0.0, 0.0), np.zeros((3, 3))), ((0.0, 0.0, np.nan), np.zeros((3, 3))), ((0.0, 0.0, 0.0), np.zeros((3, 2)))],
)
def test_bad_rays_are_rejected(origin: tuple[float, ...], directions: np.ndarray) -> None:
    with pytest.raises(SimulationError):
        cast_rays(Scene(floor_z=1.0), origin, directions)


def test_spheres_and_cylinders_are_hit_at_their_analytic_distance() -> None:
    from fls3d.sim import Cylinder, Sphere

    scene = Scene(
        floor_z=5.0,
        cylinders=(Cylinder((3.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.2, 2.0),),
        spheres=(Sphere((0.0, 2.0, 0.0), 0.5),),
    )
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    hits = cast_rays(scene, [0.0, 0.0, 0.0], directions)
    assert hits.distance[0] == pytest.approx(2.8)  # the pipe's side
    assert hits.distance[1] == pytest.approx(1.5)  # the sphere's near side
    assert np.isinf(hits.distance[2])
    assert hits.body.tolist() == [1, 2, -1]
    assert np.allclose(hits.normal[0], [-1.0, 0.0, 0.0])
    assert np.allclose(hits.normal[1], [0.0, -1.0, 0.0])
    # Along its axis the ray meets the cap.
    cap = cast_rays(scene, [3.0, -3.0, 0.0], np.array([[0.0, 1.0, 0.0]]))
    assert cap.distance[0] == pytest.approx(2.0)
    assert np.allclose(cap.normal[0], [0.0, -1.0, 0.0])
