"""Robustness maps (avservo.robustness): the theory boundaries, and a quick run of every map with its tables,
figures and report section."""
from __future__ import annotations

import math

import numpy as np
import pyarrow.parquet as pq
import pytest

import avservo
from avservo.reproduce import robustness
from avservo.output.document import Doc


def test_sdu_boundary_and_sign_change_at_half_pi():
    cfg = avservo.preset("default")
    phi = np.array([-math.pi / 2 - 0.1, -1.0, 0.0, 1.0, math.pi / 2 + 0.1])
    d1, d2 = robustness.minors(cfg, phi)
    K = [avservo.camera_matrix(cfg.camera.model_copy(update={"phi": 1.0}))]
    assert d1[3] == pytest.approx(K[0][0, 0]) and d2[3] == pytest.approx(np.linalg.det(K[0]))
    s1, s2 = robustness.sgn_d(d1, d2)
    inside = avservo.sdu(K[0]).sgn_d
    assert list(s1[1:4]) == [inside[0]] * 3 and list(s2[1:4]) == [inside[1]] * 3
    assert s1[0] == s1[4] == -inside[0] and s2[0] == s2[4] == -inside[1]      # both flip beyond +-pi/2
    assert abs(robustness.minors(cfg, np.array([math.pi / 2]))[0][0]) < 1e-12 * abs(d1[2])
    assert np.all(d2 < 0)                                                     # Delta_2 never vanishes
    # the matching parameter u = U[0, 1] grows without bound at the limit
    u = [abs(robustness.u_of_phi(cfg, math.pi / 2 - d)) for d in (0.5, 1e-1, 1e-2, 1e-3)]
    assert all(b > 5 * a for a, b in zip(u[1:], u[2:])) and u[-1] > 1e3   # |u| ~ 2 / (pi/2 - phi)
    assert robustness.phis(robustness.MapPlan())[0] > -math.pi / 2 and robustness.phis(robustness.MapPlan())[-1] < math.pi / 2


def test_reachability_limit():
    cfg = avservo.preset("default")
    r = robustness.reach_limit_scale(cfg, duration=5.0)
    s = np.asarray(r["s_min"], dtype=float)
    assert np.all(np.isfinite(s)) and 0.05 < r["s_min_main"] < 1.0
    assert r["radius_max_m"] < r["outer_m"]


def test_quick_maps_tables_figures_section(tmp_path):
    cfg = avservo.preset("default")
    an, figs = robustness.reproduce_maps(cfg, tmp_path, quick=True, workers=2)
    mp = robustness.MapPlan.quick_plan()
    assert set(figs) == {"map_phi_scale", "map_phi_limit", "map_ahat_gamma", "map_theta_gamma"}
    for stem, f in figs.items():
        assert (tmp_path / f.path).is_file() and f.data[:4] == b"\x89PNG"
    n = {"phi_scale": mp.phi_n * len(mp.scales), "phi_limit": 2 * len(mp.near_deltas),
         "ahat_gamma": len(mp.ahat_ratios) * len(mp.gammas), "theta_gamma": len(mp.theta_eps) * len(mp.gammas)}
    for name, k in n.items():
        tab = pq.read_table(tmp_path / "maps" / name / "results.parquet")
        assert tab.num_rows == k == an[name]["n_runs"]
    assert sum(n.values()) == mp.n_runs()
    md = robustness.markdown(an, cfg, figs)
    for needle in ("## Robustness maps", "Why φ is limited to (−π/2, π/2)", "Δ_1 = −(f/Z) α_1 cos φ",
                   "sgn(d_1)", "Near the limit", "Quick mode", "figures/map_phi_scale.png", "ε = −1"):
        assert needle in md, needle
    d = Doc()
    d.add(robustness.section(an, cfg, figs))
    assert len(d.figures) == 4 and d.markdown() + "\n" == md
    html = d.to_html("t")
    assert '<h2 id="robustness-maps">Robustness maps</h2>' in html and html.count("data:image/png;base64,") == 4


def test_near_limit_cost_is_no_trend_where_the_step_budget_fixes_it():
    # issue 23 item 4: a budget-stopped run used the whole budget, so its evaluations per simulated second are
    # the budget's count over its stop time; only the runs the budget did not stop are compared
    from avservo.reproduce.robustness import _near_limit_reading

    def row(delta, status, t_end, n_rhs, reason=None):
        return {"delta": delta, "phi": 1.0, "status": status, "reason": reason, "t_end": t_end, "n_rhs": n_rhs,
                "rhs_per_sim_s": n_rhs / t_end}
    budget = "step budget of 30000 steps exhausted"
    rows = [row(0.3, "ok", 20.0, 22380), row(0.1, "ok", 20.0, 112720),
            row(0.01, "diverged", 0.24, 180002, budget), row(1e-06, "diverged", 0.27, 180002, budget)]
    txt = _near_limit_reading(rows)
    assert "grow from" not in txt and "750008" not in txt
    assert "Among the runs the step budget did not stop" in txt and "1119 at δ = 0.3" in txt
    assert "2 of the 4 runs (δ ≤ 0.01) stop on the step budget, after exactly 180002 evaluations each" in txt
    assert "fixed by the budget" in txt
