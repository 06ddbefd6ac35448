"""A baseline comparison on one setting: the paper's controller against four classical schemes.

`controller.kind` picks the controller of the sampled loop: "paper" (the default) or a baseline of
docs/baselines.md: "kelly" (image-based PD + gravity), "ibvs" (calibrated IBVS, computed torque),
"broyden" (uncalibrated IBVS with a Broyden Jacobian) and "adaptive_jacobian" (Cheah-Liu-Slotine,
with an image-velocity estimate). The baselines believe a camera (`calibration`): here its scale is
20 % off and its rotation 0.15 rad off; the paper's scheme needs no calibration at all. Every kind
runs on the same plant, camera (60 Hz, 0.3 px noise), encoders and supervisor, all in one
`avservo.simulate_many` call. Writes a table (markdown and CSV) and a figure of |e_c|.

    python examples/baselines.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import avservo
from avservo import atomic

KINDS = ("paper", "kelly", "ibvs", "broyden", "adaptive_jacobian")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="short runs (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)
    T = 4.0 if args.quick else 30.0
    window = min(5.0, T / 2)

    setting = {"solver": {"duration": T},
               "sampling": {"mode": "sampled", "seed": 0},
               "vision": {"rate": 60.0, "noise_std": 0.3},
               "calibration": {"scale_error": 0.2, "phi_error": 0.15}}
    cfgs = [avservo.preset("default", {**setting, "controller": {"kind": k}}) for k in KINDS]
    results = avservo.simulate_many(cfgs)     # in parallel in the core; a failed run's slot holds its exception

    rows = []
    for kind, r in zip(KINDS, results):
        if isinstance(r, avservo.DivergenceError):
            r, status = r.partial, f"stopped at t = {r.t:.3g} s ({r.reason})"
        elif isinstance(r, Exception):
            rows.append((kind, f"error: {r}", np.nan, np.nan, np.nan))
            continue
        else:
            status = "completed"
        e = np.linalg.norm(r.e_c, axis=1)
        last = r.t >= r.t[-1] - window
        rows.append((kind, status, float(np.sqrt(np.mean(e[last] ** 2))), float(e.max()), float(np.abs(r.tau).max())))
        results[KINDS.index(kind)] = r

    head = f"| controller.kind | run | rms \\|e_c\\|, last {window:g} s [px] | peak \\|e_c\\| [px] | peak \\|tau\\| [N m] |"
    md = [head, "|---|---|---|---|---|"] + [f"| `{k}` | {s} | {a:.3g} | {b:.3g} | {c:.3g} |" for k, s, a, b, c in rows]
    text = "\n".join(md) + "\n"
    print(text)
    atomic.write_text(out / "baselines.md", f"# Baselines, one setting ({T:g} s, sampled loop)\n\n" + text)
    csv = ["kind,status,rms_e_c_last_px,peak_e_c_px,peak_tau_Nm"]
    csv += [f"{k},{s.split(' ')[0]},{a:.17g},{b:.17g},{c:.17g}" for k, s, a, b, c in rows]
    atomic.write_text(out / "baselines.csv", "\n".join(csv) + "\n")

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    # one panel per controller (the others in grey behind it), so that every trace is readable
    done = [(k, r) for k, r in zip(KINDS, results) if hasattr(r, "e_c")]
    fig = Figure(figsize=(7.5, 1.55 * max(len(done), 1) + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(max(len(done), 1), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    for ax, (kind, r) in zip(axs, done):
        for other, q in done:
            if other != kind:
                ax.semilogy(q.t[1:], np.maximum(np.linalg.norm(q.e_c[1:], axis=1), 1e-6), lw=0.7, color="0.8")
        ax.semilogy(r.t[1:], np.maximum(np.linalg.norm(r.e_c[1:], axis=1), 1e-6), lw=1.1, color="C0")
        ax.set_ylabel("|e_c| [px]")
        st, rms = next((s, a) for k, s, a, *_ in rows if k == kind)
        ax.set_title(f"{kind}: {st}, rms |e_c| over the last {window:g} s {rms:.3g} px", fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle("Image error, camera believed 20 % and 0.15 rad off (grey: the other controllers)", fontsize=10)
    atomic.savefig(fig, out / "baselines.png", dpi=110)
    print(f"wrote {out}/baselines.md, baselines.csv, baselines.png")
    return {k: r for k, *r in rows}


if __name__ == "__main__":
    main()
