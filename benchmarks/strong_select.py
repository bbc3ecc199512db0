"""Choose between candidate models on held-out strip-cut sequences, never on the benchmarks.

Run: ``.venv/bin/python benchmarks/strong_select.py --side 10 --episodes 2000 A.json B.json
maxrects-cp``. Draws ``--episodes`` fresh strip-cut sequences for a ``side x side`` bin with seed
``77000 + side`` (disjoint from the benchmarks' seeds, below 1000, and from the training and
validation seeds) and prints each candidate's mean PE with its 95 % CI and the paired difference
to the first candidate. Candidates are strong-model JSON paths or policy names. This is how the
shipped ensembles' members were chosen (see the README's strong-agent section).
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np

from deeppack import policies
from deeppack.agents.afterstate import load_model
from deeppack.evaluate import evaluate
from deeppack.generators import make_generator


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("candidates", nargs="+")
    p.add_argument("--side", type=int, default=10)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--generator", default="strip")
    a = p.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    rng = np.random.default_rng(77000 + a.side)
    gen = make_generator(a.generator)
    seqs = [gen(rng, a.side, a.side).items for _ in range(a.episodes)]
    print(f"\n{a.episodes} held-out {a.generator} sequences, {a.side} x {a.side}\n")
    print("| candidate | mean PE | 95 % CI | paired vs the first (pp) |")
    print("| --- | ---: | ---: | ---: |")
    first = None
    for spec in a.candidates:
        policy = load_model(spec) if spec.endswith(".json") else policies.get(spec)
        pe = np.array([r.pe for r in evaluate(policy, a.side, a.side, seqs)])
        first = pe if first is None else first
        d = (pe - first) * 100
        half = 1.96 * pe.std() / np.sqrt(len(pe)) * 100
        print(
            f"| {spec} | {pe.mean() * 100:.2f} % | ± {half:.2f} | "
            f"{d.mean():+.2f} ± {1.96 * d.std() / np.sqrt(len(d)):.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
