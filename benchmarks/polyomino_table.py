"""Irregular items: every mask-capable policy on the polyomino families, with paired differences
of each to max contact (the README's polyomino table).

Families: ``poly-cut-6x6`` and ``poly-cut-10x10`` (the bin cut into polyominoes of 3..6 cells,
perfectly packable), ``rot:poly-cut-10x10`` (the same cut with pieces turned, rotation allowed:
four orientations), ``tetromino-10x10`` and ``pentomino-10x10`` (free shapes, optimum unknown).
The strong agents are the shipped models of the family's bin (``agent:poly-cut-WxH`` when it is
shipped, and the rectangle model ``agent:WxH`` as a transfer check).

Usage: python benchmarks/polyomino_table.py [--episodes 300] [--family NAME ...]  (one process)
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import deeppack
from deeppack import policies
from deeppack.benchmarks import BENCHMARKS
from deeppack.evaluate import evaluate, summarize

FAMILIES = (
    "poly-cut-6x6",
    "poly-cut-10x10",
    "rot:poly-cut-10x10",
    "tetromino-10x10",
    "pentomino-10x10",
)
HEURISTICS = ("max-contact", "bottom-left-fill", "first-fit", "random")


def agents(side: int) -> dict[str, object]:
    """The strong models for a ``side x side`` bin that are shipped, by table name."""
    out = {}
    for name in (f"poly-cut-{side}x{side}", f"{side}x{side}"):
        try:
            out[f"agent:{name}"] = deeppack.load(name)
        except (FileNotFoundError, ValueError):
            continue
        if name.startswith("poly-cut"):  # d4 averaging was chosen on held-out seeds
            out[f"agent:{name} d4"] = deeppack.load(name, symmetry="d4")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--family", action="append", choices=FAMILIES, default=None)
    a = parser.parse_args()
    n = a.episodes
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {n} episodes per row")
    print("| family | policy | mean PE | 95 % CI | paired diff vs max-contact | s |")
    print("| --- | --- | ---: | ---: | --- | ---: |")
    for fam in a.family or FAMILIES:
        b = BENCHMARKS[fam]
        seqs = b.sequences(n)
        res = {}
        named = {h: policies.get(h) for h in HEURISTICS}
        named.update(agents(b.width))
        for label, pol in named.items():
            t0 = time.perf_counter()
            recs = evaluate(pol, b.width, b.height, seqs, rotation=b.rotation, desc=label)
            res[label] = (recs, time.perf_counter() - t0)
        base = np.array([r.pe for r in res["max-contact"][0]])
        for label, (recs, secs) in sorted(res.items(), key=lambda kv: -summarize(kv[1][0]).mean_pe):
            s = summarize(recs)
            d = np.array([r.pe for r in recs]) - base
            half = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
            diff = "" if label == "max-contact" else f"{100 * d.mean():+.2f} ± {100 * half:.2f}"
            print(
                f"| {fam} | {label} | {100 * s.mean_pe:.2f} | {100 * s.ci95:.2f} | {diff} | "
                f"{secs:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
