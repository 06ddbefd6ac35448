"""Design the real-camera variant for a 30 Hz camera with 66 ms latency, and run it.

`avservo.design` chooses the variant's options and gains for the camera in the config's `vision`
section, from the sampled-loop analysis of `avservo.theory`, and says why (docs/design.md). This runs
the paper's scheme as configured and the designed variant on the same camera, prints the reasons and
both results, and writes the designed config (its reasons as comments) and a JSON summary.

    python examples/design_30hz.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import avservo
from avservo import atomic


def rms_last(res: avservo.Result, window: float) -> float:
    e = np.linalg.norm(res.e_c, axis=1)
    return float(np.sqrt(np.mean(e[res.t >= res.t[-1] - window] ** 2)))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a short run (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)

    duration = 8.0 if args.quick else 20.0
    camera = avservo.preset("default", {"sampling.mode": "sampled", "solver.duration": duration,
                                        "vision": {"rate": 30.0, "latency": 0.066, "noise_std": 0.5}})
    d = avservo.design(camera, explain=True)
    print("designed for 30 Hz, 66 ms:\n" + d.explain())
    atomic.write_text(out / "designed.toml", d.to_toml())

    summary: dict = {"camera": {"rate": 30.0, "latency": 0.066, "noise_std": 0.5}, "duration_s": duration}
    for name, cfg in (("paper as configured", camera), ("designed", d.config)):
        res = avservo.simulate(cfg, on_divergence="return")
        row = {"completed": bool(res.completed), "error": res.error}
        if res.completed:
            row["rms_e_c_last_5s_px"] = rms_last(res, 5.0)
            row["peak_tau_Nm"] = float(np.nanmax(np.abs(res.tau)))
        summary[name] = row
        print(f"{name}: " + ", ".join(f"{k} = {v}" for k, v in row.items()))
    atomic.write_text(out / "design_30hz.json", json.dumps(summary, indent=2) + "\n")
    return summary


if __name__ == "__main__":
    main()
