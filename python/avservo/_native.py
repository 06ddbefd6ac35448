"""The compiled core, ``avservo._core``, for the package's own modules.

import-linter reads only Python sources, so an import of the extension module is recorded as an
import of the package ``avservo`` (whose ``__init__`` imports every library module). Importing it
here, in one place, keeps that one edge out of the layers contract (pyproject.toml)."""
from avservo import _core as core

__all__ = ["core"]
