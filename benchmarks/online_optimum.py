"""The exact online optimum on random items, and how close each policy gets on the same sequences.

Run: ``.venv/bin/python benchmarks/online_optimum.py --cache /tmp/online-5x5`` (needs
``pip install numba`` for the 5 x 5 tables: about 6 minutes on one core and 3.4 GB of tables,
written to ``--cache`` and reused; 2 x 2 to 4 x 4 take seconds with numpy).

Prints, for ``W*H`` independent items with sides uniform in ``1..W`` x ``1..H`` (the paper's random
items), the best expected PE any online policy can reach (``V_0`` of
:mod:`deeppack.solvers.online`), then evaluates the exact online-optimal policy and the
``--policy`` list on the ``random-5x5`` benchmark sequences: mean PE, its 95 % CI, the paired gap
to the optimum and the share of the optimum reached.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from deeppack import benchmarks, policies
from deeppack.evaluate import evaluate
from deeppack.generators import PaperRandom
from deeppack.policies.online_optimum import OnlineOptimalPolicy
from deeppack.solvers.online import cached_online_values


def tables_for(side: int, cache: Path | None) -> list[np.ndarray]:
    types, probs, n = PaperRandom().item_distribution(side, side)
    return cached_online_values(side, side, types, probs, n, cache)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cache", default=None, help="directory for the 5x5 tables (V_s{s}.npy)")
    p.add_argument("--max-side", type=int, default=5)
    p.add_argument(
        "--policy",
        action="append",
        default=None,
        help="policies to compare on random-5x5 (default: agent:random-5x5, agent:5x5, "
        "max-contact, maxrects-cp)",
    )
    a = p.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}, numpy {np.__version__}"
    )
    print("\n| bin | items | online optimum E[PE] | seconds |")
    print("| --- | ---: | ---: | ---: |")
    tables = None
    for side in range(2, a.max_side + 1):
        t0 = time.time()
        cache = Path(a.cache) if a.cache and side == 5 else None
        cached = bool(cache and (cache / "V_s0.npy").is_file())
        tables = tables_for(side, cache)
        v0 = float(tables[0][(1 << side * side) - 1])
        took = "tables from --cache" if cached else f"{time.time() - t0:.1f}"
        print(f"| {side}x{side} | {side * side} | {v0 * 100:.2f} % | {took} |")
    if a.max_side < 5:
        return
    bench = benchmarks.get("random-5x5")
    seqs = bench.sequences()
    opt = np.array([r.pe for r in evaluate(OnlineOptimalPolicy(5, 5, tables), 5, 5, seqs)])
    n = len(opt)
    print(f"\nrandom-5x5 benchmark, {n} sequences (the offline optimum is 100 % on every one)\n")
    print("| policy | mean PE | 95 % CI | paired gap to the online optimum (pp) | share of it |")
    print("| --- | ---: | ---: | ---: | ---: |")
    half = 1.96 * opt.std() / np.sqrt(n) * 100
    print(f"| online optimum (exact DP) | {opt.mean() * 100:.2f} % | ± {half:.2f} | 0 | 100 % |")
    for spec in a.policy or ["agent:random-5x5", "agent:5x5", "max-contact", "maxrects-cp"]:
        pe = np.array([r.pe for r in evaluate(policies.get(spec), 5, 5, seqs)])
        d = (pe - opt) * 100
        print(
            f"| {spec} | {pe.mean() * 100:.2f} % | ± {1.96 * pe.std() / np.sqrt(n) * 100:.2f} | "
            f"{d.mean():+.2f} ± {1.96 * d.std() / np.sqrt(n):.2f} | "
            f"{pe.mean() / opt.mean() * 100:.1f} % |"
        )


if __name__ == "__main__":
    main()
