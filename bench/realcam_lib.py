"""Shared helpers of the real-camera measurements (docs/real-camera.md): one sampled run, its
failure flag and rms |e_c| over the last 5 s."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

import avservo

CELLS = [(30.0, 0), (30.0, 1), (30.0, 2), (60.0, 0), (60.0, 1), (60.0, 2)]


def run(overrides: Mapping[str, Any], rate: float, frames: int, seed: int, duration: float = 20.0,
        preset: str = "default", noise: float = 0.5) -> tuple[bool, float, float]:
    """(failed, rms |e_c| over the last 5 s [px], time of the stop [s]); failed = stopped early or safe stop."""
    base = {"sampling.mode": "sampled", "sampling.seed": seed, "solver.duration": duration,
            "vision.rate": rate, "vision.latency": frames / rate, "vision.noise_std": noise}
    cfg = avservo.preset(preset, {**base, **overrides})
    try:
        r = avservo.simulate(cfg)
        failed = False
    except avservo.DivergenceError as e:
        r = e.partial
        failed = True
    stops = [ev.t for ev in r.events if ev.kind == "safe_stop"]
    t_end = float(r.t[-1]) if len(r.t) else 0.0
    if stops:
        failed = True
        t_end = min(t_end, stops[0])
    if failed or t_end < duration - 1e-9:
        return True, float("nan"), t_end
    m = r.t >= duration - 5.0
    ec = np.linalg.norm(r["e_c"][m], axis=1)
    return False, float(np.sqrt(np.mean(ec ** 2))), t_end


def cell_stats(overrides: Mapping[str, Any], rate: float, frames: int, seeds: int = 10, **kw: Any) -> tuple[int, float]:
    """(fails of `seeds`, median over the completed seeds of the rms [px])."""
    res = [run(overrides, rate, frames, s, **kw) for s in range(seeds)]
    fails = sum(f for f, _, _ in res)
    ok = [x for f, x, _ in res if not f]
    return fails, float(np.median(ok)) if ok else float("nan")
