"""The reproduction report (`avservo reproduce`): its sections, computed from the run's metrics and
studies dicts, composed into one `avservo.output.document.Doc`; no number is hard-coded.

The report is written once, as markdown: its skeleton (title, opening, the sections' order) is the template
``reproduce/templates/report.md.j2``, whose named slots `build()` fills with one
`Section` each; the fixed prose of the conclusion, the figures, the sensing
study's setup, the smaller points and the parameters are templates too (``conclusion.md.j2``,
``figures.md.j2``, ``sensing_intro.md.j2``, ``smaller_points.md.j2``, ``parameters.md.j2``). Every sentence
that depends on the data is computed here. The section "Robustness maps" comes from
`avservo.reproduce.robustness.section()` and is passed to `build()` for its slot. This module stays
long because the report's sentences are computed from many results; each section is one function.
"""
from __future__ import annotations
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Optional
if TYPE_CHECKING:
    import numpy.typing as npt
from avservo.output import templates
from avservo.output.document import Doc, Figure, FileEntry, Section, file_items
from avservo.output.numbers import frac, g, human_s, pct, stopped_by_kind, tsec


#: The package that holds this report's templates (``reproduce/templates/``).
PKG = "avservo.reproduce"


@dataclass
class ReportInputs:
    """Everything the reproduction report quotes, gathered by `avservo.reproduce.pipeline`.

    The fields are the main run's results (``metrics``, ``bounds``, ``stats``, ...), the configuration and
    how it was given, the figures and files written, the studies' and checks' results (None when they did
    not run), and the wall times; see the comments beside each field.
    """

    command: str
    version: str
    cfg_source: str
    cfg: Any
    main_failed: Optional[str]           # reason if the main run stopped early
    main_t_reached: float
    metrics: dict[str, Any]
    bounds: dict[str, Any]
    a_bound: dict[str, Any]                        # Theorem 2 bound on a_hat - a
    stats: dict[str, Any]
    sdu: dict[str, Any]                            # minors, sgn_d, S, D, U, spr_min_eig, sgn_used
    workspace: dict[str, Any]                      # chosen y_c0
    workspace_alt: dict[str, Any]                  # y_c0 = 0
    y_c0: list[float]
    y_c0_alt_e0: float                   # |e_c(0)| with y_c0 = 0
    filt0: dict[str, Any]                          # omega_f(0) used and for the r(0-) / r(0) readings
    params: list[list[str]]                         # rows: key, value, paper value, source, note
    figures: dict[str, Figure]                        # stem -> Figure
    files: list[FileEntry]
    studies: Optional[dict[str, Any]]
    wall: dict[str, Any]                           # main, studies, total
    gamma_used: tuple[float, float]
    filters_used: str
    cascade_used: str
    checks: Optional[dict[str, Any]] = None        # avservo.reproduce_checks: refined peaks, tolerance re-runs, a_hat drift


_IN_STUDIES = ", included in the studies' time"


def build(inp: ReportInputs, robustness: Optional[Section] = None) -> Doc:
    """The reproduction report: the skeleton ``report.md.j2`` with every section in its slot.

    Parameters
    ----------
    inp : ReportInputs
        The numbers, figures and files the report quotes.
    robustness : Section, optional
        The section "Robustness maps" (`avservo.reproduce.robustness.section()`), placed in the slot
        ``robustness`` (before "Parameters and their sources"); None when the maps did not run.

    Returns
    -------
    Doc
        The report (report.md and report.html through `avservo.output.document.write()`).
    """
    slots: dict[str, Optional[Section]] = {
        "conclusion": _conclusion(inp), "metrics": _metrics_section(inp), "long": _long_section(inp),
        "figures": _figures_section(inp), "ambiguities": _ambiguities(inp), "sensing": _sensing_section(inp),
        "robustness": robustness, "parameters": _params_section(inp),
        "study_setup": _studies_setup(inp) if inp.studies else None}
    return templates.compose(PKG, "report.md.j2", slots, command=inp.command, version=inp.version,
                             cfg_source=inp.cfg_source, main_failed=inp.main_failed, t_reached=inp.main_t_reached,
                             duration=inp.cfg.solver.duration, run_summary=_run_summary(inp),
                             files=file_items(inp.files))


def _run_summary(inp: ReportInputs) -> str:
    """The opening's sentence on the main run, the studies, the checks and their wall times."""
    m, s = inp.metrics, inp.studies
    T = m["t_end_s"]
    return (f"Main run: {g(T)} s simulated with {inp.stats.get('method', '?')} "
        f"(rtol {g(inp.cfg.solver.rtol)}, atol {g(inp.cfg.solver.atol)}), "
        f"{g(inp.stats.get('n_accepted'))} steps, {g(inp.stats.get('n_rhs'))} right-hand-side evaluations, "
        f"{g(inp.wall.get('main'))} s wall time. "
        + (f"Studies: {g(inp.wall.get('studies'))} s wall time"
           + (f" (the sensing study {g(s['sensing'].get('wall_s'))} s of it)" if s.get("sensing") else "")
           + ". " if s else "")
        + (f"Checks (peaks between output samples{', tolerance re-runs' if s else ''}): "
           f"{g((inp.checks or {}).get('wall_s'))} s{_IN_STUDIES if s else ''}. "
           if inp.checks else "")
        + f"Total: {g(inp.wall.get('total'))} s.")


def _converged(m: dict[str, Any]) -> bool:
    w = m["windows"]
    t1 = m["time_below_px"].get("1")
    return bool(w) and t1 is not None and m["rms_e_c_last_px"] < 0.1 * max(w[0]["rms"], 1e-300)


def _bounded(inp: ReportInputs) -> tuple[bool, list[str]]:
    grow = [k for k, v in inp.bounds.items() if v["sup_last"] > v["sup"] * (1 - 1e-12) and k not in ("t",)]
    # a signal whose sup is reached in the last window may still be bounded (e.g. slowly drifting a_hat)
    return (inp.main_failed is None), grow


# long: the conclusion's verdicts, each sentence a branch on the run's numbers (bounded, converged, a_hat, torque)
def _conclusion(inp: ReportInputs) -> Section:
    """The section "Conclusion" (template ``conclusion.md.j2``): the verdicts, then what holds only under our
    choices."""
    m, s = inp.metrics, inp.studies
    W, T = m["window_s"], m["t_end_s"]
    w = m["windows"]
    t1, t01 = m["time_below_px"].get("1"), m["time_below_px"].get("0.1")
    V = m["V_r"]
    items = []
    conv = _converged(m)
    lo = (s or {}).get("long") or {}
    lw = lo.get("windows") or []
    conv_long = bool(lw) and lo.get("decreasing_second_half") and lw[-1]["rms"] < 0.1 * max(lw[0]["rms"], 1e-300)
    if lw:
        verdict = ("**e_c → 0: consistent with our runs.** " if (conv and conv_long) else
                   "**e_c → 0: decreasing, but not settled within the runs.** " if conv_long or conv else
                   "**e_c → 0: not shown by our runs.** ")
    else:
        verdict = "**e_c → 0: consistent with this run.** " if conv else "**e_c → 0: not shown by this run.** "
    txt = (verdict + f"The rms of |e_c| fell from {g(w[0]['rms'])} px in the first {g(w[0]['t1'] - w[0]['t0'])} s to "
           f"{g(m['rms_e_c_last_px'])} px in the last {g(W)} s (peak {g(m['max_e_c_px'])} px, final "
           f"{g(m['final_e_c_px'])} px); " + _settle_phrase(t1, t01, T))
    if lw:
        tb = lo["time_below_px"]
        txt += (f" The same configuration run {g(lo['duration_s'])} s long: rms per {g(lo['window_s'])} s window "
                + " → ".join(g(x["rms"]) for x in lw) + " px"
                + (" (strictly decreasing over the second half)" if lo.get("decreasing_second_half")
                   else " (**not** decreasing over the second half)")
                + f"; |e_c| stays below 1 px after {tsec(tb.get('1'), lo['duration_s'])} and below 0.1 px after "
                f"{tsec(tb.get('0.1'), lo['duration_s'])}.")
    items.append(txt)
    ok, grow = _bounded(inp)
    th = m["theta"]
    decreasing = V["max_rise_rel"] < 1e-6
    ab = inp.a_bound
    late = ""
    if grow:
        late = (f"Signals whose largest value falls in the last {g(W)} s: {', '.join('`'+k+'`' for k in grow)}"
                + (" (â: the drift above, inside the bound of Theorem 2)." if "a_hat" in grow and ab["holds"]
                   and decreasing else "."))
    items.append(
        ("**All signals bounded: consistent with the run** " if ok else "**Boundedness: the run did not complete** ")
        + f"(a finite run cannot prove boundedness). {_peak_tau_phrase(inp)}; over the last {g(W)} s "
        f"the peak is {g(inp.bounds['tau']['sup_last'])} N m (output grid). V_r of eq. (11) ranged over "
        f"[{g(V['min'])}, {g(V['max'])}] and its largest rise between successive samples was {g(V['max_rise'])} "
        f"({g(V['max_rise_rel'])} of its maximum): "
        + ("Theorem 2's dV_r/dt = -σᵀK_Dσ ≤ 0 holds to integration accuracy. " if decreasing else
           "**larger than integration error would explain; Theorem 2's dV_r/dt ≤ 0 is not borne out.** ")
        + _a_hat_sentences(inp, decreasing) + " "
        + f"The arm kept |sin q2| ≥ {g(m['min_abs_sin_q2'])} (away from the singularity, assumption A2). "
        + (late or f"No signal reached its largest value in the last {g(W)} s."))
    if s and s.get("sensing"):
        extra_sensing = _sensing_conclusion(s["sensing"])
    else:
        extra_sensing = None
    only = []
    gm = inp.gamma_used
    if s:
        pr = s["gamma10_probe"]["dopri5"]
        rk = s["gamma10_probe"]["rk4"]
        sweep = s["gamma_sweep"]
        good = [r["gamma"] for r in sweep if r["completed"] and r.get("rms_e_c_last_px") is not None
                and r["rms_e_c_last_px"] < 1.0]
        stopped = [r["gamma"] for r in sweep if not r["completed"]]
        only.append(
            f"**The adaptation gain.** The paper's γ₁ = γ₂ = 10 "
            + (f"did not finish {g(pr['duration_s'])} s: the adaptive solver stopped at t = {g(pr['t_reached_s'])} s "
               f"({pr['reason']}), with steps down to {g(pr['h_min'])} s and {g(pr['rhs_per_sim_s'])} RHS evaluations "
               "per simulated second"
               if not pr["completed"] else
               f"completed the {g(pr['duration_s'])} s probe with {g(pr['rhs_per_sim_s'])} RHS evaluations per "
               "simulated second")
            + (f" (≈ {human_s(pr['extrapolated_wall_s_for_main_duration'])} of wall time for the main run's {g(T)} s "
               f"if that rate held, {_main_rate(s)}{_shrink_phrase(inp)})"
               if pr.get("extrapolated_wall_s_for_main_duration") else "")
            + f"; fixed-step RK4 at dt = {g(rk.get('dt'))} s "
            + (f"stopped at t = {g(rk['t_reached_s'])} s ({rk['reason']})." if not rk["completed"]
               else f"completed {g(rk['duration_s'])} s (max |e_c| {g(rk.get('max_e_c_px'))} px).")
            + f" Our runs use γ = {g(gm[0])}, {g(gm[1])}. In the sweep, γ ∈ {{{', '.join(g(x) for x in good) or 'none'}}} "
            f"reached an rms |e_c| below 1 px in the last {g(s['plan']['window'])} s of {g(s['plan']['sweep_duration'])} s"
            + (f"; {stopped_by_kind(sweep)}." if stopped else "."))
        f = s["filters"]
        only.append(
            f"**The filter start.** We use filters = \"{inp.filters_used}\". With the paper's nulls "
            + ("" if f["zero"]["completed"] else
               f"the run stopped at t = {g(f['zero']['t_reached_s'])} s ({f['zero']['reason']}; |sin q2| down to "
               f"{g(f['zero'].get('min_abs_sin_q2'))}); ")
            + f"the first {g(f['zero'].get('horizon_s'))} s peak at |e_c| = {g(f['zero'].get('e_c_px'))} px, |τ| = "
            f"{g(f['zero'].get('tau_Nm'))} N m, |v| = {g(f['zero'].get('v_m_s2'))} m/s², against "
            f"{g(f['steady_state'].get('e_c_px'))} px, {g(f['steady_state'].get('tau_Nm'))} N m, "
            f"{g(f['steady_state'].get('v_m_s2'))} m/s² from the steady-state start.")
        sg = s["sign"]
        only.append(
            f"**sgn(d_i).** Derived from K_p: {g(inp.sdu['sgn_d'])}. "
            + _sign_sentence(sg))
        cs = s["cascade"]
        only.append(f"**The cascade reading.** We use \"{inp.cascade_used}\". " + _cascade_sentence(cs))
    only.append(
        f"**The camera offset y_c0** = {g(inp.y_c0)} px (arm starts on y_cd(0)); the desired path maps to "
        f"|y_m| ∈ [{g(inp.workspace['radius_min_m'])}, {g(inp.workspace['radius_max_m'])}] m, inside the annulus "
        f"({g(inp.workspace['inner_m'])}, {g(inp.workspace['outer_m'])}) m: "
        + ("reachable." if inp.workspace["reachable"] else "**NOT reachable**."))
    return templates.section(PKG, "conclusion.md.j2", convergence=items[0], boundedness=items[1], th=th,
                             sensing=extra_sensing, only=only)


SUB = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def _sub(i: int) -> str:
    return str(i).translate(SUB)



def _peak_tau_phrase(inp: ReportInputs) -> str:
    """Peak |τ_j|: from the refined grid when the check ran, with the output-grid values beside it."""
    m = inp.metrics
    fp = (inp.checks or {}).get("fine_peaks")
    if not fp or "tau" not in fp:
        return f"Peak |τ| = {g(m['peak_tau_Nm'])} N m (on the output grid, every {g(inp.cfg.solver.output_dt)} s)"
    tau = fp["tau"]
    return (f"Peak |τ| = {g([c['peak'] for c in tau])} N m (at t = {' and '.join(g(c['t_s']) for c in tau)} s, from "
            f"a refined output grid, see the key metrics; {g([c['grid_peak'] for c in tau])} N m on the output grid)")


def _a_hat_sentences(inp: ReportInputs, decreasing: bool) -> str:
    """Theorem 2's bound on |â_i - a_i|, how much of it is the initial error, and how far each â_i drifts."""
    ab = inp.a_bound
    bounds = ab["bound"]
    bnd = g(bounds[0], 4) if max(bounds) - min(bounds) <= 1e-12 * max(bounds) else g(bounds, 4)
    dr = (inp.checks or {}).get("a_hat")
    lead = ("Hence " if decreasing else "A non-increasing V_r would give ")
    if not dr:
        return (lead + f"|â_i - a_i| ≤ (2Γ_i V_r(0))^½ = {bnd}; the largest |â_i - a_i| reached was "
                f"{g(max(ab['max_abs_a_tilde']))} (" + ("within the bound" if ab["holds"] else "**outside the bound**")
                + ").")
    cs = dr["components"]
    big = max(cs, key=lambda c: c["max_abs_err"])
    i = big["i"]
    txt = (lead + f"|â_i - a_i| ≤ (2Γ_i V_r(0))^½ = {bnd}; the largest |â_i - a_i| reached was {g(big['max_abs_err'], 4)} "
           f"(|ã{_sub(i)}| at t = {g(big['t_max_s'])} s, " + ("within the bound" if ab["holds"] else "**outside the bound**")
           + ").")
    top = max(cs, key=lambda c: c["share_of_V0"] or 0.0)
    k = top["i"]
    if (top["share_of_V0"] or 0.0) >= 0.9:
        txt += (f" **This check is nearly circular:** {pct(top['share_of_V0'])} of V_r(0) = {g(dr['V_r0'])} is the "
                f"initial error of â{_sub(k)} alone (½ã{_sub(k)}(0)²/Γ{_sub(k)} = {g(top['share_of_V0'] * dr['V_r0'])}; "
                f"the σ part of V_r(0) is {g(dr['sigma_part'])}), so the bound is barely above |ã{_sub(k)}(0)| = {g(top['abs_err_0'], 4)} and holds "
                f"at t = 0 by construction; the run adds only that |ã{_sub(k)}| stayed within it after t = 0 (largest "
                f"{g(top['max_abs_err_after_0'], 4)} at t = {g(top['t_max_after_0_s'])} s, "
                f"{pct(frac(top['max_abs_err_after_0'], top['bound']))} of the bound).")
    drift = sorted((c for c in cs if c["drift"] > 0.5), key=lambda c: -c["drift"])
    lo = dr.get("long")
    if drift:
        txt += (" For the other estimates the bound is loose: "
                + ", ".join(f"â{_sub(c['i'])} went from {g(c['ratio_0'])} a{_sub(c['i'])} to {g(c['ratio_end'])} "
                            f"a{_sub(c['i'])} (|ã{_sub(c['i'])}| up to {g(c['max_abs_err'])}, "
                            f"{pct(frac(c['max_abs_err'], c['bound']))} of the bound)" for c in drift)
                + (f"; over the {g(lo['t_end_s'])} s run " + ", ".join(
                    f"â{_sub(c['i'])}/a{_sub(c['i'])} ranges over [{g(lo['ratio_min'][c['i'] - 1])}, "
                    f"{g(lo['ratio_max'][c['i'] - 1])}] and ends at {g(lo['ratio_end'][c['i'] - 1])}" for c in drift)
                   if lo and lo.get("ratio_min") else "")
                + ". â drifts but stays bounded, as the theory says; it need not converge to a.")
    else:
        txt += " No â_i moved by more than half of a_i over the run; â need not converge to a."
    return txt


def _main_rate(s: dict[str, Any]) -> str:
    """The main run's evaluation rate the γ = 10 extrapolation uses (its wall time as the report shows it)."""
    mn = s["gamma10_probe"]["main"]
    return (f"{g(mn.get('n_rhs'))} evaluations in the main run's {g(mn.get('wall_time_s'))} s of wall time"
            if mn.get("n_rhs") and mn.get("wall_time_s") else "the main run's rate")


def _shrink_phrase(inp: ReportInputs) -> str:
    """Whether the γ = 10 probe's steps were still shrinking when its budget ran out (from a second, shorter run)."""
    ps = (inp.checks or {}).get("probe_steps")
    if not ps:
        return ""
    span = (f"from {g(ps['per_step_first_s'])} s per step over the first {g(ps['steps_first'])} steps to "
            f"{g(ps['per_step_rest_s'])} s over the remaining {g(ps['steps_rest'])}")
    return (f"; the steps were still shrinking, {span}, so the estimate is optimistic" if ps["shrinking"] else
            f"; the time advanced per step went {span}: the steps were not shrinking on average")


def _settle_phrase(t1: Optional[float], t01: Optional[float], T: float) -> str:
    def one(v: Optional[float], thr: float) -> str:
        return f"it never stays below {thr} px within the {g(T)} s" if v is None else f"it stays below {thr} px after {g(v)} s"
    return one(t1, 1) + "; " + one(t01, 0.1) + "."


def _sign_sentence(sg: dict[str, Any]) -> str:
    a, b = sg["derived"], sg["table1"]

    def res(r: Mapping[str, Any]) -> str:
        if not r["completed"]:
            return (f"the run stops at t = {g(r['t_reached_s'])} s ({r['reason']}) after |e_c| grew to "
                    f"{g(r.get('max_e_c_px'))} px (|sin q2| down to {g(r.get('min_abs_sin_q2'))})")
        return (f"the run completes with rms |e_c| {g(r.get('rms_e_c_last_px'))} px over its last window, peak "
                f"{g(r.get('max_e_c_px'))} px, final {g(r.get('final_e_c_px'))} px")
    return (f"Over {g(a['duration_s'])} s: with the derived signs {res(a)}; with Table 1 as printed (sgn dropped, i.e. "
            f"(+1, +1)) {res(b)}.")


def _cascade_sentence(cs: dict[str, Any]) -> str:
    a, b = cs["consistent"], cs["literal"]

    def res(r: Mapping[str, Any]) -> str:
        if not r["completed"]:
            return f"stopped at t = {g(r['t_reached_s'])} s ({r['reason']})"
        return (f"rms |e_c| {g(r.get('rms_e_c_last_px'))} px in the last window, peak {g(r.get('max_e_c_px'))} px, "
                f"below 1 px after {tsec(r.get('time_below_1px_s'), r.get('t_end_s'))}")
    return f"Over {g(a['duration_s'])} s: \"consistent\" {res(a)}; \"literal\" {res(b)}."


def _metrics_section(inp: ReportInputs) -> Section:
    """The section "Key metrics (main run)"."""
    d = Section()
    m = inp.metrics
    W, T = m["window_s"], m["t_end_s"]
    th, V = m["theta"], m["V_r"]
    d.h(2, "Key metrics (main run)")
    d.p("|e_c| is the Euclidean norm of e_c = y_c - y_cd in pixels, sampled on the output grid "
        f"(every {g(inp.cfg.solver.output_dt)} s). Recomputable from `signals.npz` / `signals.csv` with "
        "`avservo.metrics.summarize`; the same numbers are in `metrics.json`.")
    rows = [
        (f"rms |e_c|, last {g(W)} s", f"{g(m['rms_e_c_last_px'])} px"),
        (f"max |e_c|, last {g(W)} s", f"{g(m['max_e_c_last_px'])} px"),
        ("max |e_c| (whole run)", f"{g(m['max_e_c_px'])} px"),
        ("final |e_c|", f"{g(m['final_e_c_px'])} px"),
    ]
    for thr, v in m["time_below_px"].items():
        rows.append((f"time after which |e_c| stays < {thr} px", tsec(v, T)))
    rows += [
        ("peak |τ₁|, |τ₂| on the output grid", f"{g(m['peak_tau_Nm'][0])}, {g(m['peak_tau_Nm'][1])} N m"),
    ]
    fp = (inp.checks or {}).get("fine_peaks")
    if fp and "tau" in fp:
        rows.append(("peak |τ₁|, |τ₂| between output samples (refined grid)",
                     f"{g(fp['tau'][0]['peak'])}, {g(fp['tau'][1]['peak'])} N m at t = "
                     f"{g(fp['tau'][0]['t_s'])}, {g(fp['tau'][1]['t_s'])} s"))
    rows.append(("peak |v₁|, |v₂| on the output grid", f"{g(m['peak_v_m_s2'][0])}, {g(m['peak_v_m_s2'][1])} m/s²"))
    if fp and "v" in fp:
        rows.append(("peak |v₁|, |v₂| between output samples (refined grid)",
                     f"{g(fp['v'][0]['peak'])}, {g(fp['v'][1]['peak'])} m/s² at t = "
                     f"{g(fp['v'][0]['t_s'])}, {g(fp['v'][1]['t_s'])} s"))
    rows += [
        ("|θ₂ - θ₂∗| (θ₂∗ = row 2 of K_p⁻¹)", f"{g(th['err_theta_2'])} m/px ({g(100 * th['rel_err_theta_2'])} %)"),
        (f"|θ₁ - θ₁∗(u)| over entries 1-2, closest member u = -θ₁,₃(end) = {g(th['u_closest'])} (entry 3 equal)",
         f"{g(th['err_theta_1_closest'])} m/px ({g(100 * th['rel_err_theta_1_closest'])} %)"),
        (f"|θ₁ - θ₁∗(u_SDU)| over entries 1-2, u_SDU = {g(th['u_sdu'])}", f"{g(th['err_theta_1_sdu'])} m/px"),
        ("θ₁,₃ - θ₁,₃∗(u_SDU) (dimensionless)", g(th.get("diff_theta_1_3_sdu"))),
        ("V_r range [min, max]; initial → final", f"[{g(V['min'])}, {g(V['max'])}]; {g(V['initial'])} → {g(V['final'])}"),
        ("largest rise of V_r between samples", f"{g(V['max_rise'])} ({g(V['max_rise_rel'])} of max)"),
        ("min |sin q₂| along the run", g(m["min_abs_sin_q2"])),
    ]
    d.table(["metric", "value"], rows)
    if fp:
        wins = fp["windows_s"]
        d.p(f"Peaks between output samples: a dedicated run of the main configuration with an output grid "
            f"{g(fp['factor'])} times finer (every {g(fp['spacing_s'])} s) over [t_(i-1), t_(i+1)] around every "
            f"output-grid local maximum of |τ_j| and |v_j| of at least {pct(fp['rel'])} of its peak (the "
            f"{g(fp['max_windows'])} largest per component; {len(wins)} window{'s' if len(wins) != 1 else ''} between t = {g(wins[0][0])} and {g(wins[-1][1])} s). "
            "The integrator's steps do not depend on the output grid (the rows come from its dense output), so this "
            f"is the main run sampled more finely: at the {g(fp['n_shared_samples'])} times both grids share, the two "
            f"agree to a relative {g(fp['max_rel_diff_shared'])}. A peak narrower than the output spacing and away "
            "from every output-grid maximum would still be missed.")
    d.p(f"Largest absolute value of every signal on the output grid, over the whole run and over the last {g(W)} s "
        "(boundedness):")
    d.table(["signal", "sup over the run", f"sup over the last {g(W)} s"],
            [(f"`{k}`", g(v["sup"]), g(v["sup_last"])) for k, v in inp.bounds.items()])
    dr = (inp.checks or {}).get("a_hat")
    if dr:
        lo = dr.get("long")
        d.p("Robot parameter estimates against the truth, and Theorem 2's bound |â_i - a_i| ≤ (2Γ_i V_r(0))^½ "
            f"with V_r(0) = {g(dr['V_r0'])} (the share of V_r(0) is ½ã_i(0)²/Γ_i / V_r(0); the σ part of V_r(0) is "
            f"{g(dr['sigma_part'])}):")
        hdr = ["i", "a_i", "â_i(0)/a_i", "â_i(end)/a_i", "range of â_i/a_i", "max |â_i - a_i| (at t)", "bound",
               "share of V_r(0)"] + ([f"â_i/a_i at {g(lo['t_end_s'])} s (long run)"] if lo else [])
        d.table(hdr, [[str(c["i"]), g(c["a"]), g(c["ratio_0"]), g(c["ratio_end"]),
                       f"[{g(c['ratio_min'])}, {g(c['ratio_max'])}]", f"{g(c['max_abs_err'])} ({g(c['t_max_s'])} s)",
                       g(c["bound"]), pct(c["share_of_V0"])]
                      + ([g(lo["ratio_end"][c["i"] - 1])] if lo else []) for c in dr["components"]])
    d.p(f"rms and max of |e_c| over successive {g(W)} s windows:")
    d.table(["window [s]", "rms |e_c| [px]", "max |e_c| [px]"],
            [(f"{g(w['t0'])}-{g(w['t1'])}", g(w["rms"]), g(w["max"])) for w in m["windows"]])
    return d


def _long_section(inp: ReportInputs) -> Optional[Section]:
    """The long-horizon check (no heading: it continues the key metrics); None without the long run."""
    d = Section()
    lo = (inp.studies or {}).get("long") or {}
    if not lo.get("windows"):
        return None
    d.p(f"Long-horizon check (same configuration, {g(lo['duration_s'])} s, output every {g(lo['output_dt'])} s"
        + ("" if lo["completed"] else f"; stopped at t = {g(lo['t_reached_s'])} s: {lo['reason']}") + "):")
    d.table(["window [s]", "rms |e_c| [px]", "max |e_c| [px]"],
            [(f"{g(w['t0'])}-{g(w['t1'])}", g(w["rms"]), g(w["max"])) for w in lo["windows"]])
    d.p(f"On its output grid (every {g(lo['output_dt'])} s): peak |τ| over the whole long run "
        f"{g(lo.get('peak_tau_Nm'))} N m, over its last window {g(lo.get('peak_tau_last_window_Nm'))} N m; min |sin q2| {g(lo.get('min_abs_sin_q2'))}; final relative error "
        f"of θ₂ {g(100 * lo['rel_err_theta_2']) if lo.get('rel_err_theta_2') is not None else 'n/a'} %.")
    if "long" in inp.figures:
        d.fig(inp.figures["long"])
    return d


def _figures_section(inp: ReportInputs) -> Section:
    """The section "Figures" (template ``figures.md.j2``): the paper's figures redrawn, those that were drawn."""
    figs = [inp.figures[stem] for stem in ("fig2_tracking_error", "fig3_image_trajectory", "fig4_torques",
                                           "fig5_theta", "fig6_a_hat", "fig7_lyapunov") if stem in inp.figures]
    return templates.section(PKG, "figures.md.j2", figs, figures=figs)


# The numbered items of "Ambiguities in the paper". Notes elsewhere (config provenance) refer to them as
# "(pitfalls N)"; the report replaces that by a reference to the item (see cite_items).
AMBIGUITIES = {
    1: "1. The sign of d_i (missing from Table 1)",
    2: "2. The camera offset y_c0 (not given)",
    3: "3. Initial filter states (\"all other initial states are nulls\")",
    4: "4. The adaptation gain γ = 10",
    5: "5. The joint-space cascade mixes spaces",
    6: "6. Smaller points",
}


def cite_items(note: str) -> str:
    """A note with its "(pitfalls N)" (a project note the reader cannot see) replaced by the item of this report's
    "Ambiguities in the paper" section that covers the same point.

    Parameters
    ----------
    note : str
        A provenance note of a configuration value.

    Returns
    -------
    str
        The note with each "(pitfalls N)" replaced by "(see “ITEM” above)", or removed if no item covers it.
    """
    def rep(mo: "re.Match[str]") -> str:
        k = int(mo.group(1))
        return f"(see “{AMBIGUITIES[k]}” above)" if k in AMBIGUITIES else ""
    return re.sub(r"\s*\(pitfalls?(?: item)? (\d+)\)", lambda mo: " " + rep(mo) if rep(mo) else "", note)


# long: one item per ambiguity of the paper, each with the study that settles it
def _ambiguities(inp: ReportInputs) -> Section:
    """The section "Ambiguities in the paper, the reading chosen, and the evidence"."""
    d = Section()
    s = inp.studies
    sd = inp.sdu
    d.h(2, "Ambiguities in the paper, the reading chosen, and the evidence")
    d.p("Each of items 1-5 gives the reading chosen, the alternative and the evidence from our runs; item 6 "
        "collects smaller points.")

    d.h(3, AMBIGUITIES[1])
    d.ul([
        "**Reading chosen:** eq. (41), θ̇_i = -γ_i sgn(d_i) e_ci Ψ_i, with sgn(d_i) from K_p's leading principal minors "
        "(d₁ = Δ₁, d₂ = Δ₂/Δ₁): the sign pattern is the prior knowledge the SDU design needs. "
        f"Used: sgn(d) = {g(inp.sdu['sgn_used'])}.",
        "**Alternative:** Table 1 as printed, θ̇_i = -γ_i e_ci Ψ_i, i.e. sgn(d) = (+1, +1).",
        f"**Evidence:** K_p = {_mat(sd['K_p'])} px/m; leading minors Δ = {g(sd['minors'])} → sgn(d) = "
        f"{g(sd['sgn_d'])}. SDU: S = {_mat(sd['S'])}, D = {_mat(sd['D'])}, U = {_mat(sd['U'])}; "
        "SPR certificate of eq. (36) for the minimal realization {A = -λ_c I, B = λ_c² I, C = I} of the error "
        "system's transfer W(s)S = λ_c²/(s + λ_c) S (not the 8-state (A_m, B_m1, C_m) of (36)): residual of "
        f"A'P + PA = -2Q, S B'P = C is {g(sd['spr_residual'])}, smallest eigenvalue of S {g(sd['spr_s_min_eig'])}; "
        f"and the analytic high-frequency constant λ_c³ λ_min(S) = lim ω² λ_min(Re W(jω) S) as ω → ∞ = "
        f"{g(sd['spr_hf_constant'])}, a closed form from λ_c and S, not a frequency sweep (Re W(jω) S = "
        "λ_c³/(λ_c² + ω²) S is positive definite at every ω exactly when S is). "
        + ("S > 0 and the certificate holds: the factorization is SPR-compatible."
           if (sd["spr_s_min_eig"] > 0 and sd["spr_hf_constant"] > 0 and sd["spr_residual"] < 1e-9)
           else "**The certificate fails.**")
        + (" " + _sign_sentence(s["sign"]) if s else ""),
    ])
    if s and "sign" in inp.figures:
        d.fig(inp.figures["sign"])

    d.h(3, AMBIGUITIES[2])
    ws, wa = inp.workspace, inp.workspace_alt
    d.ul([
        f"**Reading chosen:** y_c0 = y_cd(0) - K_p k(q(0)) = {g(inp.y_c0)} px, so the arm starts on the desired "
        "image point (e_c(0) = 0)." if inp.cfg.camera.y_c0 is None else
        f"**Reading chosen:** y_c0 = {g(inp.y_c0)} px, given in the configuration.",
        f"**Alternative:** y_c0 = 0, which starts with |e_c(0)| = {g(inp.y_c0_alt_e0)} px.",
        f"**Evidence:** desired path y_m = K_p⁻¹(y_cd - y_c0) has |y_m| ∈ [{g(ws['radius_min_m'])}, "
        f"{g(ws['radius_max_m'])}] m against the reachable annulus |l1-l2| = {g(ws['inner_m'])} < |y_m| < l1+l2 = "
        f"{g(ws['outer_m'])} m: " + ("reachable" if ws["reachable"] else "NOT reachable")
        + f"; the desired path itself needs |sin q2| ≥ {g(ws['desired_min_abs_sin_q2'])}, and the arm actually "
        f"kept |sin q2| ≥ {g(inp.metrics['min_abs_sin_q2'])}. With y_c0 = 0 the desired path would have "
        f"|y_m| ∈ [{g(wa['radius_min_m'])}, {g(wa['radius_max_m'])}] m ("
        + ("also reachable" if wa["reachable"] else "not reachable")
        + f", |sin q2| ≥ {g(wa['desired_min_abs_sin_q2'])}), so the choice mainly sets the initial error.",
    ])

    d.h(3, AMBIGUITIES[3])
    desc = {"zero": "\"zero\", the paper's literal nulls: x_r = Λ⁻¹y_c = Λ⁻¹v = L⁻¹ω = 0",
            "steady_state": "\"steady_state\", every filter at the equilibrium of the loop at rest before t = 0: "
                            "Λ⁻¹y_c = y_c(0)/λ₀, Λ⁻¹v = 0, x_r = J q̇(0), L⁻¹ω = ω(0⁻)/λ_c with the reference model "
                            "resting at r(0⁻) = y_cd(0)"}
    used = inp.filters_used
    other = "zero" if used == "steady_state" else "steady_state"
    f0 = inp.filt0
    items = [f"**Reading chosen:** {desc.get(used, used)}.", f"**Alternative:** {desc.get(other, other)}."]
    if s:
        items.append(f"**Evidence:** two runs of {g(s['plan']['filters_duration'])} s (output every "
                     f"{g(s['plan']['filters_output_dt'])} s); peaks over the first {g(s['plan']['filters_horizon'])} s:")
    d.ul(items)
    if s:
        f = s["filters"]
        d.table(["filters", "peak |e_c| [px]", "peak |τ| [N m]", "peak |v| [m/s²]", "|e_c| at end [px]",
                 "min |sin q2|", "completed"],
                [(k, g(f[k].get("e_c_px")), g(f[k].get("tau_Nm")), g(f[k].get("v_m_s2")),
                  g(f[k].get("e_c_at_end_px")), g(f[k].get("min_abs_sin_q2")),
                  g(f[k]["completed"]) + ("" if f[k]["completed"] else
                                          f" (stopped at t = {g(f[k]['t_reached_s'])} s: {f[k]['reason']}; peaks up to the stop)"))
                 for k in ("zero", "steady_state")])
        if "filters" in inp.figures:
            d.fig(inp.figures["filters"])
    if used == "steady_state":
        d.p("A finer point inside \"steady_state\": L⁻¹ω can start from r(0⁻) = y_cd(0) (chosen: the reference model "
            f"rests before t = 0), giving ω_f(0) = λ_c(y_cd(0) - y_c(0)) = {g(f0['omega_f0_r0minus'])} px/s, or from "
            f"r(0) = {g(f0['r0'])} px, giving λ_c(r(0) - y_c(0)) = {g(f0['omega_f0_r0'])} px/s. The run started from "
            f"ω_f(0) = {g(f0['omega_f0_used'])} px/s. The config has no switch for the r(0) variant, so no run compares "
            "the two here.")

    d.h(3, AMBIGUITIES[4])
    gm = inp.gamma_used
    gsrc = next((row for row in inp.params if row[0] == "`control.gamma_1`"), None)
    why = (f" (source: {gsrc[3]}; " + re.sub(r"\s*\(see “[^”]*” above\)", "", gsrc[4]) + ")") if gsrc else ""
    items = [f"**Reading chosen:** γ₁ = {g(gm[0])}, γ₂ = {g(gm[1])} in the unnormalized law (41), pixel units{why}. "
             "The paper's γ = 10 is available as `--preset paper`.",
             "**Alternative:** the paper's γ₁ = γ₂ = 10. Ψ is of order 10³-10⁵ px, so the effective adaptation rate "
             "γ|Ψ|² is enormous and the ODE becomes extremely stiff. Perhaps the paper used other units for the "
             "image coordinates; the text does not say."]
    if s:
        pr = s["gamma10_probe"]
        a, r4, mn = pr["dopri5"], pr["rk4"], pr["main"]
        items.append(
            f"**Evidence (γ = 10, filters at zero as in Sec. 6):** adaptive Dormand-Prince under a budget of "
            f"{g(s['plan']['probe_max_steps'])} steps for {g(a['duration_s'])} s: "
            + (f"stopped at t = {g(a['t_reached_s'])} s ({a['reason']})" if not a["completed"] else "completed")
            + f"; step sizes {g(a['h_min'])}-{g(a['h_max'])} s, {g(a['n_rhs'])} RHS evaluations, i.e. "
            f"{g(a['rhs_per_sim_s'])} per simulated second, against {g(mn['rhs_per_sim_s'])} for the main run "
            f"(steps {g(mn['h_min'])}-{g(mn['h_max'])} s)"
            + (f"; at that rate the main run's {g(inp.metrics['t_end_s'])} s would take about "
               f"{g(a['extrapolated_rhs_for_main_duration'])} evaluations ≈ "
               f"{human_s(a['extrapolated_wall_s_for_main_duration'])} of wall time at the main run's evaluation rate "
               f"({_main_rate(s)}){_shrink_phrase(inp)}"
               if a.get("extrapolated_wall_s_for_main_duration") else "")
            + f". Fixed-step RK4, dt = {g(r4.get('dt'))} s: "
            + (f"stopped at t = {g(r4['t_reached_s'])} s ({r4['reason']})." if not r4["completed"] else
               f"completed {g(r4['duration_s'])} s, max |e_c| {g(r4.get('max_e_c_px'))} px, max |θ| "
               f"{g(r4.get('max_abs_theta'))}."))
        items.append(f"**Sweep:** γ₁ = γ₂ over {g(s['plan']['sweep_gammas'][0])} … {g(s['plan']['sweep_gammas'][-1])}, "
                     f"{g(s['plan']['sweep_duration'])} s each, step budget {g(s['plan']['sweep_max_steps'])}, "
                     "all other settings as in the main run; run in parallel with `avservo.simulate_many`.")
    d.ul(items)
    if s:
        win = s["plan"]["window"]
        d.table(["γ", "completed", f"rms |e_c| last {g(win)} s [px]", "peak |e_c| [px]", "stays < 1 px after",
                 "RHS / sim. s", "h_min [s]", "note"],
                [(g(r["gamma"]), g(r["completed"]), g(r.get("rms_e_c_last_px")), g(r.get("max_e_c_px")),
                  tsec(r.get("time_below_1px_s"), r.get("t_end_s")) if r["completed"] else "n/a",
                  g(r.get("rhs_per_sim_s")), g(r.get("h_min")),
                  (_tol_note(inp, f"sweep/gamma={r['gamma']:g}") if r["completed"] else
                   f"stopped at t = {g(r['t_reached_s'])} s: {r['reason']}; "
                   + ("no output sample after t = 0, so no peak" if (r.get("n_output_samples") or 0) <= 1
                      else "peak is up to the stop")))
                 for r in s["gamma_sweep"]])
        if "gamma_sweep" in inp.figures:
            d.fig(inp.figures["gamma_sweep"])
        d.p(_gamma_choice_text(s, gm))

    d.h(3, AMBIGUITIES[5])
    cdesc = {"consistent": "\"consistent\": x_r = J(q) q̇_r is the state, ẋ_r = v + λ J σ (eq. (14)-(15) with the "
                           "Cartesian σ mapped to J σ), q̇_r = J⁻¹x_r, q̈_r = J⁻¹(ẋ_r - J̇ q̇_r)",
             "literal": "\"literal\": ẋ_r = v + λσ, the joint-space σ added to a Cartesian signal as Section 6 "
                        "writes it"}
    cu = inp.cascade_used
    co = "literal" if cu == "consistent" else "consistent"
    items = [f"**Reading chosen:** {cdesc.get(cu, cu)}.", f"**Alternative:** {cdesc.get(co, co)}."]
    if s:
        items.append("**Evidence:** " + _cascade_sentence(s["cascade"]))
    d.ul(items)
    if s and "cascade" in inp.figures:
        d.fig(inp.figures["cascade"])

    th = inp.metrics["theta"]
    d.add(templates.section(PKG, "smaller_points.md.j2", title=AMBIGUITIES[6], arm_g=inp.cfg.arm.g,
                            u_closest=th["u_closest"], u_sdu=th["u_sdu"], reference_model=_refmodel_sentence(inp),
                            tolerance=_tolerance_sentence(inp)))
    return d


def _refmodel_sentence(inp: ReportInputs) -> str:
    ycd = [float(x) for x in inp.cfg.initial.y_cd]
    r0 = inp.filt0.get("r0")
    if r0 is None:
        return f"**Reference-model start.** y_cd(0) = {g(ycd)} px; ẏ_cd(0) = 0 is read from \"nulls\"."
    gap = max(abs(a - b) for a, b in zip(ycd, r0))
    scale = max(1.0, max(abs(x) for x in ycd))
    if gap <= 1e-9 * scale:
        return (f"**The reference model starts on r.** y_cd(0) = r(0) = {g(ycd)} px; ẏ_cd(0) = 0 is read from "
                "\"nulls\".")
    return (f"**The reference model does not start at rest on r.** y_cd(0) = {g(ycd)} px while r(0) = {g(r0)} px, "
            "so y_cd has its own transient from the start; ẏ_cd(0) = 0 is read from \"nulls\".")


def _tol_note(inp: ReportInputs, name: str) -> str:
    """A table note for a run whose re-run at tighter tolerances disagrees (empty otherwise)."""
    r = next((x for x in ((inp.checks or {}).get("tolerance") or []) if x["name"] == name), None)
    if r is None or r.get("agrees") is None or r["agrees"]:
        return ""
    return (f"depends on the tolerance: at rtol {g(r['tight_rtol'])}, atol {g(r['tight_atol'])} the rms is "
            f"{g(r.get('rms_last_tight_px'))} px (see “Study setup”)" if r["method"] != "rk4" else
            f"depends on the step: at dt = {g(r['tight_dt'])} s the rms is {g(r.get('rms_last_tight_px'))} px")


def run_label(name: str) -> str:
    """A study run's name as the report writes it.

    Parameters
    ----------
    name : str
        The run's name in the studies, ``KIND/WHAT`` (e.g. ``sweep/gamma=0.5``, ``filters/zero``).

    Returns
    -------
    str
        The name in words (e.g. ``γ = 0.5``, ``filters = "zero"``); an unknown kind as given.
    """
    kind, _, what = name.partition("/")
    if kind == "sweep":
        return what.replace("gamma=", "γ = ")
    if kind == "filters":
        return f'filters = "{what}"'
    if kind == "cascade":
        return f'cascade = "{what}"'
    if kind == "sign":
        return "sgn(d) derived from K_p" if what == "derived" else "sgn(d) = (+1, +1)"
    if kind == "long":
        return "the long run"
    if kind == "probe":
        return f"the γ = 10 probe ({'Dormand-Prince' if what == 'dopri5' else 'RK4'})"
    return name


def main_tolerance_row(inp: ReportInputs) -> Optional[dict[str, Any]]:
    """The main run's tolerance re-run (studies' tol/tight) in the form of reproduce_checks.tolerance_row.

    Parameters
    ----------
    inp : ReportInputs
        The report's inputs (their studies' ``tolerance`` entry and the main run's metrics).

    Returns
    -------
    dict or None
        The row (name "main", tolerances, largest changes of e_c and τ relative to the run's rms and peak,
        whether they agree within 1 %), or None when the re-run did not complete or did not run.
    """
    tol = (inp.studies or {}).get("tolerance") or {}
    if tol.get("max_abs_diff_e_c_px") is None:
        return None
    ref = tol.get("rms_last_main_px")
    peak = max(inp.metrics["peak_tau_Nm"]) if inp.metrics.get("peak_tau_Nm") else None
    rel_e = tol["max_abs_diff_e_c_px"] / ref if ref else math.inf
    rel_t = tol["max_abs_diff_tau_Nm"] / peak if peak else math.inf
    sv = inp.cfg.solver
    return {"name": "main", "method": sv.method, "rtol": sv.rtol, "atol": sv.atol, "dt": sv.dt,
            "tight_rtol": tol["rtol"], "tight_atol": tol["atol"], "tight_dt": tol["dt"], "completed": True,
            "max_abs_diff_e_c_px": tol["max_abs_diff_e_c_px"], "rms_last_px": ref,
            "rms_last_tight_px": tol["rms_last_tight_px"], "rel_diff_e_c": rel_e, "rel_diff_tau": rel_t,
            "agrees": bool(rel_e < 0.01 and rel_t < 0.01)}


def _tolerance_sentence(inp: ReportInputs) -> str:
    sv = inp.cfg.solver
    txt = (f"**The integrator is not stated.** We use {sv.method}"
           + (f" with rtol {g(sv.rtol)}, atol {g(sv.atol)}" if sv.method != "rk4" else f" with dt = {g(sv.dt)} s") + ".")
    tol = (inp.studies or {}).get("tolerance") or {}
    mr = main_tolerance_row(inp)
    if mr is not None:
        what = (f"rtol {g(tol['rtol'])}, atol {g(tol['atol'])}" if tol["method"] != "rk4" else f"dt = {g(tol['dt'])} s")
        txt += (f" Re-running the main configuration with {what} changes e_c by at most "
                f"{g(tol['max_abs_diff_e_c_px'])} px and τ by at most {g(tol['max_abs_diff_tau_Nm'])} N m; the rms of "
                f"|e_c| in the last window goes from {g(tol['rms_last_main_px'])} to {g(tol['rms_last_tight_px'])} px. ")
        if mr["agrees"]:
            txt += (f"The largest change is {pct(mr['rel_diff_e_c'])} of that rms (and {pct(mr['rel_diff_tau'])} of "
                    "the peak |τ| in τ), so the main run's numbers are not integration artefacts.")
        else:
            txt += (f"**The largest change in e_c is {pct(mr['rel_diff_e_c'])} of the main run's rms |e_c| over the "
                    f"last window** ({pct(mr['rel_diff_tau'])} of the peak |τ| in τ).")
    elif tol:
        txt += f" The tightened-tolerance re-run did not complete ({tol.get('reason')})."
    ck = inp.checks or {}
    rows = ck.get("tolerance") or []
    if rows:
        cmp_ = [r for r in rows if r.get("rel_diff_e_c") is not None]
        agree = [r for r in cmp_ if r["agrees"]]
        bad = [r for r in cmp_ if not r["agrees"]]
        nore = [r for r in rows if r.get("rel_diff_e_c") is None]
        txt += (f" The same re-run for the {len(rows)} completed study run{'s' if len(rows) != 1 else ''} whose numbers "
                "the report quotes (table in “Study setup”): ")
        parts = []
        if agree:
            worst = max(agree, key=lambda r: max(r["rel_diff_e_c"], r["rel_diff_tau"]))
            parts.append(f"{len(agree)} change by less than {pct(ck.get('rel_ok', 0.01))} of their rms |e_c| over the "
                         f"last window (in e_c) and of their peak |τ| (in τ), at most "
                         f"{pct(max(worst['rel_diff_e_c'], worst['rel_diff_tau']))} ({run_label(worst['name'])}), so "
                         "their numbers are not integration artefacts either")
        if bad:
            one = len(bad) == 1
            parts.append("**" + ", ".join(f"{run_label(r['name'])} ({pct(r['rel_diff_e_c'])} in e_c, "
                                          f"{pct(r['rel_diff_tau'])} in τ; rms |e_c| over the last window "
                                          f"{g(r.get('rms_last_px'))} → {g(r.get('rms_last_tight_px'))} px)"
                                          for r in bad)
                         + (" changes by more: its numbers depend on the tolerance**" if one else
                            " change by more: their numbers depend on the tolerance**"))
        if nore:
            parts.append(", ".join(f"{run_label(r['name'])}: the re-run did not complete ({r.get('reason')})"
                                   for r in nore))
        txt += "; ".join(parts) + "."
        left = ck.get("not_rechecked") or []
        stop = ck.get("not_rechecked_stopped") or [False] * len(left)
        gone = [run_label(n) for n, x in zip(left, stop) if x]
        kept = [run_label(n) for n, x in zip(left, stop) if not x]
        not_rerun = ([f"the runs that stopped early ({', '.join(gone)}; their numbers are up to the stop)"] if gone else []) \
            + ([", ".join(kept)] if kept else []) + ["the sensing study", "the robustness maps"]
        txt += " Not re-run, and covered by no such claim: " + ", ".join(not_rerun[:-1]) + " and " + not_rerun[-1] + "."
    elif tol and inp.studies:
        txt += (" The study runs were not re-run at tighter tolerances, so this covers the main run only "
                "(not the studies, the sensing study or the robustness maps).")
    return txt


def _gamma_choice_text(s: dict[str, Any], gm: tuple[float, float]) -> str:
    sweep = s["gamma_sweep"]
    done = [r for r in sweep if r["completed"] and r.get("rms_e_c_last_px") is not None]
    if not done:
        return "No γ of the sweep completed; see the table."
    best = min(done, key=lambda r: r["rms_e_c_last_px"])
    cur = next((r for r in sweep if abs(r["gamma"] - gm[0]) <= 1e-12 * abs(gm[0])), None)
    txt = (f"Among the completed runs the smallest rms |e_c| over the last {g(s['plan']['window'])} s is "
           f"{g(best['rms_e_c_last_px'])} px at γ = {g(best['gamma'])} (peak {g(best.get('max_e_c_px'))} px). ")
    if cur is not None:
        txt += (f"The default γ = {g(gm[0])} gives {g(cur.get('rms_e_c_last_px'))} px (peak {g(cur.get('max_e_c_px'))} px, "
                f"{g(cur.get('rhs_per_sim_s'))} RHS evaluations per simulated second). ")
    txt += _gamma_trend(sweep, cur)
    return txt


def _gamma_trend(sweep: list[dict[str, Any]], cur: Optional[dict[str, Any]]) -> str:
    """What the sweep shows on either side of the default; the usual claim only if the data back it."""
    if cur is None or not cur["completed"] or cur.get("rms_e_c_last_px") is None:
        return "The default γ is not a completed run of the sweep, so the sweep cannot place it."
    c_rms = cur["rms_e_c_last_px"]
    small = [r for r in sweep if r["gamma"] < cur["gamma"]]
    large = [r for r in sweep if r["gamma"] > cur["gamma"]]

    def worse(r: Mapping[str, Any]) -> bool:
        return (not r["completed"]) or r.get("rms_e_c_last_px") is None or r["rms_e_c_last_px"] > c_rms

    small_worse = bool(small) and all(worse(r) for r in small)
    large_worse = bool(large) and all(worse(r) for r in large)
    stopped = [r for r in large if not r["completed"]]
    if c_rms < 1.0 and small_worse and large_worse:
        txt = "Every smaller γ of the sweep ends with a larger rms |e_c|; every larger γ ends with a larger rms or stops early"
        txt += (" (stopped early: γ = " + ", ".join(g(r["gamma"]) for r in stopped) + ")" if stopped else "")
        return txt + ". The default sits in the range where the error converges and the ODE stays cheap."
    parts = []
    better = [r for r in sweep if r is not cur and not worse(r)]
    if better:
        parts.append("γ = " + ", ".join(g(r["gamma"]) for r in better) + " end with a lower rms |e_c| than the default ("
                     + ", ".join(g(r["rms_e_c_last_px"]) for r in better) + " px)")
    if stopped:
        parts.append("γ = " + ", ".join(g(r["gamma"]) for r in stopped) + " stopped early")
    if c_rms >= 1.0:
        parts.append(f"the default's rms over the last window is {g(c_rms)} px, not below 1 px")
    return ("The sweep does not single out the default: " + "; ".join(parts) + ".") if parts else ""


SENSING_FIGS = ("sensing_noise", "sensing_rate", "sensing_latency", "sensing_drops")


def _fval(factor: str, v: float, base_rate: float) -> str:
    """A factor's value as the report writes it."""
    if factor == "noise":
        return f"σ = {g(v)} px"
    if factor == "rate":
        return f"{g(v)} Hz"
    if factor == "latency":
        n = int(v) if float(v).is_integer() else v
        return f"{g(n)} frame{'' if n == 1 else 's'} ({g(1e3 * v / base_rate)} ms)"
    if factor == "drops":
        return f"{g(100 * v)} % drops"
    return g(v)


def _reasons(c: dict[str, Any]) -> str:
    return "; ".join(f"{k}: {n}" if c["n_broken"] > 1 else k for k, n in c["reasons"].items())


def _interval(c: dict[str, Any]) -> str:
    if c.get("mean_rms_px") is None:
        return "n/a"
    if c.get("ci95_lo_px") is None:
        return "one run"
    return f"[{g(c['ci95_lo_px'])}, {g(c['ci95_hi_px'])}]"


def _runs_word(n: int) -> str:
    return "run" if n == 1 else "runs"


def _cell_phrase(c: dict[str, Any]) -> str:
    """rms of a cell in words: mean and interval, or how many runs stopped and how."""
    k, n = c["n_broken"], c["n_runs"]
    if k == n:
        when = (f"at t = {g(c['t_stop_min_s'])} s" if c["t_stop_min_s"] == c["t_stop_max_s"] else
                f"between t = {g(c['t_stop_min_s'])} and {g(c['t_stop_max_s'])} s")
        return f"**{k} of {n} {_runs_word(n)} stopped** {when} ({_reasons(c)})"
    txt = f"{g(c['mean_rms_px'])} px " + ("(one run)" if c.get("ci95_lo_px") is None else _interval(c))
    if k:
        txt += (f" over the {n - k} completed; **{k} of {n} {_runs_word(n)} stopped** between t = "
                f"{g(c['t_stop_min_s'])} and {g(c['t_stop_max_s'])} s ({_reasons(c)})" if k > 1 else
                f" over the {n - k} completed; **{k} of {n} runs stopped** at t = {g(c['t_stop_min_s'])} s "
                f"({_reasons(c)})")
    return txt


def _factor_verdict(f: str, fac: dict[str, Any], base_rate: float, cont: Optional[float]) -> str:
    cells = fac["cells"]
    ok = [c for c in cells if c["n_broken"] == 0]
    part = [c for c in cells if 0 < c["n_broken"] < c["n_runs"]]
    dead = [c for c in cells if c["n_broken"] == c["n_runs"]]
    parts = []
    if ok:
        parts.append("every run completes at " + ", ".join(_fval(f, c["value"], base_rate) for c in ok))
    if part:
        parts.append("some runs stop at " + ", ".join(f"{_fval(f, c['value'], base_rate)} ({c['n_broken']} of "
                                                      f"{c['n_runs']})" for c in part))
    if dead:
        parts.append("**every run stops** at " + ", ".join(_fval(f, c["value"], base_rate) for c in dead))
    txt = "; ".join(parts) + "."
    fin = [c for c in cells if c.get("mean_rms_px") is not None]
    if cont and fin:
        txt += (f" Mean rms over the completed runs relative to the continuous loop ({g(cont)} px): "
                + ", ".join(f"{_fval(f, c['value'], base_rate)} ×{g(c['mean_rms_px'] / cont)}" for c in fin) + ".")
    return txt[0].upper() + txt[1:]


def _seed_list(c: dict[str, Any]) -> str:
    return ", ".join("stopped" if x is None else g(x) for x in c["rms_per_seed_px"])


def _diagnostic_text(se: dict[str, Any]) -> str:
    dg = se.get("diagnostic")
    if not dg:
        return ""
    base_rate = se["base_rate_hz"]
    dflt = {c["value"]: c for c in se["factors"]["latency"]["cells"]}
    gf = dg["gamma_factor"]
    later: list[tuple[dict[str, Any], dict[str, Any]]]
    earlier: list[tuple[dict[str, Any], dict[str, Any]]]
    fixed, later, earlier, new_break, same_ok = [], [], [], [], []
    for c in dg["cells"]:
        a = dflt.get(c["value"])
        if a is None:
            continue
        a_dead, c_dead = a["n_broken"] == a["n_runs"], c["n_broken"] == c["n_runs"]
        if a_dead and c["n_broken"] == 0:
            fixed.append(c)
        elif a_dead and c_dead:
            (later if (c["t_stop_max_s"] or 0) > (a["t_stop_max_s"] or 0) else earlier).append((a, c))
        elif a["n_broken"] == 0 and c["n_broken"]:
            new_break.append((a, c))
        elif a["n_broken"] == 0 and c["n_broken"] == 0:
            same_ok.append((a, c))
    txt = (f"**Diagnostic (not a tuning):** the latency row again with γ₁, γ₂ × {g(gf)} (γ = {g(dg['gamma'])}), to test "
           "whether the fast adaptation is the latency-sensitive part. ")
    if fixed:
        txt += ("With the smaller gains the runs complete at " + ", ".join(_fval("latency", c["value"], base_rate)
                                                                        for c in fixed)
                + ", where every run with the default gains stops: there the fast adaptation is the latency-sensitive "
                  "part. ")
    if later or earlier:
        txt += ("At " + ", ".join(_fval("latency", c["value"], base_rate) for _, c in later + earlier)
                + " both gains stop: " + ", ".join(f"t = {g(a['t_stop_max_s'])} s → {g(c['t_stop_max_s'])} s"
                                                   for a, c in later + earlier)
                + (" (default → diagnostic); the smaller gains delay the stop but do not prevent it. " if later and not earlier
                   else " (default → diagnostic). "))
    if new_break:
        txt += ("Even without latency the smaller gains stop: "
                + ", ".join(f"{_fval('latency', c['value'], base_rate)}: {_cell_phrase(c)}" for _, c in new_break)
                + ", where the default gains complete. ")
    if not fixed:
        txt += (f"So adaptation {g(1 / gf)} times slower does not make the loop tolerate latency: the fast adaptation "
                "changes how fast the runs break, not whether they do.")
    return txt


def _vs_text(se: dict[str, Any]) -> str:
    vs = se["vs_update"]
    by: dict[float, dict[str, dict[str, Any]]] = {}
    for c in vs["cells"]:
        by.setdefault(c["rate_hz"], {})[c["vs_update"]] = c
    better_on, better_every, overlap, both_dead, only = [], [], [], [], []
    for rate, m in sorted(by.items()):
        a, b = m.get("every_tick"), m.get("on_frame")
        if a is None or b is None:
            continue
        a_dead, b_dead = a["n_broken"] == a["n_runs"], b["n_broken"] == b["n_runs"]
        if a_dead and b_dead:
            both_dead.append(rate)
            continue
        if a_dead or b_dead:
            only.append((rate, "every_tick" if a_dead else "on_frame"))
            continue
        ma, mb = a["mean_rms_px"], b["mean_rms_px"]
        disjoint = (a.get("ci95_lo_px") is not None and b.get("ci95_lo_px") is not None
                    and (a["ci95_hi_px"] < b["ci95_lo_px"] or b["ci95_hi_px"] < a["ci95_lo_px"]))
        if not disjoint and a.get("ci95_lo_px") is not None:
            overlap.append(rate)
        elif mb < ma:
            better_on.append((rate, ma, mb))
        else:
            better_every.append((rate, ma, mb))
    parts = []
    if both_dead:
        parts.append("both stop in every run at " + ", ".join(f"{g(r)} Hz" for r in both_dead))
    for rate, which in only:
        parts.append(f"only `{which}` stops in every run at {g(rate)} Hz")
    if better_on:
        parts.append("`on_frame` has the lower rms at " + ", ".join(f"{g(r)} Hz ({g(b)} against {g(a)} px)"
                                                                   for r, a, b in better_on))
    if better_every:
        parts.append("`every_tick` has the lower rms at " + ", ".join(f"{g(r)} Hz ({g(a)} against {g(b)} px)"
                                                                     for r, a, b in better_every))
    if overlap:
        parts.append("their intervals overlap at " + ", ".join(f"{g(r)} Hz" for r in overlap))
    txt = "; ".join(parts) + "." if parts else "No rate compared."
    txt = txt[0].upper() + txt[1:]
    default = se.get("vs_default", "on_frame")
    winner = "on_frame" if better_on and not better_every else "every_tick" if better_every and not better_on else None
    if winner == default:
        txt += f" Where the two differ, the default `{default}` tracks better: the data support the default."
    elif winner is not None:
        txt += f" **By this measure the data do not support the default `{default}`:** where the two differ, `{winner}` tracks better."
    chk = (se.get("convergence") or {}).get("on_frame_check")
    if chk and chk.get("max_diff_e_c_px") is not None:
        diff = chk["max_diff_e_c_px"]
        txt += (f" When the camera runs at the controller rate every tick has a frame and the two modes should coincide: "
                f"at T = {g(1e3 * chk['period_s'])} ms the runs "
                + ("are identical (max |Δe_c| = 0)" if diff == 0 else f"differ by at most {g(diff)} px in e_c")
                + ", so the convergence study above does not distinguish them.")
    return txt


def _sensing_conclusion(se: dict[str, Any]) -> str:
    base_rate = se["base_rate_hz"]
    cont = se["continuous"]["rms_e_c_last_px"]
    base = se["factors"]["rate"]["cells"]
    b60 = next((c for c in base if c["value"] == base_rate), None)
    dead = []
    part = []
    for f in ("noise", "rate", "latency", "drops"):
        for c in se["factors"][f]["cells"]:
            if c["n_broken"] == c["n_runs"]:
                dead.append(_fval(f, c["value"], base_rate))
            elif c["n_broken"]:
                part.append(f"{_fval(f, c['value'], base_rate)} ({c['n_broken']} of {c['n_runs']})")
    txt = (f"**Sampled-data loop (beyond the paper, see \"Sensing study\"):** with a "
           f"{g(se['controller_rate_hz'])} Hz controller and a {g(base_rate)} Hz camera without noise, latency or "
           "drops the loop " + ("completes" if b60 and not b60["n_broken"] else "**stops**")
           + (f" with rms |e_c| {g(b60['mean_rms_px'])} px over the last {g(se['window_s'])} s of {g(se['duration_s'])} s "
              f"(continuous loop: {g(cont)} px)" if b60 and b60.get("mean_rms_px") is not None else "") + ". ")
    if dead:
        txt += "Every run stops at: " + ", ".join(dead) + ". "
    if part:
        txt += "Some runs stop at: " + ", ".join(part) + ". "
    return txt


# long: the sensing study's factors, tables and diagnosis in the order the section reads
def _sensing_section(inp: ReportInputs) -> Optional[Section]:
    """The section "Sensing study"; None when the sensing study did not run."""
    d = Section()
    se = (inp.studies or {}).get("sensing")
    if not se:
        return None
    base_rate = se["base_rate_hz"]
    cont = se["continuous"]["rms_e_c_last_px"]
    W, T = se["window_s"], se["duration_s"]
    d.add(templates.section(PKG, "sensing_intro.md.j2", se=se))
    info = {"noise": "`vision.noise_std`, Gaussian per axis", "rate": "`vision.rate`",
            "latency": f"`vision.latency` = n / {g(base_rate)} s", "drops": "`vision.drop_rate`, Bernoulli per exposure"}
    for f, stem in zip(("noise", "rate", "latency", "drops"), SENSING_FIGS):
        fac = se["factors"][f]
        d.h(3, f"{fac['label'][0].upper() + fac['label'][1:]} ({info[f]})")
        d.p(_factor_verdict(f, fac, base_rate, cont))
        rows: list[tuple[str, ...]] = []
        for c in fac["cells"]:
            rows.append((_fval(f, c["value"], base_rate), g(c["n_runs"]), g(c["n_broken"]), g(c.get("mean_rms_px")),
                         _interval(c), _seed_list(c),
                         ("" if not c["n_broken"] else
                          f"{_reasons(c)}; t = {g(c['t_stop_min_s'])}" +
                          (f"-{g(c['t_stop_max_s'])}" if c["t_stop_max_s"] != c["t_stop_min_s"] else "") + " s")))
        if f == "latency" and se.get("diagnostic"):
            dg = se["diagnostic"]
            for c in dg["cells"]:
                rows.append((f"diagnostic γ × {g(dg['gamma_factor'])}: " + _fval(f, c["value"], base_rate),
                             g(c["n_runs"]), g(c["n_broken"]), g(c.get("mean_rms_px")), _interval(c), _seed_list(c),
                             ("" if not c["n_broken"] else
                              f"{_reasons(c)}; t = {g(c['t_stop_min_s'])}" +
                              (f"-{g(c['t_stop_max_s'])}" if c["t_stop_max_s"] != c["t_stop_min_s"] else "") + " s")))
        d.table(["cell", "runs", "stopped", f"mean rms |e_c| [px]", "95 % interval [px]",
                 "rms per seed [px] (seed order)", "stopped runs: reason; time"], rows)
        if f == "drops":
            df = [(c["value"], c.get("drop_fraction_completed")) for c in fac["cells"] if c["value"] > 0]
            df = [(v, x) for v, x in df if x is not None]
            if df:
                d.p("Realised fraction of dropped exposures over the completed runs: "
                    + ", ".join(f"{g(100 * x)} % at p = {g(100 * v)} %" for v, x in df) + ".")
        if f == "latency":
            txt = _diagnostic_text(se)
            if txt:
                d.p(txt)
        if stem in inp.figures:
            d.fig(inp.figures[stem])
    br = se.get("breakage") or {}
    if br.get("n_broken"):
        d.p(f"**How the runs break.** {br['n_broken']} of the {br['n_runs']} distinct runs above stopped"
            f" ({br['n_stop_before_1s']} of them within the first second; median stop time {g(br['t_stop_median_s'])} s). "
            + "; ".join(f"{k}: {n}" for k, n in br["reasons"].items()) + ". "
            f"The supervisor latched a safe stop in {br['n_safe_stop']} of them. "
            + (f"In {br['n_integrator_singular_no_safe_stop']} the integrator found |sin q2| below `solver.singular_tol` "
               f"= {g(inp.cfg.solver.singular_tol)} while the supervisor, which checks |sin q̃2| ≥ "
               f"`supervisor.sin_q2_min` = {g(inp.cfg.supervisor.sin_q2_min)} at every tick, never latched: the arm "
               "went from above the guard to the singularity between two ticks. " if br["n_integrator_singular_no_safe_stop"]
               else "")
            + f"Peak |τ| on the output grid before the stop: median {g(br['peak_tau_Nm_median'])} N m, largest "
            f"{g(br['peak_tau_Nm_max'])} N m (`actuator.tau_max` = "
            f"{'none' if inp.cfg.actuator.tau_max is None else g(list(inp.cfg.actuator.tau_max))}), against a peak of "
            f"{g(max(inp.metrics['peak_tau_Nm']))} N m on the main run's output grid: the loop goes unstable (most runs within a "
            "fraction of a second); it does not drift slowly into the singularity."
            if (br.get("t_stop_median_s") or 0) < 1.0 else
            f"{'none' if inp.cfg.actuator.tau_max is None else g(list(inp.cfg.actuator.tau_max))}), against a peak of "
            f"{g(max(inp.metrics['peak_tau_Nm']))} N m on the main run's output grid.")

    _sensing_designed(d, se)
    cv = se["convergence"]
    d.h(3, "Convergence to the continuous loop")
    d.p(f"Controller and camera at the same period T, exact sensing (no noise, latency, drops, quantization; exact "
        f"encoders), {g(cv['duration_s'])} s, against the continuous loop with the same configuration; both with "
        f"rtol = atol = {g(cv['rtol'])}. Error: max over the output grid of |e_c(sampled) - e_c(continuous)|; "
        "observed order: log2(err(T) / err(T/2)).")
    rows = [(g(1e3 * r["period_s"]), g(r["rate_hz"]), g(r.get("max_diff_e_c_px")),
             g(r.get("observed_order")) if r.get("observed_order") is not None else "-",
             "" if not r["broken"] else f"stopped: {r['reason']}") for r in cv["rows"]]
    d.table(["T [ms]", "rate [Hz]", "max |Δe_c| [px]", "observed order log2(err(2T) / err(T))", "note"], rows)
    orders = [r["observed_order"] for r in cv["rows"] if r.get("observed_order") is not None]
    if orders:
        first = all(0.8 <= o <= 1.3 for o in orders)
        d.p(f"Observed orders {', '.join(g(o) for o in orders)}: "
            + ("the sampled loop converges to the continuous one at first order, as the zero-order hold of the torque "
               "predicts." if first else "**not the first order expected from the zero-order hold of the torque.**"))
    if "sensing_convergence" in inp.figures:
        d.fig(inp.figures["sensing_convergence"])

    vs = se["vs_update"]
    d.h(3, "The visual servo between frames: `every_tick` against `on_frame`")
    dflt = se.get("vs_default", "on_frame")
    d.p(f"`vs_update = \"every_tick\"`{' (default)' if dflt == 'every_tick' else ''} runs the visual servo at "
        f"{g(se['controller_rate_hz'])} Hz on the held frame; `\"on_frame\"`{' (default)' if dflt == 'on_frame' else ''} "
        "runs it only at steps with a new frame and holds v in between. "
        f"{g(vs['duration_s'])} s runs, pixel noise σ = {g(vs['noise_px'])} px, {vs['seeds']} seeds per cell, rms |e_c| "
        f"over the last {g(vs['window_s'])} s, other sensing at its base.")
    rows = []
    for c in vs["cells"]:
        rows.append((f"{g(c['rate_hz'])} Hz", f"`{c['vs_update']}`", g(c["n_runs"]), g(c["n_broken"]),
                     g(c.get("mean_rms_px")), _interval(c), _seed_list(c),
                     "" if not c["n_broken"] else f"{_reasons(c)}; t = {g(c['t_stop_min_s'])}"
                     + (f"-{g(c['t_stop_max_s'])}" if c["t_stop_max_s"] != c["t_stop_min_s"] else "") + " s"))
    d.table(["camera", "vs_update", "runs", "stopped", "mean rms |e_c| [px]", "95 % interval [px]",
             "rms per seed [px]", "stopped runs: reason; time"], rows)
    d.p(_vs_text(se))
    if "sensing_vs_update" in inp.figures:
        d.fig(inp.figures["sensing_vs_update"])
    return d


def _params_section(inp: ReportInputs) -> Section:
    """The section "Parameters and their sources" (template ``parameters.md.j2``)."""
    return templates.section(PKG, "parameters.md.j2", K_p=_mat(inp.sdu["K_p"]), y_c0=inp.y_c0,
                             sgn_used=inp.sdu["sgn_used"], params=inp.params)


def _studies_setup(inp: ReportInputs) -> Section:
    """The section "Study setup" (when the studies ran)."""
    d = Section()
    assert inp.studies is not None  # the setup of the studies, when they ran
    p = inp.studies["plan"]
    d.h(2, "Study setup")
    se = inp.studies.get("sensing")
    d.p("All studies are variants of the main configuration (same camera, arm, reference and tolerances) and ran in "
        + (f"one parallel batch ({g(inp.wall.get('studies'))} s wall time)" if not se else
           "parallel batches through `avservo.simulate_many`, the sensing study in chunks "
           f"({g(se.get('wall_s'))} s of {g(inp.wall.get('studies'))} s wall time)")
        + (" in **quick** mode (shortened, for tests)." if p.get("quick") else "."))
    d.table(["study", "runs", "simulated time each", "budget"], [
        ("γ sweep", str(len(p["sweep_gammas"])), f"{g(p['sweep_duration'])} s", f"{g(p['sweep_max_steps'])} steps"),
        ("filter start", "2", f"{g(p['filters_duration'])} s (peaks over {g(p['filters_horizon'])} s)",
         f"{g(p['study_max_steps'])} steps"),
        ("γ = 10 probe, Dormand-Prince", "1", f"{g(p['probe_duration'])} s", f"{g(p['probe_max_steps'])} steps"),
        ("γ = 10 probe, RK4", "1", f"{g(p['probe_rk4_duration'])} s", f"dt = {g(p['probe_rk4_dt'])} s"),
        ("cascade reading", "2", f"{g(p['cascade_duration'])} s", f"{g(p['study_max_steps'])} steps"),
        ("sign of d_i", "2", f"{g(p['sign_duration'])} s", f"{g(p['study_max_steps'])} steps"),
        ("long horizon", "1", f"{g(p['long_factor'])} × the main run", f"{g(p['long_max_steps'])} steps"),
    ] + _sensing_setup_rows(inp) + _check_setup_rows(inp))
    _tolerance_table(d, inp)
    return d


def _check_setup_rows(inp: ReportInputs) -> list[tuple[str, str, str, str]]:
    ck = inp.checks or {}
    rows = []
    fp = ck.get("fine_peaks")
    if fp:
        rows.append(("check: peaks between output samples", "1",
                     f"{g(fp['windows_s'][-1][1])} s (output every {g(fp['spacing_s'])} s in the windows)",
                     "as the main run"))
    tr = ck.get("tolerance") or []
    if tr:
        rows.append(("check: study runs at tighter tolerances", str(len(tr)), "as each run",
                     f"rtol, atol ÷ {g(ck.get('tight_factor'))}"))
    ps = ck.get("probe_steps")
    if ps:
        rows.append(("check: γ = 10 probe, shorter budget", "1", "up to its stop", f"{g(ps['steps_first'])} steps"))
    return rows


def _tolerance_table(d: Section, inp: ReportInputs) -> None:
    rows = ([r for r in [main_tolerance_row(inp)] if r] + list((inp.checks or {}).get("tolerance") or []))
    if len(rows) < 2:
        return
    d.p("Tolerance check: each run against its re-run at tighter tolerances, on the same output grid; the change "
        "of e_c relative to the run's rms |e_c| over its last window (the main run's window, or half the run if "
        "shorter), and of τ relative to its peak |τ|.")

    def tol(r: Mapping[str, Any], tight: bool = False) -> str:
        k = "tight_" if tight else ""
        return (f"{g(r[k + 'rtol'])}, {g(r[k + 'atol'])}" if r["method"] != "rk4" else f"dt = {g(r[k + 'dt'])} s")
    d.table(["run", "rtol, atol", "re-run", "max |Δe_c| [px]", "rms |e_c| last window: run → re-run [px]",
             "Δe_c / rms", "Δτ / peak |τ|", "agrees"],
            [(("main run" if r["name"] == "main" else run_label(r["name"])), tol(r), tol(r, True),
              g(r.get("max_abs_diff_e_c_px")),
              f"{g(r.get('rms_last_px'))} → {g(r.get('rms_last_tight_px'))}" if r.get("rms_last_px") is not None
              else f"re-run stopped: {r.get('reason')}",
              pct(r.get("rel_diff_e_c")), pct(r.get("rel_diff_tau")),
              g(r.get("agrees")) if r.get("agrees") is not None else "n/a") for r in rows])


def _sensing_setup_rows(inp: ReportInputs) -> list[tuple[str, str, str, str]]:
    se = (inp.studies or {}).get("sensing")
    if not se:
        return []
    assert inp.studies is not None  # se came from the studies
    p = inp.studies["plan"]
    n_f = sum(len(f["cells"]) for f in se["factors"].values())
    n_d = len((se.get("diagnostic") or {}).get("cells") or [])
    rows = [(f"sensing: {n_f} cells in 4 factors" + (f" + {n_d} diagnostic cells" if n_d else ""),
             str(se["breakage"]["n_runs"] + 1), f"{g(se['duration_s'])} s (+ 1 continuous reference)",
             f"{g(p['sensing_max_steps'])} steps"),
            ("sensing: convergence", str(len(se["convergence"]["rows"]) + 1 + (1 if se["convergence"].get("on_frame_check") else 0)),
             f"{g(se['convergence']['duration_s'])} s", f"rtol = atol = {g(se['convergence']['rtol'])}"),
            ("sensing: vs_update", str(sum(c["n_runs"] for c in se["vs_update"]["cells"])),
             f"{g(se['vs_update']['duration_s'])} s", f"{g(p['sensing_max_steps'])} steps")]
    if se.get("designed"):
        runs = {n for f in se["designed"].values() for c in f["cells"] for n in c["runs"]}
        rows.append(("sensing: designed variant", str(len(runs)), f"{g(se['duration_s'])} s",
                     f"{g(p['sensing_max_steps'])} steps"))
    return rows


def _mat(a: npt.ArrayLike) -> str:
    import numpy as np
    a = np.atleast_2d(np.asarray(a, dtype=float))
    return "[" + "; ".join(", ".join(g(float(x), 4) for x in row) for row in a) + "]"


def _sensing_designed(d: Section, se: Mapping[str, Any]) -> None:
    """The paper's scheme as configured beside "paper, designed for the camera" in every factor cell (issue 17)."""
    ds = se.get("designed")
    if not ds:
        return
    base_rate = se["base_rate_hz"]
    d.h(3, "The paper's scheme designed for the camera, beside it")
    d.p("Every factor cell above run again with **paper, designed for the camera**: the real-camera variant "
        "(docs/real-camera.md) with the options and gains `avservo.design` chooses for that cell's camera by its default "
        "rules (docs/design.md), the same seeds and metric. Mean rms |e_c| [px] over the completed runs with the 95 % "
        "interval; stopped runs (excluded) counted.")
    rows: list[tuple[str, ...]] = []
    n_p = n_d = n_cells = n_better = 0
    for f in ("noise", "rate", "latency", "drops"):
        for cp, cd in zip(se["factors"][f]["cells"], ds[f]["cells"]):
            n_cells += 1
            n_p += cp["n_broken"]
            n_d += cd["n_broken"]
            better = (cd["n_completed"] and (not cp["n_completed"] or (
                cd.get("ci95_hi_px") is not None and cp.get("ci95_lo_px") is not None
                and cd["ci95_hi_px"] < cp["ci95_lo_px"])))
            n_better += bool(better)
            rows.append((se["factors"][f]["label"], _fval(f, cp["value"], base_rate),
                         _mean_interval(cp), f"{cp['n_broken']}/{cp['n_runs']}",
                         _mean_interval(cd), f"{cd['n_broken']}/{cd['n_runs']}"))
    d.table(["factor", "cell", "paper: rms |e_c| [px]", "paper: stopped", "designed: rms |e_c| [px]",
             "designed: stopped"], rows)
    d.p(f"Over these {n_cells} rows (the base cell appears once per factor) the paper's scheme stopped in {n_p} runs "
        f"and the designed variant in {n_d}; the designed variant's interval lies wholly below the paper's (or only it "
        f"completed runs) in {n_better} of the {n_cells} rows.")


def _mean_interval(c: Mapping[str, Any]) -> str:
    if c.get("mean_rms_px") is None:
        return "— (no completed run)"
    return f"{g(c['mean_rms_px'])} " + _interval(dict(c))
