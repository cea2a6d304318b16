"""Statistical outlier removal against a brute-force version of the PCL / Open3D definition."""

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
