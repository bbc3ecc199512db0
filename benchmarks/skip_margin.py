"""The strong models with a skip margin: PE on each benchmark for each margin, paired against
margin 0 and against max contact.

Usage: python benchmarks/skip_margin.py [--episodes 200] [--margins 0,0.005,0.01,0.02]
       [--benchmark NAME ...]

A margin ``m`` makes the agent skip only when skip scores more than ``m`` (a share of the bin)
above its best placement (``deeppack.load("WxH", skip_margin=m)``). The default benchmarks are
the ones where the large bins' models skip items they could place (unit items, square tilings)
and their own strip families. Each agent is the bin's default model (``agent:WxH``).
"""

from __future__ import annotations

import argparse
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
    a = p.parse_args()
    margins = [float(m) for m in a.margins.split(",")]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}; up to {a.episodes} episodes per benchmark"
    )
    head = " | ".join(f"m = {m:g}" for m in margins)
    print(f"\n| benchmark | max-contact | {head} |")
    print("| --- | ---: |" + " ---: |" * len(margins))
    t0 = time.perf_counter()
    for name in a.benchmark or DEFAULT:
        bench = B.get(name)
        mc = pes(get("max-contact"), bench, a.episodes)
        cells, base = [], None
        for m in margins:
            v = pes(
                deeppack.load(f"{bench.width}x{bench.height}", skip_margin=m), bench, a.episodes
            )
            base = v if base is None else base
            d0, h0 = paired(v, base)
            dm, hm = paired(v, mc)
            cells.append(
                f"{100 * v.mean():.2f} (vs m=0 {100 * d0:+.2f} ± {100 * h0:.2f}; "
                f"vs mc {100 * dm:+.2f} ± {100 * hm:.2f})"
            )
        print(f"| {name} | {100 * mc.mean():.2f} | " + " | ".join(cells) + " |")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
