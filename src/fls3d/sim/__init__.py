"""The simulator: a seeded, vectorised model of a scene (cinder blocks, mixed debris or a pier wall) seen by an
FLS and a 3D sonar, in a ``realistic`` world tuned to real-sonar statistics (default) or the ``clean`` one.

``simulate(SimConfig(...))`` returns a :class:`~fls3d.io.Dataset` with both streams and the ground truth; the
per-frame renderers :func:`render_fls` and :func:`render_cloud` work on their own with a :class:`Scene` and a
sensor pose.
"""

from fls3d.sim.config import (
    CINDER_BLOCK_SIZE,
    DEFAULT_BLOCKS,
    DEFAULT_PILING_XY,
    EPOCH_NS,
    PAPER_THETA,
    BlockPlacement,
    BoxSpec,
    FlsSettings,
    GeometryMode,
    RigConfig,
    SceneConfig,
    SceneKind,
    SeaCloudSettings,
    SeaFlsSettings,
    SimConfig,
    Sonar3DSettings,
    TimingConfig,
    TrajectoryConfig,
    World,
    random_theta,
)
from fls3d.sim.errors import SimulationError
from fls3d.sim.fls import render_fls, scan_convert
from fls3d.sim.generate import SimulationPlan, plan, render_ping_truth, simulate
from fls3d.sim.raycast import RayHits, cast_rays
from fls3d.sim.rig import FlsDisplay, fls_display, sonar3d_to_fls, vehicle_to_sonar3d
from fls3d.sim.scene import Box, Cylinder, Scene, Sphere, default_scene
from fls3d.sim.sea_fls import SeaPing, render_fls_sea
from fls3d.sim.setups import SceneCoverage, SetupError, scene_coverage, with_setup
from fls3d.sim.sonar3d import pixel_directions, point_pixels, render_cloud
from fls3d.sim.trajectory import Trajectory

__all__ = [
    "CINDER_BLOCK_SIZE",
    "DEFAULT_BLOCKS",
    "DEFAULT_PILING_XY",
    "EPOCH_NS",
    "PAPER_THETA",
    "BlockPlacement",
    "Box",
    "BoxSpec",
    "Cylinder",
    "FlsDisplay",
    "FlsSettings",
    "GeometryMode",
    "RayHits",
    "RigConfig",
    "Scene",
    "SceneConfig",
    "SceneCoverage",
    "SceneKind",
    "SeaCloudSettings",
    "SeaFlsSettings",
    "SeaPing",
    "SetupError",
    "SimConfig",
    "SimulationError",
    "SimulationPlan",
    "Sonar3DSettings",
    "Sphere",
    "TimingConfig",
    "Trajectory",
    "TrajectoryConfig",
    "World",
    "cast_rays",
    "default_scene",
    "fls_display",
    "pixel_directions",
    "plan",
    "point_pixels",
    "random_theta",
    "render_cloud",
    "render_fls",
    "render_fls_sea",
    "render_ping_truth",
    "scan_convert",
    "scene_coverage",
    "simulate",
    "sonar3d_to_fls",
    "vehicle_to_sonar3d",
    "with_setup",
]
