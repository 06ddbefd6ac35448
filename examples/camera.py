"""A different camera: rotated the other way, a longer lens, a different pixel pitch.

The controller knows none of it. What changes is the camera matrix K_p of (2), its SDU factorization
(the signs of d_i the adaptation law needs, derived from K_p's leading minors) and the matching
visual-servo parameters theta*. This runs the paper's setup with the default camera and with the
new one, prints both, and writes a figure of |e_c| and a JSON summary.

    python examples/camera.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import avservo
from avservo import atomic


def rms_last(res, window: float) -> float:
    e = np.linalg.norm(res.e_c, axis=1)
    return float(np.sqrt(np.mean(e[res.t >= res.t[-1] - window] ** 2)))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a short run (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)

    T = 5.0 if args.quick else 40.0
    base = avservo.preset("default", {"solver": {"duration": T}})
    # The new camera: rotated by -0.6 rad instead of +1.0, a 12 mm lens instead of 8 mm, pixels of
    # 1/60000 m instead of 1/72727 m. camera.y_c0 stays "auto" (None): the offset is chosen so that the
    # arm starts on the desired image point, as in the default preset.
    new = avservo.with_overrides(base, {"camera": {"phi": -0.6, "f": 0.012, "alpha_1": 60000.0, "alpha_2": 60000.0}})

    summary = {}
    runs = {}
    for name, cfg in (("default camera", base), ("new camera", new)):
        K_p = avservo.camera_matrix(cfg.camera)
        sd = avservo.sdu(K_p)                       # K_p = S D U; the law needs sgn(d_1), sgn(d_2)
        th1, th2 = avservo.theta_star(K_p)          # the parameters the adaptation should approach
        res = avservo.simulate(cfg)
        runs[name] = res
        summary[name] = {
            "camera": cfg.camera.model_dump(), "K_p": K_p.tolist(), "sgn_d": np.asarray(sd.sgn_d).tolist(),
            "theta_2_star": np.asarray(th2).tolist(), "theta_2_final": res.theta_2[-1].tolist(),
            "y_c0_used": np.asarray(res.y_c0).tolist(), "rms_e_c_last_5s_px": rms_last(res, 5.0),
            "peak_tau_Nm": np.abs(res.tau).max(axis=0).tolist(),
        }
        print(f"{name}: phi = {cfg.camera.phi:+.2f} rad, f = {1e3 * cfg.camera.f:g} mm; sgn(d) = "
              f"{tuple(int(s) for s in sd.sgn_d)}; rms |e_c| over the last 5 s = {summary[name]['rms_e_c_last_5s_px']:.3g} px")

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for name, res in runs.items():
        ax.semilogy(res.t[1:], np.linalg.norm(res.e_c[1:], axis=1), label=name)   # e_c(0) = 0 exactly
    ax.set(xlabel="t [s]", ylabel="|e_c| [px]", title="Image tracking error, two cameras")
    ax.grid(True, alpha=0.3)
    ax.legend()
    atomic.savefig(fig, out / "camera_error.png", dpi=110)
    atomic.write_text(out / "camera.json", json.dumps(summary, indent=1))
    print(f"wrote {out}/camera_error.png and camera.json")
    return summary


if __name__ == "__main__":
    main()
