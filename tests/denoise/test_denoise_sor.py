"""Statistical outlier removal against a brute-force version of the PCL / Open3D definition."""

import math

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from fls3d.denoise import DenoiseError, mean_neighbour_distances, sor_keep


def brute_force_sor(points: np.ndarray, k: int, std_ratio: float) -> np.ndarray:
    distances = cdist(points, points)
    np.fill_diagonal(distances, np.inf)
    mean_knn = np.sort(distances, axis=1)[:, :k].mean(axis=1)
    return mean_knn <= mean_knn.mean() + std_ratio * mean_knn.std()


@pytest.mark.parametrize(("k", "std_ratio"), [(5, 1.0), (20, 2.0), (8, 0.5)])
def test_sor_matches_brute_force(k: int, std_ratio: float) -> None:
    rng = np.random.default_rng(k)
    cluster = rng.normal(scale=0.05, size=(400, 3))
    scattered = rng.uniform(-2, 2, size=(40, 3))
    points = np.vstack([cluster, scattered])
    np.testing.assert_array_equal(sor_keep(points, k=k, std_ratio=std_ratio), brute_force_sor(points, k, std_ratio))


def test_sor_removes_isolated_points_and_keeps_a_dense_cluster() -> None:
    rng = np.random.default_rng(1)
    points = np.vstack([rng.normal(scale=0.05, size=(500, 3)), rng.uniform(5, 9, size=(10, 3))])
    keep = sor_keep(points, k=10, std_ratio=1.0)
    assert keep[:500].mean() > 0.95
    assert not keep[500:].any()


def test_mean_neighbour_distances_excludes_the_point_itself() -> None:
    points = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    np.testing.assert_allclose(mean_neighbour_distances(points, 1), [1.0, 1.0, 2.0])


def test_small_clouds_are_kept_and_bad_input_is_refused() -> None:
    assert sor_keep(np.zeros((3, 3)), k=5).all()
    with pytest.raises(DenoiseError, match=r"\(N, 3\)"):
        sor_keep(np.zeros((10, 2)))
    with pytest.raises(DenoiseError, match="finite"):
        sor_keep(np.full((30, 3), np.nan))


# the Water Linked 3D-15's beam spacing (geometric mean of 0.353 and 0.635 deg: 256 x 64 pixels over 90 x 40 deg)
WATERLINKED_3D15_STEP = math.sqrt(math.radians(90.0 / 255) * math.radians(40.0 / 63))


def _angular_patch(range_m: float, step: float, n: int) -> np.ndarray:
    # A patch facing the sensor, sampled on an n x n angular grid of `step` radians (as a beam-grid sonar does).
    angles = (np.arange(n) - (n - 1) / 2) * step
    yaw, pitch = np.meshgrid(angles, angles)
    return range_m * np.column_stack(
        [np.cos(pitch.ravel()) * np.cos(yaw.ravel()), np.sin(yaw.ravel()), np.sin(pitch.ravel())]
    )


def test_range_normalised_sor_removes_a_near_stray_point_that_the_global_threshold_keeps() -> None:
    near = _angular_patch(1.5, WATERLINKED_3D15_STEP, 20)
    far = _angular_patch(5.5, WATERLINKED_3D15_STEP, 20)
    # 5 cm in front of the near patch: 4.4 grid steps at 1.5 m, but no farther than the far patch's own spacing.
    stray = near[len(near) // 2] + np.array([-0.05, 0.0, 0.0])
    points = np.vstack([near, far, stray[None, :]])
    metric = sor_keep(points, k=8, std_ratio=2.0)
    ranged = sor_keep(points, k=8, std_ratio=2.0, scale="range")
    assert metric[-1], "the global threshold (set by the sparse far patch) keeps the near stray point"
    assert not ranged[-1]
    # In grid steps the two patches are the same patch: the same points are kept in both (only corners go).
    np.testing.assert_array_equal(ranged[:400], ranged[400:800])
    assert ranged[:-1].mean() > 0.95
    assert metric[:400].all()
    assert not metric[400:800].all(), "the global threshold judges the far patch alone"


def test_sor_scale_is_checked() -> None:
    from fls3d.denoise import DenoiseSettings

    with pytest.raises(DenoiseError, match="scale"):
        sor_keep(np.zeros((30, 3)), scale="log")
    with pytest.raises(DenoiseError, match="sor_scale"):
        DenoiseSettings(method="sor", sor_scale="log")  # type: ignore[arg-type]
    assert "sor_scale" not in DenoiseSettings(method="sor").to_dict()
    assert DenoiseSettings(method="sor", sor_scale="range").to_dict()["sor_scale"] == "range"
