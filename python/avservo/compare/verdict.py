"""The verdict of `avservo compare`: pairwise outcomes per cell and the sentences that state them.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Any, Mapping, Optional, Sequence

from avservo.compare.cases import BASELINES, DESIGNED, FACTORS, PAPER, PAPER_VARIANTS, label


#: The fewest completed runs from which a scheme's mean rms |e_c| gets an interval the verdict compares; below it
#: (in either scheme) two schemes are compared by their failure rates (Wilson intervals) instead.
MIN_COMPLETED = 5


WIN = ("wins", "wins_b_failed", "wins_failures")


LOSE = ("loses", "loses_a_failed", "loses_failures")


def _det(st: Mapping[str, Any]) -> bool:
    return bool(st.get("deterministic"))


def pair_outcome(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    """Scheme a against scheme b in one cell, from their cell statistics (docs/how-reports-reason.md).

    basis: which rule decided.
    - "deterministic": both schemes' runs are one deterministic run repeated (cell_stats' ``deterministic``):
      their values are compared, not intervals; "wins" / "loses" where a's value is below / above b's,
      "indistinguishable" where they are equal; "wins_b_failed" / "loses_a_failed" / "both_failed" where the
      run failed.
    - "failures": either scheme completed fewer than MIN_COMPLETED runs: the failure proportions are compared
      with their 95 % Wilson intervals; "wins_b_failed" / "loses_a_failed" where they separate and the worse one
      completed no run, "wins_failures" / "loses_failures" where they separate otherwise, "both_failed" when
      neither completed a run, else "indistinguishable".
    - "intervals": "wins" / "loses" where a's rms |e_c| interval lies wholly below / above b's, else
      "indistinguishable".
    ratio = mean(a) / mean(b) where both have completed runs. fail: "less" / "more" when a's failure proportion's
    Wilson interval lies wholly below / above b's."""
    na, nb = a["n_completed"], b["n_completed"]
    out: dict[str, Any] = {"ratio": None, "fail": None}
    if a["n_runs"] and b["n_runs"]:
        if a["failure_hi"] < b["failure_lo"]:
            out["fail"] = "less"
        elif a["failure_lo"] > b["failure_hi"]:
            out["fail"] = "more"
    if na and nb:
        ma, mb = a["mean_rms_px"], b["mean_rms_px"]
        out["ratio"] = ma / mb if mb > 0 else (1.0 if ma == mb else math.inf)
    if _det(a) and _det(b):
        out["basis"] = "deterministic"
        if na == 0 and nb == 0:
            out["outcome"] = "both_failed"
        elif na == 0:
            out["outcome"] = "loses_a_failed"
        elif nb == 0:
            out["outcome"] = "wins_b_failed"
        elif a["mean_rms_px"] < b["mean_rms_px"]:
            out["outcome"] = "wins"
        elif a["mean_rms_px"] > b["mean_rms_px"]:
            out["outcome"] = "loses"
        else:
            out["outcome"] = "indistinguishable"
            out["why"] = "equal values"
        return out
    if na < MIN_COMPLETED or nb < MIN_COMPLETED:
        out["basis"] = "failures"
        if na == 0 and nb == 0:
            out["outcome"] = "both_failed"
        elif out["fail"] == "more":
            out["outcome"] = "loses_a_failed" if na == 0 else "loses_failures"
        elif out["fail"] == "less":
            out["outcome"] = "wins_b_failed" if nb == 0 else "wins_failures"
        else:
            out["outcome"] = "indistinguishable"
            out["why"] = (f"fewer than {MIN_COMPLETED} completed runs, and the failure rates' Wilson intervals "
                          "overlap")
        return out
    out["basis"] = "intervals"
    la, ha, lb, hb = a["ci95_lo_px"], a["ci95_hi_px"], b["ci95_lo_px"], b["ci95_hi_px"]
    if ha < lb:
        out["outcome"] = "wins"
    elif la > hb:
        out["outcome"] = "loses"
    else:
        out["outcome"] = "indistinguishable"
        out["why"] = "the intervals overlap"
    return out


def best_outcome(by: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The controller with the lowest mean rms |e_c| in a cell, and the others whose interval overlaps its own
    (not distinguishable from it); controllers without a completed run are listed apart."""
    done = {k: v for k, v in by.items() if v["n_completed"]}
    none = [k for k, v in by.items() if not v["n_completed"]]
    if not done:
        return {"best": None, "tied": [], "all_failed": none}
    best = min(done, key=lambda k: done[k]["mean_rms_px"])
    b = done[best]
    tied = []
    for k, v in done.items():
        if k == best:
            continue
        if None in (b["ci95_hi_px"], v["ci95_lo_px"]) or not b["ci95_hi_px"] < v["ci95_lo_px"]:
            tied.append(k)
    return {"best": best, "tied": tied, "all_failed": none}


def _g(x: Any) -> str:
    from avservo.output.numbers import g
    return g(x)


def interval_text(mean: Optional[float], lo: Optional[float], hi: Optional[float], unit: str = "",
                  none: str = "no completed run", one: str = "one completed run") -> str:
    """'1.2 px [1.1, 1.3]'; 'none' without a value, the mean and '(one)' without an interval."""
    if mean is None:
        return none
    u = f" {unit}" if unit else ""
    if lo is None:
        return f"{_g(mean)}{u}" + (f" ({one})" if one else "")
    return f"{_g(mean)}{u} [{_g(lo)}, {_g(hi)}]"


def _ci(c: Mapping[str, Any]) -> str:
    if _det(c) and c["n_completed"]:
        return f"{_g(c['mean_rms_px'])} px (one deterministic run)"
    return interval_text(c["mean_rms_px"], c["ci95_lo_px"], c["ci95_hi_px"], "px")


def _fails(name: str, c: Mapping[str, Any]) -> str:
    return f"{label(name)} failed in {c['n_broken']} of {c['n_runs']} runs"


def _wilson(a: Mapping[str, Any], b: Mapping[str, Any]) -> str:
    return (f"{a['n_broken']} of {a['n_runs']} against {b['n_broken']} of {b['n_runs']} (95 % Wilson intervals "
            f"[{_g(a['failure_lo'])}, {_g(a['failure_hi'])}] and [{_g(b['failure_lo'])}, {_g(b['failure_hi'])}]")


def _head(A: str, B: str, k: str) -> str:
    """The start of a pair's sentence: who wins, who loses, or that they are not distinguishable."""
    if k in WIN:
        return f"**{A} wins** against {B}: "
    if k in LOSE:
        return f"**{A} loses** against {B}: "
    return f"{A} and {B} are not distinguishable: "


# long: one sentence per rule of pair_outcome (deterministic values, failure rates, intervals), each with its numbers
def pair_sentence(a_name: str, b_name: str, a: Mapping[str, Any], b: Mapping[str, Any],
                  o: Optional[Mapping[str, Any]] = None) -> str:
    """One sentence for a against b in a cell; every claim carries its numbers and the rule that decided it."""
    o = o or pair_outcome(a, b)
    A, B = label(a_name), label(b_name)
    k = o["outcome"]
    basis = o.get("basis", "intervals")
    if basis == "deterministic":
        def run(n: str, c: Mapping[str, Any]) -> str:
            return (f"{label(n)}'s run failed" if not c["n_completed"] else
                    f"{label(n)} {_g(c['mean_rms_px'])} px")
        head = (f"one deterministic run each (all {a['n_runs']} and {b['n_runs']} seeds identical), values compared: "
                f"rms |e_c| {run(a_name, a)}, {run(b_name, b)}")
        if o.get("ratio") is not None:
            head += f", ratio {A} / {B} = {_g(o['ratio'])}"
        if k == "both_failed":
            return f"{A} and {B} both failed: {head}."
        return _head(A, B, k) + head + ("." if k in WIN + LOSE else " (equal values).")
    if basis == "failures":
        few = (f"fewer than {MIN_COMPLETED} completed runs ({A} {a['n_completed']} of {a['n_runs']}, {B} "
               f"{b['n_completed']} of {b['n_runs']}), so failure rates are compared, not errors: ")
        if k == "both_failed":
            return f"{A} and {B} both failed in every run ({a['n_runs']} and {b['n_runs']})."
        if k == "wins_b_failed":
            return (f"**{A} wins** against {B}: {B} failed in all {b['n_runs']} runs, {A} completed {a['n_completed']} "
                    f"of {a['n_runs']} (rms |e_c| {_ci(a)}; failed {_wilson(a, b)} separate).")
        if k == "loses_a_failed":
            return (f"**{A} loses** against {B}: {A} failed in all {a['n_runs']} runs, {B} completed {b['n_completed']} "
                    f"of {b['n_runs']} (rms |e_c| {_ci(b)}; failed {_wilson(a, b)} separate).")
        s = _head(A, B, k) + few + (f"{A} fails less often, {_wilson(a, b)} separate)." if k == "wins_failures" else
                                    f"{A} fails more often, {_wilson(a, b)} separate)." if k == "loses_failures" else
                                    f"failed {_wilson(a, b)} overlap).")
        done = [f"{label(n)} rms |e_c| "
                + interval_text(c["mean_rms_px"], c["ci95_lo_px"], c["ci95_hi_px"], "px", one="")
                + f" over {c['n_completed']} completed run{'s' if c['n_completed'] > 1 else ''}"
                for n, c in ((a_name, a), (b_name, b)) if c["n_completed"]]
        if done:
            s = s[:-1] + "; " + ", ".join(done) + " (not compared)."
        return s
    nums = f"rms |e_c| {_ci(a)} against {_ci(b)}, ratio {A} / {B} = {_g(o['ratio'])}"
    s = _head(A, B, k) + nums + (" (the intervals separate)." if k in ("wins", "loses") else
                                 f" ({o.get('why', 'the intervals overlap')}).")
    parts = [_fails(n, c) for n, c in ((a_name, a), (b_name, b)) if c["n_broken"]]
    if parts:
        s = s[:-1] + "; " + " and ".join(parts) + " (excluded from the means)."
    if o.get("fail") in ("less", "more"):
        word = "less" if o["fail"] == "less" else "more"
        s += f" {A} fails {word} often: {_wilson(a, b)} separate)."
    return s


def best_sentence(by: Mapping[str, Mapping[str, Any]], o: Optional[Mapping[str, Any]] = None) -> str:
    """One sentence naming the controller with the lowest mean rms |e_c| in a cell (and any it ties with)."""
    o = o or best_outcome(by)
    if o["best"] is None:
        return "Every controller failed in every run of this cell."
    b = o["best"]
    s = f"Lowest mean rms |e_c|: {label(b)}, {_ci(by[b])}"
    if len(by) > 1 and len(o["all_failed"]) == len(by) - 1:
        return (s + f"; the only controller that completed any run: every other controller failed in every run of "
                f"this cell (" + ", ".join(f"{label(k)} {by[k]['n_broken']} of {by[k]['n_runs']}"
                                          for k in o["all_failed"]) + ").")
    if not o["tied"]:
        s += "; its interval separates from every other controller's."
    else:
        s += "; not distinguishable from " + ", ".join(f"{label(k)} ({_ci(by[k])})" for k in o["tied"]) + "."
    if o["all_failed"]:
        s += " No completed run: " + ", ".join(f"{label(k)} ({by[k]['n_broken']} of {by[k]['n_runs']} failed)"
                                               for k in o["all_failed"]) + "."
    return s


def level_name(factor: str, value: Any) -> str:
    """A factor's level in words, with its unit (e.g. "60 Hz, latency 1 frame")."""
    if factor == "rate_latency":
        r, lat = value
        return f"{_g(float(r))} Hz, latency {_g(float(lat))} frame{'' if float(lat) == 1 else 's'}"
    if factor == "drops":
        m, r = value
        if float(r) == 0.0:
            return "no dropped frames"
        return f"{_g(100 * float(r))} % dropped, " + ("in bursts (Gilbert)" if m == "gilbert" else "independently")
    unit = FACTORS[factor]["unit"]
    pre = {"noise": "noise", "scale_error": "scale error", "phi_error": "rotation error",
           "a_hat_ratio": "a_hat(0) ="}[factor]
    return f"{pre} {_g(float(value))}{(' ' + unit) if unit else ''}"


def cell_name(an: Mapping[str, Any], key: str) -> str:
    """The cell by the factor levels that define it ("nominal" for the nominal cell)."""
    if key == an["nominal"]:
        return "the nominal cell"
    names = []
    for f, fd in an["factors"].items():
        for lv in fd["levels"]:
            if lv["cell"] == key:
                names.append(level_name(f, tuple(lv["value"]) if isinstance(lv["value"], list) else lv["value"]))
    return " / ".join(dict.fromkeys(names)) or key


def _span(items: Sequence[tuple[Optional[float], str]]) -> str:
    """'ratio 0.31 at X to 0.8 at Y' for (ratio, cell name) pairs; one item: 'ratio 0.31 at X'."""
    fin = [(r, n) for r, n in items if r is not None and math.isfinite(r)]
    if not fin:
        return ""
    lo, hi = min(fin), max(fin)
    if lo == hi or len(fin) == 1:
        return f"ratio {_g(lo[0])} at {lo[1]}"
    return f"ratio {_g(lo[0])} at {lo[1]} to {_g(hi[0])} at {hi[1]}"


def _group(word: str, items: Sequence[tuple[Optional[float], str]], n_failed: int, who: str, of: str = "",
           n_rates: int = 0) -> str:
    extra = [x for x in (_span(items), f"in {n_failed} of them {who} failed in every run" if n_failed else "",
                         f"in {n_rates} of them on failure rates alone (fewer than {MIN_COMPLETED} completed runs)"
                         if n_rates else "") if x]
    return f"**{word} in {len(items)}{of}**" + (f" ({'; '.join(extra)})" if extra else "")


def _item_name(an: Mapping[str, Any], key: str, o: Mapping[str, Any]) -> str:
    n = cell_name(an, key)
    return n + " (one deterministic run each)" if o.get("basis") == "deterministic" else n


def duplicate_cells(an: Mapping[str, Any], a_name: str, b_name: str) -> dict[str, dict[str, Any]]:
    """The cells whose runs of a or of b are identical (cell_stats' ``signature``) to those of an earlier cell
    (the nominal cell first): cell -> {"who": the scheme(s) whose runs repeat, "same_as": that earlier cell}.
    A comparison there reuses the same runs of that scheme, so the summaries count it once (in the earlier cell)."""
    first: dict[tuple[str, str], str] = {}
    out: dict[str, dict[str, Any]] = {}
    for key, cd in an["cells"].items():
        by = cd["by_controller"]
        rep: list[str] = []
        same: Optional[str] = None
        for n in (a_name, b_name):
            sig = by[n].get("signature")
            if sig is None:
                continue
            j = first.setdefault((n, sig), key)
            if j != key:
                rep.append(n)
                same = same or j
        if rep:
            out[key] = {"who": rep, "same_as": same}
    return out


def _dup_clause(a_name: str, b_name: str, res: Sequence[tuple[str, Mapping[str, Any]]], an: Mapping[str, Any],
                dup: Mapping[str, Mapping[str, Any]], words: tuple[str, str], win: Sequence[str] = WIN,
                lose: Sequence[str] = LOSE) -> str:
    """The cells left out of the counts because a scheme's runs there repeat another cell's, said once."""
    if not dup:
        return ""
    groups: dict[tuple[tuple[str, ...], str], list[tuple[str, Mapping[str, Any]]]] = {}
    for k, o in res:
        if k in dup:
            groups.setdefault((tuple(dup[k]["who"]), dup[k]["same_as"]), []).append((k, o))
    parts = []
    for (who, same), items in groups.items():
        names = ", ".join(cell_name(an, k) for k, _ in items)
        if len(who) == 2:
            parts.append(f"{len(items)} cell{'s' if len(items) > 1 else ''} ({names}) where both schemes' runs are "
                         f"identical to those of {cell_name(an, same)}: the same comparison, counted there once")
        else:
            w, other = who[0], (b_name if who[0] == a_name else a_name)
            nw = sum(1 for _, o in items if o["outcome"] in win)
            nl = sum(1 for _, o in items if o["outcome"] in lose)
            parts.append(f"{len(items)} cell{'s' if len(items) > 1 else ''} ({names}) where {label(w)}'s runs are "
                         f"identical to those of {cell_name(an, same)} (the factor does not reach it): there only "
                         f"{label(other)}'s runs change, against {label(w)}'s same {an['cells'][same]['by_controller'][w]['n_runs']} "
                         f"runs counted once ({words[0]} {nw}, {words[1]} {nl} of them)")
    return " Not counted: " + "; ".join(parts) + "."


def summary_sentence(a_name: str, b_name: str, res: Sequence[tuple[str, Mapping[str, Any]]],
                     an: Mapping[str, Any], words: tuple[str, str] = ("wins", "loses"), what: str = "",
                     dup: Optional[Mapping[str, Mapping[str, Any]]] = None) -> str:
    """Over the cells: where a wins against b, where it loses, by how much (ratios of the means, a / b).
    words/what: for another metric than rms |e_c| ("lower", "higher"; what names it); there a cell where one of
    the two completed no run is not compared. dup: cells left out of the counts (duplicate_cells), said apart.
    A cell decided on one deterministic run each is named so."""
    A, B = label(a_name), label(b_name)
    dup = dup or {}
    allres = list(res)
    res = [(k, o) for k, o in allres if k not in dup]
    n = len(res)
    rms = words == ("wins", "loses")
    win, lose = (WIN, LOSE) if rms else (("wins",), ("loses",))
    w = [(o.get("ratio"), _item_name(an, k, o)) for k, o in res if o["outcome"] in win]
    lo = [(o.get("ratio"), _item_name(an, k, o)) for k, o in res if o["outcome"] in lose]
    ind = sum(1 for _, o in res if o["outcome"] == "indistinguishable")
    wf = sum(1 for _, o in res if o["outcome"] == "wins_b_failed") if rms else 0
    lf = sum(1 for _, o in res if o["outcome"] == "loses_a_failed") if rms else 0
    wr = sum(1 for _, o in res if o["outcome"] == "wins_failures") if rms else 0
    lr = sum(1 for _, o in res if o["outcome"] == "loses_failures") if rms else 0
    of = f" of {n} cells" + (" counted" if dup else "")
    parts = [_group(words[0], w, wf, B, of, wr) if w else f"{words[0]} in none of the {n} cells"
             + (" counted" if dup else ""), _group(words[1], lo, lf, A, n_rates=lr) if lo else f"{words[1]} in none"]
    if ind:
        parts.append(f"{'is ' if rms else ''}not distinguishable in {ind}")
    if rms:
        both = sum(1 for _, o in res if o["outcome"] == "both_failed")
        if both:
            parts.append(f"both failed in every run in {both}")
    else:
        nc = sum(1 for _, o in res if o["outcome"] in ("wins_b_failed", "loses_a_failed", "both_failed",
                                                        "wins_failures", "loses_failures"))
        if nc:
            parts.append(f"not compared in {nc} (no completed run of one of them)")
    return (f"{what}{A} against {B}: " + ", ".join(parts) + "."
            + _dup_clause(a_name, b_name, allres, an, dup, words, win, lose))


# the other metrics the verdict compares (the paper's scheme against the baselines): key of cell_stats, title
OTHER_METRICS = {"rms_tau": "Control effort (rms |τ|), ", "chatter_last": "Torque chatter (rms |dτ/dt|, last window), "}


def as_metric(st: Mapping[str, Any], key: str) -> dict[str, Any]:
    """A cell's statistics with another metric's mean and interval in the keys of the rms |e_c| (mean_rms_px,
    ci95_lo_px, ci95_hi_px), so that pair_outcome, best_outcome and the figures' series read it."""
    m = st[key]
    return {**st, "mean_rms_px": m["mean"], "ci95_lo_px": m["lo"], "ci95_hi_px": m["hi"]}


def verdict(an: Mapping[str, Any]) -> dict[str, Any]:
    """Per cell: the best controller and the outcome of the paper's scheme against each other controller; over
    the cells: a summary per baseline and per robust variant (docs/compare.md, "Verdict")."""
    ctrls = an["controllers"]
    per_cell: dict[str, Any] = {}
    for key, cd in an["cells"].items():
        by = cd["by_controller"]
        best = best_outcome(by)
        pairs, sents = {}, [best_sentence(by, best)]
        if PAPER in by:
            for other in ctrls:
                if other == PAPER:
                    continue
                a, b = (by[other], by[PAPER]) if other in PAPER_VARIANTS else (by[PAPER], by[other])
                an_, bn_ = (other, PAPER) if other in PAPER_VARIANTS else (PAPER, other)
                o = pair_outcome(a, b)
                pairs[other] = {**o, "a": an_, "b": bn_}
                sents.append(pair_sentence(an_, bn_, a, b, o))
        others = {m: {b: pair_outcome(as_metric(by[PAPER], m), as_metric(by[b], m)) for b in ctrls if b in BASELINES}
                  for m in OTHER_METRICS} if PAPER in by else {}
        per_cell[key] = {"best": best, "pairs": pairs, "sentences": sents, "other_metrics": others}
    summary = []
    if PAPER in ctrls:
        for other in ctrls:
            if other == PAPER:
                continue
            res = [(k, v["pairs"][other]) for k, v in per_cell.items()]
            a_, b_ = (other, PAPER) if other in PAPER_VARIANTS else (PAPER, other)
            dup = duplicate_cells(an, a_, b_)
            summary.append({"a": a_, "b": b_, "sentence": summary_sentence(a_, b_, res, an, dup=dup),
                            "counts": dict(Counter(o["outcome"] for k, o in res if k not in dup)),
                            "duplicates": dup})
    other_summary = []
    if PAPER in ctrls:
        for m, what in OTHER_METRICS.items():
            for b in ctrls:
                if b in BASELINES:
                    res = [(k, v["other_metrics"][m][b]) for k, v in per_cell.items()]
                    other_summary.append({"metric": m, "a": PAPER, "b": b, "sentence": summary_sentence(
                        PAPER, b, res, an, ("lower", "higher"), what, dup=duplicate_cells(an, PAPER, b))})
    best_counts = Counter(v["best"]["best"] for v in per_cell.values() if v["best"]["best"] is not None)
    return {"cells": per_cell, "summary": summary, "other_summary": other_summary, "best_counts": dict(best_counts),
            "designed": designed_targets(an)}


# ------------------------------------------------------------- the designed variant's targets (issue 17)

TARGET_LOWEST_SHARE = 2.0 / 3.0   # lowest mean rms |e_c|, intervals separating, in at least this share of cells
TARGET_NOMINAL_PX = 0.7           # mean rms |e_c| at the nominal cell at most this [px]


def _mean(st: Mapping[str, Any], key: str) -> Optional[float]:
    m = st.get(key)
    return None if m is None else m["mean"]


def designed_cell(by: Mapping[str, Mapping[str, Any]], nominal_mean: Optional[float]) -> dict[str, Any]:
    """The targets of "paper, designed for the camera" in one cell, from the cell statistics of every controller:
    no failed run; the lowest mean rms |e_c| with its interval separating from every other controller's (or the
    only controller that completed any run); peak torque and chatter (last window) no higher than Kelly's (means
    over the completed runs). ``limits``: the sentences that say, from the same numbers, what misses a target."""
    d = by[DESIGNED]
    others = {k: v for k, v in by.items() if k != DESIGNED}
    done = {k: v for k, v in others.items() if v["n_completed"]}
    out: dict[str, Any] = {"fails": d["n_broken"], "n_runs": d["n_runs"], "zero_fails": d["n_broken"] == 0,
                           "others_all_failed": not done, "limits": []}
    lim: list[str] = out["limits"]
    if d["n_broken"]:
        kinds = ", ".join(f"{n} {k}" for k, n in sorted(d["fail_kinds"].items()))
        lim.append(f"{d['n_broken']} of {d['n_runs']} runs failed ({kinds})")
    if not d["n_completed"]:
        out["lowest"] = False
        lim.append("no completed run")
    elif not done:
        out["lowest"] = True
        out["best_other"] = None
    else:
        best_other = min(done, key=lambda k: done[k]["mean_rms_px"])
        out["best_other"] = best_other
        b = done[best_other]
        # too few completed runs for an interval: compared by failure rates (Wilson), as pair_outcome does
        few = {k for k, v in done.items() if (v["n_completed"] < MIN_COMPLETED or d["n_completed"] < MIN_COMPLETED)
               and not (_det(v) and _det(d)) and d["failure_hi"] < v["failure_lo"]}
        out["fewer_failures"] = sorted(few)
        beat = [k for k, v in done.items() if k not in few and v["mean_rms_px"] <= d["mean_rms_px"]]
        overlap = [k for k, v in done.items() if k not in beat and k not in few and not (_det(v) and _det(d)) and not (
            d["ci95_hi_px"] is not None and v["ci95_lo_px"] is not None and d["ci95_hi_px"] < v["ci95_lo_px"])]
        out["lowest"] = not beat and not overlap
        if beat:
            lim.append("lower mean rms |e_c|: " + ", ".join(f"{label(k)} {_g(done[k]['mean_rms_px'])} px" for k in beat)
                       + f" against {_g(d['mean_rms_px'])} px")
        elif overlap:
            lim.append("the lowest mean, but its interval overlaps " + ", ".join(
                f"{label(k)}'s ({_ci(done[k])}, {done[k]['n_completed']} completed runs)" for k in overlap)
                + f" (its own: {_ci(d)})")
        if (beat or overlap) and nominal_mean:
            lim.append(f"its own rms |e_c| is {_g(d['mean_rms_px'] / nominal_mean)} × its value at the nominal cell")
        out["ratio_best_other"] = d["mean_rms_px"] / b["mean_rms_px"] if b["mean_rms_px"] else None
    if d["n_completed"] and nominal_mean:
        out["ratio_to_nominal"] = d["mean_rms_px"] / nominal_mean
    k = by.get("kelly")
    for key, name in (("peak_tau", "peak |τ|"), ("chatter_last", "chatter")):
        mine, kel = _mean(d, key), (_mean(k, key) if k is not None else None)
        if mine is None or kel is None:
            out[f"{key}_le_kelly"] = None
        else:
            out[f"{key}_le_kelly"] = mine <= kel
            if mine > kel:
                lim.append(f"{name} {_g(mine)} against Kelly's {_g(kel)} (ratio {_g(mine / kel)})")
    return out


def designed_targets(an: Mapping[str, Any]) -> Optional[dict[str, Any]]:
    """The designed variant's targets over the cells (None without it in the grid), and one sentence per target,
    every number counted from the cell statistics."""
    if DESIGNED not in an["controllers"]:
        return None
    nom = an["cells"][an["nominal"]]["by_controller"][DESIGNED]
    cells = {key: designed_cell(cd["by_controller"], nom["mean_rms_px"]) for key, cd in an["cells"].items()}
    n = len(cells)
    zero = [k for k, c in cells.items() if c["zero_fails"]]
    low = [k for k, c in cells.items() if c["lowest"]]
    alone = [k for k, c in cells.items() if c["others_all_failed"] and c["lowest"]]
    need = math.ceil(TARGET_LOWEST_SHARE * n)
    sent = []
    miss = [f"{cell_name(an, k)} ({c['fails']} of {c['n_runs']})" for k, c in cells.items() if not c["zero_fails"]]
    sent.append(f"**No failed run: {'met' if not miss else 'missed'}** — in {len(zero)} of {n} cells"
                + (f"; runs failed at {', '.join(miss)}." if miss else "."))
    s = (f"**Lowest mean rms |e_c|, interval separating from every other controller's: "
         f"{'met' if len(low) >= need else 'missed'}** — in {len(low)} of {n} cells (target: {need})")
    if alone:
        s += (f"; in {len(alone)} of them every other controller failed in every run ("
              + ", ".join(cell_name(an, k) for k in alone) + ")")
    sent.append(s + ".")
    nm = nom["mean_rms_px"]
    sent.append(f"**Nominal cell at most {_g(TARGET_NOMINAL_PX)} px: "
                f"{'met' if nm is not None and nm <= TARGET_NOMINAL_PX else 'missed'}** — {_ci(nom)}.")
    for key, name in (("peak_tau", "Peak torque"), ("chatter_last", "Torque chatter (last window)")):
        comp = [k for k, c in cells.items() if c[f"{key}_le_kelly"] is not None]
        ok = [k for k in comp if cells[k][f"{key}_le_kelly"]]
        sent.append(f"**{name} no higher than Kelly's: {'met' if len(ok) == len(comp) else 'missed'}** — in "
                    f"{len(ok)} of the {len(comp)} cells where both completed runs"
                    + (f"; higher at {', '.join(cell_name(an, k) for k in comp if k not in ok)}." if len(ok) < len(comp)
                       else "."))
    return {"cells": cells, "sentences": sent, "n_zero_fails": len(zero), "n_lowest": len(low), "lowest_needed": need,
            "n_cells": n}
