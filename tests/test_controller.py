"""avservo.Controller driven from Python: an arm integrated by scipy at 1 kHz, against avservo's
own hybrid simulation of the same setup; and the class's contract (shapes, out=, errors, state,
events, reset)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import avservo
import reference_loop as R

REL = 1e-9


def _setup(duration=10.0, **over):
    # camera at 62.5 Hz: a frame every 16 controller ticks, exposed on a tick
    sec = {"sampling": {"mode": "sampled"}, "vision": {"rate": 62.5},
           "solver": {"duration": duration, "rtol": 1e-12, "atol": 1e-12, "output_dt": 0.01}}
    for k, v in over.items():
        sec.setdefault(k, {}).update(v)
    return avservo.preset("default", sec)


def _external_loop(cfg):
    """The user's loop: scipy integrates the arm (3) between 1 kHz ticks with tau held; the
    camera (1)-(2) is computed from the arm state every 16th tick."""
    d = cfg.model_dump()
    arm, cam = d["arm"], d["camera"]
    a = R.arm_parameters(**arm)
    K_p = R.camera_matrix(cam["f"], cam["Z"], cam["alpha_1"], cam["alpha_2"], cam["phi"])
    q0 = np.array(d["initial"]["q"])
    y_c0 = np.array(d["initial"]["y_cd"]) - K_p @ R.kinematics(q0, arm["l1"], arm["l2"])

    def f(t, x, tau):
        q, qd = x[:2], x[2:]
        qdd = np.linalg.solve(R.mass_matrix(q, a), tau - R.coriolis(q, qd, a) @ qd - R.gravity(q, a))
        return np.concatenate([qd, qdd])

    ctrl = avservo.Controller(cfg)
    x = np.concatenate([q0, d["initial"]["qdot"]])
    n = round(cfg.solver.duration * 1000)
    qs, taus = [], []
    out = np.empty(2)
    for k in range(n + 1):
        t = k / 1000
        y_c = K_p @ R.kinematics(x[:2], arm["l1"], arm["l2"]) + y_c0 if k % 16 == 0 else None
        tau = ctrl.step(t, x[:2], x[2:], y_c, out=out).copy()
        if k % 10 == 0:
            qs.append(x[:2].copy())
            taus.append(tau)
        if k < n:
            x = solve_ivp(f, (t, (k + 1) / 1000), x, method="DOP853", rtol=1e-12, atol=1e-12, args=(tau,)).y[:, -1]
    return np.array(qs), np.array(taus), ctrl


def test_controller_on_a_scipy_arm_matches_the_hybrid_simulation():
    cfg = _setup()
    res = avservo.simulate(cfg)
    q, tau, ctrl = _external_loop(cfg)
    assert q.shape == res.q.shape
    dq = np.max(np.abs(q - res.q)) / np.max(np.abs(res.q))
    dtau = np.max(np.abs(tau - res.tau)) / np.max(np.abs(res.tau))
    print(f"max relative difference over 10 s: q {dq:.2e}, tau {dtau:.2e}")
    assert dq <= REL and dtau <= REL, (dq, dtau)
    assert ctrl.events == [] and not ctrl.safe_stopped


def test_step_contract():
    ctrl = avservo.Controller(avservo.preset("default"))
    q, qd, y = np.array([-math.pi / 20, math.pi / 2]), np.zeros(2), np.array([400.3, 355.7])
    assert not ctrl.started and math.isnan(ctrl.state["a_hat"][0])
    tau = ctrl.step(0.0, q, qd, y)
    assert tau.shape == (2,) and tau.dtype == np.float64 and np.all(np.isfinite(tau))
    assert ctrl.started and ctrl.period == pytest.approx(1e-3)
    st = ctrl.state
    assert set(st) == {"a_hat", "x_r", "zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2", "y_cd", "ydot_cd"}
    assert st["a_hat"].shape == (5,) and np.allclose(st["y_cd"], y)
    # lists work as well as arrays; out= is written and returned
    out = np.zeros(2)
    r = ctrl.step(0.001, list(q), [0.0, 0.0], None, out=out)
    assert r is out and np.all(out != 0)
    # errors name the argument
    with pytest.raises(avservo.ConfigError, match="t = 0.001.*> the previous step"):
        ctrl.step(0.001, q, qd)
    with pytest.raises(avservo.ConfigError, match="q: expected shape \\(2,\\)"):
        ctrl.step(0.002, np.zeros(3), qd)
    with pytest.raises(avservo.ConfigError, match="out: expected shape"):
        ctrl.step(0.003, q, qd, None, out=np.zeros(3))
    with pytest.raises(avservo.ConfigError, match="vision.rate"):
        avservo.Controller(avservo.preset("default", {"vision": {"rate": -1.0}}))


def test_events_and_reset():
    cfg = avservo.preset("default", {"supervisor": {"hold_frames": 2}})
    ctrl = avservo.Controller(cfg)
    q, qd, y = np.array([-math.pi / 20, math.pi / 2]), np.array([0.2, 0.0]), np.array([400.3, 355.7])
    ctrl.step(0.0, q, qd, y)
    for k in range(1, 60):  # the camera goes dark at t = 0 (60 Hz, 2 frames held)
        tau = ctrl.step(k / 1000, q, qd, None)
    kinds = [e.kind for e in ctrl.events]
    assert kinds == ["frame_missing", "frame_missing", "frame_missing", "hold_expired", "safe_stop"]
    assert ctrl.safe_stopped and np.allclose(tau, -np.array(cfg.supervisor.stop_damping) * qd)
    assert ctrl.events[0].t == pytest.approx(0.017) and ctrl.events[0].value == 1
    ctrl.reset()
    assert ctrl.events == [] and not ctrl.safe_stopped and not ctrl.started
    ctrl.step(0.0, q, qd, y)
    assert ctrl.started


def test_the_api_doc_example_runs(capsys):
    """The external-plant loop of docs/api.md, executed as written."""
    import re
    from pathlib import Path

    doc = (Path(__file__).parent.parent / "docs" / "api.md").read_text()
    sec = doc[doc.index("A loop that drives an external plant"):]
    code = re.search(r"```python\n(.*?)```", sec, re.S).group(1)
    exec(compile(code, "docs/api.md", "exec"), {})
    out = capsys.readouterr().out
    e = [float(v) for v in re.search(r"e_c = \[(.*?)\]", out).group(1).split()]
    assert max(abs(v) for v in e) < 10.0, out   # tracking after 2 s, no events
    assert "events: []" in out


class ScipyArm:
    """A plant in Python for simulate(plant=...): the arm (3) by scipy, written from the paper."""

    def __init__(self, cfg):
        d = cfg.model_dump()
        self.a = R.arm_parameters(**d["arm"])
        self.x = np.concatenate([d["initial"]["q"], d["initial"]["qdot"]])
        self.t = 0.0
        self.calls = 0

    def _f(self, t, x, tau):
        q, qd = x[:2], x[2:]
        qdd = np.linalg.solve(R.mass_matrix(q, self.a), tau - R.coriolis(q, qd, self.a) @ qd - R.gravity(q, self.a))
        return np.concatenate([qd, qdd])

    def state(self):
        return self.x

    def advance(self, t1, tau, t_out):
        self.calls += 1
        s = solve_ivp(self._f, (self.t, t1), self.x, method="DOP853", rtol=1e-12, atol=1e-12, args=(np.array(tau),),
                      dense_output=True)
        self.t, self.x = t1, s.y[:, -1]
        inside = s.sol(t_out).T if len(t_out) else np.empty((0, 4))
        return np.vstack([inside, self.x])


def test_a_python_plant_in_the_core_loop_matches_the_built_in_arm():
    cfg = _setup(2.0, vision={"rate": 250.0, "noise_std": 0.2, "latency": 0.002})
    plant = ScipyArm(cfg)
    a = avservo.simulate(cfg)
    b = avservo.simulate(cfg, plant=plant)
    assert plant.calls == a.ticks - 1  # one segment between consecutive events (all on ticks here)
    dq = np.max(np.abs(a.q - b.q)) / np.max(np.abs(a.q))
    print(f"built-in arm vs scipy plant in the core loop, 2 s: max relative q difference {dq:.2e}")
    assert dq < 1e-9, dq
    assert np.array_equal(a.frames["noise"], b.frames["noise"])


def test_a_python_plant_errors_and_lost_features_are_reported():
    cfg = _setup(1.0)

    class Broken(ScipyArm):
        def advance(self, t1, tau, t_out):
            if t1 > 0.5:
                raise RuntimeError("motor driver fault")
            return super().advance(t1, tau, t_out)

    with pytest.raises(RuntimeError, match="motor driver fault"):
        avservo.simulate(cfg, plant=Broken(cfg))

    K_p = avservo.camera_matrix(cfg.camera)
    l1, l2 = cfg.arm.l1, cfg.arm.l2
    y_c0 = np.array(cfg.initial.y_cd) - K_p @ R.kinematics(np.array(cfg.initial.q), l1, l2)

    class Blind(ScipyArm):
        def image(self, t, q):  # its own camera; the detector loses the marker after 0.2 s
            return None if t > 0.2 else K_p @ R.kinematics(q, l1, l2) + y_c0

    res = avservo.simulate(avservo.with_overrides(cfg, {"supervisor": {"hold_frames": 3}}), plant=Blind(cfg))
    kinds = [e.kind for e in res.events]
    assert kinds.count("frame_invalid") >= 3 and "safe_stop" in kinds, kinds
    t_stop = next(e.t for e in res.events if e.kind == "safe_stop")
    assert 0.2 < t_stop < 0.2 + 5 / 62.5
    with pytest.raises(avservo.ConfigError, match="no method state"):
        avservo.simulate(cfg, plant=object())


def test_arm_open_loop_matches_scipy_on_the_paper_arm():
    cfg = avservo.preset("default", {"solver": {"rtol": 1e-12, "atol": 1e-12}})
    tk = np.linspace(0.0, 2.0, 201)
    tau = np.column_stack([30 * np.sin(3 * tk[:-1]), 2 * np.cos(5 * tk[:-1])])
    t_out = np.linspace(0.0025, 1.9975, 40)  # between knots
    x = avservo.arm_open_loop(cfg, tk, tau, t_out)
    plant = ScipyArm(cfg)
    ref = []
    for k in range(200):
        inside = t_out[(t_out > tk[k]) & (t_out < tk[k + 1])]
        ref.extend(plant.advance(tk[k + 1], tau[k], inside)[:-1])
    assert np.max(np.abs(x - np.array(ref))) < 1e-9
    with pytest.raises(avservo.ConfigError, match="tau"):
        avservo.arm_open_loop(cfg, tk, tau[:-1], t_out)
