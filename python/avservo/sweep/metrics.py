"""The metrics a sweep stores per run ([`METRICS`][avservo.sweep.metrics.METRICS]), all over |e_c| as [`avservo.metrics`][avservo.metrics].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from avservo.metrics import rms

if TYPE_CHECKING:
    from avservo.api import Result


@dataclass(frozen=True)
class Metric:
    """A metric of a sweep: name, unit, description, the function of a run, and how it is computed and drawn."""

    name: str
    unit: str
    doc: str
    fn: Callable[["Run"], float]
    partial: bool = False   # also computed on the partial result of a run that stopped early
    log: bool = False       # figures: log scale when the values span decades


class Run:
    """What a metric sees of one run (arrays computed once, lazily)."""

    def __init__(self, res: Result, window: float):
        self.res = res
        self.t = np.asarray(res.t, dtype=float)
        self.window = window
        self._e: Optional[NDArray[np.float64]] = None

    @property
    def e(self) -> NDArray[np.float64]:
        """|e_c| per sample (Euclidean norm; column sums, not a reduction over a 2-wide axis)."""
        if self._e is None:
            ec = np.asarray(self.res.signals["e_c"], dtype=float)
            e: NDArray[np.float64] = np.sqrt(ec[:, 0] * ec[:, 0] + ec[:, 1] * ec[:, 1])
            self._e = e
        return self._e

    @property
    def last(self) -> NDArray[np.bool_]:
        """True at the samples of the metrics window (the last ``window`` seconds)."""
        m: NDArray[np.bool_] = self.t >= self.t[-1] - self.window
        return m

    def tau(self, j: int) -> NDArray[np.float64]:
        """Torque of joint ``j`` (0 or 1) [N m]."""
        return np.asarray(self.res.signals["tau"][:, j], dtype=float)


def _nanmax(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def _rms(x: np.ndarray) -> float:
    """rms over the finite samples (nan if none)."""
    return rms(x[np.isfinite(x)])


def _settle(r: Run, thr: float) -> float:
    """Earliest sample time after which |e_c| stays below thr to the end (NaN: never)."""
    above = np.nonzero(~(r.e < thr))[0]
    if above.size == 0:
        return float(r.t[0])
    i = int(above[-1]) + 1
    return float(r.t[i]) if i < r.t.size else math.nan


def _rel_err_theta_2(r: Run) -> float:
    th2 = np.asarray(r.res.signals["theta_2"][-1], dtype=float)
    star = np.linalg.inv(np.asarray(r.res.K_p, dtype=float))[1]
    return float(np.linalg.norm(th2 - star) / np.linalg.norm(star))


def _tau_norm(r: Run) -> NDArray[np.float64]:
    a, b = r.tau(0), r.tau(1)
    return np.sqrt(a * a + b * b)


def _tau_rate(r: Run) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """|tau(t_i+1) - tau(t_i)| / (t_i+1 - t_i) between successive output rows, and the mask of the rows
    (their later sample) in the last window. With solver.output_dt = the controller period, the rows are
    the ticks and this is |d tau/dt| of the held (zero-order-hold) torque, tick by tick."""
    dt = np.diff(r.t)
    da, db = np.diff(r.tau(0)), np.diff(r.tau(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.sqrt(da * da + db * db) / dt
    return rate, r.last[1:]


def _tau_rate_last(r: Run) -> NDArray[np.float64]:
    rate, last = _tau_rate(r)
    x: NDArray[np.float64] = rate[last]
    return x


def _first_safe_stop(r: Run) -> float:
    ts = [float(e.t) for e in getattr(r.res, "events", ()) if e.kind == "safe_stop"]
    return min(ts) if ts else math.nan


def _n_nonfinite(r: Run) -> float:
    """Output rows with a non-finite q, qdot or e_c, or a non-finite tau after the controller's first
    finite one (before its first frame the controller's signals are NaN by design)."""
    sig = r.res.signals

    def finite(x: ArrayLike) -> NDArray[np.bool_]:  # column by column (a reduction over a 2-wide axis is slow)
        a = np.asarray(x, dtype=float)
        f: NDArray[np.bool_] = np.isfinite(a[:, 0]) & np.isfinite(a[:, 1])
        return f

    bad = ~(np.isfinite(r.e) & finite(sig["q"]) & finite(sig["qdot"]))
    tf = finite(sig["tau"])
    first = int(np.argmax(tf)) if tf.any() else tf.size
    bad[first:] |= ~tf[first:]
    return float(np.count_nonzero(bad))


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("rms_e_c_last", "px", "rms |e_c| over the last window", lambda r: _rms(r.e[r.last]), log=True),
    Metric("max_e_c_last", "px", "max |e_c| over the last window", lambda r: _nanmax(r.e[r.last]), log=True),
    Metric("peak_e_c", "px", "max |e_c| over the run (up to the stop if it stopped)", lambda r: _nanmax(r.e),
           partial=True, log=True),
    Metric("final_e_c", "px", "|e_c| at the last sample", lambda r: float(r.e[-1]), log=True),
    Metric("peak_tau", "N m", "max over both joints of max |tau_i| (up to the stop)",
           lambda r: max(_nanmax(np.abs(r.tau(0))), _nanmax(np.abs(r.tau(1)))), partial=True, log=True),
    Metric("peak_tau_1", "N m", "max |tau_1| (up to the stop)", lambda r: _nanmax(np.abs(r.tau(0))), partial=True),
    Metric("peak_tau_2", "N m", "max |tau_2| (up to the stop)", lambda r: _nanmax(np.abs(r.tau(1))), partial=True),
    Metric("rms_tau_last", "N m", "rms |tau| over the last window", lambda r: _rms(_tau_norm(r)[r.last])),
    Metric("settle_1px", "s", "time after which |e_c| stays below 1 px (null: never)", lambda r: _settle(r, 1.0)),
    Metric("settle_0p1px", "s", "time after which |e_c| stays below 0.1 px (null: never)",
           lambda r: _settle(r, 0.1)),
    Metric("min_abs_sin_q2", "-", "min |sin q2| (distance from the arm's singularity; up to the stop)",
           lambda r: -_nanmax(-np.abs(np.sin(np.asarray(r.res.signals["q"][:, 1], dtype=float)))),
           partial=True),
    Metric("rel_err_theta_2", "-", "|theta_2(T) - theta_2*| / |theta_2*| at the end (theta_2* = row 2 of K_p^-1)",
           _rel_err_theta_2, log=True),
    Metric("t_end", "s", "last output time reached", lambda r: float(r.t[-1]), partial=True),
    Metric("rms_tau", "N m", "rms |tau| over the run (control effort)", lambda r: _rms(_tau_norm(r)), log=True),
    Metric("chatter", "N m/s", "rms |d tau/dt| between output rows over the run (with output_dt = the controller "
           "period: of the held torque, tick by tick)", lambda r: _rms(_tau_rate(r)[0]), log=True),
    Metric("chatter_last", "N m/s", "rms |d tau/dt| between output rows over the last window (see chatter)",
           lambda r: _rms(_tau_rate_last(r)), log=True),
    Metric("safe_stop_t", "s", "time of the supervisor's first safe stop (null: none; sampled mode)",
           _first_safe_stop, partial=True),
    Metric("n_nonfinite", "-", "output rows with a non-finite q, qdot, e_c, or tau after its first finite row",
           _n_nonfinite, partial=True),
)}


DEFAULT_METRICS = ("rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px")


def default_window(duration: float) -> float:
    """Metrics window when the spec sets none: 10 s, at most half the run."""
    return min(10.0, 0.5 * float(duration))


#: the default thresholds of the ``converged`` column (docs/reproduction.md, "Sweeps"): a run converged when it
#: completed (status ok) and every metric named here is at most its threshold. rms |e_c| over the last window
#: <= 2 px (the preset 'default' ends at 0.28 px, 'real_camera' with 0.5 px noise at 0.38 px) and peak |tau|
#: <= 1000 N m (the preset 'default' peaks at 65 N m). A spec sets its own in [sweep] converged = {...}.
CONVERGED_DEFAULTS: dict[str, float] = {"rms_e_c_last": 2.0, "peak_tau": 1000.0}


def converged(status: str, values: Mapping[str, float], thresholds: Mapping[str, float]) -> bool:
    """Whether a run converged: status ok and every thresholded metric finite and at most its threshold
    (``values``: metric name -> value of this run)."""
    if status != "ok":
        return False
    return all(math.isfinite(values[m]) and values[m] <= thr for m, thr in thresholds.items())


def describe_converged(thresholds: Mapping[str, float]) -> str:
    """The definition of ``converged`` in words: status ok, rms_e_c_last <= 2 px, peak_tau <= 1000 N m."""
    return ", ".join(["status ok"] + [f"{m} <= {thr:g} {METRICS[m].unit}" for m, thr in thresholds.items()])
