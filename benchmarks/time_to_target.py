"""Time to target: training wall-clock seconds until validation PE first reaches a target.

From a finished run (its ``eval.csv``; validation time is included in the seconds):

    .venv/bin/python benchmarks/time_to_target.py --run DIR --target 0.91

Or by training until the target or the budget is reached (checking at every validation):

    .venv/bin/python benchmarks/time_to_target.py --bin 5x5 --preset paper --target 0.91 \
        --budget 900 --out runs/ttt-5x5

Prints the machine, the first validation that reached the target (or the best one within the
budget) and the command's figures as one Markdown table row.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
from pathlib import Path


def read_evals(run: Path) -> list[dict[str, float]]:
    with (run / "eval.csv").open() as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def report(run: Path, target: float) -> None:
    evals = read_evals(run)
    hit = next((e for e in evals if e["pe"] >= target), None)
    best = max(evals, key=lambda e: e["pe"])
    if hit:
        print(
            f"| {run} | {100 * target:.1f} % | reached at step {int(hit['step'])} after "
            f"{hit['seconds']:.0f} s (PE {100 * hit['pe']:.2f} %) |"
        )
    else:
        print(
            f"| {run} | {100 * target:.1f} % | not reached: best {100 * best['pe']:.2f} % at "
            f"step {int(best['step'])}, {best['seconds']:.0f} s; run ended at "
            f"{evals[-1]['seconds']:.0f} s |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a finished run directory")
    parser.add_argument("--target", type=float, default=0.91)
    parser.add_argument("--bin", default="5x5")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--budget", type=float, default=900.0, help="seconds of training")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    if args.run is not None:
        report(args.run, args.target)
        return

    import torch

    from deeppack.agents.dqn.config import make_config
    from deeppack.train import train

    torch.set_num_threads(1)
    W, H = (int(v) for v in args.bin.split("x"))
    cfg = make_config(args.preset, W, H)
    out = args.out or Path("runs") / f"ttt-{args.preset}-{W}x{H}"
    interval = cfg.schedule.eval_interval
    stop_at, resume = interval, False
    while True:
        result = train(cfg, out, resume=resume, progress=False, stop_at=stop_at)
        resume = True
        last = result.evals[-1]
        if last["pe"] >= args.target or result.seconds >= args.budget or not result.interrupted:
            break
        stop_at += interval
    report(out, args.target)


if __name__ == "__main__":
    main()
