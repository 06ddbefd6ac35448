"""A parameter sweep: camera rotation phi against the adaptation gain gamma, with avservo.study.

The same spec as a TOML file runs with `avservo sweep spec.toml --out DIR` (docs/api.md, "Sweeps");
here it is a dict. The sweep is resumable: run this again with the same OUT and it runs nothing, it
reads the finished runs back. Writes OUT/study/ (results.parquet, one row per run, and the spec),
heatmaps of the metrics, and a small markdown table.

    python examples/sweep.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from avservo import atomic
from avservo import sweep
from avservo.sweep import figures as sweep_figures


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a small sweep (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)
    n_phi, n_gamma, T = (3, 2, 4.0) if args.quick else (9, 5, 20.0)

    spec = sweep.parse_spec({
        "base": {"preset": "default", "set": {"solver.duration": T}},
        "axis": [
            {"field": "camera.phi", "linspace": [-1.2, 1.2, n_phi]},
            {"name": "gamma", "field": ["control.gamma_1", "control.gamma_2"], "logspace": [1e-7, 1e-5, n_gamma]},
        ],
        "sweep": {"metrics": ["rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px"]},
    }, name="phi_gamma")
    tab = sweep.sweep(spec, out / "study")          # in-process, one thread per core; or runner=S.DaskRunner.local(2)
    cols = sweep.table_columns(tab)

    lines = ["| phi [rad] | gamma | status | rms \\|e_c\\|, last window [px] | peak \\|tau\\| [N m] |", "|---|---|---|---|---|"]
    for i in np.argsort(cols["run_id"]):
        lines.append(f"| {cols['camera.phi'][i]:.2f} | {cols['gamma'][i]:.2g} | {cols['status'][i]} | "
                     f"{cols['rms_e_c_last'][i]:.3g} | {cols['peak_tau'][i]:.3g} |")
    table = "\n".join(lines) + "\n"
    atomic.write_text(out / "sweep.md", f"# Sweep `{spec.name}`: {len(cols['run_id'])} runs of {T:g} s\n\n" + table)
    print(table)

    plan = sweep.make_plan(spec)
    figs = sweep_figures.sweep_figures(tab, plan, sweep.METRICS)
    paths = sweep_figures.save_all(figs, out / "figures", "png")   # each written atomically
    best = int(np.nanargmin(np.where(cols["status"] == "ok", cols["rms_e_c_last"], np.nan)))
    print(f"best: phi = {cols['camera.phi'][best]:.2f} rad, gamma = {cols['gamma'][best]:.2g}: "
          f"rms |e_c| {cols['rms_e_c_last'][best]:.3g} px")
    print(f"wrote {out}/study/results.parquet, sweep.md, " + ", ".join(f"figures/{p.name}" for p in paths))
    return tab


if __name__ == "__main__":
    main()
