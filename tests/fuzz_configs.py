"""Random and mutated configs for tests/test_fuzz.py (run in a subprocess there, so a hang or an
abort is seen as such). `python tests/fuzz_configs.py SEED N` runs N random configs and the
mutated bad inputs, and prints one JSON summary line."""
from __future__ import annotations

import json
import math
import sys
import traceback

import numpy as np

import avservo
from avservo import _core

KINDS = ("paper", "kelly", "ibvs", "broyden", "adaptive_jacobian")


def _log(rng, lo, hi):
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def random_overrides(rng) -> dict:
    """A config drawn over (and a little beyond) the valid ranges; short runs."""
    sampled = rng.random() < 0.6
    kind = str(rng.choice(KINDS)) if sampled and rng.random() < 0.6 else "paper"
    o: dict = {
        "camera": {"f": _log(rng, 1e-3, 0.1), "Z": float(rng.choice([-1, 1])) * _log(rng, 0.1, 10.0),
                   "alpha_1": _log(rng, 1e3, 1e6), "alpha_2": _log(rng, 1e3, 1e6), "phi": float(rng.uniform(-1.5, 1.5))},
        "arm": {k: _log(rng, 0.3, 3.0) * v for k, v in
                {"m1": 23.902, "m2": 3.88, "l1": 0.45, "l2": 0.55, "lc1": 0.091, "lc2": 0.048, "I1": 1.266, "I2": 0.093}.items()},
        "control": {"K_D": [_log(rng, 1.0, 1e3), _log(rng, 0.1, 1e2)], "lambda_": _log(rng, 0.1, 100.0),
                    "gamma_1": _log(rng, 1e-9, 1e-4), "gamma_2": _log(rng, 1e-9, 1e-4),
                    "lambda_c": _log(rng, 0.5, 50.0), "lambda_0": _log(rng, 0.5, 50.0),
                    "cascade": str(rng.choice(["consistent", "literal"])), "motion": str(rng.choice(["joint", "cartesian"]))},
        "initial": {"q": [float(rng.uniform(-3, 3)), float(rng.uniform(0.2, 2.9)) * float(rng.choice([-1, 1]))],
                    "qdot": [float(rng.normal(0, 0.5)), float(rng.normal(0, 0.5))],
                    "a_hat_ratio": float(rng.uniform(0.3, 2.0)), "filters": str(rng.choice(["zero", "steady_state"]))},
        "solver": {"duration": float(rng.uniform(0.02, 0.3)), "rtol": _log(rng, 1e-10, 1e-3), "atol": _log(rng, 1e-10, 1e-3),
                   "output_dt": _log(rng, 1e-3, 0.05), "max_steps": int(rng.integers(1, 20_000))},
        "sampling": {"mode": "sampled" if sampled else "continuous", "controller_rate": _log(rng, 50.0, 5e3),
                     "vs_update": str(rng.choice(["on_frame", "every_tick"])), "seed": int(rng.integers(0, 2**63))},
        "vision": {"rate": _log(rng, 5.0, 1e3), "latency": float(rng.uniform(0, 0.05)), "noise_std": float(rng.exponential(1.0)),
                   "quantization": float(rng.choice([0.0, 0.5, 1.0])), "drop_rate": float(rng.uniform(0, 0.5)),
                   "drop_model": str(rng.choice(["bernoulli", "gilbert"])), "burst_length": float(rng.uniform(1, 20)),
                   "outlier_rate": float(rng.uniform(0, 0.1)), "outlier_std": float(rng.uniform(0, 200))},
        "encoder": {"counts_per_rev": int(rng.choice([0, 4096, 1 << 20])), "velocity": str(rng.choice(["exact", "difference"])),
                    "velocity_cutoff": float(rng.choice([0.0, 20.0, 200.0]))},
        "supervisor": {"hold_frames": int(rng.integers(0, 30)), "sin_q2_min": float(rng.uniform(0, 0.2)),
                       "freeze_on_saturation": bool(rng.random() < 0.5)},
        "controller": {"kind": kind},
        "calibration": {"scale_error": float(rng.uniform(-0.5, 0.5)), "phi_error": float(rng.uniform(-0.2, 0.2))},
    }
    if rng.random() < 0.5:
        o["actuator"] = {"tau_max": [_log(rng, 1.0, 500.0)] * 2, "tau_rate_max": [_log(rng, 10.0, 1e5)] * 2}
    if kind == "paper" and rng.random() < 0.4:
        o["robust"] = {"leakage": str(rng.choice(["sigma", "e1"])), "sigma_theta": _log(rng, 1e-3, 1.0),
                       "sigma_a": _log(rng, 1e-3, 1.0), "dead_zone_e": float(rng.uniform(0, 3)),
                       "dead_zone_sigma": float(rng.uniform(0, 0.1))}
    r = rng.random()
    if r < 0.25:
        o["reference"] = {"kind": "constant", "value": [float(rng.uniform(0, 800)), float(rng.uniform(0, 800))]}
    elif r < 0.4:
        o["reference"] = {"kind": "sinusoids", "offset": [300.0, 200.0],
                          "terms": [{"amplitude": [float(rng.uniform(0, 100))] * 2, "omega": _log(rng, 0.1, 20.0), "phase": [0.0, 1.0]}]}
    return o


BAD_VALUES = (float("nan"), float("inf"), -float("inf"), -1.0, 0.0, 1e308, -1e308, True, "x", None, [], [1.0], [1.0, 2.0, 3.0], {"a": 1})


def leaves(d: dict, path=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from leaves(v, path + (k,))
        else:
            yield path + (k,), v


def with_value(d: dict, path, value) -> dict:
    out = json.loads(json.dumps(d))
    x = out
    for k in path[:-1]:
        x = x[k]
    x[path[-1]] = value
    return out


def main(seed: int, n: int) -> dict:
    rng = np.random.default_rng(seed)
    cfgs, refused, bad_errors = [], 0, []
    for _ in range(n):
        try:
            cfgs.append(avservo.preset("default", random_overrides(rng)))
        except avservo.ConfigError as e:
            refused += 1
            if not str(e):
                bad_errors.append("empty ConfigError message")
    results = avservo.simulate_many(cfgs, workers=2)
    finished = diverged = 0
    problems = []
    for cfg, r in zip(cfgs, results):
        if isinstance(r, avservo.Result):
            finished += 1
            s = r.signals
            arrs = [np.asarray(v, float) for v in s.values()]
            if any(np.isinf(a).any() for a in arrs):
                problems.append(f"finished run with an infinite signal: {cfg.to_json()[:300]}")
            if cfg.sampling.mode == "continuous" and any(np.isnan(a).any() for a in arrs):
                problems.append(f"finished continuous run with a NaN signal: {cfg.to_json()[:300]}")
            for name in ("q", "qdot", "tau"):
                if not np.isfinite(np.asarray(s[name])).all():
                    problems.append(f"finished run with non-finite {name}")
        elif isinstance(r, avservo.DivergenceError):
            diverged += 1
        elif isinstance(r, avservo.ConfigError):
            refused += 1
        else:
            problems.append(f"{type(r).__name__}: {r}")
    # mutated bad inputs: each leaf of a valid config replaced by a bad value, through preset()
    # (pydantic, then the core) and straight into the core (its own parser and checks)
    base = json.loads(_core.preset_json("default"))
    paths = [p for p, _ in leaves(base)]
    mutated = 0
    for k in range(len(paths) * 2):
        path = paths[int(rng.integers(len(paths)))]
        value = BAD_VALUES[int(rng.integers(len(BAD_VALUES)))]
        d = with_value(base, path, value)
        if path != ("solver", "duration"):
            d["solver"]["duration"] = 0.05
        mutated += 1
        for route in ("preset", "core"):
            try:
                if route == "preset":
                    avservo.simulate(avservo.preset("default", {path[0]: d[path[0]]}))
                else:
                    _core.simulate(json.dumps(d, allow_nan=True))
            except (ValueError, TypeError, RuntimeError) as e:
                if isinstance(e, RuntimeError) and "internal error" in str(e):
                    problems.append(f"{route} {'.'.join(path)} = {value!r}: {e}")
            except BaseException as e:  # a PanicException is a BaseException
                problems.append(f"{route} {'.'.join(path)} = {value!r}: {type(e).__name__}: {e}")
    return {"seed": seed, "n": n, "valid": len(cfgs), "refused": refused, "finished": finished,
            "diverged": diverged, "mutated": mutated, "problems": problems[:20] + bad_errors[:5]}


if __name__ == "__main__":
    try:
        print(json.dumps(main(int(sys.argv[1]), int(sys.argv[2]))))
    except BaseException:
        traceback.print_exc()
        sys.exit(3)
