"""The multi-bin agent's ``residual`` (the weight of its value net's learned part) on held-out
streams: bins used at each ``m``, paired against the first value named.

Usage: python benchmarks/bins_select.py BENCHMARK MODEL [--streams 50] [--seed 12345]
       [--bins 1,2,4] [--residual 1,0,0.5]

The streams are the benchmark's generator drawn with ``--seed`` instead of its own (12345 is
disjoint from every named benchmark), so a choice made here is not made on a benchmark. One
process, each value after the other.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np

from deeppack import benchmarks as B
from deeppack.agents.afterstate.stream import stream_agent
from deeppack.evaluate import evaluate, paired


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("benchmark")
    p.add_argument("model")
    p.add_argument("--streams", type=int, default=50)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--bins", default="1,2,4")
    p.add_argument("--residual", default="1,0,0.5")
    a = p.parse_args()
    try:
        ms = [int(x) for x in a.bins.split(",")]
        values = [float(x) for x in a.residual.split(",")]
        if not 1 <= a.streams <= 10_000:
            raise ValueError(f"--streams must be 1..10000, got {a.streams}")
        b = dataclasses.replace(B.get(a.benchmark), seed=a.seed, episodes=a.streams)
        agents = {v: stream_agent("bins", a.model, residual=v) for v in values}
    except ValueError as exc:
        p.error(str(exc))
    seqs = b.sequences()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}; {a.benchmark}'s generator, seed {a.seed}, "
        f"{a.streams} streams, model {a.model}"
    )
    for m in ms:
        used = {}
        for v, agent in agents.items():
            t0 = time.perf_counter()
            recs = evaluate(agent, b.width, b.height, seqs, options={"bins": m})
            used[v] = np.array([r.bins_used for r in recs], float)
            took = time.perf_counter() - t0
            print(f"m={m} residual={v:g}: {used[v].mean():.2f} bins ({took:.0f} s)")
        for v in values[1:]:
            d, ci = paired(used[v], used[values[0]])
            print(f"m={m} residual {v:g} - {values[0]:g}: {d:+.2f} ± {ci:.2f} bins")


if __name__ == "__main__":
    main()
