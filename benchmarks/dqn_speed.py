"""Environment steps per second of the vectorised Double-DQN trainer, learning on.

    PYTHONPATH=src .venv/bin/python benchmarks/dqn_speed.py [--bin 5x5] [--steps 30000]
        [--threads 1 2]

Runs ``--preset deeppack`` (:func:`deeppack.training.dqn_vec.train`: 64 bins, a batch of 128
every 32 env steps) for ``--steps`` env steps once per torch thread count, validation off
(``eval_interval=0``: one at the end, not timed), and prints the machine, then steps/s over the
whole run and over the steps after ``learning_starts`` (from ``metrics.csv``'s rows).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile

import torch

from deeppack.agents.dqn.config import make_config
from deeppack.training.dqn_vec import train
from deeppack.types import parse_size


def machine() -> str:
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (
        f"{platform.node()}: {cpu}, {os.cpu_count()} cores, load average {load}; "
        f"Python {platform.python_version()}, torch {torch.__version__}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default="5x5")
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    W, H = parse_size(args.bin, "--bin")
    print(f"machine: {machine()}")
    for threads in args.threads:
        torch.set_num_threads(threads)
        cfg = make_config("deeppack", W, H).replace(
            schedule={"total_steps": args.steps, "eval_interval": 0, "log_interval": 1000}
        )
        with tempfile.TemporaryDirectory() as tmp:
            res = train(cfg, tmp, device=args.device, progress=False)
        rows = [r for r in res.metrics if r["step"] > cfg.dqn.learning_starts + 1000]
        learn_s = rows[-2]["seconds"] - rows[0]["seconds"]  # the last row includes validation
        learn_steps = rows[-2]["step"] - rows[0]["step"]
        print(
            f"{W}x{H} deeppack, {args.device}, torch threads {threads}: {res.step} env steps, "
            f"{rows[-1]['updates']} updates of batch {cfg.dqn.batch_size}, "
            f"{learn_steps / learn_s:.0f} env steps/s with learning on "
            f"({res.step / res.seconds:.0f} steps/s over the whole run, final validation included)"
        )


if __name__ == "__main__":
    main()
