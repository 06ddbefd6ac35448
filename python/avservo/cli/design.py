"""`avservo design CONFIG.toml --out DESIGNED.toml`: the real-camera variant designed for the config's camera
([`avservo.design()`][avservo.design.design]), written as a TOML config that carries its reasons as ``# design:`` comments.

Exit status: 0 done; 2 a bad option, config file or output path (nothing written, one line, no traceback).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from avservo.output.errors import UsageError, one_line

from .options import Parser, config_from_args, workers


def _trials(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer; expected 1 or more trials") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} is out of range; expected 1 or more trials")
    return v


def _seed(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer; expected a seed >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is out of range; expected a seed >= 0")
    return v


def _check_target(out: Path, force: bool) -> None:
    """Refuse an unusable --out before anything is computed."""
    if out.is_dir():
        raise UsageError(f"--out '{out}' is a directory; expected a file name such as designed.toml")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"--out '{out}': directory '{parent}' does not exist")
    if out.exists() and not force:
        raise UsageError(f"--out '{out}' exists; use --force to replace it")


def cmd_design(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo design`: design the variant for the config's camera, write it atomically, print the reasons."""
    import avservo
    from avservo import atomic
    if not args.search and (args.trials is not None or args.dask is not None or args.seed is not None):
        raise UsageError("--trials, --dask and --seed apply to the search: add --search")
    out = Path(args.out)
    _check_target(out, args.force)
    cfg, source, _ = config_from_args(args)
    kw: dict[str, Any] = {}
    if args.search:
        kw = {"trials": 24 if args.trials is None else args.trials, "seed": 0 if args.seed is None else args.seed,
              "dask": args.dask, "workers": args.workers}
    t0 = time.perf_counter()
    try:
        d = avservo.design(cfg, search=args.search, explain=True, **kw)
    except ValueError as e:  # ConfigError: a config the variant cannot run (e.g. another controller.kind)
        raise UsageError(f"{source}: {one_line(e)}") from None
    except OSError as e:  # a Dask scheduler that cannot be reached
        raise UsageError(f"--dask {args.dask}: {one_line(e)}") from None
    wall = time.perf_counter() - t0
    try:
        atomic.write_text(out, d.to_toml())
    except OSError as e:
        raise UsageError(f"cannot write --out '{out}': {one_line(e)}") from None
    how = (f"search: {kw['trials']} trials, seed {kw['seed']}" if args.search else "default rules")
    print(f"avservo design: {source}, {float(cfg.vision.rate):g} Hz camera, latency "
          f"{float(cfg.vision.latency) * 1e3:g} ms, noise {float(cfg.vision.noise_std):g} px ({how}, {wall:.1f} s)")
    for r in d.reasons:
        print("  " + r.line())
    print(f"avservo design: wrote {out} (run it with: avservo simulate {out})")
    sys.stdout.flush()
    return 0


def register(sub: argparse._SubParsersAction[Parser]) -> argparse.ArgumentParser:
    """Add `avservo design` and its options to the command line's subparsers."""
    s = sub.add_parser(
        "design", help="design the real-camera variant (gains and options) for the camera of a config",
        description=(
            "Design the real-camera variant of the paper's scheme for the camera in CONFIG.toml's [vision] section "
            "(rate, latency, noise, drops): delay compensation, the identification start, the reference blend, the "
            "adaptation gains and their discretization, each chosen by a rule of the sampled-loop analysis "
            "(docs/design.md), in seconds. --search refines gamma, mu_theta and the blend by a seeded Optuna search "
            "over simulated runs. Writes DESIGNED.toml, a config that loads and reproduces bit for bit, with the "
            "reason for every setting as a '# design:' comment, and prints the reasons."),
        epilog=("examples:  avservo design camera.toml --out designed.toml  |  avservo design camera.toml --out "
                "designed.toml --search --trials 24 --seed 0  |  avservo design camera.toml --out designed.toml "
                "--search --dask local.  Exit status: 0 done, 2 bad option, config or output path (nothing written)."))
    s.add_argument("config", metavar="CONFIG.toml", help="the config whose camera to design for (keys it omits come "
                   "from the preset named by its top-level 'preset' key, default 'default')")
    s.add_argument("--out", metavar="DESIGNED.toml", required=True, help="the designed config (written atomically)")
    s.add_argument("--force", action="store_true", help="replace DESIGNED.toml if it exists")
    s.add_argument("--search", action="store_true", help="refine the default design by a seeded search over runs "
                   "(needs the optional dependency optuna: pip install 'avservo[design]')")
    s.add_argument("--trials", metavar="N", type=_trials, default=None, help="search trials (default: 24; each "
                   "runs 3 seeds of solver.duration)")
    s.add_argument("--dask", metavar="local|ADDRESS", default=None, help="run the search's simulations on a "
                   "dask.distributed LocalCluster started here ('local') or the scheduler at ADDRESS "
                   "(tcp://HOST:PORT)")
    s.add_argument("--seed", metavar="S", type=_seed, default=None, help="the search's sampler seed (default: 0)")
    s.add_argument("--workers", metavar="N", type=workers, default=None,
                   help="parallel threads of the search (default: one per CPU core)")
    s.set_defaults(func=cmd_design, preset=None, duration=None)
    return s
