"""Optional dependencies: which extra of ``pip install 'avservo[...]'`` brings which module.

The core API (simulate, simulate_many, the configs, Controller, the theory helpers) needs numpy
and pydantic alone. Every other module is imported where it is used, through `need()`, so a
missing one raises `MissingExtraError` naming the extra to install.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Optional

#: top-level module -> the extra that installs it
EXTRA_OF: dict[str, str] = {
    "matplotlib": "plot",
    "rich": "report",
    "pyarrow": "report",
    "jinja2": "report",
    "markdown_it": "report",
    "filelock": "report",
    "dask": "dask",
    "distributed": "dask",
    "mujoco": "mujoco",
    "imageio": "mujoco",
    "imageio_ffmpeg": "mujoco",
    "pandas": "pandas",
    "xarray": "xarray",
    "control": "control",
    "optuna": "design",
}


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


def message(module: str, feature: Optional[str] = None) -> str:
    root = module.split(".")[0]
    extra = EXTRA_OF.get(root)
    how = f"pip install 'avservo[{extra}]'" if extra else f"pip install {root}"
    if feature:
        return f"{feature} needs {root}, which is not installed: {how}"
    return f"{root} is not installed: {how}"


def need(module: str, feature: Optional[str] = None) -> ModuleType:
    """``importlib.import_module(module)``, or MissingExtraError naming the extra to install."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        root = module.split(".")[0]
        if e.name is not None and e.name.split(".")[0] != root:
            raise  # the module is there but one of its own dependencies is missing: show that
        raise MissingExtraError(message(module, feature), name=root) from None


def missing_optional(e: BaseException, feature: Optional[str] = None) -> Optional[str]:
    """The one-line message for an ImportError of an optional dependency, else None."""
    if isinstance(e, MissingExtraError):
        return str(e)
    if isinstance(e, ModuleNotFoundError) and e.name and e.name.split(".")[0] in EXTRA_OF:
        return message(e.name, feature)
    return None
