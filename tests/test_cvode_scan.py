"""bench/cvode_scan.py's report logic (issue 22, item 2) on hand-made scan output: the reach rule,
the verdict (is a contender cheaper than an in-core method at every level), and that the section
states what the data say. The contenders themselves (bench/ode-contenders, built by bench/setup)
are not run here; bench/cvode_scan.py runs them."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import cvode_scan as S  # noqa: E402

HEADER = ("method tol n_rhs n_steps n_rejected n_jac n_lu max_err_e_c_px cpu_ms_median allocs_setup allocs_run "
          "deterministic stop")


def scan_text(points: dict[str, list[tuple[float, float, float]]], allocs: int = 0, det: int = 1) -> str:
    """Scan output with (tol, err, cpu) per method."""
    lines = [HEADER]
    for m, pts in points.items():
        for tol, err, cpu in pts:
            lines.append(f"{m} {tol:.3e} 1000 100 1 2 3 {err:.3e} {cpu:.2f} 5 {0 if m in S.CORE else allocs} {det} -")
    return "\n".join(lines)


def behaviour_text(methods) -> str:
    lines = ["method case stop t_stop rows_served last_row_t"]
    for m in methods:
        lines.append(f"{m} interrupt@50 interrupted 50.001 5001 50.00")
        lines.append(f"{m} nan-rhs@30 StepSizeCollapse_h_1e-14 30.000000 3000 29.99")
    return "\n".join(lines)


TOLS = (1e-3, 1e-6, 1e-9, 1e-12)
# errors reaching 1e-3 at tol 1e-3, 1e-5 at 1e-6, 1e-7 at 1e-9
ERRS = (5e-4, 5e-6, 5e-8, 1e-8)


def points(cpus, errs=ERRS):
    return [(t, e, c) for t, e, c in zip(TOLS, errs, cpus)]


def core(cpu=10.0):
    return {"dopri5": points([cpu] * 4), "tsit5": points([cpu] * 4), "bdf": points([cpu] * 4)}


def test_reach_needs_every_tighter_point():
    """A level is reached at the loosest tolerance from which every tighter point reaches it."""
    rows = S.parse_scan(scan_text({"dopri5": [(1e-3, 5e-4, 1.0), (1e-6, 2e-3, 2.0), (1e-9, 5e-4, 3.0)]}))
    got = S.at_levels(rows)["dopri5"]
    assert got[1e-3]["tol"] == 1e-9          # 1e-3 reaches it, but 1e-6 does not: the tighter one counts
    assert got[1e-5] is None


def render(pts, allocs=0, det=1):
    rows = S.parse_scan(scan_text(pts, allocs=allocs, det=det))
    return S.render(rows, S.parse_behaviour(behaviour_text(pts)), "Versions: x.", "cmd", 1.0, (0.0, 0.0, 0.0))


def test_verdict_finds_a_contender_cheaper_everywhere():
    pts = core() | {"cvode-bdf": points([5.0] * 4), "diffsol-bdf": points([5.0, 5.0, 20.0, 20.0])}
    ver = S.verdict(S.at_levels(S.parse_scan(scan_text(pts))))
    assert ver["cvode-bdf"] == {"dopri5": [], "tsit5": [], "bdf": [], "front": []}
    assert ver["diffsol-bdf"]["bdf"] == [1e-7]   # 20 ms at the level against 10 ms
    text = render(pts)
    assert "- cvode-bdf is cheaper than bdf at every level; it meets the core's rules as driven here" in text
    assert "| diffsol-bdf | not at 1e-7 | not at 1e-7 | not at 1e-7 | not at 1e-7 | 0.50x, 0.50x, 2.00x |" in text
    assert "cvode-bdf is cheaper than the front at every level and meets the core's rules as driven here: proposed" in text
    # the same run allocating while integrating is not proposed
    text = render(pts, allocs=3)
    assert "of the core's rules it allocates while integrating (up to 3 per run)" in text
    assert "cvode-bdf is cheaper than the front at every level, but does not meet the core's rules" in text


def test_a_level_not_reached_is_not_a_win():
    errs = (5e-4, 5e-6, 5e-6, 5e-6)     # never 1e-7 px
    pts = core() | {"diffsol-tsit45": points([1.0] * 4, errs)}
    rows = S.parse_scan(scan_text(pts, allocs=7, det=0))
    ver = S.verdict(S.at_levels(rows))
    assert ver["diffsol-tsit45"]["tsit5"] == [1e-7]
    text = render(pts, allocs=7, det=0)
    assert "No contender is cheaper than an in-core method at every level." in text
    assert "so none is proposed for the core: diffsol-tsit45 misses it at 1e-7 px." in text
    assert "| 1e-7 | diffsol-tsit45 | not reached (tightest 1e-12: 5e-06 px)" in text
    # allocations and determinism come from the rows: 7 per run, no round agreed
    assert "| diffsol-tsit45 | 5 | 7-7 (0.070-0.070; 3.50-3.50) | no: 0.001, 1e-06, 1e-09, 1e-12 |" in text


def test_an_in_core_method_short_of_a_level_is_named():
    """Beating a method that does not reach a level is said with that qualification."""
    pts = core() | {"cvode-adams": points([20.0] * 4)}
    pts["bdf"] = points([30.0] * 4, (5e-4, 5e-6, 5e-6, 5e-6))
    text = render(pts)
    assert "- cvode-adams is cheaper than bdf at every level (bdf does not reach 1e-7 px);" in text
    assert "cvode-adams misses it at 1e-3, 1e-5, 1e-7 px" in text
