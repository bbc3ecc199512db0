"""Rotation on and off, policy by policy, on strip cuts with items turned (rot:strip-10x10) and
as cut (strip-10x10); paired differences to the best heuristic with turns allowed.

Usage: python benchmarks/rotation_table.py [--episodes 300]  (one process)
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np

import deeppack
from deeppack import policies
from deeppack.benchmarks import BENCHMARKS
from deeppack.evaluate import evaluate

POLICIES = {
    "agent:10x10": lambda: deeppack.load("10x10"),
    "agent:10x10 transpose": lambda: deeppack.load("10x10", symmetry="transpose"),
    "max-contact": lambda: policies.get("max-contact"),
    "first-fit": lambda: policies.get("first-fit"),
    "maxrects-cp (never turns)": lambda: policies.get("maxrects-cp"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    n = parser.parse_args().episodes
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {n} episodes per row")
    print("| benchmark | policy | turns | mean PE | paired diff vs best heuristic with turns |")
    print("| --- | --- | --- | ---: | --- |")
    for bench in ("rot:strip-10x10", "strip-10x10"):
        seqs = BENCHMARKS[bench].sequences(n)
        res = {}
        for name, make in POLICIES.items():
            for rot in (False, True):
                recs = evaluate(make(), 10, 10, seqs, rotation=rot)
                res[(name, rot)] = np.array([r.pe for r in recs])
        heuristics = [k for k in res if k[1] and not k[0].startswith("agent")]
        best = max(heuristics, key=lambda k: res[k].mean())
        for (name, rot), v in res.items():
            d = v - res[best]
            half = 1.96 * d.std(ddof=1) / np.sqrt(n)
            diff = f"{100 * d.mean():+.2f} ± {100 * half:.2f} vs {best[0]}"
            turns = "yes" if rot else "no"
            print(f"| {bench} | {name} | {turns} | {100 * v.mean():.2f} | {diff} |", flush=True)


if __name__ == "__main__":
    main()
