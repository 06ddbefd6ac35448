"""Old module paths kept for one release: importing one warns (DeprecationWarning) and gives the new module."""
from __future__ import annotations

import importlib
import sys
import warnings
from typing import Any, Optional


def alias(old: str, *new: str, renamed: Optional[dict[str, str]] = None) -> None:
    """Make the module ``old`` stand for ``new`` (one module: the same module object; several: a module whose
    attributes are looked up in each in turn, ``renamed`` mapping an old name to its new one), with a
    DeprecationWarning."""
    warnings.warn(f"{old} is deprecated and will be removed in the next release; use {' / '.join(new)}",
                  DeprecationWarning, stacklevel=3)
    mods = [importlib.import_module(n) for n in new]
    if len(mods) == 1:
        sys.modules[old] = mods[0]
        return
    shim = sys.modules[old]

    ren = dict(renamed or {})

    def __getattr__(name: str) -> Any:
        name = ren.get(name, name)
        for m in mods:
            if hasattr(m, name):
                return getattr(m, name)
        raise AttributeError(f"module {old!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({n for m in mods for n in dir(m)})

    shim.__getattr__ = __getattr__  # type: ignore[method-assign]
    shim.__dir__ = __dir__  # type: ignore[method-assign]

