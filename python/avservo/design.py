"""Gains and options of the real-camera variant for a given camera (issue 17): ``avservo.design``.

From the config's ``vision`` section (rate, latency, noise, drops) [`design()`][avservo.design.design] returns the variant
(``compensation``, ``adaptation``, ``start`` of docs/real-camera.md, the schema of issue 17) with its gains,
each chosen by a rule of the sampled-loop analysis in [`avservo.theory`][avservo.theory], and the reasons. The rules, in
the order they are applied (numbers: the default preset's camera at 60 Hz):

1. Delay compensation on: frames with exposure-latched encoders, the image predictor
   y = y_meas + K^_p (k(q) - k(q_e)) with the visual servo at every tick, time-aligned adaptation. With a
   calibrated estimate the predictor removes the latency from the fixed loop (theory: tolerated rotation at
   30 Hz, 2 frames, 0.12 rad without, 0.80 rad with).
2. theta(0) from the identification motion (``start.theta0 = "identify"``): the designer cannot know the
   camera, and the paper's theta(0) (1 rad off) lies outside the stable region at every rate. Its duration
   gives at least ``MIN_ID_FRAMES`` good frames at the camera's rate and drop rate.
3. lambda_c kept unless above ``LAMBDA_MARGIN`` x lambda_c,max (fixed loop, predictor, theta off by
   ``BETA_ID`` rad): the reference model (18) is the task, and other controllers track the same y_cd.
4. Reference blend T_b: the shortest of ``BLEND_CHOICES`` for which the peak |Psi| along the converged
   trajectory stays within ``PSI_PEAK_RATIO`` x its value after the start (theory.psi_along_reference).
5. gamma: kappa = gamma |Psi|^2 is the direct feed-through of (41)-(42) from e_c to v [m/s^2 per px]. The
   frozen-Psi linearization is unstable above kappa_max (bisection on rho = 1 at this camera). gamma is set
   so that kappa at the steady |Psi| is kappa_max / ``KAPPA_STEADY_DIV`` (divided again by the noise in units
   of ``NOISE_REF`` px above it), and the normalized gradient mu_theta = ``KAPPA_CAP_DIV`` gamma / kappa_max
   caps kappa at kappa_max / ``KAPPA_CAP_DIV`` for any |Psi| (the start, outliers).
6. a_hat: the implicit step (RC9) keeps the sampled Slotine-Li loop stable for any regressor
   (theory.inner_loop), so Gamma and K_D stay as configured.
7. supervisor.hold_frames: the longest drop run the predictor rides through, from the drop model: the
   expected number of runs of more than H lost frames in ``solver.duration`` is at most ``HOLD_RISK``.

``search=True`` refines gamma, mu_theta and the blend by a seeded Optuna search over simulated runs through
``avservo.simulate_many`` (see [`search_design()`][avservo.design.search_design])."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Optional, Sequence, overload

import numpy as np

from . import theory as T
from .config import Config, dump_config, with_overrides

MIN_ID_FRAMES = 30          # good frames in the identification motion
BETA_ID = 0.1               # rad: theta(0)'s rotation error assumed after identification
LAMBDA_MARGIN = 0.5         # lambda_c at most this fraction of lambda_c,max
BLEND_CHOICES = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)   # s
PSI_PEAK_RATIO = 2.0
KAPPA_STEADY_DIV = 50.0
KAPPA_CAP_DIV = 2.0
NOISE_REF = 0.5             # px
HOLD_RISK = 1e-3            # expected expired holds per run
FAIL_SCORE = 1e3            # px: the search score of a failed run


@dataclass(frozen=True)
class Reason:
    """One designed setting: the config field, its value and why."""
    field: str
    value: Any
    why: str

    def line(self) -> str:
        """``field = value: why``, one line."""
        return f"{self.field} = {_fmt(self.value)}: {self.why}"


@dataclass(frozen=True)
class Design:
    """The designed config, the reasons, and the analysis numbers they cite."""
    config: Config
    reasons: tuple[Reason, ...]
    analysis: dict[str, float] = field(default_factory=dict)

    def explain(self) -> str:
        """The reasons, one line each, in the order the rules set them."""
        return "\n".join(r.line() for r in self.reasons)

    def to_toml(self) -> str:
        """The config as TOML, preceded by the reasons as comments (``# design: ...``): a saved designed
        config keeps its explanation and loads with ``avservo.load_config`` like any other."""
        head = ["# Designed by avservo.design for this config's camera (docs/design.md). Why each setting:"]
        head += [f"# design: {r.line()}" for r in self.reasons]
        return "\n".join(head) + "\n" + dump_config(self.config)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return repr(v) if isinstance(v, str) else str(v)


def read_reasons(toml_text: str) -> list[str]:
    """The reasons kept in a saved designed config (the ``# design:`` comment lines)."""
    return [ln[len("# design: "):] for ln in toml_text.splitlines() if ln.startswith("# design: ")]


def _kappa_max(cfg: Config, psi: float, gamma_ref: float = 1e-6) -> float:
    """The feed-through kappa = gamma |Psi|^2 at which the frozen adaptive loop of ``cfg`` (predictor,
    time-aligned, theta = theta*) reaches rho = 1, worst of four directions of Psi (bisection in log gamma)."""
    K = T.camera_matrix(cfg)
    th = np.linalg.inv(K)
    dirs = [(1.0, 0.0), (0.0, 1.0), (math.sqrt(0.5), math.sqrt(0.5)), (math.sqrt(0.5), -math.sqrt(0.5))]

    def rho(g: float) -> float:
        return max(T.sampled_loop(cfg, theta=th, psi=(psi * d[0], psi * d[1]), gamma=(g, g), mu_theta=0.0).rho
                   for d in dirs)

    lo, hi = gamma_ref * 1e-4, gamma_ref * 1e4
    if rho(lo) >= 1.0:
        return 0.0
    while hi / lo > 1.05:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo * psi * psi


def _hold_frames(cfg: Config) -> int:
    """Smallest H with (expected runs of more than H dropped frames per run) <= HOLD_RISK."""
    v = cfg.vision
    d = float(v.drop_rate)
    if d <= 0.0:
        return int(cfg.supervisor.hold_frames)
    frames = float(cfg.solver.duration) * float(v.rate)
    if v.drop_model == "gilbert":
        B = float(v.burst_length)
        stay = 1.0 - 1.0 / B                  # P(bad | bad): a burst is longer than H w.p. stay^H
        bursts = frames * d / B
        H = math.log(HOLD_RISK / max(bursts, 1e-12)) / math.log(stay) if stay > 0 else 1.0
    else:
        H = math.log(HOLD_RISK / frames) / math.log(d)
    return max(int(cfg.supervisor.hold_frames), int(math.ceil(H)))


# long: the seven rules of the module docstring in order, each with its reason
def default_design(config: Config) -> Design:
    """The variant for ``config``'s camera by the rules of the module docstring, in seconds."""
    c = config
    v = c.vision
    rate, lat = float(v.rate), float(v.latency)
    reasons: list[Reason] = []
    an: dict[str, float] = {}
    ov: dict[str, Any] = {}

    def put(key: str, value: Any, why: str) -> None:
        ov[key] = value
        reasons.append(Reason(key, value, why))

    if c.sampling.mode != "sampled":
        put("sampling.mode", "sampled", "the design is for a sampled camera (docs/architecture.md)")
    # 1. delay compensation
    plain = T.tolerated_rotation(c, rate=rate, latency=lat, predictor=False, vs_update="on_frame")
    pred = T.tolerated_rotation(c, rate=rate, latency=lat, predictor=True)
    an.update(tolerated_rotation_plain=plain, tolerated_rotation_predictor=pred)
    put("compensation.exposure_encoders", True, "the predictor needs k(q) at each frame's exposure")
    put("compensation.predictor", True,
        f"fixed loop at {rate:g} Hz, {lat * 1e3:.3g} ms latency: tolerated theta rotation {plain:.3f} rad on "
        f"frames alone, {pred:.3f} rad with the predictor (theory.tolerated_rotation)")
    put("sampling.vs_update", "every_tick", "the predictor gives a new image point at every tick")
    put("compensation.time_aligned", True,
        f"without it (41) compares y_c(t - L) with y_cd(t), a bias of about L |ydot_cd| (L = {lat * 1e3:.3g} ms)")
    # 2. theta(0)
    frames_per_s = rate * (1.0 - float(v.drop_rate))
    t_id = max(float(c.start.identify_duration), MIN_ID_FRAMES / max(frames_per_s, 1e-9))
    beta0, _ = T.theta_error(T.camera_matrix(c), c.initial.theta_1, c.initial.theta_2)
    put("start.theta0", "identify",
        f"an uncalibrated theta(0) may be off by more than the {pred:.3f} rad the loop tolerates (the paper's "
        f"is {beta0:.2f} rad off); identification needs no calibration")
    put("start.identify_duration", round(t_id, 6),
        f"at least {MIN_ID_FRAMES} good frames at {rate:g} Hz with {float(v.drop_rate):.0%} dropped")
    # 3. lambda_c
    lmax = T.lambda_c_max(c, rate=rate, latency=lat, predictor=True, beta=BETA_ID, vs_update="every_tick")
    an["lambda_c_max"] = lmax
    lc = float(c.control.lambda_c)
    if lc > LAMBDA_MARGIN * lmax:
        lc = LAMBDA_MARGIN * lmax
        put("control.lambda_c", lc, f"lambda_c,max = {lmax:.3g} 1/s at this camera (predictor, theta "
            f"{BETA_ID} rad off): {LAMBDA_MARGIN} of it")
    else:
        reasons.append(Reason("control.lambda_c", lc, f"kept (the task's reference model): below "
                              f"{LAMBDA_MARGIN} x lambda_c,max = {lmax:.3g} 1/s at this camera"))
    cl = with_overrides(c, {**ov, "control.lambda_c": lc})
    # 4. reference blend
    tb_sel, peak_sel, steady = BLEND_CHOICES[-1], 0.0, 0.0
    for tb in BLEND_CHOICES:
        t, wf = T.psi_along_reference(cl, blend=tb)
        n = np.linalg.norm(wf, axis=1)
        after = t > t_id + max(tb, 1.0) + 2.0
        steady = float(np.sqrt(np.mean(n[after] ** 2))) if np.any(after) else float(np.sqrt(np.mean(n ** 2)))
        post = float(np.max(n[after])) if np.any(after) else float(np.max(n))
        peak = float(np.max(n))
        if peak <= PSI_PEAK_RATIO * post:
            tb_sel, peak_sel = tb, peak
            break
        tb_sel, peak_sel = tb, peak
    an.update(psi_peak=peak_sel, psi_steady=steady, reference_blend=tb_sel)
    put("start.reference_blend", tb_sel, f"peak |Psi| {peak_sel:.3g} px/s along the converged trajectory, within "
        f"{PSI_PEAK_RATIO:g} x its value after the start (rms {steady:.3g} px/s)")
    # 5. gamma, mu_theta
    kmax = _kappa_max(cl, max(steady, 1.0))
    an["kappa_max"] = kmax
    noise_div = max(1.0, float(v.noise_std) / NOISE_REF)
    kappa_ss = kmax / KAPPA_STEADY_DIV / noise_div
    gamma = kappa_ss / max(steady, 1.0) ** 2
    mu = KAPPA_CAP_DIV * gamma / kmax if kmax > 0 else 0.0
    an.update(gamma=gamma, mu_theta=mu)
    why_g = (f"feed-through kappa = gamma |Psi|^2 unstable above {kmax:.3g} m/s^2/px here (frozen-Psi "
             f"linearization); kappa at the steady |Psi| = {steady:.3g} px/s set to {kappa_ss:.3g}"
             + (f" (noise {float(v.noise_std):g} px: / {noise_div:.3g})" if noise_div > 1 else ""))
    put("control.gamma_1", gamma, why_g)
    put("control.gamma_2", gamma, "as gamma_1")
    put("adaptation.normalized", True, "bounds kappa for any |Psi|")
    put("adaptation.mu_theta", mu, f"kappa <= gamma / mu_theta = kappa_max / {KAPPA_CAP_DIV:g} at any |Psi|")
    # 6. a_hat
    il_e = T.inner_loop(cl, c.initial.q, (100.0, 100.0)).rho
    il_i = T.inner_loop(cl, c.initial.q, (100.0, 100.0), implicit=True).rho
    an.update(inner_rho_euler=il_e, inner_rho_implicit=il_i)
    put("adaptation.discretization", "implicit",
        f"sampled Slotine-Li at |qddot_r| = 100 rad/s^2 (frame steps of v): rho {il_e:.3g} per tick with Euler, "
        f"{il_i:.4g} implicit (theory.inner_loop); theta's step alike")
    reasons.append(Reason("control.Gamma", list(c.control.Gamma), "kept: the implicit step is stable for any gain"))
    # 7. hold
    H = _hold_frames(c)
    if H != int(c.supervisor.hold_frames):
        put("supervisor.hold_frames", H, f"{v.drop_model} drops at {float(v.drop_rate):.0%}: at most {HOLD_RISK:g} "
            f"expected runs of more than {H} lost frames in {float(c.solver.duration):g} s; the predictor rides "
            "through them on the encoders")
    out = with_overrides(c, ov)
    return Design(out, tuple(reasons), an)


@overload
def design(config: Config, *, search: bool = ..., explain: Literal[False] = ..., **kw: Any) -> Config: ...


@overload
def design(config: Config, *, search: bool = ..., explain: Literal[True], **kw: Any) -> Design: ...


def design(config: Config, *, search: bool = False, explain: bool = False, **kw: Any) -> Config | Design:
    """The real-camera variant designed for ``config``'s camera (``vision``): a Config (``explain=True``: a
    [`Design`][avservo.design.Design] with ``.config``, ``.reasons``, ``.analysis``, ``.to_toml()``). ``search=True`` refines the
    default design by [`search_design()`][avservo.design.search_design] (``kw``: its options)."""
    d = default_design(config)
    if search:
        d = search_design(d, **kw)
    return d if explain else d.config


def search_design(d: Design, *, trials: int = 24, seeds: Sequence[int] = (0, 1, 2), duration: Optional[float] = None,
                  workers: Optional[int] = None, dask: Optional[str] = None, seed: int = 0) -> Design:
    """Refine gamma, mu_theta and the blend of a default design by a seeded Optuna search (TPE, ``seed``) over
    simulated runs: each trial runs ``seeds`` through ``avservo.simulate_many`` (or a Dask cluster: ``dask`` =
    "local" or a scheduler address) and scores mean rms |e_c| over the last quarter of the run, a failed run
    counting 1e3 px. The default design is trial 0, so the result is never worse on this score."""
    from . import _extras
    from .api import simulate_many
    optuna = _extras.need("optuna", "avservo.design(search=True)")
    base = d.config
    dur = float(base.solver.duration if duration is None else duration)
    g0 = float(base.control.gamma_1)
    mu0 = float(base.adaptation.mu_theta)
    tb0 = float(base.start.reference_blend)

    def configs(g: float, mu: float, tb: float) -> list[Config]:
        return [with_overrides(base, {"control.gamma_1": g, "control.gamma_2": g, "adaptation.mu_theta": mu,
                                      "start.reference_blend": tb, "sampling.seed": s, "solver.duration": dur})
                for s in seeds]

    runner: Any = None
    if dask is not None:
        from .sweep import DaskRunner
        runner = DaskRunner.local() if dask == "local" else DaskRunner.connect(dask)

    def score(cfgs: list[Config]) -> float:
        if runner is not None:
            futs = [runner.submit(run_score, cf.model_dump(mode="json")) for cf in cfgs]
            return float(np.mean([f.result() for f in futs]))
        return float(np.mean([_score(r, dur) for r in simulate_many(cfgs, workers=workers)]))

    sampler = optuna.samplers.TPESampler(seed=seed)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial({"log_gamma_ratio": 0.0, "log_mu_ratio": 0.0, "blend": tb0})

    def objective(trial: Any) -> float:
        g = g0 * 10.0 ** trial.suggest_float("log_gamma_ratio", -1.5, 1.5)
        mu = mu0 * 10.0 ** trial.suggest_float("log_mu_ratio", -1.5, 1.5)
        tb = trial.suggest_float("blend", 0.0, min(5.0, 0.4 * dur))
        return score(configs(g, mu, tb))

    try:
        study.optimize(objective, n_trials=trials)
    finally:
        if runner is not None:
            runner.close()
    p = study.best_params
    g = g0 * 10.0 ** p["log_gamma_ratio"]
    mu = mu0 * 10.0 ** p["log_mu_ratio"]
    tb = float(p["blend"])
    best = float(study.best_value)
    first = float(study.trials[0].value) if study.trials[0].value is not None else float("nan")
    why = (f"Optuna TPE (seed {seed}), {trials} trials x {len(seeds)} seeds of {dur:g} s: mean rms |e_c| "
           f"{best:.4g} px against {first:.4g} px for the default design")
    cfg = with_overrides(base, {"control.gamma_1": g, "control.gamma_2": g, "adaptation.mu_theta": mu,
                                "start.reference_blend": tb})
    keep = [r for r in d.reasons if r.field not in ("control.gamma_1", "control.gamma_2", "adaptation.mu_theta",
                                                    "start.reference_blend")]
    keep += [Reason("control.gamma_1", g, why), Reason("control.gamma_2", g, "as gamma_1"),
             Reason("adaptation.mu_theta", mu, "searched with gamma"), Reason("start.reference_blend", tb, why)]
    return Design(cfg, tuple(keep), {**d.analysis, "search_best": best, "search_default": first})


def _score(r: Any, duration: float) -> float:
    """rms |e_c| over the last quarter of a run [px]; a failed run scores FAIL_SCORE."""
    if isinstance(r, BaseException) or not r.completed:
        return FAIL_SCORE
    e = np.linalg.norm(np.asarray(r.e_c), axis=1)[np.asarray(r.t) >= 0.75 * duration]
    return float(np.sqrt(np.mean(e * e))) if e.size and np.all(np.isfinite(e)) else FAIL_SCORE


def run_score(cfg: dict[str, Any]) -> float:
    """One search run on a worker (Dask): the score of `_score()`."""
    from .api import simulate
    c = Config.model_validate(cfg).validate()
    return _score(simulate(c, on_divergence="return"), float(c.solver.duration))


def stable_region(config: Config, rates: Sequence[float] = (15.0, 30.0, 60.0, 120.0, 250.0),
                  frames: Sequence[int] = (0, 1, 2, 3)) -> dict[str, Any]:
    """The tolerated theta rotation [rad] of the fixed loop (theory.tolerated_rotation) over frame rate x
    latency (in frames), on frames alone (``vs_update`` on_frame) and with the predictor."""
    out: dict[str, Any] = {"rates": list(rates), "frames": list(frames)}
    for key, pred in (("plain", False), ("predictor", True)):
        out[key] = [[T.tolerated_rotation(config, rate=r, latency=d / r, predictor=pred,
                                          vs_update="every_tick" if pred else "on_frame") for r in rates]
                    for d in frames]
    return out


def figure_stable_region(config: Config, region: Optional[dict[str, Any]] = None) -> Any:
    """The stable region of the fixed loop: tolerated theta rotation against frame rate, one line per latency,
    without and with the predictor; the paper's theta(0) rotation as a horizontal line."""
    from matplotlib.figure import Figure
    reg = stable_region(config) if region is None else region
    beta0, _ = T.theta_error(T.camera_matrix(config), config.initial.theta_1, config.initial.theta_2)
    fig = Figure(figsize=(8.0, 3.4), layout="constrained")
    axs = fig.subplots(1, 2, sharey=True)
    for ax, key, title in ((axs[0], "plain", "frames alone (on_frame)"), (axs[1], "predictor", "with the predictor")):
        for d, row in zip(reg["frames"], reg[key]):
            ax.plot(reg["rates"], row, marker="o", label=f"{d} frame{'s' if d != 1 else ''} latency")
        ax.axhline(beta0, color="k", ls="--", lw=0.8, label=f"paper's theta(0): {beta0:.2f} rad")
        ax.set_xscale("log")
        ax.set_xticks(reg["rates"], [f"{r:g}" for r in reg["rates"]])
        ax.minorticks_off()
        ax.set_xlabel("frame rate [Hz]")
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    axs[0].set_ylabel("tolerated theta rotation [rad]")
    axs[1].legend(fontsize=8)
    fig.suptitle(f"Stable region of the sampled loop, theta held (lambda_c = {config.control.lambda_c:g}, "
                 f"lambda_0 = {config.control.lambda_0:g} 1/s, ideal inner loop)", fontsize=10)
    return fig
