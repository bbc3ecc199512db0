"""Choose the strip models' cut gate (``meta["cut_like"]["after"]``) on held-out sequences.

Each bin's default model (``agent:SxS``) is played with its cut gate off and with the gate
opening after ``k`` items for each ``k`` of ``--after``, on fresh sequences of every family the
issue names at that size (seeds ``--seed + 100 * side + family index``, disjoint from the named
benchmarks, whose seeds are below 2000), with the best of max contact, MaxRects-CP and
MaxRects-BSSF on the same sequences. Prints each family's mean PE, the paired difference to the
gate off and to the best heuristic (pp, 95 % CI), and the mean paired difference to the gate off
over the families: the selection rule is the highest mean with no family significantly worse.

    python benchmarks/cut_gate_select.py --side 10 --episodes 300 --after 2,3,4
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import deeppack
from deeppack.evaluate import evaluate, paired
from deeppack.generators import make_generator

FAMILIES = (
    "strip",
    "turned:strip",
    "cut",
    "squares",
    "small",
    "random",
    "mix:cut,strip,turned:strip,paper-random,small,squares",
)
HEURISTICS = ("max-contact", "maxrects-cp", "maxrects-bssf")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--side", type=int, default=10)
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--after", default="2,3,4")
    p.add_argument("--seed", type=int, default=787000)
    args = p.parse_args()
    side, n = args.side, args.episodes
    afters = [int(v) for v in args.after.split(",")]
    print(f"machine: {platform.machine()}, python {platform.python_version()}; {side}x{side}, {n}")
    t0 = time.time()
    gains: dict[int, list[float]] = {k: [] for k in afters}
    for i, family in enumerate(FAMILIES):
        gen = make_generator(family)
        rng = np.random.default_rng(args.seed + 100 * side + i)
        seqs = [gen(rng, side, side).items for _ in range(n)]
        off = deeppack.load(f"{side}x{side}")
        off.cut_fallback = None
        base = [r.pe for r in evaluate(off, side, side, seqs)]
        best, best_pe = None, None
        for h in HEURISTICS:
            pes = [r.pe for r in evaluate(h, side, side, seqs)]
            if best_pe is None or np.mean(pes) > np.mean(best_pe):
                best, best_pe = h, pes
        d, ci = paired(base, best_pe)
        line = f"{family[:12]:12s} {best} {100 * np.mean(best_pe):.2f}"
        line += f" | off {100 * np.mean(base):.2f}"
        line += f" ({100 * d:+.2f} ± {100 * ci:.2f})"
        for k in afters:
            pol = deeppack.load(f"{side}x{side}")
            pol.cut_after = k
            pes = [r.pe for r in evaluate(pol, side, side, seqs)]
            g, gci = paired(pes, base)
            d, ci = paired(pes, best_pe)
            gains[k].append(g)
            line += f" | k={k} {100 * np.mean(pes):.2f} vs off {100 * g:+.2f} ± {100 * gci:.2f}"
            line += f", vs best {100 * d:+.2f} ± {100 * ci:.2f}"
        print(line, flush=True)
    means = ", ".join(f"k={k} {100 * np.mean(v):+.2f}" for k, v in gains.items())
    print(f"mean paired difference to the gate off over the families: {means}")
    print(f"{time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
