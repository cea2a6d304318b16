"""FLS <-> 3D-sonar fusion with the full model: clouds coloured by the FLS echo, FLS pixels given elevation.

Core (numpy in, numpy out; no files): :func:`sample_fls` gives each 3D point the FLS intensity where it projects
(points inside the vertical aperture only), :func:`elevation_map` gives each FLS target pixel the elevation and
3D position of the cloud points that project there, with a confidence. See ``docs/design/fusion.md``.
"""

from fls3d.fusion.colour import APERTURE_FACTOR, FlsSamples, sample_fls, sample_image
from fls3d.fusion.elevation import ElevationMap, ElevationSettings, elevation_map
from fls3d.fusion.errors import FusionError

__all__ = [
    "APERTURE_FACTOR",
    "ElevationMap",
    "ElevationSettings",
    "FlsSamples",
    "FusionError",
    "elevation_map",
    "sample_fls",
    "sample_image",
]
