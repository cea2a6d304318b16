"""fls3d: calibrate a forward-looking sonar against a 3D sonar, then denoise the 3D cloud with the FLS image."""

from importlib.metadata import PackageNotFoundError, version

from fls3d.errors import Fls3dError

try:
    __version__ = version("fls3d")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["Fls3dError", "__version__"]
