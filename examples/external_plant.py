"""avservo.Controller driving an external plant: your own integrator, your own camera.

The plant is the two-link arm integrated here by a hand-written RK4 (2 substeps per 1 ms controller
tick), with viscous joint friction the controller does not know; the camera is the affine camera (1)
at 62.5 Hz (a frame every 16 ticks) with 0.3 px of pixel noise. Nothing of avservo runs but the
controller: `tau = ctrl.step(t, q, qdot, y_c)` once per tick. This is the loop a real robot runs.

First, with no friction and no noise, the same loop is checked against avservo.simulate in sampled
mode (the same controller, avservo's own plant): the joint angles agree to the integrators' accuracy.
Writes the signals of the run with friction (npz) and a JSON summary.

    python examples/external_plant.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import avservo
from avservo import atomic

TICK = 1e-3          # controller period [s] (sampling.controller_rate = 1 kHz)
FRAME_EVERY = 16     # camera: a frame every 16 ticks = 62.5 Hz


def run_loop(cfg, T: float, friction: float, noise_px: float, seed: int = 0) -> dict:
    """Drive the arm with avservo.Controller for T seconds; returns the signals on the tick grid."""
    ctrl = avservo.Controller(cfg)
    K_p = avservo.camera_matrix(cfg.camera)            # the true camera, unknown to the controller
    l1, l2 = cfg.arm.l1, cfg.arm.l2
    rng = np.random.default_rng(seed)

    def ee(q):                                          # end effector (46)-(47) [m]
        return np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])

    def f(x, tau):                                      # M(q) qdd + C(q, qd) qd + g(q) + b qd = tau
        m = avservo.arm_matrices(cfg.arm, x[:2], x[2:])
        return np.r_[x[2:], np.linalg.solve(m["M"], tau - m["C"] @ x[2:] - m["g"] - friction * x[2:])]

    def rk4(x, tau, h, n):
        for _ in range(n):
            k1 = f(x, tau)
            k2 = f(x + 0.5 * h * k1, tau)
            k3 = f(x + 0.5 * h * k2, tau)
            k4 = f(x + h * k3, tau)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    x = np.r_[cfg.initial.q, cfg.initial.qdot].astype(float)
    y_c0 = np.asarray(cfg.initial.y_cd) - K_p @ ee(x[:2])   # the mount: the arm starts on y_cd(0)
    n = int(round(T / TICK))
    out = {k: np.zeros((n + 1, 2)) for k in ("q", "tau", "y_c", "y_cd")}
    out["t"] = TICK * np.arange(n + 1)
    tau = np.zeros(2)
    for i in range(n + 1):
        t = i * TICK
        y_c = K_p @ ee(x[:2]) + y_c0
        frame = y_c + noise_px * rng.standard_normal(2) if i % FRAME_EVERY == 0 else None
        tau = ctrl.step(t, x[:2], x[2:], frame)
        out["q"][i], out["tau"][i], out["y_c"][i] = x[:2], tau, y_c
        out["y_cd"][i] = ctrl.state["y_cd"]              # the desired image point the controller tracks
        if i < n:
            x = rk4(x, tau, TICK / 2, 2)                 # torque held over the tick (zero-order hold)
    out["events"] = [tuple(e) for e in ctrl.events]
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a short run (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)
    T = 1.0 if args.quick else 10.0

    cfg = avservo.preset("default", {"solver": {"duration": T, "output_dt": 0.01},
                                     "sampling": {"mode": "sampled", "controller_rate": 1.0 / TICK},
                                     "vision": {"rate": 1.0 / (FRAME_EVERY * TICK)}})
    # 1. the check: no friction, no noise, against avservo's own sampled loop
    mine = run_loop(cfg, T, friction=0.0, noise_px=0.0)
    ref = avservo.simulate(cfg)
    k = np.searchsorted(mine["t"], ref.t - 1e-9)         # the ticks at the output times
    dq = float(np.max(np.abs(mine["q"][k] - ref.q)))
    print(f"check against avservo.simulate (sampled, {T:g} s): max |q_here - q_avservo| = {dq:.2e} rad")
    assert dq < 1e-6, dq

    # 2. the run: unknown viscous friction and pixel noise
    run = run_loop(cfg, T, friction=2.0, noise_px=0.3, seed=1)
    e = np.linalg.norm(run["y_c"] - run["y_cd"], axis=1)
    last = run["t"] >= T - min(2.0, T / 2)
    summary = {"duration_s": T, "check_max_abs_dq_rad": dq, "friction_Nms_per_rad": 2.0, "noise_px": 0.3,
               "rms_e_c_last_px": float(np.sqrt(np.mean(e[last] ** 2))), "peak_e_c_px": float(e.max()),
               "peak_tau_Nm": np.abs(run["tau"]).max(axis=0).tolist(), "events": len(run["events"])}
    print(f"with friction 2 N m s/rad and 0.3 px noise: rms |e_c| {summary['rms_e_c_last_px']:.3g} px over the last "
          f"{min(2.0, T / 2):g} s, peak |tau| {max(summary['peak_tau_Nm']):.3g} N m, {summary['events']} supervisor events")
    atomic.savez(out / "external_plant.npz", **{k: v for k, v in run.items() if k != "events"})
    atomic.write_text(out / "external_plant.json", json.dumps(summary, indent=1))
    print(f"wrote {out}/external_plant.npz and external_plant.json")
    return summary


if __name__ == "__main__":
    main()
