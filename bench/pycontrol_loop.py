"""The avservo closed loop (docs/choices.md) built as a python-control 0.10 block diagram.

This is the benchmark's "control engineer" contender: one `control.nlsys` block per box of the
paper's Fig. 1, joined by `control.interconnect` (implicit connection by signal name) and run with
`control.input_output_response(..., solve_ivp_method="RK45")`. It does not import avservo.

Blocks (state; inputs -> outputs). Outputs depend only on the block's own state where possible,
so python-control's output fixed-point iteration resolves without algebraic loops:
  reference  (none; t -> r)                         eq. (48)-(49)
  refmodel   (y_cd, ydot_cd; r -> y_cd)             eq. (18), a `control.ss` block
  arm        (q, qdot; tau -> q, qdot, y_c)         eq. (3), (46)-(47), camera (1)-(2)
  mrac       (zeta_y, zeta_v, omega_f, theta_1, theta_2; y_c, y_cd, r -> v)   Table 1, (24), (28), (39)-(43)
  cascade    (x_r; v, q, qdot -> qdot_r, qddot_r)   Sec. 6 joint-space form of (14)
  slotine_li (a_hat; q, qdot, qdot_r, qddot_r -> tau)   eq. (8)-(10)
Feedthrough depth: mrac (1) -> cascade (2) -> slotine_li (3) -> arm (state only).
"""

from __future__ import annotations

import copy
import math
from typing import Any

import control as ct
import numpy as np

# Paper preset values (docs/api.md); used when no avservo config is given.
PAPER: dict[str, Any] = {
    "camera": {"f": 0.008, "Z": -0.632, "alpha_1": 72727.0, "alpha_2": 72727.0, "phi": 1.0,
               "y_c0": None},
    "arm": {"m1": 23.902, "m2": 3.88, "l1": 0.45, "l2": 0.55, "lc1": 0.091, "lc2": 0.048,
            "I1": 1.266, "I2": 0.093, "g": 9.8},
    "control": {"K_D": (200.0, 20.0), "lambda_": 10.0, "Gamma": (20.0,) * 5, "lambda_c": 10.0,
                "lambda_0": 10.0, "gamma_1": 10.0, "gamma_2": 10.0, "sgn_d": None,
                "cascade": "consistent"},
    "reference": {"kind": "paper", "w_r": 1.0, "c1": 50.0, "c2": 300.0, "c3": 200.0,
                  "c4": 50.0, "c5": 1.6},
    "initial": {"q": (-math.pi / 20, math.pi / 2), "qdot": (0.0, 0.0), "y_cd": (400.3, 355.7),
                "ydot_cd": (0.0, 0.0), "theta_1": (1e-3, 0.0, 0.0), "theta_2": (0.0, -1e-3),
                "a_hat": None, "a_hat_ratio": 0.9, "filters": "zero"},
}

STATE_ORDER = ("q", "qdot", "a_hat", "x_r", "zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2",
               "y_cd", "ydot_cd")  # docs/choices.md layout


def _names(base: str, n: int) -> list[str]:
    return [f"{base}[{i}]" for i in range(n)]


def as_dict(cfg: Any = None, overrides: dict | None = None) -> dict:
    """Nested config dict from an avservo Config, a dict, or None (= PAPER); overrides merged in."""
    if cfg is None:
        d = copy.deepcopy(PAPER)
    elif hasattr(cfg, "model_dump"):
        d = cfg.model_dump()
    else:
        d = copy.deepcopy(dict(cfg))
    for sec, vals in (overrides or {}).items():
        d.setdefault(sec, {}).update(vals)
    return d


# ---------------------------------------------------------------- model pieces (paper Sec. 2, 6)

def camera_matrix(cam: dict) -> np.ndarray:
    """K_p, eq. (2)."""
    c, s = math.cos(cam["phi"]), math.sin(cam["phi"])
    return (cam["f"] / cam["Z"]) * np.array([[-cam["alpha_1"], 0.0], [0.0, cam["alpha_2"]]]) \
        @ np.array([[c, s], [-s, c]])


def arm_parameters(arm: dict) -> np.ndarray:
    """a_1..a_5, Sec. 6."""
    m1, m2, l1, lc1, lc2 = arm["m1"], arm["m2"], arm["l1"], arm["lc1"], arm["lc2"]
    return np.array([
        arm["I1"] + m1 * lc1**2 + arm["I2"] + m2 * lc2**2 + m2 * l1**2,
        m2 * l1 * lc2,
        arm["I2"] + m2 * lc2**2,
        arm["g"] * (m1 * lc1 + m2 * l1),
        arm["g"] * m2 * lc2,
    ])


def kinematics(q, l1, l2):
    """y = k(q), eq. (46)-(47), and J = dk/dq."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c12, s12 = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
    y = np.array([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
    J = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    return y, J


def jacobian_dot(q, qdot, l1, l2):
    """dJ/dt along (q, qdot)."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c12, s12 = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
    w12 = qdot[0] + qdot[1]
    return np.array([[-l1 * c1 * qdot[0] - l2 * c12 * w12, -l2 * c12 * w12],
                     [-l1 * s1 * qdot[0] - l2 * s12 * w12, -l2 * s12 * w12]])


def regressor(q, qdot, qdot_r, qddot_r):
    """Y with Y a = M(q) qddot_r + C(q, qdot) qdot_r + g(q) (Sec. 6 M, C, g)."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    s1, s12 = math.sin(q[0]), math.sin(q[0] + q[1])
    return np.array([
        [qddot_r[0],
         2 * c2 * qddot_r[0] + c2 * qddot_r[1]
         - s2 * (qdot[1] * qdot_r[0] + (qdot[0] + qdot[1]) * qdot_r[1]),
         qddot_r[1], s1, s12],
        [0.0, c2 * qddot_r[0] + s2 * qdot[0] * qdot_r[0], qddot_r[0] + qddot_r[1], 0.0, s12],
    ])


def solve2(A, b):
    """A^{-1} b for a 2x2 A (Cramer). Returns zeros if A is exactly singular: python-control's
    first output pass evaluates every block with all-zero inputs (q = 0 is singular for J); the
    converged pass then uses the true signals."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    if det == 0.0:
        return np.zeros(2)
    return np.array([A[1, 1] * b[0] - A[0, 1] * b[1], A[0, 0] * b[1] - A[1, 0] * b[0]]) / det


def reference_function(ref: dict):
    """r(t) as a function of t; eq. (48)-(49) for kind "paper"."""
    kind = ref["kind"]
    if kind == "paper":
        w, c1, c2, c3, c4, c5 = (ref[k] for k in ("w_r", "c1", "c2", "c3", "c4", "c5"))
        return lambda t: np.array([
            c1 * math.sin(w * t) + c2 + c4 * math.sin(1.5 * w * t),
            c1 * math.sin(w * t + c5) + c3 + c4 * math.sin(1.5 * w * t + c5)])
    if kind == "constant":
        val = np.array(ref["value"], dtype=float)
        return lambda t: val.copy()
    if kind == "sinusoids":
        off = np.array(ref["offset"], dtype=float)
        terms = [(np.array(tm["amplitude"], float), tm["omega"], np.array(tm["phase"], float))
                 for tm in ref["terms"]]
        return lambda t: off + sum((A * np.sin(w * t + p) for A, w, p in terms), np.zeros(2))
    if kind == "sampled":
        ts, vals = np.asarray(ref["t"], float), np.asarray(ref["values"], float)
        return lambda t: np.array([np.interp(t, ts, vals[:, 0]), np.interp(t, ts, vals[:, 1])])
    raise ValueError(f"reference.kind: unknown kind {kind!r}")


def sgn_d_of(K_p: np.ndarray) -> np.ndarray:
    """sgn(d_1), sgn(d_2) from K_p's leading principal minors: d_1 = D1, d_2 = D2/D1."""
    D1, D2 = K_p[0, 0], np.linalg.det(K_p)
    return np.array([np.sign(D1), np.sign(D2 / D1)])


# ---------------------------------------------------------------- update / output functions
# Signature updfcn(t, x, u, params) / outfcn(t, x, u, params), as python-control documents.

def _reference_out(t, x, u, params):
    return params["r_of_t"](t)


def _arm_upd(t, x, u, params):
    """Eq. (3), joint space: M(q) qddot + C(q, qdot) qdot + g(q) = tau."""
    a = params["a"]
    q1, q2, qd1, qd2 = x
    c2, s2 = math.cos(q2), math.sin(q2)
    h2 = a[1] * s2
    M = np.array([[a[0] + 2 * a[1] * c2, a[2] + a[1] * c2], [a[2] + a[1] * c2, a[2]]])
    Cqd = np.array([-h2 * qd2 * qd1 - h2 * (qd1 + qd2) * qd2, h2 * qd1 * qd1])
    g = np.array([a[3] * math.sin(q1) + a[4] * math.sin(q1 + q2), a[4] * math.sin(q1 + q2)])
    qddot = solve2(M, u - Cqd - g)
    return np.array([qd1, qd2, qddot[0], qddot[1]])


def _arm_out(t, x, u, params):
    """q, qdot and the camera image y_c = K_p k(q) + y_c0, eq. (1); state only."""
    y, _ = kinematics(x[:2], params["l1"], params["l2"])
    return np.concatenate((x, params["K_p"] @ y + params["y_c0"]))


def _mrac_signals(t, x, u, params):
    """Table 1 in the order of docs/choices.md step 3. Returns (v, dtheta_1, dtheta_2, omega)."""
    lc, l0 = params["lambda_c"], params["lambda_0"]
    zeta_y, zeta_v, omega_f = x[0:2], x[2:4], x[4:6]
    theta_1, theta_2 = x[6:9], x[9:11]
    y_c, y_cd, r = u[0:2], u[2:4], u[4:6]
    e_c = y_c - y_cd
    omega = 2 * lc * l0**2 * zeta_y - (lc**2 + 2 * lc * l0) * y_c + lc**2 * r   # (24)
    psi_2 = omega_f                                                               # (39)
    v_hat_f2 = theta_2 @ psi_2                                                    # (40)
    psi_1 = np.array([omega_f[0], omega_f[1], v_hat_f2])
    dtheta_2 = -params["gamma_2"] * params["sgn_d"][1] * e_c[1] * psi_2           # (41)
    v_hat_2 = dtheta_2 @ psi_2 + theta_2 @ omega                                  # (42)
    omega_1 = np.array([omega[0], omega[1], v_hat_2])                             # (43)
    dtheta_1 = -params["gamma_1"] * params["sgn_d"][0] * e_c[0] * psi_1
    v_hat_1 = dtheta_1 @ psi_1 + theta_1 @ omega_1
    v = np.array([v_hat_1, v_hat_2]) - 2 * lc * zeta_v                            # (28)
    return v, dtheta_1, dtheta_2, omega


def _mrac_upd(t, x, u, params):
    lc, l0 = params["lambda_c"], params["lambda_0"]
    v, dtheta_1, dtheta_2, omega = _mrac_signals(t, x, u, params)
    return np.concatenate((-l0 * x[0:2] + u[0:2],        # zeta_y = Lambda^{-1} y_c
                           -l0 * x[2:4] + v,             # zeta_v = Lambda^{-1} v
                           -lc * x[4:6] + omega,         # omega_f = L^{-1} omega, (31)
                           dtheta_1, dtheta_2))


def _mrac_out(t, x, u, params):
    return _mrac_signals(t, x, u, params)[0]


def _cascade_signals(t, x, u, params):
    """x_r = J qdot_r; qdot_r = J^{-1} x_r; sigma = qdot - qdot_r; dx_r = v + lambda J sigma
    (consistent) or v + lambda sigma (literal); qddot_r = J^{-1} (dx_r - Jdot qdot_r)."""
    v, q, qdot = u[0:2], u[2:4], u[4:6]
    _, J = kinematics(q, params["l1"], params["l2"])
    qdot_r = solve2(J, x)
    sigma = qdot - qdot_r
    if params["literal"]:
        dx_r = v + params["lambda_"] * sigma
    else:
        dx_r = v + params["lambda_"] * (J @ sigma)
    Jdot = jacobian_dot(q, qdot, params["l1"], params["l2"])
    qddot_r = solve2(J, dx_r - Jdot @ qdot_r)
    return dx_r, qdot_r, qddot_r


def _cascade_upd(t, x, u, params):
    return _cascade_signals(t, x, u, params)[0]


def _cascade_out(t, x, u, params):
    _, qdot_r, qddot_r = _cascade_signals(t, x, u, params)
    return np.concatenate((qdot_r, qddot_r))


def _slotine_li_upd(t, x, u, params):
    """da_hat = -Gamma Y' sigma, eq. (10)."""
    q, qdot, qdot_r, qddot_r = u[0:2], u[2:4], u[4:6], u[6:8]
    Y = regressor(q, qdot, qdot_r, qddot_r)
    return -params["Gamma"] * (Y.T @ (qdot - qdot_r))


def _slotine_li_out(t, x, u, params):
    """tau = Y a_hat - K_D sigma, eq. (9) in joint space."""
    q, qdot, qdot_r, qddot_r = u[0:2], u[2:4], u[4:6], u[6:8]
    Y = regressor(q, qdot, qdot_r, qddot_r)
    return Y @ x - params["K_D"] * (qdot - qdot_r)


# ---------------------------------------------------------------- building the diagram

def build(cfg: Any = None, overrides: dict | None = None):
    """Return (closed-loop InterconnectedSystem, initial state x0 in the system's state order,
    info dict with K_p, a, y_c0, sgn_d)."""
    d = as_dict(cfg, overrides)
    cam, arm, ctl, ini = d["camera"], d["arm"], d["control"], d["initial"]
    K_p = camera_matrix(cam)
    a = arm_parameters(arm)
    l1, l2 = arm["l1"], arm["l2"]
    lc, l0 = ctl["lambda_c"], ctl["lambda_0"]
    sgn_d = np.array(ctl["sgn_d"], float) if ctl.get("sgn_d") is not None else sgn_d_of(K_p)
    r_of_t = reference_function(d["reference"])

    q0, qdot0 = np.array(ini["q"], float), np.array(ini["qdot"], float)
    y_cd0 = np.array(ini["y_cd"], float)
    y0, J0 = kinematics(q0, l1, l2)
    y_c0 = (np.array(cam["y_c0"], float) if cam.get("y_c0") is not None
            else y_cd0 - K_p @ y0)
    a_hat0 = (np.array(ini["a_hat"], float) if ini.get("a_hat") is not None
              else ini["a_hat_ratio"] * a)

    reference = ct.nlsys(None, _reference_out, inputs=0, outputs=_names("r", 2),
                         name="reference", params={"r_of_t": r_of_t})
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    refmodel = ct.ss(np.block([[Z2, I2], [-lc**2 * I2, -2 * lc * I2]]),
                     np.vstack((Z2, lc**2 * I2)), np.hstack((I2, Z2)), Z2,
                     inputs=_names("r", 2), outputs=_names("y_cd", 2),
                     states=_names("y_cd", 2) + _names("ydot_cd", 2), name="refmodel")
    arm_sys = ct.nlsys(_arm_upd, _arm_out, inputs=_names("tau", 2),
                       outputs=_names("q", 2) + _names("qdot", 2) + _names("y_c", 2),
                       states=_names("q", 2) + _names("qdot", 2), name="arm",
                       params={"a": a, "l1": l1, "l2": l2, "K_p": K_p, "y_c0": y_c0})
    mrac = ct.nlsys(_mrac_upd, _mrac_out,
                    inputs=_names("y_c", 2) + _names("y_cd", 2) + _names("r", 2),
                    outputs=_names("v", 2),
                    states=(_names("zeta_y", 2) + _names("zeta_v", 2) + _names("omega_f", 2)
                            + _names("theta_1", 3) + _names("theta_2", 2)),
                    name="mrac",
                    params={"lambda_c": lc, "lambda_0": l0, "gamma_1": ctl["gamma_1"],
                            "gamma_2": ctl["gamma_2"], "sgn_d": sgn_d})
    cascade = ct.nlsys(_cascade_upd, _cascade_out,
                       inputs=_names("v", 2) + _names("q", 2) + _names("qdot", 2),
                       outputs=_names("qdot_r", 2) + _names("qddot_r", 2),
                       states=_names("x_r", 2), name="cascade",
                       params={"l1": l1, "l2": l2, "lambda_": ctl["lambda_"],
                               "literal": ctl.get("cascade", "consistent") == "literal"})
    slotine_li = ct.nlsys(_slotine_li_upd, _slotine_li_out,
                          inputs=(_names("q", 2) + _names("qdot", 2) + _names("qdot_r", 2)
                                  + _names("qddot_r", 2)),
                          outputs=_names("tau", 2), states=_names("a_hat", 5), name="slotine_li",
                          params={"K_D": np.array(ctl["K_D"], float),
                                  "Gamma": np.array(ctl["Gamma"], float)})

    loop = ct.interconnect(
        [reference, refmodel, arm_sys, mrac, cascade, slotine_li],
        inputs=[],
        outputs=(_names("q", 2) + _names("qdot", 2) + _names("y_c", 2) + _names("y_cd", 2)
                 + _names("tau", 2) + _names("v", 2)),
        name="avservo_loop")

    # Initial state (docs/choices.md), by block.
    zeta_y0 = np.zeros(2)
    omega_f0 = np.zeros(2)
    x_r0 = np.zeros(2)
    if ini["filters"] == "steady_state":
        # loop at rest before t = 0, reference model resting at r(0-) = y_cd(0) (docs/choices.md)
        y_c_init = K_p @ y0 + y_c0
        zeta_y0 = y_c_init / l0
        omega0 = 2 * lc * l0**2 * zeta_y0 - (lc**2 + 2 * lc * l0) * y_c_init + lc**2 * y_cd0
        omega_f0 = omega0 / lc
        x_r0 = J0 @ qdot0
    blocks = {
        "refmodel": np.concatenate((y_cd0, np.array(ini["ydot_cd"], float))),
        "arm": np.concatenate((q0, qdot0)),
        "mrac": np.concatenate((zeta_y0, np.zeros(2), omega_f0, np.array(ini["theta_1"], float),
                                np.array(ini["theta_2"], float))),
        "cascade": x_r0,
        "slotine_li": a_hat0,
    }
    x0 = np.concatenate([blocks[s.name] for s in loop.syslist if s.nstates])
    info = {"K_p": K_p, "a": a, "y_c0": y_c0, "sgn_d": sgn_d}
    return loop, x0, info


def simulate(cfg: Any = None, overrides: dict | None = None, *, duration: float = 2.0,
             t_eval=None, output_dt: float = 0.01, rtol: float = 1e-8, atol: float = 1e-8,
             method: str = "RK45"):
    """Run the diagram with control.input_output_response. Returns a dict of named arrays:
    t, q, qdot, y_c, y_cd, e_c, tau, v ((N, k)), x (dict of states by docs/choices.md name),
    n_rhs (closed-loop right-hand-side evaluations) and the raw TimeResponseData."""
    loop, x0, info = build(cfg, overrides)
    n_rhs = [0]
    rhs = loop._rhs

    def counted_rhs(t, x, u):  # counts solver calls; one integer add per call
        n_rhs[0] += 1
        return rhs(t, x, u)

    loop._rhs = counted_rhs
    if t_eval is None:
        n = int(round(duration / output_dt))
        t_eval = np.linspace(0.0, n * output_dt, n + 1)
    t_eval = np.asarray(t_eval, float)
    resp = ct.input_output_response(
        loop, timepts=t_eval, initial_state=x0, solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": atol})
    y = resp.outputs  # (noutputs, N)
    out = {"t": resp.time, "q": y[0:2].T, "qdot": y[2:4].T, "y_c": y[4:6].T, "y_cd": y[6:8].T,
           "tau": y[8:10].T, "v": y[10:12].T}
    out["e_c"] = out["y_c"] - out["y_cd"]
    base = [lab.split("[")[0] for sub in loop.syslist for lab in sub.state_labels]
    out["x"] = {name: resp.states[[i for i, b in enumerate(base) if b == name]].T
                for name in STATE_ORDER}
    out["n_rhs"] = n_rhs[0]
    out["info"] = info
    out["response"] = resp
    return out


def output_passes_per_rhs(cfg: Any = None) -> int:
    """How many times python-control calls each block's output function per closed-loop RHS
    (its fixed-point resolution of the block outputs)."""
    loop, x0, _ = build(cfg)
    arm = next(s for s in loop.syslist if s.name == "arm")
    calls = [0]
    out = arm._out

    def counted(t, x, u):
        calls[0] += 1
        return out(t, x, u)

    arm._out = counted
    loop._rhs(0.0, x0, np.zeros(0))
    return calls[0]


def check_against_reference(duration: float = 2.0, tol: float = 1e-10) -> dict[str, float]:
    """Max relative difference (max|a - b| / max|b|) to tests/reference_loop.py on the benchmark's
    paper run (gamma_1 = gamma_2 = 1e-5, steady-state filters)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    import reference_loop as rl

    d = rl.paper_config_dict(control={"gamma_1": 1e-5, "gamma_2": 1e-5},
                             initial={"filters": "steady_state"},
                             solver={"duration": duration, "output_dt": 0.01})
    ref = rl.simulate_reference(rl.params_from_config_dict(d), rtol=tol, atol=tol)
    pc = simulate(d, duration=duration, output_dt=0.01, rtol=tol, atol=tol)
    X = ref["x"]  # reference columns follow docs/choices.md, as STATE_ORDER does
    X_pc = np.hstack([pc["x"][k] for k in STATE_ORDER])
    rel = {"all 26 states": float(np.max(np.abs(X_pc - X) / np.max(np.abs(X), axis=0)))}
    rel.update({k: float(np.max(np.abs(pc["x"][k] - ref[k])) / np.max(np.abs(ref[k])))
                for k in ("q", "qdot", "a_hat", "x_r", "theta_1", "theta_2")})
    rel.update({k: float(np.max(np.abs(pc[k] - ref[k])) / np.max(np.abs(ref[k])))
                for k in ("e_c", "tau", "v")})
    rel["n_rhs python-control"], rel["n_rhs reference"] = pc["n_rhs"], ref["nfev"]
    return rel


if __name__ == "__main__":
    for k, v in check_against_reference().items():
        print(f"{k:22s} {v:.3g}")
