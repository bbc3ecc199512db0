"""Decision latency of the shipped strong models: median / p90 / p99 per decision, one item.

Run: ``.venv/bin/python benchmarks/strong_latency.py [--decisions N] [--policy NAME@BENCHMARK ...]``
(with ``--policy``, those policies on those benchmarks instead of the shipped models, e.g.
``--policy agent:generalist@strip-40x40``; ``NAME#SYMMETRY@BENCHMARK`` loads it with that
symmetry, e.g. ``agent:generalist#transpose@strip-10x10``, and ``NAME#KEY=VALUE@BENCHMARK``
with that load option, e.g. ``agent:10x10#orient=none@hstrip-10x10``; a ``rot:`` benchmark is
played with turns allowed, e.g. ``agent:rot-10x10#d4@rot:strip-10x10``). Timed is
``policy.act(observation, action_mask)`` alone, on observations recorded from the model's own
benchmark episodes (so the bins are as full as they are in use), one thread. The last two
columns time the decisions of the first pass that records them, in a fresh process: there a
policy's caches are still filling (the exact endgame's table in bins of at most 25 cells), so
they show what the first episodes of a process cost.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from _options import option_value  # benchmarks/, beside this script

from deeppack import benchmarks as B
from deeppack import policies
from deeppack.agents.afterstate import load_model, shipped
from deeppack.env import DeepPackEnv

MODELS = {
    "3x3": "paper-3x3",
    "4x4": "paper-4x4",
    "5x5": "paper-5x5",
    "random-5x5": "random-5x5",
    "6x6": None,
    "8x5": "cut-8x5",
    "10x10": "strip-10x10",
    "20x20": "strip-20x20",
    "40x40": "strip-40x40",
}


def record(policy, bench: str, n: int) -> tuple[list[tuple[np.ndarray, np.ndarray, bool]], list]:
    """``(observation, mask, new_episode)`` triples played by ``policy`` on ``bench``, and the
    seconds of each decision in this first pass (where a policy's caches, such as the
    endgame's table, are still filling)."""
    b = B.get(bench)
    items = "polyomino" if "polyomino" in b.tags else "rect"  # a polyomino family's masks
    env = DeepPackEnv(b.width, b.height, rotation=b.rotation, items=items)  # rot:*: turns on
    out, spent = [], []
    for items in b.sequences(2000):
        obs, info = env.reset(options={"items": items})
        policy.reset()
        first, done = True, False
        while not done:
            out.append((obs, info["action_mask"], first))
            first = False
            t0 = time.perf_counter()
            action = policy.act(obs, info["action_mask"])
            spent.append(time.perf_counter() - t0)
            obs, _, done, _, info = env.step(action)
        if len(out) >= n:
            break
    return out[:n], spent[:n]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--decisions", type=int, default=3000)
    p.add_argument("--policy", action="append", default=[], metavar="NAME@BENCHMARK")
    a = p.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}, numpy {np.__version__}"
    )
    print(
        "| model | benchmark | decisions | median µs | p90 µs | p99 µs "
        "| first pass: mean µs | first pass: slowest ms |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    runs = []
    for spec in a.policy:
        name, _, bench = spec.rpartition("@")
        base, _, sym = name.partition("#")
        b = B.get(bench)
        key, eq, value = sym.partition("=")
        option: dict = {"symmetry": sym} if sym and not eq else {}
        if eq:
            option[key] = option_value(value)
        policy = policies.get(base, **option)
        runs.append((f"{name} ({b.width}x{b.height})", policy, bench))
    for name, bench in () if a.policy else MODELS.items():
        path = shipped(name)
        if path is None or bench is None:
            continue
        policy = load_model(path)
        runs.append((f"{name} ({policy.config.width}x{policy.config.height})", policy, bench))
    for label, policy, bench in runs:
        steps, cold = record(policy, bench, a.decisions)
        times = []
        for obs, mask, first in steps:
            if first:
                policy.reset()
            t0 = time.perf_counter()
            policy.act(obs, mask)
            times.append(time.perf_counter() - t0)
        us = 1e6 * np.array(times)
        print(
            f"| {label} | {bench} | {len(us)} | {np.median(us):.0f} "
            f"| {np.percentile(us, 90):.0f} | {np.percentile(us, 99):.0f} "
            f"| {1e6 * np.mean(cold):.0f} | {1e3 * np.max(cold):.1f} |"
        )


if __name__ == "__main__":
    main()
