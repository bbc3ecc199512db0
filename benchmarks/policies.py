"""Microseconds per decision of every heuristic at 5x5 and 40x40, through the evaluator.

Usage: python benchmarks/policies.py [--episodes-5 N] [--episodes-40 N] [--repeats R]

Runs each heuristic with :func:`deeppack.evaluate.evaluate` (one process) on the first episodes
of ``paper-5x5`` and ``strip-40x40``; "µs / decision" is the wall time spent inside
``policy.act`` (what the evaluator reports), "CPU µs / decision" this process's CPU time for the
whole run (env and policy) per decision, which other load on the machine inflates less. Each
figure is the best of ``--repeats`` runs, since a shared machine only ever adds time; the load
average is printed with the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from deeppack import benchmarks
from deeppack.evaluate import evaluate, summarize

HEURISTICS = [
    "first-fit",
    "max-contact",
    "random",
    "shelf",
    "shelf-next-fit",
    "skyline",
    "maxrects-bssf",
    "maxrects-bl",
    "maxrects-cp",
    "guillotine-bssf-sas",
]


def measure(policy: str, bench: str, episodes: int, repeats: int) -> tuple[float, float]:
    """Best ``(wall µs per decision inside act, CPU µs per decision with the env)``."""
    b = benchmarks.get(bench)
    seqs = b.sequences(episodes)
    best_act, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        records = evaluate(policy, b.width, b.height, seqs)
        cpu = time.process_time() - t0
        decisions = sum(r.decisions for r in records)
        best_act = min(best_act, summarize(records).us_per_decision)
        best_cpu = min(best_cpu, 1e6 * cpu / decisions)
    return best_act, best_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes-5", type=int, default=1000, help="paper-5x5 episodes")
    parser.add_argument("--episodes-40", type=int, default=200, help="strip-40x40 episodes")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, numpy {np.__version__}, one process, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"paper-5x5: first {args.episodes_5} episodes; strip-40x40: first {args.episodes_40}; "
        f"best of {args.repeats}"
    )
    head = "µs / decision {0} | CPU µs / decision {0}"
    print(f"| policy | {head.format('5x5')} | {head.format('40x40')} |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name in HEURISTICS:
        act5, cpu5 = measure(name, "paper-5x5", args.episodes_5, args.repeats)
        act40, cpu40 = measure(name, "strip-40x40", args.episodes_40, args.repeats)
        print(f"| {name} | {act5:.1f} | {cpu5:.1f} | {act40:.1f} | {cpu40:.1f} |", flush=True)


if __name__ == "__main__":
    main()
