"""Microseconds per decision of every heuristic at 5x5 and 40x40, through the evaluator.

Usage: python benchmarks/policies.py [--episodes-5 N] [--episodes-40 N] [--repeats R]

Runs each heuristic with :func:`deeppack.evaluate.evaluate` (one process) on the first episodes
of ``paper-5x5`` and ``strip-40x40``; "µs / decision" is the time spent inside ``policy.act``
(what the evaluator reports), "ms / episode" the whole episode with the env. Each figure is
the best of ``--repeats`` runs, since a shared machine only ever adds time.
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
    """Best ``(µs per decision inside act, ms per episode with the env)`` over ``repeats``."""
    b = benchmarks.get(bench)
    seqs = b.sequences(episodes)
    best_us, best_ms = float("inf"), float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        records = evaluate(policy, b.width, b.height, seqs)
        wall = time.perf_counter() - t0
        best_us = min(best_us, summarize(records).us_per_decision)
        best_ms = min(best_ms, 1e3 * wall / len(seqs))
    return best_us, best_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes-5", type=int, default=1000, help="paper-5x5 episodes")
    parser.add_argument("--episodes-40", type=int, default=200, help="strip-40x40 episodes")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, numpy {np.__version__}, one process"
    )
    print(
        f"paper-5x5: first {args.episodes_5} episodes; strip-40x40: first {args.episodes_40}; "
        f"best of {args.repeats}"
    )
    head = "µs / decision {0} | ms / episode {0}"
    print(f"| policy | {head.format('5x5')} | {head.format('40x40')} |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name in HEURISTICS:
        us5, ms5 = measure(name, "paper-5x5", args.episodes_5, args.repeats)
        us40, ms40 = measure(name, "strip-40x40", args.episodes_40, args.repeats)
        print(f"| {name} | {us5:.1f} | {ms5:.2f} | {us40:.1f} | {ms40:.2f} |")


if __name__ == "__main__":
    main()
