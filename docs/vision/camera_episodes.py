"""Whole episodes through the synthetic camera: is every bin and item read right, and the PE?

Usage: python docs/vision/camera_episodes.py [--episodes N]

Runs :func:`deeppack.vision.sim.run_episode` (320 x 240 camera, defaults otherwise, generator
``cut``, seeds 0..N-1) with max-contact on 6 x 6 and, when it loads, ``agent:5x5`` on 5 x 5 and
``agent:6x6`` on 6 x 6; prints the steps whose perceived grid or item differed from the truth and
the mean PE. The README quotes this output.
"""

from __future__ import annotations

import argparse

import numpy as np

from deeppack import policies
from deeppack.vision import DepthCamera
from deeppack.vision.sim import run_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    cam = DepthCamera(resolution=(320, 240))
    for name, grid, n in (
        ("max-contact", (6, 6), args.episodes),
        ("agent:5x5", (5, 5), args.episodes // 2),
        ("agent:6x6", (6, 6), args.episodes // 2),
    ):
        try:
            pol = policies.get(name)
        except Exception as exc:  # an agent not trained yet
            print(f"{name}: not available ({' '.join(str(exc).split())[:80]})")
            continue
        pes, steps, wrong = [], 0, 0
        for seed in range(n):
            ep = run_episode(pol, camera=cam, grid=grid, seed=seed)
            pes.append(ep.pe)
            steps += len(ep.steps)
            wrong += sum(
                bool((s.reading.free != s.free_true).any()) or s.item_seen != s.item
                for s in ep.steps
            )
        print(
            f"{name} on {grid[0]}x{grid[1]}: {n} episodes, {steps} steps, "
            f"{wrong} with a perception error, mean PE {np.mean(pes):.3f}"
        )


if __name__ == "__main__":
    main()
