"""Animations of a run: the arm in its plane beside the camera image, with the desired and the
measured image points and their trails (GIF or MP4).

Drawn with matplotlib's animation machinery (`matplotlib.animation.FuncAnimation`) on a
figure with its own Agg canvas: importing this module, or rendering, never touches pyplot or the
global backend. GIFs are written with Pillow (a matplotlib dependency), MP4s (H.264) with the
ffmpeg binary that imageio-ffmpeg ships. Every file is written to a temporary name and renamed
([`avservo.atomic`][avservo.atomic]).

```python
import avservo.api
import avservo.config
import avservo._version
from avservo import animate as AN
res = avservo.api.simulate(avservo.config.preset("default", {"solver": {"duration": 5.0}}))
AN.animate(res, "run.gif", fps=15)          # or a directory written by `avservo simulate`
anim = AN.animation(res)                    # a FuncAnimation, e.g. for anim.to_jshtml() in a notebook
```

The command line is ``avservo animate RESULT_OR_DIR --out FILE.gif|mp4`` (``avservo.animate_cmd``).
"""
# long: the frame selection, the drawing of both panels and the two encoders (GIF, MP4) share one frame geometry
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Optional, Sequence

import numpy as np

if TYPE_CHECKING:
    from matplotlib.animation import FuncAnimation

__all__ = ["FORMATS", "Run", "animate", "animation", "frame_indices", "from_result", "load_run"]

#: Output formats, by file extension.
FORMATS = (".gif", ".mp4")
#: Default frame size [px] (width, height) and rate [frames/s].
DEFAULT_SIZE = (640, 320)
DEFAULT_FPS = 20.0
#: Without --duration or --stride: real time, at most this many seconds of video.
MAX_DEFAULT_VIDEO_S = 10.0
_DPI = 80.0
MAX_LINK_M = 1e3  # the longest link length [m] a video is drawn for (a larger one is a typo or an overflow)
_TRAIL_POINTS = 300  # a trail is drawn with at most this many points

_GREEN, _BLUE, _ARM = "#2ca02c", "#1f77b4", "0.25"


class AnimationError(ValueError):
    """A bad input to the animation (a path that holds no run, an unknown format, a bad option)."""


@dataclass(frozen=True)
class Run:
    """What an animation needs from a run: the output times, the joint angles, the image points
    and the arm and camera that map them (K_p, y_c0 are the true camera's, used only to show the
    desired point in the arm's plane)."""

    t: np.ndarray          # (N,) [s]
    q: np.ndarray          # (N, 2) [rad]
    y_c: np.ndarray        # (N, 2) [px], true image point
    y_cd: np.ndarray       # (N, 2) [px], desired
    y_c_meas: np.ndarray   # (N, 2) [px], the frame the controller used (= y_c in continuous mode; NaN before the first)
    K_p: np.ndarray        # (2, 2)
    y_c0: np.ndarray       # (2,) [px]
    l1: float              # [m]
    l2: float              # [m]
    title: str = ""


def _arrays(get: Callable[[str], Any], l1: float, l2: float, title: str, where: str) -> Run:
    def need(name: str, shape: tuple[int, ...]) -> np.ndarray:
        try:
            x = np.asarray(get(name), dtype=float)
        except KeyError:
            raise AnimationError(f"{where} has no signal '{name}'") from None
        if x.shape[1:] != shape[1:]:
            raise AnimationError(f"{where}: signal '{name}' has shape {x.shape}, expected {shape}")
        return x

    t = need("t", (0,)).reshape(-1)
    n = t.size
    q, y_c, y_cd = need("q", (n, 2)), need("y_c", (n, 2)), need("y_cd", (n, 2))
    try:
        meas = need("y_c_meas", (n, 2))
    except AnimationError:
        meas = y_c
    K_p, y_c0 = need("K_p", (2, 2)), need("y_c0", (2,))
    if not (q.shape[0] == y_c.shape[0] == y_cd.shape[0] == meas.shape[0] == n):
        raise AnimationError(f"{where}: signals of different lengths")
    if n < 2:
        raise AnimationError(f"{where} holds {n} output sample{'s' if n != 1 else ''}; an animation needs at least 2")
    if not np.all(np.diff(t) > 0):
        raise AnimationError(f"{where}: the times t are not strictly increasing")
    return Run(t=t, q=q, y_c=y_c, y_cd=y_cd, y_c_meas=meas, K_p=K_p, y_c0=y_c0, l1=float(l1), l2=float(l2), title=title)


def _title(mode: str, kind: str) -> str:
    return f"{mode} loop" + (f", controller {kind}" if kind and kind != "paper" else "")


def from_result(res: Any) -> Run:
    """The [`Run`][avservo.animate.Run] of an [`avservo.api.Result`][avservo.api.Result] (or a DivergenceError's ``.partial``)."""
    cfg = res.config
    sig = dict(res.signals, t=res.t, K_p=res.K_p, y_c0=res.y_c0)
    return _arrays(sig.__getitem__, cfg.arm.l1, cfg.arm.l2,
                   _title(str(cfg.sampling.mode), str(cfg.controller.kind)), "the result")


def load_run(path: str | Path) -> Run:
    """The run saved at ``path``: a directory written by ``avservo simulate`` or ``avservo reproduce``
    (``signals.npz`` and ``config.toml``), or such a ``signals.npz`` itself (its ``config.toml``
    beside it). Raises [`AnimationError`][avservo.animate.AnimationError] (a ValueError) with a one-line message otherwise.

    Anything else is handed to ``avservo.api.load_result`` (a file written by ``Result.save``). This is
    the one place that reads saved runs.
    """
    p = Path(path)
    if not p.exists():
        raise AnimationError(f"'{p}' does not exist")
    npz = p / "signals.npz" if p.is_dir() else p
    if not (npz.is_file() and npz.suffix == ".npz" and (npz.parent / "config.toml").is_file()):
        import avservo.api
        import avservo.config
        import avservo._version
        loader = getattr(avservo, "load_result", None)
        if loader is not None:
            try:
                return from_result(loader(p))
            except AnimationError:
                raise
            except Exception as e:  # noqa: BLE001 - whatever the loader refuses: one line
                raise AnimationError(f"'{p}' is not a saved run: {' '.join(str(e).split()) or type(e).__name__}") from None
    if p.is_dir() and not npz.is_file():
        raise AnimationError(f"'{p}' holds no saved run (no signals.npz; expected the output directory of "
                             "`avservo simulate` or `avservo reproduce`)")
    if npz.suffix != ".npz":
        raise AnimationError(f"'{p}' is not a saved run (expected a directory or its signals.npz)")
    cfg_path = npz.parent / "config.toml"
    if not cfg_path.is_file():
        raise AnimationError(f"'{npz.parent}' has no config.toml beside {npz.name} (the arm's link lengths are in it)")
    import avservo.api
    import avservo.config
    import avservo._version

    try:
        doc = avservo.config.parse_toml(cfg_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:  # ConfigError (invalid or too deeply nested TOML), UnicodeDecodeError
        raise AnimationError(f"'{cfg_path}' is not readable TOML: {' '.join(str(e).split())}") from None

    try:
        base = avservo.config.preset(str(doc.get("preset", "default")))
    except ValueError as e:
        raise AnimationError(f"'{cfg_path}': {e}") from None
    arm, samp, ctrl = doc.get("arm", {}), doc.get("sampling", {}), doc.get("controller", {})
    for sec, d in (("arm", arm), ("sampling", samp), ("controller", ctrl)):
        if not isinstance(d, dict):
            raise AnimationError(f"'{cfg_path}': {sec}: expected a table, got {d!r}")
    try:
        l1, l2 = float(arm.get("l1", base.arm.l1)), float(arm.get("l2", base.arm.l2))
    except (TypeError, ValueError):
        raise AnimationError(f"'{cfg_path}': arm.l1 and arm.l2 must be numbers") from None
    for k, v in (("l1", l1), ("l2", l2)):
        if not (math.isfinite(v) and 0 < v <= MAX_LINK_M):  # the frame's limits are (l1 + l2) times a margin
            raise AnimationError(f"'{cfg_path}': arm.{k} = {v:g}: expected a finite length > 0 and <= {MAX_LINK_M:g} m")
    title = _title(str(samp.get("mode", base.sampling.mode)), str(ctrl.get("kind", base.controller.kind)))
    try:
        with np.load(npz, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - a truncated or foreign file: one line, whatever numpy raises
        raise AnimationError(f"'{npz}' is not a readable npz file: {' '.join(str(e).split()) or type(e).__name__}") from None
    return _arrays(data.__getitem__, l1, l2, title, f"'{npz}'")


def _as_run(src: Any) -> Run:
    if isinstance(src, Run):
        return src
    if isinstance(src, (str, Path)):
        return load_run(src)
    if hasattr(src, "signals") and hasattr(src, "config"):
        return from_result(src)
    raise TypeError(f"expected an avservo.api.Result, an animate.Run or a path, got {type(src).__name__}")


def frame_indices(t: np.ndarray, *, fps: float = DEFAULT_FPS, duration: Optional[float] = None,
                  stride: Optional[int] = None, start: Optional[float] = None,
                  end: Optional[float] = None) -> np.ndarray:
    """Indices into ``t`` of the frames: the samples in [start, end] (default: the whole run), either
    every ``stride``-th one or ``duration * fps`` frames spread evenly (default duration: the time
    span itself, i.e. real time, but at most 10 s of video)."""
    if not (math.isfinite(fps) and fps > 0):
        raise AnimationError(f"fps = {fps!r}: must be a finite number > 0")
    if duration is not None and stride is not None:
        raise AnimationError("give a video duration or a stride, not both")
    t = np.asarray(t, dtype=float)
    t0 = float(t[0]) if start is None else float(start)
    t1 = float(t[-1]) if end is None else float(end)
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
        raise AnimationError(f"the time window [{t0:g}, {t1:g}] s is empty; the run spans [{t[0]:g}, {t[-1]:g}] s")
    i0 = int(np.searchsorted(t, t0 - 1e-12 * max(1.0, abs(t0)), "left"))
    i1 = int(np.searchsorted(t, t1 + 1e-12 * max(1.0, abs(t1)), "right")) - 1
    if i1 - i0 < 1:
        raise AnimationError(f"the time window [{t0:g}, {t1:g}] s holds fewer than 2 output samples of the run "
                             f"(which spans [{t[0]:g}, {t[-1]:g}] s)")
    if stride is not None:
        if int(stride) < 1:
            raise AnimationError(f"stride = {stride!r}: must be an integer >= 1")
        return np.arange(i0, i1 + 1, int(stride))
    span = float(t[i1] - t[i0])
    if duration is None:
        duration = min(span, MAX_DEFAULT_VIDEO_S)
    if not (math.isfinite(duration) and duration > 0):
        raise AnimationError(f"duration = {duration!r}: must be a finite number of seconds > 0")
    n = max(2, int(round(duration * fps)))
    times = np.linspace(t[i0], t[i1], n)
    k = np.clip(np.searchsorted(t, times), i0 + 1, i1)
    k -= (times - t[k - 1]) < (t[k] - times)  # the nearest sample
    return k


def _kin(run: Run, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and end effector (46)-(47) [m] for joint angles q (..., 2)."""
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    c12, s12 = np.cos(q[..., 0] + q[..., 1]), np.sin(q[..., 0] + q[..., 1])
    elbow = np.stack([run.l1 * c1, run.l1 * s1], axis=-1)
    return elbow, elbow + np.stack([run.l2 * c12, run.l2 * s12], axis=-1)


def _trail(i0: int, k: int) -> slice:
    return slice(i0, k + 1, max(1, (k - i0) // _TRAIL_POINTS))


def _limits(pts: np.ndarray, margin: float = 0.08) -> tuple[tuple[float, float], tuple[float, float]]:
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return (0.0, 1.0), (0.0, 1.0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = 0.5 * max(float(np.max(hi - lo)), 1e-9) * (1.0 + 2.0 * margin)
    mid = 0.5 * (lo + hi)
    return (mid[0] - half, mid[0] + half), (mid[1] - half, mid[1] + half)


class _Scene:
    """The figure of an animation and its per-frame update (shared by [`animation()`][avservo.animate.animation] and [`animate()`][avservo.animate.animate])."""

    def __init__(self, run: Run, idx: np.ndarray, trail: Optional[float], size: Sequence[int]):
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        t = run.t
        span = float(t[idx[-1]] - t[idx[0]])
        trail = min(0.25 * span, 5.0) if trail is None else float(trail)
        if not (math.isfinite(trail) and trail >= 0):
            raise AnimationError(f"trail = {trail!r}: must be a finite number of seconds >= 0")
        w, h = (int(size[0]), int(size[1]))
        if w < 160 or h < 90 or w > 7680 or h > 4320:
            raise AnimationError(f"size {w}x{h}: must be within 160x90 and 7680x4320 pixels")
        w, h = w + w % 2, h + h % 2  # H.264 wants even sides
        self.run, self.idx, self.trail, self.size = run, idx, trail, (w, h)

        self.elbow, self.ee = _kin(run, run.q)
        try:
            Kinv = np.linalg.inv(run.K_p)
        except np.linalg.LinAlgError:
            Kinv = np.full((2, 2), np.nan)
        self.ee_d = (run.y_cd - run.y_c0) @ Kinv.T   # desired end effector through the true camera
        self.e = np.linalg.norm(run.y_c - run.y_cd, axis=1)
        i_lo, i_hi = int(idx[0]), int(idx[-1])
        cam_lim = _limits(np.concatenate([run.y_cd[i_lo:i_hi + 1], run.y_c[i_lo:i_hi + 1]]))
        reach = 1.08 * (run.l1 + run.l2)

        # fonts sized for the default 640 x 320 frame (about 14 px text), scaled with the frame below
        with matplotlib.rc_context({"font.size": 11.0, "axes.titlesize": 12.0, "legend.fontsize": 10.0,
                                    "xtick.labelsize": 10.0, "ytick.labelsize": 10.0, "axes.grid": True,
                                    "grid.alpha": 0.3}):
            # text and margins scale with the frame (the default frame is 8 x 4 inches at 80 dpi)
            dpi = _DPI * min(max(min(w / DEFAULT_SIZE[0], h / DEFAULT_SIZE[1]), 0.8), 4.0)
            fig = self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
            self.canvas: Any = FigureCanvasAgg(fig)   # (matplotlib's Agg methods are untyped)
            px = dpi / _DPI
            fig.subplots_adjust(left=58 * px / w, right=1 - 8 * px / w, bottom=80 * px / h, top=1 - 52 * px / h,
                                wspace=0.3)
            a_arm, a_cam = fig.subplots(1, 2)
            a_arm.set(xlim=(-reach, reach), ylim=(-reach, reach), xlabel="x [m]", ylabel="y [m]",
                      title="arm in its plane")
            a_arm.set_aspect("equal", adjustable="box")
            a_arm.plot([0], [0], "s", color="k", ms=6, zorder=5)
            self.ee_tr, = a_arm.plot([], [], "-", color=_BLUE, lw=1.0, alpha=0.8, label="end effector")
            self.eed_tr, = a_arm.plot([], [], ":", color=_GREEN, lw=1.2, label="desired (true camera)")
            self.link, = a_arm.plot([], [], "-o", color=_ARM, lw=3.0, ms=4.5, mfc="w", zorder=4)
            self.eed_pt, = a_arm.plot([], [], "x", color=_GREEN, ms=8, mew=2.0, zorder=6)
            a_cam.set(xlim=cam_lim[0], ylim=cam_lim[1], xlabel="$y_{c1}$ [px]", ylabel="$y_{c2}$ [px]",
                      title="camera image")
            a_cam.set_aspect("equal", adjustable="box")
            self.yd_tr, = a_cam.plot([], [], "--", color=_GREEN, lw=1.1, label="desired $y_{cd}$")
            self.ym_tr, = a_cam.plot([], [], "-", color=_BLUE, lw=1.0, alpha=0.8, label="measured $y_c$")
            self.yd_pt, = a_cam.plot([], [], "x", color=_GREEN, ms=8, mew=2.0, zorder=6)
            self.ym_pt, = a_cam.plot([], [], "o", color=_BLUE, ms=6, mfc="none", mew=1.6, zorder=6)
            fig.legend(handles=[self.ee_tr, self.eed_tr, self.yd_tr, self.ym_tr], loc="lower center", ncol=4,
                       frameon=False, handlelength=1.6, columnspacing=0.9, handletextpad=0.4, borderaxespad=0.2)
            self.head = fig.text(0.5, 1 - 14 * px / h, "", ha="center", va="center", fontsize=12.0)
        self.label = f"avservo: {run.title}   " if run.title else "avservo   "
        self.artists = (self.ee_tr, self.eed_tr, self.link, self.eed_pt, self.yd_tr, self.ym_tr, self.yd_pt,
                        self.ym_pt, self.head)

    def update(self, k: int) -> tuple[Any, ...]:
        """Set every moving artist to output sample k; returns them."""
        run, t, ee, ee_d = self.run, self.run.t, self.ee, self.ee_d
        k = int(k)
        s = _trail(int(np.searchsorted(t, t[k] - self.trail, "left")), k)
        self.ee_tr.set_data(ee[s, 0], ee[s, 1])
        self.eed_tr.set_data(ee_d[s, 0], ee_d[s, 1])
        self.link.set_data([0.0, self.elbow[k, 0], ee[k, 0]], [0.0, self.elbow[k, 1], ee[k, 1]])
        self.eed_pt.set_data([ee_d[k, 0]], [ee_d[k, 1]])
        self.yd_tr.set_data(run.y_cd[s, 0], run.y_cd[s, 1])
        self.ym_tr.set_data(run.y_c_meas[s, 0], run.y_c_meas[s, 1])
        self.yd_pt.set_data([run.y_cd[k, 0]], [run.y_cd[k, 1]])
        self.ym_pt.set_data([run.y_c_meas[k, 0]], [run.y_c_meas[k, 1]])
        self.head.set_text(f"{self.label}t = {t[k]:7.2f} s   |e_c| = {self.e[k]:.3g} px")
        return self.artists

    def frames_rgb(self) -> Iterator[np.ndarray]:
        """Each frame as an (h, w, 3) uint8 array, blitted: the axes, ticks and legends are drawn once
        and only the moving artists per frame (the picture equals a full draw)."""
        fig, canvas = self.fig, self.canvas
        for a in self.artists:
            a.set_animated(True)
        canvas.draw()
        bg = canvas.copy_from_bbox(fig.bbox)
        w, h = self.size
        for k in self.idx:
            canvas.restore_region(bg)
            for a in self.update(k):
                fig.draw_artist(a)
            yield np.asarray(canvas.buffer_rgba())[:h, :w, :3]

    def info(self) -> dict[str, Any]:
        t = self.run.t
        return {"frames": len(self.idx), "size": self.size, "t0": float(t[self.idx[0]]), "t1": float(t[self.idx[-1]]),
                "trail_s": self.trail}


def animation(src: Any, *, fps: float = DEFAULT_FPS, duration: Optional[float] = None, stride: Optional[int] = None,
              start: Optional[float] = None, end: Optional[float] = None, trail: Optional[float] = None,
              size: Sequence[int] = DEFAULT_SIZE) -> FuncAnimation:
    """A `matplotlib.animation.FuncAnimation` of a run (a Result, a [`Run`][avservo.animate.Run] or a saved
    run's path), on a figure with its own Agg canvas (no pyplot). Left: the arm in its plane [m] with
    the end effector's trail and the desired point mapped through the true camera
    (K_p^-1 (y_cd - y_c0)); right: the camera image [px] with the desired point y_cd and the measured
    one (the frame the controller used: y_c_meas, = y_c in continuous mode) and their trails.
    ``trail``: trail length in simulated seconds (default: a quarter of the time shown, at most 5 s).
    Frames: [`frame_indices()`][avservo.animate.frame_indices]. Show it with ``anim.to_jshtml()``; [`animate()`][avservo.animate.animate] writes a file."""
    from matplotlib.animation import FuncAnimation

    run = _as_run(src)
    idx = frame_indices(run.t, fps=fps, duration=duration, stride=stride, start=start, end=end)
    sc = _Scene(run, idx, trail, size)
    return FuncAnimation(sc.fig, sc.update, frames=[int(k) for k in idx], init_func=lambda: sc.artists,
                         interval=1000.0 / fps, blit=False, repeat=False, cache_frame_data=False)


def _encode(fmt: str, path: Path, frames: Iterator[np.ndarray], size: tuple[int, int], fps: float, n: int,
            progress: Optional[Callable[[int, int], object]]) -> None:
    """Encode RGB frames into a GIF (Pillow) or an MP4 (H.264 through imageio-ffmpeg) at ``path``,
    whatever its name."""
    done = 0

    def tick() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, n)

    if fmt == ".mp4":
        import imageio_ffmpeg  # type: ignore[import-untyped]  # no stubs or py.typed
        gen = imageio_ffmpeg.write_frames(str(path), size, fps=fps, codec="libx264", quality=6, macro_block_size=2,
                                          output_params=["-f", "mp4", "-movflags", "+faststart"],
                                          ffmpeg_log_level="error")
        gen.send(None)
        try:
            for rgb in frames:
                gen.send(np.ascontiguousarray(rgb))
                tick()
        finally:
            gen.close()
        return
    from PIL import Image
    imgs = []
    for rgb in frames:
        imgs.append(Image.fromarray(np.ascontiguousarray(rgb)).quantize(colors=64, method=Image.Quantize.FASTOCTREE,
                                                                        dither=Image.Dither.NONE))
        tick()
    imgs[0].save(path, format="GIF", save_all=True, append_images=imgs[1:], duration=int(round(1000.0 / fps)),
                 loop=0, disposal=1)


def output_format(out: str | Path) -> str:
    """The format of an output path from its extension (``.gif`` or ``.mp4``), else AnimationError."""
    ext = Path(out).suffix.lower()
    if ext not in FORMATS:
        raise AnimationError(f"'{out}': unknown extension {ext or '(none)'!r}; expected one of: {', '.join(FORMATS)}")
    if ext == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise AnimationError("an .mp4 needs imageio-ffmpeg (pip install imageio-ffmpeg, or pip install "
                                 "'avservo[mujoco]'); a .gif needs nothing more") from None
    return ext


def animate(src: Any, out: str | Path, *, fps: float = DEFAULT_FPS, duration: Optional[float] = None,
            stride: Optional[int] = None, start: Optional[float] = None, end: Optional[float] = None,
            trail: Optional[float] = None, size: Sequence[int] = DEFAULT_SIZE,
            progress: Optional[Callable[[int, int], object]] = None) -> dict[str, Any]:
    """Write the animation of ``src`` (a Result, a [`Run`][avservo.animate.Run] or a saved run's path, see
    [`load_run()`][avservo.animate.load_run]) to ``out`` (``.gif`` or ``.mp4``), atomically; see [`animation()`][avservo.animate.animation] for the
    picture and [`frame_indices()`][avservo.animate.frame_indices] for the frames. ``progress(done, total)`` is called after each
    frame. Returns a summary: file, frames, fps, video_s, t0, t1 (simulated window [s]), speed
    (simulated seconds per video second), size, trail_s, bytes, wall_s."""
    from avservo import atomic

    t_start = time.perf_counter()
    out = Path(out)
    fmt = output_format(out)
    run = _as_run(src)
    idx = frame_indices(run.t, fps=fps, duration=duration, stride=stride, start=start, end=end)
    sc = _Scene(run, idx, trail, size)
    info = sc.info()
    n = info["frames"]
    atomic.write_with(out, lambda tmp: _encode(fmt, tmp, sc.frames_rgb(), sc.size, float(fps), n, progress), suffix=fmt)
    vid = n / float(fps)
    info.update(file=str(out), fps=float(fps), video_s=vid, speed=(info["t1"] - info["t0"]) / vid,
                bytes=out.stat().st_size, wall_s=time.perf_counter() - t_start)
    return info
