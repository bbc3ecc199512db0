"""The strong models with a skip margin: PE on each benchmark for each margin, paired against
margin 0 and against max contact.

Usage: python benchmarks/skip_margin.py [--episodes 200] [--margins 0,0.005,0.01,0.02]
       [--benchmark NAME ...] [--held-out SEED]

A margin ``m`` makes the agent skip only when skip scores more than ``m`` (a share of the bin)
above its best placement (``deeppack.load("WxH", skip_margin=m)``). The default benchmarks are
the ones where the large bins' models skip items they could place (unit items, square tilings)
and their own strip families. Each agent is the bin's default model (``agent:WxH``).

``--held-out SEED`` selects a margin instead of measuring one: each benchmark's generator is
drawn with seed ``SEED + i`` (the i-th benchmark named) instead of its own, so the sequences are
disjoint from the named benchmarks (a one-sequence benchmark such as ``unit-WxH`` has no other
sequences and is played as it is), and each model's margin with the highest mean PE over its
benchmarks is printed. Without ``--benchmark`` it plays every strip, turned strip, cut, unit,
square-tiling, random and small-item benchmark of 10x10, 20x20 and 40x40.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np

import deeppack
from deeppack import benchmarks as B
from deeppack.env import DeepPackEnv
from deeppack.evaluate import paired, run_episode
from deeppack.policies import get

DEFAULT = (
    "unit-20x20",
    "squares-20x20",
    "strip-20x20",
    "hstrip-20x20",
    "unit-40x40",
    "squares-40x40",
    "strip-40x40",
    "hstrip-40x40",
)
SELECT = (
    *(f"{f}-10x10" for f in ("strip", "hstrip", "cut", "unit", "squares", "random", "small")),
    *(f"{f}-20x20" for f in ("strip", "hstrip", "cut", "unit", "squares")),
    *(f"{f}-40x40" for f in ("strip", "hstrip", "unit", "squares")),
)
"""The benchmarks ``--held-out`` draws fresh sequences of, by default."""


def pes(policy, bench: B.Benchmark, episodes: int) -> np.ndarray:
    env = DeepPackEnv(width=bench.width, height=bench.height)
    return np.array(
        [
            run_episode(env, policy, items, seed=i)[0].pe
            for i, items in enumerate(bench.sequences(episodes))
        ]
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--margins", default="0,0.005,0.01,0.02")
    p.add_argument("--benchmark", action="append", default=None)
    p.add_argument("--held-out", type=int, default=None, metavar="SEED")
    a = p.parse_args()
    try:
        margins = [float(m) for m in a.margins.split(",")]
    except ValueError:
        p.error(f"--margins takes comma-separated numbers, got {a.margins!r:.60}")
    names = a.benchmark or (SELECT if a.held_out is not None else DEFAULT)
    if a.episodes < 1 or not margins or any(not 0 <= m <= 1 for m in margins):
        p.error("--episodes must be >= 1 and each margin in 0 .. 1")
    if a.held_out is not None and a.held_out < 0:
        p.error(f"--held-out takes a seed >= 0, got {a.held_out}")
    unknown = [n for n in names if n not in B.BENCHMARKS]
    if unknown:
        p.error(f"unknown benchmark {unknown[0]!r} (named benchmarks only: deeppack benchmarks)")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}; up to {a.episodes} episodes per benchmark"
    )
    head = " | ".join(f"m = {m:g}" for m in margins)
    print(f"\n| benchmark | max-contact | {head} |")
    print("| --- | ---: |" + " ---: |" * len(margins))
    t0 = time.perf_counter()
    means: dict[str, list[np.ndarray]] = {}
    for i, name in enumerate(names):
        bench = B.get(name)
        if a.held_out is not None and bench.make_generator is not None and bench.episodes > 1:
            bench = dataclasses.replace(bench, seed=a.held_out + i)
        mc = pes(get("max-contact"), bench, a.episodes)
        cells, base, row = [], None, []
        for m in margins:
            v = pes(
                deeppack.load(f"{bench.width}x{bench.height}", skip_margin=m), bench, a.episodes
            )
            base = v if base is None else base
            row.append(v.mean())
            d0, h0 = paired(v, base)
            dm, hm = paired(v, mc)
            cells.append(
                f"{100 * v.mean():.2f} (vs m=0 {100 * d0:+.2f} ± {100 * h0:.2f}; "
                f"vs mc {100 * dm:+.2f} ± {100 * hm:.2f})"
            )
        print(f"| {name} | {100 * mc.mean():.2f} | " + " | ".join(cells) + " |", flush=True)
        means.setdefault(f"{bench.width}x{bench.height}", []).append(np.array(row))
    if a.held_out is not None:
        print(f"\nheld-out seeds {a.held_out}.., mean PE over each model's benchmarks:\n")
        print(f"| model | benchmarks | {head} | selected |")
        print("| --- | ---: |" + " ---: |" * len(margins) + " ---: |")
        for model, rows in means.items():
            mean = np.mean(rows, axis=0)
            cols = " | ".join(f"{100 * x:.2f}" for x in mean)
            best = margins[int(np.argmax(mean))]
            print(f"| agent:{model} | {len(rows)} | {cols} | {best:g} |")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
