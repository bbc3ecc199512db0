"""``deeppack reproduce``: the paper's Table I, Table II, Table II(c) and Fig. 6 in one command."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import with_extra_hint

HELP = "regenerate the paper's tables and Fig. 6 (ours beside the paper's numbers)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: a fresh runs/reproduce-YYYYmmdd-HHMMSS; the shipped "
        "docs/results only when named here, with --force as it is not empty)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty --out folder; allow --workers above the core count",
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help="cap on episodes per benchmark (default: all)"
    )
    parser.add_argument("--workers", type=int, default=1, help="processes to spread episodes over")
    parser.add_argument(
        "--policy",
        action="append",
        help="heuristic to include (repeatable; default: every registered one but random)",
    )
    parser.add_argument("--random", action="store_true", help="also run the random policy")
    parser.add_argument("--no-agent", action="store_true", help="leave out trained agents")
    parser.add_argument(
        "--no-beyond", action="store_true", help="leave out the strip-cut and 8x5 section"
    )
    parser.add_argument(
        "--pat",
        type=Path,
        default=None,
        help="folder with strip-cut files strip-{10,20,40}x*.jsonl to use instead of the "
        "shipped published ones (benchmarks pat-10x10, pat-20x20, pat-40x40)",
    )
    parser.add_argument("--no-plot", action="store_true", help="do not draw fig6.png")
    parser.add_argument(
        "--optimum-time-limit", type=float, default=10.0, help="CP-SAT seconds per sequence"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    from ..fileio import check_out_dir, fresh_dir
    from ..limits import check_workers
    from ..reproduce import ReproduceConfig, reproduce

    if args.episodes is not None and args.episodes < 1:
        raise ValueError("--episodes must be at least 1")
    check_workers(args.workers, args.force)
    out = check_out_dir(args.out, args.force) if args.out is not None else fresh_dir("reproduce")
    cfg = ReproduceConfig(
        out=out,
        episodes=args.episodes,
        workers=args.workers,
        policies=args.policy,
        include_random=args.random,
        agent=not args.no_agent,
        beyond=not args.no_beyond,
        pat=args.pat,
        optimum_time_limit=args.optimum_time_limit,
        plot=not args.no_plot,
        progress=not args.no_progress and sys.stderr.isatty(),
    )
    t0 = time.perf_counter()
    report = with_extra_hint(reproduce, cfg)
    print(report.markdown)
    names = ", ".join(str(p) for p in report.files)
    print(f"wrote {names} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0
