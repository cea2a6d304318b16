"""The picture of one fused frame, as PNG bytes: the FLS image with its elevation map, and the cloud coloured by
the FLS echo (top and side views). Nothing here writes files."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.fusion import ElevationMap, FlsSamples
from fls3d.report.plots import ReportError, _figure_png, _pyplot

__all__ = ["fusion_png"]


def fusion_png(
    image: NDArray[np.uint8],
    elevation: ElevationMap,
    points: NDArray[np.floating[Any]],
    samples: FlsSamples,
    *,
    title: str = "",
    dpi: int = 90,
) -> bytes:
    """Three panels: the fan with the elevation of its target pixels (degrees, colour; opacity = confidence),
    the cloud from above and from the side coloured by the FLS intensity at each point (grey: outside the FLS
    aperture).

    Args:
        image: ``(H, W)`` uint8 fan image.
        elevation: its :class:`~fls3d.fusion.ElevationMap`.
        points: ``(N, 3)`` 3D-sonar points (FRD, metres) of the paired cloud.
        samples: :func:`~fls3d.fusion.sample_fls` of those points.
        title: figure title.
        dpi: resolution.
    """
    grey = np.asarray(image)
    xyz = np.asarray(points, dtype=np.float64)
    if grey.ndim != 2 or elevation.elevation.shape != grey.shape:
        raise ReportError(f"fusion picture: image {grey.shape} and elevation map {elevation.elevation.shape} differ")
    if xyz.ndim != 2 or xyz.shape[1] < 3 or samples.inside.shape != (xyz.shape[0],):
        raise ReportError(f"fusion picture: points {xyz.shape} do not match {samples.inside.shape[0]} samples")
    plt = _pyplot()
    figure, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    fan_axis, top_axis, side_axis = axes
    fan_axis.imshow(grey, cmap="gray", vmin=0, vmax=255)
    known = elevation.estimated
    if np.any(known):
        degrees = np.degrees(elevation.elevation.astype(np.float64))
        rgba = plt.get_cmap("viridis")((degrees - np.nanmin(degrees[known])) / max(1e-6, float(np.ptp(degrees[known]))))
        rgba[..., 3] = np.where(known, 0.35 + 0.65 * elevation.confidence, 0.0)
        fan_axis.imshow(rgba)
        mappable = plt.cm.ScalarMappable(
            cmap="viridis", norm=plt.Normalize(float(np.nanmin(degrees[known])), float(np.nanmax(degrees[known])))
        )
        figure.colorbar(mappable, ax=fan_axis, fraction=0.04, label="elevation (deg, down +)")
    fan_axis.set_title(f"FLS + elevation ({int(np.count_nonzero(known))} px)")
    fan_axis.set_axis_off()
    inside = samples.inside
    for axis, (i, j), (xlabel, ylabel) in (
        (top_axis, (1, 0), ("y starboard (m)", "x forward (m)")),
        (side_axis, (0, 2), ("x forward (m)", "z down (m)")),
    ):
        axis.scatter(xyz[~inside, i], xyz[~inside, j], s=1, c="0.8", rasterized=True)
        scatter = axis.scatter(
            xyz[inside, i], xyz[inside, j], s=2, c=samples.intensity[inside], cmap="inferno", vmin=0, vmax=255
        )
        axis.set_xlabel(xlabel)
        axis.set_ylabel(ylabel)
        axis.set_aspect("equal", adjustable="datalim")
    side_axis.invert_yaxis()
    figure.colorbar(scatter, ax=side_axis, fraction=0.04, label="FLS intensity")
    top_axis.set_title(f"cloud by FLS echo ({int(np.count_nonzero(inside))} of {inside.size} in the aperture)")
    side_axis.set_title("side view")
    if title:
        figure.suptitle(title)
    if not math.isfinite(dpi) or dpi <= 0:
        raise ReportError(f"fusion picture dpi must be positive, got {dpi}")
    return _figure_png(figure, dpi)
