"""The full model (fls3d.geometry.rigid6) draws points where the physical simulator's FLS draws them."""

from __future__ import annotations

import numpy as np

from fls3d.geometry import MountPose, Rigid6, apply, invert
from fls3d.sim import SimConfig
from fls3d.sim.generate import plan


def test_rigid6_of_the_truth_mount_reproduces_the_physical_display() -> None:
    config = SimConfig(frames=2, geometry_mode="physical")
    layout = plan(config)
    model = Rigid6(
        pose=MountPose.from_sonar3d_to_fls(layout.sonar3d_to_fls),
        s_r=config.theta.s_r,
        s_alpha=config.theta.s_alpha,
    )
    vehicle = layout.cloud_poses[0]
    rng = np.random.default_rng(1)
    in_sonar3d = np.column_stack([rng.uniform(1.0, 5.0, 200), rng.uniform(-2, 2, 200), rng.uniform(0.3, 1.2, 200)])
    world = apply(layout.sonar3d_pose(vehicle), in_sonar3d)
    expected = layout.display_pixels(world, vehicle)
    projection = model.project(in_sonar3d, config.fan)
    np.testing.assert_allclose(projection.uv, expected, atol=1e-6)
    # and the truth's pose is the simulator's own transform
    np.testing.assert_allclose(invert(model.pose.matrix()), layout.sonar3d_to_fls, atol=1e-12)
