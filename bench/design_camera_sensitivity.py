"""How much avservo.design depends on the camera it is told: design from a wrongly assumed camera, run on the true one.

avservo.design reads ``cfg.camera`` (theory.camera_matrix: kappa_max at theta = theta*, lambda_c_max with theta
off by BETA_ID, the text of a reason; the reference blend through psi_along_reference). In simulation that is the
true camera. Here each assumed camera (scale f/Z alpha x0.5 and x2 as alpha_1, alpha_2 scaled; roll phi +-0.5 rad;
offset y_c0 off by 50 px in u or in v) is given to the designer, the TRUE camera is put back into the designed
config (so only the designed gains and options come from the wrong assumption) and the result is run in the
sampled loop on the cells 30 / 60 Hz x latency 0 / 1 / 2 frames, 0.5 px noise, SEEDS seeds (sampling.seed),
20 s runs. The true-camera design is the baseline. In the scale and roll assumptions y_c0 is held at the true
mount's resolved value (not re-derived from the wrong camera), so only the named field is wrong.

A run fails as in bench/design_targets.py (stopped early, supervisor safe stop or a non-finite signal; its
``metrics`` is reused); rms |e_c| over the last 5 s, median over the completed runs. Writes OUT (default
bench/design_camera_sensitivity.md) atomically.

    .venv/bin/python bench/design_camera_sensitivity.py [--seeds N] [--out PATH]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import avservo  # noqa: E402
from avservo import atomic  # noqa: E402
from avservo import compare as C  # noqa: E402
from design_targets import metrics  # noqa: E402  (the failure rule and rms of bench/design_targets.py)

RATES = (30.0, 60.0)
LATENCIES = (0, 1, 2)       # frames
NOISE = 0.5                 # px
DURATION = 20.0             # s
WINDOW = 5.0                # s


def assumptions(true_cfg: Any) -> list[tuple[str, dict[str, Any]]]:
    cam = true_cfg.camera
    y0 = [float(v) for v in avservo.resolved_y_c0(true_cfg)]
    held = {"camera.y_c0": y0}
    return [
        ("true camera", {}),
        ("scale x0.5", {**held, "camera.alpha_1": 0.5 * cam.alpha_1, "camera.alpha_2": 0.5 * cam.alpha_2}),
        ("scale x2", {**held, "camera.alpha_1": 2.0 * cam.alpha_1, "camera.alpha_2": 2.0 * cam.alpha_2}),
        ("phi +0.5 rad", {**held, "camera.phi": cam.phi + 0.5}),
        ("phi -0.5 rad", {**held, "camera.phi": cam.phi - 0.5}),
        ("y_c0 u +50 px", {"camera.y_c0": [y0[0] + 50.0, y0[1]]}),
        ("y_c0 v +50 px", {"camera.y_c0": [y0[0], y0[1] + 50.0]}),
    ]


def flat(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def differences(ref: Any, other: Any) -> list[str]:
    """Designed fields (camera excluded: it is the true one in both) that differ, with the ratio for numbers."""
    a, b = flat(ref.model_dump()), flat(other.model_dump())
    out = []
    for k in sorted(set(a) | set(b)):
        if k.startswith("camera."):
            continue
        x, y = a.get(k), b.get(k)
        if x == y or (isinstance(x, float) and isinstance(y, float) and math.isclose(x, y, rel_tol=1e-9)):
            continue
        if isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool) and x:
            out.append(f"{k} {fmt(x)} -> {fmt(y)} (x{y / x:.3g})")
        else:
            out.append(f"{k} {fmt(x)} -> {fmt(y)}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "design_camera_sensitivity.md"))
    args = ap.parse_args(argv)
    t0 = time.time()
    grid = replace(C.Grid(), duration=DURATION)
    base = C.prepared_base(avservo.preset("default"), grid)
    true_cam = base.camera.model_dump()
    cells = [(r, L) for r in RATES for L in LATENCIES]
    names = [n for n, _ in assumptions(base)]
    res: dict[tuple[str, float, int], dict[str, Any]] = {}
    diffs: dict[tuple[str, float, int], list[str]] = {}
    design_s = 0.0
    for rate, lat in cells:
        true_cfg = avservo.with_overrides(base, {"vision.rate": rate, "vision.latency": lat / rate,
                                                 "vision.noise_std": NOISE})
        designed: dict[str, Any] = {}
        cfgs, tags = [], []
        for name, ov in assumptions(true_cfg):
            t1 = time.time()
            d = avservo.design(avservo.with_overrides(true_cfg, ov))
            design_s += time.time() - t1
            run_cfg = avservo.with_overrides(d, {"camera": true_cam})      # the true camera back
            assert run_cfg.camera == true_cfg.camera
            designed[name] = run_cfg
            for s in range(args.seeds):
                cfgs.append(avservo.with_overrides(run_cfg, {"sampling.seed": s}))
                tags.append(name)
        per: dict[str, list[dict[str, float]]] = {n: [] for n in names}
        for name, r in zip(tags, avservo.simulate_many(cfgs)):
            if isinstance(r, avservo.DivergenceError) and r.partial is not None:
                r = r.partial
            per[name].append(metrics(r, WINDOW) if not isinstance(r, BaseException)
                             else {"failed": 1.0, "rms_e_c_last": math.nan})
        for name in names:
            rows = per[name]
            ok = [m["rms_e_c_last"] for m in rows if not m["failed"] and math.isfinite(m["rms_e_c_last"])]
            res[(name, rate, lat)] = {"fails": int(sum(m["failed"] for m in rows)), "n": len(rows),
                                      "median": float(np.median(ok)) if ok else math.nan,
                                      "max": float(np.max(ok)) if ok else math.nan}
            diffs[(name, rate, lat)] = differences(designed["true camera"], designed[name])
        print(f"{rate:g} Hz, {lat} frames: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    wall = time.time() - t0
    text = report(res, diffs, names, cells, args, wall, design_s)
    atomic.write_text(Path(args.out), text)
    print(text)
    return 0


def report(res: dict, diffs: dict, names: list[str], cells: list, args: Any, wall: float, design_s: float) -> str:
    cmd = ".venv/bin/python bench/design_camera_sensitivity.py" + \
        ("" if args.seeds == 10 else f" --seeds {args.seeds}")
    n_runs = len(names) * len(cells) * args.seeds
    lines = ["# avservo.design from a wrongly assumed camera, run on the true camera", "",
             f"Generated by `{cmd}` ({n_runs} runs, wall {wall:.0f} s, of which design {design_s:.1f} s).", "",
             f"Preset `default` in the sampled loop, {NOISE:g} px noise, {DURATION:g} s runs, {args.seeds} seeds per "
             f"cell (sampling.seed 0-{args.seeds - 1}). Each row: `avservo.design` of the true config with the named "
             "camera field(s) changed, then the true camera put back, so only the designed gains/options come from "
             "the assumption. Scale: alpha_1, alpha_2 scaled (same K_p as f/Z scaled); in the scale and phi rows "
             "y_c0 is held at the true mount's value. A run fails when it stopped early, latched a supervisor "
             "safe stop or had a non-finite signal (bench/design_targets.py). Entry: failed/runs, median "
             f"(max) rms |e_c| over the last {WINDOW:g} s of the completed runs [px].", "",
             "| assumed camera | " + " | ".join(f"{r:g} Hz, L={L}" for r, L in cells) + " |",
             "|---|" + "---|" * len(cells)]
    for name in names:
        cells_txt = []
        for r, L in cells:
            x = res[(name, r, L)]
            cells_txt.append(f"{x['fails']}/{x['n']}, {x['median']:.3f} ({x['max']:.3f})")
        lines.append(f"| {name} | " + " | ".join(cells_txt) + " |")
    lines += ["", "## Designed fields that differ from the true-camera design", "",
              "camera.* excluded (the true camera in every run); floats equal to 1e-9 relative count as equal. "
              "Per cell (rate, latency in frames):", ""]
    for name in names[1:]:
        lines.append(f"### {name}")
        lines.append("")
        for r, L in cells:
            d = diffs[(name, r, L)]
            lines.append(f"- {r:g} Hz, L={L}: " + ("; ".join(d) if d else "none"))
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
