"""Number and time formatting shared by every report and console summary.
"""
from __future__ import annotations

import math
import re
from typing import Any, Optional, Sequence


def g(x: Any, d: int = 3) -> str:
    """Compact number: None -> n/a, floats with d significant digits."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        if x == 0:
            return "0"
        if 1e-3 <= abs(x) < 1e6:
            if abs(x) >= 10 ** d or (x == int(x) and abs(x) >= 10 ** (d - 1)):
                return f"{x:.0f}"
            return f"{x:.{d}g}"
        return f"{x:.{d}g}"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(g(v, d) for v in x) + ")"
    return str(x)


def stop_kind(reason: Optional[str]) -> str:
    """A stopped run's reason without its run-specific numbers (for legends and grouped sentences)."""
    if not reason:
        return "unknown reason"
    r = re.sub(r"\|sin q2\| = [-+0-9.eE]+,?\s*", "", str(reason))
    return re.sub(r"\(\s*\)", "", r).strip()


def stopped_by_kind(rows: Sequence[dict[str, Any]], key: str = "gamma") -> str:
    """"γ ∈ {...}: REASON" per reason kind of the rows that did not complete, joined by "; "."""
    kinds: dict[str, list[Any]] = {}
    for r in rows:
        if not r["completed"]:
            kinds.setdefault(stop_kind(r.get("reason")), []).append(r[key])
    return "; ".join(f"γ ∈ {{{', '.join(g(x) for x in xs)}}} stopped early ({k})" for k, xs in kinds.items())


def frac(a: Optional[float], b: Optional[float]) -> Optional[float]:
    """a / b, or None if a is None or b is zero or None."""
    return None if a is None or not b else a / b


def human_s(x: Optional[float]) -> str:
    """Seconds as s / min / h / days."""
    if x is None or not math.isfinite(x):
        return "n/a"
    for unit, k in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if x >= 2 * k:
            return f"{x / k:.3g} {unit}"
    return f"{x:.3g} s"


def tsec(x: Optional[float], t_end: Optional[float] = None) -> str:
    """A time in seconds as text, or "never" (within the run of length ``t_end``) for None."""
    if x is None:
        return "never (within the run)" if t_end is None else f"never within {g(t_end)} s"
    return f"{g(x)} s"


def pct(x: Optional[float]) -> str:
    """A fraction as a percentage (``g(100 x) %``); None or not finite: n/a."""
    return "n/a" if x is None or not math.isfinite(x) else f"{g(100.0 * x)} %"
