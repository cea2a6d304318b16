"""The PointNet network: shapes, T-Nets starting at the identity, the regulariser, per-point equivariance."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from fls3d.segment import SegmentError  # noqa: E402
from fls3d.segment.pointnet import PointNetConfig, PointNetSeg, orthogonality_loss  # noqa: E402

TINY = {"width": 0.125, "global_features": 32}


@pytest.mark.parametrize("tnets", [False, True])
def test_logits_per_point_and_the_feature_transform(tnets: bool) -> None:
    torch.manual_seed(0)
    model = PointNetSeg(PointNetConfig(**TINY, input_transform=tnets, feature_transform=tnets)).eval()
    logits, transform = model(torch.randn(3, 5, 50))  # 3 coordinates and 2 column features
    assert logits.shape == (3, 2, 50)
    if tnets:
        assert transform is not None
        # The T-Nets start as the identity, so the regulariser starts at zero.
        assert float(orthogonality_loss(transform).detach()) == pytest.approx(0.0, abs=1e-10)
    else:
        assert transform is None


def test_the_output_follows_a_permutation_of_the_points() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(PointNetConfig(**TINY, input_transform=True, feature_transform=True)).eval()
    points = torch.randn(1, 5, 40)
    order = torch.randperm(40)
    with torch.inference_mode():
        logits, _ = model(points)
        permuted, _ = model(points[:, :, order])
    torch.testing.assert_close(permuted, logits[:, :, order], rtol=1e-5, atol=1e-5)


def test_orthogonality_loss_of_a_scaled_identity() -> None:
    transform = 2.0 * torch.eye(4).unsqueeze(0)
    # A A^T = 4 I, so || I - A A^T ||^2 = 4 * 3^2.
    assert float(orthogonality_loss(transform)) == pytest.approx(36.0)


def test_bad_architecture_and_input_are_refused() -> None:
    with pytest.raises(SegmentError, match="width"):
        PointNetConfig(width=0)
    with pytest.raises(SegmentError, match="unknown"):
        PointNetConfig.from_dict({"width": 1.0, "depth": 3})
    with pytest.raises(SegmentError, match=r"\(B, 5, N\)"):
        PointNetSeg(PointNetConfig(**TINY))(torch.zeros(2, 4, 10))
    with pytest.raises(SegmentError, match=r"\(B, 3, N\)"):
        PointNetSeg(PointNetConfig(**TINY, point_features="xyz"))(torch.zeros(2, 5, 10))
    with pytest.raises(SegmentError, match="column needs input_frame floor"):
        PointNetConfig(input_frame="sensor")


def test_models_saved_before_the_column_features_load_as_coordinates_only() -> None:
    old = {"width": 1.0, "global_features": 256, "input_transform": False, "feature_transform": False}
    assert PointNetConfig.from_dict({**old, "n_classes": 2}).point_features == "xyz"
    assert PointNetConfig.from_dict({**old, "n_classes": 2, "input_frame": "floor"}).in_channels == 3
    assert PointNetConfig().in_channels == 5
    assert PointNetConfig.from_dict(PointNetConfig().to_dict()) == PointNetConfig()
