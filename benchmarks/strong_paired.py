"""Paired comparison on the same sequences: the strong model minus each baseline, per episode.

Run: ``.venv/bin/python benchmarks/strong_paired.py docs/strong/eval/paper-5x5/episodes.csv ...``
(the ``episodes.csv`` that ``deeppack evaluate --out DIR`` writes; ``--also NAME`` adds a named
baseline besides the best one). Prints, per benchmark, the mean
per-episode difference in PE with the half-width of its 95 % confidence interval (normal
approximation), and the share of episodes where the strong model is better / worse.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("csv", nargs="+")
    p.add_argument("--agent-prefix", default="agent:")
    p.add_argument(
        "--also",
        action="append",
        default=[],
        help="a baseline to compare against besides the best one (repeatable), e.g. maxrects-bssf",
    )
    a = p.parse_args()
    print("| benchmark | strong | baseline | mean diff (pp) | 95 % CI | better | worse |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: |")
    for path in a.csv:
        pe: dict[str, dict[int, float]] = defaultdict(dict)
        bench = ""
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                bench = row["benchmark"]
                pe[row["policy"]][int(row["episode"])] = float(row["pe"])
        strong = [k for k in pe if k.startswith(a.agent_prefix) and "paper" not in k]
        if not strong:
            continue
        s = strong[0]
        ranked = sorted(
            (k for k in pe if not k.startswith(a.agent_prefix)), key=lambda k: -sum(pe[k].values())
        )
        chosen = ranked[:1] + [k for k in a.also if k in pe and k not in ranked[:1]]
        for base in chosen:
            eps = sorted(set(pe[s]) & set(pe[base]))
            d = [pe[s][e] - pe[base][e] for e in eps]
            n = len(d)
            mean = sum(d) / n
            sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1)) if n > 1 else float("nan")
            ci = 1.96 * sd / math.sqrt(n)
            better = sum(x > 1e-9 for x in d) / n
            worse = sum(x < -1e-9 for x in d) / n
            print(
                f"| {bench} | {s} | {base} | {100 * mean:+.2f} | ± {100 * ci:.2f} "
                f"| {100 * better:.1f} % | {100 * worse:.1f} % |"
            )


if __name__ == "__main__":
    main()
