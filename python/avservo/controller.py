"""avservo.Controller: the controller of a config (``controller.kind``: the paper's by default, or a
baseline of docs/baselines.md) as a robot runs it, driven from Python.

It is the same Rust object that the sampled loop of ``simulate`` steps (docs/architecture.md):
the controller sampled at ``sampling.controller_rate`` with exact zero-order-hold updates, behind
the safety supervisor and the actuator limits of the config. Sensors are yours: pass what your
encoders and camera measured.
"""

from __future__ import annotations

from typing import Any, Optional, cast

import numpy as np
from numpy.typing import NDArray

from avservo._native import core as _core
from .api import STATE_LAYOUT, Event, as_config
from .config import Config

_CTRL_LAYOUT = tuple((n, o - 4, w) for n, o, w in STATE_LAYOUT if n not in ("q", "qdot"))
_CTRL_STATE_SLOTS = range(sum(w for _, _, w in _CTRL_LAYOUT))


class Controller(_core.Controller):
    """``Controller(config)``; then at every tick ``tau = ctrl.step(t, q, qdot, y_c)``.

    - ``t`` [s], strictly increasing; the state advances by the actual time between steps.
    - ``q``, ``qdot`` [rad, rad/s]: numpy float64 arrays of shape (2,) (fastest) or any 2 numbers.
    - ``y_c`` [px]: the frame that arrived since the previous step, or ``None`` (no new frame:
      the last good one is held, at most ``supervisor.hold_frames`` camera periods).
    - ``out``: an optional preallocated float64 array of shape (2,) to write tau into.

    Returns tau [N m], always finite. Before the first frame, and after a safe stop, tau is the
    stop torque -K_s qdot. ``state`` (named controller states), ``events`` (supervisor events),
    ``reset()``, ``period``, ``safe_stopped``, ``started``.

    Reading in a control loop without allocating: ``read_state()`` (the same dict of views each
    call, refreshed in place), ``state_into(out)`` (the 22 states into your array), ``n_events``
    and ``events_since(k)`` (poll the count; fetch only new events).
    """

    config: Config
    _views: Optional[dict[str, NDArray[np.float64]]] = None
    _buf: Optional[NDArray[np.float64]] = None

    def __new__(cls, config: Config | dict[str, Any]) -> Controller:
        cfg = as_config(config)
        # the stub's _core.Controller.__new__ returns the base class, not cls
        obj = cast(Controller, super().__new__(cls, cfg.to_json()))
        obj.config = cfg
        return obj

    @property
    def state(self) -> dict[str, NDArray[np.float64]]:
        """The paper controller's states at the last step by name (a_hat, x_r, zeta_y, zeta_v, omega_f,
        theta_1, theta_2, y_cd, ydot_cd); NaN before the first frame. A baseline has none
        (ConfigError naming ``controller.kind``)."""
        x = self.state_vector()  # a fresh array: the views below are this call's own
        return {n: x[o : o + w] for n, o, w in _CTRL_LAYOUT}

    def read_state(self) -> dict[str, NDArray[np.float64]]:
        """The states of ``state``, refreshed in place: the same dict of read-only views into one
        buffer of this controller at every call (no allocation after the first); the values are
        overwritten at the next call (copy them to keep them)."""
        views, buf = self._views, self._buf
        if views is None or buf is None:
            buf = np.empty(len(_CTRL_STATE_SLOTS))
            self.state_into(buf)  # ConfigError for a baseline before anything is cached
            views = {n: buf[o : o + w] for n, o, w in _CTRL_LAYOUT}
            for v in views.values():
                v.flags.writeable = False
            self._buf, self._views = buf, views
            return views
        self.state_into(buf)
        return views

    @property
    def events(self) -> list[Event]:  # type: ignore[override]
        """Supervisor events so far, as (t [s], kind, value)."""
        return [Event(*e) for e in super().events]

    def events_since(self, k: int) -> list[Event]:  # type: ignore[override]
        """The supervisor events after the first ``k`` (poll ``n_events`` and fetch only new ones)."""
        return [Event(*e) for e in super().events_since(k)]

    def __repr__(self) -> str:
        return (f"avservo.Controller(kind={self.config.controller.kind!r}, rate={1.0 / self.period:g} Hz, started={self.started}, "
                f"safe_stopped={self.safe_stopped}, events={len(super().events)})")

# step() is inherited from the Rust class unchanged: it is the hot path (a Python-level
# override would cost about 100 ns a call).
