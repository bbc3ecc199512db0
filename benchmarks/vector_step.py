"""Steps per second of the numpy-batched vector env against Gymnasium's sync vector env.

Usage: python benchmarks/vector_step.py [--envs 256] [--steps 200]

Both run ``gymnasium.make_vec("deeppack/DeepPack-v0", num_envs=N, ...)`` with the Deep-Pack
reward and a random feasible action per bin (the same action sampler for both), one process;
``vectorization_mode="vector_entry_point"`` is :class:`deeppack.vector.DeepPackVectorEnv`,
``"sync"`` steps N separate envs. Prints total env steps per second (the median of three
interleaved runs of each, after 5 untimed warm-up steps) and the ratio, in one run.
Goal: the batched env at least 20x the sync env at N = 256 on 5x5 and 10x10.

Both modes draw every episode's items with the same Python generator, once per episode; the last
column is that cost alone per env step (drawing 2000 sequences), and ``1 / (that x sync steps/s)``
bounds the ratio any batched env could reach with these generators.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import deeppack
import deeppack.generators


def random_feasible(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    """One uniformly random feasible action per row of ``(N, A)`` masks, vectorized."""
    u = rng.random(masks.shape) * masks
    return u.argmax(axis=1)


def steps_per_second(mode: str, n: int, side: int, generator: str, steps: int) -> float:
    vec = gym.make_vec(
        deeppack.ENV_ID,
        num_envs=n,
        vectorization_mode=mode,
        width=side,
        height=side,
        generator=generator,
    )
    rng = np.random.default_rng(0)
    _, info = vec.reset(seed=0)
    for _ in range(5):  # warm-up, not timed
        _, _, _, _, info = vec.step(random_feasible(rng, info["action_mask"]))
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, _, _, info = vec.step(random_feasible(rng, info["action_mask"]))
    seconds = time.perf_counter() - t0
    vec.close()
    return n * steps / seconds


def generator_seconds_per_step(side: int, generator: str, episodes: int = 2000) -> float:
    """Seconds the generator alone spends per item (= per env step of a full episode)."""
    gen = deeppack.generators.make_generator(generator)
    rng = np.random.default_rng(0)
    t0, items = time.perf_counter(), 0
    for _ in range(episodes):
        items += len(gen.item_array(rng, side, side))
    return (time.perf_counter() - t0) / items


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}, numpy {np.__version__}, one process, N = {args.envs}"
    )
    print("| bin | generator | sync steps/s | batched steps/s | ratio | generator µs/step, bound |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for side, generator in ((5, "paper-random"), (5, "cut"), (10, "paper-random"), (10, "strip")):
        # the median of three runs of each, interleaved, so a burst of load hits both alike
        sync_runs, fast_runs = [], []
        for _ in range(3):
            sync_runs.append(
                steps_per_second("sync", args.envs, side, generator, max(1, args.steps // 10))
            )
            fast_runs.append(
                steps_per_second("vector_entry_point", args.envs, side, generator, args.steps)
            )
        sync, fast = float(np.median(sync_runs)), float(np.median(fast_runs))
        g = generator_seconds_per_step(side, generator)
        print(
            f"| {side}x{side} | {generator} | {sync:,.0f} | {fast:,.0f} | {fast / sync:.1f}x "
            f"| {g * 1e6:.2f} ({1 / (g * sync):.0f}x) |"
        )


if __name__ == "__main__":
    main()
