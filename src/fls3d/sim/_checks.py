"""Up-front checks shared by the renderers, so that bad input fails with a message naming the argument."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fls3d.sim.errors import SimulationError
from fls3d.sim.scene import Scene

__all__ = ["as_pose", "check_render_inputs"]


def as_pose(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """``pose`` as a float64 4 x 4 matrix, or :class:`SimulationError`."""
    matrix = np.asarray(pose, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise SimulationError(f"sensor pose must be a finite 4 x 4 matrix, got shape {matrix.shape}")
    return matrix


def check_render_inputs(scene: Scene, turbidity: float, rng: np.random.Generator, *typed: tuple[object, type]) -> None:
    """Check a renderer's scene, turbidity, random stream and settings objects (``(value, expected type)``)."""
    if not isinstance(scene, Scene):
        raise SimulationError(f"scene must be an fls3d.sim.Scene, got {type(scene).__name__}")
    if not isinstance(turbidity, int | float) or not (math.isfinite(turbidity) and turbidity >= 0):
        raise SimulationError(f"turbidity must be a finite number >= 0, got {turbidity!r}")
    if not isinstance(rng, np.random.Generator):
        raise SimulationError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    for value, kind in typed:
        if not isinstance(value, kind):
            raise SimulationError(f"expected a {kind.__name__}, got {type(value).__name__}")
