"""Errors of the commands: `UsageError` (one line on stderr, exit code 2) and `one_line()`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING


class UsageError(Exception):
    """A bad option or config value: one line on stderr, exit code 2."""


def one_line(e: BaseException) -> str:
    """The message of ``e`` on one line (a pydantic ValidationError: its first three errors, located)."""
    try:
        from pydantic import ValidationError
    except Exception:  # noqa: BLE001
        ValidationError = ()  # type: ignore[assignment,misc]  # no pydantic: nothing to match
    if ValidationError and isinstance(e, ValidationError):  # type: ignore[truthy-function]  # () without pydantic
        errs = e.errors()
        parts = []
        for er in errs[:3]:
            loc = ".".join(str(x) for x in er.get("loc", ()))
            parts.append(f"{loc}: {er.get('msg')} (got {er.get('input')!r})")
        more = f" (+{len(errs) - 3} more)" if len(errs) > 3 else ""
        return "; ".join(parts) + more
    msg = " ".join(str(e).split())
    return msg or type(e).__name__
