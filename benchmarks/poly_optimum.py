"""The offline optimum (CP-SAT with masks) on the polyomino families: how often it is proven in
the time limit, the PE it finds, and its time.

Usage: python benchmarks/poly_optimum.py [--sequences 5] [--time-limit 10]  (one worker)
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np

from deeppack.benchmarks import BENCHMARKS
from deeppack.solvers.offline import solve

FAMILIES = ("poly-cut-6x6", "poly-cut-10x10", "tetromino-10x10", "pentomino-10x10")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sequences", type=int, default=5)
    p.add_argument("--time-limit", type=float, default=10.0)
    a = p.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores; CP-SAT with 1 worker, "
        f"{a.time_limit:g} s limit, the first {a.sequences} sequences of each family"
    )
    print("| family | items | proven | mean PE found | mean bound | mean s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for fam in FAMILIES:
        b = BENCHMARKS[fam]
        seqs = b.sequences(a.sequences)
        opts = [solve(s, b.width, b.height, time_limit=a.time_limit) for s in seqs]
        print(
            f"| {fam} | {np.mean([len(s) for s in seqs]):.1f} | "
            f"{sum(o.proven for o in opts)}/{len(opts)} | "
            f"{100 * np.mean([o.pe for o in opts]):.1f} % | "
            f"{100 * np.mean([o.pe_bound for o in opts]):.1f} % | "
            f"{np.mean([o.seconds for o in opts]):.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
