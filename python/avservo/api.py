"""simulate(), simulate_many() and the Result they return."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple, Optional, Sequence

import numpy as np

from . import _core
from .config import Config, ConfigError

SIGNAL_LAYOUT: tuple[tuple[str, int], ...] = tuple(_core.signal_layout())
STATE_LAYOUT: tuple[tuple[str, int, int], ...] = tuple(_core.state_layout())
SIGNAL_NAMES: tuple[str, ...] = tuple(n for n, _ in SIGNAL_LAYOUT)


class Event(NamedTuple):
    """A supervisor event: time [s], kind (e.g. 'frame_missing', 'safe_stop') and a value
    (frames or ticks missed, |sin q2|; NaN where none)."""

    t: float
    kind: str
    value: float


@dataclass(frozen=True, eq=False)
class Result:
    """A closed-loop run: every signal by name as numpy arrays, plus the config that produced it.

    Signals (rows = output times ``t``): q, qdot [rad, rad/s], y [m], y_c, y_cd, e_c, r [px],
    tau [N m], v [m/s^2], sigma [rad/s], theta_1 (3), theta_2 (2), a_hat (5), V_r (eq. (11)),
    x_r [m/s], omega_f [px/s], y_c_meas [px] (the frame the controller used; = y_c in continuous mode).

    Sampled mode (docs/architecture.md) also fills ``frames`` (every camera exposure: t_exposure,
    t_delivery [s], dropped, noise, outlier, y_c_true, y_c_meas [px]), ``events`` (supervisor
    events as (t [s], kind, value)) and ``ticks`` (controller steps).
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    states: dict[str, np.ndarray]
    config: Config
    stats: dict
    K_p: np.ndarray
    y_c0: np.ndarray
    sgn_d: np.ndarray
    a: np.ndarray
    x0: np.ndarray
    completed: bool = True
    error: Optional[str] = None
    frames: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    ticks: int = 0
    _extra: dict = field(default_factory=dict, repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"unknown signal {name!r}; signals: t, {', '.join(self.signals)}") from None

    def __getattr__(self, name: str) -> np.ndarray:
        sig = object.__getattribute__(self, "signals")
        if name in sig:
            return sig[name]
        raise AttributeError(name)

    def __dir__(self):
        return list(super().__dir__()) + list(self.signals)

    @property
    def names(self) -> tuple[str, ...]:
        return ("t",) + tuple(self.signals)


class DivergenceError(RuntimeError):
    """The run stopped early (non-finite state, step-size collapse, singular Jacobian, step budget).
    ``partial`` holds the Result up to the last output time reached."""

    def __init__(self, reason: str, t: float, partial: Result):
        super().__init__(f"simulation stopped at t = {t:.6g} s: {reason} ({len(partial.t)} output samples kept in .partial)")
        self.reason = reason
        self.t = t
        self.partial = partial


def _unpack(d: dict, cfg: Config, wall: float) -> Result:
    sig = d["signals"]
    signals: dict[str, np.ndarray] = {}
    k = 0
    for name, w in SIGNAL_LAYOUT:
        col = sig[:, k : k + w]
        signals[name] = col[:, 0] if name == "V_r" else col
        k += w
    states = {name: d["states"][:, o : o + w] for name, o, w in STATE_LAYOUT}
    stats = dict(d["stats"], method=cfg.solver.method)  # wall_time_s: the core's, per run
    err = d.get("error")
    return Result(
        t=d["t"], signals=signals, states=states, config=cfg, stats=stats, K_p=d["K_p"], y_c0=d["y_c0"],
        sgn_d=d["sgn_d"], a=d["a"], x0=d["x0"], completed=err is None,
        error=None if err is None else f"t = {err['t']:.6g} s: {err['reason']}",
        frames=d.get("frames", {}), events=[Event(*e) for e in d.get("events", [])], ticks=d.get("ticks", 0),
    )


def _outcome(d: dict, cfg: Config, wall: float) -> Result:
    res = _unpack(d, cfg, wall)
    if d.get("error") is not None:
        raise DivergenceError(d["error"]["reason"], d["error"]["t"], res)
    return res


def _as_config(cfg: Config | dict) -> Config:
    if isinstance(cfg, Config):
        return cfg
    if isinstance(cfg, dict):
        from .config import _validated

        return _validated(cfg)
    raise ConfigError(f"config must be an avservo.Config or a dict, got {type(cfg).__name__}")


def simulate(config: Config | dict, progress: Optional[Callable[[float], object]] = None, plant: Any = None) -> Result:
    """Integrate the closed loop of ``config``.

    progress(fraction) is called as the run advances. Raises ConfigError (a ValueError) for a
    bad config and DivergenceError (a RuntimeError, with ``.partial``) if the run stops early.

    ``plant``: run the sampled loop (docs/architecture.md) on your own plant instead of the
    analytic arm. It needs ``state() -> [q1, q2, qdot1, qdot2]`` and
    ``advance(t1, tau, t_out) -> array (len(t_out) + 1, 4)``: integrate to t1 with tau held and
    return the states at the times t_out (all inside the segment) and at t1. An optional
    ``image(t, q) -> [u, v] or None`` replaces the analytic camera (None: the feature was lost).
    The core calls it once per event (controller tick, camera exposure or delivery).
    """
    cfg = _as_config(config)
    t0 = time.perf_counter()
    if plant is not None:
        for m in ("state", "advance"):
            if not callable(getattr(plant, m, None)):
                raise ConfigError(f"plant: {type(plant).__name__} has no method {m}(); see avservo.simulate's docstring")
        d = _core.simulate_plant(cfg.to_json(), plant, progress)
        return _outcome(d, cfg, time.perf_counter() - t0)
    d = _core.simulate(cfg.to_json(), progress)
    return _outcome(d, cfg, time.perf_counter() - t0)


def simulate_many(configs: Sequence[Config | dict], workers: Optional[int] = None) -> list:
    """Run many configs in parallel in the core (GIL released). Returns one entry per config, in
    input order: a Result, or the exception (ConfigError / DivergenceError) of that run."""
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or not 1 <= workers <= 256):
        raise ConfigError(f"workers = {workers!r}: must be an integer >= 1 and <= 256, or None")
    cfgs: list = []
    for c in configs:
        try:
            cfgs.append(_as_config(c))
        except ConfigError as e:
            cfgs.append(e)
    good = [c for c in cfgs if isinstance(c, Config)]
    t0 = time.perf_counter()
    raw = iter(_core.simulate_many([c.to_json() for c in good], workers))
    wall = time.perf_counter() - t0
    out: list = []
    for c in cfgs:
        if isinstance(c, ConfigError):
            out.append(c)
            continue
        d = next(raw)
        if "config_error" in d:
            out.append(ConfigError(d["config_error"]))
            continue
        if "internal_error" in d:
            out.append(RuntimeError(f"internal error in avservo core: {d['internal_error']}"))
            continue
        try:
            out.append(_outcome(d, c, wall / max(len(good), 1)))
        except DivergenceError as e:
            out.append(e)
    return out




def arm_open_loop(config: Config | dict, t_knots, tau, t_out) -> np.ndarray:
    """The core's plant driven open loop, for cross-checks against other engines: the arm (3) of
    ``config`` from its initial q, qdot, integrated as in the sampled loop (Dopri5 at the config's
    solver tolerances) with ``tau[k]`` (n - 1, 2) held on [t_knots[k], t_knots[k + 1]).
    Returns [q1, q2, qdot1, qdot2] at ``t_out`` (m, 4), nondecreasing within the knots."""
    cfg = _as_config(config)
    f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (t_knots, tau, t_out)]
    return _core.arm_open_loop(cfg.to_json(), *f64)
