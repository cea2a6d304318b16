"""Other sensor setups than the default fan: a longer range, another aperture, beam count or image size.

The simulator's defaults are one setup (an Oculus M750d at a 6 m display range, 130 deg, 512 beams, 600 px,
looking at a scene 1-5 m ahead). Field users run others: an M750d at 10-40 m, an M1200d's 70 deg mode, a
Gemini or ARIS with 128-512 beams and images of 400-1500 px. :func:`with_setup` turns the few numbers a user
knows about their sonar into a :class:`~fls3d.sim.SimConfig`, validates them with messages in the user's units,
and says which of the scene's objects the fan can see (:class:`SceneCoverage`), so that a setup whose fan
misses the scene fails at once instead of producing a recording with nothing in it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from fls3d.geometry import FanGeometry
from fls3d.geometry.errors import GeometryError
from fls3d.sim.config import SimConfig
from fls3d.sim.errors import SimulationError
from fls3d.sim.scene import Box, Cylinder, Sphere, default_scene

__all__ = ["RANGE_MAX_LIMITS_M", "SceneCoverage", "SetupError", "scene_coverage", "with_setup"]

_SCENE_SCALE_LIMITS = (0.1, 20.0)
"""The --scene-scale factors accepted (the bodies moved out or in, their sizes kept)."""

RANGE_MAX_LIMITS_M = (0.5, 200.0)
"""Display ranges :func:`with_setup` accepts, metres (the FLS on the market reach 0.5-150 m)."""
_HFOV_LIMITS_DEG = (5.0, 180.0)
_BEAM_LIMITS = (8, 2048)
_HEIGHT_LIMITS_PX = (64, 4096)


class SetupError(SimulationError):
    """A sensor setup that is not a sonar, or whose fan cannot see the scene."""


@dataclass(frozen=True)
class SceneCoverage:
    """Which of the scene's labelled objects (blocks, shapes, debris; not clutter) the sonars can see at time 0.

    Positions are horizontal, from the 3D sonar's starting point (the FLS sits a few centimetres beside it), to
    each body's centre: a coarse test of the layout against the fan, not a render.

    Attributes:
        inside: objects inside the FLS fan's displayed range and aperture.
        outside: objects outside it, each as ``(range_m, bearing_rad)``.
        beyond_3d: objects the 3D sonar cannot reach (beyond its range or outside its aperture).
        both: objects inside the FLS fan that the 3D sonar reaches too (what a calibration can use).
        fan: the FLS fan tested.
    """

    inside: int
    outside: tuple[tuple[float, float], ...]
    beyond_3d: int
    both: int
    fan: FanGeometry

    def describe(self) -> str:
        """One line: how many objects the fan sees, and where the others are."""
        total = self.inside + len(self.outside)
        where = ", ".join(f"{r:.1f} m at {math.degrees(a):+.0f} deg" for r, a in self.outside[:4])
        more = f" and {len(self.outside) - 4} more" if len(self.outside) > 4 else ""
        line = (
            f"{self.inside} of the scene's {total} objects lie inside the FLS fan "
            f"({self.fan.range_min:g}-{self.fan.range_max:g} m, +-{math.degrees(self.fan.half_fov):.0f} deg)"
        )
        if self.outside:
            line += f"; outside it: {where}{more}"
        if self.beyond_3d:
            line += f"; {self.beyond_3d} lie beyond the 3D sonar's reach"
        return line


def scene_coverage(config: SimConfig) -> SceneCoverage:
    """Test ``config``'s scene layout against its FLS fan and 3D-sonar field of view (see :class:`SceneCoverage`)."""
    scene = default_scene(
        config.scene, altitude=config.rig.altitude, seed=config.seed, realistic=config.world == "realistic"
    )
    fan, info = config.fan, config.sonar3d
    inside = 0
    outside: list[tuple[float, float]] = []
    beyond_3d = both = 0
    bodies: tuple[Box | Cylinder | Sphere, ...] = (*scene.boxes, *scene.cylinders, *scene.spheres)
    for body in bodies:
        if body.clutter:
            continue
        x, y = body.center[0], body.center[1]
        r, bearing = math.hypot(x, y), math.atan2(y, x)
        in_fan = fan.range_min <= r < fan.range_max and abs(bearing) <= fan.half_fov
        in_3d = info.range_min <= r < info.range_max and abs(bearing) <= info.hfov / 2
        inside += in_fan
        both += in_fan and in_3d
        beyond_3d += not in_3d
        if not in_fan:
            outside.append((r, bearing))
    return SceneCoverage(inside=inside, outside=tuple(outside), beyond_3d=beyond_3d, both=both, fan=fan)


def with_setup(
    config: SimConfig,
    *,
    range_max: float | None = None,
    hfov_deg: float | None = None,
    beams: int | None = None,
    height: int | None = None,
    scene_scale: float | None = None,
) -> tuple[SimConfig, SceneCoverage]:
    """``config`` with another FLS fan and the scene moved out to meet it; every ``None`` keeps ``config``'s value.

    Args:
        config: the simulation to change.
        range_max: FLS display range, metres (0.5-200).
        hfov_deg: FLS horizontal aperture, DEGREES (5-180; the one option in degrees: it comes from the CLI).
        beams: number of FLS beams across the aperture (8-2048).
        height: FLS image height in pixels, the display range's length (64-4096); the width follows.
        scene_scale: moves every body of the scene this many times farther from the start (their sizes stay)
            and raises the vehicle's altitude by the same factor, so every grazing angle stays (0.1-20;
            ``SceneConfig.distance_scale``). ``None`` or 1 keeps the scene.

    Returns:
        The new config (``config`` itself, unchanged, when every option is ``None``) and the scene's coverage.

    Raises:
        SetupError: an option outside its range, a fan that sees none of the scene's objects (the message
            names the objects' ranges and the option that would bring them into view), or objects in the fan
            that the 3D sonar cannot reach.
    """
    _check_range("--range-max", range_max, RANGE_MAX_LIMITS_M, "metres")
    _check_range("--hfov", hfov_deg, _HFOV_LIMITS_DEG, "degrees")
    _check_count("--beams", beams, _BEAM_LIMITS, "beams")
    _check_count("--height", height, _HEIGHT_LIMITS_PX, "pixels")
    _check_range("--scene-scale", scene_scale, _SCENE_SCALE_LIMITS, "(a factor)")
    if any(option is not None for option in (range_max, hfov_deg, beams, height)):
        old = config.fan
        try:
            fan = FanGeometry(
                height=old.height if height is None else height,
                # A given width belongs to the old height and aperture: let the new fan pick its own.
                width=old.width if height is None and hfov_deg is None else None,
                range_max=old.range_max if range_max is None else float(range_max),
                hfov=old.hfov if hfov_deg is None else math.radians(hfov_deg),
                vfov=old.vfov,
                n_beams=old.n_beams if beams is None else beams,
                range_min=old.range_min,
            )
        except GeometryError as error:
            raise SetupError(f"not a valid FLS fan: {error}") from error
        config = dataclasses.replace(config, fan=fan)
    if scene_scale is not None and scene_scale != 1.0:
        config = dataclasses.replace(
            config,
            scene=dataclasses.replace(config.scene, distance_scale=float(scene_scale)),
            rig=dataclasses.replace(config.rig, altitude=config.rig.altitude * scene_scale),
        )
    coverage = scene_coverage(config)
    if coverage.inside == 0:
        nearest = min(r for r, _ in coverage.outside) if coverage.outside else math.nan
        farthest = max(r for r, _ in coverage.outside) if coverage.outside else math.nan
        hint = _coverage_hint(coverage.outside, config.fan) if coverage.outside else "the scene has no objects"
        raise SetupError(
            f"the FLS fan sees none of the scene: {coverage.describe()} (objects {nearest:.1f}-{farthest:.1f} m "
            f"away); {hint}"
        )
    if coverage.both == 0:
        raise SetupError(
            f"the 3D sonar reaches none of the objects in the FLS fan ({coverage.describe()}; the 3D sonar reaches "
            f"{config.sonar3d.range_max:g} m): nothing to calibrate on; use a smaller --scene-scale"
        )
    return config, coverage


def _coverage_hint(outside: tuple[tuple[float, float], ...], fan: FanGeometry) -> str:
    """What would bring objects at ``outside`` (``(range_m, bearing_rad)`` each) into ``fan``: a wider aperture for
    the ones within its range but beside it, else a longer range or (where the limit allows) a nearer scene."""
    in_range = [abs(bearing) for r, bearing in outside if fan.range_min <= r < fan.range_max]
    if in_range:
        return f"they lie beside the fan: use an --hfov above {2 * math.degrees(min(in_range)) + 5:.0f} deg"
    farthest = max(r for r, _ in outside)
    scale = 0.8 * fan.range_max / farthest
    nearer = f"--scene-scale {scale:.2g} or " if scale >= _SCENE_SCALE_LIMITS[0] else ""
    return f"use {nearer}a --range-max above {farthest:.1f} m"


def _check_range(option: str, value: float | None, limits: tuple[float, float], unit: str) -> None:
    if value is None:
        return
    low, high = limits
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SetupError(f"{option} must be a number, got {value!r}")
    if not low <= value <= high:
        raise SetupError(f"{option} must lie in {low:g}-{high:g} {unit}, got {value:g}")


def _check_count(option: str, value: int | None, limits: tuple[int, int], unit: str) -> None:
    if value is None:
        return
    low, high = limits
    if isinstance(value, bool) or not isinstance(value, int):
        raise SetupError(f"{option} must be a whole number of {unit}, got {value!r}")
    if not low <= value <= high:
        raise SetupError(f"{option} must lie in {low}-{high} {unit}, got {value}")
