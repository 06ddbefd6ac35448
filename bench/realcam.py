"""Issue 17: the real-camera variant measured (docs/real-camera.md). Sampled runs of 20 s, 0.5 px
noise, 10 seeds per cell, the 30/60 Hz x 0/1/2-frame cells; "fails" = stopped early or safe stop,
rms = median over the completed seeds of rms |e_c| over the last 5 s.

    .venv/bin/python bench/realcam.py > bench/realcam.md
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from realcam_lib import CELLS, cell_stats  # noqa: E402

import avservo  # noqa: E402

S = {"sampling.vs_update": "every_tick", "start.reference_blend": 3.0, "control.gamma_1": 1e-6,
     "control.gamma_2": 1e-6, "control.Gamma": [2.0] * 5}
ID = {"start.theta0": "identify", "compensation.exposure_encoders": True}
PRED = {"compensation.predictor": True}
TA = {"compensation.time_aligned": True}
IMPL = {"adaptation.discretization": "implicit"}

CONFIGS: list[tuple[str, str, dict]] = [
    ("default", "default", {}),
    ("default, implicit", "default", IMPL),
    ("default, Gamma 2", "default", {"control.Gamma": [2.0] * 5}),
    ("S = blend 3 s, gamma 1e-6, Gamma 2, every tick; theta(0) paper", "default", S),
    ("S, theta(0) identified", "default", {**S, **ID}),
    ("S, identified, + predictor", "default", {**S, **ID, **PRED}),
    ("S, identified, + time-aligned", "default", {**S, **ID, **TA}),
    ("S, identified, + predictor + time-aligned", "default", {**S, **ID, **PRED, **TA}),
    ("real_camera (S + identified + predictor + time-aligned + implicit)", "real_camera", {}),
    ("real_camera, Gamma 20", "real_camera", {"control.Gamma": [20.0] * 5}),
    ("real_camera, Gamma 20, euler", "real_camera", {"control.Gamma": [20.0] * 5, "adaptation.discretization": "euler"}),
    ("real_camera, theta(0) paper (1 rad off)", "real_camera", {"start.theta0": "config"}),
    ("real_camera, no exposure encoders (q_e from latency = vision.latency)", "real_camera", {"compensation.exposure_encoders": False}),
]


def fmt(fails: int, rms: float) -> str:
    return f"{fails}" if math.isnan(rms) else f"{fails}, {rms:.2f}"


def main() -> None:
    t0 = time.perf_counter()
    seeds = 10
    print("## Configurations (fails of 10, rms px); cells rate / latency frames\n")
    print("| configuration | " + " | ".join(f"{int(r)}/L{d}" for r, d in CELLS) + " |")
    print("|---|" + "---|" * len(CELLS))
    for name, preset, ov in CONFIGS:
        row = []
        for rate, d in CELLS:
            extra = dict(ov)
            if ov.get("compensation.exposure_encoders") is False:
                extra["compensation.latency"] = d / rate
            row.append(fmt(*cell_stats(extra, rate, d, seeds, preset=preset)))
        print(f"| {name} | " + " | ".join(row) + " |", flush=True)

    print("\n## theta(0) from a rough guess: tolerated roll and scale errors (real_camera, theta0 = guess)\n")
    cam = avservo.preset("paper").camera
    scale = cam.f * cam.alpha_1 / cam.Z
    hard = [(30.0, 2), (60.0, 2), (30.0, 0)]
    print("| roll error [rad] | scale error | " + " | ".join(f"{int(r)}/L{d}" for r, d in hard) + " |")
    print("|---|---|" + "---|" * len(hard))
    for dphi, ds in [(0.0, 0.0), (0.25, 0.0), (0.5, 0.0), (0.75, 0.0), (1.0, 0.0), (-0.5, 0.0), (0.0, -0.5), (0.0, 1.0), (0.25, -0.3)]:
        ov = {"start.theta0": "guess", "start.guess_phi": cam.phi + dphi, "start.guess_scale": scale * (1 + ds)}
        row = [fmt(*cell_stats(ov, r, d, seeds, preset="real_camera")) for r, d in hard]
        print(f"| {dphi:+.2f} | {ds:+.0%} | " + " | ".join(row) + " |", flush=True)

    print("\n## theta(0) identified: noise and amplitude (real_camera, 10 seeds)\n")
    print("| noise [px] | amplitude [rad] | duration [s] | " + " | ".join(f"{int(r)}/L{d}" for r, d in hard) + " |")
    print("|---|---|---|" + "---|" * len(hard))
    for noise, amp, dur in [(0.5, 0.05, 0.5), (2.0, 0.05, 0.5), (0.5, 0.02, 0.5), (0.5, 0.05, 0.25), (2.0, 0.02, 0.25)]:
        ov = {"start.identify_amplitude": amp, "start.identify_duration": dur}
        row = [fmt(*cell_stats(ov, r, d, seeds, preset="real_camera", noise=noise)) for r, d in hard]
        print(f"| {noise} | {amp} | {dur} | " + " | ".join(row) + " |", flush=True)
    print(f"\nwall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
