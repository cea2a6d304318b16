"""``simulate(config) -> Dataset``: both sensor streams over a drifting trajectory, with their ground truth.

Random streams: every draw comes from ``SeedSequence(seed, spawn_key=(stream, index))`` with one stream per
purpose (trajectory, acquisition times, FLS ping ``j``, cloud ``k``), so a frame's content depends on the seed
and its own index only, never on evaluation order, and the same seed gives the same dataset bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fls3d.data import NS_PER_S, Cloud, CornerLabel, Dataset, FlsPing, Truth
from fls3d.geometry import Calibration, FanGeometry, apply, invert
from fls3d.sim._linalg import rows_dot
from fls3d.sim.config import SimConfig
from fls3d.sim.errors import SimulationError
from fls3d.sim.fls import fls_ray_directions, render_fls
from fls3d.sim.raycast import cast_rays
from fls3d.sim.rig import FlsDisplay, fit_calibration, fls_display, sonar3d_to_fls, vehicle_to_sonar3d
from fls3d.sim.scene import Scene, default_scene
from fls3d.sim.sea_fls import SeaPing, render_fls_sea
from fls3d.sim.sonar3d import render_cloud
from fls3d.sim.trajectory import Trajectory

__all__ = [
    "SimulationPlan",
    "corner_labels",
    "fit_physical_calibration",
    "plan",
    "render_frame_cloud",
    "render_ping",
    "render_ping_truth",
    "simulate",
]

_STREAM_TRAJECTORY = 0
_STREAM_TIMES = 1
_STREAM_FLS = 2
_STREAM_CLOUD = 3


def _rng(seed: int, stream: int, index: int = 0) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(stream, index))))


@dataclass(frozen=True, eq=False)
class SimulationPlan:
    """Everything about a simulation except the rendered data: scene, rig, times and poses.

    Attributes:
        config: the settings.
        scene: the world.
        display: how the FLS places echoes on its fan.
        vehicle_to_sonar3d: ``T_vehicle_sonar3d`` (4 x 4).
        sonar3d_to_fls: ``T_fls_sonar3d`` (4 x 4).
        cloud_times_s, fls_times_s: true acquisition times, seconds since ``timing.epoch_ns``.
        cloud_poses, fls_poses: ``(M, 4, 4)`` and ``(K, 4, 4)`` vehicle poses at those times.
    """

    config: SimConfig
    scene: Scene
    display: FlsDisplay
    vehicle_to_sonar3d: NDArray[np.float64]
    sonar3d_to_fls: NDArray[np.float64]
    cloud_times_s: NDArray[np.float64]
    fls_times_s: NDArray[np.float64]
    cloud_poses: NDArray[np.float64]
    fls_poses: NDArray[np.float64]

    def sonar3d_pose(self, vehicle_pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """``T_world_sonar3d`` for a vehicle pose."""
        pose: NDArray[np.float64] = vehicle_pose @ self.vehicle_to_sonar3d
        return pose

    def fls_pose(self, vehicle_pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """``T_world_fls`` for a vehicle pose."""
        pose: NDArray[np.float64] = vehicle_pose @ self.vehicle_to_sonar3d @ invert(self.sonar3d_to_fls)
        return pose

    def cloud_stamps_ns(self) -> NDArray[np.int64]:
        """Stamps of the clouds (3D-sonar clock: true time minus the time offset), int64 nanoseconds."""
        timing = self.config.timing
        shifted = self.cloud_times_s - self.config.time_offset_s
        return timing.epoch_ns + np.round(shifted * NS_PER_S).astype(np.int64)

    def fls_stamps_ns(self) -> NDArray[np.int64]:
        """Stamps of the pings (the FLS clock is the reference), int64 nanoseconds."""
        return self.config.timing.epoch_ns + np.round(self.fls_times_s * NS_PER_S).astype(np.int64)

    def paired_ping(self, cloud_index: int) -> int:
        """The ping acquired nearest in true time to cloud ``cloud_index``."""
        return int(np.argmin(np.abs(self.fls_times_s - self.cloud_times_s[cloud_index])))

    def display_pixels(
        self, world_points: NDArray[np.float64], vehicle_pose: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``(N, 2)`` pixels ``(u, v)`` where the FLS at ``vehicle_pose`` draws world points ``(N, 3)``."""
        in_fls = apply(invert(self.fls_pose(vehicle_pose)), world_points)
        range_m, azimuth = self.display.polar(in_fls)
        u, v = self.config.fan.polar_to_pixel(range_m, azimuth)
        return np.column_stack([u, v])


def plan(config: SimConfig) -> SimulationPlan:
    """Lay out a simulation: build the scene and rig, draw the trajectory and the acquisition times."""
    if not isinstance(config, SimConfig):
        raise SimulationError(f"simulate needs a SimConfig, got {type(config).__name__}")
    timing = config.timing
    realistic = config.world == "realistic"
    scene = default_scene(config.scene, altitude=config.rig.altitude, seed=config.seed, realistic=realistic)
    trajectory = Trajectory.from_config(config.trajectory, _rng(config.seed, _STREAM_TRAJECTORY))
    # One stream per sensor, so that a longer run extends a shorter one with the same seed.
    cloud_times = _acquisition_times(
        config.frames, timing.sonar3d_rate_hz, timing.jitter_s, _rng(config.seed, _STREAM_TIMES, 0)
    )
    fls_times = _acquisition_times(
        config.n_pings, timing.fls_rate_hz, timing.jitter_s, _rng(config.seed, _STREAM_TIMES, 1)
    )
    return SimulationPlan(
        config=config,
        scene=scene,
        display=fls_display(config.theta, config.geometry_mode),
        vehicle_to_sonar3d=vehicle_to_sonar3d(config.rig),
        sonar3d_to_fls=sonar3d_to_fls(
            config.theta, config.rig, config.geometry_mode, lift_m=config.sea_fls.fls_lift_m if realistic else 0.0
        ),
        cloud_times_s=cloud_times,
        fls_times_s=fls_times,
        cloud_poses=trajectory.poses(cloud_times),
        fls_poses=trajectory.poses(fls_times),
    )


def simulate(
    config: SimConfig | None = None,
    *,
    on_frame: Callable[[int], object] | None = None,
    on_ping: Callable[[int, NDArray[np.bool_]], object] | None = None,
) -> Dataset:
    """Simulate both sonars.

    Args:
        config: the settings (default: :class:`~fls3d.sim.SimConfig` defaults, 20 clouds and 40 pings).
        on_frame: called with the number of clouds done (1, 2, ...) after each cloud and the pings of its
            period are rendered (for progress bars); its return value is ignored.
        on_ping: called with ``(ping index, object mask)`` for every ping: the ``(H, W)`` bool truth mask of
            the pixels the objects' echo dominates (see :func:`render_ping_truth`); its return value is ignored.

    Returns:
        A ``kind="memory"`` :class:`~fls3d.io.Dataset` with the FLS pings (FLS clock), the clouds (3D-sonar
        clock, labelled per point), :class:`~fls3d.io.Truth` (theta, time offset, mount, vehicle poses,
        settings) and :class:`~fls3d.io.CornerLabel` for ``config.corner_labels`` frames. ``provenance`` holds
        the generator's name and the settings as a JSON-compatible dict.
    """
    config = config or SimConfig()
    for name, callback in (("on_frame", on_frame), ("on_ping", on_ping)):
        if callback is not None and not callable(callback):
            raise SimulationError(f"{name} must be callable, got {type(callback).__name__}")
    layout = plan(config)
    cloud_stamps = layout.cloud_stamps_ns()
    fls_stamps = layout.fls_stamps_ns()
    pings: list[FlsPing] = []
    clouds: list[Cloud] = []
    for k in range(config.frames):
        # The pings of this cloud's period, so that progress is reported in step with both streams.
        last_ping = config.n_pings if k == config.frames - 1 else round((k + 1) * config.n_pings / config.frames)
        for j in range(len(pings), last_ping):
            if on_ping is None:
                image = render_ping(layout, j)
            else:
                rendered = render_ping_truth(layout, j)
                image = rendered.image
                on_ping(j, rendered.object_mask)
            pings.append(FlsPing(stamp_ns=int(fls_stamps[j]), image=image, source=f"sim:fls:{j}"))
        clouds.append(render_frame_cloud(layout, k, stamp_ns=int(cloud_stamps[k])))
        if on_frame is not None:
            on_frame(k + 1)
    settings = config.to_dict()
    truth = Truth(
        calibration=_true_calibration(layout),
        time_offset_s=config.time_offset_s,
        geometry_mode=config.geometry_mode,
        sonar3d_to_fls=layout.sonar3d_to_fls.copy(),
        cloud_poses=layout.cloud_poses.copy(),
        fls_poses=layout.fls_poses.copy(),
        settings=settings,
    )
    return Dataset(
        fan=config.fan,
        pings=pings,
        clouds=clouds,
        sonar3d=config.sonar3d,
        truth=truth,
        corner_labels=corner_labels(layout),
        kind="memory",
        provenance={"generator": "fls3d.sim.simulate", "settings": config.to_dict()},
    )


def render_ping(layout: SimulationPlan, index: int) -> NDArray[np.uint8]:
    """Render FLS ping ``index`` of a plan (its own random stream)."""
    config = layout.config
    if config.world == "realistic":
        return render_ping_truth(layout, index).image
    return render_fls(
        layout.scene,
        layout.fls_pose(layout.fls_poses[index]),
        fan=config.fan,
        display=layout.display,
        settings=config.fls,
        turbidity=config.turbidity,
        rng=_rng(config.seed, _STREAM_FLS, index),
    )


def render_ping_truth(layout: SimulationPlan, index: int) -> SeaPing:
    """Render FLS ping ``index`` of a plan with its object mask (the same image as :func:`render_ping`).

    The mask is True on the pixels where the objects' mean echo (the labelled bodies: not the floor, clutter,
    the multipath ghost or the water column) exceeds everything else's. The clean world has no such split in its
    renderer; its mask comes from the realistic renderer's physics on the same rays, so it is a close guide there.
    """
    config = layout.config
    if index < 0 or index >= config.n_pings:
        raise SimulationError(f"ping index {index} is outside 0..{config.n_pings - 1}")
    if config.world == "realistic":
        return render_fls_sea(
            layout.scene,
            layout.fls_pose(layout.fls_poses[index]),
            fan=config.fan,
            display=layout.display,
            settings=config.fls,
            sea=config.sea_fls,
            turbidity=config.turbidity,
            rng=_rng(config.seed, _STREAM_FLS, index),
            world_seed=config.seed,
        )
    image = render_ping(layout, index)
    sea = render_fls_sea(
        layout.scene,
        layout.fls_pose(layout.fls_poses[index]),
        fan=config.fan,
        display=layout.display,
        settings=config.fls,
        sea=dataclasses.replace(config.sea_fls, incidence_exponent=config.fls.incidence_exponent, object_gain_db=0.0),
        turbidity=config.turbidity,
        rng=_rng(config.seed, _STREAM_FLS, index),
        world_seed=config.seed,
    )
    return SeaPing(image=image, object_mask=sea.object_mask)


def render_frame_cloud(layout: SimulationPlan, index: int, *, stamp_ns: int = 0) -> Cloud:
    """Render cloud ``index`` of a plan (its own random stream)."""
    config = layout.config
    return render_cloud(
        layout.scene,
        layout.sonar3d_pose(layout.cloud_poses[index]),
        info=config.sonar3d,
        settings=config.cloud,
        turbidity=config.turbidity,
        rng=_rng(config.seed, _STREAM_CLOUD, index),
        stamp_ns=stamp_ns,
    )


def corner_labels(layout: SimulationPlan) -> list[CornerLabel]:
    """Top-face corners of ``config.corner_block`` for ``config.corner_labels`` evenly spread clouds.

    ``points`` are the corners in the 3D-sonar frame at the cloud's true time; ``fls_uv`` are the pixels where
    the ping acquired nearest in true time draws them (so vehicle motion between the two times is included).
    Frames whose corners fall outside the fan are skipped.
    """
    config = layout.config
    if config.corner_labels == 0 or config.corner_block >= len(layout.scene.blocks):
        return []
    block = layout.scene.blocks[config.corner_block]
    corners_world = block.top_corners()
    chosen = np.unique(np.round(np.linspace(0, config.frames - 1, min(config.corner_labels, config.frames))))
    labels = []
    for cloud_index in chosen.astype(int):
        fls_index = layout.paired_ping(cloud_index)
        uv = layout.display_pixels(corners_world, layout.fls_poses[fls_index])
        if not np.all(config.fan.contains_pixel(uv[:, 0], uv[:, 1])):
            continue
        sonar_pose = layout.sonar3d_pose(layout.cloud_poses[cloud_index])
        points = apply(invert(sonar_pose), corners_world)
        labels.append(CornerLabel(cloud_index=int(cloud_index), fls_index=fls_index, fls_uv=uv, points=points))
    return labels


def _acquisition_times(count: int, rate_hz: float, jitter_s: float, rng: np.random.Generator) -> NDArray[np.float64]:
    period = 1.0 / rate_hz
    jitter = np.clip(rng.standard_normal(count) * jitter_s, -period / 4, period / 4)
    times: NDArray[np.float64] = np.arange(count) * period + jitter
    return times


def _true_calibration(layout: SimulationPlan) -> Calibration:
    """theta itself in paper geometry; in physical geometry the least-squares 4-parameter fit over the echoes
    of the first ping (floor and blocks inside the fan, a 64 x 16 grid of beams and elevations)."""
    config = layout.config
    if config.geometry_mode == "paper":
        return config.theta
    return fit_physical_calibration(layout)


def fit_physical_calibration(layout: SimulationPlan) -> Calibration:
    """Best 4-parameter theta for a plan's rig: least squares over the scene points that a coarse 64-beam x
    16-elevation ray grid of the first ping hits inside the fan (see ``docs/design/sim.md``)."""
    config = layout.config
    scene, fan = layout.scene, config.fan
    coarse = FanGeometry(
        height=fan.height, width=fan.width, range_max=fan.range_max, hfov=fan.hfov, vfov=fan.vfov, n_beams=64
    )
    settings = dataclasses.replace(config.fls, elevation_rays=16, elevation_span=1.0)
    directions, _, _ = fls_ray_directions(coarse, layout.display, settings, None)
    vehicle = layout.fls_poses[0]
    fls_pose = layout.fls_pose(vehicle)
    world_dirs = rows_dot(directions.reshape(-1, 3), fls_pose[:3, :3])
    hits = cast_rays(scene, fls_pose[:3, 3], world_dirs)
    hit = hits.hit
    world = fls_pose[:3, 3] + world_dirs[hit] * hits.distance[hit, None]
    uv = layout.display_pixels(world, vehicle)
    inside = fan.contains_pixel(uv[:, 0], uv[:, 1])
    if np.count_nonzero(inside) < 8:
        raise SimulationError("physical calibration fit: fewer than 8 scene points inside the fan")
    sonar_points = apply(invert(layout.sonar3d_pose(vehicle)), world[inside])
    return fit_calibration(sonar_points, uv[inside], fan, initial=config.theta)
