"""Speed of the vision path: a 640 x 480 depth frame to the grid plus one decision.

Usage: python benchmarks/vision.py [--repeats N] [--grid WxH ...] [--policy NAME ...]

Goal (issue 5): median at most 4 ms per item on this CPU (the paper reports about 4 ms per
item for its decision alone). The camera is fixed, so the calibration (region, reference,
pixel-to-cell map) is built once, as a cell controller would, and timed separately. Per item it
times: the bin's grid from its depth frame; plus the item's footprint from its own depth frame,
the observation and the policy's action. Prints the machine and medians (and 90th percentiles).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from deeppack import policies
from deeppack.vision import Box, Calibration, DepthCamera, Scene, item_from_depth, observation
from deeppack.vision.depth import parse_grid
from deeppack.vision.sim import random_scene


def _policy_names(requested: list[str] | None, grid: tuple[int, int]) -> list[str]:
    if requested:
        return requested
    names = ["max-contact"]
    agent = f"agent:{grid[0]}x{grid[1]}"
    try:
        policies.get(agent)
        names.append(agent)
    except Exception as exc:  # not trained / torch missing: report and go on
        print(f"  ({agent} not available: {str(exc).splitlines()[0][:90]})")
    return names


def _ms(samples: list[float]) -> str:
    s = sorted(samples)
    return f"median {1000 * statistics.median(s):.2f} ms, p90 {1000 * s[int(0.9 * len(s))]:.2f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--frames", type=int, default=10, help="distinct scenes cycled through")
    parser.add_argument("--policy", action="append", help="policies (default max-contact + agent)")
    parser.add_argument(
        "--grid", action="append", help="grids WxH (default 6x6 and 10x10; agent:WxH if it loads)"
    )
    args = parser.parse_args()
    print(f"machine: {platform.platform()}, {platform.processor() or '?'}, {os.cpu_count()} CPUs")
    print(f"numpy {np.__version__}; frames 640 x 480, camera defaults, bin 600 x 600 mm")
    cam = DepthCamera(resolution=(640, 480))
    grids = [parse_grid(g) for g in args.grid] if args.grid else [(6, 6), (10, 10)]
    for grid in grids:
        rng = np.random.default_rng(0)
        empty = cam.render(Scene(), rng)
        t0 = time.perf_counter()
        cal = Calibration(empty, grid, bin_mm=(600, 600))
        t_cal = time.perf_counter() - t0
        scenes = [random_scene(rng, grid) for _ in range(args.frames)]
        bins = [cam.render(s, rng) for s in scenes]
        cw = 600 / grid[0]
        items = [
            cam.render(Scene(boxes=[Box(300, 300, cw * 2, cw * 1, 100)]), rng)
            for _ in range(args.frames)
        ]
        print(f"grid {grid[0]}x{grid[1]}: calibration (once) {1000 * t_cal:.1f} ms")
        grid_t = []
        for k in range(args.repeats):
            f = bins[k % len(bins)]
            t0 = time.perf_counter()
            cal.read(f)
            grid_t.append(time.perf_counter() - t0)
        print(f"  depth frame -> grid: {_ms(grid_t)}")
        for name in _policy_names(args.policy, grid):
            pol = policies.get(name)
            total = []
            for k in range(args.repeats):
                f, it = bins[k % len(bins)], items[k % len(items)]
                t0 = time.perf_counter()
                free = cal.read(f).free
                obs, mask = observation(free, item_from_depth(it, cal))
                pol.act(obs, mask)
                total.append(time.perf_counter() - t0)
            print(f"  frame -> grid + item frame -> footprint + {name} decision: {_ms(total)}")


if __name__ == "__main__":
    main()
