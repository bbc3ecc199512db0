"""Choose a rotation model on held-out turned strip cuts: mean PE of strong models (and their
ensembles) with turns allowed, with and without the transposition average, beside the turning
heuristics, on sequences disjoint from the benchmark seeds (910-940) and the trainer's seeds.

Usage: python benchmarks/rotation_select.py [--episodes 500] [--seed 424242] [--side 10]
    MODEL[@SYMMETRY][#KEY=VALUE ...] ...
    (MODEL: a strong model file or a shipped name; h:NAME for a heuristic, e.g. h:maxrects-bl-rot;
    each #KEY=VALUE is a deeppack.load option, e.g. rot-10x10@transpose#top_k=5#skip_margin=0.01)
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np
from _options import option_value  # benchmarks/, beside this script

import deeppack
from deeppack import policies
from deeppack.evaluate import evaluate
from deeppack.generators import make_generator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=424242)
    parser.add_argument("--side", type=int, default=10)
    parser.add_argument("specs", nargs="+")
    a = parser.parse_args()
    if a.seed < 1000:
        parser.error("--seed must be at least 1000 (the benchmarks use seeds below 1000)")
    gen, rng = make_generator("rot:strip"), np.random.default_rng(a.seed)
    seqs = [gen(rng, a.side, a.side).items for _ in range(a.episodes)]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {a.episodes} episodes")
    first = None
    for spec in a.specs:
        t0 = time.time()
        if spec.startswith("h:"):
            policy = policies.get(spec[2:])
        else:
            head, *opts = spec.split("#")
            path, _, sym = head.partition("@")
            kw: dict = {"symmetry": sym or "none"}
            for opt in opts:
                key, eq, value = opt.partition("=")
                if not eq:
                    parser.error(f"{spec}: an option is KEY=VALUE, got {opt!r}")
                kw[key] = option_value(value)
            policy = deeppack.load(path, **kw)
        pe = np.array([r.pe for r in evaluate(policy, a.side, a.side, seqs, rotation=True)])
        line = f"{spec}: {100 * pe.mean():.2f} %"
        if first is not None:
            d = 100 * (pe - first)
            line += f", {d.mean():+.2f} ± {1.96 * d.std(ddof=1) / math.sqrt(len(d)):.2f} vs first"
        first = pe if first is None else first
        print(f"{line} ({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
