"""``deeppack sweep``: a hyper-parameter grid of the strong afterstate trainer on Ray Tune."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from . import size_arg

HELP = "sweep the strong trainer's hyper-parameters on Ray Tune (deeppack[ray]), best on held-out"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bin", type=size_arg("--bin"), default=(5, 5), help="bin WxH (5x5)")
    parser.add_argument(
        "--generator", default=None, help="training item generator (default: the preset's)"
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=[V1,V2,...]",
        help="a grid axis: a config field by its dotted path (as --set) and a JSON list of "
        "values, e.g. --param lr=[0.001,0.0003] --param 'net.hidden=[[64],[128,64]]'",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fixed overrides of every trial (as deeppack train --set)",
    )
    parser.add_argument(
        "--steps", type=int, default=20_000, help="decisions each trial trains for (20000)"
    )
    parser.add_argument("--seed", type=int, default=None, help="every trial's seed")
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="trials at once (a local Ray with this many CPUs; <= cores unless --force)",
    )
    parser.add_argument(
        "--address", default=None, help="Ray cluster address (ray://HOST:10001 or auto)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="sweep folder (default runs/sweep-GENERATOR-WxH__SEED__TIME): trials.csv, best/, "
        "trials/, tune/; a non-empty folder needs --force",
    )
    parser.add_argument(
        "--force", action="store_true", help="write into a non-empty --out; allow more workers"
    )


def run(args: argparse.Namespace) -> int:
    from ..fileio import check_out_dir
    from ..limits import MAX_TRAIN_CELLS, check_bin, check_workers
    from ..training import afterstate
    from ..training.common import apply_overrides, run_lock, run_name
    from ..training.sweep import grid, sweep

    W, H = check_bin(*args.bin, what="--bin")
    if W * H > MAX_TRAIN_CELLS:
        raise ValueError(f"--bin {W}x{H} is too large to train: at most {MAX_TRAIN_CELLS} cells")
    if args.steps < 1:
        raise ValueError(f"--steps must be at least 1, got {args.steps}")
    if not args.param:
        raise ValueError("give at least one --param KEY=[V1,V2,...] to sweep")
    check_workers(args.workers, args.force)
    base = afterstate.preset(W, H, args.generator)
    base = dataclasses.replace(base, max_steps=args.steps)
    if args.seed is not None:
        base = dataclasses.replace(base, seed=args.seed)
    base = apply_overrides(base, args.set)
    combos = grid(args.param)  # one-line errors before anything is written
    out = args.out or Path("runs") / run_name(f"sweep-{base.generator}-{W}x{H}", "sweep", base.seed)
    check_out_dir(out, args.force)
    print(f"{len(combos)} trials of {args.steps} decisions each, {args.workers} at once")
    out.mkdir(parents=True, exist_ok=True)
    with run_lock(out):
        res = sweep(base, args.param, out, workers=args.workers, address=args.address)
    print("| trial | overrides | best validation PE | round | decisions | s |")
    print("|---|---|---|---|---|---|")
    for r in res.rows:
        print(
            f"| {r['trial']} | {r['overrides']} | {r['val_pe']:.4f} | {r['round']} | "
            f"{r['steps']} | {r['seconds']:.0f} |"
        )
    print(f"best model: {res.best_model}")
    print(f"sweep folder: {out}")
    return 0
