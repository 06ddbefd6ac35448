"""report.md and a self-contained report.html of `avservo compare`, from one
`avservo.output.document.Doc`.

The report is written once, as markdown: its skeleton is the template ``compare/templates/report.md.j2``,
whose named slots `build()` fills with one `Section` each; the verdict's
and the setup's fixed prose are the templates ``verdict.md.j2`` and ``setup.md.j2``. Every number comes from
the analysis dict of `avservo.compare.analyse()` (itself computed from the runs table); the verdict's
sentences are those of `avservo.compare.verdict()`.
"""
from __future__ import annotations

from typing import Any, Mapping

from avservo import compare
from avservo.output import templates
from avservo.output.document import Doc, Section, file_items, table
from avservo.output.numbers import g, human_s


#: The package that holds this report's templates (``compare/templates/``).
PKG = "avservo.compare"


def _ci(st: Mapping[str, Any]) -> str:
    return compare.interval_text(st["mean_rms_px"], st["ci95_lo_px"], st["ci95_hi_px"], none="—", one="")


def _mci(m: Mapping[str, Any]) -> str:
    return compare.interval_text(m["mean"], m["lo"], m["hi"], none="—", one="")


def _cellrow(st: Mapping[str, Any]) -> str:
    s = _ci(st)
    if st["n_broken"]:
        s += f" ({st['n_broken']}/{st['n_runs']} failed)"
    return s


def _fails(st: Mapping[str, Any]) -> str:
    return f"{st['n_broken']}/{st['n_runs']}"


def _level(f: str, v: Any) -> str:
    return compare.level_name(f, tuple(v) if isinstance(v, list) else v)


def build(an: Mapping[str, Any], meta: Mapping[str, Any], figs: Mapping[str, Any]) -> Doc:
    """The comparison report: the skeleton ``report.md.j2`` with every section in its slot.

    Parameters
    ----------
    an : mapping
        The analysis of `avservo.compare.analyse()`.
    meta : mapping
        command, version, base_source, wall_s, ran (runs run by this command; the others were already in
        DIR/store), run_wall_s, runs_per_s, engine, files [(name, what)], variants (dict), base
        (avservo.Config of the runs, before the grid's per-cell settings).
    figs : mapping of str to Figure
        The figures by stem (``compare_noise``, ...); a section whose figure is missing is written without it.

    Returns
    -------
    Doc
        The report (report.md and report.html through `avservo.output.document.write()`).
    """
    factors = Section()
    for f in ("noise", "rate_latency", "scale_error", "phi_error", "a_hat_ratio", "drops"):
        if f in an["factors"]:
            factors.add(_factor_section(an, f, figs))
    slots = {"verdict": _verdict(an), "designed": _designed_targets(an), "summary": _summary_table(an), "setup": _setup(an, meta),
             "factors": factors, "effort": _effort(an, figs), "failures": _failures(an, figs),
             "cost": _timing(an, meta)}
    return templates.compose(PKG, "report.md.j2", slots, an=an, meta=meta, session=_session(an, meta),
                             files=file_items(meta["files"]))


def _session(an: Mapping[str, Any], meta: Mapping[str, Any]) -> str:
    if not meta["ran"]:
        return (f"every run was already in `store/` (an earlier command ran them); this command wrote the outputs in "
                f"{human_s(meta['wall_s'])}.")
    who = "all of them" if meta["ran"] == an["n_runs"] else f"{meta['ran']} of them (the others were already in `store/`)"
    return (f"this command ran {who} in {g(meta['run_wall_s'])} s of wall time ({g(meta['runs_per_s'])} runs/s, "
            f"{meta['engine']}), {human_s(meta['wall_s'])} in all.")


def _verdict(an: Mapping[str, Any]) -> Section:
    """The section "Verdict" (template ``verdict.md.j2``)."""
    v = an["verdict"]
    base = [s for s in v["summary"] if s["a"] == compare.PAPER]
    var = [s for s in v["summary"] if s["a"] not in (compare.PAPER, compare.DESIGNED)]
    per_cell = ""
    if base:
        others = [s["b"] for s in base]
        rows = [[compare.cell_name(an, key)] + [_outcome_word(vc["pairs"][b]) for b in others]
                for key, vc in v["cells"].items()]
        per_cell = table(["cell"] + [f"paper against {compare.label(b)}" for b in others], rows)
    bc = v["best_counts"]
    lowest = ", ".join(f"{compare.label(k)} in {n} of {an['n_cells']}"
                       for k, n in sorted(bc.items(), key=lambda kv: -kv[1])) if bc else ""
    ov = an["overall"]
    failures = "; ".join(f"{compare.label(k)} {o['n_failed']} of {o['n_runs']} ({g(100 * o['failure_rate'])} %)"
                         for k, o in ov.items())
    return templates.section(
        PKG, "verdict.md.j2", n_cells=an["n_cells"], against_baselines=[s["sentence"] for s in base],
        per_cell=per_cell, variants=[s["sentence"] for s in var],
        effort=[s["sentence"] for s in v.get("other_summary") or []], lowest=lowest, failures=failures,
        nominal=_nominal_text(an), nominal_sentences=an["verdict"]["cells"][an["nominal"]]["sentences"])


_WORDS = {"wins": "wins", "loses": "**loses**", "indistinguishable": "not distinguishable",
          "wins_b_failed": "wins (the baseline failed in every run)",
          "loses_a_failed": "**loses** (the paper's scheme failed in every run)", "both_failed": "both failed"}


def _outcome_word(o: Mapping[str, Any]) -> str:
    w = _WORDS[o["outcome"]]
    return w + (f", {g(o['ratio'])}" if o.get("ratio") is not None else "")


def _nominal_text(an: Mapping[str, Any]) -> str:
    n = an["grid"]["nominal"]
    return (f"{g(n['rate'])} Hz camera, latency {g(n['latency'])} frames, noise {g(n['noise'])} px, exact calibration, "
            f"â(0) = {g(n['a_hat_ratio'])} a")


def _summary_table(an: Mapping[str, Any]) -> Section:
    """The section "Summary table"."""
    d = Section()
    d.h(2, "Summary table")
    nom = an["cells"][an["nominal"]]["by_controller"]
    cnt = {(s["a"] if s["a"] != compare.PAPER else s["b"]): s["counts"] for s in an["verdict"]["summary"]}
    rows = []
    for k in an["controllers"]:
        st = nom[k]
        o = an["overall"][k]
        c = cnt.get(k)
        if k == compare.PAPER or c is None:
            wl = "—"
        elif k in compare.PAPER_VARIANTS:
            wl = (f"{sum(c.get(x, 0) for x in compare.WIN)} / {sum(c.get(x, 0) for x in compare.LOSE)} / "
                  f"{c.get('indistinguishable', 0)} (variant against the paper)")
        else:
            wl = (f"{sum(c.get(x, 0) for x in compare.WIN)} / {sum(c.get(x, 0) for x in compare.LOSE)} / "
                  f"{c.get('indistinguishable', 0)}")
        rows.append((compare.label(k), _ci(st), _fails(st), f"{o['n_failed']}/{o['n_runs']}", _mci(st["rms_tau"]),
                     _mci(st["chatter_last"]), wl))
    d.table(["controller", "nominal: rms |e_c| [px], mean [95 % interval]", "nominal: failed",
             "failed, whole grid", "nominal: rms |τ| [N m]", "nominal: chatter [N m/s]",
             "cells: paper wins / loses / not distinguishable"], rows)
    return d


def _setup(an: Mapping[str, Any], meta: Mapping[str, Any]) -> Section:
    """The section "Setup" (template ``setup.md.j2``): the loop, the controllers, the grid and the metrics."""
    gr = an["grid"]
    var = meta["variants"]
    B = var["box_factor"]
    items = []
    for k in an["controllers"]:
        kind, lab, what = compare.CONTROLLERS[k]
        extra = ""
        if k == "paper_sigma":
            extra = (f" `robust.leakage = \"{var['leakage']}\"`, σ_θ = {g(var['sigma_theta'])} 1/s, "
                     f"σ_a = {g(var['sigma_a'])} 1/s (the leakage pulls θ and â toward their initial values).")
        elif k == "paper_deadzone":
            extra = (f" Rule: `dead_zone_e` = {g(var['dead_zone_e_per_px'])} × noise_std (per component of e_c; "
                     f"{g(var['dead_zone_e_per_px'])} standard deviations of the pixel noise of one axis) and "
                     f"`dead_zone_sigma` = {g(var['dead_zone_sigma_per_px'])} rad/s per px × noise_std "
                     "(docs/compare.md explains the choice); at zero noise it is the paper's scheme.")
        elif k == "paper_projection":
            extra = (f" Box from the initial values (B = {g(B)}): θ_1[0] and θ_2[1] (the sign-carrying entries) in "
                     f"[x0/B, B x0], the other m/px entries of θ within ±B s of x0 (s = the largest |θ(0)| entry in "
                     f"m/px), θ_1[2] (dimensionless) within ±B max(1, |x0|), â_i in [â_i(0)/B, B â_i(0)].")
        items.append(f"**{lab}** (`{k}`, `controller.kind = \"{kind}\"`): {what}." + extra)
    factors = [f"{an['factors'][f]['label']} (`{an['factors'][f]['field']}`): "
               + ", ".join(_level(f, lv["value"]) for lv in an["factors"][f]["levels"]) for f in an["factors"]]
    return templates.section(PKG, "setup.md.j2", base=meta["base"], grid=gr, controllers=items,
                             nominal=_nominal_text(an), factors=factors, interval=an["interval"],
                             fail_interval=an["fail_interval"])



def _factor_section(an: Mapping[str, Any], f: str, figs: Mapping[str, Any]) -> Section:
    """The section of one factor of the grid (empty for a factor with one level)."""
    d = Section()
    fd = an["factors"][f]
    levels = fd["levels"]
    if len(levels) < 2:
        return d
    ctrls = an["controllers"]
    d.h(2, f"{fd['label'][0].upper()}{fd['label'][1:]}")
    d.p(f"`{fd['field']}`; the other factors at the nominal cell. Mean rms |e_c| over the last "
        f"{g(an['grid']['window'])} s [px] with the 95 % interval; failed runs (excluded) in parentheses.")
    rows = []
    for lv in levels:
        by = an["cells"][lv["cell"]]["by_controller"]
        rows.append([_level(f, lv["value"])] + [_cellrow(by[k]) for k in ctrls])
    d.table(["level"] + [compare.label(k) for k in ctrls], rows)
    stem = f"compare_{f}"
    if stem in figs:
        d.fig(figs[stem])
    for lv in levels:
        d.p(f"**{_level(f, lv['value'])}**" + (" (the nominal cell)" if lv["cell"] == an["nominal"] else "") + ":")
        d.ul(an["verdict"]["cells"][lv["cell"]]["sentences"])
    return d


def _effort(an: Mapping[str, Any], figs: Mapping[str, Any]) -> Section:
    """The section "Control effort and torque chatter"."""
    d = Section()
    d.h(2, "Control effort and torque chatter")
    d.p("Against the pixel noise (the other factors nominal): rms |τ| over the run [N m] and the chatter rms |Δτ/Δt| "
        f"over the last {g(an['grid']['window'])} s [N m/s], means over the completed seeds with 95 % intervals.")
    ctrls = an["controllers"]
    rows = []
    for lv in an["factors"]["noise"]["levels"]:
        by = an["cells"][lv["cell"]]["by_controller"]
        for k in ctrls:
            st = by[k]
            rows.append((_level("noise", lv["value"]), compare.label(k), _mci(st["rms_tau"]), _mci(st["chatter_last"]),
                         _mci(st["chatter"]), _fails(st)))
    d.table(["level", "controller", "rms |τ| [N m]", "chatter, last window [N m/s]", "chatter, whole run [N m/s]",
             "failed"], rows)
    if "compare_effort" in figs:
        d.fig(figs["compare_effort"])
    return d


def _failures(an: Mapping[str, Any], figs: Mapping[str, Any]) -> Section:
    """The section "Failures"."""
    d = Section()
    d.h(2, "Failures")
    rows = []
    for k, o in an["overall"].items():
        fk = o["fail_kinds"]
        rows.append((compare.label(k), o["n_runs"], o["n_failed"], f"{g(100 * o['failure_rate'])} %",
                     *(fk.get(x, 0) for x in compare.FAIL_KINDS)))
    d.table(["controller", "runs", "failed", "failure rate", "safe stop", "stopped early (diverged)", "non-finite",
             "other error"], rows)
    cells = []
    for key, cd in an["cells"].items():
        parts = [f"{compare.label(k)} {st['n_broken']}/{st['n_runs']}" for k, st in cd["by_controller"].items()
                 if st["n_broken"]]
        if parts:
            cells.append(f"{compare.cell_name(an, key)}: " + ", ".join(parts))
    d.p("Cells with failed runs: " + ("none." if not cells else ""))
    if cells:
        d.ul(cells)
    if "compare_failures" in figs:
        d.fig(figs["compare_failures"])
    return d


def _timing(an: Mapping[str, Any], meta: Mapping[str, Any]) -> Section:
    """The section "Cost per run"."""
    d = Section()
    d.h(2, "Cost per run")
    gr = an["grid"]
    d.p(f"The core's wall time per {g(gr['duration'])} s run (`Result.stats['wall_time_s']`, measured in the batch: "
        f"{meta['engine']}, whatever else the machine ran meanwhile), recording every tick: median and largest over "
        "each controller's runs, the failed ones included.")
    d.table(["controller", "median [ms]", "max [ms]"],
            [(compare.label(k), g(1e3 * o["wall_median_s"]) if o["wall_median_s"] is not None else "n/a",
              g(1e3 * o["wall_max_s"]) if o["wall_max_s"] is not None else "n/a") for k, o in an["overall"].items()])
    return d


def markdown_summary(an: Mapping[str, Any]) -> str:
    """The verdict's summary sentences as markdown bullets (printed by the command).

    Parameters
    ----------
    an : mapping
        The analysis of `avservo.compare.analyse()`.

    Returns
    -------
    str
        One ``- sentence`` line per pair of the summary.
    """
    return "\n".join("- " + s["sentence"] for s in an["verdict"]["summary"])



# ------------------------------------------------- "paper, designed for the camera" (issue 17): its own section

def _designed_targets(an: Mapping[str, Any]) -> Section:
    """The designed variant against the paper's scheme, and issue 17's targets cell by cell
    (avservo.compare.designed_targets): met or missed, and the numbers that limit a missed one (an empty section
    without the designed variant in the grid)."""
    d = Section()
    t = an["verdict"].get("designed")
    if t is None:
        return d
    D = compare.DESIGNED
    d.h(2, "The paper's scheme designed for the camera")
    d.p(f"**{compare.label(D)}** (`{D}`): {compare.CONTROLLERS[D][2]}. Each cell's config for the paper's scheme "
        "is designed by `avservo.design` (default rules, no search); the runs use the same seeds as every other "
        "controller.")
    pair = [s for s in an["verdict"]["summary"] if s["a"] == D]
    if pair:
        d.ul([pair[0]["sentence"]])
    d.p("**Targets** (issue 17; a cell's lowest counts only where the designed variant's interval separates from "
        "every other controller's, or where no other controller completed a run):")
    d.ul(t["sentences"])
    rows = []
    for key, c in t["cells"].items():
        st = an["cells"][key]["by_controller"][D]
        bo = c.get("best_other")
        best = (f"{compare.label(bo)}, {_ci(an['cells'][key]['by_controller'][bo])}" if bo else
                "every other controller failed in every run")
        met = c["zero_fails"] and c["lowest"] and c["peak_tau_le_kelly"] is not False \
            and c["chatter_last_le_kelly"] is not False
        rows.append((compare.cell_name(an, key), _fails(st), _ci(st), best,
                     "yes" if c["lowest"] else "no", _yn(c["peak_tau_le_kelly"]), _yn(c["chatter_last_le_kelly"]),
                     "met" if met else "missed: " + "; ".join(c["limits"])))
    d.table(["cell", "failed", "rms |e_c| [px]", "best other controller", "lowest (separated)",
             "peak |τ| ≤ Kelly's", "chatter ≤ Kelly's", "targets"], rows)
    return d


def _yn(x: Any) -> str:
    return "—" if x is None else ("yes" if x else "no")
