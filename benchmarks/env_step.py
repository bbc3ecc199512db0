"""Steps per second of a random masked policy with the Deep-Pack reward, through gymnasium.make.

Usage: python benchmarks/env_step.py [--steps N]

Goal (issue 2): >= 20,000 steps/s at 5x5 and >= 10,000 at 40x40 on one core.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import deeppack


def steps_per_second(width: int, height: int, steps: int, generator: str) -> float:
    env = gym.make(deeppack.ENV_ID, width=width, height=height, generator=generator)
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        feasible = np.flatnonzero(info["action_mask"])
        _, _, terminated, _, info = env.step(int(feasible[rng.integers(feasible.size)]))
        if terminated:
            _, info = env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, numpy {np.__version__}, one process"
    )
    print("| bin | generator | steps/s |")
    print("| --- | --- | ---: |")
    for side, gen in [
        (5, "paper-random"),
        (10, "paper-random"),
        (40, "paper-random"),
        (40, "strip"),
    ]:
        sps = steps_per_second(side, side, args.steps, gen)
        print(f"| {side}x{side} | {gen} | {sps:,.0f} |")


if __name__ == "__main__":
    main()
