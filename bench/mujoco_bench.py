"""MuJoCo section of the avservo benchmark (issue "A MuJoCo plant and a rendered camera").

    python bench/mujoco_bench.py                 # full sizes, prints the markdown section
    python bench/mujoco_bench.py --quick         # smoke sizes
    python bench/mujoco_bench.py --out FILE.md   # write it to a file

bench/run.py includes it with ``from mujoco_bench import section_mujoco`` and
``section_mujoco(quick, lines)``, which appends the section's markdown to ``lines`` and returns
the headline numbers (None if avservo[mujoco] is not installed).

Measured:
1. The MuJoCo closed loop without rendering (preset default, sampled loop: 1 kHz controller, 60 Hz
   exact camera; MuJoCo RK4 at <= 1 ms) against the same loop on avservo's own plant, alternating
   rounds; real-time factor and where the time goes (mj_step, the Python plant, the core).
   Target: at least 20x faster than real time.
2. Rendering at 320x240: the cost of one frame split into forward kinematics, scene update, GL
   draw, pixel readback and marker detection; the rendered closed loop at 60 Hz (which converges)
   measured end to end; at 30 Hz the default loop breaks within a second whatever the plant (a
   known property of the controller, docs/api.md), so the time per simulated second at 30 Hz is
   given from the measured parts (loop + 30 x frame) and the 30 Hz run is reported up to its stop.
This script reports numbers; it asserts nothing about speed.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

SIZES = {"full": dict(T=20.0, rounds=5, frames=300, render_T=5.0),
         "quick": dict(T=1.0, rounds=1, frames=20, render_T=0.5)}
RT_TARGET = 20.0


def _busy() -> float:
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0.0
    return (sum(f[:3]) + sum(f[5:8])) / os.sysconf("SC_CLK_TCK")


def _own() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _med(x) -> float:
    return float(statistics.median(x))


def section_mujoco(quick: bool, lines: list[str]) -> dict | None:
    try:
        import avservo
        from avservo import mujoco as am
    except Exception as e:  # noqa: BLE001 - report, don't fail the harness
        lines += ["## MuJoCo plant and rendered camera", "", f"Not run: avservo[mujoco] is not importable ({e}).", ""]
        return None
    import mujoco

    S = SIZES["quick" if quick else "full"]
    t_wall0, busy0, own0 = time.perf_counter(), _busy(), _own()
    T = S["T"]
    cfg = avservo.preset("default", {"sampling": {"mode": "sampled"}, "solver": {"duration": T, "output_dt": 0.01}})

    # ---- 1. no rendering, alternating with the core plant
    class Timed(am.MujocoArm):
        def advance(self, t1, tau, t_out):
            t0 = time.perf_counter()
            r = super().advance(t1, tau, t_out)
            self.t_adv += time.perf_counter() - t0
            return r

    mj_w, core_w, adv, calls, steps = [], [], [], 0, 0
    p = Timed(cfg)
    for k in range(S["rounds"] + 1):  # the first round warms up and is dropped
        for who in (("mj", "core") if k % 2 == 0 else ("core", "mj")):
            if who == "mj":
                p.reset()
                p.t_adv = 0.0
                t0 = time.perf_counter()
                res = avservo.simulate(cfg, plant=p)
                w = time.perf_counter() - t0
                if k:
                    mj_w.append(w)
                    adv.append(p.t_adv)
                calls, steps = p.n_calls, p.n_steps
            else:
                t0 = time.perf_counter()
                ref = avservo.simulate(cfg)
                if k:
                    core_w.append(time.perf_counter() - t0)
    dq = float(np.abs(res.q - ref.q).max())
    # mj_step alone: the same number of calls with the same step counts
    m, d = p.model, p.data
    m.opt.timestep = 1e-3
    t0 = time.perf_counter()
    for _ in range(calls):
        mujoco.mj_step(m, d, 1)
    t_step = time.perf_counter() - t0
    mjw = _med(mj_w)
    rt = T / mjw
    lines += ["## MuJoCo plant and rendered camera", "",
              f"Preset default, sampled loop (1 kHz controller, 60 Hz camera), {T:g} s simulated, MuJoCo {mujoco.__version__} "
              f"RK4 at <= 1 ms per step ({calls} plant calls = events, {steps} steps per run), median of {len(mj_w)} "
              "rounds alternating with avservo's own plant. MUJOCO_GL = "
              f"{am.GL_BACKEND}.", "",
              "| loop | wall per run | per simulated second | real-time factor |", "|---|---|---|---|",
              f"| MuJoCo plant, exact camera | {mjw:.3g} s [{min(mj_w):.3g} - {max(mj_w):.3g}] | {mjw / T * 1e3:.3g} ms | "
              f"**{rt:.0f}x** (target >= {RT_TARGET:g}x: {'met' if rt >= RT_TARGET else 'missed'}) |",
              f"| avservo's own plant (Rust) | {_med(core_w):.3g} s | {_med(core_w) / T * 1e3:.3g} ms | "
              f"{T / _med(core_w):.0f}x |", "",
              f"Where the MuJoCo loop's time goes (per plant call, i.e. per event): {1e6 * mjw / calls:.1f} us in all, of "
              f"which {1e6 * _med(adv) / calls:.1f} us inside the Python `advance` and {1e6 * t_step / calls:.1f} us in "
              f"`mj_step` itself (timed alone); the rest ({1e6 * (mjw - _med(adv)) / calls:.1f} us) is the core's loop, "
              f"controller and the Python call. The two plants agree to max |dq| = {dq:.2e} rad.", ""]

    # ---- 2. rendering, 320x240
    W, H = 320, 240
    rp = am.RenderedArm(cfg, width=W, height=H)
    rend = rp.views.renderer
    buf = np.empty((H, W, 3), np.uint8)
    parts = {"kinematics": [], "update_scene": [], "draw (GL calls, rasterized by llvmpipe)": [],
             "glReadPixels + flip": [], "detect": [], "render()": []}
    try:
        from OpenGL import GL as _GL
        finish = _GL.glFinish
    except Exception:  # noqa: BLE001
        finish = None
    for _ in range(5):  # warm-up: the first frames of a context compile shaders
        rend.update_scene(rp.data, camera="camera")
        rend.render(out=buf)
    qs = res.q[:: max(1, len(res.q) // S["frames"])][: S["frames"]]
    have_private = all(hasattr(rend, a) for a in ("_gl_context", "_mjr_context", "_rect", "_scene"))
    for q in qs:
        d = rp.data
        d.qpos[:] = q
        t0 = time.perf_counter()
        mujoco.mj_kinematics(rp.model, d)
        t1 = time.perf_counter()
        rend.update_scene(d, camera="camera")
        t2 = time.perf_counter()
        if have_private:
            rend._gl_context.make_current()
            mujoco.mjr_render(rend._rect, rend._scene, rend._mjr_context)
            if finish is not None:
                finish()  # wait for the software rasterizer, so that readback is only the copy
            t3 = time.perf_counter()
            mujoco.mjr_readPixels(buf, None, rend._rect, rend._mjr_context)
            img = np.flipud(buf)
            t4 = time.perf_counter()
        else:
            img = rend.render()
            t3 = t4 = time.perf_counter()
        am.detect_marker(img)
        t5 = time.perf_counter()
        rend.render(out=buf)
        t6 = time.perf_counter()
        for k, v in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
            parts[k].append(v)
    frame_ms = {k: 1e3 * _med(v) for k, v in parts.items()}
    per_frame = sum(v for k, v in frame_ms.items() if k != "render()")
    rp.close()
    # 640x480 for comparison: render() alone
    rp2 = am.RenderedArm(cfg, width=640, height=480)
    for _ in range(5):
        rp2.image(0.0, qs[0])
    r640 = []
    for q in qs[: max(5, len(qs) // 3)]:
        rp2.data.qpos[:] = q
        t0 = time.perf_counter()
        rp2.image(0.0, q)
        r640.append(time.perf_counter() - t0)
    rp2.close()

    # rendered closed loops: 60 Hz (converges), 30 Hz (breaks)
    out: dict = {"rt_no_render": rt, "target_met": rt >= RT_TARGET, "frame_ms": frame_ms}
    loops = {}
    for rate in (60.0, 30.0):
        c = avservo.preset("default", {"sampling": {"mode": "sampled"}, "vision": {"rate": rate},
                                       "solver": {"duration": S["render_T"], "output_dt": 0.01}})
        rr = am.RenderedArm(c, width=W, height=H)
        for _ in range(5):  # warm the context up, then forget these frames
            rr.image(0.0, rr.state()[:2])
        for v in rr.log.values():
            v.clear()
        t0 = time.perf_counter()
        stop = None
        try:
            r = avservo.simulate(c, plant=rr)
        except avservo.DivergenceError as e:
            why = " ".join(str(e.reason).split())
            if rr.stopped is not None:
                why = f"MuJoCo plant: {rr.stopped[1]}"
            r, stop = e.partial, (e.t, why)
        w = time.perf_counter() - t0
        t_sim = float(r.t[-1]) if r is not None and len(r.t) else 0.0
        if stop is not None:
            t_sim = max(t_sim, float(stop[0]))
        loops[rate] = {"wall": w, "t_sim": t_sim, "frames": len(rr.log["t"]), "stop": stop,
                       "render_s": float(np.sum(rr.log["render_s"]) + np.sum(rr.log["detect_s"]))}
        rr.close()
    base = mjw / T  # s of wall per simulated second without rendering
    l60 = loops[60.0]
    per_s60 = l60["wall"] / l60["t_sim"]
    pred60 = base + 60 * per_frame / 1e3
    pred30 = base + 30 * per_frame / 1e3
    l30 = loops[30.0]
    out.update({"s_per_sim_s_60": per_s60, "s_per_sim_s_30_pred": pred30})
    lines += [f"Rendering at {W}x{H} (software OpenGL, llvmpipe through MUJOCO_GL = {am.GL_BACKEND}), median over "
              f"{len(qs)} poses of the run above:", "",
              "| part of one frame | ms |", "|---|---|",
              *[f"| {k} | {v:.3g} |" for k, v in frame_ms.items() if k != "render()"],
              f"| **sum (one camera frame)** | **{per_frame:.3g}** |",
              f"| (MuJoCo's `Renderer.render()`, draw + readback + flip) | {frame_ms['render()']:.3g} |", "",
              f"At 640x480 a whole frame (`RenderedArm.image`) takes {1e3 * _med(r640):.3g} ms.", "",
              f"- Rendered closed loop at 60 Hz (it converges), {l60['t_sim']:g} s simulated: {l60['wall']:.3g} s wall, "
              f"**{per_s60:.3g} s per simulated second** ({l60['frames']} frames; rendering and detection "
              f"{100 * l60['render_s'] / l60['wall']:.0f} % of it). The parts predict {pred60:.3g} s.",
              f"- At 30 Hz: **{pred30:.3g} s per simulated second** from the parts (the loop without rendering "
              f"{base:.3g} s + 30 frames x {per_frame:.3g} ms), of which rendering is {100 * 0.03 * per_frame / pred30:.0f} %. "
              + (f"The 30 Hz rendered run itself stopped at t = {l30['stop'][0]:.3g} s ({l30['stop'][1]}) after "
                 f"{l30['frames']} frames, as the default loop does at 30 Hz on avservo's own plant; it is not tuned here."
                 if l30["stop"] else f"The 30 Hz rendered run took {l30['wall'] / l30['t_sim']:.3g} s per simulated second."),
              f"- What dominates: {max(((k, v) for k, v in frame_ms.items() if k != 'render()'), key=lambda kv: kv[1])[0]} "
              f"of the frame; per simulated second the frames take {60 * per_frame / 1e3:.3g} s at 60 Hz against "
              f"{base:.3g} s for the physics, controller and loop.", ""]
    cores = max(0.0, (_busy() - busy0) - (_own() - own0)) / max(time.perf_counter() - t_wall0, 1e-9)
    lines += [f"Section time {time.perf_counter() - t_wall0:.0f} s; other processes used {cores:.2f} CPU cores on "
              "average meanwhile (0 = quiet machine).", ""]
    out["other_load"] = cores
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="put the section into this markdown file between "
                    "<!-- mujoco:start --> and <!-- mujoco:end --> (bench/run.py keeps it); default: print it")
    a = ap.parse_args(argv)
    lines: list[str] = []
    section_mujoco(a.quick, lines)
    text = "\n".join(lines)
    if a.out:
        from sections import replace_section
        replace_section(Path(a.out), "mujoco", f"Command: `python bench/mujoco_bench.py --out {a.out}`\n\n{text}")
        print(f"wrote the MuJoCo section of {a.out}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
