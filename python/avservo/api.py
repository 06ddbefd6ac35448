"""simulate(), simulate_many(), the Result they return, and load_result()."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Literal, Mapping, NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from avservo._native import core as _core
from .config import Config, ConfigError
from .plant import Plant, check as check_plant

SIGNAL_LAYOUT: tuple[tuple[str, int], ...] = tuple(_core.signal_layout())
STATE_LAYOUT: tuple[tuple[str, int, int], ...] = tuple(_core.state_layout())
SIGNAL_NAMES: tuple[str, ...] = tuple(n for n, _ in SIGNAL_LAYOUT)


class Event(NamedTuple):
    """A supervisor event: time [s], kind (e.g. 'frame_missing', 'safe_stop') and a value
    (frames or ticks missed, |sin q2|; NaN where none)."""

    t: float
    kind: str
    value: float


F64 = NDArray[np.float64]

#: unit and meaning of every signal of a Result (one source: the attribute docs, plot labels, to_xarray)
SIGNAL_DOCS: dict[str, tuple[str, str]] = {
    "q": ("rad", "joint angles q"),
    "qdot": ("rad/s", "joint velocities qdot"),
    "y": ("m", "end-effector position in the robot frame, y = k(q), eq. (1), (46)-(47)"),
    "y_c": ("px", "end-effector position in the image, eq. (1)"),
    "y_cd": ("px", "desired image trajectory, y_cd = G_m(s) r, eq. (18)"),
    "e_c": ("px", "image tracking error y_c - y_cd"),
    "r": ("px", "external reference of the reference model, eq. (48)-(49)"),
    "tau": ("N m", "joint torques, eq. (9)"),
    "v": ("m/s^2", "Cartesian control signal of the visual loop, eq. (28), (42)"),
    "sigma": ("rad/s", "virtual error qdot - qdot_r (joint-space form of eq. (8))"),
    "theta_1": ("m/px (entry 3: 1)", "adaptive visual-servo parameters theta_1, eq. (40)-(42)"),
    "theta_2": ("m/px", "adaptive visual-servo parameters theta_2, eq. (40)-(42)"),
    "a_hat": ("a1-a3 kg m^2, a4-a5 N m", "estimate of the arm parameters a, adapted by eq. (10)"),
    "V_r": ("J", "Slotine-Li storage function, eq. (11) (joint-space form)"),
    "x_r": ("m/s", "cascade state x_r = J(q) qdot_r (ydot_r of eq. (14))"),
    "omega_f": ("px/s", "filtered regressor L^-1(s) omega, eq. (31)"),
    "y_c_meas": ("px", "the frame the controller used (NaN before the first; = y_c in continuous mode)"),
}


#: the named dimension of each vector signal in Result.to_xarray()
SIGNAL_DIMS: dict[str, str] = {
    **{n: "joint" for n in ("q", "qdot", "tau", "sigma")},
    **{n: "axis" for n in ("y", "y_c", "y_cd", "e_c", "r", "v", "x_r", "omega_f", "y_c_meas")},
    "theta_1": "theta_1_k", "theta_2": "theta_2_k", "a_hat": "a_k",
}


class Signal(NamedTuple):
    """A signal of a Result: its shape (N output rows), unit and meaning."""

    shape: str
    unit: str
    doc: str


#: every signal of a Result by name, in the core's order: shape, unit, meaning
SIGNALS: dict[str, Signal] = {
    name: Signal("(N,)" if width == 1 else f"(N, {width})", *SIGNAL_DOCS[name])
    for name, width in SIGNAL_LAYOUT
}

#: Format tag of the files Result.save writes.
RESULT_FORMAT = "avservo.Result/1"


@dataclass(frozen=True, eq=False, repr=False)
class Result:
    """A closed-loop run: every signal as a typed numpy array, plus the config that produced it.

    Signals (rows = output times ``t`` [s]): q, qdot [rad, rad/s], y [m], y_c, y_cd, e_c, r [px],
    tau [N m], v [m/s^2], sigma [rad/s], theta_1 (3), theta_2 (2), a_hat (5), V_r (eq. (11), 1-D),
    x_r [m/s], omega_f [px/s], y_c_meas [px] (the frame the controller used; = y_c in continuous mode).
    ``res.signals`` is the dict of them by name (the same arrays), ``res["e_c"]`` one by name.

    Sampled mode (docs/architecture.md) also fills ``frames`` (every camera exposure: t_exposure,
    t_delivery [s], dropped, noise, outlier, y_c_true, y_c_meas [px]), ``events`` (supervisor
    events as (t [s], kind, value)) and ``ticks`` (controller steps).

    A run given ``signals=[...]`` records only those (``recorded``, in `SIGNAL_NAMES` order):
    ``res.signals``, ``res[name]``, ``save`` and ``to_pandas`` hold them alone, and the attribute of
    a signal not recorded is an empty array (0 rows).

    ``completed`` is False for a run that stopped early (``error`` says when and why; see
    ``simulate(..., on_divergence=...)``). ``save(path)`` / [`load_result()`][avservo.api.load_result] round-trip it,
    ``to_pandas()`` gives a table, ``to_xarray()`` a Dataset with named dimensions and units,
    ``to_time_response()`` python-control's TimeResponseData, ``plot()`` a matplotlib Figure.
    """

    t: F64
    """Output times [s], shape (N,)."""
    q: F64
    """Joint angles q [rad], shape (N, 2)."""
    qdot: F64
    """Joint velocities qdot [rad/s], shape (N, 2)."""
    y: F64
    """End-effector position in the robot frame, y = k(q), eq. (1), (46)-(47) [m], shape (N, 2)."""
    y_c: F64
    """End-effector position in the image, eq. (1) [px], shape (N, 2)."""
    y_cd: F64
    """Desired image trajectory, y_cd = G_m(s) r, eq. (18) [px], shape (N, 2)."""
    e_c: F64
    """Image tracking error y_c - y_cd [px], shape (N, 2)."""
    r: F64
    """External reference of the reference model, eq. (48)-(49) [px], shape (N, 2)."""
    tau: F64
    """Joint torques, eq. (9) [N m], shape (N, 2)."""
    v: F64
    """Cartesian control signal of the visual loop, eq. (28), (42) [m/s^2], shape (N, 2)."""
    sigma: F64
    """Virtual error qdot - qdot_r (joint-space form of eq. (8)) [rad/s], shape (N, 2)."""
    theta_1: F64
    """Adaptive visual-servo parameters theta_1, eq. (40)-(42) [m/px (entry 3: 1)], shape (N, 3)."""
    theta_2: F64
    """Adaptive visual-servo parameters theta_2, eq. (40)-(42) [m/px], shape (N, 2)."""
    a_hat: F64
    """Estimate of the arm parameters a, adapted by eq. (10) [a1-a3 kg m^2, a4-a5 N m], shape (N, 5)."""
    V_r: F64
    """Slotine-Li storage function, eq. (11) (joint-space form) [J], shape (N,)."""
    x_r: F64
    """Cascade state x_r = J(q) qdot_r (ydot_r of eq. (14)) [m/s], shape (N, 2)."""
    omega_f: F64
    """Filtered regressor L^-1(s) omega, eq. (31) [px/s], shape (N, 2)."""
    y_c_meas: F64
    """The frame the controller used (NaN before the first; = y_c in continuous mode) [px], shape (N, 2)."""
    states: dict[str, F64]
    """The 26 integrated states by name (q, qdot, a_hat, x_r, zeta_y, zeta_v, omega_f, theta_1, theta_2, y_cd,
    ydot_cd), one row per output time."""
    config: Config
    """The config of the run."""
    stats: dict[str, Any]
    """Integrator statistics: method, n_accepted, n_rejected, n_rhs, h_min, h_max [s], wall_time_s [s] (the
    simulation alone, timed in the core)."""
    K_p: F64
    """Camera matrix K_p of eq. (1)-(2) [px/m], shape (2, 2)."""
    y_c0: F64
    """Image offset y_c0 the run used [px], shape (2,)."""
    sgn_d: F64
    """Signs of d_1, d_2 the run used in eq. (41), shape (2,)."""
    a: F64
    """True arm parameters a (a1-a3 [kg m^2], a4-a5 [N m]), shape (5,)."""
    x0: F64
    """Initial state vector of the run, shape (26,)."""
    completed: bool = True
    """False for a run that stopped early (``error`` says when and why)."""
    error: Optional[str] = None
    """None, or ``"t = ... s: reason"`` for a run that stopped early."""
    frames: dict[str, np.ndarray] = field(default_factory=dict)
    """Sampled mode: one row per camera exposure (t_exposure, t_delivery [s], dropped, noise, outlier,
    y_c_true, y_c_meas [px]); empty in continuous mode."""
    events: list[Event] = field(default_factory=list)
    """Sampled mode: the supervisor's events (t [s], kind, value)."""
    ticks: int = 0
    """Sampled mode: the number of controller steps."""
    recorded: tuple[str, ...] = SIGNAL_NAMES
    """The signals this run recorded (every signal unless it was given ``signals=[...]``)."""

    @property
    def signals(self) -> dict[str, F64]:
        """Every recorded signal except t by name, in the core's order (the arrays themselves, not copies)."""
        return {name: getattr(self, name) for name in self.recorded}

    def __getitem__(self, name: str) -> F64:
        if name == "t":
            return self.t
        if name in self.recorded:
            return getattr(self, name)  # type: ignore[no-any-return]
        if name in SIGNAL_NAMES:
            raise KeyError(f"signal {name!r} was not recorded (the run was given signals={list(self.recorded)!r})")
        raise KeyError(f"unknown signal {name!r}; signals: t, {', '.join(SIGNAL_NAMES)}")

    @property
    def names(self) -> tuple[str, ...]:
        """The names of the arrays ``res[name]`` holds: ``t`` and every recorded signal ([`SIGNAL_NAMES`][avservo.api.SIGNAL_NAMES] by default)."""
        return ("t",) + self.recorded

    def __repr__(self) -> str:
        n = len(self.t)
        span = f"t = {self.t[0]:.6g}..{self.t[-1]:.6g} s ({n} samples)" if n else "no samples"
        state = "completed" if self.completed else f"stopped at {self.error}"
        e = f", |e_c| at the end {np.linalg.norm(self.e_c[-1]):.4g} px" if n and "e_c" in self.recorded else ""
        sampled = (f", {len(self.frames.get('t_exposure', ()))} frames, {len(self.events)} events"
                   if self.config.sampling.mode == "sampled" else "")
        return f"<avservo.Result {self.config.sampling.mode}, {span}, {state}{e}{sampled}, {len(self.recorded)} signals>"

    def to_pandas(self) -> Any:
        """The signals as a pandas DataFrame indexed by t [s], one column per component (``e_c_1``,
        ``e_c_2``, ..., ``V_r``: the columns of signals.csv). Needs pandas (``avservo[pandas]``)."""
        from ._extras import need

        pd = need("pandas", "Result.to_pandas()")
        cols: dict[str, F64] = {}
        for name in self.recorded:
            x = getattr(self, name)
            if x.ndim == 1:
                cols[name] = x
            else:
                cols.update({f"{name}_{j + 1}": x[:, j] for j in range(x.shape[1])})
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def to_xarray(self) -> Any:
        """The signals as an xarray Dataset: coordinate ``t`` [s], one variable per signal with named dimensions
        (``joint`` 1, 2 for q, qdot, tau, sigma; ``axis`` 1, 2 for image and Cartesian vectors; ``theta_1_k``,
        ``theta_2_k``, ``a_k`` for the parameters) and ``units`` / ``long_name`` in its attributes; the config
        (JSON), completed, error and the loop mode in the Dataset's attributes. Needs xarray (``avservo[xarray]``)."""
        from ._extras import need

        xr = need("xarray", "Result.to_xarray()")
        data = {}
        for name, sig in SIGNALS.items():
            x = getattr(self, name)
            dims = ("t",) if x.ndim == 1 else ("t", SIGNAL_DIMS[name])
            data[name] = xr.Variable(dims, x, attrs={"units": sig.unit, "long_name": sig.doc})
        coords = {"t": xr.Variable(("t",), self.t, attrs={"units": "s", "long_name": "output time"}),
                  "joint": [1, 2], "axis": [1, 2], "theta_1_k": [1, 2, 3], "theta_2_k": [1, 2],
                  "a_k": ["a1", "a2", "a3", "a4", "a5"]}
        attrs = {"avservo_config": self.config.to_json(), "completed": int(self.completed),
                 "error": self.error or "", "mode": self.config.sampling.mode}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_time_response(self, outputs: Sequence[str] = ("y_c",), inputs: Sequence[str] = ("r",),
                         states: bool = True) -> Any:
        """The run as python-control's ``TimeResponseData`` (``control.TimeResponseData``): time ``t`` [s],
        the named signals as outputs and inputs (default: the closed loop from the reference ``r`` to the image
        point ``y_c``), one row per component labelled as the columns of ``to_pandas()`` (``y_c_1``, ``y_c_2``),
        and with ``states`` the 26 integrated states (``x0`` order, labels ``q_1``, ..., ``ydot_cd_2``). Needs
        python-control (``avservo[control]``)."""
        from ._extras import need

        ct = need("control", "Result.to_time_response()")

        def rows(names: Sequence[str]) -> tuple[F64, list[str]]:
            cols, labels = [], []
            for name in names:
                x = self[name]
                x2 = x[:, None] if x.ndim == 1 else x
                cols.append(x2)
                labels += [name] if x2.shape[1] == 1 else [f"{name}_{j + 1}" for j in range(x2.shape[1])]
            return np.concatenate(cols, axis=1).T, labels

        y, ylab = rows(outputs)
        u, ulab = rows(inputs) if inputs else (None, None)
        xs: Optional[F64] = None
        xlab: Optional[list[str]] = None
        if states:
            xs_cols, xlab = [], []
            for name, _start, width in sorted(STATE_LAYOUT, key=lambda e: e[1]):  # x0 order
                v = np.asarray(self.states[name], dtype=float)
                xs_cols.append(v.reshape(len(self.t), width))
                xlab += [name] if width == 1 else [f"{name}_{j + 1}" for j in range(width)]
            xs = np.concatenate(xs_cols, axis=1).T
        return ct.TimeResponseData(self.t, y, states=xs, inputs=u, output_labels=ylab, state_labels=xlab,
                                   input_labels=ulab, title=f"avservo {self.config.sampling.mode} run",
                                   sysname="avservo closed loop", success=self.completed,
                                   message=self.error or "")

    def save(self, path: str | Path) -> Path:
        """Write the run to one ``.npz`` file (written atomically): t, every signal, the states,
        K_p, y_c0, sgn_d, a, x0, frames and events, stats, and the config as JSON. It loads without
        pickle; [`load_result()`][avservo.api.load_result] gives back an equal Result."""
        from avservo import atomic

        arrays: dict[str, np.ndarray] = {"t": self.t, **self.signals}
        arrays.update({f"state_{k}": v for k, v in self.states.items()})
        arrays.update({f"frames_{k}": np.asarray(v) for k, v in self.frames.items()})
        arrays.update(K_p=self.K_p, y_c0=self.y_c0, sgn_d=self.sgn_d, a=self.a, x0=self.x0,
                      events_t=np.array([e.t for e in self.events], dtype=float),
                      events_kind=np.array([e.kind for e in self.events], dtype=str) if self.events else np.zeros(0, "<U1"),
                      events_value=np.array([e.value for e in self.events], dtype=float))
        meta = {"format": RESULT_FORMAT, "completed": self.completed, "error": self.error, "ticks": self.ticks,
                "stats": self.stats, "states": list(self.states), "frames": list(self.frames), "recorded": list(self.recorded)}
        arrays["meta_json"] = np.array(json.dumps(meta))
        arrays["config_json"] = np.array(self.config.to_json())
        return atomic.savez(path, **arrays)

    def plot(self, *names: str, size: tuple[float, float] = (7.0, 2.2)) -> Any:
        """A matplotlib Figure (no pyplot: the global backend is left alone) with one panel per signal
        against t, every component labelled; default ``plot("e_c", "tau")``. Display it in a notebook,
        or ``fig.savefig("run.png")``. Needs matplotlib (``avservo[plot]``)."""
        from ._extras import need

        mfig = need("matplotlib.figure", "Result.plot()")
        names = names or ("e_c", "tau")
        for name in names:
            self[name]  # KeyError naming the signals
        fig = mfig.Figure(figsize=(size[0], size[1] * len(names)), layout="constrained")
        axs = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
        for ax, name in zip(axs, names):
            x = self[name]
            cols = x[:, None] if x.ndim == 1 else x
            for j in range(cols.shape[1]):
                ax.plot(self.t, cols[:, j], lw=1.2, label=name if cols.shape[1] == 1 else f"{name}_{j + 1}")
            unit = SIGNALS[name].unit if name in SIGNALS else "s"
            ax.set_ylabel(name if "," in unit or "(" in unit else f"{name} [{unit}]")  # mixed units: the name
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        axs[-1].set_xlabel("t [s]")
        if not self.completed:
            axs[0].set_title(f"stopped early: {self.error}", fontsize=9)
        return fig



_SIGNAL_FIELDS = tuple(f.name for f in fields(Result))[1 : 1 + len(SIGNAL_NAMES)]
if _SIGNAL_FIELDS != SIGNAL_NAMES:  # the core's layout and the typed fields must agree
    raise ImportError(f"avservo._core signals {SIGNAL_NAMES} do not match avservo.Result's fields {_SIGNAL_FIELDS}; "
                      "rebuild the extension (scripts/setup)")


class ResultFileError(ValueError):
    """A file `load_result` refuses: not one ``Result.save`` writes, damaged, inconsistent (the
    message names the array or key), or larger unpacked than its size allows (a compression bomb)."""


RESULT_MAX_INFLATION = 20
"""A file may unpack to at most this many times its size beyond `RESULT_INFLATION_FREE` bytes
(``Result.save`` stores its arrays uncompressed: about 1 time)."""


RESULT_INFLATION_FREE = 64 << 20


def _members(path: str | Path) -> None:
    """ResultFileError unless ``path`` is a zip archive whose members unpack to a size its own allows."""
    import zipfile

    try:
        size = Path(path).stat().st_size
        with zipfile.ZipFile(path) as zf:
            unpacked = sum(i.file_size for i in zf.infolist())
    except (OSError, zipfile.BadZipFile, ValueError) as e:
        raise ResultFileError(f"{path}: not a file written by avservo.Result.save ({' '.join(str(e).split())})") from None
    if unpacked > RESULT_INFLATION_FREE + RESULT_MAX_INFLATION * size:
        raise ResultFileError(f"{path}: unpacks to {unpacked:,} bytes from {size:,} (more than {RESULT_MAX_INFLATION} times "
                              "its size); not a file Result.save writes (it stores arrays uncompressed), refused unread")


def _array(z: Any, name: str, path: str | Path, kind: str = "f", shape: Optional[tuple[Optional[int], ...]] = None) -> Any:
    """Member ``name`` of the archive, checked: dtype kind (f: float, U: text), shape (None: any length)."""
    if name not in z.files:
        raise ResultFileError(f"{path}: array {name!r} is missing")
    try:
        x = z[name]
    except Exception as e:  # noqa: BLE001 - numpy's errors for a damaged member: one line naming it
        raise ResultFileError(f"{path}: array {name!r} is unreadable ({type(e).__name__}: {' '.join(str(e).split())})") from None
    if kind == "f" and x.dtype.kind not in "f":
        raise ResultFileError(f"{path}: array {name!r} has dtype {x.dtype}, expected floating point")
    if kind == "U" and x.dtype.kind != "U":
        raise ResultFileError(f"{path}: array {name!r} has dtype {x.dtype}, expected text")
    if shape is not None and (x.ndim != len(shape) or any(w is not None and w != d for w, d in zip(shape, x.shape))):
        want = "(" + ", ".join("n" if w is None else str(w) for w in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ResultFileError(f"{path}: array {name!r} has shape {x.shape}, expected {want}")
    return x


def load_result(path: str | Path) -> Result:
    """The Result that ``Result.save(path)`` wrote: the same signals (bit for bit) and an equal config.

    Checked before it is returned: the archive's unpacked size (`RESULT_MAX_INFLATION`), every
    array's dtype and shape (one row per output time), ``t`` finite and strictly increasing, the event
    arrays of one length, the config valid. Anything else raises `ResultFileError` (a ValueError)
    naming the array or key."""
    _members(path)
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - whatever numpy raises for a file it cannot open
        raise ResultFileError(f"{path}: not a file written by avservo.Result.save ({' '.join(str(e).split())})") from None
    with z:
        if "meta_json" not in z.files:
            raise ResultFileError(f"{path}: not a file written by avservo.Result.save")
        try:
            meta = json.loads(str(_array(z, "meta_json", path, "U", ())))
        except ValueError as e:
            raise ResultFileError(f"{path}: meta_json is not JSON ({e})") from None
        if not isinstance(meta, dict):
            raise ResultFileError(f"{path}: meta_json is not a JSON object")
        if meta.get("format") != RESULT_FORMAT:
            raise ResultFileError(f"{path}: format {meta.get('format')!r}, expected {RESULT_FORMAT!r}")
        for k, typ in (("states", list), ("frames", list), ("stats", dict), ("completed", bool), ("ticks", int)):
            if not isinstance(meta.get(k), typ) or (typ is int and isinstance(meta.get(k), bool)):
                raise ResultFileError(f"{path}: meta_json {k!r} is {meta.get(k)!r}, expected a {typ.__name__}")
        if not (meta.get("error") is None or isinstance(meta.get("error"), str)):
            raise ResultFileError(f"{path}: meta_json 'error' is {meta.get('error')!r}, expected text or null")
        for k in ("states", "frames"):
            if not all(isinstance(x, str) for x in meta[k]):
                raise ResultFileError(f"{path}: meta_json {k!r} must list names")
        t = _array(z, "t", path, "f", (None,))
        n = len(t)
        if not np.all(np.isfinite(t)):
            raise ResultFileError(f"{path}: array 't' holds a non-finite time")
        if n > 1 and not np.all(np.diff(t) > 0):
            raise ResultFileError(f"{path}: array 't' is not strictly increasing")
        recorded = meta.get("recorded", list(SIGNAL_NAMES))
        if not isinstance(recorded, list) or not all(r in SIGNAL_NAMES for r in recorded):
            raise ResultFileError(f"{path}: meta_json 'recorded' is {recorded!r}, expected a list of signal names")
        rec = tuple(r for r in SIGNAL_NAMES if r in recorded)
        sig = {name: _array(z, name, path, "f", (n,) if name == "V_r" else (n, w)) if name in rec else _not_recorded(name)
               for name, w in SIGNAL_LAYOUT}
        widths = {name: w for name, _o, w in STATE_LAYOUT}
        states = {k: _array(z, f"state_{k}", path, "f", (n, widths.get(k))) for k in meta["states"]}
        frames = {k: _array(z, f"frames_{k}", path, "any") for k in meta["frames"]}
        fixed = {k: _array(z, k, path, "f") for k in ("K_p", "y_c0", "sgn_d", "a", "x0")}
        ev_t, ev_v = _array(z, "events_t", path, "f", (None,)), _array(z, "events_value", path, "f", (None,))
        ev_k = _array(z, "events_kind", path, "U", (None,))
        if not len(ev_t) == len(ev_k) == len(ev_v):
            raise ResultFileError(f"{path}: events_t, events_kind and events_value have lengths {len(ev_t)}, {len(ev_k)}, "
                                  f"{len(ev_v)}; expected one length")
        try:
            cfg = as_config(json.loads(str(_array(z, "config_json", path, "U", ()))))
        except ValueError as e:  # JSONDecodeError, ConfigError
            raise ResultFileError(f"{path}: config_json: {' '.join(str(e).split())}") from None
        events = [Event(float(t_), str(k), float(v)) for t_, k, v in zip(ev_t, ev_k, ev_v)]
        return Result(
            t=t, **sig, recorded=rec, states=states, config=cfg, stats=meta["stats"], **fixed,
            completed=bool(meta["completed"]), error=meta["error"], frames=frames, events=events, ticks=int(meta["ticks"]))


class DivergenceError(RuntimeError):
    """The run stopped early (non-finite state, step-size collapse, singular Jacobian, step budget).
    ``partial`` holds the Result up to the last output time reached."""

    def __init__(self, reason: str, t: float, partial: Result):
        super().__init__(f"simulation stopped at t = {t:.6g} s: {reason} ({len(partial.t)} output samples kept in .partial)")
        self.reason = reason
        self.t = t
        self.partial = partial


_WIDTH = dict(SIGNAL_LAYOUT)


def _not_recorded(name: str) -> F64:
    """The attribute of a signal a run did not record: an empty, read-only array of its width."""
    x = np.zeros((0,) if name == "V_r" else (0, _WIDTH[name]))
    x.flags.writeable = False
    return x


def _unpack(d: Mapping[str, Any], cfg: Config, wall: float) -> Result:
    sig = d["signals"]
    recorded = tuple(d.get("recorded", SIGNAL_NAMES))
    signals: dict[str, F64] = {name: _not_recorded(name) for name in SIGNAL_NAMES if name not in recorded}
    k = 0
    for name, w in SIGNAL_LAYOUT:
        if name not in recorded:
            continue
        col = sig[:, k : k + w]
        signals[name] = col[:, 0] if name == "V_r" else col
        k += w
    states = {name: d["states"][:, o : o + w] for name, o, w in STATE_LAYOUT}
    stats = dict(d["stats"], method=cfg.solver.method)  # wall_time_s: the core's, per run
    err = d.get("error")
    return Result(
        t=d["t"], **signals, states=states, config=cfg, stats=stats, K_p=d["K_p"], y_c0=d["y_c0"],
        sgn_d=d["sgn_d"], a=d["a"], x0=d["x0"], completed=err is None,
        error=None if err is None else f"t = {err['t']:.6g} s: {err['reason']}",
        frames=d.get("frames", {}), events=[Event(*e) for e in d.get("events", [])], ticks=d.get("ticks", 0),
        recorded=recorded,
    )


def _outcome(d: Mapping[str, Any], cfg: Config, wall: float, on_divergence: str = "raise") -> Result:
    res = _unpack(d, cfg, wall)
    stiff = [e for e in res.events if e.kind == "adaptation_stiff"]
    if stiff:
        import warnings

        warnings.warn(f"the Euler adaptation step reached adaptation.warn_ratio = {cfg.adaptation.warn_ratio:g} of its stability "
                      f"measure {len(stiff)} time(s), first at t = {stiff[0].t:g} s (rho = {stiff[0].value:.3g}); consider "
                      "adaptation.discretization = 'implicit' (docs/real-camera.md)", RuntimeWarning, stacklevel=3)
    if d.get("error") is not None and on_divergence == "raise":
        raise DivergenceError(d["error"]["reason"], d["error"]["t"], res)
    return res


def as_config(cfg: Config | dict[str, Any]) -> Config:
    """``cfg`` as a validated [`Config`][avservo.config.Config] (a dict is validated; ConfigError if it is not one)."""
    if isinstance(cfg, Config):
        return cfg
    if isinstance(cfg, dict):
        from .config import validated

        return validated(cfg)
    raise ConfigError(f"config must be an avservo.Config or a dict, got {type(cfg).__name__}")


def _signal_names(signals: Optional[Sequence[str]]) -> Optional[list[str]]:
    """The names a run records (None: all); ``t`` is always recorded. ConfigError for a bare string."""
    if signals is None:
        return None
    if isinstance(signals, (str, bytes)) or not all(isinstance(n, str) for n in signals):
        raise ConfigError(f"signals = {signals!r}: must be a list of signal names out of {', '.join(SIGNAL_NAMES)}")
    return [n for n in signals if n != "t"]


def simulate(config: Config | dict[str, Any], progress: Optional[Callable[[float], object]] = None,
             plant: Optional[Plant] = None,
             on_divergence: Literal["raise", "return"] = "raise", signals: Optional[Sequence[str]] = None) -> Result:
    """Integrate the closed loop of ``config``.

    progress(fraction) is called as the run advances. Raises ConfigError (a ValueError) for a
    bad config. A run that stops early (non-finite state, step-size collapse, singular Jacobian,
    step budget) raises DivergenceError (a RuntimeError, with ``.partial``) by default; with
    ``on_divergence="return"`` it returns the partial Result instead, with ``completed = False``
    and ``error`` saying when and why.

    ``plant``: run the sampled loop (docs/architecture.md) on your own plant instead of the
    analytic arm: an [`avservo.Plant`][avservo.plant.Plant], with ``state() -> [q1, q2, qdot1, qdot2]`` and
    ``advance(t1, tau, t_out) -> array (len(t_out) + 1, 4)``: integrate to t1 with tau held and
    return the states at the times t_out (all inside the segment) and at t1. An optional
    ``image(t, q) -> [u, v] or None`` (an [`avservo.CameraPlant`][avservo.plant.CameraPlant]) replaces the analytic
    camera (None: the feature was lost). The core calls it once per event (controller tick, camera
    exposure or delivery). A plant that lacks a method gets a ConfigError naming it before the run.

    ``signals``: the names of the signals to record (default: all). The core computes and stores
    only those (``t`` and the states are always recorded); an unknown name is a ConfigError naming
    the valid ones.
    """
    if on_divergence not in ("raise", "return"):
        raise ConfigError(f"on_divergence = {on_divergence!r}: must be 'raise' or 'return'")
    cfg = as_config(config)
    names = _signal_names(signals)
    t0 = time.perf_counter()
    if plant is not None:
        check_plant(plant)
        d = _core.simulate_plant(cfg.to_json(), plant, progress, names)
        return _outcome(d, cfg, time.perf_counter() - t0, on_divergence)
    d = _core.simulate(cfg.to_json(), progress, names)
    return _outcome(d, cfg, time.perf_counter() - t0, on_divergence)


def simulate_many(configs: Sequence[Config | dict[str, Any]], workers: Optional[int] = None,
                  signals: Optional[Sequence[str]] = None) -> list[Result | Exception]:
    """Run many configs in parallel in the core (GIL released). Returns one entry per config, in
    input order: a Result, or the exception (ConfigError / DivergenceError) of that run.
    ``signals``: the names every run records (default: all; see `simulate`)."""
    if isinstance(configs, (Config, dict, str, bytes)):
        raise TypeError(f"simulate_many takes a sequence of configs, got one {type(configs).__name__}; "
                        "use simulate(cfg), or simulate_many([cfg])")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or not 1 <= workers <= 256):
        raise ConfigError(f"workers = {workers!r}: must be an integer >= 1 and <= 256, or None")
    names = _signal_names(signals)
    cfgs: list[Config | ConfigError] = []
    for given in configs:
        try:
            cfgs.append(as_config(given))
        except ConfigError as e:
            cfgs.append(e)
    good = [c for c in cfgs if isinstance(c, Config)]
    t0 = time.perf_counter()
    raw = iter(_core.simulate_many([c.to_json() for c in good], workers, names))
    wall = time.perf_counter() - t0
    out: list[Result | Exception] = []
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




def arm_open_loop(config: Config | dict[str, Any], t_knots: ArrayLike, tau: ArrayLike, t_out: ArrayLike) -> F64:
    """The core's plant driven open loop, for cross-checks against other engines: the arm (3) of
    ``config`` from its initial q, qdot, integrated as in the sampled loop (Dopri5 at the config's
    solver tolerances) with ``tau[k]`` (n - 1, 2) held on [t_knots[k], t_knots[k + 1]).
    Returns [q1, q2, qdot1, qdot2] at ``t_out`` (m, 4), nondecreasing within the knots."""
    cfg = as_config(config)
    f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (t_knots, tau, t_out)]
    return _core.arm_open_loop(cfg.to_json(), *f64)
