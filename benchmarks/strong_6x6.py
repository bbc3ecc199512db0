"""The 6x6 strong model beside the baselines on 2000 held-out 6x6 guillotine-cut sequences.

Run: ``.venv/bin/python benchmarks/strong_6x6.py [POLICY ...]``. There is no named 6x6 benchmark;
the sequences are ``GuillotineCut()`` on 6 x 6 drawn from ``np.random.default_rng(6006)`` (the
training seeds are 12345 and 99000), the same for every policy.
"""

from __future__ import annotations

import sys

import numpy as np

from deeppack.evaluate import evaluate, summarize
from deeppack.generators import GuillotineCut
from deeppack.policies import get


def main() -> None:
    policies = sys.argv[1:] or ["agent:6x6", "max-contact", "maxrects-cp", "guillotine-bssf-sas"]
    gen, rng = GuillotineCut(), np.random.default_rng(6006)
    seqs = [gen(rng, 6, 6).items for _ in range(2000)]
    print("| policy | episodes | mean PE | 95 % CI | perfect |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for p in policies:
        s = summarize(evaluate(get(p), 6, 6, seqs))
        print(
            f"| {p} | {len(seqs)} | {100 * s.mean_pe:.2f} % | ± {100 * s.ci95:.2f} "
            f"| {100 * s.perfect:.1f} % |",
            flush=True,
        )


if __name__ == "__main__":
    main()
