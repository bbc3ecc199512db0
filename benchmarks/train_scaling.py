"""Wall time of one strong-trainer run with seeded rollouts: 1 and 2 local workers, Ray (2 CPUs).

Usage: python benchmarks/train_scaling.py [--bin 10x10] [--steps 30000]
(the afterstate preset's network on strip cuts; every run is the same run, which is checked:
the validation curves must be equal; Ray's start-up is included)
"""

import argparse
import dataclasses
import os
import platform
import tempfile
import time

import torch

from deeppack.training import afterstate
from deeppack.types import parse_size

p = argparse.ArgumentParser()
p.add_argument("--bin", default="10x10")
p.add_argument("--steps", type=int, default=30_000)
a = p.parse_args()
W, H = parse_size(a.bin)
torch.set_num_threads(1)
cfg = dataclasses.replace(
    afterstate.preset(W, H, "strip"),
    seeded_rollouts=True,
    max_steps=a.steps,
    warm_episodes=200,
    episodes_per_iter=100,
    val_episodes=200,
    val_every=1,
)
print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
print(f"strip-{W}x{H}, {a.steps} decisions, seeded rollouts")
curves = []
with tempfile.TemporaryDirectory() as tmp:
    for backend, w in (("local", 1), ("local", 2), ("ray", 2)):
        t = time.perf_counter()
        res = afterstate.train(
            cfg, f"{tmp}/{backend}{w}", verbose=False, workers=w, backend=backend
        )
        s = time.perf_counter() - t
        curves.append([row["val_pe"] for row in res["curve"]])
        print(
            f"{backend} {w}: {s:.1f} s, {res['steps'] / s:.0f} decisions/s, best val PE "
            f"{res['best']['val_pe']:.4f}",
            flush=True,
        )
print("same run on every backend:", all(c == curves[0] for c in curves))
