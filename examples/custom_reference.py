"""A custom reference: a circle from sinusoids, and a figure eight from samples.

The desired image trajectory y_cd is the output of the reference model (18) driven by r(t), so any
r(t) works: `reference.kind = "sinusoids"` (r_i = o_i + sum A_i sin(w t + p_i)) or `"sampled"` (your
own samples, interpolated linearly and held at the ends). Both start where the default preset
starts, at y_cd(0) = (400.3, 355.7) px. Writes the image-plane paths as a figure, and the signals.

    python examples/custom_reference.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import avservo
from avservo import atomic

START = np.array([400.3, 355.7])   # initial.y_cd of the presets [px]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a short run (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)
    T = 6.0 if args.quick else 30.0

    # a circle of radius 60 px through the start point, one turn every 2 pi / 0.8 s
    R, w = 60.0, 0.8
    circle = {"kind": "sinusoids", "offset": (START[0] - R, START[1]),
              "terms": [{"amplitude": (R, R), "omega": w, "phase": (np.pi / 2, 0.0)}]}
    # a figure eight (a lemniscate of Gerono) sampled every 50 ms, from the start point
    ts = np.arange(0.0, T + 0.05, 0.05)
    s = 2 * np.pi * ts / 10.0
    eight = np.c_[START[0] + 80.0 * np.sin(s), START[1] + 50.0 * np.sin(s) * np.cos(s)]
    sampled = {"kind": "sampled", "t": ts.tolist(), "values": eight.tolist()}

    results = {}
    for name, ref in (("circle", circle), ("figure eight", sampled)):
        cfg = avservo.preset("default", {"reference": ref, "solver": {"duration": T}})
        res = avservo.simulate(cfg)
        e = np.linalg.norm(res.e_c, axis=1)
        last = res.t >= T - 2.0
        results[name] = res
        print(f"{name}: rms |e_c| over the last 2 s {np.sqrt(np.mean(e[last] ** 2)):.3g} px, peak {e.max():.3g} px, "
              f"peak |tau| {np.abs(res.tau).max():.3g} N m")
        stem = name.replace(" ", "_")
        atomic.savez(out / f"{stem}.npz", t=res.t, y_c=res.y_c, y_cd=res.y_cd, q=res.q, tau=res.tau)

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(8.0, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    for ax, (name, res) in zip(fig.subplots(1, 2), results.items()):
        ax.plot(res.y_cd[:, 0], res.y_cd[:, 1], "k--", lw=1.0, label="desired $y_{cd}$")
        ax.plot(res.y_c[:, 0], res.y_c[:, 1], color="C2", lw=1.4, alpha=0.85, label="end effector $y_c$")
        ax.plot(*START, "ko", ms=4, label="start")
        ax.set(title=name, xlabel="$y_{c1}$ [px]", ylabel="$y_{c2}$ [px]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    atomic.savefig(fig, out / "references.png", dpi=110)
    print(f"wrote {out}/references.png, circle.npz, figure_eight.npz")
    return results


if __name__ == "__main__":
    main()
