"""Your own plant for ``avservo.simulate(cfg, plant=...)``: the methods the core's sampled loop calls.

The core drives the plant once per event of the sampled loop (a controller tick, a camera exposure, a
frame's delivery; docs/architecture.md): it reads the state at the start, then asks the plant to
integrate each segment between two events with the torque held (zero-order hold). `Plant` is
what every plant has; `CameraPlant` adds its own camera. Both are ``typing.Protocol`` classes:
a plant does not inherit from them, it only has the methods (``isinstance(p, avservo.Plant)`` checks
that it does, and mypy checks the signatures).
"""
from __future__ import annotations

from typing import Optional, Protocol, Sequence, Union, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .config import ConfigError

#: what ``state()`` returns: [q1, q2, qdot1, qdot2] [rad, rad/s]
State = Union[Sequence[float], NDArray[np.float64]]
#: what ``advance()`` returns: one row [q1, q2, qdot1, qdot2] per time of ``t_out``, then one at ``t1``
States = Union[Sequence[Sequence[float]], NDArray[np.float64]]

#: the methods a plant must have, and the optional one
REQUIRED = ("state", "advance")
OPTIONAL = ("image",)


@runtime_checkable
class Plant(Protocol):
    """A plant the sampled loop drives: the arm (or anything with two joints) integrated by you."""

    def state(self) -> State:
        """The state [q1, q2, qdot1, qdot2] now (rad, rad/s); called once, before the first segment."""
        ...

    def advance(self, t1: float, tau: NDArray[np.float64], t_out: NDArray[np.float64]) -> States:
        """Integrate from the current time to ``t1`` [s] with the torque ``tau`` (2,) [N m] held, and
        return the states at the output times ``t_out`` (m,) (all inside the segment, increasing)
        and at ``t1``: an array of shape (m + 1, 4). A non-finite row ends the run (DivergenceError);
        an exception stops the run and is raised from ``simulate``."""
        ...


@runtime_checkable
class CameraPlant(Plant, Protocol):
    """A [`Plant`][avservo.plant.Plant] with its own camera: ``image`` replaces the analytic camera (1)."""

    def image(self, t: float, q: NDArray[np.float64]) -> Optional[Sequence[float]]:
        """The image point (u, v) in px of the end effector at time ``t`` [s] and joint angles ``q``
        (2,) [rad], as a detector would report it; None when the feature is not seen (the supervisor
        then holds the last good frame). Called at every camera exposure."""
        ...


def check(plant: object) -> None:
    """Raise ConfigError naming the first method ``plant`` lacks (or has but cannot call), before a run."""
    for m in REQUIRED:
        if not callable(getattr(plant, m, None)):
            raise ConfigError(f"plant: {type(plant).__name__} has no method {m}() (an avservo.Plant needs "
                              f"{', '.join(f'{r}()' for r in REQUIRED)}; see docs/api.md, 'Your own plant')")
    for m in OPTIONAL:
        if hasattr(plant, m) and not callable(getattr(plant, m)):
            raise ConfigError(f"plant: {type(plant).__name__}.{m} is not a method (an avservo.CameraPlant's "
                              f"{m}(t, q) returns [u, v] or None)")
