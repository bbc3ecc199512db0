"""Whole episodes through the synthetic camera: is every bin and item read right, and the PE?

Usage: python docs/vision/camera_episodes.py [--episodes N]

Runs :func:`deeppack.vision.sim.run_episode` (320 x 240 camera, defaults otherwise, generator
``cut``, seeds 0..N-1) with max-contact on 6 x 6 and, when it loads, ``agent:5x5`` on 5 x 5 and
``agent:6x6`` on 6 x 6; prints the steps whose perceived grid or item differed from the truth and
the mean PE; then checks :class:`~deeppack.vision.CameraObservation` the same way on 5x5 to
12x12 bins. The README quotes this output.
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
    wrapper_check(episodes=max(args.episodes // 2, 1))


def wrapper_check(episodes: int = 8) -> None:
    """:class:`CameraObservation` at its default camera: steps where the policy saw anything
    but the truth, for several bin sizes, and the time per step."""
    import time

    from deeppack.env import DeepPackEnv
    from deeppack.vision import CameraObservation

    pol = policies.get("max-contact")
    for side in (5, 6, 8, 10, 12):
        env = CameraObservation(DeepPackEnv(side, side, generator="cut"))
        steps = wrong = 0
        t0 = time.perf_counter()
        for seed in range(episodes):
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                wrong += int(
                    not np.array_equal(obs, info["true_observation"])
                    or not np.array_equal(info["action_mask"], info["true_action_mask"])
                )
                obs, _r, term, trunc, info = env.step(pol.act(obs, info["action_mask"]))
                done = term or trunc
                steps += 1
        ms = 1000 * (time.perf_counter() - t0) / steps
        print(
            f"CameraObservation {side}x{side} ({env.camera.resolution[0]}x"
            f"{env.camera.resolution[1]}): {episodes} episodes, {steps} steps, {wrong} seen "
            f"differently from the truth, {ms:.1f} ms a step"
        )


if __name__ == "__main__":
    main()
