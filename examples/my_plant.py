"""Your own plant in avservo's sampled loop: ``avservo.simulate(cfg, plant=MyArm(cfg))``.

``MyArm`` is an ``avservo.Plant``: the two-link arm (3) with viscous joint friction the controller does not
know, integrated by its own fixed-step RK4. ``CameraArm`` is an ``avservo.CameraPlant``: the same arm with its
own camera, the affine camera (1) with pixel noise. avservo's loop runs the controller at 1 kHz, the camera at
``vision.rate`` and the supervisor, and calls the plant between events with the torque held.

First, with no friction, MyArm in the loop is checked against avservo's built-in arm (the same loop): the
joint angles agree to the integrators' accuracy. Writes the signals of the run with friction and noise (npz)
and a JSON summary.

    python examples/my_plant.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np

import avservo
from avservo import atomic


class MyArm:
    """The arm (3) with viscous friction ``b`` [N m s/rad], by RK4 with steps of at most ``h`` [s]."""

    def __init__(self, cfg: avservo.Config, friction: float = 0.0, h: float = 1e-3) -> None:
        self.cfg, self.b, self.h = cfg, friction, h
        self.x = np.r_[cfg.initial.q, cfg.initial.qdot].astype(float)   # [q1, q2, qdot1, qdot2]
        self.t = 0.0

    def state(self) -> np.ndarray:
        """[q1, q2, qdot1, qdot2] now."""
        return self.x.copy()

    def advance(self, t1: float, tau: np.ndarray, t_out: np.ndarray) -> np.ndarray:
        """Integrate to t1 with tau held; the states at the times t_out and at t1, shape (len(t_out) + 1, 4)."""
        rows = []
        for t in [*t_out, t1]:
            self._step_to(float(t), np.asarray(tau, dtype=float))
            rows.append(self.x.copy())
        return np.array(rows)

    def _f(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:   # M(q) qdd + C(q, qd) qd + g(q) + b qd = tau
        m = avservo.arm_matrices(self.cfg.arm, x[:2], x[2:])
        return np.r_[x[2:], np.linalg.solve(m["M"], tau - m["C"] @ x[2:] - m["g"] - self.b * x[2:])]

    def _step_to(self, t: float, tau: np.ndarray) -> None:
        if t <= self.t:
            return
        n = max(1, math.ceil((t - self.t) / self.h - 1e-9))   # equal steps that land exactly on t
        h, x = (t - self.t) / n, self.x
        for _ in range(n):
            k1 = self._f(x, tau)
            k2 = self._f(x + 0.5 * h * k1, tau)
            k3 = self._f(x + 0.5 * h * k2, tau)
            k4 = self._f(x + h * k3, tau)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.x, self.t = x, t


class CameraArm(MyArm):
    """MyArm with its own camera: y_c = K_p k(q) + y_c0 (1) plus Gaussian pixel noise of ``noise_px``."""

    def __init__(self, cfg: avservo.Config, noise_px: float = 0.3, seed: int = 0, **kw: float) -> None:
        super().__init__(cfg, **kw)
        self.K_p = avservo.camera_matrix(cfg.camera)    # the true camera, unknown to the controller
        self.y_c0 = avservo.resolved_y_c0(cfg)
        self.noise, self.rng = noise_px, np.random.default_rng(seed)

    def image(self, t: float, q: np.ndarray) -> list[float] | None:
        """The detected image point [px] at the exposure time t, or None when the feature is lost."""
        y = self.K_p @ avservo.forward_kinematics(self.cfg.arm, q) + self.y_c0
        return (y + self.noise * self.rng.standard_normal(2)).tolist()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a short run (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)
    T = 1.0 if args.quick else 5.0
    cfg = avservo.preset("default", {"solver.duration": T, "sampling.mode": "sampled", "vision.rate": 62.5})
    assert isinstance(MyArm(cfg), avservo.Plant) and isinstance(CameraArm(cfg), avservo.CameraPlant)

    # 1. the check: no friction, the analytic camera, against avservo's built-in arm in the same loop
    ref = avservo.simulate(cfg)
    mine = avservo.simulate(cfg, plant=MyArm(cfg))
    dq = float(np.max(np.abs(mine.q - ref.q)))
    print(f"check against the built-in arm (sampled, {T:g} s): max |q_mine - q_avservo| = {dq:.2e} rad")
    assert dq < 1e-9, dq

    # 2. the run: unknown viscous friction, the plant's own noisy camera
    res = avservo.simulate(cfg, plant=CameraArm(cfg, friction=2.0, noise_px=0.3, seed=1))
    e = np.linalg.norm(res.e_c, axis=1)
    last = res.t >= T - min(2.0, T / 2)
    summary = {"duration_s": T, "check_max_abs_dq_rad": dq, "friction_Nms_per_rad": 2.0, "noise_px": 0.3,
               "completed": res.completed, "rms_e_c_last_px": float(np.sqrt(np.mean(e[last] ** 2))),
               "peak_tau_Nm": float(np.abs(res.tau).max()), "events": len(res.events)}
    print(f"with friction 2 N m s/rad and its own 0.3 px camera: rms |e_c| {summary['rms_e_c_last_px']:.3g} px over "
          f"the last {min(2.0, T / 2):g} s, peak |tau| {summary['peak_tau_Nm']:.3g} N m, {summary['events']} events")
    res.save(out / "my_plant.npz")
    atomic.write_text(out / "my_plant.json", json.dumps(summary, indent=1))
    print(f"wrote {out}/my_plant.npz and my_plant.json")
    return summary


if __name__ == "__main__":
    main()
