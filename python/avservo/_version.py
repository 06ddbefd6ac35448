"""The package's version, looked up in one place: the installed distribution's metadata."""
from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("avservo")
except _metadata.PackageNotFoundError:  # pragma: no cover - a source tree without an installed distribution
    __version__ = "0.1.0"

__all__ = ["__version__"]
